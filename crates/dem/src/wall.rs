//! Plane walls, their servo control, and the outlet (a wall with a hole).

use crate::material::Material;
use crate::math::{Real, Vec3};

/// PFC-style servo: the wall moves along its normal with
/// `v = G (σ_target − σ_measured)`, `G = relaxation · A / (Σ k Δt)` from the wall's
/// current contact stiffness, capped at `max_speed`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Servo {
    /// Target compressive normal stress (Pa).
    pub target_stress: Real,
    /// Relaxation factor of the gain; 0.1 by default. The gain sees only the wall's own
    /// contact stiffness, not the softer packing behind it: 0.5 already oscillates at
    /// the speed cap in a 5³ box (tests/lib.rs), 0.05–0.1 settles to the target.
    pub relaxation: Real,
    /// Largest wall speed (m/s).
    pub max_speed: Real,
}

impl Servo {
    /// A servo to `target_stress` (Pa) with the default relaxation 0.1 and a speed cap
    /// (m/s).
    pub fn new(target_stress: Real, max_speed: Real) -> Self {
        Self {
            target_stress,
            relaxation: 0.1,
            max_speed,
        }
    }
}

/// An infinite plane that touches spheres by Hertz contact with `R* = r`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Wall {
    /// A point of the plane (m).
    pub point: Vec3,
    /// Unit normal pointing into the domain.
    pub normal: Vec3,
    /// Velocity (m/s); a servo sets it.
    pub velocity: Vec3,
    /// The wall's material.
    pub material: Material,
    /// Area the stress is measured over (m²): a face of a box; `None` for an unbounded
    /// plane, which has a force but no stress.
    pub area: Option<Real>,
    /// Servo control, if any.
    pub servo: Option<Servo>,
    /// A circular hole: centre on the plane (m) and radius (m); spheres whose centre
    /// is within the hole's circle touch only its rim ([`Wall::contact`]) and leave
    /// when their centre crosses the plane.
    pub hole: Option<(Vec3, Real)>,
    /// Force the particles exerted on the wall in the last step (N).
    pub force: Vec3,
    /// Sum of the normal contact stiffnesses dF/dδ of the last step (N/m).
    pub stiffness: Real,
}

impl Wall {
    /// A fixed wall through `point` with inward `normal` (normalised here).
    pub fn new(point: Vec3, normal: Vec3, material: Material) -> Self {
        Self {
            point,
            normal: normal.normalize(),
            velocity: Vec3::zeros(),
            material,
            area: None,
            servo: None,
            hole: None,
            force: Vec3::zeros(),
            stiffness: 0.0,
        }
    }

    /// The area of its hole (m²); 0 without one.
    pub fn hole_area(&self) -> Real {
        self.hole.map_or(0.0, |(_, r)| std::f64::consts::PI * r * r)
    }

    /// Compressive normal force of the particles on the wall in the last step (N).
    pub fn normal_force(&self) -> Real {
        -self.force.dot(&self.normal)
    }

    /// Compressive normal stress on the wall in the last step (Pa): the normal force
    /// over [`Wall::area`]; NaN for an unbounded plane.
    pub fn stress(&self) -> Real {
        self.area.map_or(Real::NAN, |a| self.normal_force() / a)
    }

    /// Signed distance of `x` from the plane (positive inside).
    #[inline]
    pub fn distance(&self, x: &Vec3) -> Real {
        (x - self.point).dot(&self.normal)
    }

    /// The contact of a sphere of radius `r` centred at `x` with the wall: the unit
    /// normal from the wall towards the sphere and the overlap (positive when they
    /// touch, else minus the gap). Outside its hole the wall is its plane. Over the
    /// hole it is the hole's rim, an edge: the nearest point of the circle, so that a
    /// sphere straddling the rim is pushed off the edge, and the contact is continuous
    /// with the plane's at the circle. (Until 2026-12-25 a sphere over the hole touched
    /// nothing, and one that drifted out across the circle after its centre had come
    /// within `r` of the plane met the plane at once with all that overlap — up to its
    /// radius —, and was thrown off at up to ~100 m/s: docs/dem.md.)
    #[inline]
    pub fn contact(&self, x: &Vec3, r: Real) -> (Vec3, Real) {
        let s = self.distance(x);
        if let Some((c, radius)) = self.hole {
            let d = x - c;
            let lateral = d - self.normal * d.dot(&self.normal);
            let rho2 = lateral.norm_squared();
            if rho2 < radius * radius {
                if s >= r {
                    return (self.normal, r - s);
                }
                let rho = rho2.sqrt();
                if rho == 0.0 {
                    // On the axis: the whole rim at one distance, its push along the
                    // normal.
                    return (self.normal, r - (radius * radius + s * s).sqrt());
                }
                let e = d - lateral * (radius / rho);
                let dist = e.norm();
                return (e / dist, r - dist);
            }
        }
        (self.normal, r - s)
    }

    /// Whether `x` projects into the hole.
    #[inline]
    pub fn in_hole(&self, x: &Vec3) -> bool {
        match self.hole {
            None => false,
            Some((c, r)) => {
                let d = x - c;
                (d - self.normal * d.dot(&self.normal)).norm_squared() < r * r
            }
        }
    }
}

/// A particle that left through a hole.
pub type Outlet = Wall;
