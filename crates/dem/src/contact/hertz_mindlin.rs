//! Hertz normal contact with Tsuji damping, Mindlin tangential history spring with a
//! Coulomb limit (docs/model.md §1, Eq. 3).
//!
//! - normal: `F_n = k_n δ^{3/2} − α √(m* k_n) δ^{1/4} v_n`, `k_n = 4/3 E* √R*`, never tensile;
//! - tangential: an incremental spring ξ (rotated into the current tangent plane every
//!   step, reset when the contact ends), `F_t = −k_t ξ` with the Mindlin stiffness
//!   `k_t = 8 G* √(R* δ)`, capped at `|F_t| ≤ f_r F_n` (then ξ is set back to the spring
//!   length that carries the capped force); no tangential dashpot (see `Coefficients`);
//! - optional rolling resistance: a torque `−μ_r R* F_n ω̂_rel` (constant directional
//!   torque model, Ai et al. 2011 type A).

use crate::material::PairParams;
use crate::math::{Real, Vec3};

/// The constants of one contact pair (from the materials, R* and m*), computed once
/// per neighbour-list build.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Coefficients {
    /// `k_n = 4/3 E* √R*` (N/m^{3/2}).
    pub kn: Real,
    /// Normal damping `α √(m* k_n)` (multiplies `δ^{1/4} v_n`).
    pub cn: Real,
    /// `8 G* √R*`: `k_t = 8 G* √R* √δ`.
    pub kt: Real,
    /// Friction coefficient.
    pub friction: Real,
    /// Rolling resistance `μ_r R*` (m).
    pub rolling: Real,
}

impl Coefficients {
    /// The constants of a contact of `params` with effective radius `r_star` (m) and
    /// mass `m_star` (kg).
    pub fn new(p: &PairParams, r_star: Real, m_star: Real) -> Self {
        let sr = r_star.sqrt();
        let kn = 4.0 / 3.0 * p.e_star * sr;
        let kt = 8.0 * p.g_star * sr;
        Self {
            kn,
            cn: p.alpha * (m_star * kn).sqrt(),
            // No tangential dashpot: with a contact's damping acting on the spin
            // (rotational inertia 2/5 m r²) of a particle with several contacts, an
            // explicit dashpot of the normal one's size is unstable at Δt ≈ 0.2 Δt_R and
            // pumped energy into static frictional packings (found by the packing tests).
            // Coulomb sliding dissipates; PFC's and YADE's Hertz–Mindlin do the same.
            kt,
            friction: p.friction,
            rolling: p.rolling_friction * r_star,
        }
    }

    /// The contact linearised at overlap `overlap` (m, > 0), as springs and dashpots
    /// `(k_n, k_t, c_n, c_t)`: the normal tangent stiffness `dF_n/dδ = 1.5 k_n √δ`, its
    /// dashpot `α √(m* k_n) δ^{1/4}`, the Mindlin stiffness `8 G* √(R* δ)` and no
    /// tangential dashpot.
    pub fn linearised(&self, overlap: Real) -> [Real; 4] {
        let root = overlap.sqrt();
        [
            1.5 * self.kn * root,
            self.kt * root,
            self.cn * root.sqrt(),
            0.0,
        ]
    }
}

/// What the contact law needs of one contact.
#[derive(Clone, Copy, Debug)]
pub struct ContactInput {
    /// Unit normal, from body 1 to body 2.
    pub normal: Vec3,
    /// Overlap δ > 0 (m).
    pub overlap: Real,
    /// Velocity of body 2's contact point relative to body 1's (m/s).
    pub relative_velocity: Vec3,
    /// Relative angular velocity ω₂ − ω₁ (rad/s), for rolling resistance.
    pub relative_spin: Vec3,
    /// Time step (s).
    pub dt: Real,
}

/// The result of one contact evaluation.
#[derive(Clone, Copy, Debug, Default)]
pub struct ContactForce {
    /// Force on body 2 (N); body 1 gets the opposite.
    pub force: Vec3,
    /// Normal force magnitude (N).
    pub normal: Real,
    /// Tangential force on body 2 (N).
    pub tangential: Vec3,
    /// Rolling-resistance torque on body 2 (N m); body 1 gets the opposite.
    pub rolling_torque: Vec3,
}

/// Evaluates the contact and updates the tangential spring `spring` in place.
#[inline(always)]
pub fn hertz_mindlin(k: &Coefficients, c: &ContactInput, spring: &mut Vec3) -> ContactForce {
    let n = c.normal;
    let d = c.overlap;
    let sd = d.sqrt();
    let d14 = sd.sqrt();
    let vn = c.relative_velocity.dot(&n);
    let fn_mag = (k.kn * d * sd - k.cn * d14 * vn).max(0.0);

    // Tangential spring: rotate into the current tangent plane, keeping its length.
    let vt = c.relative_velocity - n * vn;
    let mut xi = *spring;
    let len2 = xi.norm_squared();
    if len2 > 0.0 {
        let proj = xi - n * n.dot(&xi);
        let p2 = proj.norm_squared();
        xi = if p2 > 0.0 {
            proj * (len2 / p2).sqrt()
        } else {
            Vec3::zeros()
        };
    }
    xi += vt * c.dt;
    let kt = k.kt * sd;
    let mut ft = -xi * kt;
    let limit = k.friction * fn_mag;
    let ft2 = ft.norm_squared();
    if ft2 > limit * limit {
        ft *= if ft2 > 0.0 { limit / ft2.sqrt() } else { 0.0 };
        // The spring that carries the capped force.
        xi = if kt > 0.0 {
            ft * (-1.0 / kt)
        } else {
            Vec3::zeros()
        };
    }
    *spring = xi;

    let mut rolling = Vec3::zeros();
    if k.rolling > 0.0 {
        let w = c.relative_spin;
        let wn = w.norm();
        if wn > 0.0 {
            rolling = -w * (k.rolling * fn_mag / wn);
        }
    }
    ContactForce {
        force: n * fn_mag + ft,
        normal: fn_mag,
        tangential: ft,
        rolling_torque: rolling,
    }
}
