//! Sections shared by several kinds: `[material]` (the spheres'), `[sample]` (a random
//! sample of spheres) and `[coupling]` (how particles cover the lattice).

use serde::Deserialize;

use super::{Context, LatticeSection};
use crate::error::CaseError;
use coupling::{SurfacePoint, Weighting};
use lbm::Collision;

/// `[material]`: the spheres' material (SI). Defaults: quartz sand.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSection {
    /// Density (kg/m³); 2650.
    #[serde(default = "d_density")]
    pub density: f64,
    /// Young's modulus (Pa); 1e8.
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
fn d_density() -> f64 {
    2650.0
}
fn d_young() -> f64 {
    1e8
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

impl Default for MaterialSection {
    fn default() -> Self {
        Self {
            density: d_density(),
            young: d_young(),
            poisson: d_poisson(),
            friction: d_friction(),
            restitution: d_restitution(),
            rolling_friction: 0.0,
        }
    }
}

impl MaterialSection {
    /// As a DEM material.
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

    pub(crate) fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        validate_material(ctx, "material", &self.material())
    }
}

/// The checks of a material written under `[section]`: positive density and Young's
/// modulus, Poisson's ratio in (−1, 0.5), friction ≥ 0, restitution in (0, 1], rolling
/// friction ≥ 0.
pub(crate) fn validate_material(
    ctx: &Context,
    section: &str,
    m: &dem::Material,
) -> Result<(), CaseError> {
    let checks: [(&str, bool, f64, &str); 6] = [
        (
            "density",
            m.density > 0.0,
            m.density,
            "must be positive (kg/m³)",
        ),
        ("young", m.young > 0.0, m.young, "must be positive (Pa)"),
        (
            "poisson",
            m.poisson > -1.0 && m.poisson < 0.5,
            m.poisson,
            "must be in (−1, 0.5)",
        ),
        ("friction", m.friction >= 0.0, m.friction, "must be ≥ 0"),
        (
            "restitution",
            m.restitution > 0.0 && m.restitution <= 1.0,
            m.restitution,
            "must be in (0, 1]",
        ),
        (
            "rolling_friction",
            m.rolling_friction >= 0.0,
            m.rolling_friction,
            "must be ≥ 0",
        ),
    ];
    for (key, ok, v, reason) in checks {
        if !ok {
            return Err(ctx.invalid(&format!("{section}.{key}"), v.to_string(), reason.into()));
        }
    }
    Ok(())
}

/// The radius distribution named `name` over `[min, max]` (log-normal: `median`, by
/// default the middle, and `sigma`, by default 0.2).
pub(crate) fn radius_distribution(
    name: DistributionName,
    min: f64,
    max: f64,
    median: Option<f64>,
    sigma: Option<f64>,
) -> dem::RadiusDistribution {
    match name {
        DistributionName::Uniform => dem::RadiusDistribution::Uniform { min, max },
        DistributionName::Lognormal => dem::RadiusDistribution::LogNormal {
            median: median.unwrap_or(0.5 * (min + max)),
            sigma: sigma.unwrap_or(0.2),
            min,
            max,
        },
    }
}

/// Radius distributions of `sample.distribution`.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum DistributionName {
    /// Uniform in `[radius_min, radius_max]`.
    #[default]
    Uniform,
    /// Log-normal with `radius_median`, `radius_sigma`, clipped to `[radius_min, radius_max]`.
    Lognormal,
}

/// `[sample]`: a random sample of spheres in a loose box.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleSection {
    /// Number of spheres.
    pub count: usize,
    /// `"uniform"` (default) or `"lognormal"`.
    #[serde(default)]
    pub distribution: DistributionName,
    /// Smallest radius (m).
    pub radius_min: f64,
    /// Largest radius (m).
    pub radius_max: f64,
    /// Log-normal median (m).
    pub radius_median: Option<f64>,
    /// Log-normal standard deviation of ln r; 0.2.
    pub radius_sigma: Option<f64>,
    /// The loose box `[x, y, z]` (m), lower corner at the origin.
    #[serde(rename = "box")]
    pub box_size: [f64; 3],
    /// Random seed; 1.
    #[serde(default = "d_seed")]
    pub seed: u64,
}
fn d_seed() -> u64 {
    1
}

impl SampleSection {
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

    pub(crate) fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        if self.count == 0 {
            return Err(ctx.invalid("sample.count", "0".into(), "must be ≥ 1".into()));
        }
        crate::case::particles_fit(ctx, "sample.count", self.count as f64)?;
        if !(self.radius_min > 0.0 && self.radius_max >= self.radius_min) {
            return Err(ctx.invalid(
                "sample.radius_max",
                self.radius_max.to_string(),
                format!(
                    "radii need 0 < radius_min ≤ radius_max (radius_min = {})",
                    self.radius_min
                ),
            ));
        }
        for (d, &l) in self.box_size.iter().enumerate() {
            if !(l > 4.0 * self.radius_max) {
                return Err(ctx.invalid(
                    "sample.box",
                    format!("{:?}", self.box_size),
                    format!(
                        "edge {d} must exceed 4 × radius_max = {} m",
                        4.0 * self.radius_max
                    ),
                ));
            }
        }
        let v_s = self.count as f64 * 4.0 / 3.0 * std::f64::consts::PI * self.radius_max.powi(3);
        let v_box = self.box_size.iter().product::<f64>();
        if v_s > 0.35 * v_box {
            return Err(ctx.invalid(
                "sample.box",
                format!("{:?}", self.box_size),
                format!(
                    "the spheres would fill {:.0}% of it: random placement needs ≤ 35%; enlarge the box to ≥ {:.3e} m³ or place fewer",
                    100.0 * v_s / v_box,
                    v_s / 0.35
                ),
            ));
        }
        Ok(())
    }
}

/// `[coupling]`: how particles cover the lattice.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSection {
    /// `"noble_torczynski"` (Eq. 22, default) or `"solid_fraction"` (`B = γ`).
    #[serde(default)]
    pub weighting: WeightingName,
    /// `"node"` (default) or `"centroid"`: the point of a covered cell whose rigid-body
    /// velocity it is given (and the arm of its torque).
    #[serde(default)]
    pub surface_point: SurfacePointName,
    /// Sub-cell refinement levels of the solid fraction; 1.
    #[serde(default = "d_depth")]
    pub depth: u32,
    /// DEM steps per lattice step; derived from the Rayleigh step when absent.
    pub substeps: Option<u32>,
    /// Largest displacement of a particle per lattice step (Δx); 0.5.
    #[serde(default = "d_max_disp")]
    pub max_displacement: f64,
    /// Spacing (Δx) of the grid the particles' centres are rounded to for the mapping;
    /// a plane is covered anew only when one of its particles' rounded centres moves.
    /// The kind's default when absent (0: exact, except `sand_production`).
    pub map_grid: Option<f64>,
    /// Weight `w` of the force applied in the step before in the hydrodynamic force
    /// applied to the particles, `F = (1 − w) F_exchange + w F_before`: an
    /// under-relaxation that keeps the coupling stable where a particle's covered
    /// fluid is a large share of its mass (docs/model.md §4). The kind's default when
    /// absent (0: none, except `sand_production`).
    pub force_relaxation: Option<f64>,
}

fn d_depth() -> u32 {
    1
}
fn d_max_disp() -> f64 {
    0.5
}

impl Default for CouplingSection {
    fn default() -> Self {
        Self {
            weighting: WeightingName::default(),
            surface_point: SurfacePointName::default(),
            depth: d_depth(),
            substeps: None,
            max_displacement: d_max_disp(),
            map_grid: None,
            force_relaxation: None,
        }
    }
}

/// The PSM weighting, by name.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum WeightingName {
    /// Eq. 22.
    #[default]
    NobleTorczynski,
    /// `B = γ`.
    SolidFraction,
}

/// The point of a covered cell whose velocity it is given, by name.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SurfacePointName {
    /// The node.
    #[default]
    Node,
    /// The centroid of the covered part.
    Centroid,
}

impl CouplingSection {
    /// The coupling crate's surface point.
    pub fn surface_point(&self) -> SurfacePoint {
        match self.surface_point {
            SurfacePointName::Node => SurfacePoint::Node,
            SurfacePointName::Centroid => SurfacePoint::Centroid,
        }
    }

    /// `coupling.map_grid`, or the kind's `default` when absent.
    pub fn map_grid(&self, default: f64) -> f64 {
        self.map_grid.unwrap_or(default)
    }

    /// `coupling.force_relaxation`, or the kind's `default` when absent.
    pub fn force_relaxation(&self, default: f64) -> f64 {
        self.force_relaxation.unwrap_or(default)
    }

    /// A warning when `B = γ` runs with the TRT collision where it has gone unstable:
    /// close to τ = ½ with the odd moments barely relaxed (docs/sand_production.md,
    /// "B = γ on the held sample": every held run made at τ ≤ 0.51 with Λ ≥ 3/16 became
    /// non-finite; Λ = 0.1, Λ = 0.001 and BGK ran, and so did τ = 0.6).
    pub fn unstable_weighting(&self, lattice: &LatticeSection) -> Option<String> {
        let Collision::Trt { magic } = lattice.collision() else {
            return None;
        };
        if self.weighting != WeightingName::SolidFraction || lattice.tau > 0.51 || magic <= 0.1 {
            return None;
        }
        Some(format!(
            "coupling.weighting = \"solid_fraction\" (B = γ) with TRT at τ = {} and lattice.magic = {magic} (odd relaxation time {:.1}) became unstable in every held-sample run made at τ ≤ 0.51 and Λ ≥ 3/16 (docs/sand_production.md, \"B = γ on the held sample\"); set lattice.magic ≤ 0.1, lattice.collision = \"bgk\", or leave coupling.weighting out (Eq. 22)",
            lattice.tau,
            0.5 + magic / (lattice.tau - 0.5)
        ))
    }

    /// The coupling crate's weighting.
    pub fn weighting(&self) -> Weighting {
        match self.weighting {
            WeightingName::NobleTorczynski => Weighting::NobleTorczynski,
            WeightingName::SolidFraction => Weighting::SolidFraction,
        }
    }

    /// Refuses `substeps` DEM steps per lattice step of `lattice_dt` (s) when they give
    /// a DEM step above 0.25 × the Rayleigh step `rayleigh_dt` (s).
    pub(crate) fn check_substeps(
        &self,
        ctx: &Context,
        substeps: u32,
        lattice_dt: f64,
        rayleigh_dt: f64,
    ) -> Result<(), CaseError> {
        if lattice_dt / substeps as f64 > 0.25 * rayleigh_dt {
            return Err(ctx.invalid(
                "coupling.substeps",
                substeps.to_string(),
                format!(
                    "gives a DEM step of {:.3e} s above 0.25 × the Rayleigh step {rayleigh_dt:.3e} s; use at least {} or leave it out",
                    lattice_dt / substeps as f64,
                    coupling::CoupledSystem::substeps_for(lattice_dt, rayleigh_dt, 0.25)
                ),
            ));
        }
        Ok(())
    }

    pub(crate) fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        if self.depth > 5 {
            return Err(ctx.invalid(
                "coupling.depth",
                self.depth.to_string(),
                "must be 0 to 5 (each level costs up to 8× more per surface cell; 1 puts the volume within 3e-3 from 6 cells per diameter)"
                    .into(),
            ));
        }
        if self.substeps == Some(0) {
            return Err(ctx.invalid(
                "coupling.substeps",
                "0".into(),
                "must be ≥ 1 (or leave it out to derive it from the Rayleigh step)".into(),
            ));
        }
        if !(self.max_displacement > 0.0 && self.max_displacement <= 1.0) {
            return Err(ctx.invalid(
                "coupling.max_displacement",
                self.max_displacement.to_string(),
                "must be in (0, 1] lattice spacings per lattice step".into(),
            ));
        }
        if let Some(w) = self.force_relaxation
            && !(0.0..0.9).contains(&w)
        {
            return Err(ctx.invalid(
                "coupling.force_relaxation",
                w.to_string(),
                "must be in [0, 0.9): the weight of the force before (0: the exchange's force as it is)"
                    .into(),
            ));
        }
        if let Some(g) = self.map_grid
            && !(0.0..=0.1).contains(&g)
        {
            return Err(ctx.invalid(
                "coupling.map_grid",
                g.to_string(),
                "must be in [0, 0.1] lattice spacings (0 maps every particle where it is; a grid moves a centre by up to half its spacing per axis)"
                    .into(),
            ));
        }
        Ok(())
    }
}
