//! `kind = "relative_permeability"`: the relative-permeability curves of a structure by
//! the Shan–Chen two-component model (docs/relative_permeability.md; the paper's
//! Sec. 3.2, PHYSICS.md §3 and §8). For each water saturation in turn: the components
//! are placed (by wettability or at random), driven by the same body force along x
//! (periodic in x, bounce-back walls in y and z, as in the paper) until both phases'
//! permeabilities settle; `k_r,σ = k_σ / k_abs` with `k_abs` from the single-phase
//! solver on the same structure (BGK at the water's τ, the two-phase model's
//! collision). One lattice serves every saturation, so that a run is one steppable
//! state that a checkpoint can hold.

use std::path::{Path, PathBuf};

use lbm::shanchen::{Forcing, Relaxation, TwoComponent, TwoComponentParams};
use serde::Deserialize;
use serde_json::{Map, Value, json};

use super::permeability::{PermeabilityCase, PermeabilitySetup, StructureSection, StructureType};
use super::{Build, Guards, Kind, Model, Observation, Schedule, StepLimit};
use crate::case::{
    CheckpointSection, CollisionName, Context, Derived, FluidSection, LatticeSection,
};
use crate::driver::RunStats;
use crate::engine::{Engine, State, StateView};
use crate::error::{CaseError, RunError};
use crate::output::{Column, OutputDir, ResultsFile};
use crate::units::Units;

/// Extra bytes per cell of the two-component lattice beyond the single-phase one's:
/// two components' populations in place (304 B), the current and next densities
/// (32 B) and the solid flag, less the single-phase bytes per cell.
const EXTRA_BYTES_PER_CELL: usize = 2 * 19 * 8 + 4 * 8 + 1 - crate::case::BYTES_PER_CELL;

/// The two-component state per cell: both components' populations.
const STATE_BYTES_PER_CELL: usize = 2 * 19 * 8;

/// Steps after each saturation's start during which the Mach limit is not applied:
/// the placed interfaces relax, and their capillary flows reach Mach ~0.1 for a few
/// hundred steps before settling to the spurious currents (~0.02) of the steady state.
/// The non-finite guard applies throughout.
pub const RELAX_STEPS: u64 = 1000;

/// The results' CSV.
pub const CSV_FILE: &str = "relative_permeability.csv";

/// What the structure is: the permeability kind's, a slit for validation, or a
/// sand-production run's sample at one of its snapshots.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RelpermStructureType {
    /// One sphere in a periodic cubic unit cell.
    ScArray,
    /// Spheres from a CSV or results file in a box.
    Spheres,
    /// Two parallel plates (normal y), periodic in x and z: the layered-flow
    /// validation, with an analytical solution.
    Slit,
    /// The sample of a sand-production run at a snapshot whose structure it wrote.
    Sample,
}

/// `[structure]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelpermStructure {
    /// `"sc_array"`, `"spheres"`, `"slit"` or `"sample"`.
    #[serde(rename = "type")]
    pub kind: RelpermStructureType,
    /// `sc_array`: edge of the unit cell (m).
    pub cell_size: Option<f64>,
    /// `sc_array`: sphere radius (m).
    pub radius: Option<f64>,
    /// `sc_array`: sphere radius (Δx).
    pub radius_cells: Option<f64>,
    /// `sc_array`: solid fraction.
    pub solid_fraction: Option<f64>,
    /// `spheres`: CSV (x, y, z, r in m) or results.h5 with `/particles`; `sample`: a
    /// sand-production `results.h5` (or its output folder).
    pub file: Option<String>,
    /// `spheres`: lower corner of the box (m).
    pub box_min: Option<[f64; 3]>,
    /// `spheres`: upper corner of the box (m).
    pub box_max: Option<[f64; 3]>,
    /// `sample`: the snapshot (its step, as in `/snapshots/<step>`), `"first"` or
    /// `"last"` of those whose structure the run wrote.
    pub snapshot: Option<String>,
    /// `slit`: the gap between the plates (m).
    pub height: Option<f64>,
    /// Add bounce-back walls on the y and z faces (the paper's set-up); true by
    /// default (the slit has its plates).
    pub walls: Option<bool>,
}

/// `[two_phase]`: the Shan–Chen parameters (lattice units), the calibrated set of the
/// forcing by default (docs/validation.md, "Two-component flow").
#[derive(Clone, Debug, Deserialize)]
#[serde(from = "RawTwoPhase")]
pub struct TwoPhaseSection {
    /// How the forces enter the collision.
    pub forcing: TwoPhaseForcing,
    /// Which τ a component relaxes with where both are present, as given (the
    /// forcing's default otherwise: [`TwoPhaseSection::relaxation`]).
    pub relaxation: Option<TwoPhaseRelaxation>,
    /// Fluid–fluid coupling G (Eq. 19).
    pub g: f64,
    /// Majority density of each bulk phase.
    pub density_major: f64,
    /// Dissolved (minority) density in each bulk phase.
    pub density_minor: f64,
    /// τ of water (the wetting component, 0); sets Δt with the fluid's viscosity.
    pub tau_water: f64,
    /// τ of oil (component 1); the viscosity ratio M = (τ_o − ½)/(τ_w − ½).
    pub tau_oil: f64,
    /// Contact angle through water (degrees), mapped to adhesions by Huang et al.
    /// (2007); 90 (neutral) when neither this nor `g_solid` is given.
    pub contact_angle: Option<f64>,
    /// Adhesions `[G_s^water, G_s^oil]` (Eq. 20), instead of `contact_angle`.
    pub g_solid: Option<[f64; 2]>,
}

/// `two_phase.forcing`.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TwoPhaseForcing {
    /// The paper's Eq. 15; calibrated with G = 0.9 and densities 2.04 / 0.058.
    #[default]
    VelocityShift,
    /// Guo's source per component at the barycentric velocity; calibrated with G = 1.5
    /// and densities 2.0717 / 0.0974 (τ-independent). Needed for M ≠ 1.
    Explicit,
}

/// `two_phase.relaxation`.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum TwoPhaseRelaxation {
    /// Each component its own τ (the paper's Eqs. 13–14).
    Component,
    /// One τ per node from the composition, each bulk phase at its own τ.
    Mixture,
}

/// `[two_phase]` as written: what is not given takes the forcing's calibrated value.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTwoPhase {
    #[serde(default)]
    forcing: TwoPhaseForcing,
    relaxation: Option<TwoPhaseRelaxation>,
    g: Option<f64>,
    density_major: Option<f64>,
    density_minor: Option<f64>,
    #[serde(default = "one")]
    tau_water: f64,
    #[serde(default = "one")]
    tau_oil: f64,
    contact_angle: Option<f64>,
    g_solid: Option<[f64; 2]>,
}

impl TwoPhaseForcing {
    /// The calibrated `(G, ρ_major, ρ_minor)` (docs/validation.md).
    pub fn calibrated(self) -> (f64, f64, f64) {
        match self {
            Self::VelocityShift => (0.9, 2.04, 0.058),
            Self::Explicit => (1.5, 2.0717, 0.0974),
        }
    }
}

impl From<RawTwoPhase> for TwoPhaseSection {
    fn from(r: RawTwoPhase) -> Self {
        let (g, major, minor) = r.forcing.calibrated();
        Self {
            forcing: r.forcing,
            relaxation: r.relaxation,
            g: r.g.unwrap_or(g),
            density_major: r.density_major.unwrap_or(major),
            density_minor: r.density_minor.unwrap_or(minor),
            tau_water: r.tau_water,
            tau_oil: r.tau_oil,
            contact_angle: r.contact_angle,
            g_solid: r.g_solid,
        }
    }
}

fn one() -> f64 {
    1.0
}

impl TwoPhaseSection {
    /// The relaxation: as given, or the forcing's (component for the velocity shift,
    /// mixture for the explicit forcing).
    pub fn relaxation(&self) -> TwoPhaseRelaxation {
        self.relaxation.unwrap_or(match self.forcing {
            TwoPhaseForcing::VelocityShift => TwoPhaseRelaxation::Component,
            TwoPhaseForcing::Explicit => TwoPhaseRelaxation::Mixture,
        })
    }
}

impl Default for TwoPhaseSection {
    fn default() -> Self {
        let (g, major, minor) = TwoPhaseForcing::VelocityShift.calibrated();
        Self {
            forcing: TwoPhaseForcing::VelocityShift,
            relaxation: None,
            g,
            density_major: major,
            density_minor: minor,
            tau_water: 1.0,
            tau_oil: 1.0,
            contact_angle: None,
            g_solid: None,
        }
    }
}

/// How the components are placed at the start of each saturation.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    /// The wetting phase first where the solid is nearest (films on the grains,
    /// corners and throats), the other in the pore bodies.
    #[default]
    Wettability,
    /// Each fluid node water with probability S_w (seeded).
    Random,
}

/// `[relative_permeability]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelpermSection {
    /// Water saturations to run, each in (0, 1).
    pub saturations: Vec<f64>,
    /// `"wettability"` (default) or `"random"`.
    #[serde(default)]
    pub initial: Placement,
    /// Seed of the random placement.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Body force density along x on each bulk phase (lattice units): 1e-5, the
    /// paper's.
    #[serde(default = "default_force")]
    pub force_lattice: f64,
    /// k_r below which a phase counts as immobile for the end points; 0.01.
    #[serde(default = "default_threshold")]
    pub endpoint_threshold: f64,
}

fn default_seed() -> u64 {
    1
}
fn default_force() -> f64 {
    1e-5
}
fn default_threshold() -> f64 {
    0.01
}

/// `[lattice]`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelpermLattice {
    /// Lattice spacing (m).
    pub dx: f64,
    /// Largest lattice Mach number allowed; 0.1.
    #[serde(default = "default_mach")]
    pub max_mach: f64,
}

fn default_mach() -> f64 {
    0.1
}

/// `[run]`: per saturation.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelpermRun {
    /// Steps per saturation at most; 200 000.
    #[serde(default = "default_steps")]
    pub max_steps: u64,
    /// Steps between checks; 1000.
    #[serde(default = "default_interval")]
    pub check_interval: u64,
    /// Steady when each k_r changes by less than `tolerance × max(k_r, 0.01)` between
    /// two checks; 1e-4.
    #[serde(default = "default_tol")]
    pub tolerance: f64,
    /// Steps of the whole run at most (all saturations); none by default.
    #[serde(default)]
    pub max_total_steps: Option<u64>,
    /// Largest memory the run may take (bytes).
    #[serde(default)]
    pub max_memory: Option<f64>,
}

fn default_steps() -> u64 {
    200_000
}
fn default_interval() -> u64 {
    1000
}
fn default_tol() -> f64 {
    1e-4
}

impl Default for RelpermRun {
    fn default() -> Self {
        Self {
            max_steps: default_steps(),
            check_interval: default_interval(),
            tolerance: default_tol(),
            max_total_steps: None,
            max_memory: None,
        }
    }
}

/// A relative-permeability case file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RelpermCase {
    /// `"relative_permeability"`.
    pub kind: String,
    /// Water (sets Δt with `two_phase.tau_water`, and the SI velocities).
    #[serde(default)]
    pub fluid: FluidSection,
    /// Resolution.
    pub lattice: RelpermLattice,
    /// The structure.
    pub structure: RelpermStructure,
    /// The two-component model.
    #[serde(default)]
    pub two_phase: TwoPhaseSection,
    /// The saturations and how they start.
    pub relative_permeability: RelpermSection,
    /// Run control, per saturation.
    #[serde(default)]
    pub run: RelpermRun,
    /// When the run saves its state.
    #[serde(default)]
    pub checkpoint: CheckpointSection,
}

/// Everything a relative-permeability run needs.
#[derive(Clone, Debug)]
pub struct RelpermSetup {
    /// Lattice size.
    pub dims: [usize; 3],
    /// Solid mask (with the walls), x fastest.
    pub solid: Vec<bool>,
    /// Units (Δt from the water's τ and viscosity).
    pub units: Units,
    /// The model's parameters.
    pub params: TwoComponentParams,
    /// Acceleration on each component: force density / bulk density.
    pub acceleration: f64,
    /// Porosity of the lattice (walls included).
    pub porosity: f64,
    /// The structure's description, for the summary.
    pub source: String,
    /// `sample`: the sand-production structure case used.
    pub sample_case: Option<PathBuf>,
    /// Fluid nodes.
    pub fluid_nodes: usize,
    /// Component 0 (water) wets: it fills first by wettability.
    pub water_wets: bool,
    /// The contact angle (degrees) Huang's estimate gives for the adhesions.
    pub contact_angle: f64,
    /// `slit`: the gap in lattice units (the analytical solution's `H`).
    pub slit_height: Option<f64>,
}

impl TwoPhaseForcing {
    /// The lattice's forcing.
    pub fn lattice(self) -> Forcing {
        match self {
            Self::VelocityShift => Forcing::VelocityShift,
            Self::Explicit => Forcing::Explicit,
        }
    }
}

impl RelpermCase {
    fn two_phase_checked(&self, ctx: &Context) -> Result<([f64; 2], f64), CaseError> {
        let t = &self.two_phase;
        for (key, tau) in [
            ("two_phase.tau_water", t.tau_water),
            ("two_phase.tau_oil", t.tau_oil),
        ] {
            if !(tau > 0.5 && tau <= 3.0) {
                return Err(ctx.invalid(
                    key,
                    tau.to_string(),
                    "must be in (0.5, 3]; the calibration is at 1 (docs/relative_permeability.md)"
                        .into(),
                ));
            }
        }
        let vs = t.forcing == TwoPhaseForcing::VelocityShift;
        if vs && t.relaxation() == TwoPhaseRelaxation::Mixture && t.tau_water != t.tau_oil {
            return Err(ctx.invalid(
                "two_phase.relaxation",
                "\"mixture\"".into(),
                "needs two_phase.forcing = \"explicit\": with the velocity shift the shift τF/ρ changes across the interface and layered flow misses by up to 39% (docs/validation.md)".into(),
            ));
        }
        if vs && t.tau_water != t.tau_oil && t.relaxation.is_none() {
            return Err(ctx.invalid(
                "two_phase.forcing",
                "\"velocity_shift\" (the default) with tau_water ≠ tau_oil".into(),
                "at M ≠ 1 the paper's scheme misses layered flow by 7–23% at any resolution (docs/validation.md); set two_phase.forcing = \"explicit\" (its calibrated g and densities are the defaults then), or two_phase.relaxation = \"component\" to run the paper's scheme anyway".into(),
            ));
        }
        if !(t.g > 0.0 && t.g.is_finite()) {
            return Err(ctx.invalid(
                "two_phase.g",
                t.g.to_string(),
                "must be positive (the components repel); the calibrated sets are 0.9 with densities 2.04 / 0.058 (velocity shift) and 1.5 with 2.0717 / 0.0974 (explicit)".into(),
            ));
        }
        if !(t.density_major > t.density_minor && t.density_minor >= 0.0) {
            return Err(ctx.invalid(
                "two_phase.density_minor",
                t.density_minor.to_string(),
                format!(
                    "must be ≥ 0 and below two_phase.density_major = {}",
                    t.density_major
                ),
            ));
        }
        // The ΔG_s of complete wetting: cos θ = ΔG_s / scale, Huang, Thorne, Schaap &
        // Sukop (2007), Phys. Rev. E 76, 066701, Eq. 10 (scale G (ρ_major − ρ_minor)/2)
        // over the forcing's calibration.
        let scale = t.g * (t.density_major - t.density_minor)
            / 2.0
            / t.forcing.lattice().angle_calibration();
        let g_solid = match (t.contact_angle, t.g_solid) {
            (Some(_), Some(_)) => {
                return Err(ctx.invalid(
                    "two_phase.contact_angle",
                    "(with two_phase.g_solid)".into(),
                    "give one of two_phase.contact_angle and two_phase.g_solid".into(),
                ));
            }
            (Some(theta), None) => {
                if !(theta > 0.0 && theta < 180.0) {
                    return Err(ctx.invalid(
                        "two_phase.contact_angle",
                        theta.to_string(),
                        "must be in (0, 180) degrees, through water".into(),
                    ));
                }
                let d = theta.to_radians().cos() * scale;
                [-d / 2.0, d / 2.0]
            }
            (None, Some(g)) => g,
            (None, None) => [0.0; 2],
        };
        let c = (g_solid[1] - g_solid[0]) / scale;
        if !(c.abs() <= 1.0) {
            return Err(ctx.invalid(
                "two_phase.g_solid",
                format!("{g_solid:?}"),
                format!(
                    "|G_s^oil − G_s^water| must be at most {scale:.4} (G (ρ_major − ρ_minor)/2 over the forcing's calibration): beyond it the wall wets completely"
                ),
            ));
        }
        Ok((g_solid, c.acos().to_degrees()))
    }

    fn setup_checked(&self, ctx: &Context) -> Result<RelpermSetup, CaseError> {
        self.fluid.validate(ctx)?;
        let dx = self.lattice.dx;
        crate::case::positive(ctx, "lattice.dx", dx, "m")?;
        if !(self.lattice.max_mach > 0.0 && self.lattice.max_mach <= 0.3) {
            return Err(ctx.invalid(
                "lattice.max_mach",
                self.lattice.max_mach.to_string(),
                "must be in (0, 0.3]".into(),
            ));
        }
        crate::case::validate_run_control(
            ctx,
            self.run.max_steps,
            self.run.check_interval,
            self.run.tolerance,
        )?;
        if self.run.max_total_steps == Some(0) {
            return Err(ctx.invalid("run.max_total_steps", "0".into(), "must be ≥ 1".into()));
        }
        let (g_solid, contact_angle) = self.two_phase_checked(ctx)?;
        let r = &self.relative_permeability;
        if r.saturations.is_empty() {
            return Err(ctx.invalid(
                "relative_permeability.saturations",
                "[]".into(),
                "give the water saturations to run, e.g. [0.2, 0.35, 0.5, 0.65, 0.8]".into(),
            ));
        }
        if let Some(s) = r.saturations.iter().find(|s| !(**s > 0.0 && **s < 1.0)) {
            return Err(ctx.invalid(
                "relative_permeability.saturations",
                s.to_string(),
                "each saturation must be in (0, 1); the single-phase ends are k_abs".into(),
            ));
        }
        if !(r.force_lattice > 0.0 && r.force_lattice <= 1e-3) {
            return Err(ctx.invalid(
                "relative_permeability.force_lattice",
                r.force_lattice.to_string(),
                "must be in (0, 1e-3]; the paper's is 1e-5".into(),
            ));
        }
        if !(r.endpoint_threshold > 0.0 && r.endpoint_threshold < 0.5) {
            return Err(ctx.invalid(
                "relative_permeability.endpoint_threshold",
                r.endpoint_threshold.to_string(),
                "must be in (0, 0.5); 0.01 by default".into(),
            ));
        }
        let st = &self.structure;
        let (mut dims, mut solid, source, sample_case, slit_height) = match st.kind {
            RelpermStructureType::Slit => {
                for (key, given) in [
                    ("cell_size", st.cell_size.is_some()),
                    ("radius", st.radius.is_some()),
                    ("radius_cells", st.radius_cells.is_some()),
                    ("solid_fraction", st.solid_fraction.is_some()),
                    ("file", st.file.is_some()),
                    ("box_min", st.box_min.is_some()),
                    ("box_max", st.box_max.is_some()),
                    ("snapshot", st.snapshot.is_some()),
                    ("walls", st.walls.is_some()),
                ] {
                    if given {
                        return Err(ctx.invalid(
                            &format!("structure.{key}"),
                            "(given)".into(),
                            "a slit has only structure.height (its plates are its walls)".into(),
                        ));
                    }
                }
                let h = st.height.ok_or_else(|| {
                    ctx.invalid(
                        "structure.height",
                        "(missing)".into(),
                        "a slit needs the gap between its plates in m".into(),
                    )
                })?;
                let ny = crate::case::cells(ctx, "structure.height", h, dx, 8)? + 2;
                let nx = 4;
                crate::case::lattice_fits_with(
                    ctx,
                    "lattice.dx",
                    dx,
                    [nx, ny, 1],
                    EXTRA_BYTES_PER_CELL,
                    STATE_BYTES_PER_CELL,
                )?;
                let solid: Vec<bool> = (0..nx * ny)
                    .map(|i| i / nx == 0 || i / nx == ny - 1)
                    .collect();
                (
                    [nx, ny, 1],
                    solid,
                    format!("slit of {} cells", ny - 2),
                    None,
                    Some((ny - 2) as f64),
                )
            }
            kind => {
                if st.height.is_some() {
                    return Err(ctx.invalid(
                        "structure.height",
                        "(given)".into(),
                        "only applies to structure.type = \"slit\"".into(),
                    ));
                }
                let (section, source, sample_case) = if kind == RelpermStructureType::Sample {
                    let (section, case_path) = sample_structure(ctx, st)?;
                    let src = format!("sample structure {}", case_path.display());
                    (section, src, Some(case_path))
                } else {
                    if st.snapshot.is_some() {
                        return Err(ctx.invalid(
                            "structure.snapshot",
                            "(given)".into(),
                            "only applies to structure.type = \"sample\"".into(),
                        ));
                    }
                    let section = StructureSection {
                        kind: if kind == RelpermStructureType::ScArray {
                            StructureType::ScArray
                        } else {
                            StructureType::Spheres
                        },
                        cell_size: st.cell_size,
                        radius: st.radius,
                        radius_cells: st.radius_cells,
                        solid_fraction: st.solid_fraction,
                        file: st.file.clone(),
                        box_min: st.box_min,
                        box_max: st.box_max,
                    };
                    let src = match kind {
                        RelpermStructureType::ScArray => "sc_array".to_string(),
                        _ => format!("spheres {}", st.file.as_deref().unwrap_or("")),
                    };
                    (section, src, None)
                };
                let v = section.voxels(ctx, dx, EXTRA_BYTES_PER_CELL, STATE_BYTES_PER_CELL)?;
                (v.dims, v.solid, source, sample_case, None)
            }
        };
        if slit_height.is_none() && st.walls.unwrap_or(true) {
            // One solid layer more along y and z: the walls, and the periodic images
            // of the structure no longer touch across the faces.
            let [nx, ny, nz] = dims;
            let (my, mz) = (ny + 1, nz + 1);
            crate::case::lattice_fits_with(
                ctx,
                "lattice.dx",
                dx,
                [nx, my, mz],
                EXTRA_BYTES_PER_CELL,
                STATE_BYTES_PER_CELL,
            )?;
            let mut walled = vec![true; nx * my * mz];
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        walled[x + nx * ((y + 1) + my * (z + 1))] = solid[x + nx * (y + ny * z)];
                    }
                }
            }
            dims = [nx, my, mz];
            solid = walled;
        }
        // Every path above checked the lattice it allocated against the memory.
        let fluid_nodes = solid.iter().filter(|&&b| !b).count();
        let porosity = fluid_nodes as f64 / solid.len() as f64;
        if fluid_nodes < 8 {
            return Err(ctx.invalid(
                "lattice.dx",
                dx.to_string(),
                "the structure leaves fewer than 8 fluid nodes: refine lattice.dx".into(),
            ));
        }
        let t = &self.two_phase;
        let rho_bulk = t.density_major + t.density_minor;
        let acceleration = r.force_lattice / rho_bulk;
        let params = TwoComponentParams {
            tau: [t.tau_water, t.tau_oil],
            g: t.g,
            g_solid,
            acceleration: [[acceleration, 0.0, 0.0]; 2],
            forcing: t.forcing.lattice(),
            relaxation: match t.relaxation() {
                TwoPhaseRelaxation::Component => Relaxation::Component,
                TwoPhaseRelaxation::Mixture => Relaxation::Mixture {
                    dissolved: t.density_minor / (t.density_major + t.density_minor),
                },
            },
        };
        let water_wets = g_solid[0] <= g_solid[1];
        let units = Units::from_viscosity(dx, t.tau_water, self.fluid.nu(), self.fluid.density);
        Ok(RelpermSetup {
            dims,
            solid,
            units,
            params,
            acceleration,
            porosity,
            source,
            sample_case,
            fluid_nodes,
            water_wets,
            contact_angle,
            slit_height,
        })
    }

    /// The single-phase case whose permeability is `k_abs`: BGK at the water's τ, the
    /// paper's force, on the same solid mask.
    fn absolute_case(&self, s: &RelpermSetup) -> (PermeabilityCase, PermeabilitySetup) {
        let lattice = LatticeSection {
            dx: self.lattice.dx,
            tau: self.two_phase.tau_water,
            collision: CollisionName::Bgk,
            magic: 3.0 / 16.0,
            max_mach: self.lattice.max_mach,
        };
        let run = crate::case::RunSection {
            force_lattice: Some(self.relative_permeability.force_lattice),
            max_steps: self.run.max_steps,
            ..Default::default()
        };
        let case = PermeabilityCase {
            kind: "permeability".into(),
            fluid: self.fluid.clone(),
            lattice: lattice.clone(),
            structure: StructureSection {
                kind: StructureType::Spheres,
                cell_size: None,
                radius: None,
                radius_cells: None,
                solid_fraction: None,
                file: None,
                box_min: None,
                box_max: None,
            },
            run,
            checkpoint: CheckpointSection::default(),
        };
        let setup = PermeabilitySetup {
            dims: s.dims,
            solid: s.solid.clone(),
            units: s.units,
            force: self.relative_permeability.force_lattice,
            nu: lattice.nu_lattice(),
            porosity: s.porosity,
            sphere_count: 0,
            mean_diameter: 0.0,
            nominal_solid_fraction: None,
            radius_cells: None,
            reference_permeability: None,
            estimated_peak_velocity: 0.0,
        };
        (case, setup)
    }
}

/// The `[structure]` of the permeability case a sand-production run wrote for the
/// snapshot `structure.snapshot` of `structure.file`, with its file made absolute.
fn sample_structure(
    ctx: &Context,
    st: &RelpermStructure,
) -> Result<(StructureSection, PathBuf), CaseError> {
    for (key, given) in [
        ("cell_size", st.cell_size.is_some()),
        ("radius", st.radius.is_some()),
        ("radius_cells", st.radius_cells.is_some()),
        ("solid_fraction", st.solid_fraction.is_some()),
        ("box_min", st.box_min.is_some()),
        ("box_max", st.box_max.is_some()),
    ] {
        if given {
            return Err(ctx.invalid(
                &format!("structure.{key}"),
                "(given)".into(),
                "a sample structure is given by structure.file and structure.snapshot only".into(),
            ));
        }
    }
    let file = st.file.as_ref().ok_or_else(|| {
        ctx.invalid(
            "structure.file",
            "(missing)".into(),
            "a sample structure needs a sand-production results.h5 (or its output folder)".into(),
        )
    })?;
    let path = ctx.resolve(file);
    let dir = if path.is_dir() {
        path.clone()
    } else {
        path.parent().map(Path::to_path_buf).unwrap_or_default()
    };
    let structures = dir.join(super::sand_production::STRUCTURES_DIR);
    let mut names: Vec<String> = std::fs::read_dir(&structures)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter_map(|e| {
                    let n = e.file_name().to_string_lossy().to_string();
                    n.strip_prefix("structure_")
                        .and_then(|r| r.strip_suffix(".toml"))
                        .map(str::to_string)
                })
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    if names.is_empty() {
        return Err(ctx.invalid(
            "structure.file",
            format!("\"{file}\""),
            format!(
                "{} holds no structure: run the sand-production case with snapshots and snapshots.permeability_every ≥ 1",
                structures.display()
            ),
        ));
    }
    let want = st.snapshot.as_deref().unwrap_or("last");
    let name = match want {
        "first" => names[0].clone(),
        "last" => names[names.len() - 1].clone(),
        w => {
            let found = names.iter().find(|n| {
                *n == w
                    || (w.parse::<u64>().ok().is_some()
                        && n.parse::<u64>().ok() == w.parse::<u64>().ok())
            });
            match found {
                Some(n) => n.clone(),
                None => {
                    return Err(ctx.invalid(
                        "structure.snapshot",
                        format!("\"{w}\""),
                        format!(
                            "the run wrote the structures of snapshots {} (and \"first\", \"last\")",
                            names.join(", ")
                        ),
                    ));
                }
            }
        }
    };
    let case_path = structures.join(format!("structure_{name}.toml"));
    let text = std::fs::read_to_string(&case_path).map_err(|e| {
        ctx.invalid(
            "structure.snapshot",
            format!("\"{want}\""),
            format!("cannot read {}: {e}", case_path.display()),
        )
    })?;
    #[derive(Deserialize)]
    struct Holder {
        structure: StructureSection,
    }
    let holder: Holder = toml::from_str::<toml::Table>(&text)
        .map_err(|e| e.to_string())
        .and_then(|mut t| {
            let s = t.remove("structure").ok_or("no [structure]")?;
            let mut m = toml::Table::new();
            m.insert("structure".into(), s);
            toml::Value::Table(m)
                .try_into()
                .map_err(|e: toml::de::Error| e.to_string())
        })
        .map_err(|e| {
            ctx.invalid(
                "structure.snapshot",
                format!("\"{want}\""),
                format!("{}: {e}", case_path.display()),
            )
        })?;
    let mut section = holder.structure;
    if let Some(f) = &section.file {
        section.file = Some(structures.join(f).to_string_lossy().to_string());
    }
    Ok((section, case_path))
}

/// The fluid nodes in the order the wetting phase fills them.
struct Filling {
    order: Vec<u32>,
}

/// The fluid nodes ordered by the Euclidean distance to the nearest solid node
/// (periodic), nearest first; ties by node index.
fn filling_order(dims: [usize; 3], solid: &[bool]) -> Filling {
    let d2 = distance_squared(dims, solid);
    let mut order: Vec<u32> = (0..solid.len() as u32)
        .filter(|&i| !solid[i as usize])
        .collect();
    order.sort_by(|&a, &b| d2[a as usize].total_cmp(&d2[b as usize]).then(a.cmp(&b)));
    Filling { order }
}

/// The squared Euclidean distance of every node to the nearest solid node, periodic
/// in every direction (Felzenszwalb & Huttenlocher's lower envelope of parabolas, one
/// axis after another, each line repeated three times for its periodic images).
fn distance_squared(dims: [usize; 3], solid: &[bool]) -> Vec<f64> {
    // Far, but with the squares of the line's indices still exact beside it.
    const FAR: f64 = 1e15;
    let mut d: Vec<f64> = solid.iter().map(|&s| if s { 0.0 } else { FAR }).collect();
    let [nx, ny, nz] = dims;
    let stride = [1, nx, nx * ny];
    for axis in 0..3 {
        let n = dims[axis];
        let (a, b) = match axis {
            0 => (ny, nz),
            1 => (nx, nz),
            _ => (nx, ny),
        };
        let mut line = vec![0.0; 3 * n];
        let mut out = vec![0.0; 3 * n];
        for j in 0..b {
            for i in 0..a {
                let base = match axis {
                    0 => nx * (i + ny * j),
                    1 => i + nx * ny * j,
                    _ => i + nx * j,
                };
                for k in 0..3 * n {
                    line[k] = d[base + (k % n) * stride[axis]];
                }
                envelope(&line, &mut out);
                for k in 0..n {
                    d[base + k * stride[axis]] = out[n + k];
                }
            }
        }
    }
    d
}

/// The 1-D squared distance transform `out[p] = min_q (p − q)² + f[q]` (Felzenszwalb
/// & Huttenlocher 2012, Algorithm 1).
fn envelope(f: &[f64], out: &mut [f64]) {
    let n = f.len();
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f64; n + 1];
    let mut k = 0usize;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let s = |q: usize, p: usize| {
        ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64))
    };
    for q in 1..n {
        let mut x = s(q, v[k]);
        while x <= z[k] {
            k -= 1;
            x = s(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = x;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (p, o) in out.iter_mut().enumerate() {
        while z[k + 1] < p as f64 {
            k += 1;
        }
        let q = v[k];
        *o = (p as f64 - q as f64).powi(2) + f[q];
    }
}

/// SplitMix64: the random placement's generator.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The water fraction φ of each node for water saturation `s_w` (0 on solid nodes):
/// pure phases by wettability; the random indicator averaged once over the
/// neighbours (a node-by-node emulsion is the sharpest start there is).
fn placement(
    case: &RelpermCase,
    s: &RelpermSetup,
    fill: &Filling,
    s_w: f64,
    index: usize,
) -> Vec<f64> {
    let n = s.solid.len();
    let mut water = vec![0.0; n];
    let fluid = fill.order.len();
    match case.relative_permeability.initial {
        Placement::Wettability => {
            // The wetting phase takes the first nodes of the order, as pure phases: a
            // profile across the films would leave thin films (a few nodes) mixed.
            let count = (s_w * fluid as f64).round() as usize;
            let wet = if s.water_wets { count } else { fluid - count };
            for (k, &i) in fill.order.iter().enumerate() {
                water[i as usize] = if (k < wet) == s.water_wets { 1.0 } else { 0.0 };
            }
        }
        Placement::Random => {
            let mut state = case.relative_permeability.seed
                ^ (index as u64).wrapping_mul(0xA24B_AED4_963E_E407);
            let mut ind = vec![0.0; n];
            for (i, w) in ind.iter_mut().enumerate() {
                let u = (splitmix(&mut state) >> 11) as f64 / (1u64 << 53) as f64;
                *w = if !s.solid[i] && u < s_w { 1.0 } else { 0.0 };
            }
            // One pass of the D3Q19 weights' average over the fluid neighbours.
            for (i, w) in water.iter_mut().enumerate() {
                if s.solid[i] {
                    continue;
                }
                let (mut sum, mut weight) = (0.0, 0.0);
                for q in 0..lbm::lattice::Q {
                    let j = TwoComponent::neighbour(s.dims, i, lbm::lattice::C[q]);
                    if !s.solid[j] {
                        sum += lbm::lattice::W[q] * ind[j];
                        weight += lbm::lattice::W[q];
                    }
                }
                *w = sum / weight;
            }
        }
    }
    water
}

/// One point of the curves.
#[derive(Clone, Copy, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Point {
    /// The saturation asked for.
    pub target: f64,
    /// The saturation measured at the end (the phase field summed).
    pub s_w: f64,
    /// Relative permeability of water.
    pub k_rw: f64,
    /// Relative permeability of oil.
    pub k_ro: f64,
    /// Steps taken.
    pub steps: u64,
    /// Both settled within the tolerance.
    pub converged: bool,
    /// Wall time (s).
    pub wall_s: f64,
    /// Its place in `relative_permeability.saturations`.
    #[serde(default)]
    pub index: usize,
}

/// What the model keeps beside the lattice (a checkpoint's extra state).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
struct Record {
    /// `k_abs` (lattice units), its steps and whether it converged.
    k_abs: f64,
    abs_steps: u64,
    abs_converged: bool,
    /// The next saturation no lane has taken.
    next: usize,
    /// What each lane runs.
    lanes: Vec<LaneRecord>,
    /// Finished points, in the order they finished.
    points: Vec<Point>,
    /// A point finished since the last write.
    unwritten: bool,
    /// Wall time of the finished saturations (s).
    wall_s: f64,
}

/// The saturation a lane runs.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
struct LaneRecord {
    /// Its index in `relative_permeability.saturations`; none when the lane is done.
    index: Option<usize>,
    /// The lane's step at which it started.
    start: u64,
    /// Its last `(k_rw, k_ro)`.
    last: Option<(f64, f64)>,
}

/// The lattices of a run stepped side by side (`--jobs`): the same structure, each
/// running one saturation at a time, stepped together in the run's pool, each lane's
/// sweep on a thread of its own; a lane with no saturation left idles. Each lane computes what
/// it would alone, bit for bit (the two-component step does not depend on the threads
/// it runs on), so the curves do not depend on the jobs. One lane is the plain engine:
/// its checkpoint is a `State::TwoComponent`.
struct Lanes {
    lanes: Vec<TwoComponent>,
    active: Vec<bool>,
    steps: u64,
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
}

impl Engine for Lanes {
    fn advance(&mut self) -> Result<(), RunError> {
        let (lanes, active) = (&mut self.lanes, &self.active);
        if lanes.len() == 1 {
            if active[0] {
                lanes[0].step();
            }
        } else {
            use rayon::prelude::*;
            let mut work = || {
                lanes
                    .par_iter_mut()
                    .zip(active.par_iter())
                    .filter(|(_, on)| **on)
                    .for_each(|(lane, _)| lane.step())
            };
            match &self.pool {
                Some(p) => p.install(work),
                None => work(),
            }
        }
        self.steps += 1;
        Ok(())
    }
    fn steps(&self) -> u64 {
        self.steps
    }
    /// The nodes of a lane times the lanes stepped on average, so that the run's MLUPS
    /// count every lane's updates.
    fn lattice_nodes(&self) -> Option<usize> {
        let [nx, ny, nz] = self.lanes[0].dims();
        let lane_steps: u64 = self.lanes.iter().map(TwoComponent::steps).sum();
        let mean = lane_steps as f64 / self.steps.max(1) as f64;
        Some(((nx * ny * nz) as f64 * mean.max(1.0)).round() as usize)
    }
    fn export_state(&self) -> State {
        if self.lanes.len() == 1 {
            return State::TwoComponent(self.lanes[0].export_state());
        }
        State::Lanes(
            self.lanes.iter().map(TwoComponent::export_state).collect(),
            self.steps,
        )
    }
    fn state_view(&self) -> StateView<'_> {
        if self.lanes.len() == 1 {
            return StateView::TwoComponent(self.lanes[0].state_view());
        }
        StateView::Lanes(
            self.lanes.iter().map(TwoComponent::state_view).collect(),
            self.steps,
        )
    }
    fn import_state(&mut self, state: &State) -> Result<(), RunError> {
        let lanes = |n: usize| other_jobs(n, self.lanes.len());
        match state {
            State::TwoComponent(t) if self.lanes.len() == 1 => {
                self.lanes[0].import_state(t).map_err(RunError::State)?;
                self.steps = self.lanes[0].steps();
                Ok(())
            }
            State::TwoComponent(_) => Err(lanes(1)),
            State::Lanes(v, steps) if v.len() == self.lanes.len() => {
                for (lane, t) in self.lanes.iter_mut().zip(v) {
                    lane.import_state(t).map_err(RunError::State)?;
                }
                self.steps = *steps;
                Ok(())
            }
            State::Lanes(v, _) => Err(lanes(v.len())),
            other => Err(crate::engine::mismatch("two fluid components", other)),
        }
    }
}

/// A checkpoint of `checkpoint` lanes resumed with `run` of them.
fn other_jobs(checkpoint: usize, run: usize) -> RunError {
    RunError::State(format!(
        "the checkpoint ran {checkpoint} saturation(s) at once, this run {run}: resume with --jobs {checkpoint}"
    ))
}

impl Kind for RelpermCase {
    const NAME: &'static str = "relative_permeability";
    type Setup = RelpermSetup;

    fn setup(&self, ctx: &Context) -> Result<RelpermSetup, CaseError> {
        self.setup_checked(ctx)
    }

    fn derived(&self, s: &RelpermSetup) -> Derived {
        let mut d = Derived::default();
        let t = &self.two_phase;
        d.push("lattice spacing Δx", Some((s.units.dx, "m")), Some(1.0));
        d.push("time step Δt", Some((s.units.dt, "s")), Some(1.0));
        d.push("cells nx", None, Some(s.dims[0] as f64));
        d.push("cells ny (walls included)", None, Some(s.dims[1] as f64));
        d.push("cells nz (walls included)", None, Some(s.dims[2] as f64));
        d.push(
            "porosity (voxelised, walls included)",
            None,
            Some(s.porosity),
        );
        d.push("fluid nodes", None, Some(s.fluid_nodes as f64));
        d.push("τ water", None, Some(t.tau_water));
        d.push("τ oil", None, Some(t.tau_oil));
        d.push(
            "viscosity ratio M = μ_o/μ_w",
            None,
            Some((t.tau_oil - 0.5) / (t.tau_water - 0.5)),
        );
        d.push("G (fluid–fluid)", None, Some(t.g));
        d.push("G_s water", None, Some(s.params.g_solid[0]));
        d.push("G_s oil", None, Some(s.params.g_solid[1]));
        d.push(
            "contact angle through water (Huang et al. 2007), °",
            None,
            Some(s.contact_angle),
        );
        d.push(
            "body force density on each phase",
            Some((
                s.units
                    .force_density_to_si(self.relative_permeability.force_lattice),
                "N/m³",
            )),
            Some(self.relative_permeability.force_lattice),
        );
        d.push(
            "saturations",
            None,
            Some(self.relative_permeability.saturations.len() as f64),
        );
        d.push(
            "estimated memory",
            Some((
                (s.solid.len() * (crate::case::BYTES_PER_CELL + EXTRA_BYTES_PER_CELL)
                    + crate::case::BASE_BYTES) as f64,
                "B",
            )),
            None,
        );
        d
    }

    fn step_limit(&self, _: &RelpermSetup, steps: u64) -> Vec<StepLimit> {
        // Each solve (the absolute one, each saturation) and the whole run.
        let mut v = crate::case::run_step_limit(self.run.max_steps, self.run.check_interval, steps);
        if self.run.max_total_steps.is_none_or(|t| steps < t) {
            v.push(StepLimit::Int("run.max_total_steps", steps));
        }
        v
    }

    fn build(&self, s: &RelpermSetup, env: &Build) -> Result<Box<dyn Model>, RunError> {
        let mut progress = Record::default();
        if !env.restoring {
            // k_abs first: the single-phase solver on the same lattice.
            let (case, setup) = self.absolute_case(s);
            env.progress
                .update(0, "absolute permeability (single phase)".into());
            let mut model = case.build(&setup, env)?;
            let (k, steps, converged) = crate::driver::converge(model.as_mut(), env.stop)?;
            if env.stop.load(std::sync::atomic::Ordering::Relaxed) {
                return Err(RunError::Stopped(
                    "during the absolute-permeability solve".into(),
                ));
            }
            progress.k_abs = k;
            progress.abs_steps = steps;
            progress.abs_converged = converged;
        }
        // One lane per job, each starting on the next saturation.
        let saturations = &self.relative_permeability.saturations;
        let jobs = env.jobs.clamp(1, saturations.len());
        let fill = filling_order(s.dims, &s.solid);
        let lanes = (0..jobs)
            .map(|k| {
                let water = placement(self, s, &fill, saturations[k], k);
                let sim = TwoComponent::new(s.dims, s.solid.clone(), s.params, |i| {
                    densities(&self.two_phase, water[i])
                });
                // Side by side, each lane sweeps on a thread of its own (splitting every
                // lane's sweep over the run's threads as well cost 40% more on 2 cores).
                if jobs > 1 {
                    rayon::ThreadPoolBuilder::new()
                        .num_threads(1)
                        .build()
                        .map(|p| sim.with_pool(std::sync::Arc::new(p)))
                        .map_err(|e| RunError::State(format!("a lane's thread: {e}")))
                } else {
                    Ok(match env.pool {
                        Some(p) => sim.with_pool(p.clone()),
                        None => sim,
                    })
                }
            })
            .collect::<Result<Vec<TwoComponent>, RunError>>()?;
        progress.next = jobs;
        progress.lanes = (0..jobs)
            .map(|k| LaneRecord {
                index: Some(k),
                ..LaneRecord::default()
            })
            .collect();
        let now = std::time::Instant::now();
        Ok(Box::new(RelpermModel {
            case: self.clone(),
            setup: s.clone(),
            sim: Lanes {
                active: vec![true; jobs],
                lanes,
                steps: 0,
                pool: env.pool.cloned(),
            },
            progress,
            fill,
            clocks: vec![now; jobs],
        }))
    }
}

/// The densities `[ρ_water, ρ_oil]` of a node of water fraction `phi`.
fn densities(t: &TwoPhaseSection, phi: f64) -> [f64; 2] {
    let span = t.density_major - t.density_minor;
    [t.density_minor + span * phi, t.density_major - span * phi]
}

/// A relative-permeability run.
struct RelpermModel {
    case: RelpermCase,
    setup: RelpermSetup,
    sim: Lanes,
    progress: Record,
    /// The wettability placement's order.
    fill: Filling,
    /// Per lane: since its current saturation (re)started in this process.
    clocks: Vec<std::time::Instant>,
}

/// The phase field of water at node `i` (0 in bulk oil, 1 in bulk water).
fn phase(sim: &TwoComponent, t: &TwoPhaseSection, i: usize) -> f64 {
    let [a, b] = sim.density_at(i);
    if a + b <= 0.0 {
        return 0.0;
    }
    let bulk = (t.density_major - t.density_minor) / (t.density_major + t.density_minor);
    (((a - b) / (a + b) / bulk + 1.0) / 2.0).clamp(0.0, 1.0)
}

/// What a check measures.
struct Measure {
    s_w: f64,
    k: [f64; 2],
    max_speed: f64,
    finite: bool,
}

impl RelpermModel {
    /// The water saturation and each phase's permeability (lattice units): the
    /// superficial flux `q_σ = Σ φ_σ u_x / N` of the whole-fluid velocity weighted by
    /// the phase field, and `k_σ = μ_σ q_σ / F = ν_σ q_σ / a`; in node order.
    fn measure(&self, lane: usize) -> Measure {
        let sim = &self.sim.lanes[lane];
        let t = &self.case.two_phase;
        let n = self.setup.solid.len();
        let (mut q, mut sw, mut umax, mut finite) = ([0.0; 2], 0.0, 0.0f64, true);
        for i in 0..n {
            if self.setup.solid[i] {
                continue;
            }
            let (rho, u) = sim.velocity(i);
            if !(rho.is_finite() && u[0].is_finite() && rho > 0.0) {
                finite = false;
                break;
            }
            let phi = phase(sim, t, i);
            q[0] += phi * u[0];
            q[1] += (1.0 - phi) * u[0];
            sw += phi;
            umax = umax.max((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt());
        }
        let nu = [t.tau_water, t.tau_oil].map(|tau| (tau - 0.5) / 3.0);
        let a = self.setup.acceleration;
        Measure {
            s_w: sw / self.setup.fluid_nodes as f64,
            k: [nu[0] * q[0] / n as f64 / a, nu[1] * q[1] / n as f64 / a],
            max_speed: umax,
            finite,
        }
    }

    /// Records lane `lane`'s point and starts it on the next saturation no lane has
    /// taken, or idles it.
    fn finish_point(&mut self, lane: usize, m: &Measure, converged: bool) {
        let p = &mut self.progress;
        let saturations = &self.case.relative_permeability.saturations;
        let sim = &mut self.sim.lanes[lane];
        let record = &mut p.lanes[lane];
        let Some(index) = record.index else {
            return;
        };
        let wall = self.clocks[lane].elapsed().as_secs_f64();
        p.points.push(Point {
            target: saturations[index],
            s_w: m.s_w,
            k_rw: m.k[0] / p.k_abs,
            k_ro: m.k[1] / p.k_abs,
            steps: sim.steps() - record.start,
            converged,
            wall_s: wall,
            index,
        });
        p.wall_s += wall;
        p.unwritten = true;
        record.last = None;
        record.start = sim.steps();
        record.index = None;
        if let Some(&next) = saturations.get(p.next) {
            let water = placement(&self.case, &self.setup, &self.fill, next, p.next);
            let t = self.case.two_phase.clone();
            sim.initialise(|i| densities(&t, water[i]));
            record.index = Some(p.next);
            p.next += 1;
        } else {
            self.sim.active[lane] = false;
        }
        self.clocks[lane] = std::time::Instant::now();
    }

    /// The finished points in the order of `relative_permeability.saturations`.
    fn points(&self) -> Vec<Point> {
        let mut v = self.progress.points.clone();
        v.sort_by_key(|p| p.index);
        v
    }

    /// Writes the curve so far: `/relative_permeability` and the CSV.
    fn write_curve(&self, results: &ResultsFile) -> Result<(), RunError> {
        let pts = &self.points();
        let col = |f: fn(&Point) -> f64| pts.iter().map(f).collect::<Vec<f64>>();
        let (target, s_w, k_rw, k_ro) = (
            col(|p| p.target),
            col(|p| p.s_w),
            col(|p| p.k_rw),
            col(|p| p.k_ro),
        );
        let k_abs = self.setup.units.area_to_si(self.progress.k_abs);
        let (kw, ko): (Vec<f64>, Vec<f64>) =
            pts.iter().map(|p| (p.k_rw * k_abs, p.k_ro * k_abs)).unzip();
        let steps: Vec<u64> = pts.iter().map(|p| p.steps).collect();
        let conv: Vec<u8> = pts.iter().map(|p| u8::from(p.converged)).collect();
        results.write_columns(
            "relative_permeability",
            &[
                Column::F64("target_saturation", &target, 1),
                Column::F64("water_saturation", &s_w, 1),
                Column::F64("k_rw", &k_rw, 1),
                Column::F64("k_ro", &k_ro, 1),
                Column::F64("k_w_m2", &kw, 1),
                Column::F64("k_o_m2", &ko, 1),
                Column::U64("steps", &steps),
                Column::U8("converged", &conv),
            ],
        )?;
        results.set_group_attr("relative_permeability", "absolute_permeability_m2", k_abs)?;
        let mut csv =
            String::from("target_saturation,water_saturation,k_rw,k_ro,steps,converged\n");
        for p in pts {
            csv.push_str(&format!(
                "{},{},{},{},{},{}\n",
                p.target,
                p.s_w,
                p.k_rw,
                p.k_ro,
                p.steps,
                u8::from(p.converged)
            ));
        }
        crate::output::write_atomic(&results.dir().join(CSV_FILE), csv.as_bytes())
    }
}

impl Model for RelpermModel {
    fn engine(&self) -> &dyn Engine {
        &self.sim
    }
    fn engine_mut(&mut self) -> &mut dyn Engine {
        &mut self.sim
    }
    fn units(&self) -> Option<&Units> {
        Some(&self.setup.units)
    }
    fn guards(&self) -> Guards {
        Guards::lattice(
            self.case.lattice.max_mach,
            "relative_permeability.force_lattice",
        )
    }
    fn schedule(&self) -> Schedule {
        let n = self.case.relative_permeability.saturations.len() as u64;
        Schedule {
            max_steps: self
                .case
                .run
                .max_steps
                .saturating_mul(n)
                .min(self.case.run.max_total_steps.unwrap_or(u64::MAX)),
            check_interval: self.case.run.check_interval,
            tolerance: None,
            per_step: false,
            record_initial: false,
            snapshots: true,
        }
    }
    fn extra_state(&self) -> Vec<u8> {
        crate::checkpoint::encode(&self.progress)
    }
    fn restore_extra(&mut self, bytes: &[u8]) -> Result<(), RunError> {
        self.progress = crate::checkpoint::decode(bytes)?;
        let lanes = &self.progress.lanes;
        if lanes.len() != self.sim.lanes.len() {
            return Err(other_jobs(lanes.len(), self.sim.lanes.len()));
        }
        for (on, record) in self.sim.active.iter_mut().zip(lanes) {
            *on = record.index.is_some();
        }
        self.clocks.fill(std::time::Instant::now());
        Ok(())
    }
    /// Each running lane's check: a row of the time series per lane (the first lane's
    /// is the observation's row, the others follow it at the same time).
    fn observe(&mut self, _: Option<&lbm::FluidSums>, _: u64) -> Result<Observation, RunError> {
        let step = Engine::steps(&self.sim);
        let total = self.case.relative_permeability.saturations.len();
        let mut rows = Vec::new();
        let mut messages = Vec::new();
        for lane in 0..self.sim.lanes.len() {
            let Some(index) = self.progress.lanes[lane].index else {
                continue;
            };
            let m = self.measure(lane);
            let lane_step = self.sim.lanes[lane].steps();
            let record = &self.progress.lanes[lane];
            if !m.finite {
                return Err(RunError::Unstable {
                    step,
                    what: "a non-finite or non-positive density".into(),
                    place: "the two-component lattice".into(),
                    hint:
                        "lower relative_permeability.force_lattice or use the calibrated two_phase set"
                            .into(),
                });
            }
            let mach = m.max_speed * 3f64.sqrt();
            if mach > self.case.lattice.max_mach && lane_step - record.start >= RELAX_STEPS {
                return Err(RunError::Unstable {
                    step,
                    what: format!(
                        "lattice Mach number {mach:.3} > lattice.max_mach = {}",
                        self.case.lattice.max_mach
                    ),
                    place: "the two-component lattice".into(),
                    hint: "lower relative_permeability.force_lattice (spurious currents grow with G and the density contrast)".into(),
                });
            }
            let k_abs = self.progress.k_abs;
            let kr = [m.k[0] / k_abs, m.k[1] / k_abs];
            let tol = self.case.run.tolerance;
            let settled = record.last.is_some_and(|(w, o)| {
                (kr[0] - w).abs() < tol * kr[0].abs().max(0.01)
                    && (kr[1] - o).abs() < tol * kr[1].abs().max(0.01)
            });
            let change = record.last.map_or(f64::INFINITY, |(w, o)| {
                ((kr[0] - w).abs() / kr[0].abs().max(0.01))
                    .max((kr[1] - o).abs() / kr[1].abs().max(0.01))
            });
            rows.push(vec![
                ("saturation_index", index as f64),
                ("water_saturation", m.s_w),
                ("k_rw", kr[0]),
                ("k_ro", kr[1]),
                ("change", change),
                (
                    "max_velocity_m_s",
                    self.setup.units.velocity_to_si(m.max_speed),
                ),
            ]);
            messages.push(format!(
                "S_w {:.3} ({}/{total}): k_rw {:.4}, k_ro {:.4}, change {change:.1e}",
                m.s_w,
                index + 1,
                kr[0],
                kr[1]
            ));
            let budget = lane_step - record.start >= self.case.run.max_steps
                || self.case.run.max_total_steps.is_some_and(|t| step >= t);
            self.progress.lanes[lane].last = Some((kr[0], kr[1]));
            if settled || budget {
                self.finish_point(lane, &m, settled);
            }
        }
        let mut rows = rows.into_iter();
        Ok(Observation {
            row: rows.next().unwrap_or_default(),
            more_rows: rows.collect(),
            monitor: None,
            message: messages.join(" | "),
            done: self.progress.points.len() >= total,
        })
    }
    fn snapshot(&mut self, results: &mut ResultsFile) -> Result<(), RunError> {
        if self.progress.unwritten {
            self.write_curve(results)?;
            self.progress.unwritten = false;
        }
        Ok(())
    }
    fn finish(
        &mut self,
        results: &ResultsFile,
        _: &OutputDir,
        stats: &RunStats,
    ) -> Result<Map<String, Value>, RunError> {
        self.write_curve(results)?;
        let p = &self.progress;
        let s = &self.setup;
        let u = &s.units;
        let mut m = Map::new();
        m.insert(
            "absolute_permeability_m2".into(),
            json!(u.area_to_si(p.k_abs)),
        );
        m.insert("absolute_permeability_lattice".into(), json!(p.k_abs));
        m.insert("absolute_permeability_steps".into(), json!(p.abs_steps));
        m.insert(
            "absolute_permeability_converged".into(),
            json!(p.abs_converged),
        );
        m.insert("porosity".into(), json!(s.porosity));
        m.insert("structure".into(), json!(s.source));
        m.insert("contact_angle_deg".into(), json!(s.contact_angle));
        m.insert("g_solid".into(), json!(s.params.g_solid));
        m.insert(
            "forcing".into(),
            json!(match s.params.forcing {
                Forcing::VelocityShift => "velocity_shift",
                Forcing::Explicit => "explicit",
            }),
        );
        m.insert(
            "relaxation".into(),
            json!(match s.params.relaxation {
                Relaxation::Component => "component",
                Relaxation::Mixture { .. } => "mixture",
            }),
        );
        m.insert(
            "viscosity_ratio".into(),
            json!((s.params.tau[1] - 0.5) / (s.params.tau[0] - 0.5)),
        );
        let points = self.points();
        let col = |f: fn(&Point) -> f64| points.iter().map(f).collect::<Vec<f64>>();
        m.insert("target_saturation".into(), json!(col(|p| p.target)));
        m.insert("water_saturation".into(), json!(col(|p| p.s_w)));
        m.insert("k_rw".into(), json!(col(|p| p.k_rw)));
        m.insert("k_ro".into(), json!(col(|p| p.k_ro)));
        m.insert(
            "converged".into(),
            json!(points.iter().map(|p| p.converged).collect::<Vec<bool>>()),
        );
        m.insert("saturations_done".into(), json!(p.points.len()));
        let e = endpoints(&points, self.case.relative_permeability.endpoint_threshold);
        let opt = |v: Option<f64>| v.map_or(Value::Null, |x| json!(x));
        m.insert("connate_water_saturation".into(), opt(e.connate_water));
        m.insert("residual_oil_saturation".into(), opt(e.residual_oil));
        m.insert("crossing_saturation".into(), opt(e.crossing.map(|c| c.0)));
        m.insert(
            "crossing_relative_permeability".into(),
            opt(e.crossing.map(|c| c.1)),
        );
        m.insert("steps_total".into(), json!(stats.steps));
        if let Some(h) = s.slit_height {
            m.insert("slit_height_cells".into(), json!(h));
        }
        if let Some(c) = &s.sample_case {
            m.insert(
                "sample_structure_case".into(),
                json!(c.display().to_string()),
            );
        }
        for (k, v) in [
            ("connate_water_saturation", e.connate_water),
            ("residual_oil_saturation", e.residual_oil),
            ("crossing_saturation", e.crossing.map(|c| c.0)),
        ] {
            if let Some(v) = v {
                results.set_group_attr("relative_permeability", k, v)?;
            }
        }
        Ok(m)
    }
}

/// The curves' end points.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Endpoints {
    /// The water saturation below which water is immobile (k_rw reaches the threshold),
    /// interpolated; none when k_rw is above it at the lowest saturation run.
    pub connate_water: Option<f64>,
    /// The oil saturation `1 − S_w` at which oil becomes immobile; none when k_ro is
    /// above the threshold at the highest saturation run.
    pub residual_oil: Option<f64>,
    /// `(S_w, k_r)` where k_rw = k_ro, interpolated.
    pub crossing: Option<(f64, f64)>,
}

/// The end points of curves sorted by measured saturation, by linear interpolation
/// between the points that bracket them.
pub fn endpoints(points: &[Point], threshold: f64) -> Endpoints {
    let mut p: Vec<&Point> = points.iter().collect();
    p.sort_by(|a, b| a.s_w.total_cmp(&b.s_w));
    let lerp = |x0: f64, y0: f64, x1: f64, y1: f64, y: f64| {
        if (y1 - y0).abs() < 1e-300 {
            x0
        } else {
            x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        }
    };
    let mut e = Endpoints::default();
    for w in p.windows(2) {
        let (a, b) = (w[0], w[1]);
        if e.connate_water.is_none() && a.k_rw < threshold && b.k_rw >= threshold {
            e.connate_water = Some(lerp(a.s_w, a.k_rw, b.s_w, b.k_rw, threshold));
        }
        if a.k_ro >= threshold && b.k_ro < threshold {
            e.residual_oil = Some(1.0 - lerp(a.s_w, a.k_ro, b.s_w, b.k_ro, threshold));
        }
        let (da, db) = (a.k_rw - a.k_ro, b.k_rw - b.k_ro);
        if e.crossing.is_none() && da < 0.0 && db >= 0.0 {
            let s = lerp(a.s_w, da, b.s_w, db, 0.0);
            let k = a.k_rw + (s - a.s_w) * (b.k_rw - a.k_rw) / (b.s_w - a.s_w).max(1e-300);
            e.crossing = Some((s, k));
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_distance_transform_is_exact_and_periodic() {
        // One solid node in a periodic 7 × 5 × 3 box: the distance is to its nearest
        // image.
        let dims = [7, 5, 3];
        let n = 7 * 5 * 3;
        let mut solid = vec![false; n];
        solid[1 + 7 * (2 + 5)] = true;
        let d = distance_squared(dims, &solid);
        for z in 0..3 {
            for y in 0..5 {
                for x in 0..7 {
                    let w = |a: i64, b: i64, m: i64| {
                        let d = (a - b).rem_euclid(m);
                        d.min(m - d)
                    };
                    let e = w(x, 1, 7).pow(2) + w(y, 2, 5).pow(2) + w(z, 1, 3).pow(2);
                    assert_eq!(d[x as usize + 7 * (y as usize + 5 * z as usize)], e as f64);
                }
            }
        }
    }

    #[test]
    fn endpoints_interpolate_between_bracketing_points() {
        let pt = |s_w: f64, k_rw: f64, k_ro: f64| Point {
            index: 0,
            s_w,
            k_rw,
            k_ro,
            ..Point::default()
        };
        let e = endpoints(
            &[
                pt(0.2, 0.0, 0.6),
                pt(0.4, 0.02, 0.3),
                pt(0.6, 0.2, 0.1),
                pt(0.8, 0.5, 0.0),
            ],
            0.01,
        );
        assert!((e.connate_water.unwrap() - 0.3).abs() < 1e-12);
        // k_ro: 0.1 at 0.6, 0 at 0.8 → 0.01 at 0.78: S_or = 0.22.
        assert!((e.residual_oil.unwrap() - 0.22).abs() < 1e-12);
        // k_rw − k_ro: −0.28 at 0.4, +0.1 at 0.6 → 0 at 0.4 + 0.2·0.28/0.38.
        let s = 0.4 + 0.2 * 0.28 / 0.38;
        let (cs, ck) = e.crossing.unwrap();
        assert!((cs - s).abs() < 1e-12);
        assert!((ck - (0.02 + (s - 0.4) * 0.9)).abs() < 1e-12);
        assert_eq!(endpoints(&[pt(0.3, 0.5, 0.5)], 0.01), Endpoints::default());
    }
}
