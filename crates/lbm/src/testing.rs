//! Textbook references and one-cell entry points into the crate's kernels, for the tests
//! in `tests/` — not an API (hidden from the documentation; it may change at any time).
//! They live here rather than beside the code in `#[cfg(test)]` modules so that
//! `cargo test` builds this crate once: its kernels, monomorphised for every
//! instruction set, take minutes to compile, and a unit-test build compiles them all a
//! second time (docs/performance.md, "The test suite's build").

use crate::Real;
use crate::boundary::LinkRule;
use crate::collision::{Rates, collide, collide_psm};
use crate::geometry::Node;
use crate::lanes::Lanes;
use crate::lattice::{C, CS2, OPP, Q, W, c_real};
use crate::psm::PlaneCells;

/// Textbook collision of one cell straight from the velocity table, for tests: the
/// full equilibrium and Guo source of every direction, projected onto TRT parts.
pub fn reference_collide(f: &mut [Real; Q], rates: &Rates, force: [Real; 3]) {
    let rho: Real = f.iter().sum();
    let mut u = [0.0; 3];
    for a in 0..Q {
        for d in 0..3 {
            u[d] += f[a] * C[a][d] as Real;
        }
    }
    for d in 0..3 {
        u[d] = (u[d] + 0.5 * force[d]) / rho;
    }
    let usq = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    let uf = u[0] * force[0] + u[1] * force[1] + u[2] * force[2];
    let mut feq = [0.0; Q];
    let mut src = [0.0; Q];
    for a in 0..Q {
        let c = c_real(a);
        let cu = c[0] * u[0] + c[1] * u[1] + c[2] * u[2];
        let cf = c[0] * force[0] + c[1] * force[1] + c[2] * force[2];
        feq[a] = W[a] * rho * (1.0 + cu / CS2 + cu * cu / (2.0 * CS2 * CS2) - usq / (2.0 * CS2));
        src[a] = W[a] * ((cf - uf) / CS2 + cu * cf / (CS2 * CS2));
    }
    let old = *f;
    for a in 0..Q {
        let b = OPP[a];
        let sym = 0.5 * (old[a] + old[b]) - 0.5 * (feq[a] + feq[b]);
        let asym = 0.5 * (old[a] - old[b]) - 0.5 * (feq[a] - feq[b]);
        let s_plus = 0.5 * (src[a] + src[b]);
        let s_minus = 0.5 * (src[a] - src[b]);
        f[a] = old[a] - rates.omega_plus * sym - rates.omega_minus * asym
            + rates.force_plus * s_plus
            + rates.force_minus * s_minus;
    }
}

/// The crate's collision kernel on one cell (`forced`: with the Guo source of `force`).
pub fn collide_cell(f: &mut [Real; Q], rates: &Rates, force: [Real; 3], forced: bool) {
    let mut lanes = f.map(|x| Lanes([x]));
    if forced {
        collide::<1, true, false>(&mut lanes, rates, force);
    } else {
        collide::<1, false, false>(&mut lanes, rates, force);
    }
    *f = lanes.map(|l| l.0[0]);
}

/// The crate's partially saturated collision on one cell of weight `b` and solid
/// velocity `v`; returns the momentum the solid term gave the fluid.
pub fn collide_psm_cell(
    f: &mut [Real; Q],
    rates: &Rates,
    force: [Real; 3],
    forced: bool,
    b: Real,
    v: [Real; 3],
) -> [Real; 3] {
    let mut lanes = f.map(|x| Lanes([x]));
    let (_, ex) = if forced {
        collide_psm::<1, true, false>(&mut lanes, rates, force, Lanes([b]), v.map(|x| Lanes([x])))
    } else {
        collide_psm::<1, false, false>(&mut lanes, rates, force, Lanes([b]), v.map(|x| Lanes([x])))
    };
    *f = lanes.map(|l| l.0[0]);
    ex.map(|e| e.0[0])
}

/// What returns to a fluid node of density `rho` and velocity `u` for the
/// post-collision `f_post` it sent along `a` into `node`; `None` if `node` is fluid.
pub fn link_return(node: Node, a: usize, f_post: Real, rho: Real, u: [Real; 3]) -> Option<Real> {
    LinkRule::for_node(node).map(|rule| rule.apply(a, f_post, rho, u))
}

/// The neighbour of node `(x, y, z)` along `e_a` on a periodic lattice of `dims`.
pub fn neighbour(dims: [usize; 3], x: usize, y: usize, z: usize, a: usize) -> usize {
    crate::streaming::neighbour(dims, x, y, z, a)
}

/// An empty set of cells of plane `z`.
pub fn plane_cells(dims: [usize; 3], z: usize) -> PlaneCells {
    PlaneCells::new(dims, z)
}

/// Row `y` of a plane's cells: the index of its first cell and its nodes.
pub fn plane_row(p: &PlaneCells, y: usize) -> (usize, &[u32]) {
    p.row(y)
}
