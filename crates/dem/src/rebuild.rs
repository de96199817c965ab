//! The neighbour rebuild: the Verlet list, the contact history carried over by particle
//! ids, and the fixed-order gather tables of the force evaluation.

use crate::id_map::IdMap;
use crate::math::Vec3;
use crate::system::{DemSystem, NO_BOND, PairOut};

impl DemSystem {
    /// Rebuilds the Verlet list, carries the tangential springs over by particle ids,
    /// and rebuilds the gather tables.
    pub(crate) fn rebuild(&mut self) {
        self.rebuild_at(None);
    }

    /// [`DemSystem::rebuild`] as if done with the particles at `reference` positions and
    /// the walls at `wall_points` (an imported state's last build, so that the list, its
    /// pair order and its next rebuild are those of the exported system); at the current
    /// positions when `None`.
    pub(crate) fn rebuild_at(&mut self, reference: Option<(&[Vec3], &[Vec3])>) {
        let p = &self.particles;
        let (at, wall_points): (&[Vec3], Vec<Vec3>) = match reference {
            Some((x, w)) => (x, w.to_vec()),
            None => (&p.position, self.walls.iter().map(|w| w.point).collect()),
        };
        let mut old: IdMap<(u64, u64), Vec3> = IdMap::default();
        for (k, s) in self.springs.iter().enumerate() {
            if *s != Vec3::zeros() {
                old.insert(self.pair_ids[k], *s);
            }
        }
        self.neighbors.build(at, &p.radius);
        let np = self.neighbors.first.len();
        let bond_of: IdMap<(u64, u64), u32> = self
            .bonds
            .iter()
            .enumerate()
            .filter(|(_, b)| b.intact)
            .map(|(k, b)| (key(b.i, b.j), k as u32))
            .collect();
        self.springs.clear();
        self.pair_bond.clear();
        self.pair_coef.clear();
        let nm = self.materials.len();
        self.pair_ids.clear();
        for k in 0..np {
            let (a, b) = (
                self.neighbors.first[k] as usize,
                self.neighbors.second[k] as usize,
            );
            let kk = key(p.id[a], p.id[b]);
            self.springs
                .push(old.get(&kk).copied().unwrap_or_else(Vec3::zeros));
            self.pair_bond
                .push(bond_of.get(&kk).copied().unwrap_or(NO_BOND));
            let (ri, rj) = (p.radius[a], p.radius[b]);
            self.pair_coef.push(crate::contact::Coefficients::new(
                &self.pair_table[p.material[a] as usize * nm + p.material[b] as usize],
                ri * rj / (ri + rj),
                p.mass[a] * p.mass[b] / (p.mass[a] + p.mass[b]),
            ));
            self.pair_ids.push(kk);
        }
        self.pair_out.resize(np, PairOut::default());
        let rolling = self.pair_coef.iter().any(|c| c.rolling > 0.0);
        self.pair_rolling.clear();
        if rolling {
            self.pair_rolling.resize(np, Vec3::zeros());
        }
        let n = p.len();
        let pairs: Vec<[u32; 2]> = self
            .neighbors
            .first
            .iter()
            .zip(&self.neighbors.second)
            .map(|(&a, &b)| [a, b])
            .collect();
        let (s, inc) = incidence(n, &pairs);
        self.incidence_start = s;
        self.incidence = inc;
        self.bond_index = self
            .bonds
            .iter()
            .map(|b| match (p.index_of(b.i), p.index_of(b.j)) {
                (Some(i), Some(j)) if b.intact => [i as u32, j as u32],
                _ => [u32::MAX, u32::MAX],
            })
            .collect();
        let (s, inc) = incidence(n, &self.bond_index);
        self.bond_incidence_start = s;
        self.bond_incidence = inc;
        self.bond_out.resize(self.bonds.len(), PairOut::default());
        let nw = self.walls.len().max(1);
        self.wall_springs.resize(n * nw, Vec3::zeros());
        self.wall_out.resize(n * nw, (Vec3::zeros(), 0.0));
        self.wall_touch.resize(n, 0);
        let skin = self.neighbors.skin;
        let walls = &self.walls;
        self.wall_near = (0..n)
            .map(|i| {
                let (x, r) = (at[i], p.radius[i]);
                walls.iter().enumerate().fold(0u8, |m, (w, wall)| {
                    if (x - wall_points[w]).dot(&wall.normal) < r + skin {
                        m | (1 << w)
                    } else {
                        m
                    }
                })
            })
            .collect();
        self.wall_reference = wall_points;
        self.dirty = false;
    }
}

/// Key of a pair of ids, smaller first.
#[inline]
pub(crate) fn key(a: u64, b: u64) -> (u64, u64) {
    if a <= b { (a, b) } else { (b, a) }
}

/// Per-particle lists, in item order, of `item << 1 | side` for items joining two
/// particles (`[u32::MAX; 2]` items are skipped): the fixed-order gather tables.
fn incidence(n: usize, items: &[[u32; 2]]) -> (Vec<u32>, Vec<u32>) {
    let mut count = vec![0u32; n + 1];
    for it in items {
        if it[0] == u32::MAX {
            continue;
        }
        count[it[0] as usize + 1] += 1;
        count[it[1] as usize + 1] += 1;
    }
    for i in 0..n {
        count[i + 1] += count[i];
    }
    let mut fill = count.clone();
    let mut out = vec![0u32; count[n] as usize];
    for (k, it) in items.iter().enumerate() {
        if it[0] == u32::MAX {
            continue;
        }
        for side in 0..2 {
            let p = it[side] as usize;
            out[fill[p] as usize] = ((k as u32) << 1) | side as u32;
            fill[p] += 1;
        }
    }
    (count, out)
}
