//! The particles' order in memory: a sample numbered in no spatial order (a generator
//! places its spheres at random) makes every contact and bond join two particles far
//! apart in the arrays, and a sample larger than a core's cache is then stepped from
//! the shared cache: the bonded DEM bench runs at 0.73× its ordered rate with its
//! spheres shuffled (docs/performance.md, "The particles' order in memory").
//! [`DemSystem::sort_spatially`] renumbers the storage (not the ids) in the Morton order
//! of the particles' cells.

use crate::math::Real;
use crate::system::DemSystem;

/// The Morton (Z-order) key of a cell: the bits of its three indices interleaved, so
/// that cells near in space are mostly near in the key (21 bits an axis).
pub(crate) fn morton(c: [usize; 3]) -> u64 {
    let spread = |v: usize| {
        let mut x = (v as u64) & 0x1f_ffff;
        x = (x | (x << 32)) & 0x1f_0000_0000_ffff;
        x = (x | (x << 16)) & 0x1f_0000_ff00_00ff;
        x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
        x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
        (x | (x << 2)) & 0x1249_2492_4924_9249
    };
    spread(c[0]) | (spread(c[1]) << 1) | (spread(c[2]) << 2)
}

impl DemSystem {
    /// Reorders the particles in memory in the Morton order of cells two largest radii
    /// wide (ties in their present order), with their per-particle wall rows; ids,
    /// bonds, contact springs (carried by ids) and records are unchanged, and the
    /// neighbour list is rebuilt at the next step. The physics is the same; the sums
    /// over a particle's contacts run in another order, so the results differ from the
    /// unsorted system's in round-off.
    pub fn sort_spatially(&mut self) {
        let p = &self.particles;
        let n = p.len();
        if n < 2 {
            return;
        }
        let cell = 2.0 * p.radius.iter().cloned().fold(0.0, Real::max);
        let lo = p.position.iter().fold([Real::INFINITY; 3], |m, x| {
            [m[0].min(x.x), m[1].min(x.y), m[2].min(x.z)]
        });
        let key = |i: usize| {
            let x = p.position[i];
            morton([0, 1, 2].map(|d| ((x[d] - lo[d]) / cell).max(0.0) as usize))
        };
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_cached_key(|&i| key(i));
        if order.iter().enumerate().all(|(k, &i)| k == i) {
            return;
        }
        self.reorder(&order);
    }

    /// Reorders the particles in memory, the one at index `k` being the one that was at
    /// `order[k]`, with their per-particle wall rows ([`DemSystem::sort_spatially`]; a
    /// benchmark measures a random order with it). Ids and everything kept by them are
    /// unchanged; the neighbour list is rebuilt at the next step.
    ///
    /// # Panics
    /// If `order` is not a permutation of the particles' indices.
    pub fn reorder(&mut self, order: &[usize]) {
        self.particles.permute(order);
        let nw = self.walls.len().max(1);
        /// Rows of `w` values per particle (sized so by construction and at every
        /// rebuild, as `remove_through_holes` assumes too), reordered with the particles.
        fn rows<T: Copy>(v: &mut Vec<T>, order: &[usize], w: usize) {
            debug_assert_eq!(v.len(), order.len() * w);
            *v = order
                .iter()
                .flat_map(|&i| v[i * w..(i + 1) * w].iter().copied())
                .collect();
        }
        rows(&mut self.wall_springs, order, nw);
        rows(&mut self.wall_out, order, nw);
        rows(&mut self.wall_touch, order, 1);
        rows(&mut self.wall_near, order, 1);
        self.dirty = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;
    use crate::{BondParams, DemParams, Material, Particles, Wall};

    #[test]
    fn morton_interleaves_the_three_indices() {
        assert_eq!(morton([1, 0, 0]), 1);
        assert_eq!(morton([0, 1, 0]), 2);
        assert_eq!(morton([0, 0, 1]), 4);
        assert_eq!(morton([3, 3, 3]), 63);
        assert_eq!(morton([2, 0, 0]), 8);
        let top = (1 << 21) - 1;
        assert_eq!(morton([top, top, top]), (1u64 << 63) - 1);
    }

    /// A shuffled bonded block under gravity against walls: sorted, consecutive
    /// particles are neighbours; stepped on, every particle (by id) follows the
    /// unsorted system's path to round-off, with the same bonds intact.
    #[test]
    fn a_sorted_system_lies_in_spatial_order_and_moves_as_before() {
        let m = Material {
            density: 2650.0,
            young: 1e8,
            poisson: 0.3,
            friction: 0.45,
            restitution: 0.5,
            rolling_friction: 0.0,
        };
        let (r, s, nx) = (5e-4, 1e-3, 12);
        let mut spheres = Vec::new();
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as Real / (1u64 << 53) as Real
        };
        for k in 0..nx {
            for j in 0..nx {
                for i in 0..nx {
                    let x = Vec3::new(i as Real + 0.5, j as Real + 0.5, k as Real + 0.5) * s;
                    spheres.push((x, r * (0.98 + 0.04 * rnd())));
                }
            }
        }
        for a in (1..spheres.len()).rev() {
            let b = ((rnd() * (a + 1) as Real) as usize).min(a);
            spheres.swap(a, b);
        }
        let build = || {
            let mut p = Particles::new();
            for &(x, rad) in &spheres {
                p.add(x, rad, m.density, 0);
            }
            let hi = Vec3::new(nx as Real, nx as Real, nx as Real) * s;
            let walls = vec![
                Wall::new(Vec3::zeros(), Vec3::z(), m),
                Wall::new(hi, -Vec3::x(), m),
            ];
            let dt = 0.15 * p.rayleigh_time_step(&[m]);
            let mut sys = DemSystem::new(
                p,
                vec![m],
                walls,
                DemParams {
                    dt,
                    gravity: Vec3::new(0.0, 0.0, -9.81),
                    ..Default::default()
                },
            )
            .unwrap();
            sys.bond_touching(&BondParams::new(2e5, 1e8), 0.05 * s);
            sys.params.dt = sys.params.dt.min(sys.bond_time_step());
            sys
        };
        let (mut a, mut b) = (build(), build());
        a.run(200);
        b.run(200);
        let spread = |sys: &DemSystem| {
            let mut d: Vec<Real> = sys
                .particles
                .position
                .windows(2)
                .map(|w| (w[1] - w[0]).norm())
                .collect();
            d.sort_by(|x, y| x.partial_cmp(y).unwrap());
            d[d.len() / 2]
        };
        let before = spread(&b);
        b.sort_spatially();
        let after = spread(&b);
        assert!(after < 0.3 * before, "median step {before} m → {after} m");
        assert!(
            b.particles.id.windows(2).any(|w| w[0] > w[1]),
            "ids travel with particles"
        );
        a.run(300);
        b.run(300);
        let mut worst: Real = 0.0;
        for (i, &id) in a.particles.id.iter().enumerate() {
            let j = b.particles.index_of(id).unwrap();
            worst = worst.max((a.particles.position[i] - b.particles.position[j]).norm());
            assert_eq!(a.particles.radius[i], b.particles.radius[j]);
        }
        assert!(worst < 1e-12, "largest difference in position {worst} m");
        let intact = |sys: &DemSystem| sys.bonds.iter().filter(|b| b.intact).count();
        assert_eq!(intact(&a), intact(&b));
        assert!(
            a.particles.velocity.iter().any(|v| v.norm() > 1e-6),
            "the system moved"
        );
    }
}
