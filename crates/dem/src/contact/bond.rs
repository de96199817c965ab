//! The contact bond's force law (docs/model.md §1, Eqs. 4–5), a pure function beside
//! the Hertz–Mindlin contact.

use crate::bond::Bond;
use crate::math::{Real, Vec3};

/// What the bond law needs of one bonded pair.
#[derive(Clone, Copy, Debug)]
pub struct BondInput {
    /// Unit normal, from particle 1 to particle 2.
    pub normal: Vec3,
    /// Centre distance (m).
    pub distance: Real,
    /// Velocity of particle 2's contact point relative to particle 1's (m/s).
    pub relative_velocity: Vec3,
    /// Time step (s).
    pub dt: Real,
}

/// The force of an intact bond on particle 2 of its pair (N): the normal spring
/// `k_n^b (d − d₀)` (tension positive) with its dashpot, and the incremental shear spring
/// `−k_s^b u_s` — rotated into the current tangent plane and advanced by the tangential
/// relative velocity — with its dashpot. Updates the bond's shear spring and its last
/// normal and shear forces (what the strength criterion is checked against).
#[inline(always)]
pub fn bond_force(b: &mut Bond, input: &BondInput) -> Vec3 {
    let (n, v, dt) = (input.normal, input.relative_velocity, input.dt);
    let vn = v.dot(&n);
    let vt = v - n * vn;
    let len = b.shear.norm();
    let mut u = b.shear - n * n.dot(&b.shear);
    let pl = u.norm();
    if pl > 0.0 {
        u *= len / pl;
    }
    u += vt * dt;
    b.shear = u;
    let tension = b.kn * (input.distance - b.rest_length);
    let fs_spring = -u * b.ks;
    b.normal_force = tension;
    b.shear_force = fs_spring.norm();
    -n * (tension + b.normal_damping * vn) + fs_spring - vt * b.shear_damping
}
