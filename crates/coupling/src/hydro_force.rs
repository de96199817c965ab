//! From the momentum exchange of a lattice step back to the hydrodynamic force and
//! torque on each particle (docs/model.md §4, Eqs. 24–25), plane by plane and then over
//! the planes in order.

use dem::math::Vec3;
use lbm::PlaneCells;

use crate::coupler::Coupler;
use crate::mapping::{Plane, SHARED};
use crate::weighting::SurfacePoint;

impl Plane {
    /// Force and torque on each particle of the bin from this plane's cells, whose
    /// exchange the lattice step left in `cells` (lattice units): `−share · exchange`
    /// and the arm's cross product with it, summed in cell order.
    pub(crate) fn forces(&mut self, cells: &PlaneCells, point: SurfacePoint) {
        self.partial.clear();
        self.partial
            .resize(self.slots.len(), (Vec3::zeros(), Vec3::zeros()));
        let (nodes, exchange) = (cells.nodes(), cells.exchange());
        let mut k = 0;
        while k < self.now.cover.len() {
            let owner = self.now.cover[k].1;
            if owner & SHARED == 0 && point == SurfacePoint::Node {
                // The run of cells of one piece (one row of one particle): with the
                // arm (x_k, dy, dz), Σ arm × f needs only Σ f and Σ x_k f.
                let piece = &self.now.pieces[owner as usize];
                let x0 = piece.x0 as f64 - self.slots[piece.slot as usize].c[0];
                let (mut sum, mut xy, mut xz) = ([0.0f64; 3], 0.0, 0.0);
                while k < self.now.cover.len() && self.now.cover[k].1 == owner {
                    let (e, x) = (exchange[k], nodes[k] as f64 + x0);
                    for d in 0..3 {
                        sum[d] -= e[d];
                    }
                    xy -= x * e[1];
                    xz -= x * e[2];
                    k += 1;
                }
                let (dy, dz) = (piece.dy, piece.dz);
                let part = &mut self.partial[piece.slot as usize];
                part.0 += Vec3::from(sum);
                part.1 += Vec3::new(
                    dy * sum[2] - dz * sum[1],
                    dz * sum[0] - xz,
                    xy - dy * sum[0],
                );
                continue;
            }
            let (idx, ex, gamma) = (nodes[k], exchange[k], self.now.cover[k].0);
            let mut add = |q: u32, f: [f64; 3], gamma: f64| {
                let piece = &self.now.pieces[q as usize];
                let node = piece.arm(idx, self.slots[piece.slot as usize].c[0]);
                let arm = point.arm(node, gamma);
                let (f, arm) = (Vec3::from(f), Vec3::from(arm));
                let part = &mut self.partial[piece.slot as usize];
                part.0 += f;
                part.1 += arm.cross(&f);
            };
            if owner & SHARED == 0 {
                add(owner, ex.map(|x| -x), gamma);
            } else {
                for &(q, share, gamma) in self.now.shares((owner & !SHARED) as usize) {
                    add(q, ex.map(|x| x * -share), gamma);
                }
            }
            k += 1;
        }
    }
}

impl Coupler {
    /// Sums the planes' partial forces and torques per particle, planes in order, and
    /// converts them to SI.
    pub(crate) fn reduce(&self, n: usize, force: &mut Vec<Vec3>, torque: &mut Vec<Vec3>) {
        force.clear();
        force.resize(n, Vec3::zeros());
        torque.clear();
        torque.resize(n, Vec3::zeros());
        for plane in &self.planes {
            for (&(p, _), (f, t)) in plane.bin.iter().zip(&plane.partial) {
                force[p as usize] += f;
                torque[p as usize] += t;
            }
        }
        let fs = self.units.force_to_si(1.0);
        let ts = self.units.torque_to_si(1.0);
        for f in force.iter_mut() {
            *f *= fs;
        }
        for t in torque.iter_mut() {
            *t *= ts;
        }
    }
}
