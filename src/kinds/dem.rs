//! `kind = "dem"`: a DEM-only scenario — listed or sampled spheres, walls (with
//! outlet holes), gravity — for the run's duration, with time series and particle
//! snapshots (`/snapshots/<step>/…`, readable by `lbdem network`) at every output
//! interval.

use dem::DemSystem;
use serde::Deserialize;
use serde_json::{Map, Value, json};

use super::{Build, Guards, Kind, Model, Observation, Schedule, StepLimit};
use crate::case::sections::validate_material;
use crate::case::{Context, Derived, MaterialSection, SampleSection};
use crate::driver::RunStats;
use crate::engine::Engine;
use crate::error::{CaseError, RunError};
use crate::output::{OutputDir, ResultsFile, write_dem_records, write_dem_state};
use crate::units::Units;

/// `[[particles]]`: one listed sphere.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleEntry {
    /// Centre (m).
    pub position: [f64; 3],
    /// Radius (m).
    pub radius: f64,
    /// Velocity (m/s); 0.
    #[serde(default)]
    pub velocity: [f64; 3],
    /// Angular velocity (rad/s); 0.
    #[serde(default)]
    pub angular_velocity: [f64; 3],
    /// Moves kinematically with its velocity, unaffected by forces; false.
    #[serde(default)]
    pub fixed: bool,
}

/// `[[walls]]`: a plane.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallEntry {
    /// A point of the plane (m).
    pub point: [f64; 3],
    /// Normal pointing into the domain.
    pub normal: [f64; 3],
    /// Velocity (m/s); 0.
    #[serde(default)]
    pub velocity: [f64; 3],
    /// Centre of an outlet hole on the plane (m).
    pub hole_centre: Option<[f64; 3]>,
    /// Radius of the hole (m).
    pub hole_radius: Option<f64>,
    /// The wall's material: a table of the keys of `[material]`, or `"rigid"`; the
    /// spheres' material when absent.
    pub material: Option<WallMaterial>,
    /// The area its stress is measured over (m²); when absent, the face's area if the
    /// walls close a box around it, else none (an unbounded plane: force only).
    pub area: Option<f64>,
}

/// `[[walls]] material`: `"rigid"` or a material table.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum WallMaterial {
    /// A name: `"rigid"` (infinite modulus: the contact is the sphere's alone).
    Named(String),
    /// A material of its own (the keys of `[material]`, defaulting as there).
    Table(MaterialSection),
}

impl WallMaterial {
    fn material(&self) -> Option<dem::Material> {
        match self {
            Self::Named(n) if n == "rigid" => Some(dem::Material::rigid()),
            Self::Named(_) => None,
            Self::Table(t) => Some(t.material()),
        }
    }
}

/// The area of each wall that is the face of a box (before its hole): an axis-aligned
/// wall whose two in-plane axes are each closed by a pair of facing axis-aligned walls;
/// `None` for the others (unbounded planes).
fn box_face_areas(walls: &[WallEntry]) -> Vec<Option<f64>> {
    // The axis of an axis-aligned normal, and its sign.
    let axis = |n: &[f64; 3]| -> Option<(usize, f64)> {
        let nz: Vec<usize> = (0..3).filter(|&a| n[a] != 0.0).collect();
        (nz.len() == 1).then(|| (nz[0], n[nz[0]].signum()))
    };
    // The extent along axis `a` between a wall facing + (at its lower side) and one
    // facing − (at its upper side), the nearest such pair.
    let extent = |a: usize| -> Option<f64> {
        let lo = walls
            .iter()
            .filter(|w| axis(&w.normal) == Some((a, 1.0)))
            .map(|w| w.point[a])
            .fold(f64::NEG_INFINITY, f64::max);
        let hi = walls
            .iter()
            .filter(|w| axis(&w.normal) == Some((a, -1.0)))
            .map(|w| w.point[a])
            .fold(f64::INFINITY, f64::min);
        (hi > lo && (hi - lo).is_finite()).then_some(hi - lo)
    };
    walls
        .iter()
        .map(|w| {
            let (a, _) = axis(&w.normal)?;
            let others: Vec<usize> = (0..3).filter(|&b| b != a).collect();
            Some(extent(others[0])? * extent(others[1])?)
        })
        .collect()
}

/// `[run]` of the `dem` kind.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemRunSection {
    /// Simulated duration (s).
    pub duration: f64,
    /// Time step (s); `dt_fraction ×` the Rayleigh step when absent.
    pub dt: Option<f64>,
    /// Step as a fraction of the Rayleigh step; 0.2.
    #[serde(default = "d_dtf")]
    pub dt_fraction: f64,
    /// Largest allowed `dt / Δt_R`; 0.25.
    #[serde(default = "d_safety")]
    pub safety: f64,
    /// Time between time-series rows and snapshots (s); duration / 100.
    pub output_interval: Option<f64>,
    /// Gravity (m/s²); [0, 0, 0].
    #[serde(default)]
    pub gravity: [f64; 3],
    /// Fluid density for buoyancy (kg/m³); 0.
    #[serde(default)]
    pub fluid_density: f64,
    /// Write a particle snapshot at every output interval; true. False keeps the time
    /// series alone (e.g. a row every step of an impact).
    #[serde(default = "d_true")]
    pub snapshots: bool,
    /// Largest memory the run may take (bytes); the memory available when absent.
    #[serde(default)]
    pub max_memory: Option<f64>,
}
fn d_true() -> bool {
    true
}
fn d_safety() -> f64 {
    0.25
}

/// A DEM-only case file: listed or sampled spheres, walls, gravity.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemCase {
    /// `"dem"`.
    pub kind: String,
    /// The spheres' material (and the walls', unless they have their own).
    #[serde(default)]
    pub material: MaterialSection,
    /// Listed spheres.
    #[serde(default)]
    pub particles: Vec<ParticleEntry>,
    /// A random sample (added to the listed spheres).
    pub sample: Option<SampleSection>,
    /// Walls.
    #[serde(default)]
    pub walls: Vec<WallEntry>,
    /// Duration and output.
    pub run: DemRunSection,
    /// Snapshot interval, network metrics and ParaView files (`[snapshots]`).
    #[serde(default)]
    pub snapshots: crate::snapshots::SnapshotSection,
    /// When the run saves its state (`[checkpoint]`, read by [`crate::Case`]).
    #[serde(default)]
    pub checkpoint: crate::case::CheckpointSection,
}

impl DemCase {
    fn validate(&self, ctx: &Context) -> Result<DemSetup, CaseError> {
        self.snapshots.validate(ctx, &["interval"])?;
        self.material.validate(ctx)?;
        if let Some(s) = &self.sample {
            s.validate(ctx)?;
        }
        if self.particles.is_empty() && self.sample.is_none() {
            return Err(ctx.invalid(
                "particles",
                "(none)".into(),
                "list [[particles]] or give a [sample]".into(),
            ));
        }
        for (k, p) in self.particles.iter().enumerate() {
            if !(p.radius > 0.0) {
                return Err(ctx.invalid(
                    "particles.radius",
                    format!("{} (particle {k})", p.radius),
                    "must be positive (m)".into(),
                ));
            }
        }
        if self.walls.len() > 8 {
            return Err(ctx.invalid(
                "walls",
                self.walls.len().to_string(),
                "at most 8 walls".into(),
            ));
        }
        for (k, w) in self.walls.iter().enumerate() {
            match &w.material {
                Some(WallMaterial::Named(n)) if n != "rigid" => {
                    return Err(ctx.invalid(
                        &format!("walls[{k}].material"),
                        format!("\"{n}\""),
                        "must be \"rigid\" or a material table, e.g. { young = 7e10, poisson = 0.33 }".into(),
                    ));
                }
                Some(WallMaterial::Table(t)) => {
                    validate_material(ctx, &format!("walls[{k}].material"), &t.material())?
                }
                _ => {}
            }
            if let Some(a) = w.area
                && !(a > 0.0 && a.is_finite())
            {
                return Err(ctx.invalid(
                    &format!("walls[{k}].area"),
                    a.to_string(),
                    "must be a positive area (m²); leave it out for an unbounded plane".into(),
                ));
            }
            if w.normal.iter().all(|&v| v == 0.0) {
                return Err(ctx.invalid(
                    &format!("walls[{k}].normal"),
                    format!("{:?}", w.normal),
                    "must be a non-zero vector".into(),
                ));
            }
            if w.hole_centre.is_some() != w.hole_radius.is_some() {
                let (key, value) = match w.hole_radius {
                    Some(r) => ("hole_centre", format!("(missing; hole_radius = {r})")),
                    None => ("hole_radius", "(missing)".to_string()),
                };
                return Err(ctx.invalid(
                    &format!("walls[{k}].{key}"),
                    value,
                    "give both hole_centre and hole_radius (m) for an outlet hole".into(),
                ));
            }
        }
        if !(self.run.duration > 0.0) {
            return Err(ctx.invalid(
                "run.duration",
                self.run.duration.to_string(),
                "must be positive (s)".into(),
            ));
        }
        // The time step against the Rayleigh step, before anything runs; the DEM's own
        // refusals named by the case's key.
        self.parts().map_err(|e| match e {
            dem::DemError::TimeStep { dt, .. } => {
                let key = if self.run.dt.is_some() {
                    "run.dt"
                } else {
                    "run.dt_fraction"
                };
                ctx.invalid(key, format!("{dt:e} s"), e.to_string())
            }
            dem::DemError::InvalidParameter { key, value, reason } => {
                let key = match key {
                    "count" => "sample.count".to_string(),
                    "radius" => "particles.radius".to_string(),
                    "area" => "walls.area".to_string(),
                    "dt" => "run.dt".to_string(),
                    k => format!("material.{k}"),
                };
                ctx.invalid(&key, value, reason)
            }
        })
    }

    /// The parts of the DEM system (particles, walls, parameters), checked by
    /// [`dem::validate`] without building the system.
    pub fn parts(&self) -> Result<DemSetup, dem::DemError> {
        use dem::math::Vec3;
        let m = self.material.material();
        let mut p = match &self.sample {
            Some(s) => {
                let spec = dem::PackingSpec {
                    count: s.count,
                    radii: s.radii(),
                    box_size: Vec3::from(s.box_size),
                    origin: Vec3::zeros(),
                    hole: None,
                    material: m,
                    seed: s.seed,
                    stress: 0.0,
                    confinement: dem::Confinement::Isotropic,
                    stress_tolerance: 0.0,
                    volume_tolerance: 0.0,
                    kinetic_tolerance: 0.0,
                    dt_fraction: self.run.dt_fraction,
                    max_steps: 0,
                    bonds: None,
                };
                dem::random_sample(&spec)?
            }
            None => dem::Particles::new(),
        };
        for e in &self.particles {
            let id = p.add(Vec3::from(e.position), e.radius, m.density, 0);
            let i = p.index_of(id).expect("just added");
            p.velocity[i] = Vec3::from(e.velocity);
            p.angular_velocity[i] = Vec3::from(e.angular_velocity);
            p.fixed[i] = e.fixed;
        }
        let faces = box_face_areas(&self.walls);
        let walls: Vec<dem::Wall> = self
            .walls
            .iter()
            .zip(faces)
            .map(|(w, face)| {
                let material = w.material.as_ref().and_then(WallMaterial::material);
                let mut wall = dem::Wall::new(
                    Vec3::from(w.point),
                    Vec3::from(w.normal),
                    material.unwrap_or(m),
                );
                wall.velocity = Vec3::from(w.velocity);
                if let (Some(c), Some(r)) = (w.hole_centre, w.hole_radius) {
                    wall.hole = Some((Vec3::from(c), r));
                }
                wall.area = w.area.or(face.map(|f| (f - wall.hole_area()).max(0.0)));
                wall
            })
            .collect();
        let rmin = p.radius.iter().copied().fold(f64::INFINITY, f64::min);
        let dt = self
            .run
            .dt
            .unwrap_or(self.run.dt_fraction * dem::rayleigh_time_step(rmin, &m));
        let params = dem::DemParams {
            dt,
            gravity: Vec3::from(self.run.gravity),
            fluid_density: self.run.fluid_density,
            safety: self.run.safety,
            ..Default::default()
        };
        let materials = vec![m];
        let rayleigh = dem::validate(&p, &materials, &walls, &params)?;
        Ok(DemSetup {
            particles: p,
            materials,
            walls,
            params,
            rayleigh,
        })
    }

    /// The table of `lbdem check`.
    fn derived_table(&self, s: &DemSetup) -> Derived {
        let mut d = Derived::default();
        d.push("spheres", None, Some(s.particles.len() as f64));
        d.push("walls", None, Some(s.walls.len() as f64));
        d.push(
            "Rayleigh time step (smallest sphere)",
            Some((s.rayleigh, "s")),
            None,
        );
        d.push("DEM time step", Some((s.params.dt, "s")), None);
        d.push(
            "steps",
            None,
            Some((self.run.duration / s.params.dt).ceil()),
        );
        d
    }
}

/// The parts of a `dem` case's system, derived and checked once.
#[derive(Clone, Debug)]
pub struct DemSetup {
    /// The listed and sampled spheres.
    pub particles: dem::Particles,
    /// The material (one).
    pub materials: Vec<dem::Material>,
    /// The walls.
    pub walls: Vec<dem::Wall>,
    /// Step, gravity, buoyancy.
    pub params: dem::DemParams,
    /// Rayleigh step of the smallest sphere (s).
    pub rayleigh: f64,
}

impl DemSetup {
    /// The system, in `pool` when given.
    pub fn system(
        &self,
        pool: Option<&std::sync::Arc<rayon::ThreadPool>>,
    ) -> Result<DemSystem, dem::DemError> {
        let sys = DemSystem::new(
            self.particles.clone(),
            self.materials.clone(),
            self.walls.clone(),
            self.params.clone(),
        )?;
        Ok(match pool {
            Some(p) => sys.with_pool(p.clone()),
            None => sys,
        })
    }
}

impl Kind for DemCase {
    const NAME: &'static str = "dem";
    type Setup = DemSetup;

    fn setup(&self, ctx: &Context) -> Result<DemSetup, CaseError> {
        self.validate(ctx)
    }

    fn derived(&self, setup: &DemSetup) -> Derived {
        self.derived_table(setup)
    }

    fn step_limit(&self, setup: &DemSetup, steps: u64) -> Vec<StepLimit> {
        let duration = steps as f64 * setup.params.dt;
        if duration < self.run.duration {
            vec![StepLimit::Real("run.duration", duration)]
        } else {
            Vec::new()
        }
    }

    fn build(&self, setup: &DemSetup, env: &Build) -> Result<Box<dyn Model>, RunError> {
        Ok(Box::new(DemModel {
            case: self.clone(),
            sys: setup.system(env.pool)?,
            recorder: crate::snapshots::Recorder::new(&self.snapshots),
        }))
    }
}

/// The time-series names of the walls' forces and stresses (at most 8 walls).
const WALL_FORCE: [&str; 8] = [
    "wall_0_force_n",
    "wall_1_force_n",
    "wall_2_force_n",
    "wall_3_force_n",
    "wall_4_force_n",
    "wall_5_force_n",
    "wall_6_force_n",
    "wall_7_force_n",
];
const WALL_STRESS: [&str; 8] = [
    "wall_0_stress_pa",
    "wall_1_stress_pa",
    "wall_2_stress_pa",
    "wall_3_stress_pa",
    "wall_4_stress_pa",
    "wall_5_stress_pa",
    "wall_6_stress_pa",
    "wall_7_stress_pa",
];

/// A `dem` case being run.
struct DemModel {
    case: DemCase,
    sys: DemSystem,
    recorder: crate::snapshots::Recorder,
}

impl DemModel {
    /// Steps between snapshots: `snapshots.interval` rounded to whole output intervals
    /// (every output interval by default).
    fn snapshot_steps(&self) -> u64 {
        let s = self.schedule();
        let every = self.case.snapshots.interval.map_or(1, |t| {
            ((t / (s.check_interval as f64 * self.sys.params.dt)).round() as u64).max(1)
        });
        every * s.check_interval
    }
}

impl Model for DemModel {
    fn engine(&self) -> &dyn Engine {
        &self.sys
    }
    fn engine_mut(&mut self) -> &mut dyn Engine {
        &mut self.sys
    }
    fn units(&self) -> Option<&Units> {
        None
    }
    fn results_units(&self) -> Units {
        Units {
            dx: 0.0,
            dt: self.sys.params.dt,
            rho: self.case.material.density,
        }
    }
    fn guards(&self) -> Guards {
        Guards::particles("reduce run.dt")
    }
    /// The duration in steps, a row and a snapshot every output interval (and of the
    /// initial state).
    fn schedule(&self) -> Schedule {
        let dt = self.sys.params.dt;
        let run = &self.case.run;
        let total = (run.duration / dt).round().max(1.0) as u64;
        let interval = run.output_interval.unwrap_or(run.duration / 100.0);
        Schedule {
            max_steps: total,
            check_interval: ((interval / dt).round() as u64).clamp(1, total),
            tolerance: None,
            per_step: false,
            record_initial: true,
            snapshots: run.snapshots,
        }
    }
    fn observe(&mut self, _: Option<&lbm::FluidSums>, _: u64) -> Result<Observation, RunError> {
        let sys = &self.sys;
        let removed = sys.removed.iter().fold(0.0, |m, r| m + r.mass);
        let mut row = vec![
            ("kinetic_energy_j", sys.particles.kinetic_energy()),
            ("contact_count", sys.contacts().len() as f64),
            ("particle_count", sys.particles.len() as f64),
            ("removed_mass_kg", removed),
            ("broken_bonds", sys.breaks.len() as f64),
            ("max_overlap_m", sys.max_overlap()),
        ];
        // Each wall's compressive normal force, and its stress when it has an area.
        for (k, w) in sys.walls.iter().enumerate() {
            row.push((WALL_FORCE[k], w.normal_force()));
            if w.area.is_some() {
                row.push((WALL_STRESS[k], w.stress()));
            }
        }
        Ok(Observation {
            row,
            message: format!("t = {:.3e} s", sys.time),
            ..Observation::default()
        })
    }
    /// `/snapshots/<step>/…` (readable by `lbdem network`), the network row and the
    /// ParaView files, every `snapshots.interval` (and at the end).
    fn snapshot(&mut self, results: &mut ResultsFile) -> Result<(), RunError> {
        let steps = self.sys.steps;
        if steps % self.snapshot_steps() != 0 && steps != self.schedule().max_steps {
            return Ok(());
        }
        let time = self.sys.time;
        self.recorder.take(results, steps, time, &self.sys)?;
        Ok(())
    }
    fn extra_state(&self) -> Vec<u8> {
        crate::checkpoint::encode(&self.recorder.state)
    }
    fn restore_extra(&mut self, bytes: &[u8]) -> Result<(), RunError> {
        self.recorder.state = crate::checkpoint::decode(bytes)?;
        Ok(())
    }
    fn finish(
        &mut self,
        results: &ResultsFile,
        _: &OutputDir,
        _: &RunStats,
    ) -> Result<Map<String, Value>, RunError> {
        let sys = &self.sys;
        write_dem_state(results, "", sys)?;
        write_dem_records(results, sys)?;
        let mut out = Map::new();
        out.insert("particle_count".into(), json!(sys.particles.len()));
        out.insert("removed_count".into(), json!(sys.removed.len()));
        out.insert(
            "removed_mass_kg".into(),
            json!(sys.removed.iter().fold(0.0, |m, r| m + r.mass)),
        );
        out.insert("broken_bonds".into(), json!(sys.breaks.len()));
        out.insert(
            "kinetic_energy_j".into(),
            json!(sys.particles.kinetic_energy()),
        );
        Ok(out)
    }
}

fn d_dtf() -> f64 {
    0.2
}
