//! Materials and the symmetric table of pair parameters.

use crate::math::Real;

/// An elastic, frictional material (SI).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Material {
    /// Density ρ_s (kg/m³).
    pub density: Real,
    /// Young's modulus E (Pa).
    pub young: Real,
    /// Poisson's ratio η.
    pub poisson: Real,
    /// Coulomb friction coefficient `f_r` (0.45 by default, Table 1).
    pub friction: Real,
    /// Normal coefficient of restitution e (the damping is calibrated to it).
    pub restitution: Real,
    /// Rolling-resistance coefficient μ_r (0: none).
    pub rolling_friction: Real,
}

impl Default for Material {
    /// Quartz sand: 2650 kg/m³, E = 1e8 Pa, η = 0.3, friction 0.45, e = 0.5.
    fn default() -> Self {
        Self {
            density: 2650.0,
            young: 1e8,
            poisson: 0.3,
            friction: 0.45,
            restitution: 0.5,
            rolling_friction: 0.0,
        }
    }
}

impl Material {
    /// A rigid body (a wall that does not deform): infinite modulus, so that a contact
    /// with it has `E* = E/(1 − η²)` and `G*` of the sphere alone, and the sphere's
    /// friction, restitution and rolling resistance.
    pub fn rigid() -> Self {
        Self {
            density: Real::INFINITY,
            young: Real::INFINITY,
            poisson: 0.0,
            friction: Real::INFINITY,
            restitution: 1.0,
            rolling_friction: 0.0,
        }
    }

    /// Whether this is [`Material::rigid`] (an infinite modulus).
    pub fn is_rigid(&self) -> bool {
        self.young == Real::INFINITY
    }

    /// Shear modulus `G = E / (2(1 + η))`.
    pub fn shear_modulus(&self) -> Real {
        self.young / (2.0 * (1.0 + self.poisson))
    }
}

/// Parameters of the contact law between two materials.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairParams {
    /// Effective modulus `1/E* = (1−η₁²)/E₁ + (1−η₂²)/E₂` (Pa).
    pub e_star: Real,
    /// Effective shear modulus `1/G* = 2(2−η₁)(1+η₁)/E₁ + 2(2−η₂)(1+η₂)/E₂` (Pa).
    pub g_star: Real,
    /// Friction coefficient (the smaller of the two).
    pub friction: Real,
    /// Rolling friction (the mean of the two; the other's against a rigid body).
    pub rolling_friction: Real,
    /// Restitution (the smaller of the two).
    pub restitution: Real,
    /// Damping constant α of `F_d = −α √(m* k_n) δ^{1/4} v_n` (Tsuji et al. 1992) that gives
    /// `restitution` for a Hertz contact.
    pub alpha: Real,
}

impl PairParams {
    /// The parameters between materials `a` and `b`.
    pub fn new(a: &Material, b: &Material) -> Self {
        let e_star =
            1.0 / ((1.0 - a.poisson.powi(2)) / a.young + (1.0 - b.poisson.powi(2)) / b.young);
        let g_star = 1.0
            / (2.0 * (2.0 - a.poisson) * (1.0 + a.poisson) / a.young
                + 2.0 * (2.0 - b.poisson) * (1.0 + b.poisson) / b.young);
        let restitution = a.restitution.min(b.restitution);
        Self {
            e_star,
            g_star,
            friction: a.friction.min(b.friction),
            rolling_friction: match (a.is_rigid(), b.is_rigid()) {
                (true, false) => b.rolling_friction,
                (false, true) => a.rolling_friction,
                _ => 0.5 * (a.rolling_friction + b.rolling_friction),
            },
            restitution,
            alpha: restitution_damping(restitution),
        }
    }
}

/// The damping constant α of the Hertz contact with nonlinear viscous damping
/// `F = k_n δ^{3/2} − α √(m* k_n) δ^{1/4} δ̇` (Tsuji, Tanaka & Ishida 1992) for which the
/// coefficient of restitution is `e`.
///
/// In the units `x = δ/δ₀`, `τ = t v₀/δ₀` with `δ₀ = (m* v₀²/k_n)^{2/5}` the collision is
/// `x'' = −x^{3/2} − α x^{1/4} x'`, `x(0) = 0`, `x'(0) = 1`, so e depends on α alone. We
/// integrate it (RK4, 4000 steps per unit time) until the force vanishes (no tension)
/// or the overlap closes, and solve for α by bisection; e(α) is monotonic.
pub fn restitution_damping(e: Real) -> Real {
    if e >= 1.0 {
        return 0.0;
    }
    let e = e.max(1e-3);
    let (mut lo, mut hi) = (0.0, 20.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if restitution_of(mid) > e {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

/// Coefficient of restitution of the dimensionless damped Hertz collision for α.
pub(crate) fn restitution_of(alpha: Real) -> Real {
    let h = 2.5e-4;
    let accel = |x: Real, v: Real| {
        let x = x.max(0.0);
        -(x * x.sqrt()) - alpha * x.sqrt().sqrt() * v
    };
    let (mut x, mut v) = (0.0f64, 1.0f64);
    for _ in 0..400_000 {
        let (k1x, k1v) = (v, accel(x, v));
        let (k2x, k2v) = (
            v + 0.5 * h * k1v,
            accel(x + 0.5 * h * k1x, v + 0.5 * h * k1v),
        );
        let (k3x, k3v) = (
            v + 0.5 * h * k2v,
            accel(x + 0.5 * h * k2x, v + 0.5 * h * k2v),
        );
        let (k4x, k4v) = (v + h * k3v, accel(x + h * k3x, v + h * k3v));
        let nx = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        let nv = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        // The contact ends when the overlap closes or the (compressive) force vanishes.
        if nx <= 0.0 || (nv < 0.0 && accel(nx, nv) >= 0.0) {
            return -nv.min(0.0);
        }
        x = nx;
        v = nv;
    }
    0.0
}

/// Rayleigh time step `π r √(ρ/G) / (0.1631 η + 0.8766)` of a sphere of radius `r`.
pub fn rayleigh_time_step(radius: Real, m: &Material) -> Real {
    std::f64::consts::PI * radius * (m.density / m.shear_modulus()).sqrt()
        / (0.1631 * m.poisson + 0.8766)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rigid_body_leaves_the_contact_to_the_other_material() {
        let sand = Material {
            rolling_friction: 0.1,
            ..Material::default()
        };
        let p = PairParams::new(&sand, &Material::rigid());
        assert_eq!(p, PairParams::new(&Material::rigid(), &sand));
        assert!((p.e_star - sand.young / (1.0 - 0.09)).abs() < 1e-6 * p.e_star);
        let g = sand.young / (2.0 * (2.0 - 0.3) * 1.3);
        assert!((p.g_star - g).abs() < 1e-6 * g);
        assert_eq!(
            (p.friction, p.restitution, p.rolling_friction),
            (0.45, 0.5, 0.1)
        );
    }

    #[test]
    fn damping_calibration_inverts_the_restitution() {
        assert!((restitution_of(0.0) - 1.0).abs() < 1e-6);
        for e in [0.2, 0.5, 0.8, 0.95] {
            let a = restitution_damping(e);
            assert!((restitution_of(a) - e).abs() < 1e-6, "e {e}: alpha {a}");
        }
    }
}
