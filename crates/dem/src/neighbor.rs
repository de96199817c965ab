//! Neighbour search: linked cells and a Verlet list with a skin.
//!
//! Candidate pairs are all pairs closer than `r_i + r_j + skin`; the list is rebuilt
//! only when some particle has moved more than half the skin since the last build
//! (then no pair can have come into contact unseen). Cells are `2 r_max + skin` wide,
//! so polydisperse radii are handled. Pairs are sorted (i < j), whatever the threads.

use rayon::prelude::*;

use crate::math::{Real, Vec3};

/// A Verlet list.
#[derive(Clone, Debug, Default)]
pub struct NeighborList {
    /// Skin (m).
    pub skin: Real,
    /// First particle index of each pair.
    pub first: Vec<u32>,
    /// Second particle index (> first).
    pub second: Vec<u32>,
    reference: Vec<Vec3>,
    /// Number of builds so far.
    pub builds: u64,
}

impl NeighborList {
    /// An empty list with the given skin (m).
    pub fn new(skin: Real) -> Self {
        Self {
            skin,
            ..Default::default()
        }
    }

    /// The positions of the last build (the displacements are measured from them).
    pub fn reference(&self) -> &[Vec3] {
        &self.reference
    }

    /// Whether some particle moved more than half the skin since the build.
    pub fn needs_rebuild(&self, position: &[Vec3]) -> bool {
        if self.reference.len() != position.len() {
            return true;
        }
        let limit = 0.25 * self.skin * self.skin;
        position
            .par_iter()
            .zip(&self.reference)
            .with_min_len(crate::integrate::LIGHT_MIN_LEN)
            .any(|(x, r)| (x - r).norm_squared() > limit)
    }

    /// Rebuilds the list.
    pub fn build(&mut self, position: &[Vec3], radius: &[Real]) {
        let n = position.len();
        self.first.clear();
        self.second.clear();
        self.reference = position.to_vec();
        self.builds += 1;
        if n == 0 {
            return;
        }
        let rmax = radius.iter().copied().fold(0.0, Real::max);
        let cell = 2.0 * rmax + self.skin;
        // The box of the finite positions: a non-finite one (an unstable state, which
        // the run's guard reports after the step) lands in a corner cell and pairs with
        // nothing, instead of sizing the grid.
        let mut lo = Vec3::repeat(Real::INFINITY);
        let mut hi = Vec3::repeat(Real::NEG_INFINITY);
        for x in position.iter().filter(|x| x.iter().all(|c| c.is_finite())) {
            lo = lo.inf(x);
            hi = hi.sup(x);
        }
        if lo.x > hi.x {
            (lo, hi) = (Vec3::zeros(), Vec3::zeros());
        }
        let dims: [usize; 3] =
            [0, 1, 2].map(|d| (((hi[d] - lo[d]) / cell).floor() as usize + 1).min(1 << 10));
        let cell_of = |x: &Vec3| -> [usize; 3] {
            [0, 1, 2].map(|d| (((x[d] - lo[d]) / cell) as usize).min(dims[d] - 1))
        };
        let flat = |c: [usize; 3]| c[0] + dims[0] * (c[1] + dims[1] * c[2]);
        let ncell = dims[0] * dims[1] * dims[2];
        // Counting sort of particles into cells (ascending index inside a cell).
        let mut start = vec![0usize; ncell + 1];
        let cells: Vec<usize> = position.iter().map(|x| flat(cell_of(x))).collect();
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut members = vec![0u32; n];
        for (i, &c) in cells.iter().enumerate() {
            members[fill[c]] = i as u32;
            fill[c] += 1;
        }
        let skin = self.skin;
        let chunks: Vec<(Vec<u32>, Vec<u32>)> = (0..n)
            .collect::<Vec<_>>()
            .par_chunks(1024)
            .map(|chunk| {
                let (mut a, mut b) = (Vec::new(), Vec::new());
                let mut found = Vec::new();
                for &i in chunk {
                    let c = cell_of(&position[i]);
                    found.clear();
                    for dz in -1i64..=1 {
                        for dy in -1i64..=1 {
                            for dx in -1i64..=1 {
                                let q = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                                if (0..3).any(|d| q[d] < 0 || q[d] >= dims[d] as i64) {
                                    continue;
                                }
                                let f = flat([q[0] as usize, q[1] as usize, q[2] as usize]);
                                for &j in &members[start[f]..start[f + 1]] {
                                    let j = j as usize;
                                    if j <= i {
                                        continue;
                                    }
                                    let cut = radius[i] + radius[j] + skin;
                                    if (position[j] - position[i]).norm_squared() < cut * cut {
                                        found.push(j as u32);
                                    }
                                }
                            }
                        }
                    }
                    found.sort_unstable();
                    for &j in &found {
                        a.push(i as u32);
                        b.push(j);
                    }
                }
                (a, b)
            })
            .collect();
        for (a, b) in chunks {
            self.first.extend_from_slice(&a);
            self.second.extend_from_slice(&b);
        }
    }
}
