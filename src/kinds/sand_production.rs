//! `kind = "sand_production"`: the project's main job (docs/sand_production.md; the
//! paper's Sec. 2.5, docs/model.md §6). A polydisperse sample is generated against the
//! outlet plane, compacted by servo walls to the confining stress, cemented (every
//! touching pair bonded), and then brine is injected through it: a velocity inlet at
//! x = 0, a zero-pressure outlet at x = L, the fluid periodic in y and z. Grains leave
//! only through the circular outlet hole in the middle of the outlet plane; the lateral
//! walls stay servo-controlled at the confining stress. The run records the produced
//! sand, the bonds that break, the sample's porosity and permeability, as it goes.

use std::f64::consts::PI;
use std::sync::atomic::Ordering;

use coupling::{CoupledSystem, Coupler, CouplerParams};
use dem::math::Vec3;
use dem::{Compaction, Confinement, DemSystem, Servo};
use lbm::{Face, Geometry, Node};
use serde::Deserialize;
use serde_json::{Map, Value, json};

use super::packing::{BondsSection, validate_compaction, write_spheres_csv};
use super::{Build, Guards, Kind, Model, Observation, Schedule, StepLimit};
use crate::case::sections::{radius_distribution, validate_material};
use crate::case::{
    CollisionName, Context, CouplingSection, Derived, DistributionName, LatticeSection, cells,
    positive,
};
use crate::driver::{RunStats, lattice_solver, write_fluid, write_fluid_in};
use crate::engine::Engine;
use crate::error::{CaseError, RunError};
use crate::output::{OutputDir, ResultsFile, write_breaks, write_dem_records, write_dem_state};
use crate::snapshots::{FluidFields, Recorder, SnapshotSection};
use crate::units::Units;

/// `[domain]`: the box of the fluid and the sample in it (m).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SandDomain {
    /// Length along the flow, x (m); 0.06.
    #[serde(default = "d_length")]
    pub length: f64,
    /// Width of the square cross-section, y and z (m); 0.02.
    #[serde(default = "d_width")]
    pub width: f64,
    /// Length of the sample against the outlet plane (m); 0.02.
    #[serde(default = "d_sample_length")]
    pub sample_length: f64,
    /// Diameter of the circular outlet hole at the centre of the outlet plane (m);
    /// 0.004.
    #[serde(default = "d_outlet")]
    pub outlet_diameter: f64,
    /// What the fluid meets at the lateral faces y = 0, W and z = 0, W: `"wall"`
    /// (default: a no-slip wall where the grains' lateral walls start, as a sleeve) or
    /// `"periodic"` (the paper's; the two faces' near-wall layers of grains then join
    /// into a free channel one grain wide).
    #[serde(default)]
    pub lateral_fluid: LateralFluid,
}

/// The fluid's lateral boundary (`domain.lateral_fluid`).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum LateralFluid {
    /// No-slip walls at y = 0, W and z = 0, W.
    #[default]
    Wall,
    /// Periodic in y and z.
    Periodic,
}
fn d_length() -> f64 {
    0.06
}
fn d_width() -> f64 {
    0.02
}
fn d_sample_length() -> f64 {
    0.02
}
fn d_outlet() -> f64 {
    0.004
}
impl Default for SandDomain {
    fn default() -> Self {
        Self {
            length: d_length(),
            width: d_width(),
            sample_length: d_sample_length(),
            outlet_diameter: d_outlet(),
            lateral_fluid: LateralFluid::Wall,
        }
    }
}

/// `[fluid]`: brine by default.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrineSection {
    /// Density (kg/m³); 1140.
    #[serde(default = "d_brine_density")]
    pub density: f64,
    /// Dynamic viscosity (Pa s); 1.14e-3.
    #[serde(default = "d_brine_mu")]
    pub dynamic_viscosity: f64,
}
fn d_brine_density() -> f64 {
    1140.0
}
fn d_brine_mu() -> f64 {
    1.14e-3
}
impl Default for BrineSection {
    fn default() -> Self {
        Self {
            density: d_brine_density(),
            dynamic_viscosity: d_brine_mu(),
        }
    }
}
impl BrineSection {
    /// Kinematic viscosity (m²/s).
    pub fn nu(&self) -> f64 {
        self.dynamic_viscosity / self.density
    }
}

/// `[grains]`: the sand's size distribution and material.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrainsSection {
    /// `"uniform"` (default) or `"lognormal"`.
    #[serde(default)]
    pub distribution: DistributionName,
    /// Smallest radius (m); 4.5e-4.
    #[serde(default = "d_rmin")]
    pub radius_min: f64,
    /// Largest radius (m); 5.5e-4.
    #[serde(default = "d_rmax")]
    pub radius_max: f64,
    /// Log-normal median (m).
    pub radius_median: Option<f64>,
    /// Log-normal standard deviation of ln r; 0.2.
    pub radius_sigma: Option<f64>,
    /// Number of grains; by default as many as fill the sample at `solid_fraction`.
    pub count: Option<usize>,
    /// Solid fraction the default count aims at; 0.6.
    #[serde(default = "d_solid_fraction")]
    pub solid_fraction: f64,
    /// Random seed; 1.
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// Density (kg/m³); 2650 (quartz).
    #[serde(default = "d_rho_s")]
    pub density: f64,
    /// Young's modulus (Pa); 1e10 (overlap ≈ 1.7% of the radius at 3 MPa).
    #[serde(default = "d_young")]
    pub young: f64,
    /// Poisson's ratio; 0.3.
    #[serde(default = "d_poisson")]
    pub poisson: f64,
    /// Friction coefficient; 0.45 (the paper's Table 1).
    #[serde(default = "d_friction")]
    pub friction: f64,
    /// Coefficient of restitution; 0.5.
    #[serde(default = "d_restitution")]
    pub restitution: f64,
    /// Rolling-resistance coefficient; 0.
    #[serde(default)]
    pub rolling_friction: f64,
}
fn d_rmin() -> f64 {
    4.5e-4
}
fn d_rmax() -> f64 {
    5.5e-4
}
fn d_solid_fraction() -> f64 {
    0.6
}
fn d_seed() -> u64 {
    1
}
fn d_rho_s() -> f64 {
    2650.0
}
fn d_young() -> f64 {
    1e10
}
fn d_poisson() -> f64 {
    0.3
}
fn d_friction() -> f64 {
    0.45
}
fn d_restitution() -> f64 {
    0.5
}
impl Default for GrainsSection {
    fn default() -> Self {
        Self {
            distribution: DistributionName::Uniform,
            radius_min: d_rmin(),
            radius_max: d_rmax(),
            radius_median: None,
            radius_sigma: None,
            count: None,
            solid_fraction: d_solid_fraction(),
            seed: d_seed(),
            density: d_rho_s(),
            young: d_young(),
            poisson: d_poisson(),
            friction: d_friction(),
            restitution: d_restitution(),
            rolling_friction: 0.0,
        }
    }
}

impl GrainsSection {
    /// The grains' DEM material.
    pub fn material(&self) -> dem::Material {
        dem::Material {
            density: self.density,
            young: self.young,
            poisson: self.poisson,
            friction: self.friction,
            restitution: self.restitution,
            rolling_friction: self.rolling_friction,
        }
    }

    /// The radius distribution.
    pub fn radii(&self) -> dem::RadiusDistribution {
        radius_distribution(
            self.distribution,
            self.radius_min,
            self.radius_max,
            self.radius_median,
            self.radius_sigma,
        )
    }

    /// Mean grain volume (m³) of the distribution (uniform: exact; log-normal: of the
    /// median radius).
    fn mean_volume(&self) -> f64 {
        let (a, b) = (self.radius_min, self.radius_max);
        let mean_r3 = match self.distribution {
            DistributionName::Uniform if b > a => (b.powi(4) - a.powi(4)) / (4.0 * (b - a)),
            DistributionName::Uniform => a.powi(3),
            DistributionName::Lognormal => {
                let m = self.radius_median.unwrap_or(0.5 * (a + b));
                let s = self.radius_sigma.unwrap_or(0.2);
                (m.powi(3) * (4.5 * s * s).exp()).clamp(a.powi(3), b.powi(3))
            }
        };
        4.0 / 3.0 * PI * mean_r3
    }

    fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        validate_material(ctx, "grains", &self.material())?;
        if !(self.solid_fraction > 0.3 && self.solid_fraction < 0.7) {
            return Err(ctx.invalid(
                "grains.solid_fraction",
                self.solid_fraction.to_string(),
                "must be in (0.3, 0.7): a random packing of spheres".into(),
            ));
        }
        if !(self.radius_min > 0.0 && self.radius_max >= self.radius_min) {
            return Err(ctx.invalid(
                "grains.radius_max",
                self.radius_max.to_string(),
                format!(
                    "radii need 0 < radius_min ≤ radius_max (radius_min = {})",
                    self.radius_min
                ),
            ));
        }
        if self.count == Some(0) {
            return Err(ctx.invalid("grains.count", "0".into(), "must be ≥ 1".into()));
        }
        Ok(())
    }
}

/// `[confinement]`: the confining stress and its compaction.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfinementSection {
    /// Confining stress (Pa); 8e5.
    #[serde(default = "d_stress")]
    pub stress: f64,
    /// Relative stress tolerance of the compaction; 0.02.
    #[serde(default = "d_ctol")]
    pub tolerance: f64,
    /// Compaction step as a fraction of the Rayleigh step; 0.2.
    #[serde(default = "d_dtf")]
    pub dt_fraction: f64,
    /// Limit on the steps of each compaction stage; 400 000.
    #[serde(default = "d_cmax")]
    pub max_steps: u64,
}
fn d_stress() -> f64 {
    8e5
}
fn d_ctol() -> f64 {
    0.02
}
fn d_dtf() -> f64 {
    0.2
}
fn d_cmax() -> u64 {
    400_000
}
impl Default for ConfinementSection {
    fn default() -> Self {
        Self {
            stress: d_stress(),
            tolerance: d_ctol(),
            dt_fraction: d_dtf(),
            max_steps: d_cmax(),
        }
    }
}

/// `[injection]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InjectionSection {
    /// Injection rate Q (m³/s); the inlet velocity is Q / (width²).
    pub rate: f64,
}

/// Where the fluid leaves (`outlet.fluid`).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum FluidOutlet {
    /// The whole outlet plane is at zero pressure (the paper).
    #[default]
    Face,
    /// Only the hole (a perforation); the rest of the plane is a wall for the fluid.
    Hole,
}

/// When the hole opens (`outlet.opens`).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum HoleOpens {
    /// From the start: grains arch over it as the sample is compacted.
    #[default]
    Compaction,
    /// After bonding: the sample's stored stress is released over it at once.
    Bonded,
}

/// What becomes of a grain over the hole too fast for the coupling
/// (`outlet.fast_grains`).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum FastGrains {
    /// The coupling lets it go: off the lattice until it leaves or slows down.
    #[default]
    Release,
    /// The run stops with the grain placed against the hole.
    Stop,
}

/// `[outlet]`.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutletSection {
    /// `"face"` (default) or `"hole"`.
    #[serde(default)]
    pub fluid: FluidOutlet,
    /// `"compaction"` (default) or `"bonded"`.
    #[serde(default)]
    pub opens: HoleOpens,
    /// `"release"` (default) or `"stop"`.
    #[serde(default)]
    pub fast_grains: FastGrains,
}

/// How far upstream of the outlet plane the centre of a grain over the hole (overlapping
/// its circle) counts as leaving, in the grain's radii: the coupling lets go of one
/// there that it cannot follow (`outlet.fast_grains = "release"`), and a run that stops
/// on one tells it as ejected.
const EXIT_DEPTH_RADII: f64 = 4.0;

/// The upstream face of the sample during injection (`upstream.face`).
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum UpstreamFace {
    /// A permeable wall fixed where the compaction left it.
    #[default]
    Fixed,
    /// No wall: the face is free.
    Free,
    /// A permeable servo wall at `upstream.stress`.
    Piston,
}

/// `[upstream]`.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UpstreamSection {
    /// `"fixed"` (default), `"free"` or `"piston"`.
    #[serde(default)]
    pub face: UpstreamFace,
    /// Stress of the piston (Pa); `confinement.stress`.
    pub stress: Option<f64>,
}

/// `[lattice]` of a sand-production case: τ follows from Δx and the injection rate.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SandLattice {
    /// Lattice spacing Δx (m).
    pub dx: f64,
    /// τ; when absent, the τ at which the fastest expected motion — the flow's
    /// estimated peak pore velocity or `grain_speed` — is lattice Mach `max_mach / 3`,
    /// and not below `tau_min` (Δt = (τ − ½) Δx² / (3ν)).
    pub tau: Option<f64>,
    /// Smallest τ accepted; 0.505.
    #[serde(default = "d_tau_min")]
    pub tau_min: f64,
    /// The fastest grain speed the lattice step is chosen for (m/s); 0.2, above the
    /// 0.16 m/s grains reach on the small example as the sample settles against the open
    /// hole (docs/sand_production.md, "The lattice step").
    #[serde(default = "d_grain_speed")]
    pub grain_speed: f64,
    /// `"trt"` (default) or `"bgk"`.
    #[serde(default)]
    pub collision: CollisionName,
    /// TRT magic parameter Λ; 3/16.
    #[serde(default = "d_magic")]
    pub magic: f64,
    /// Largest lattice Mach number of the pore fluid during the run; 0.3. The injected
    /// flow's estimated peak must stay below a third of it: the rest is left to the
    /// fluid near grains that burst through the hole.
    #[serde(default = "d_max_mach")]
    pub max_mach: f64,
}
fn d_tau_min() -> f64 {
    0.505
}
fn d_grain_speed() -> f64 {
    0.2
}
fn d_magic() -> f64 {
    3.0 / 16.0
}
fn d_max_mach() -> f64 {
    0.3
}

/// `[run]` of a sand-production case.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SandRun {
    /// Simulated injection time (s).
    pub duration: f64,
    /// Time between time-series rows (s); duration / 100.
    pub output_interval: Option<f64>,
    /// Steady when the produced rate stayed below this (kg/s) over `steady_window`;
    /// 1e-3 × the sample's mass per second.
    pub steady_rate: Option<f64>,
    /// The window of the steady-state test (s); duration / 5.
    pub steady_window: Option<f64>,
    /// End the run when the steady state is reached; false.
    #[serde(default)]
    pub stop_at_steady: bool,
    /// The permeability k₀ is the first measured at or after this time (s); by default
    /// the first once the flow has developed (the outflow within 10% of the inflow).
    pub permeability_after: Option<f64>,
    /// Step cap (lattice steps); no cap.
    pub max_steps: Option<u64>,
    /// Hold every grain where the preparation left it, the walls fixed, one DEM step per
    /// lattice step (the flow through the frozen sample: its permeability); false.
    #[serde(default)]
    pub hold_grains: bool,
    /// Largest memory the run may take (bytes); the memory available when absent.
    #[serde(default)]
    pub max_memory: Option<f64>,
}

impl SandRun {
    /// The lattice steps of the run at a lattice step of `dt` (s) — `duration`, capped
    /// by `max_steps` — and the steps between rows (`output_interval`).
    fn steps(&self, dt: f64) -> (u64, u64) {
        let mut steps = (self.duration / dt).ceil().max(1.0) as u64;
        if let Some(cap) = self.max_steps {
            steps = steps.min(cap);
        }
        let interval = self.output_interval.unwrap_or(self.duration / 100.0);
        (
            steps,
            ((interval / dt).round() as u64).clamp(1, steps.max(1)),
        )
    }
}

/// `[relative_permeability]` of a sand-production case: the relative-permeability
/// curves of the sample's structures (the paper's Fig. 10b), solved after the run by
/// the `relative_permeability` kind on the structures the run wrote
/// (docs/relative_permeability.md, "From a sand-production run").
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SandRelperm {
    /// Water saturations, each in (0, 1).
    pub saturations: Vec<f64>,
    /// The structures: `"first"`, `"last"` or a snapshot's step; the first and the
    /// last by default.
    #[serde(default = "first_and_last")]
    pub structures: Vec<String>,
    /// Lattice spacing of the two-phase solves (m); the run's `lattice.dx` by default.
    pub dx: Option<f64>,
    /// Contact angle through water (degrees); neutral by default.
    pub contact_angle: Option<f64>,
    /// Steps per solve at most; 200 000.
    pub max_steps: Option<u64>,
    /// Steps between checks; 1000.
    pub check_interval: Option<u64>,
    /// Settled when each k_r changes by less than this × max(k_r, 0.01); 1e-4.
    pub tolerance: Option<f64>,
}

fn first_and_last() -> Vec<String> {
    vec!["first".into(), "last".into()]
}

impl SandRelperm {
    /// The `relative_permeability` case of structure `which` of the run in `out`.
    fn case_text(
        &self,
        out: &std::path::Path,
        which: &str,
        dx: f64,
        fluid: &BrineSection,
    ) -> String {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut t = format!(
            "# The relative permeability of structure \"{which}\" of the sand-production run in\n\
             # this folder's parent (docs/relative_permeability.md).\n\
             kind = \"relative_permeability\"\n\n\
             [fluid]\ndensity = {rho:?}\ndynamic_viscosity = {mu:?}\n\n\
             [lattice]\ndx = {dx:?}\n\n\
             [structure]\ntype = \"sample\"\nfile = {file:?}\nsnapshot = {which:?}\n\n",
            rho = fluid.density,
            mu = fluid.dynamic_viscosity,
            file = out.display().to_string(),
        );
        if let Some(a) = self.contact_angle {
            t.push_str(&format!("[two_phase]\ncontact_angle = {a:?}\n\n"));
        }
        t.push_str(&format!(
            "[relative_permeability]\nsaturations = [{}]\n\n[run]\n",
            list(&self.saturations)
        ));
        for (k, v) in [
            ("max_steps", self.max_steps.map(|v| v.to_string())),
            ("check_interval", self.check_interval.map(|v| v.to_string())),
            ("tolerance", self.tolerance.map(|v| format!("{v:?}"))),
        ] {
            if let Some(v) = v {
                t.push_str(&format!("{k} = {v}\n"));
            }
        }
        t
    }

    fn validate(&self, ctx: &Context, snapshots: &SnapshotSection) -> Result<(), CaseError> {
        if self.saturations.is_empty() || self.saturations.iter().any(|s| !(*s > 0.0 && *s < 1.0)) {
            return Err(ctx.invalid(
                "relative_permeability.saturations",
                format!("{:?}", self.saturations),
                "give water saturations, each in (0, 1), e.g. [0.2, 0.35, 0.5, 0.65, 0.8]".into(),
            ));
        }
        if self.structures.is_empty() {
            return Err(ctx.invalid(
                "relative_permeability.structures",
                "[]".into(),
                "name the structures: \"first\", \"last\" or snapshot steps".into(),
            ));
        }
        if let Some(dx) = self.dx {
            positive(ctx, "relative_permeability.dx", dx, "m")?;
        }
        if let Some(a) = self.contact_angle
            && !(a > 0.0 && a < 180.0)
        {
            return Err(ctx.invalid(
                "relative_permeability.contact_angle",
                a.to_string(),
                "must be in (0, 180) degrees, through water".into(),
            ));
        }
        if snapshots.permeability_every == Some(0) {
            return Err(ctx.invalid(
                "relative_permeability",
                "(given)".into(),
                "needs the structures the run writes: set snapshots.permeability_every ≥ 1".into(),
            ));
        }
        Ok(())
    }
}

/// `[preparation]`: where the sample comes from.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PreparationSection {
    /// The `results.h5` of a `packing` case to start from, instead of generating the
    /// sample (relative to the case file): its grains, bonds and box
    /// (docs/sand_production.md, "Starting from a packing").
    pub from: Option<String>,
}

/// A sample read from a packing's results file (`preparation.from`).
#[derive(Debug)]
pub struct ImportedSample {
    /// The file.
    pub path: std::path::PathBuf,
    /// What it holds.
    pub sample: crate::structure::DemSample,
    /// Its box (m): the lower corner and the upper one.
    pub lo: Vec3,
    /// The upper corner (m).
    pub hi: Vec3,
}

impl ImportedSample {
    /// Whether it has intact bonds (they are kept as they are).
    pub fn bonded(&self) -> bool {
        self.sample.bonds.iter().any(|b| b.intact)
    }
}

/// How much narrower than `domain.width` a packing's cross-section may be (relative):
/// the sample's lateral walls then start inside the fluid's, as after the generated
/// sample's compaction on three axes.
const WIDTH_SHORTFALL: f64 = 0.02;

/// A sand-production case file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SandProductionCase {
    /// `"sand_production"`.
    pub kind: String,
    /// Sizes.
    #[serde(default)]
    pub domain: SandDomain,
    /// The brine.
    #[serde(default)]
    pub fluid: BrineSection,
    /// The sand.
    #[serde(default)]
    pub grains: GrainsSection,
    /// The confining stress.
    #[serde(default)]
    pub confinement: ConfinementSection,
    /// Where the sample comes from (generated by default).
    #[serde(default)]
    pub preparation: PreparationSection,
    /// The cementation.
    #[serde(default = "d_bonds")]
    pub bonds: BondsSection,
    /// The injection rate.
    pub injection: InjectionSection,
    /// The outlet.
    #[serde(default)]
    pub outlet: OutletSection,
    /// The upstream face.
    #[serde(default)]
    pub upstream: UpstreamSection,
    /// Resolution and collision.
    pub lattice: SandLattice,
    /// Coupling settings (Eq. 22 by default: docs/sand_production.md).
    #[serde(default)]
    pub coupling: CouplingSection,
    /// Run control.
    pub run: SandRun,
    /// Snapshots, network metrics, the sample's permeability, ParaView files.
    #[serde(default)]
    pub snapshots: SnapshotSection,
    /// The relative-permeability curves of the sample's structures after the run.
    #[serde(default)]
    pub relative_permeability: Option<SandRelperm>,
    /// When the run saves its state (`[checkpoint]`, read by [`crate::Case`]).
    #[serde(default)]
    pub checkpoint: crate::case::CheckpointSection,
}

fn d_bonds() -> BondsSection {
    BondsSection {
        tensile_strength: 1e6,
        shear_strength: None,
        modulus: None,
        stiffness_ratio: 2.5,
        radius_multiplier: 1.0,
        restitution: None,
        gap: None,
        model: dem::BondModel::Contact,
    }
}

/// `coupling.force_relaxation` of this kind: a packed sample at 10 cells per grain
/// diameter shook itself apart without it (docs/sand_production.md, "At 10 cells per
/// grain diameter").
const FORCE_RELAXATION: f64 = 0.5;

/// `coupling.map_grid` of this kind (Δx): docs/sand_production.md, "Covering only what
/// moved".
const MAP_GRID: f64 = 0.01;

/// The default bond modulus E_b (Pa): a bond of two 1 mm grains is then 1.5–2.4× as
/// stiff as the Hertz contact it replaces at 3–0.8 MPa (docs/sand_production.md).
pub const DEFAULT_BOND_MODULUS: f64 = 1e9;

/// Estimated porosity of the sample for the velocity estimates.
const POROSITY_ESTIMATE: f64 = 0.4;
/// Peak pore velocity over the mean pore velocity in a random packing.
const PEAK_FACTOR: f64 = 3.0;
/// Bonds of the most bonded grain, assumed for the bonds' stable-step estimate before
/// bonding.
const BONDS_PER_GRAIN: f64 = 8.0;
/// Particle-steps per second assumed for the run-time estimates (2 threads; the sand
/// bench measured 6.1·10⁶ on the default example and 5.6·10⁶ at the paper's size in
/// the injection, docs/performance.md).
const NOMINAL_PARTICLE_STEPS: f64 = 5e6;
/// The same for the preparation's estimate (the compaction constants below): 4·10⁶
/// when they were fitted; the preparations measured on 2026-12-19 (16 s for the small
/// example, 329 s at the paper's size, docs/performance.md) took half the time that
/// gave, 1.9× and 2.0× faster, since the DEM's light loops stopped forking below 2 048
/// particles and the bonded settling takes the bonds' step.
const PREPARATION_PARTICLE_STEPS: f64 = 8e6;
/// The fluid side of a coupled step (solid-fraction update, sweep, force reduction) as
/// `FLUID_STEP_OVERHEAD + cells / NOMINAL_COUPLED_LUPS` seconds (2 threads): the line
/// through the sand bench's two sizes (docs/performance.md), 8.94 ms on the default
/// example's 257 k nodes and 520 ms on the paper's 25.5 M. A single rate fitted on the
/// small lattice put the paper's run at twice what it takes.
const NOMINAL_COUPLED_LUPS: f64 = 49e6;
const FLUID_STEP_OVERHEAD: f64 = 3.7e-3;
/// Compaction steps per step of the servo's top speed over the loose box's excess
/// length, plus the steps of the two later stages (fitted to the small and the paper's
/// case: 7.0 and 5.7, and 22 000 to 39 000 steps).
const COMPACTION_SLOWDOWN: f64 = 7.0;
const LATER_STAGES_STEPS: f64 = 3e4;

/// Everything a sand-production run needs, derived from the case.
#[derive(Clone, Debug)]
pub struct SandSetup {
    /// Lattice size, inlet and outlet layers included.
    pub dims: [usize; 3],
    /// Fluid cells between the outlet plane (the grains' wall) and the zero-pressure
    /// boundary.
    pub buffer: usize,
    /// Units.
    pub units: Units,
    /// τ.
    pub tau: f64,
    /// Inlet velocity (m/s), the superficial velocity Q / A.
    pub inlet_velocity: f64,
    /// Estimated peak pore velocity (m/s).
    pub peak_velocity: f64,
    /// Number of grains.
    pub count: usize,
    /// The loose box's length along x (m), from the outlet plane upstream.
    pub loose_length: f64,
    /// DEM sub-steps per lattice step (an estimate until the bonds are made; the run
    /// takes what the bonds it made allow).
    pub substeps: u32,
    /// Rayleigh step of the smallest grain (s).
    pub rayleigh_dt: f64,
    /// Stable step of the bonds, estimated (s).
    pub bond_dt: f64,
    /// Overlap over radius of a mean grain at the confining stress (Hertz).
    pub overlap_ratio: f64,
    /// Bond modulus (Pa).
    pub bond_modulus: f64,
    /// The grains as run: `[grains]`, or those of the packing of `preparation.from`.
    pub grains: GrainsSection,
    /// The bonds as made: `[bonds]`, or those of a bonded packing.
    pub bonds: BondsSection,
    /// The sample's length along x (m): `domain.sample_length` or the packing's.
    pub sample_length: f64,
    /// Radius of the grain of mean volume (m).
    pub mean_radius: f64,
    /// The sample read from `preparation.from`.
    pub imported: Option<std::sync::Arc<ImportedSample>>,
    /// When the hole opens: `outlet.opens`; after bonding for a read sample.
    pub opens: HoleOpens,
}

impl SandProductionCase {
    /// The surface speed (m/s) above which the coupling lets go of a grain over the
    /// hole (`outlet.fast_grains = "release"`): half the speed at which it would drive
    /// the pore fluid past the Mach guard, `lattice.max_mach` times the lattice's sound
    /// speed. Half, because the fluid of the cells a grain covered moves with it, and
    /// is pore fluid once the grain is let go of: the grain's speed in the step before
    /// is what that fluid is left with. The coupling itself lets go of one faster than
    /// `max_displacement` a step.
    fn release_speed(&self, units: &Units) -> f64 {
        let per_step = self.coupling.max_displacement * units.dx / units.dt;
        (0.5 * self.lattice.max_mach * units.dx / units.dt / 3f64.sqrt()).min(per_step)
    }

    /// The sample of `preparation.from`, with the grains and bonds it brings: checked
    /// against the case (a packing's file, a box that fills the cross-section, no keys
    /// that would contradict it).
    fn import_sample(
        &self,
        ctx: &Context,
        file: &str,
    ) -> Result<(ImportedSample, GrainsSection, Option<BondsSection>), CaseError> {
        let key = "preparation.from";
        let path = ctx.resolve(file);
        let bad = |reason: String| ctx.invalid(key, format!("\"{file}\""), reason);
        let sample = crate::structure::read_dem_sample(&path).map_err(&bad)?;
        if sample.kind != "packing" {
            return Err(bad(format!(
                "{} was written by a `{}` case; give the results.h5 of a `packing` case",
                path.display(),
                sample.kind
            )));
        }
        for (k, what) in [
            ("grains", "the grains' sizes and material are the packing's"),
            (
                "domain.sample_length",
                "the sample's length is the packing's",
            ),
        ] {
            if ctx.value(k).is_some() {
                return Err(ctx.invalid(
                    k,
                    "(given)".into(),
                    format!("conflicts with preparation.from: {what}; remove it"),
                ));
            }
        }
        let case = crate::Case::parse(&sample.case_toml, None)
            .map_err(|e| bad(format!("the packing's case (its case_toml): {e}")))?;
        let packing = &case
            .of_kind::<super::packing::PackingCase>()
            .ok_or_else(|| bad("its case_toml is not a packing case".into()))?
            .case;
        // The box: the packing's six walls, in its order (x_min, x_max, y_min, …).
        let axis_wall = |k: usize| -> Option<f64> {
            let (p, n) = sample.walls.get(k)?;
            let a = k / 2;
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            let aligned = (0..3).all(|d| (n[d] - if d == a { sign } else { 0.0 }).abs() < 1e-9);
            aligned.then_some(p[a])
        };
        let planes: Option<Vec<f64>> = (0..6).map(axis_wall).collect();
        let Some(planes) = planes.filter(|_| sample.walls.len() == 6) else {
            return Err(bad(format!(
                "{} has no box of six walls normal to x, y and z (a packing's /walls)",
                path.display()
            )));
        };
        let lo = Vec3::new(planes[0], planes[2], planes[4]);
        let hi = Vec3::new(planes[1], planes[3], planes[5]);
        let ext = hi - lo;
        let w = self.domain.width;
        if ext.y > w * (1.0 + 1e-9)
            || ext.z > w * (1.0 + 1e-9)
            || ext.y < w * (1.0 - WIDTH_SHORTFALL)
            || ext.z < w * (1.0 - WIDTH_SHORTFALL)
        {
            return Err(ctx.invalid(
                "domain.width",
                w.to_string(),
                format!(
                    "the packing of preparation.from is {:.6} × {:.6} m across; the sample must fill the cross-section, so domain.width must lie in [{:.6}, {:.6}] m; or make the packing with compaction.confinement = \"axial\" and sample.box's y and z at domain.width",
                    ext.y,
                    ext.z,
                    ext.y.max(ext.z),
                    ext.y.min(ext.z) / (1.0 - WIDTH_SHORTFALL)
                ),
            ));
        }
        let n = sample.radius.len();
        if n == 0 {
            return Err(bad(format!("{} holds no particle", path.display())));
        }
        let outside = (0..n).find(|&i| {
            let c = Vec3::from(sample.position[i]);
            (0..3).any(|d| c[d] < lo[d] || c[d] > hi[d])
        });
        if let Some(i) = outside {
            return Err(bad(format!(
                "particle {} lies outside the packing's box {lo:?}–{hi:?}",
                sample.id[i]
            )));
        }
        let (rmin, rmax) = sample
            .radius
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
        let m = &packing.material;
        let grains = GrainsSection {
            distribution: packing.sample.distribution,
            radius_min: rmin,
            radius_max: rmax,
            radius_median: packing.sample.radius_median,
            radius_sigma: packing.sample.radius_sigma,
            count: Some(n),
            solid_fraction: d_solid_fraction(),
            seed: packing.sample.seed,
            density: m.density,
            young: m.young,
            poisson: m.poisson,
            friction: m.friction,
            restitution: m.restitution,
            rolling_friction: m.rolling_friction,
        };
        let bonds = if sample.bonds.iter().any(|b| b.intact) {
            if ctx.value("bonds").is_some() {
                return Err(ctx.invalid(
                    "bonds",
                    "(given)".into(),
                    "conflicts with preparation.from: the packing's bonds are kept as they are; remove [bonds], or start from an unbonded packing".into(),
                ));
            }
            let b = packing
                .bonds
                .clone()
                .ok_or_else(|| bad("its bonds were not made by its case's [bonds]".into()))?;
            Some(BondsSection {
                modulus: Some(b.modulus.unwrap_or(m.young)),
                ..b
            })
        } else {
            None
        };
        Ok((
            ImportedSample {
                path,
                sample,
                lo,
                hi,
            },
            grains,
            bonds,
        ))
    }

    /// The lattice section the solver is built from.
    fn lattice_section(&self, tau: f64) -> LatticeSection {
        LatticeSection {
            dx: self.lattice.dx,
            tau,
            collision: self.lattice.collision,
            magic: self.lattice.magic,
            max_mach: self.lattice.max_mach,
        }
    }

    fn validate(&self, ctx: &Context) -> Result<SandSetup, CaseError> {
        let d = &self.domain;
        let l = &self.lattice;
        positive(ctx, "lattice.dx", l.dx, "m")?;
        for (key, v) in [
            ("domain.length", d.length),
            ("domain.width", d.width),
            ("domain.sample_length", d.sample_length),
            ("domain.outlet_diameter", d.outlet_diameter),
            ("fluid.density", self.fluid.density),
            ("fluid.dynamic_viscosity", self.fluid.dynamic_viscosity),
            ("injection.rate", self.injection.rate),
            ("confinement.stress", self.confinement.stress),
            ("run.duration", self.run.duration),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ctx.invalid(key, v.to_string(), "must be positive (SI)".into()));
            }
        }
        let (imported, grains, bonds) = match &self.preparation.from {
            None => {
                self.grains.validate(ctx)?;
                (None, self.grains.clone(), self.bonds.clone())
            }
            Some(file) => {
                let (sample, grains, bonds) = self.import_sample(ctx, file)?;
                (
                    Some(sample),
                    grains,
                    bonds.unwrap_or_else(|| self.bonds.clone()),
                )
            }
        };
        let sample_length = imported
            .as_ref()
            .map_or(d.sample_length, |i| i.hi.x - i.lo.x);
        // A read sample was compacted against a closed outlet plane: it has no arch over
        // the hole, and an unbonded one would flow out through it under the confining
        // stress. Its hole opens once it is cemented.
        let opens = if imported.is_some() {
            if self.outlet.opens == HoleOpens::Compaction && ctx.value("outlet.opens").is_some() {
                return Err(ctx.invalid(
                    "outlet.opens",
                    "\"compaction\"".into(),
                    "a sample of preparation.from was made against a closed outlet plane: its hole opens after bonding; remove outlet.opens or set it to \"bonded\"".into(),
                ));
            }
            HoleOpens::Bonded
        } else {
            self.outlet.opens
        };
        let length_key = if imported.is_some() {
            "preparation.from"
        } else {
            "domain.sample_length"
        };
        let mean_radius = match &imported {
            Some(i) => {
                let r = &i.sample.radius;
                (r.iter().map(|r| r.powi(3)).sum::<f64>() / r.len() as f64).cbrt()
            }
            None => (3.0 * grains.mean_volume() / (4.0 * PI)).cbrt(),
        };
        self.coupling.validate(ctx)?;
        self.snapshots.validate(
            ctx,
            &[
                "interval",
                "fluid_every",
                "permeability_every",
                "permeability_tolerance",
            ],
        )?;
        if let Some(r) = &self.relative_permeability {
            r.validate(ctx, &self.snapshots)?;
        }
        let g = &grains;
        if sample_length > d.length - 4.0 * l.dx {
            return Err(ctx.invalid(
                length_key,
                sample_length.to_string(),
                format!(
                    "the sample must fit in the domain with fluid upstream of it: at most domain.length − 4 Δx = {} m",
                    d.length - 4.0 * l.dx
                ),
            ));
        }
        if sample_length < 4.0 * g.radius_max || d.width < 4.0 * g.radius_max {
            return Err(ctx.invalid(
                length_key,
                sample_length.to_string(),
                format!(
                    "the sample ({} × {} × {} m) must be at least 2 grain diameters (4 × grains.radius_max = {} m) on each side",
                    sample_length,
                    d.width,
                    d.width,
                    4.0 * g.radius_max
                ),
            ));
        }
        if d.outlet_diameter >= d.width {
            return Err(ctx.invalid(
                "domain.outlet_diameter",
                d.outlet_diameter.to_string(),
                format!(
                    "the outlet must lie inside the outlet face: a diameter below domain.width = {} m",
                    d.width
                ),
            ));
        }
        if d.outlet_diameter < 2.0 * l.dx {
            return Err(ctx.invalid(
                "domain.outlet_diameter",
                d.outlet_diameter.to_string(),
                format!(
                    "spans {:.2} lattice spacings; at least 2 are needed (refine lattice.dx)",
                    d.outlet_diameter / l.dx
                ),
            ));
        }
        let nx = cells(ctx, "domain.length", d.length, l.dx, 8)?;
        let ny = cells(ctx, "domain.width", d.width, l.dx, 4)?;
        let cpd = 2.0 * mean_radius / l.dx;
        if cpd < 3.0 {
            return Err(ctx.invalid(
                "lattice.dx",
                l.dx.to_string(),
                format!(
                    "a mean grain spans {cpd:.2} lattice spacings; at least 3 are needed: lattice.dx ≤ {:.3e} m",
                    2.0 * mean_radius / 3.0
                ),
            ));
        }
        bonds.validate(ctx)?;
        if let Some(s) = self.upstream.stress
            && !(s > 0.0)
        {
            return Err(ctx.invalid(
                "upstream.stress",
                s.to_string(),
                "must be positive (Pa)".into(),
            ));
        }
        let c = &self.confinement;
        validate_compaction(ctx, "confinement", c.tolerance, c.dt_fraction)?;
        if !(l.max_mach > 0.0 && l.max_mach < 0.5) {
            return Err(ctx.invalid(
                "lattice.max_mach",
                l.max_mach.to_string(),
                "must be in (0, 0.5)".into(),
            ));
        }
        if !(l.tau_min > 0.5) {
            return Err(ctx.invalid(
                "lattice.tau_min",
                l.tau_min.to_string(),
                "must exceed ½".into(),
            ));
        }

        // Velocities and the lattice step.
        let area = d.width * d.width;
        let u_in = self.injection.rate / area;
        let hole_area = PI * 0.25 * d.outlet_diameter * d.outlet_diameter;
        let mut peak = PEAK_FACTOR * u_in / POROSITY_ESTIMATE;
        if self.outlet.fluid == FluidOutlet::Hole {
            peak = peak.max(2.0 * self.injection.rate / hole_area);
        }
        if !(l.grain_speed > 0.0 && l.grain_speed.is_finite()) {
            return Err(ctx.invalid(
                "lattice.grain_speed",
                l.grain_speed.to_string(),
                "must be a positive speed (m/s)".into(),
            ));
        }
        let nu = self.fluid.nu();
        let flow_limit = l.max_mach / 3.0;
        // Mach = u / c with the lattice's sound speed c = √3 ν / ((τ − ½) Δx): the τ at
        // which the fastest expected motion is at `flow_limit`, floored.
        let tau = l.tau.unwrap_or_else(|| {
            let fastest = peak.max(l.grain_speed);
            l.tau_min
                .max(0.5 + 3f64.sqrt() * nu * flow_limit / (fastest * l.dx))
        });
        if !(tau > 0.5) || tau < l.tau_min {
            return Err(ctx.invalid(
                "lattice.tau",
                tau.to_string(),
                format!(
                    "is below the stable floor lattice.tau_min = {}; leave lattice.tau out (it is then the floor)",
                    l.tau_min
                ),
            ));
        }
        let units = Units::from_viscosity(l.dx, tau, nu, self.fluid.density);
        let mach = units.velocity_to_lattice(peak) * 3f64.sqrt();
        if mach > flow_limit * (1.0 + 1e-12) {
            // Mach ∝ u Δt / Δx = u (τ − ½) Δx / (3ν): a finer Δx or a lower Q.
            let ratio = mach / flow_limit;
            return Err(ctx.invalid(
                "injection.rate",
                self.injection.rate.to_string(),
                format!(
                    "the estimated peak pore velocity {peak:.3e} m/s is lattice Mach {mach:.3} at τ = {tau}, above lattice.max_mach / 3 = {flow_limit:.3} (the rest is left to the grains bursting through the hole); refine lattice.dx to ≤ {:.3e} m or lower injection.rate to ≤ {:.3e} m³/s (a τ below lattice.tau_min = {} would be unstable)",
                    l.dx / ratio,
                    self.injection.rate / ratio,
                    l.tau_min
                ),
            ));
        }

        // Grains and the DEM step.
        let mean_v = g.mean_volume();
        let sample_volume = area * sample_length;
        let wanted = g
            .count
            .map_or(g.solid_fraction * sample_volume / mean_v, |c| c as f64);
        let key = if g.count.is_some() {
            "grains.count"
        } else {
            "grains.solid_fraction"
        };
        crate::case::particles_fit(ctx, key, wanted)?;
        let count = (wanted.round() as usize).max(1);
        let loose_fill = 0.3;
        let v_max = count as f64 * 4.0 / 3.0 * PI * g.radius_max.powi(3);
        let loose_length = if imported.is_some() {
            sample_length
        } else {
            (v_max / (loose_fill * area)).max(sample_length)
        };
        let m = g.material();
        let rayleigh_dt = dem::rayleigh_time_step(g.radius_min, &m);
        let bp = bonds.params(DEFAULT_BOND_MODULUS);
        // The bonds' step before they are made: a grain with BONDS_PER_GRAIN bonds of
        // the stiffest lone-pair mode among the extreme radii (the run computes it from
        // the bonds it made: DemSystem::bond_time_step).
        let pair = |r1: f64, r2: f64| {
            let mass = |r: f64| m.density * 4.0 / 3.0 * PI * r.powi(3);
            let (m1, m2) = (mass(r1), mass(r2));
            let e = bp.dashpot_restitution(m.restitution);
            let mut springs = dem::bond_springs(&bp, r1, r2, m1, m2, e);
            if bp.model == dem::BondModel::Parallel {
                // The Hertz–Mindlin contact beside the bond, linearised where it
                // carries the confinement, ≈ σ_c (r₁ + r₂)² (as DemSystem::bond_springs_of).
                let (r_star, m_star) = (r1 * r2 / (r1 + r2), m1 * m2 / (m1 + m2));
                let k =
                    dem::contact::Coefficients::new(&dem::PairParams::new(&m, &m), r_star, m_star);
                let delta = (c.stress * (r1 + r2).powi(2) / k.kn).powf(2.0 / 3.0);
                for (s, b) in springs.iter_mut().zip(k.linearised(delta)) {
                    *s += b;
                }
            }
            // r²/I = 2.5/m for a solid sphere.
            dem::bond_modes(springs, 1.0 / m1 + 1.0 / m2, 2.5 / m1 + 2.5 / m2)
        };
        let (lo, hi) = (g.radius_min, g.radius_max);
        let (w2, zeta) = [(lo, lo), (lo, hi), (hi, hi)]
            .map(|(a, b)| pair(a, b))
            .into_iter()
            .fold((0.0f64, 0.0f64), |(w, z), (w2, z2)| (w.max(w2), z.max(z2)));
        let bond_critical = dem::critical_step(BONDS_PER_GRAIN * w2, zeta);
        let bond_dt = dem::BOND_STEP_SAFETY * bond_critical;
        let dem_dt = (c.dt_fraction * rayleigh_dt).min(bond_dt);
        let substeps = match self.coupling.substeps {
            Some(n) => n,
            None => CoupledSystem::substeps_for(units.dt, dem_dt, 1.0),
        };
        self.coupling
            .check_substeps(ctx, substeps, units.dt, rayleigh_dt)?;
        if units.dt / substeps as f64 > bond_critical {
            return Err(ctx.invalid(
                "coupling.substeps",
                substeps.to_string(),
                format!(
                    "gives a DEM step of {:.3e} s above the bonds' critical step {bond_critical:.3e} s (estimated for a grain of {BONDS_PER_GRAIN} bonds); use at least {} or leave it out",
                    units.dt / substeps as f64,
                    CoupledSystem::substeps_for(units.dt, bond_critical, 1.0)
                ),
            ));
        }
        // Overlap at the confining stress: a contact carries ≈ σ (2r)² (Hertz, R* = r/2).
        let r = mean_radius;
        let e_star = m.young / (2.0 * (1.0 - m.poisson * m.poisson));
        let force = c.stress * 4.0 * r * r;
        let overlap = (3.0 * force / (4.0 * e_star * (0.5 * r).sqrt())).powf(2.0 / 3.0);
        if overlap / r > 0.05 {
            return Err(ctx.invalid(
                "grains.young",
                m.young.to_string(),
                format!(
                    "at confinement.stress = {} Pa the grains would overlap by {:.1}% of their radius (Hertz); raise grains.young to ≥ {:.2e} Pa for 5% (1e10 keeps it near 1–2% up to 3 MPa)",
                    c.stress,
                    100.0 * overlap / r,
                    m.young * (overlap / r / 0.05).powf(1.5)
                ),
            ));
        }
        let run = &self.run;
        for (key, v) in [
            ("run.output_interval", run.output_interval),
            ("run.steady_rate", run.steady_rate),
            ("run.steady_window", run.steady_window),
            ("run.permeability_after", run.permeability_after),
        ] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0)
            {
                return Err(ctx.invalid(key, v.to_string(), "must be positive (SI)".into()));
            }
        }
        // Fluid cells past the outlet plane, so that a grain leaving through the hole
        // (removed once its centre crosses) never covers the pressure boundary.
        let buffer = (4.0 * g.radius_max / l.dx).ceil() as usize + 2;
        let side = usize::from(d.lateral_fluid == LateralFluid::Wall);
        let dims = [nx + buffer + 2, ny + 2 * side, ny + 2 * side];
        crate::case::lattice_fits(ctx, "lattice.dx", l.dx, dims)?;
        Ok(SandSetup {
            dims,
            buffer,
            units,
            tau,
            inlet_velocity: u_in,
            peak_velocity: peak,
            count,
            loose_length,
            substeps,
            rayleigh_dt,
            bond_dt,
            overlap_ratio: overlap / r,
            bond_modulus: bp.modulus,
            grains,
            bonds,
            sample_length,
            mean_radius,
            opens,
            imported: imported.map(std::sync::Arc::new),
        })
    }

    fn derived_table(&self, s: &SandSetup) -> Derived {
        let mut d = Derived::default();
        let lattice = self.lattice_section(s.tau);
        d.lattice_rows(&s.units, &lattice, self.fluid.nu(), s.dims);
        let nu = self.fluid.nu();
        let r = s.mean_radius;
        d.push("grains", None, Some(s.count as f64));
        d.push("mean grain diameter", Some((2.0 * r, "m")), None);
        d.push(
            "cells per mean diameter",
            None,
            Some(2.0 * r / self.lattice.dx),
        );
        d.push(
            "inlet (superficial) velocity",
            Some((s.inlet_velocity, "m/s")),
            Some(s.units.velocity_to_lattice(s.inlet_velocity)),
        );
        d.push(
            "estimated peak pore velocity",
            Some((s.peak_velocity, "m/s")),
            Some(s.units.velocity_to_lattice(s.peak_velocity)),
        );
        d.push(
            "expected lattice Mach number",
            None,
            Some(s.units.velocity_to_lattice(s.peak_velocity) * 3f64.sqrt()),
        );
        if self.outlet.fast_grains == FastGrains::Release {
            let v = self.release_speed(&s.units);
            d.push(
                "grains over the hole let go of above",
                Some((v, "m/s")),
                Some(s.units.velocity_to_lattice(v)),
            );
        }
        let pore = s.inlet_velocity / POROSITY_ESTIMATE;
        d.push(
            "grain Reynolds number (pore velocity)",
            None,
            Some(pore * 2.0 * r / nu),
        );
        d.push(
            "Rayleigh time step (smallest grain)",
            Some((s.rayleigh_dt, "s")),
            None,
        );
        d.push(
            "bonds' stable step (estimate)",
            Some((s.bond_dt, "s")),
            None,
        );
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
        d.push(
            "mapping grid (coupling.map_grid)",
            Some((self.coupling.map_grid(MAP_GRID) * s.units.dx, "m")),
            Some(self.coupling.map_grid(MAP_GRID)),
        );
        let bp = s.bonds.params(DEFAULT_BOND_MODULUS);
        let strength = bp.tensile_strength * bp.area(r, r);
        // Kozeny–Carman drag per grain in the bulk: Δp/L · V / (1 − φ).
        let phi = POROSITY_ESTIMATE;
        let k = (2.0 * r).powi(2) * phi.powi(3) / (180.0 * (1.0 - phi).powi(2));
        let grad_p = self.fluid.dynamic_viscosity * s.inlet_velocity / k;
        let drag = grad_p * 4.0 / 3.0 * PI * r.powi(3) / (1.0 - phi);
        d.push(
            "bond strength σ_max π r_b² (mean grains)",
            Some((strength, "N")),
            None,
        );
        d.push(
            "bulk drag per grain (Kozeny–Carman)",
            Some((drag, "N")),
            None,
        );
        d.push("drag / bond strength", None, Some(drag / strength));
        // The drawdown over the sample against the cement: what decides whether the
        // flow breaks the sample (docs/sand_production.md, "The paper's trends at a
        // drawdown near the cement's strength").
        let drawdown = grad_p * s.sample_length;
        d.push(
            "drawdown over the sample (Kozeny–Carman)",
            Some((drawdown, "Pa")),
            None,
        );
        d.push(
            "drawdown / cementation strength",
            None,
            Some(drawdown / bp.tensile_strength),
        );
        d.push(
            "confining stress / cementation strength",
            None,
            Some(self.confinement.stress / bp.tensile_strength),
        );
        d.push(
            "overlap / radius at the confining stress",
            None,
            Some(s.overlap_ratio),
        );
        d.push("bond modulus", Some((s.bond_modulus, "Pa")), None);
        let steps = self.run.steps(s.units.dt).0 as f64;
        d.push("lattice steps", None, Some(steps));
        let cells = (s.dims[0] * s.dims[1] * s.dims[2]) as f64;
        let dem_steps = steps * s.substeps as f64;
        let estimate = steps * (FLUID_STEP_OVERHEAD + cells / NOMINAL_COUPLED_LUPS)
            + dem_steps * s.count as f64 / NOMINAL_PARTICLE_STEPS;
        d.push(
            "estimated run time (2 threads, after preparation)",
            Some((estimate, "s")),
            None,
        );
        // The axial compaction: the servo moves at most 0.002 r_min per step.
        let travel = (s.loose_length - s.sample_length) / (0.002 * s.grains.radius_min);
        let preparation = s.count as f64 * (COMPACTION_SLOWDOWN * travel + LATER_STAGES_STEPS)
            / PREPARATION_PARTICLE_STEPS;
        d.push(
            "estimated preparation time (2 threads)",
            Some((preparation, "s")),
            None,
        );
        if let Some(w) = self.coupling.unstable_weighting(&lattice) {
            d.warnings.push(w);
        }
        d
    }
}

impl Kind for SandProductionCase {
    const NAME: &'static str = "sand_production";
    type Setup = SandSetup;

    fn setup(&self, ctx: &Context) -> Result<SandSetup, CaseError> {
        self.validate(ctx)
    }

    fn derived(&self, s: &SandSetup) -> Derived {
        self.derived_table(s)
    }

    fn step_limit(&self, _: &SandSetup, steps: u64) -> Vec<StepLimit> {
        StepLimit::int_at_most(
            "run.max_steps",
            self.run.max_steps.unwrap_or(u64::MAX),
            steps,
        )
        .into_iter()
        .collect()
    }

    fn build(&self, s: &SandSetup, env: &Build) -> Result<Box<dyn Model>, RunError> {
        let prepared = self.prepare(s, env)?;
        let mut dem = prepared.system;
        let dx = self.lattice.dx;
        let (len, w) = (self.domain.length, self.domain.width);
        // The DEM step: the lattice step over sub-steps, no more than the bonds allow.
        let bond_critical = dem.bond_critical_step();
        let bond_dt = dem::BOND_STEP_SAFETY * bond_critical;
        let limit = (self.confinement.dt_fraction * s.rayleigh_dt).min(bond_dt);
        // Held grains do not move: one DEM step per lattice step, the walls fixed.
        let held = self.run.hold_grains;
        let substeps = match self.coupling.substeps {
            _ if held => 1,
            Some(n) => n,
            None => CoupledSystem::substeps_for(s.units.dt, limit, 1.0),
        };
        let dem_dt = s.units.dt / substeps as f64;
        // The check refused sub-steps above its estimate of the bonds' critical step;
        // the bonds made are the measure.
        if !held && dem_dt > bond_critical {
            return Err(RunError::Unstable {
                step: 0,
                what: format!(
                    "a DEM step of {dem_dt:.3e} s, above the bonded sample's critical step {bond_critical:.3e} s"
                ),
                place: format!("coupling.substeps = {substeps}"),
                hint: format!(
                    "use at least {} sub-steps or leave coupling.substeps out",
                    CoupledSystem::substeps_for(s.units.dt, bond_critical, 1.0)
                ),
            });
        }
        dem.params.dt = dem_dt;
        dem.params.gravity = Vec3::new(0.0, 0.0, -9.81);
        dem.params.fluid_density = self.fluid.density;
        dem.params.local_damping = 0.0;
        dem.params.safety = dem.params.safety.max(0.25);
        let rmin = s.grains.radius_min;
        let servo = |stress: f64| Servo {
            relaxation: 0.01,
            ..Servo::new(stress, 0.002 * rmin / dem_dt)
        };
        for k in [LATERAL_Y, LATERAL_Z] {
            dem.walls[k].servo = (!held).then(|| servo(self.confinement.stress));
        }
        match self.upstream.face {
            UpstreamFace::Fixed => {}
            UpstreamFace::Piston if held => {}
            UpstreamFace::Piston => {
                dem.walls[UPSTREAM].servo = Some(servo(
                    self.upstream.stress.unwrap_or(self.confinement.stress),
                ));
            }
            UpstreamFace::Free => {
                dem.remove_wall(UPSTREAM);
            }
        }
        let walls = WallIndex::of(self.upstream.face);
        // The lattice: velocity inlet at x = 0, zero-pressure outlet at x = L.
        let [nx, ny, nz] = s.dims;
        let mut g = Geometry::new(nx, ny, nz);
        let u_lat = s.units.velocity_to_lattice(s.inlet_velocity);
        let r_hole = 0.5 * self.domain.outlet_diameter;
        let fluid_hole = self.outlet.fluid == FluidOutlet::Hole;
        let walled = self.domain.lateral_fluid == LateralFluid::Wall;
        let side = if walled { 1.0 } else { 0.0 };
        if walled {
            for f in [Face::YMin, Face::YMax, Face::ZMin, Face::ZMax] {
                g.set_face(f, |_, _| Node::Wall);
            }
        }
        // The inlet and outlet faces whole, their edges included: a fluid node beside a
        // lateral wall then gets its diagonal inflow from the inlet too (with wall
        // edges, 3.3% of Q would be missing on a 20 × 20 face).
        g.set_face(Face::XMin, |_, _| Node::Velocity([u_lat, 0.0, 0.0]));
        g.set_face(Face::XMax, |_, _| Node::Pressure(1.0));
        if fluid_hole {
            // The outlet plane is a wall for the fluid but for the hole: the layer of
            // nodes just past x = L.
            let xl = nx - 2 - s.buffer + 1;
            for z in 0..nz {
                for y in 0..ny {
                    let (py, pz) = (
                        (y as f64 + 0.5 - side) * dx - 0.5 * w,
                        (z as f64 + 0.5 - side) * dx - 0.5 * w,
                    );
                    if py * py + pz * pz >= r_hole * r_hole {
                        g.set(xl, y, z, Node::Wall);
                    }
                }
            }
        }
        let solver = lattice_solver(g, &self.lattice_section(s.tau), 0.0, env.pool)?;
        let coupler = Coupler::new(
            s.dims,
            s.units,
            s.tau,
            CouplerParams {
                weighting: self.coupling.weighting(),
                surface_point: self.coupling.surface_point(),
                depth: self.coupling.depth,
                map_grid: self.coupling.map_grid(MAP_GRID),
                periodic: [false, !walled, !walled],
                origin: [-0.5 * dx, (0.5 - side) * dx, (0.5 - side) * dx],
            },
        );
        if self.run.hold_grains {
            let p = &mut dem.particles;
            for i in 0..p.len() {
                p.fixed[i] = true;
                p.velocity[i] = Vec3::zeros();
                p.angular_velocity[i] = Vec3::zeros();
            }
        }
        if let Some(pool) = env.pool {
            dem = dem.with_pool(pool.clone());
        }
        let mut sys = CoupledSystem::new(solver, dem, coupler, substeps)?;
        if let Some(pool) = env.pool {
            sys = sys.with_pool(pool.clone());
        }
        sys.max_displacement = self.coupling.max_displacement;
        sys.force_relaxation = self.coupling.force_relaxation(FORCE_RELAXATION);
        if self.outlet.fast_grains == FastGrains::Release {
            // A grain ejected through the hole faster than the lattice follows is gone
            // a step or two later: the fluid lets go of it instead of the run stopping
            // (docs/sand_production.md, "Grains faster than the lattice") — from the
            // speed at which it would drive the pore fluid past the Mach guard.
            sys.exit = outlet_exit(&sys.dem.walls[walls.outlet], self.release_speed(&s.units));
        }
        let mut model = SandModel {
            case: self.clone(),
            setup: s.clone(),
            sys,
            walls,
            substeps,
            initial_mass: 0.0,
            prepared: prepared.summary,
            preparation_breaks: prepared.breaks,
            track: Track::default(),
            length: len,
            recorder: Recorder::new(&self.snapshots),
            pool: env.pool.cloned(),
            structure_seconds: 0.0,
        };
        model.set_areas();
        model.initial_mass = model.sys.dem.particles.mass.iter().sum();
        model.track.sample_mass = model.initial_mass;
        Ok(Box::new(model))
    }
}

/// A sample's structure for its absolute permeability (docs/sand_production.md, "The
/// sample's permeability"): the grains whose centres lie in `[x₀, L]` — x₀ the upstream
/// face rounded to the lattice, L the outlet plane — and their mirror images about the
/// outlet plane, in the periodic box `[x₀, 2L − x₀] × [0, W_y] × [0, W_z]`.
pub struct SampleStructure<'a> {
    /// The grains.
    pub particles: &'a dem::Particles,
    /// The outlet plane x = L (m).
    pub outlet_x: f64,
    /// The sample's upstream face (m).
    pub face_x: f64,
    /// The lateral walls' positions W_y, W_z (m).
    pub extent: [f64; 2],
    /// Lattice spacing (m).
    pub dx: f64,
    /// The fluid (sets Δt and the SI velocities; k does not depend on it).
    pub fluid: &'a BrineSection,
    /// Tolerance of the steady state.
    pub tolerance: f64,
    /// Simulated time of the structure (s), for the case's comment.
    pub time: f64,
}

impl SampleStructure<'_> {
    /// Writes `structures/structure_<name>.csv` and the `permeability` case
    /// `structures/structure_<name>.toml` in `out`; returns the case file's path.
    pub fn write(&self, out: &std::path::Path, name: &str) -> Result<std::path::PathBuf, RunError> {
        use std::fmt::Write as _;
        let (dx, len) = (self.dx, self.outlet_x);
        let half = (((len - self.face_x) / dx).round() as i64).max(2) as f64;
        let x0 = len - half * dx;
        let cells = |w: f64| ((w / dx).round() as i64).max(4) as f64;
        let (ny, nz) = (cells(self.extent[0]), cells(self.extent[1]));
        let p = self.particles;
        let mut csv = String::from("x,y,z,r\n");
        for i in 0..p.len() {
            let c = p.position[i];
            if c.x >= x0 && c.x <= len {
                let _ = writeln!(csv, "{},{},{},{}", c.x, c.y, c.z, p.radius[i]);
                let _ = writeln!(csv, "{},{},{},{}", 2.0 * len - c.x, c.y, c.z, p.radius[i]);
            }
        }
        let dir = out.join(STRUCTURES_DIR);
        std::fs::create_dir_all(&dir).map_err(|e| crate::output::io_err(&dir, e))?;
        let csv_name = format!("structure_{name}.csv");
        crate::output::write_atomic(&dir.join(&csv_name), csv.as_bytes())?;
        let f = self.fluid;
        let text = format!(
            "# The sand-production sample at snapshot {name} (t = {t} s), mirrored about the\n\
             # outlet plane and periodic: its absolute permeability (docs/sand_production.md).\n\
             kind = \"permeability\"\n\n\
             [fluid]\ndensity = {rho}\ndynamic_viscosity = {mu}\n\n\
             [lattice]\ndx = {dx}\ntau = {tau}\ncollision = \"trt\"\n\n\
             [structure]\ntype = \"spheres\"\nfile = \"{csv_name}\"\n\
             box_min = [{x0}, 0.0, 0.0]\nbox_max = [{x1}, {y1}, {z1}]\n\n\
             [run]\ntolerance = {tol}\ncheck_interval = 100\nmax_steps = 200000\n",
            t = self.time,
            rho = f.density,
            mu = f.dynamic_viscosity,
            tau = STRUCTURE_TAU,
            tol = self.tolerance,
            x1 = x0 + 2.0 * half * dx,
            y1 = ny * dx,
            z1 = nz * dx,
        );
        let path = dir.join(format!("structure_{name}.toml"));
        crate::output::write_atomic(&path, text.as_bytes())?;
        Ok(path)
    }
}

/// The absolute permeability (m²) of the structure case at `path`, solved here as
/// `lbdem run` would (the same steps and k), with its voxel porosity, the steps and
/// whether it converged.
pub fn solve_structure(
    path: &std::path::Path,
    pool: Option<&std::sync::Arc<rayon::ThreadPool>>,
) -> Result<(f64, f64, u64, bool), RunError> {
    let case = crate::Case::load(path)
        .map_err(|e| RunError::State(format!("the sample's structure {}: {e}", path.display())))?;
    let stop = std::sync::atomic::AtomicBool::new(false);
    let progress = crate::driver::Progress::hidden();
    let mut model = case.kind.build(&Build {
        pool,
        stop: &stop,
        progress: &progress,
        restoring: false,
        jobs: 1,
    })?;
    let (k, steps, converged) = crate::driver::converge(model.as_mut(), &stop)?;
    let units = *model.units().expect("a lattice");
    let porosity = model.engine().solver().map_or(f64::NAN, |s| {
        let g = s.geometry();
        (0..g.len()).filter(|&i| g.is_fluid(i)).count() as f64 / g.len() as f64
    });
    Ok((units.area_to_si(k), porosity, steps, converged))
}

/// Walls of the prepared box (the packing's numbering).
const UPSTREAM: usize = 0;
const OUTLET: usize = 1;
const LATERAL_Y: usize = 3;
const LATERAL_Z: usize = 5;

/// Where the walls are after the upstream face was set up.
#[derive(Clone, Copy, Debug)]
struct WallIndex {
    upstream: Option<usize>,
    outlet: usize,
    lateral: [usize; 2],
    fixed_lateral: [usize; 2],
}

impl WallIndex {
    fn of(face: UpstreamFace) -> Self {
        if face == UpstreamFace::Free {
            Self {
                upstream: None,
                outlet: OUTLET - 1,
                lateral: [LATERAL_Y - 1, LATERAL_Z - 1],
                fixed_lateral: [1, 3],
            }
        } else {
            Self {
                upstream: Some(UPSTREAM),
                outlet: OUTLET,
                lateral: [LATERAL_Y, LATERAL_Z],
                fixed_lateral: [2, 4],
            }
        }
    }
}

/// The sample as prepared, and what its preparation reports.
struct Prepared {
    system: DemSystem,
    summary: Map<String, Value>,
    /// The bonds that broke in the preparation (its stages' DEM times).
    breaks: Vec<dem::BreakRecord>,
}

impl SandProductionCase {
    /// Generates the sample against the outlet plane, compacts it along x (the lateral
    /// walls fixed at the domain's width, so that it fills the cross-section), then on
    /// all three axes to the confining stress, and bonds it. A sample read from
    /// `preparation.from` takes the place of the first stage: its box is moved against
    /// the outlet plane, centred across; an unbonded one is then compacted and bonded
    /// as a generated one, a bonded one keeps its bonds and is settled at the confining
    /// stress.
    fn prepare(&self, s: &SandSetup, env: &Build) -> Result<Prepared, RunError> {
        let (len, w) = (self.domain.length, self.domain.width);
        let c = &self.confinement;
        let hole_centre = Vec3::new(len, 0.5 * w, 0.5 * w);
        let r_hole = 0.5 * self.domain.outlet_diameter;
        // A resumed run imports the prepared sample: generate it, but no compaction.
        let max_steps = if env.restoring { 0 } else { c.max_steps };
        let imported = s.imported.as_deref();
        // A read sample and where it goes: its x_max face on the outlet plane, centred
        // in y and z.
        let placed = imported.map(|i| {
            let ext = i.hi - i.lo;
            let shift = Vec3::new(
                len - i.hi.x,
                0.5 * (w - ext.y) - i.lo.y,
                0.5 * (w - ext.z) - i.lo.z,
            );
            (i, shift)
        });
        let (origin, box_size) = match placed {
            Some((i, shift)) => (i.lo + shift, i.hi - i.lo),
            None => (
                Vec3::new(len - s.loose_length, 0.0, 0.0),
                Vec3::new(s.loose_length, w, w),
            ),
        };
        let spec = dem::PackingSpec {
            count: s.count,
            radii: s.grains.radii(),
            box_size,
            origin,
            hole: (s.opens == HoleOpens::Compaction).then_some((OUTLET, hole_centre, r_hole)),
            material: s.grains.material(),
            seed: s.grains.seed,
            stress: c.stress,
            confinement: Confinement::Walls([true, false, false, false, false, false]),
            stress_tolerance: c.tolerance,
            volume_tolerance: 1e-5,
            kinetic_tolerance: 1e-3,
            dt_fraction: c.dt_fraction,
            max_steps: if imported.is_some() { 0 } else { max_steps },
            bonds: None,
        };
        env.progress.set_length(3 * c.max_steps);
        let mut interrupted = false;
        let observe = |steps| {
            env.progress.update(steps, "compacting along x".into());
            interrupted = env.stop.load(Ordering::Relaxed);
            !interrupted
        };
        let packing = match placed {
            Some((i, shift)) => {
                let particles = imported_particles(i, shift)?;
                dem::pack_observed(&spec, particles, env.pool.cloned(), observe)?
            }
            None => dem::generate_packing_observed(&spec, env.pool.cloned(), observe)?,
        };
        // A read sample had its first stage in its own case.
        let axial_steps = packing.steps;
        let axial_settled = packing.settled || imported.is_some();
        let mut sys = packing.system;
        let bonded = imported.is_some_and(ImportedSample::bonded);
        if let Some(i) = imported.filter(|i| i.bonded()) {
            sys.params.bond_model = s.bonds.model;
            sys.add_bonds(i.sample.bonds.clone())?;
        }
        // Stage 2: the three axes to the confining stress; stage 3, after bonding: the
        // same again, so that the bonds take over the contacts' load (a bond replaces
        // the pair's Hertz contact, unloaded at bonding) before the fluid comes on.
        let stage = Compaction {
            servo: [true, false, false, true, false, true],
            max_steps,
            ..Compaction::of(&spec)
        };
        let gap = s.bonds.gap.unwrap_or(1e-3 * s.grains.radius_min);
        let mut stages = [(0u64, false); 2];
        let mut bonds = 0;
        for (k, label) in [
            "compacting to the confining stress",
            "settling the bonded sample",
        ]
        .into_iter()
        .enumerate()
        {
            if env.restoring {
                break;
            }
            // A bonded sample skips the unbonded compaction: it is cemented already.
            if k == 0 && bonded {
                stages[0] = (0, true);
                bonds = sys.bonds.iter().filter(|b| b.intact).count();
                continue;
            }
            if k == 1 {
                // The compacted sample is renumbered in memory in spatial order (ids
                // kept), so that the bonds made next, and the contacts, join particles
                // near in the arrays: the generator placed them at random
                // (docs/performance.md, "The particles' order in memory").
                sys.sort_spatially();
                if !bonded {
                    bonds = sys.bond_touching(&s.bonds.params(DEFAULT_BOND_MODULUS), gap);
                }
                // The bonded sample settles at a step the bonds allow too (stiff bonds
                // would blow up at the compaction's fraction of the Rayleigh step).
                sys.params.dt = sys.params.dt.min(sys.bond_time_step());
            }
            if k == 1 && s.opens == HoleOpens::Bonded {
                // The cemented sample settles with the hole open: what its stored
                // stress breaks off over the hole leaves in the damped DEM, before the
                // fluid comes on.
                sys.walls[OUTLET].hole = Some((hole_centre, r_hole));
                dem::update_areas(&mut sys);
            }
            if interrupted {
                continue;
            }
            sys.params.local_damping = 0.3;
            let base = (k as u64 + 1) * c.max_steps;
            stages[k] = dem::compact(&mut sys, &stage, &mut |steps| {
                env.progress.update(base + steps, label.into());
                interrupted = env.stop.load(Ordering::Relaxed);
                !interrupted
            });
            sys.params.local_damping = 0.0;
        }
        let settled = stages[1].1;
        // The fluid comes on with the grains' spin reset: what motion the settling
        // leaves (its kinetic energy below 10⁻³ of the elastic one) is mostly the spin of
        // rattlers, which nothing damps in the DEM (a grain that touches only
        // frictionless walls, or nothing, feels no torque, and local damping scales with
        // the torque) — up to 4 000 rad/s, 2 m/s at the surface, which the coupling would
        // impose on the pore fluid (lattice Mach 0.3 within 14 steps). The grains'
        // velocities are kept: those are the motion the preparation left, e.g. of grains
        // leaving over the hole.
        let residual_energy = sys.particles.kinetic_energy();
        if !env.restoring {
            sys.particles.angular_velocity.fill(Vec3::zeros());
        }
        dem::update_areas(&mut sys);
        let lost = sys.removed.len();
        sys.removed.clear();
        let breaks = std::mem::take(&mut sys.breaks);
        // The injection's logs (`/removed`, `/breaks`) are on its clock, the time
        // series': the DEM's starts again at 0 with the fluid (the preparation's
        // breaks keep the preparation's DEM times).
        sys.time = 0.0;
        let preparation_breaks = breaks.len();
        if s.opens == HoleOpens::Bonded && sys.walls[OUTLET].hole.is_none() {
            // A resumed run skips the stages: its state comes from the checkpoint.
            sys.walls[OUTLET].hole = Some((hole_centre, r_hole));
            dem::update_areas(&mut sys);
        }
        let mut m = Map::new();
        m.insert("preparation_axial_steps".into(), json!(axial_steps));
        m.insert("preparation_axial_settled".into(), json!(axial_settled));
        m.insert("preparation_steps".into(), json!(stages[0].0));
        m.insert("preparation_settled".into(), json!(stages[0].1));
        m.insert("preparation_bonded_steps".into(), json!(stages[1].0));
        m.insert("preparation_bonded_settled".into(), json!(settled));
        m.insert("preparation_broken_bonds".into(), json!(preparation_breaks));
        m.insert("preparation_interrupted".into(), json!(interrupted));
        m.insert("preparation_lost_grains".into(), json!(lost));
        m.insert(
            "preparation_residual_kinetic_energy_j".into(),
            json!(residual_energy),
        );
        m.insert("bond_count".into(), json!(bonds));
        if let Some(i) = imported {
            m.insert(
                "preparation_from".into(),
                json!(i.path.display().to_string()),
            );
        }
        m.insert(
            "preparation_wall_stress_pa".into(),
            json!(sys.walls.iter().map(|w| w.stress()).collect::<Vec<_>>()),
        );
        m.insert(
            "sample_length_m".into(),
            json!(len - sys.walls[UPSTREAM].point.x),
        );
        if !settled && !env.restoring {
            eprintln!(
                "warning: the sample did not settle at confinement.stress within confinement.max_steps = {} (stress within {}); the run goes on from it as it is",
                c.max_steps, c.tolerance
            );
        }
        Ok(Prepared {
            system: sys,
            summary: m,
            breaks,
        })
    }
}

/// The grains of a read sample, moved by `shift`, with their ids, masses and motion.
fn imported_particles(i: &ImportedSample, shift: Vec3) -> Result<dem::Particles, RunError> {
    let s = &i.sample;
    let mut p = dem::Particles::new();
    for k in 0..s.id.len() {
        let at = p
            .insert(
                s.id[k],
                Vec3::from(s.position[k]) + shift,
                s.radius[k],
                s.mass[k],
                0,
            )
            .map_err(|e| RunError::State(format!("{}: {e}", i.path.display())))?;
        p.velocity[at] = Vec3::from(s.velocity[k]);
        p.angular_velocity[at] = Vec3::from(s.angular_velocity[k]);
    }
    Ok(p)
}

/// What a run accumulates between rows.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
struct Track {
    /// Produced mass at the earlier rows, `(time, mass)`, for the rate and the window.
    history: Vec<(f64, f64)>,
    /// Produced rate of the last row (kg/s).
    rate: f64,
    /// Steady-state time (s).
    steady_at: Option<f64>,
    /// Permeability k₀ (m²) with the time of its row (s), when the flow had developed
    /// (the steady-state test starts from it), and the last k.
    k0: Option<(f64, f64)>,
    k: f64,
    porosity0: Option<f64>,
    porosity: f64,
    /// Mass of the grains at the start (kg).
    sample_mass: f64,
    /// Fluid mass through the last fluid layer since the start (kg), summed every step.
    outflow: f64,
    /// Fluid mass through the first fluid layer since the start (kg).
    inflow: f64,
    /// `outflow` and the time at the previous row.
    outflow_row: (f64, f64),
    /// The sample's absolute permeability (m²) at its first and last evaluation.
    structure_k0: Option<f64>,
    structure_k: Option<f64>,
    /// Mass of the largest bonded cluster (the sample) at the first row (kg).
    sample_mass0: Option<f64>,
    /// Ids of the grains the coupling let go of over the hole, sorted.
    released: Vec<u64>,
    /// The pressure drop over the sample summed over the rows after t = 0 (Pa), and
    /// their number: the run's mean drawdown (`mean_pressure_drop_pa`).
    drawdown: (f64, u64),
}

impl Track {
    /// The steady-state test at the row of time `t` with `mass` produced so far (pushed
    /// onto `history`): steady when the produced rate over the last `window`, which
    /// starts once the flow has developed, stayed below `threshold` (kg/s). A later
    /// window above it ends the steady state, so `steady_at` is the start of the run's
    /// last steady stretch, the one it ended in. (Until 2026-12-25 the first window
    /// below the threshold was kept: the drawdown example was steady at 0.0012 s, its
    /// first window, with every grain of its 0.006 s produced after it.)
    fn update_steady(&mut self, t: f64, mass: f64, window: f64, threshold: f64) {
        let Some((developed, _)) = self.k0 else {
            return;
        };
        if t - window < developed {
            return;
        }
        let Some(&(t0, m0)) = self.history.iter().rev().find(|(ti, _)| *ti <= t - window) else {
            return;
        };
        if (mass - m0) / (t - t0) < threshold {
            self.steady_at.get_or_insert(t);
        } else {
            self.steady_at = None;
        }
    }

    /// The mean pressure drop over the sample of the rows after t = 0 (Pa).
    fn mean_drawdown(&self) -> Option<f64> {
        let (sum, rows) = self.drawdown;
        (rows > 0).then(|| sum / rows as f64)
    }
}

/// A sand-production run.
struct SandModel {
    case: SandProductionCase,
    setup: SandSetup,
    sys: CoupledSystem,
    walls: WallIndex,
    substeps: u32,
    initial_mass: f64,
    prepared: Map<String, Value>,
    /// The preparation's broken-bond log (`/preparation_breaks`).
    preparation_breaks: Vec<dem::BreakRecord>,
    track: Track,
    length: f64,
    /// The snapshots.
    recorder: Recorder,
    /// The run's thread pool, for the sample's permeability solves.
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    /// Wall time spent in the permeability solves (s), for the summary.
    structure_seconds: f64,
}

/// Snapshots by default per run (`snapshots.interval` = duration / 10).
const DEFAULT_SNAPSHOTS: f64 = 10.0;
/// The fluid with every n-th snapshot by default.
const DEFAULT_FLUID_EVERY: u64 = 5;
/// The sample's permeability with every n-th snapshot by default.
const DEFAULT_PERMEABILITY_EVERY: u64 = 5;
/// Default tolerance of the permeability's steady state.
const DEFAULT_PERMEABILITY_TOLERANCE: f64 = 1e-5;
/// τ of the permeability solves (TRT with Λ = 3/16: k does not depend on it).
const STRUCTURE_TAU: f64 = 1.0;
/// The folder of the structures in the output directory.
pub const STRUCTURES_DIR: &str = "structures";

impl SandModel {
    /// The logs, replaced whole: the produced grains and the injection's broken bonds
    /// (`/removed`, `/breaks`), and the preparation's broken bonds
    /// (`/preparation_breaks`).
    fn write_logs(&self, results: &ResultsFile) -> Result<(), RunError> {
        write_dem_records(results, &self.sys.dem)?;
        write_breaks(results, "preparation_breaks", &self.preparation_breaks)
    }

    /// Lattice steps between snapshots: `snapshots.interval` in whole output intervals.
    fn snapshot_steps(&self) -> u64 {
        let (_, check) = self.case.run.steps(self.setup.units.dt);
        let interval = self
            .case
            .snapshots
            .interval
            .unwrap_or(self.case.run.duration / DEFAULT_SNAPSHOTS);
        let every = ((interval / (check as f64 * self.setup.units.dt)).round() as u64).max(1);
        every * check
    }

    /// The sample's structure at this moment (docs/sand_production.md, "The sample's
    /// permeability"): the upstream face and the lateral walls' positions.
    fn structure(&self) -> SampleStructure<'_> {
        let wl = &self.sys.dem.walls;
        let [ly, lz] = self.walls.lateral;
        SampleStructure {
            particles: &self.sys.dem.particles,
            outlet_x: self.length,
            face_x: self.upstream_x(),
            extent: [wl[ly].point.y, wl[lz].point.z],
            dx: self.setup.units.dx,
            fluid: &self.case.fluid,
            tolerance: self
                .case
                .snapshots
                .permeability_tolerance
                .unwrap_or(DEFAULT_PERMEABILITY_TOLERANCE),
            time: self.time(),
        }
    }

    /// Takes a snapshot when one is due: every `snapshots.interval`, and at the end.
    fn take_snapshot(&mut self, results: &mut ResultsFile) -> Result<(), RunError> {
        let steps = self.sys.steps();
        let last = steps >= self.schedule().max_steps;
        if steps % self.snapshot_steps() != 0 && !last {
            return Ok(());
        }
        let index = self.recorder.state.count;
        let t = self.time();
        let Some(name) = self.recorder.take(results, steps, t, &self.sys.dem)? else {
            return Ok(());
        };
        let snaps = &self.case.snapshots;
        let fluid_every = snaps.fluid_every.unwrap_or(DEFAULT_FLUID_EVERY);
        if index % fluid_every == 0 || last {
            let s = &self.setup;
            write_fluid_in(
                results,
                &format!("snapshots/{name}/fluid"),
                &self.sys.lbm,
                &s.units,
            )?;
            let gamma = self.sys.coupler.solid_fraction_field();
            results.write_field(
                &format!("snapshots/{name}/fluid"),
                "solid_fraction",
                s.dims,
                &gamma,
            )?;
            if self.recorder.paraview {
                let fields = FluidFields::of(&self.sys.lbm, &s.units, Some(&gamma));
                let dx = s.units.dx;
                let origin = self.sys.coupler.params().origin;
                self.recorder
                    .write_fluid(results.dir(), &name, t, s.dims, origin, dx, &fields)?;
            }
        }
        let every = snaps
            .permeability_every
            .unwrap_or(DEFAULT_PERMEABILITY_EVERY);
        if every > 0 && (index % every == 0 || last) {
            let clock = std::time::Instant::now();
            let path = self.structure().write(results.dir(), &name)?;
            let (k, porosity, steps, converged) = solve_structure(&path, self.pool.as_ref())?;
            self.structure_seconds += clock.elapsed().as_secs_f64();
            let tr = &mut self.track;
            tr.structure_k0.get_or_insert(k);
            let ratio = k / tr.structure_k0.unwrap_or(k);
            tr.structure_k = Some(k);
            results.append_to(
                "structure_time_s",
                t,
                &[
                    ("structure_permeability_m2", k),
                    ("structure_permeability_ratio", ratio),
                    ("structure_porosity", porosity),
                    ("structure_steps", steps as f64),
                    ("structure_converged", f64::from(u8::from(converged))),
                ],
            )?;
        }
        Ok(())
    }

    /// x of the sample's upstream face: the wall's, or the rearmost grain's back.
    fn upstream_x(&self) -> f64 {
        match self.walls.upstream {
            Some(k) => self.sys.dem.walls[k].point.x,
            None => {
                let p = &self.sys.dem.particles;
                (0..p.len())
                    .map(|i| p.position[i].x - p.radius[i])
                    .fold(self.length, f64::min)
            }
        }
    }

    /// Wall areas: the lateral walls span the sample's length.
    fn set_areas(&mut self) {
        let w = self.case.domain.width;
        let ls = (self.length - self.upstream_x()).max(0.0);
        let hole = PI * 0.25 * self.case.domain.outlet_diameter.powi(2);
        let walls = &mut self.sys.dem.walls;
        for k in self
            .walls
            .lateral
            .into_iter()
            .chain(self.walls.fixed_lateral)
        {
            walls[k].area = Some(ls * w);
        }
        walls[self.walls.outlet].area = Some(w * w - hole);
        if let Some(k) = self.walls.upstream {
            walls[k].area = Some(w * w);
        }
    }

    fn produced(&self) -> (f64, usize) {
        let r = &self.sys.dem.removed;
        // A fold from +0: `sum` of no grains is −0.0.
        (r.iter().fold(0.0, |m, x| m + x.mass), r.len())
    }

    /// Plane-averaged pressure (Pa, gauge) of lattice plane `x`.
    fn plane_pressure(&self, x: usize) -> f64 {
        let solver = &self.sys.lbm;
        let [nx, ny, nz] = solver.geometry().dims();
        let (mut sum, mut n) = (0.0, 0usize);
        for z in 0..nz {
            for y in 0..ny {
                let i = x + nx * (y + ny * z);
                if solver.geometry().is_fluid(i) {
                    sum += solver.moments(i).0;
                    n += 1;
                }
            }
        }
        if n == 0 {
            return 0.0;
        }
        let u = &self.setup.units;
        (sum / n as f64 - 1.0) / 3.0 * u.rho * (u.dx / u.dt).powi(2)
    }

    /// Mass flux (kg/s) through lattice plane `x`.
    fn plane_flux(&self, x: usize) -> f64 {
        use rayon::prelude::*;
        let solver = &self.sys.lbm;
        let [nx, ny, nz] = solver.geometry().dims();
        // Each line of z is summed alone (each node's populations are 19 cache misses:
        // the plane is strided), then the lines in order: the same for any thread count.
        let line = |z: usize| {
            let mut j = 0.0;
            for y in 0..ny {
                let (rho, u) = solver.moments(x + nx * (y + ny * z));
                j += rho * u[0];
            }
            j
        };
        let lines = || (0..nz).into_par_iter().map(line).collect::<Vec<f64>>();
        let lines = match &self.pool {
            Some(pool) => pool.install(lines),
            None => lines(),
        };
        let j: f64 = lines.iter().sum();
        let un = &self.setup.units;
        j * un.rho * un.dx * un.dx * un.dx / un.dt
    }

    /// The largest lattice Mach number of the pore fluid, and its node: the nodes less
    /// than half covered by grains. A covered node moves with its grain, whose speed the
    /// coupling bounds by `coupling.max_displacement` instead.
    fn fastest_pore_node(&self) -> (f64, usize) {
        let gamma = self.sys.coupler.solid_fraction_field();
        let solver = &self.sys.lbm;
        let g = solver.geometry();
        let (mut max, mut at) = (0.0f64, 0);
        for (i, &c) in gamma.iter().enumerate() {
            if c < 0.5 && g.is_fluid(i) {
                let (_, u) = solver.moments(i);
                let v = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
                if v > max {
                    (max, at) = (v, i);
                }
            }
        }
        ((3.0 * max).sqrt(), at)
    }

    /// The fastest grain: its id, speed (m/s) and the lattice Mach number of that speed.
    fn fastest_grain(&self) -> Option<(u64, f64, f64)> {
        let p = &self.sys.dem.particles;
        let u = &self.setup.units;
        (0..p.len())
            .map(|i| (p.id[i], p.velocity[i].norm()))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, v)| (id, v, v * u.dt / u.dx * 3f64.sqrt()))
    }

    /// Porosity of the sample region (upstream face to outlet plane).
    fn porosity(&self, x_up: f64) -> f64 {
        let w = self.case.domain.width;
        let v = w * w * (self.length - x_up);
        let p = &self.sys.dem.particles;
        let solid: f64 = (0..p.len())
            .filter(|&i| p.position[i].x >= x_up)
            .map(|i| 4.0 / 3.0 * PI * p.radius[i].powi(3))
            .sum();
        1.0 - solid / v
    }

    /// Pressure drop (Pa) over the sample, between the node plane two cells upstream of
    /// its face and the first one past the outlet plane, and the Darcy permeability (m²)
    /// it gives, `k = μ u_s L / Δp` (u_s = Q / A).
    fn darcy(&self, x_up: f64) -> (f64, f64) {
        let dx = self.setup.units.dx;
        let plane = (((x_up / dx) + 0.5).floor() as i64 - 2).max(1) as usize;
        // The first node layer past the outlet plane x = L.
        let down = self.setup.dims[0] - 1 - self.setup.buffer;
        let dp = self.plane_pressure(plane) - self.plane_pressure(down);
        let ls = (down - plane) as f64 * dx;
        let mu = self.case.fluid.dynamic_viscosity;
        let k = if dp > 0.0 {
            mu * self.setup.inlet_velocity * ls / dp
        } else {
            f64::NAN
        };
        (dp, k)
    }
}

impl Model for SandModel {
    fn engine(&self) -> &dyn Engine {
        &self.sys
    }
    fn engine_mut(&mut self) -> &mut dyn Engine {
        &mut self.sys
    }
    fn units(&self) -> Option<&Units> {
        Some(&self.setup.units)
    }
    /// The driver checks for a non-finite state; the Mach guard is the kind's own, on the
    /// pore fluid only ([`SandModel::fastest_pore_node`]).
    fn guards(&self) -> Guards {
        Guards {
            max_mach: f64::INFINITY,
            unstable_fix: "lower injection.rate or refine lattice.dx (both raise τ)".into(),
            mach_fix: "lower injection.rate or lattice.max_mach's margin (leave lattice.tau out to derive it)".into(),
            particle_fix: "raise coupling.substeps or lower confinement.dt_fraction".into(),
            max_overlap: super::MAX_OVERLAP,
        }
    }
    fn schedule(&self) -> Schedule {
        let (steps, check_interval) = self.case.run.steps(self.setup.units.dt);
        Schedule {
            max_steps: steps,
            check_interval,
            tolerance: None,
            per_step: false,
            record_initial: true,
            snapshots: true,
        }
    }
    fn observe(&mut self, sums: Option<&lbm::FluidSums>, _: u64) -> Result<Observation, RunError> {
        self.set_areas();
        let t = self.time();
        let (mass, count) = self.produced();
        let x_up = self.upstream_x();
        let porosity = self.porosity(x_up);
        let (dp, k) = self.darcy(x_up);
        let flux_out = self.plane_flux(self.setup.dims[0] - 2);
        let (mach, node) = self.fastest_pore_node();
        if mach > self.case.lattice.max_mach {
            let [nx, ny, _] = self.setup.dims;
            let (x, y, z) = (node % nx, node / nx % ny, node / (nx * ny));
            return Err(RunError::Unstable {
                step: self.sys.lbm.time_step(),
                what: format!(
                    "the pore fluid's lattice Mach number {mach:.3} exceeded lattice.max_mach = {}",
                    self.case.lattice.max_mach
                ),
                place: format!("pore node ({x}, {y}, {z})"),
                hint: mach_hint(mach, self.fastest_grain()),
            });
        }
        let run = &self.case.run;
        let tr = &mut self.track;
        tr.rate = match tr.history.last() {
            Some(&(t0, m0)) if t > t0 => (mass - m0) / (t - t0),
            _ => 0.0,
        };
        tr.history.push((t, mass));
        if t > 0.0 && dp.is_finite() {
            tr.drawdown.0 += dp;
            tr.drawdown.1 += 1;
        }
        let mean_outflow = if t > tr.outflow_row.1 {
            (tr.outflow - tr.outflow_row.0) / (t - tr.outflow_row.1)
        } else {
            0.0
        };
        tr.outflow_row = (tr.outflow, t);
        tr.porosity = porosity;
        tr.porosity0.get_or_insert(porosity);
        tr.k = k;
        // k₀: the first k once the flow has developed (the outflow within 10% of the
        // inflow), or from `run.permeability_after` on.
        let inflow = self.case.injection.rate * self.case.fluid.density;
        let developed = match run.permeability_after {
            Some(after) => t >= after,
            None => (flux_out - inflow).abs() <= 0.1 * inflow,
        };
        if tr.k0.is_none() && developed && k.is_finite() {
            tr.k0 = Some((t, k));
        }
        let window = run.steady_window.unwrap_or(0.2 * run.duration);
        let threshold = run.steady_rate.unwrap_or(1e-3 * tr.sample_mass);
        tr.update_steady(t, mass, window, threshold);
        let dem = &self.sys.dem;
        let fragments = dem::Fragments::of(&dem.particles, &dem.bonds);
        let sample_mass = fragments.masses.first().copied().unwrap_or(0.0);
        tr.sample_mass0.get_or_insert(sample_mass);
        let tr = &self.track;
        let intact = dem.bonds.iter().filter(|b| b.intact).count();
        let shear = dem
            .breaks
            .iter()
            .filter(|b| b.mode == dem::BreakMode::Shear)
            .count();
        let tension = dem.breaks.len() - shear;
        let wl = &dem.walls;
        let [ly, lz] = self.walls.lateral;
        let sums = sums.cloned().unwrap_or_default();
        let n = sums.nodes.max(1) as f64;
        let mean_u = self.setup.units.velocity_to_si(sums.velocity[0] / n);
        let k_ratio = match tr.k0 {
            Some((_, k0)) if k.is_finite() => k / k0,
            _ => f64::NAN,
        };
        let row = vec![
            ("produced_mass_kg", mass),
            ("produced_count", count as f64),
            ("produced_rate_kg_s", tr.rate),
            ("porosity", porosity),
            ("intact_bonds", intact as f64),
            ("broken_bonds_tension", tension as f64),
            ("broken_bonds_shear", shear as f64),
            ("mean_fluid_velocity_m_s", mean_u),
            ("outlet_mass_flux_kg_s", flux_out),
            ("outflow_mass_kg", tr.outflow),
            ("inflow_mass_kg", tr.inflow),
            ("mean_outflow_kg_s", mean_outflow),
            ("pressure_drop_pa", dp),
            ("permeability_m2", if k.is_finite() { k } else { 0.0 }),
            (
                "permeability_ratio",
                if k_ratio.is_finite() { k_ratio } else { 0.0 },
            ),
            ("wall_stress_y_pa", wl[ly].stress()),
            ("wall_stress_z_pa", wl[lz].stress()),
            ("wall_position_y_m", wl[ly].point.y),
            ("wall_position_z_m", wl[lz].point.z),
            ("upstream_face_x_m", x_up),
            ("outlet_wall_stress_pa", wl[self.walls.outlet].stress()),
            ("kinetic_energy_j", dem.particles.kinetic_energy()),
            (
                "max_particle_speed_m_s",
                dem.particles
                    .velocity
                    .iter()
                    .map(|v| v.norm())
                    .fold(0.0, f64::max),
            ),
            ("max_mach", mach),
            ("sample_mass_kg", sample_mass),
            (
                "detached_mass_kg",
                tr.sample_mass0.unwrap_or(sample_mass) - sample_mass,
            ),
            ("loose_mass_kg", fragments.detached_mass()),
            ("loose_count", fragments.detached_count() as f64),
            (
                "fragment_count",
                fragments.sizes.len().saturating_sub(1) as f64,
            ),
            ("released_count", tr.released.len() as f64),
        ];
        let done = run.stop_at_steady && tr.steady_at.is_some();
        Ok(Observation {
            more_rows: Vec::new(),
            row,
            monitor: None,
            message: format!(
                "t = {:.4} s, produced {:.3e} kg ({count} grains), {} bonds broken",
                t,
                mass,
                tension + shear
            ),
            done,
        })
    }

    /// The track, the initial mass, the sub-steps and the preparation's figures (a
    /// resumed run does not prepare the sample again).
    fn extra_state(&self) -> Vec<u8> {
        let prepared = prepared_to_json(&self.prepared);
        crate::checkpoint::encode(&(
            &self.track,
            self.initial_mass,
            self.substeps,
            prepared,
            &self.recorder.state,
            self.structure_seconds,
            &self.preparation_breaks,
        ))
    }
    fn restore_extra(&mut self, bytes: &[u8]) -> Result<(), RunError> {
        let (track, initial_mass, substeps, prepared, recorder, seconds, breaks): (
            Track,
            f64,
            u32,
            String,
            crate::snapshots::RecorderState,
            f64,
            Vec<dem::BreakRecord>,
        ) = crate::checkpoint::decode(bytes)?;
        self.preparation_breaks = breaks;
        self.track = track;
        self.recorder.state = recorder;
        self.structure_seconds = seconds;
        self.initial_mass = initial_mass;
        self.substeps = substeps;
        self.sys.substeps = substeps;
        self.prepared = prepared_from_json(&prepared)?;
        Ok(())
    }

    /// A grain that outran the coupling, placed against the hole: one over the hole is
    /// being ejected (docs/sand_production.md, "The lattice step"), which a stronger
    /// cement or a finer lattice prevents, not more DEM sub-steps.
    fn explain(&self, err: RunError) -> RunError {
        let RunError::Coupling(coupling::CouplingError::TooFast {
            id,
            moved,
            limit,
            step,
        }) = err
        else {
            return err;
        };
        let dem = &self.sys.dem;
        let p = &dem.particles;
        let outlet = &dem.walls[self.walls.outlet];
        let (Some(i), Some((centre, _)), Some(exit)) =
            (p.index_of(id), outlet.hole, outlet_exit(outlet, 0.0))
        else {
            return err;
        };
        let (d, v) = (p.position[i] - centre, p.velocity[i]);
        // The outlet plane is normal to x.
        let (off_axis, upstream) = (d.y.hypot(d.z), -d.x);
        RunError::Unstable {
            step,
            what: format!(
                "grain {id} moved {moved:.3} Δx in one lattice step, more than the coupling follows ({limit} Δx)"
            ),
            place: format!(
                "grain {id}, {:.2} mm off the hole's axis and {:.2} mm upstream of the outlet plane, moving at {:.3} m/s",
                off_axis * 1e3,
                upstream * 1e3,
                v.norm()
            ),
            hint: too_fast_hint(exit.contains(&p.position[i], p.radius[i])),
        }
    }

    /// Integrates the flow through the first and the last fluid layers (two node planes
    /// a step).
    fn after_step(&mut self) {
        let dt = self.setup.units.dt;
        let q = self.plane_flux(self.setup.dims[0] - 2);
        self.track.outflow += q * dt;
        let q = self.plane_flux(1);
        self.track.inflow += q * dt;
        for &id in self.sys.released() {
            if let Err(at) = self.track.released.binary_search(&id) {
                self.track.released.insert(at, id);
            }
        }
    }

    /// The logs of produced grains and broken bonds, rewritten at every row, and a
    /// snapshot when one is due.
    fn snapshot(&mut self, results: &mut ResultsFile) -> Result<(), RunError> {
        self.write_logs(results)?;
        self.take_snapshot(results)
    }

    fn finish(
        &mut self,
        results: &ResultsFile,
        out: &OutputDir,
        stats: &RunStats,
    ) -> Result<Map<String, Value>, RunError> {
        let curves = match &self.case.relative_permeability {
            Some(r) if !stats.interrupted => self.relative_permeability(r, results, out)?,
            _ => Map::new(),
        };
        let (s, sys, tr) = (&self.setup, &self.sys, &self.track);
        write_fluid(results, &sys.lbm, &s.units)?;
        results.write_field(
            "fluid",
            "solid_fraction",
            s.dims,
            &sys.coupler.solid_fraction_field(),
        )?;
        write_dem_state(results, "", &sys.dem)?;
        self.write_logs(results)?;
        write_spheres_csv(&out.file("spheres.csv"), &sys.dem)?;
        let (mass, count) = self.produced();
        let remaining: f64 = sys.dem.particles.mass.iter().sum();
        let shear = sys
            .dem
            .breaks
            .iter()
            .filter(|b| b.mode == dem::BreakMode::Shear)
            .count();
        let mut m = self.prepared.clone();
        m.insert("produced_mass_kg".into(), json!(mass));
        m.insert("produced_count".into(), json!(count));
        // The onset of sanding and of the cement's failure in the injection, on its
        // clock (the logs are in time order).
        m.insert(
            "first_produced_time_s".into(),
            json!(sys.dem.removed.first().map(|r| r.time)),
        );
        m.insert(
            "first_break_time_s".into(),
            json!(sys.dem.breaks.first().map(|b| b.time)),
        );
        m.insert("initial_particle_mass_kg".into(), json!(self.initial_mass));
        m.insert("remaining_particle_mass_kg".into(), json!(remaining));
        m.insert("particle_count".into(), json!(sys.dem.particles.len()));
        m.insert("steady_state".into(), json!(tr.steady_at.is_some()));
        m.insert("steady_state_time_s".into(), json!(tr.steady_at));
        m.insert("initial_porosity".into(), json!(tr.porosity0));
        m.insert("final_porosity".into(), json!(tr.porosity));
        m.insert("broken_bonds".into(), json!(sys.dem.breaks.len()));
        m.insert(
            "broken_bonds_tension".into(),
            json!(sys.dem.breaks.len() - shear),
        );
        m.insert("broken_bonds_shear".into(), json!(shear));
        m.insert(
            "intact_bonds".into(),
            json!(sys.dem.bonds.iter().filter(|b| b.intact).count()),
        );
        m.insert(
            "initial_permeability_m2".into(),
            json!(tr.k0.map(|(_, k0)| k0)),
        );
        m.insert(
            "final_permeability_m2".into(),
            json!(tr.k.is_finite().then_some(tr.k)),
        );
        m.insert(
            "permeability_ratio".into(),
            json!(tr.k0.filter(|_| tr.k.is_finite()).map(|(_, k0)| tr.k / k0)),
        );
        let fragments = dem::Fragments::of(&sys.dem.particles, &sys.dem.bonds);
        let sample_mass = fragments.masses.first().copied().unwrap_or(0.0);
        m.insert(
            "detached_mass_kg".into(),
            json!(tr.sample_mass0.unwrap_or(sample_mass) - sample_mass),
        );
        m.insert("loose_mass_kg".into(), json!(fragments.detached_mass()));
        m.insert("loose_count".into(), json!(fragments.detached_count()));
        m.insert(
            "fragment_count".into(),
            json!(fragments.sizes.len().saturating_sub(1)),
        );
        m.insert("released_count".into(), json!(tr.released.len()));
        m.insert(
            "structure_permeability_initial_m2".into(),
            json!(tr.structure_k0),
        );
        m.insert(
            "structure_permeability_final_m2".into(),
            json!(tr.structure_k),
        );
        m.insert(
            "structure_permeability_ratio".into(),
            json!(tr.structure_k0.zip(tr.structure_k).map(|(a, b)| b / a)),
        );
        m.insert(
            "structure_permeability_wall_time_s".into(),
            json!(self.structure_seconds),
        );
        m.insert("snapshots".into(), json!(self.recorder.state.count));
        m.insert("sample_min_x_m".into(), json!(self.upstream_x()));
        m.insert("tau".into(), json!(s.tau));
        m.insert("substeps".into(), json!(self.substeps));
        m.insert("dem_dt_s".into(), json!(sys.dem.params.dt));
        m.insert("map_grid".into(), json!(sys.coupler.params().map_grid));
        m.insert(
            "injection_rate_m3_s".into(),
            json!(self.case.injection.rate),
        );
        m.insert(
            "confining_stress_pa".into(),
            json!(self.case.confinement.stress),
        );
        m.insert(
            "tensile_strength_pa".into(),
            json!(self.setup.bonds.tensile_strength),
        );
        // The drawdown against the cement, what decides whether the flow breaks the
        // sample (docs/sand_production.md, "What decides").
        let drawdown = tr.mean_drawdown();
        m.insert("mean_pressure_drop_pa".into(), json!(drawdown));
        m.insert(
            "drawdown_to_strength".into(),
            json!(drawdown.map(|dp| dp / self.setup.bonds.tensile_strength)),
        );
        m.insert("bond_model".into(), json!(self.setup.bonds.model));
        m.insert(
            "cells_per_diameter".into(),
            json!(2.0 * self.setup.mean_radius / self.case.lattice.dx),
        );
        m.extend(curves);
        Ok(m)
    }
}

impl SandModel {
    /// The relative-permeability curves of the structures `r` names: each solved by the
    /// `relative_permeability` kind into `relative_permeability/<which>/` (its own
    /// results, summary and CSV), copied into `/relative_permeability/<which>` and the
    /// summary's `relative_permeability_<which>`.
    fn relative_permeability(
        &self,
        r: &SandRelperm,
        results: &ResultsFile,
        out: &OutputDir,
    ) -> Result<Map<String, Value>, RunError> {
        let mut m = Map::new();
        let root = out.path().join("relative_permeability");
        std::fs::create_dir_all(&root).map_err(|e| crate::output::io_err(&root, e))?;
        let dir = std::path::absolute(out.path()).unwrap_or_else(|_| out.path().to_path_buf());
        for which in &r.structures {
            let text = r.case_text(
                &dir,
                which,
                r.dx.unwrap_or(self.case.lattice.dx),
                &self.case.fluid,
            );
            let path = root.join(format!("{which}.toml"));
            crate::output::write_atomic(&path, text.as_bytes())?;
            let case = crate::Case::load(&path).map_err(|e| {
                RunError::State(format!(
                    "the relative permeability of structure {which}: {e}"
                ))
            })?;
            let opts = crate::driver::RunOptions {
                threads: self.pool.as_ref().map(|p| p.current_num_threads()),
                force: true,
                progress: false,
                ..crate::driver::RunOptions::new(root.join(which))
            };
            let s = crate::driver::run(&case, &opts)?.summary;
            let arr = |k: &str| -> Vec<f64> {
                s[k].as_array()
                    .map(|a| a.iter().filter_map(Value::as_f64).collect())
                    .unwrap_or_default()
            };
            let group = format!("relative_permeability/{which}");
            let (sw, kw, ko) = (arr("water_saturation"), arr("k_rw"), arr("k_ro"));
            results.write_columns(
                &group,
                &[
                    crate::output::Column::F64("water_saturation", &sw, 1),
                    crate::output::Column::F64("k_rw", &kw, 1),
                    crate::output::Column::F64("k_ro", &ko, 1),
                ],
            )?;
            let mut entry = Map::new();
            for k in [
                "water_saturation",
                "k_rw",
                "k_ro",
                "converged",
                "absolute_permeability_m2",
                "porosity",
                "connate_water_saturation",
                "residual_oil_saturation",
                "crossing_saturation",
                "crossing_relative_permeability",
                "sample_structure_case",
            ] {
                entry.insert(k.into(), s.get(k).cloned().unwrap_or(Value::Null));
                if let Some(v) = s.get(k).and_then(Value::as_f64) {
                    results.set_group_attr(&group, k, v)?;
                }
            }
            m.insert(
                format!("relative_permeability_{which}"),
                Value::Object(entry),
            );
        }
        Ok(m)
    }
}

/// What to change when the pore fluid outran the lattice: the rate, unless a grain
/// moving at lattice Mach `mach / 2` or faster drove it (`grain`: its id, speed in m/s
/// and lattice Mach number) — then the sample gave way at the hole, which the rate does
/// not decide (docs/sand_production.md, "The paper's trends at a small size").
fn mach_hint(mach: f64, grain: Option<(u64, f64, f64)>) -> String {
    match grain {
        Some((id, v, m)) if m >= 0.5 * mach => format!(
            "grain {id} moved at {v:.3} m/s (lattice Mach {m:.3}) and drove the fluid: the sample gave way at the hole — a stronger cement (bonds.tensile_strength), outlet.opens = \"bonded\" (the hole opened in the damped preparation) or a finer lattice.dx (at τ's floor a speed's Mach number scales with Δx)"
        ),
        _ => "lower injection.rate (or give a smaller lattice.tau)".into(),
    }
}

/// The outlet wall's hole seen as the coupling's exit (the zone
/// `outlet.fast_grains = "release"` lets go of grains in, at `speed`); `None` without a
/// hole.
fn outlet_exit(outlet: &dem::Wall, speed: f64) -> Option<coupling::Exit> {
    outlet.hole.map(|(centre, radius)| coupling::Exit {
        centre,
        outward: -outlet.normal,
        radius,
        depth: EXIT_DEPTH_RADII,
        speed,
    })
}

/// The fix for a grain that outran the coupling, `over_hole` when it was in the
/// outlet's exit ([`outlet_exit`]): then it is being ejected through the hole.
fn too_fast_hint(over_hole: bool) -> String {
    if over_hole {
        "a grain over the hole was ejected faster than the lattice follows (the cement around it gave way): outlet.fast_grains = \"release\" (the default) lets the fluid let go of such a grain, to leave as produced sand; or a stronger cement (bonds.tensile_strength), a finer lattice.dx or a smaller lattice.tau_min (at τ's floor a grain's Δx a step scales with Δx and with τ − ½); more DEM sub-steps do not help".into()
    } else {
        "a grain inside the sample outran the lattice: a finer lattice.dx or a smaller lattice.tau_min (at τ's floor a grain's Δx a step scales with Δx and with τ − ½), or a stronger cement (bonds.tensile_strength)".into()
    }
}

/// The preparation's figures as the checkpoint keeps them (JSON text).
fn prepared_to_json(prepared: &Map<String, Value>) -> String {
    serde_json::to_string(prepared).expect("a JSON map serialises")
}

/// [`prepared_to_json`] read back, every number to the bit: serde_json's
/// `float_roundtrip` feature (Cargo.toml) makes its float parsing exact; without it a
/// figure such as 1.0269646481038899e-7 came back one unit in the last place off, and a
/// resumed run's summary differed from the run's (found 2026-12-24).
fn prepared_from_json(text: &str) -> Result<Map<String, Value>, RunError> {
    serde_json::from_str(text)
        .map_err(|e| RunError::State(format!("the preparation's figures: {e}")))
}

#[cfg(test)]
mod tests {
    use super::{
        Track, mach_hint, outlet_exit, prepared_from_json, prepared_to_json, too_fast_hint,
    };
    use dem::math::Vec3;
    use serde_json::{Map, json};

    /// The steady state is judged once the flow has developed, and a window with
    /// production after it ends it: reported is the stretch the run ended in.
    #[test]
    fn the_steady_state_waits_for_the_flow_and_ends_when_sand_comes_again() {
        // Rows every 1 ms, a window of 2 ms, a threshold of 1 g/s; grains of 10 g at
        // 5 and 6 ms; the flow developed at 1 ms (k₀ taken there).
        let mut tr = Track::default();
        let mut steady = Vec::new();
        for row in 0..=12 {
            let t = 1e-3 * row as f64;
            let mass = 0.01 * ((row >= 5) as u32 + (row >= 6) as u32) as f64;
            tr.history.push((t, mass));
            if row == 1 {
                tr.k0 = Some((t, 1e-9));
            }
            tr.update_steady(t, mass, 2e-3, 1e-3);
            steady.push(tr.steady_at);
        }
        // Nothing before the flow developed plus a window (3 ms); then steady from 3 ms,
        // ended by the grain at 5 ms, steady again from 8 ms (the last grain's 6 ms plus
        // the window), and so to the end.
        assert_eq!(steady[..3], [None, None, None]);
        assert_eq!(steady[3], Some(3e-3));
        assert_eq!(steady[4], Some(3e-3));
        assert_eq!(steady[5..8], [None, None, None]);
        for s in &steady[8..] {
            assert_eq!(*s, Some(8e-3));
        }
        // No developed flow, no steady state.
        let mut still = Track::default();
        for row in 0..=12 {
            let t = 1e-3 * row as f64;
            still.history.push((t, 0.0));
            still.update_steady(t, 0.0, 2e-3, 1e-3);
        }
        assert_eq!(still.steady_at, None);
    }

    #[test]
    fn a_grain_that_outran_the_coupling_over_the_hole_is_told_as_ejected() {
        // An outlet plane x = 0.01 m facing −x with a hole of 2 mm radius at (0.01, 0, 0),
        // and a grain of radius 0.54 mm `off_axis` and `upstream` (m) of the hole's centre.
        let mut outlet = dem::Wall::new(
            Vec3::new(0.01, 0.0, 0.0),
            -Vec3::x(),
            dem::Material::rigid(),
        );
        outlet.hole = Some((Vec3::new(0.01, 0.0, 0.0), 2e-3));
        let exit = outlet_exit(&outlet, 0.0).unwrap();
        let hint = |off_axis: f64, upstream: f64| {
            too_fast_hint(exit.contains(&Vec3::new(0.01 - upstream, off_axis, 0.0), 5.4e-4))
        };
        // The grain of examples/sand_production_from_sample.toml at 0.7 of the bonds'
        // critical step (docs/dem.md): 0.12 mm off the axis, 0.45 mm upstream.
        let over = hint(1.2e-4, 4.5e-4);
        assert!(
            over.contains("ejected") && over.contains("bonds.tensile_strength"),
            "{over}"
        );
        assert!(
            over.contains("lattice.dx") && over.contains("do not help"),
            "{over}"
        );
        for (off_axis, upstream) in [(3e-3, 4.5e-4), (1e-4, 5e-3)] {
            let inside = hint(off_axis, upstream);
            assert!(
                !inside.contains("ejected") && inside.contains("lattice.dx"),
                "{inside}"
            );
        }
    }

    #[test]
    fn the_preparations_figures_come_back_from_a_checkpoint_to_the_bit() {
        let mut m = Map::new();
        // The residual kinetic energy that came back off by one unit in the last place,
        // and a few values spread over the exponents a summary holds.
        let values = [
            1.0269646481038899e-7,
            0.1 + 0.2,
            2.0f64.sqrt() * 1e-300,
            6.02214076e23,
        ];
        for (k, v) in values.iter().enumerate() {
            m.insert(format!("v{k}"), json!(v));
        }
        let back = prepared_from_json(&prepared_to_json(&m)).unwrap();
        for (k, v) in values.iter().enumerate() {
            let got = back[&format!("v{k}")].as_f64().unwrap();
            assert_eq!(got.to_bits(), v.to_bits(), "{v:e} came back as {got:e}");
        }
        assert_eq!(back, m);
    }

    #[test]
    fn the_mach_guard_names_a_bursting_grain_and_otherwise_the_rate() {
        let burst = mach_hint(0.42, Some((62, 1.3, 0.4)));
        assert!(
            burst.contains("grain 62") && burst.contains("bonds.tensile_strength"),
            "{burst}"
        );
        assert!(!burst.contains("injection.rate"), "{burst}");
        for calm in [Some((3, 0.01, 0.003)), None] {
            let h = mach_hint(0.42, calm);
            assert!(h.contains("lower injection.rate"), "{h}");
        }
    }
}
