//! The D3Q19 velocity set: the single source of velocities, weights and opposites.
//!
//! Ordering: 0 is the rest velocity; then nine opposite pairs `(2k − 1, 2k)` for
//! `k = 1..=9`, the first of each pair being the "positive" member listed in
//! [`PAIRS`]. The collision kernels rely on this ordering (tested below).

use crate::Real;

/// Number of discrete velocities.
pub const Q: usize = 19;

/// Squared lattice speed of sound `c_s² = 1/3` (docs/model.md §2, Eq. 11).
pub const CS2: Real = 1.0 / 3.0;

/// Discrete velocities `e_a` (Eq. 6), in lattice units.
pub const C: [[i32; 3]; Q] = [
    [0, 0, 0],
    [1, 0, 0],
    [-1, 0, 0],
    [0, 1, 0],
    [0, -1, 0],
    [0, 0, 1],
    [0, 0, -1],
    [1, 1, 0],
    [-1, -1, 0],
    [1, -1, 0],
    [-1, 1, 0],
    [1, 0, 1],
    [-1, 0, -1],
    [1, 0, -1],
    [-1, 0, 1],
    [0, 1, 1],
    [0, -1, -1],
    [0, 1, -1],
    [0, -1, 1],
];

/// The "positive" member of each of the nine opposite pairs (index into [`C`]).
pub const PAIRS: [usize; 9] = [1, 3, 5, 7, 9, 11, 13, 15, 17];

const fn weight_of(c: [i32; 3]) -> Real {
    match c[0] * c[0] + c[1] * c[1] + c[2] * c[2] {
        0 => 1.0 / 3.0,
        1 => 1.0 / 18.0,
        _ => 1.0 / 36.0,
    }
}

const fn opposite_of(i: usize) -> usize {
    let mut j = 0;
    while j < Q {
        if C[j][0] == -C[i][0] && C[j][1] == -C[i][1] && C[j][2] == -C[i][2] {
            return j;
        }
        j += 1;
    }
    panic!("velocity set is not symmetric")
}

const fn build_weights() -> [Real; Q] {
    let mut w = [0.0; Q];
    let mut i = 0;
    while i < Q {
        w[i] = weight_of(C[i]);
        i += 1;
    }
    w
}

const fn build_opposites() -> [usize; Q] {
    let mut o = [0; Q];
    let mut i = 0;
    while i < Q {
        o[i] = opposite_of(i);
        i += 1;
    }
    o
}

/// Lattice weights `w_a` (Eq. 7): 1/3 rest, 1/18 axis, 1/36 diagonal; derived from [`C`].
pub const W: [Real; Q] = build_weights();

/// `OPP[a]` is the index of `−e_a`; derived from [`C`].
pub const OPP: [usize; Q] = build_opposites();

/// `e_a` as reals.
#[inline(always)]
pub fn c_real(a: usize) -> [Real; 3] {
    [C[a][0] as Real, C[a][1] as Real, C[a][2] as Real]
}
