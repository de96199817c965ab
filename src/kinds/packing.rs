//! `kind = "packing"`: generate a random sample, compact it between servo walls to a
//! confining stress, bond the touching pairs; write particles, bonds, contacts and
//! walls to `results.h5`, the spheres to `spheres.csv` (readable by the
//! `permeability` kind) and a LAMMPS data file (`atom_style sphere`). A
//! [`crate::Simulation`] of it starts from the finished packing and steps it between
//! its fixed walls.

use std::fmt::Write as _;
use std::sync::atomic::Ordering;

use dem::DemSystem;
use serde::Deserialize;
use serde_json::{Map, Value, json};

use super::{Build, Guards, Kind, Model, Observation, Schedule, StepLimit};
use crate::case::{Context, Derived, MaterialSection, SampleSection};
use crate::driver::RunStats;
use crate::engine::Engine;
use crate::error::{CaseError, RunError};
use crate::output::{OutputDir, ResultsFile, io_err, write_atomic, write_dem_state};
use crate::units::Units;

/// Confinements of `compaction.confinement`.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ConfinementName {
    /// All six walls.
    #[default]
    Isotropic,
    /// The walls normal to y and z.
    Lateral,
    /// The upper x wall only; the y and z walls stay where `sample.box` puts them (a
    /// sample that fills a given cross-section, e.g. for `preparation.from` of a
    /// sand-production case).
    Axial,
}

/// `[compaction]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompactionSection {
    /// Target confining stress (Pa).
    pub stress: f64,
    /// `"isotropic"` (default), `"lateral"` or `"axial"`.
    #[serde(default)]
    pub confinement: ConfinementName,
    /// Relative stress tolerance; 0.01.
    #[serde(default = "d_tol")]
    pub tolerance: f64,
    /// Step as a fraction of the Rayleigh step; 0.2.
    #[serde(default = "d_dtf")]
    pub dt_fraction: f64,
    /// Limit on compaction steps; 500 000.
    #[serde(default = "d_max")]
    pub max_steps: u64,
}
fn d_tol() -> f64 {
    0.01
}
fn d_dtf() -> f64 {
    0.2
}
fn d_max() -> u64 {
    500_000
}

/// `[bonds]`: cement every touching pair after compaction.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BondsSection {
    /// Tensile strength σ_max (Pa), the cementation strength.
    pub tensile_strength: f64,
    /// Shear strength (Pa); = tensile_strength.
    pub shear_strength: Option<f64>,
    /// Bond modulus E_b (Pa); = material.young.
    pub modulus: Option<f64>,
    /// k_n^b / k_s^b; 2.5.
    #[serde(default = "d_ratio")]
    pub stiffness_ratio: f64,
    /// Bond radius multiplier λ; 1.
    #[serde(default = "d_one")]
    pub radius_multiplier: f64,
    /// Restitution of the bonds' dashpots, in (0, 1]; the grains' (the material's)
    /// restitution by default. 1: undamped bonds.
    pub restitution: Option<f64>,
    /// Pairs closer than r₁ + r₂ + gap are bonded (m); 1e-3 × radius_min by default.
    pub gap: Option<f64>,
    /// "contact" (the bond replaces the pair's contact; the default) or "parallel"
    /// (the bond acts beside the frictional contact).
    #[serde(default)]
    pub model: dem::BondModel,
}
fn d_ratio() -> f64 {
    2.5
}

/// The checks of a compaction written under `[section]`: a relative stress tolerance
/// in (0, 0.5) and a step of at most 0.3 Rayleigh steps.
pub(crate) fn validate_compaction(
    ctx: &Context,
    section: &str,
    tolerance: f64,
    dt_fraction: f64,
) -> Result<(), CaseError> {
    if !(tolerance > 0.0 && tolerance < 0.5) {
        return Err(ctx.invalid(
            &format!("{section}.tolerance"),
            tolerance.to_string(),
            "must be in (0, 0.5)".into(),
        ));
    }
    if !(dt_fraction > 0.0 && dt_fraction <= 0.3) {
        return Err(ctx.invalid(
            &format!("{section}.dt_fraction"),
            dt_fraction.to_string(),
            "must be in (0, 0.3]: the step is this fraction of the Rayleigh step".into(),
        ));
    }
    Ok(())
}

impl BondsSection {
    /// The bond parameters, with `default_modulus` when `modulus` is not given.
    pub(crate) fn params(&self, default_modulus: f64) -> dem::BondParams {
        dem::BondParams {
            tensile_strength: self.tensile_strength,
            shear_strength: self.shear_strength.unwrap_or(self.tensile_strength),
            modulus: self.modulus.unwrap_or(default_modulus),
            stiffness_ratio: self.stiffness_ratio,
            radius_multiplier: self.radius_multiplier,
            restitution: self.restitution,
            model: self.model,
        }
    }

    /// A positive strength and, when given, a positive modulus.
    pub(crate) fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        if !(self.tensile_strength > 0.0) {
            return Err(ctx.invalid(
                "bonds.tensile_strength",
                self.tensile_strength.to_string(),
                "must be positive (Pa)".into(),
            ));
        }
        if let Some(m) = self.modulus
            && !(m > 0.0)
        {
            return Err(ctx.invalid(
                "bonds.modulus",
                m.to_string(),
                "must be positive (Pa)".into(),
            ));
        }
        if let Some(e) = self.restitution
            && !(e > 0.0 && e <= 1.0)
        {
            return Err(ctx.invalid(
                "bonds.restitution",
                e.to_string(),
                "must be in (0, 1]: 1 leaves the bonds undamped".into(),
            ));
        }
        Ok(())
    }
}
fn d_one() -> f64 {
    1.0
}

/// A packing case file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PackingCase {
    /// `"packing"`.
    pub kind: String,
    /// The spheres' material.
    #[serde(default)]
    pub material: MaterialSection,
    /// The random sample.
    pub sample: SampleSection,
    /// The compaction.
    pub compaction: CompactionSection,
    /// Bonds (none when absent).
    pub bonds: Option<BondsSection>,
    /// ParaView files of the packing (`snapshots.paraview`; docs/paraview.md).
    #[serde(default)]
    pub snapshots: crate::snapshots::SnapshotSection,
    /// When the run saves its state (`[checkpoint]`, read by [`crate::Case`]).
    #[serde(default)]
    pub checkpoint: crate::case::CheckpointSection,
}

impl PackingCase {
    fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        self.material.validate(ctx)?;
        self.sample.validate(ctx)?;
        self.snapshots.validate(ctx, &[])?;
        let c = &self.compaction;
        if !(c.stress > 0.0) {
            return Err(ctx.invalid(
                "compaction.stress",
                c.stress.to_string(),
                "must be a positive stress (Pa)".into(),
            ));
        }
        validate_compaction(ctx, "compaction", c.tolerance, c.dt_fraction)?;
        if let Some(b) = &self.bonds {
            b.validate(ctx)?;
        }
        Ok(())
    }

    /// The packing specification.
    pub fn spec(&self) -> dem::PackingSpec {
        let s = &self.sample;
        dem::PackingSpec {
            count: s.count,
            radii: s.radii(),
            box_size: dem::math::Vec3::from(s.box_size),
            origin: dem::math::Vec3::zeros(),
            hole: None,
            material: self.material.material(),
            seed: s.seed,
            stress: self.compaction.stress,
            confinement: match self.compaction.confinement {
                ConfinementName::Isotropic => dem::Confinement::Isotropic,
                ConfinementName::Lateral => dem::Confinement::Lateral,
                ConfinementName::Axial => {
                    dem::Confinement::Walls([false, true, false, false, false, false])
                }
            },
            stress_tolerance: self.compaction.tolerance,
            volume_tolerance: 1e-5,
            kinetic_tolerance: 1e-3,
            dt_fraction: self.compaction.dt_fraction,
            max_steps: self.compaction.max_steps,
            bonds: self.bonds.as_ref().map(|b| {
                (
                    b.params(self.material.young),
                    b.gap.unwrap_or(1e-3 * s.radius_min),
                )
            }),
        }
    }

    /// The table of `lbdem check`.
    fn derived_table(&self) -> Derived {
        let m = self.material.material();
        let dt_r = dem::rayleigh_time_step(self.sample.radius_min, &m);
        let mut d = Derived::default();
        d.push("spheres", None, Some(self.sample.count as f64));
        d.push(
            "Rayleigh time step (smallest sphere)",
            Some((dt_r, "s")),
            None,
        );
        d.push(
            "DEM time step",
            Some((self.compaction.dt_fraction * dt_r, "s")),
            None,
        );
        let v_s = self.sample.count as f64 * 4.0 / 3.0
            * std::f64::consts::PI
            * (0.5 * (self.sample.radius_min + self.sample.radius_max)).powi(3);
        d.push(
            "initial solid fraction (mean radius)",
            None,
            Some(v_s / self.sample.box_size.iter().product::<f64>()),
        );
        d.push(
            "target confining stress",
            Some((self.compaction.stress, "Pa")),
            None,
        );
        d.push(
            "estimated memory",
            Some((self.sample.count as f64 * 2000.0 / 1e6, "MB")),
            None,
        );
        d
    }
}

impl Kind for PackingCase {
    const NAME: &'static str = "packing";
    type Setup = ();

    fn setup(&self, ctx: &Context) -> Result<(), CaseError> {
        self.validate(ctx)
    }

    fn derived(&self, _: &()) -> Derived {
        self.derived_table()
    }

    fn step_limit(&self, _: &(), steps: u64) -> Vec<StepLimit> {
        StepLimit::int_at_most("compaction.max_steps", self.compaction.max_steps, steps)
            .into_iter()
            .collect()
    }

    /// Generates the packing (compaction and bonding), reporting the compaction's
    /// steps to `env.progress` and giving up when `env.stop` is set.
    fn build(&self, _: &(), env: &Build) -> Result<Box<dyn Model>, RunError> {
        let spec = self.spec();
        env.progress.set_length(spec.max_steps);
        let mut interrupted = false;
        let packing = dem::generate_packing_observed(&spec, env.pool.cloned(), |steps| {
            env.progress.update(steps, "compacting".into());
            interrupted = env.stop.load(Ordering::Relaxed);
            !interrupted
        })?;
        Ok(Box::new(PackingModel {
            case: self.clone(),
            packing,
            interrupted,
        }))
    }
}

/// A generated packing.
struct PackingModel {
    case: PackingCase,
    packing: dem::Packing,
    /// The compaction was stopped.
    interrupted: bool,
}

impl Model for PackingModel {
    fn engine(&self) -> &dyn Engine {
        &self.packing.system
    }
    fn engine_mut(&mut self) -> &mut dyn Engine {
        &mut self.packing.system
    }
    fn units(&self) -> Option<&Units> {
        None
    }
    fn results_units(&self) -> Units {
        Units {
            dx: 0.0,
            dt: self.packing.system.params.dt,
            rho: self.case.material.density,
        }
    }
    fn guards(&self) -> Guards {
        Guards::particles("reduce compaction.dt_fraction")
    }
    /// The run is the generation: no steps after it.
    fn schedule(&self) -> Schedule {
        Schedule {
            max_steps: 0,
            check_interval: 1,
            tolerance: None,
            per_step: false,
            record_initial: false,
            snapshots: false,
        }
    }
    fn observe(&mut self, _: Option<&lbm::FluidSums>, _: u64) -> Result<Observation, RunError> {
        Ok(Observation::default())
    }
    fn finish(
        &mut self,
        results: &ResultsFile,
        out: &OutputDir,
        _: &RunStats,
    ) -> Result<Map<String, Value>, RunError> {
        let (case, packing) = (&self.case, &self.packing);
        let sys = &packing.system;
        write_dem_state(results, "", sys)?;
        write_spheres_csv(&out.file("spheres.csv"), sys)?;
        write_lammps_data(&out.file("lammps.data"), sys)?;
        crate::snapshots::Recorder::new(&case.snapshots).paraview_frame(
            out.path(),
            packing.steps,
            sys.time,
            sys,
        )?;
        let lo = sys.walls[0]
            .point
            .x
            .min(sys.walls[2].point.y)
            .min(sys.walls[4].point.z);
        let ext = [
            sys.walls[1].point.x - sys.walls[0].point.x,
            sys.walls[3].point.y - sys.walls[2].point.y,
            sys.walls[5].point.z - sys.walls[4].point.z,
        ];
        let mut m = Map::new();
        m.insert("particle_count".into(), json!(sys.particles.len()));
        m.insert("porosity".into(), json!(packing.porosity));
        m.insert("coordination_number".into(), json!(packing.coordination));
        m.insert("bond_count".into(), json!(packing.bonds));
        m.insert("settled".into(), json!(packing.settled));
        m.insert("interrupted".into(), json!(self.interrupted));
        m.insert("steps".into(), json!(packing.steps));
        m.insert(
            "rayleigh_time_step_s".into(),
            json!(sys.rayleigh_time_step()),
        );
        m.insert("box_x_m".into(), json!(ext[0]));
        m.insert("box_y_m".into(), json!(ext[1]));
        m.insert("box_z_m".into(), json!(ext[2]));
        m.insert("box_min_m".into(), json!(lo));
        // The mean over the faces of the servo-controlled axes is what the target is
        // compared with (a servo drives one face of an axis, the facing one carries the
        // same load; the x walls of a "lateral" compaction, and the y and z walls of an
        // "axial" one, are fixed and carry what they carry).
        let servo = case.spec().confinement.servo_walls();
        let servo: [bool; 6] = std::array::from_fn(|w| servo[w & !1] || servo[w | 1]);
        let controlled: Vec<f64> = packing
            .wall_stress
            .iter()
            .zip(servo)
            .filter_map(|(&s, on)| on.then_some(s))
            .collect();
        let mean_stress = controlled.iter().sum::<f64>() / controlled.len().max(1) as f64;
        m.insert("mean_wall_stress_pa".into(), json!(mean_stress));
        m.insert("wall_stress_pa".into(), json!(packing.wall_stress));
        m.insert(
            "confined_walls".into(),
            json!(
                WALL_NAMES
                    .iter()
                    .zip(servo)
                    .filter_map(|(n, on)| on.then_some(*n))
                    .collect::<Vec<_>>()
            ),
        );
        m.insert("target_stress_pa".into(), json!(case.compaction.stress));
        if !packing.settled {
            eprintln!(
                "warning: the packing did not settle within compaction.max_steps = {} (stress within {} and the motion died down); results are written as they are",
                case.compaction.max_steps, case.compaction.tolerance
            );
        }
        Ok(m)
    }
}

/// The six walls of a packing's box, in the order of `/walls` and `wall_stress_pa`.
const WALL_NAMES: [&str; 6] = ["x_min", "x_max", "y_min", "y_max", "z_min", "z_max"];

/// The spheres as `x,y,z,r` (m), the `permeability` kind's structure file.
pub(crate) fn write_spheres_csv(path: &std::path::Path, sys: &DemSystem) -> Result<(), RunError> {
    let mut s = String::from("x,y,z,r\n");
    let p = &sys.particles;
    for i in 0..p.len() {
        let x = p.position[i];
        let _ = writeln!(s, "{:.9e},{:.9e},{:.9e},{:.9e}", x.x, x.y, x.z, p.radius[i]);
    }
    write_atomic(path, s.as_bytes())
}

fn write_lammps_data(path: &std::path::Path, sys: &DemSystem) -> Result<(), RunError> {
    let text = crate::output::lammps_data(sys)
        .ok_or_else(|| io_err(path, "a LAMMPS box needs the six walls of a packing"))?;
    write_atomic(path, text.as_bytes())
}
