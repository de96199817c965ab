//! Bonded fragments: the clusters of particles joined by intact bonds. The sample is
//! the largest; every other fragment (a lone grain is a fragment of one) has detached
//! from it — the second definition of produced sand (docs/sand_production.md).

use crate::bond::Bond;
use crate::math::Real;
use crate::particles::Particles;

/// The bonded clusters of a particle set.
#[derive(Clone, Debug, PartialEq)]
pub struct Fragments {
    /// Fragment of each particle (by index), `0` the largest, then by decreasing mass
    /// (ties: by smallest id).
    pub label: Vec<u32>,
    /// Particles per fragment.
    pub sizes: Vec<usize>,
    /// Mass per fragment (kg).
    pub masses: Vec<Real>,
}

impl Fragments {
    /// The clusters of `particles` joined by the intact bonds of `bonds` whose two
    /// particles are present (a bond to a particle that left joins nothing).
    pub fn of(particles: &Particles, bonds: &[Bond]) -> Self {
        let n = particles.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(p: &mut [usize], mut v: usize) -> usize {
            while p[v] != v {
                p[v] = p[p[v]];
                v = p[v];
            }
            v
        }
        for b in bonds.iter().filter(|b| b.intact) {
            if let (Some(i), Some(j)) = (particles.index_of(b.i), particles.index_of(b.j)) {
                let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
                if ri != rj {
                    parent[ri.max(rj)] = ri.min(rj);
                }
            }
        }
        // Roots in id order, then ranked by mass (largest first), ties by smallest id.
        let mut root_of = vec![usize::MAX; n];
        let mut roots: Vec<(Real, u64, usize, usize)> = Vec::new(); // mass, min id, size, root
        let mut slot = vec![usize::MAX; n];
        // In id order, so that a fragment's mass does not depend on where the others'
        // particles sit in the arrays (a removal reorders them).
        let mut by_id: Vec<usize> = (0..n).collect();
        by_id.sort_unstable_by_key(|&i| particles.id[i]);
        for i in by_id {
            let r = find(&mut parent, i);
            root_of[i] = r;
            if slot[r] == usize::MAX {
                slot[r] = roots.len();
                roots.push((0.0, u64::MAX, 0, r));
            }
            let e = &mut roots[slot[r]];
            e.0 += particles.mass[i];
            e.1 = e.1.min(particles.id[i]);
            e.2 += 1;
        }
        let mut order: Vec<usize> = (0..roots.len()).collect();
        order.sort_by(|&a, &b| {
            roots[b]
                .0
                .total_cmp(&roots[a].0)
                .then(roots[a].1.cmp(&roots[b].1))
        });
        let mut rank = vec![0u32; roots.len()];
        for (k, &o) in order.iter().enumerate() {
            rank[o] = k as u32;
        }
        let label = (0..n).map(|i| rank[slot[root_of[i]]]).collect();
        Self {
            label,
            sizes: order.iter().map(|&o| roots[o].2).collect(),
            masses: order.iter().map(|&o| roots[o].0).collect(),
        }
    }

    /// Mass of every fragment but the largest (kg): the detached sand.
    pub fn detached_mass(&self) -> Real {
        self.masses.iter().skip(1).sum()
    }

    /// Particles outside the largest fragment.
    pub fn detached_count(&self) -> usize {
        self.sizes.iter().skip(1).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    fn bond(i: u64, j: u64) -> Bond {
        Bond {
            i,
            j,
            rest_length: 1e-3,
            kn: 1.0,
            ks: 1.0,
            max_tension: 1.0,
            max_shear: 1.0,
            normal_damping: 0.0,
            shear_damping: 0.0,
            shear: Vec3::zeros(),
            normal_force: 0.0,
            shear_force: 0.0,
            intact: true,
        }
    }

    /// A hand-built chain 0–1–2–3–4–5 and a pair 6–7, and a lone grain 8; cutting 2–3
    /// by hand leaves {0,1,2}, {3,4,5}, {6,7}, {8}.
    #[test]
    fn detached_mass_and_fragment_sizes_are_exact() {
        let mut p = Particles::default();
        let masses = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.5, 0.25, 10.0];
        for (k, &m) in masses.iter().enumerate() {
            p.add(Vec3::new(k as f64 * 1e-3, 0.0, 0.0), 5e-4, 2650.0, 0);
            p.mass[k] = m;
        }
        let mut bonds: Vec<Bond> = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (6, 7)]
            .iter()
            .map(|&(i, j)| bond(i, j))
            .collect();
        let f = Fragments::of(&p, &bonds);
        assert_eq!(f.sizes, vec![6, 1, 2]);
        assert_eq!(f.masses, vec![21.0, 10.0, 0.75]);
        assert_eq!(f.detached_mass(), 10.75);
        assert_eq!(f.detached_count(), 3);
        bonds[2].intact = false; // 2–3 cut
        let f = Fragments::of(&p, &bonds);
        assert_eq!(f.sizes, vec![3, 1, 3, 2]);
        assert_eq!(f.masses, vec![15.0, 10.0, 6.0, 0.75]);
        assert_eq!(f.detached_mass(), 16.75);
        assert_eq!(f.label, vec![2, 2, 2, 0, 0, 0, 3, 3, 1]);
        // A particle that left takes its bonds with it: 4 gone splits {3} from {5}.
        let i4 = p.index_of(4).unwrap();
        p.swap_remove(i4);
        let f = Fragments::of(&p, &bonds);
        assert_eq!(f.masses, vec![10.0, 6.0, 6.0, 4.0, 0.75]);
        assert_eq!(f.sizes, vec![1, 3, 1, 1, 2]);
        assert_eq!(f.detached_mass(), 16.75);
    }
}
