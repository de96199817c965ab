//! Contact bonds (docs/model.md §1, Eqs. 4–5): the cementation of a pair.
//!
//! A bonded pair carries a normal and a shear linear spring measured from its
//! separation at bonding: `F_n^b = k_n^b (d − d₀)` (tension positive) and an incremental
//! shear spring rotated with the contact frame, `F_s^b = −k_s^b u_s`, plus viscous
//! damping calibrated to the pair's restitution. The bond breaks for good when the
//! tensile force reaches `σ_max S_c` or the shear force `τ_max S_c`, `S_c = π r_b²`,
//! `r_b = λ (r₁ + r₂)/2`. While intact the bond replaces the Hertz contact of the pair
//! ([`BondModel::Contact`], the default) or acts beside it ([`BondModel::Parallel`]);
//! after a break the pair interacts by Hertz contact only.

use crate::error::DemError;
use crate::math::{Real, Vec3};
use crate::rebuild::key;
use crate::system::DemSystem;

/// How an intact bond and the pair's Hertz–Mindlin contact share the load
/// (docs/dem.md, "Contact and parallel bonds").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BondModel {
    /// The bond replaces the contact while intact (the paper's contact bond, Eqs. 4–5):
    /// the pair carries the bond's springs only, made unloaded at bonding, and the
    /// contact's force is taken over by the bonds as the sample settles.
    #[default]
    Contact,
    /// The bond acts in parallel with the frictional Hertz–Mindlin contact (PFC's
    /// parallel bond): cement laid around a loaded contact, which keeps its force and
    /// its Coulomb friction; the bond's springs start unloaded and carry what the pair
    /// takes on after bonding.
    Parallel,
}

/// Strength and stiffness of the bonds of a system.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BondParams {
    /// Tensile strength σ_max (Pa): the cementation strength.
    pub tensile_strength: Real,
    /// Shear strength τ_max (Pa); σ_max by default.
    pub shear_strength: Real,
    /// Bond modulus E_b (Pa): `k_n^b = E_b S_c / (r₁ + r₂)`.
    pub modulus: Real,
    /// Normal-to-shear stiffness ratio: `k_s^b = k_n^b / ratio`; 2.5 by default.
    pub stiffness_ratio: Real,
    /// Bond radius multiplier λ: `r_b = λ (r₁ + r₂)/2`; 1 by default (the paper's).
    pub radius_multiplier: Real,
    /// The restitution `e_b` the bonds' dashpots are calibrated to, in (0, 1]; `None`
    /// (the default) takes the pair's contact restitution. 1 is a bond without
    /// dashpots, as PFC's bonds are. The dashpots, not the springs, bound the bonded
    /// sample's DEM step (docs/dem.md, "The bonds' time step").
    pub restitution: Option<Real>,
    /// Whether a bond replaces the pair's contact or acts beside it.
    pub model: BondModel,
}

impl BondParams {
    /// Bonds of strength `sigma_max` (Pa, tension and shear) and modulus `modulus` (Pa).
    pub fn new(sigma_max: Real, modulus: Real) -> Self {
        Self {
            tensile_strength: sigma_max,
            shear_strength: sigma_max,
            modulus,
            stiffness_ratio: 2.5,
            radius_multiplier: 1.0,
            restitution: None,
            model: BondModel::Contact,
        }
    }

    /// The restitution of the bonds' dashpots between particles whose contact
    /// restitution is `contact`: [`BondParams::restitution`], else `contact`.
    pub fn dashpot_restitution(&self, contact: Real) -> Real {
        self.restitution.unwrap_or(contact)
    }

    /// Bond radius `r_b` of radii `r1`, `r2`.
    pub fn bond_radius(&self, r1: Real, r2: Real) -> Real {
        self.radius_multiplier * 0.5 * (r1 + r2)
    }

    /// Cross-section `S_c = π r_b²`.
    pub fn area(&self, r1: Real, r2: Real) -> Real {
        std::f64::consts::PI * self.bond_radius(r1, r2).powi(2)
    }
}

/// The fraction of the critical step that [`DemSystem::bond_time_step`] takes
/// (docs/dem.md, "The bonds' time step").
pub const BOND_STEP_SAFETY: Real = 0.5;

/// The springs and dashpots of a bond between spheres of radii `r1`, `r2` whose pair
/// restitution is `e`: `(k_n, k_s, c_n, c_s)` with `k_n = E_b S_c / (r₁ + r₂)`,
/// `k_s = k_n / ratio` and `c = 2β √(m* k)`, β from `e`.
pub fn bond_springs(
    params: &BondParams,
    r1: Real,
    r2: Real,
    m1: Real,
    m2: Real,
    e: Real,
) -> [Real; 4] {
    let kn = params.modulus * params.area(r1, r2) / (r1 + r2);
    let ks = kn / params.stiffness_ratio;
    let m_star = m1 * m2 / (m1 + m2);
    let beta = crate::forces::damping_ratio(e);
    [
        kn,
        ks,
        2.0 * beta * (m_star * kn).sqrt(),
        2.0 * beta * (m_star * ks).sqrt(),
    ]
}

/// The modes of one bond as if it were alone: `(ω², ζ)` of its stiffest mode bound and
/// the larger damping ratio of its two modes. The bond's springs act on the relative
/// displacement of the contact point; over the pair's masses its mobility is
/// `a = 1/m₁ + 1/m₂` along the normal and `a + b` across it, `b = r₁²/I₁ + r₂²/I₂` (the
/// spheres' rotation moves the contact point sideways). So the normal mode has
/// `ω² = k_n a`, the shear–rotation mode `ω² = k_s (a + b)` — for two equal solid
/// spheres at the default ratio 2.5, `2.8 k_n / m`, stiffer than the normal one — and the
/// damping ratios are `c √mobility / (2 √k)`. `a` and `b` are 0 for a fixed sphere.
pub fn bond_modes(springs: [Real; 4], a: Real, b: Real) -> (Real, Real) {
    let [kn, ks, cn, cs] = springs;
    let zeta = |k: Real, c: Real, mobility: Real| {
        if k > 0.0 {
            0.5 * c * (mobility / k).sqrt()
        } else {
            0.0
        }
    };
    (
        (kn * a).max(ks * (a + b)),
        zeta(kn, cn, a).max(zeta(ks, cs, a + b)),
    )
}

/// The largest stable step of the system's integrator (velocity Verlet, the dashpots
/// on the half-step velocity) for an oscillator of squared frequency `omega2` and
/// damping ratio `zeta`: `2 (√(1 + ζ²) − ζ) / ω` (infinite for `omega2 = 0`).
pub fn critical_step(omega2: Real, zeta: Real) -> Real {
    if omega2 > 0.0 {
        2.0 * ((1.0 + zeta * zeta).sqrt() - zeta) / omega2.sqrt()
    } else {
        Real::INFINITY
    }
}

/// One bond between two particles (by id).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Bond {
    /// First particle id.
    pub i: u64,
    /// Second particle id.
    pub j: u64,
    /// Centre distance at bonding (m).
    pub rest_length: Real,
    /// Normal stiffness k_n^b (N/m).
    pub kn: Real,
    /// Shear stiffness k_s^b (N/m).
    pub ks: Real,
    /// Breaking tensile force `σ_max S_c` (N).
    pub max_tension: Real,
    /// Breaking shear force `τ_max S_c` (N).
    pub max_shear: Real,
    /// Normal dashpot `2β√(m* k_n^b)` (N s/m), β from the pair's restitution.
    pub normal_damping: Real,
    /// Shear dashpot `2β√(m* k_s^b)` (N s/m).
    pub shear_damping: Real,
    /// Accumulated shear displacement (m), in the current tangent plane.
    pub shear: Vec3,
    /// Normal force of the last step (N, tension positive).
    pub normal_force: Real,
    /// Shear force magnitude of the last step (N).
    pub shear_force: Real,
    /// False once broken.
    pub intact: bool,
}

/// How a bond failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum BreakMode {
    /// Tensile normal force reached `σ_max S_c`.
    Tension,
    /// Shear force reached `τ_max S_c`.
    Shear,
}

/// A bond failure.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BreakRecord {
    /// Simulated time (s).
    pub time: Real,
    /// The two particle ids.
    pub i: u64,
    /// Second id.
    pub j: u64,
    /// Midpoint of the pair (m).
    pub position: Vec3,
    /// Mode of failure.
    pub mode: BreakMode,
    /// Normal force at failure (N, tension positive).
    pub normal_force: Real,
    /// Shear force at failure (N).
    pub shear_force: Real,
}

impl DemSystem {
    /// Bonds every pair closer than `r₁ + r₂ + gap` (m) that is not bonded yet; returns
    /// how many bonds were made. The system's bonds then follow `params.model`.
    pub fn bond_touching(&mut self, params: &BondParams, gap: Real) -> usize {
        self.params.bond_model = params.model;
        self.rebuild();
        let p = &self.particles;
        let existing: std::collections::HashSet<(u64, u64)> = self
            .bonds
            .iter()
            .filter(|b| b.intact)
            .map(|b| key(b.i, b.j))
            .collect();
        let mut made = 0;
        for k in 0..self.neighbors.first.len() {
            let (i, j) = (
                self.neighbors.first[k] as usize,
                self.neighbors.second[k] as usize,
            );
            let d = (p.position[j] - p.position[i]).norm();
            let (ri, rj) = (p.radius[i], p.radius[j]);
            if d <= ri + rj + gap && !existing.contains(&key(p.id[i], p.id[j])) {
                let area = params.area(ri, rj);
                let e = self.pair_table
                    [p.material[i] as usize * self.materials.len() + p.material[j] as usize]
                    .restitution;
                let e = params.dashpot_restitution(e);
                let [kn, ks, cn, cs] = bond_springs(params, ri, rj, p.mass[i], p.mass[j], e);
                self.bonds.push(Bond {
                    normal_damping: cn,
                    shear_damping: cs,
                    i: p.id[i],
                    j: p.id[j],
                    rest_length: d,
                    kn,
                    ks,
                    max_tension: params.tensile_strength * area,
                    max_shear: params.shear_strength * area,
                    shear: Vec3::zeros(),
                    normal_force: 0.0,
                    shear_force: 0.0,
                    intact: true,
                });
                made += 1;
            }
        }
        // Refresh the gather tables and the forces so that the new bonds show at once.
        self.rebuild();
        self.compute_forces();
        made
    }

    /// Adds bonds as they are, with their state (a sample read back from a file):
    /// both particles of each must exist and no pair may be bonded twice.
    pub fn add_bonds(&mut self, bonds: Vec<Bond>) -> Result<(), DemError> {
        let mut pairs: std::collections::HashSet<(u64, u64)> =
            self.bonds.iter().map(|b| key(b.i, b.j)).collect();
        for b in &bonds {
            let reason = if self.particles.index_of(b.i).is_none()
                || self.particles.index_of(b.j).is_none()
            {
                "joins a particle id that is not in the sample"
            } else if b.i == b.j || !pairs.insert(key(b.i, b.j)) {
                "joins a particle to itself or a pair that is bonded already"
            } else if !(b.rest_length > 0.0 && b.kn >= 0.0 && b.ks >= 0.0) {
                "needs a positive rest length and non-negative stiffnesses"
            } else {
                continue;
            };
            return Err(DemError::InvalidParameter {
                key: "bonds",
                value: format!("({}, {})", b.i, b.j),
                reason: reason.into(),
            });
        }
        self.bonds.extend(bonds);
        self.rebuild();
        self.compute_forces();
        Ok(())
    }
}
