//! `kind = "settling_sphere"`: a sphere settling in fluid between two walls (the
//! paper's Sec. 2.4, against Faxén's wall-corrected Stokes drag) or in a closed box
//! (the classic settling experiments), through the PSM coupling
//! ([`coupling::CoupledSystem`]).

use coupling::{CoupledSystem, Coupler, CouplerParams};
use dem::math::Vec3;
use dem::{DemParams, DemSystem, Particles, Wall};
use lbm::{Face, Geometry, Node};
use serde::Deserialize;
use serde_json::{Map, Value, json};

use super::{Build, Guards, Kind, Model, Observation, Schedule, StepLimit};
use crate::case::{
    Context, CouplingSection, Derived, FluidSection, LatticeSection, MaterialSection, cells,
    default_check_interval, default_max_steps, default_tolerance, positive, run_step_limit,
    validate_run_control,
};
use crate::driver::{RunStats, finite_or_null, lattice_solver, write_fluid};
use crate::engine::Engine;
use crate::error::{CaseError, RunError};
use crate::output::{OutputDir, ResultsFile, write_dem_state};
use crate::reference;
use crate::units::Units;

/// Where the sphere starts between the walls.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Placement {
    /// Mid-plane of the gap (`l` = half the gap): Faxén's mid-plane correction.
    #[default]
    Mid,
    /// Quarter plane (`l` = a quarter of the gap, the far wall at `3l`): the paper's
    /// Eq. 26.
    Quarter,
}

/// The walls of a settling case.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Enclosure {
    /// Two bounce-back walls normal to x; periodic in y and z (Sec. 2.4).
    #[default]
    Gap,
    /// A closed box: walls on all six faces (the settling experiments).
    Box,
}

/// `[domain]` of a settling case.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettlingDomain {
    /// Fluid size `[x, y, z]` (m), whole cells; x is across the walls of a gap.
    pub size: [f64; 3],
    /// `"gap"` (default) or `"box"`.
    #[serde(default)]
    pub walls: Enclosure,
    /// Gravitational acceleration (m/s²); `[0, 0, −9.81]`.
    #[serde(default = "d_gravity")]
    pub gravity: [f64; 3],
}

fn d_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// `[sphere]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereSection {
    /// Diameter (m).
    pub diameter: f64,
    /// `"mid"` (default) or `"quarter"`: x position in a gap (y, z at the centre).
    #[serde(default)]
    pub placement: Placement,
    /// Start position (m), overriding `placement`; required in a box.
    pub position: Option<[f64; 3]>,
}

/// `[run]` of a settling case.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettlingRun {
    /// Step cap; 200 000.
    #[serde(default = "default_max_steps")]
    pub max_steps: u64,
    /// Lattice steps between samples and convergence checks; 100.
    #[serde(default = "default_check_interval")]
    pub check_interval: u64,
    /// Terminal when the velocity changes by less than this (relative) per step; 1e-6.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Simulated time (s); without it a gap runs to terminal velocity, a box until the
    /// sphere rests on the floor.
    pub duration: Option<f64>,
    /// Largest memory the run may take (bytes); the memory available when absent.
    #[serde(default)]
    pub max_memory: Option<f64>,
}

impl Default for SettlingRun {
    fn default() -> Self {
        Self {
            max_steps: default_max_steps(),
            check_interval: default_check_interval(),
            tolerance: default_tolerance(),
            duration: None,
            max_memory: None,
        }
    }
}

/// A settling-sphere case file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettlingSphereCase {
    /// `"settling_sphere"`.
    pub kind: String,
    /// The fluid.
    #[serde(default)]
    pub fluid: FluidSection,
    /// Resolution and collision.
    pub lattice: LatticeSection,
    /// Box and gravity.
    pub domain: SettlingDomain,
    /// The sphere.
    pub sphere: SphereSection,
    /// Its material (density 2650 kg/m³ by default).
    #[serde(default)]
    pub material: MaterialSection,
    /// Coupling settings.
    #[serde(default)]
    pub coupling: CouplingSection,
    /// Run control.
    #[serde(default)]
    pub run: SettlingRun,
    /// ParaView files of the final state (`snapshots.paraview`; docs/paraview.md).
    #[serde(default)]
    pub snapshots: crate::snapshots::SnapshotSection,
    /// When the run saves its state (`[checkpoint]`, read by [`crate::Case`]).
    #[serde(default)]
    pub checkpoint: crate::case::CheckpointSection,
}

/// Everything a settling run needs, derived from the case.
#[derive(Clone, Debug)]
pub struct SettlingSetup {
    /// Lattice size including wall layers.
    pub dims: [usize; 3],
    /// Fluid cells `[x, y, z]`.
    pub fluid_cells: [usize; 3],
    /// Units.
    pub units: Units,
    /// SI position of node (0, 0, 0).
    pub origin: [f64; 3],
    /// Start position (m).
    pub start: [f64; 3],
    /// Cells per diameter.
    pub cells_per_diameter: f64,
    /// Estimated terminal speed (m/s), Schiller–Naumann drag without walls.
    pub estimated_speed: f64,
    /// DEM sub-steps per lattice step.
    pub substeps: u32,
    /// Rayleigh step of the sphere (s).
    pub rayleigh_dt: f64,
    /// Distance to the nearer wall and the Faxén placement, in a gap.
    pub wall_distance: Option<f64>,
}

/// Terminal speed of a sphere of diameter `d` (m) and density `rho_p` in a fluid of
/// density `rho_f` and viscosity `nu` under gravity `g`, with the Schiller–Naumann drag
/// `C_D = 24/Re (1 + 0.15 Re^0.687)` (unbounded fluid; an upper bound between walls).
pub fn schiller_naumann_speed(d: f64, rho_p: f64, rho_f: f64, nu: f64, g: f64) -> f64 {
    let stokes = (rho_p - rho_f).abs() * g * d * d / (18.0 * rho_f * nu);
    let mut v = stokes;
    for _ in 0..200 {
        let re = v * d / nu;
        v = stokes / (1.0 + 0.15 * re.powf(0.687));
    }
    v
}

impl SettlingSphereCase {
    fn validate(&self, ctx: &Context) -> Result<SettlingSetup, CaseError> {
        self.snapshots.validate(ctx, &[])?;
        self.fluid.validate(ctx)?;
        self.lattice.validate(ctx)?;
        self.material.validate(ctx)?;
        self.coupling.validate(ctx)?;
        validate_run_control(
            ctx,
            self.run.max_steps,
            self.run.check_interval,
            self.run.tolerance,
        )?;
        if let Some(t) = self.run.duration {
            positive(ctx, "run.duration", t, "s")?;
        }
        self.setup_checked(ctx)
    }

    fn setup_checked(&self, ctx: &Context) -> Result<SettlingSetup, CaseError> {
        let dx = self.lattice.dx;
        let d = self.sphere.diameter;
        positive(ctx, "sphere.diameter", d, "m")?;
        let keys = ["domain.size", "domain.size", "domain.size"];
        let mut n = [0usize; 3];
        for a in 0..3 {
            n[a] = cells(ctx, keys[a], self.domain.size[a], dx, 4)?;
        }
        let cpd = d / dx;
        if cpd < 3.0 {
            return Err(ctx.invalid(
                "sphere.diameter",
                d.to_string(),
                format!(
                    "spans {cpd:.2} lattice spacings; at least 3 are needed (refine lattice.dx)"
                ),
            ));
        }
        let boxed = self.domain.walls == Enclosure::Box;
        let wall = [true, boxed, boxed];
        let dims = [0, 1, 2].map(|a| n[a] + if wall[a] { 2 } else { 0 });
        crate::case::lattice_fits(ctx, "lattice.dx", dx, dims)?;
        let origin = [0, 1, 2].map(|a| if wall[a] { -0.5 * dx } else { 0.5 * dx });
        let l = self.domain.size;
        let start = match (self.sphere.position, self.domain.walls) {
            (Some(p), _) => p,
            (None, Enclosure::Box) => {
                return Err(ctx.invalid(
                    "sphere.position",
                    "(missing)".into(),
                    "a closed box needs the start position [x, y, z] (m)".into(),
                ));
            }
            (None, Enclosure::Gap) => {
                let x = match self.sphere.placement {
                    Placement::Mid => 0.5 * l[0],
                    Placement::Quarter => 0.25 * l[0],
                };
                [x, 0.5 * l[1], 0.5 * l[2]]
            }
        };
        let r = 0.5 * d;
        for a in 0..3 {
            if wall[a] && !(start[a] - r > 0.0 && start[a] + r < l[a]) {
                return Err(ctx.invalid(
                    "sphere.position",
                    format!("{start:?}"),
                    format!("the sphere (radius {r} m) must lie inside the walls, 0 < x ± r < size on axis {a}"),
                ));
            }
        }
        let nu = self.fluid.nu();
        let units = Units::from_viscosity(dx, self.lattice.tau, nu, self.fluid.density);
        let g = (self.domain.gravity.iter().map(|v| v * v).sum::<f64>()).sqrt();
        let speed = schiller_naumann_speed(d, self.material.density, self.fluid.density, nu, g);
        let per_step = units.velocity_to_lattice(speed);
        let mach = per_step * 3f64.sqrt();
        if mach > self.lattice.max_mach {
            return Err(ctx.invalid(
                "lattice.tau",
                self.lattice.tau.to_string(),
                format!(
                    "the estimated terminal speed {speed:.3e} m/s is lattice Mach {mach:.3} > lattice.max_mach = {}; lower lattice.tau or refine lattice.dx (the lattice speed is v (τ − ½) Δx / (3ν))",
                    self.lattice.max_mach
                ),
            ));
        }
        if per_step > self.coupling.max_displacement {
            return Err(ctx.invalid(
                "lattice.dx",
                dx.to_string(),
                format!(
                    "the sphere would move {per_step:.3} Δx per lattice step at its estimated terminal speed (limit coupling.max_displacement = {})",
                    self.coupling.max_displacement
                ),
            ));
        }
        let m = self.material.material();
        let rayleigh_dt = dem::rayleigh_time_step(r, &m);
        let substeps = self
            .coupling
            .substeps
            .unwrap_or_else(|| coupling::CoupledSystem::substeps_for(units.dt, rayleigh_dt, 0.2));
        self.coupling
            .check_substeps(ctx, substeps, units.dt, rayleigh_dt)?;
        if substeps > 100_000 {
            return Err(ctx.invalid(
                "material.young",
                self.material.young.to_string(),
                format!(
                    "needs {substeps} DEM steps per lattice step (Rayleigh step {rayleigh_dt:.3e} s against Δt = {:.3e} s); a softer material (smaller material.young) keeps the contact physics and costs less",
                    units.dt
                ),
            ));
        }
        let wall_distance = (!boxed).then(|| start[0].min(l[0] - start[0]));
        Ok(SettlingSetup {
            dims,
            fluid_cells: n,
            units,
            origin,
            start,
            cells_per_diameter: cpd,
            estimated_speed: speed,
            substeps,
            rayleigh_dt,
            wall_distance,
        })
    }

    /// The table `lbdem check` prints.
    fn derived_table(&self, s: &SettlingSetup) -> Derived {
        let mut d = Derived::default();
        d.lattice_rows(&s.units, &self.lattice, self.fluid.nu(), s.dims);
        let nu = self.fluid.nu();
        let dd = self.sphere.diameter;
        d.push("cells per diameter", None, Some(s.cells_per_diameter));
        d.push(
            "estimated terminal speed (Schiller–Naumann)",
            Some((s.estimated_speed, "m/s")),
            Some(s.units.velocity_to_lattice(s.estimated_speed)),
        );
        d.push(
            "estimated Reynolds number",
            None,
            Some(s.estimated_speed * dd / nu),
        );
        d.push(
            "lattice Mach number (estimate)",
            None,
            Some(s.units.velocity_to_lattice(s.estimated_speed) * 3f64.sqrt()),
        );
        let tau_p = self.material.density * dd * dd / (18.0 * self.fluid.density * nu);
        d.push("particle relaxation time", Some((tau_p, "s")), None);
        d.push(
            "Stokes number (τ_p v / d)",
            None,
            Some(tau_p * s.estimated_speed / dd),
        );
        d.push("Rayleigh time step", Some((s.rayleigh_dt, "s")), None);
        d.push(
            "DEM sub-steps per lattice step",
            None,
            Some(s.substeps as f64),
        );
        d.push(
            "DEM time step",
            Some((s.units.dt / s.substeps as f64, "s")),
            None,
        );
        d
    }
}

impl Kind for SettlingSphereCase {
    const NAME: &'static str = "settling_sphere";
    type Setup = SettlingSetup;

    fn setup(&self, ctx: &Context) -> Result<SettlingSetup, CaseError> {
        self.validate(ctx)
    }

    fn derived(&self, setup: &SettlingSetup) -> Derived {
        self.derived_table(setup)
    }

    fn step_limit(&self, _: &SettlingSetup, steps: u64) -> Vec<StepLimit> {
        run_step_limit(self.run.max_steps, self.run.check_interval, steps)
    }

    fn build(&self, s: &SettlingSetup, env: &Build) -> Result<Box<dyn Model>, RunError> {
        let boxed = self.domain.walls == Enclosure::Box;
        let [nx, ny, nz] = s.dims;
        let mut g = Geometry::new(nx, ny, nz);
        g.set_face(Face::XMin, |_, _| Node::Wall);
        g.set_face(Face::XMax, |_, _| Node::Wall);
        if boxed {
            for f in [Face::YMin, Face::YMax, Face::ZMin, Face::ZMax] {
                g.set_face(f, |_, _| Node::Wall);
            }
        }
        let solver = lattice_solver(g, &self.lattice, 0.0, env.pool)?;
        let r = 0.5 * self.sphere.diameter;
        let material = self.material.material();
        let mut particles = Particles::new();
        particles.add(Vec3::from(s.start), r, material.density, 0);
        let l = self.domain.size;
        let mut walls = vec![
            Wall::new(Vec3::zeros(), Vec3::x(), material),
            Wall::new(Vec3::new(l[0], 0.0, 0.0), -Vec3::x(), material),
        ];
        if boxed {
            walls.push(Wall::new(Vec3::zeros(), Vec3::y(), material));
            walls.push(Wall::new(Vec3::new(0.0, l[1], 0.0), -Vec3::y(), material));
            walls.push(Wall::new(Vec3::zeros(), Vec3::z(), material));
            walls.push(Wall::new(Vec3::new(0.0, 0.0, l[2]), -Vec3::z(), material));
        }
        let dem_params = DemParams {
            dt: s.units.dt / s.substeps as f64,
            gravity: Vec3::from(self.domain.gravity),
            fluid_density: self.fluid.density,
            ..DemParams::default()
        };
        let mut dem = DemSystem::new(particles, vec![material], walls, dem_params)?;
        if let Some(pool) = env.pool {
            dem = dem.with_pool(pool.clone());
        }
        let coupler = Coupler::new(
            s.dims,
            s.units,
            self.lattice.tau,
            CouplerParams {
                weighting: self.coupling.weighting(),
                surface_point: self.coupling.surface_point(),
                depth: self.coupling.depth,
                map_grid: self.coupling.map_grid(0.0),
                periodic: [false, !boxed, !boxed],
                origin: s.origin,
            },
        );
        let mut sys = CoupledSystem::new(solver, dem, coupler, s.substeps)?;
        if let Some(pool) = env.pool {
            sys = sys.with_pool(pool.clone());
        }
        sys.max_displacement = self.coupling.max_displacement;
        sys.force_relaxation = self.coupling.force_relaxation(0.0);
        let placement = (!boxed && self.sphere.position.is_none()).then_some(self.sphere.placement);
        let correction = placement.map(|p| {
            let l = s.wall_distance.unwrap_or(f64::INFINITY);
            match p {
                Placement::Mid => reference::faxen_mid_plane(r / l),
                Placement::Quarter => reference::faxen_quarter_plane(r / l),
            }
        });
        Ok(Box::new(SettlingModel {
            case: self.clone(),
            setup: s.clone(),
            sys,
            placement,
            correction,
            track: Track::default(),
        }))
    }
}

/// What a settling run accumulates between checks.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
struct Track {
    max_speed: f64,
    drag: f64,
    analytic: f64,
    ratio: f64,
    cumulative: f64,
    samples: usize,
    settled: bool,
}

impl Default for Track {
    fn default() -> Self {
        Self {
            max_speed: 0.0,
            drag: 0.0,
            analytic: f64::NAN,
            ratio: f64::NAN,
            cumulative: 0.0,
            samples: 0,
            settled: false,
        }
    }
}

/// A settling sphere being run.
struct SettlingModel {
    case: SettlingSphereCase,
    setup: SettlingSetup,
    sys: CoupledSystem,
    /// The Faxén placement in a gap (`None`: a box or a given position).
    placement: Option<Placement>,
    /// Faxén's denominator for that placement.
    correction: Option<f64>,
    track: Track,
}

impl SettlingModel {
    fn boxed(&self) -> bool {
        self.case.domain.walls == Enclosure::Box
    }

    /// Position, velocity and hydrodynamic force of the sphere.
    fn sample(&self) -> (Vec3, Vec3, Vec3) {
        let p = &self.sys.dem.particles;
        let f = self
            .sys
            .hydro_force
            .first()
            .copied()
            .unwrap_or_else(Vec3::zeros);
        (p.position[0], p.velocity[0], f)
    }
}

impl Model for SettlingModel {
    fn engine(&self) -> &dyn Engine {
        &self.sys
    }
    fn engine_mut(&mut self) -> &mut dyn Engine {
        &mut self.sys
    }
    fn units(&self) -> Option<&Units> {
        Some(&self.setup.units)
    }
    fn guards(&self) -> Guards {
        Guards {
            max_mach: self.case.lattice.max_mach,
            unstable_fix: "raise lattice.tau or refine lattice.dx".into(),
            mach_fix: "lower lattice.tau or refine lattice.dx".into(),
            particle_fix: "raise coupling.substeps or lower material.young".into(),
            max_overlap: super::MAX_OVERLAP,
        }
    }
    /// To terminal velocity in a gap, to rest on the floor in a box, or for
    /// `run.duration`; the relative change of the speed is per step.
    fn schedule(&self) -> Schedule {
        let run = &self.case.run;
        let max_steps = match run.duration {
            Some(t) => ((t / self.setup.units.dt).ceil() as u64).min(run.max_steps),
            None => run.max_steps,
        };
        Schedule {
            max_steps,
            check_interval: run.check_interval.min(max_steps),
            tolerance: (run.duration.is_none() && !self.boxed()).then_some(run.tolerance),
            per_step: true,
            record_initial: false,
            snapshots: false,
        }
    }
    fn extra_state(&self) -> Vec<u8> {
        crate::checkpoint::encode(&self.track)
    }
    fn restore_extra(&mut self, bytes: &[u8]) -> Result<(), RunError> {
        self.track = crate::checkpoint::decode(bytes)?;
        Ok(())
    }
    fn observe(&mut self, _: Option<&lbm::FluidSums>, _: u64) -> Result<Observation, RunError> {
        let case = &self.case;
        let r = 0.5 * case.sphere.diameter;
        let nu = case.fluid.nu();
        let mu = nu * case.fluid.density;
        let gdir = Vec3::from(case.domain.gravity).normalize();
        let (x, v, f) = self.sample();
        let t = &mut self.track;
        let speed = v.norm();
        t.max_speed = t.max_speed.max(speed);
        // Drag: the hydrodynamic force against the motion.
        t.drag = if speed > 0.0 { -f.dot(&v) / speed } else { 0.0 };
        let stokes = reference::stokes_drag(mu, r, speed);
        t.analytic = self.correction.map_or(stokes, |c| stokes / c);
        t.ratio = if t.analytic > 0.0 {
            t.drag / t.analytic
        } else {
            f64::NAN
        };
        if t.ratio.is_finite() {
            t.cumulative += (t.ratio - 1.0).abs();
            t.samples += 1;
        }
        let re = speed * case.sphere.diameter / nu;
        // In a box without a duration: done once the sphere rests on the floor.
        let dx = self.setup.units.dx;
        let boxed = case.domain.walls == Enclosure::Box;
        t.settled = boxed
            && case.run.duration.is_none()
            && t.max_speed > 0.0
            && speed < 0.01 * t.max_speed
            && x.z - r < 2.0 * dx;
        Ok(Observation {
            more_rows: Vec::new(),
            row: vec![
                ("position_x_m", x.x),
                ("position_y_m", x.y),
                ("position_z_m", x.z),
                ("velocity_x_m_s", v.x),
                ("velocity_y_m_s", v.y),
                ("velocity_z_m_s", v.z),
                ("settling_velocity_m_s", v.dot(&gdir)),
                ("drag_n", t.drag),
                ("drag_analytic_n", t.analytic),
                (
                    "drag_ratio",
                    if t.ratio.is_finite() { t.ratio } else { 0.0 },
                ),
                ("reynolds_number", re),
            ],
            monitor: Some(speed),
            message: format!("v = {speed:.3e} m/s"),
            done: t.settled,
        })
    }
    fn finish(
        &mut self,
        results: &ResultsFile,
        out: &OutputDir,
        _: &RunStats,
    ) -> Result<Map<String, Value>, RunError> {
        let (case, s, sys, t) = (&self.case, &self.setup, &self.sys, self.track);
        write_fluid(results, &sys.lbm, &s.units)?;
        let gamma = sys.coupler.solid_fraction_field();
        results.write_field("fluid", "solid_fraction", s.dims, &gamma)?;
        let mut recorder = crate::snapshots::Recorder::new(&case.snapshots);
        if recorder.paraview {
            let step = sys.steps();
            let time = self.time();
            recorder.paraview_frame(out.path(), step, time, &sys.dem)?;
            let fields = crate::snapshots::FluidFields::of(&sys.lbm, &s.units, Some(&gamma));
            let name = crate::snapshots::snapshot_name(step);
            let origin = sys.coupler.params().origin;
            recorder.write_fluid(out.path(), &name, time, s.dims, origin, s.units.dx, &fields)?;
        }
        write_dem_state(results, "", &sys.dem)?;
        let (x, v, _) = self.sample();
        let speed = v.norm();
        let r = 0.5 * case.sphere.diameter;
        let nu = case.fluid.nu();
        let wall_l = s.wall_distance.unwrap_or(f64::INFINITY);
        let mut m = Map::new();
        m.insert("settled".into(), json!(t.settled));
        m.insert(
            "walls".into(),
            json!(if self.boxed() { "box" } else { "gap" }),
        );
        m.insert(
            "placement".into(),
            json!(match self.placement {
                Some(Placement::Mid) => "mid",
                Some(Placement::Quarter) => "quarter",
                None => "position",
            }),
        );
        m.insert("cells_per_diameter".into(), json!(s.cells_per_diameter));
        m.insert("substeps".into(), json!(s.substeps));
        m.insert("terminal_velocity_m_s".into(), json!(speed));
        m.insert("max_velocity_m_s".into(), json!(t.max_speed));
        m.insert(
            "reynolds_number".into(),
            json!(speed * case.sphere.diameter / nu),
        );
        m.insert("wall_ratio".into(), json!(finite_or_null(r / wall_l)));
        m.insert("drag_n".into(), json!(t.drag));
        m.insert("drag_analytic_n".into(), json!(finite_or_null(t.analytic)));
        m.insert("drag_ratio".into(), json!(finite_or_null(t.ratio)));
        m.insert(
            "drag_error_rel".into(),
            json!(finite_or_null(t.ratio - 1.0)),
        );
        m.insert("cumulative_error".into(), json!(t.cumulative));
        m.insert(
            "mean_error".into(),
            json!(if t.samples > 0 {
                t.cumulative / t.samples as f64
            } else {
                0.0
            }),
        );
        m.insert("error_samples".into(), json!(t.samples));
        m.insert("final_position_m".into(), json!([x.x, x.y, x.z]));
        m.insert("travel_m".into(), json!((x - Vec3::from(s.start)).norm()));
        Ok(m)
    }
}
