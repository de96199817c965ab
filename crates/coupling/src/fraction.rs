//! Solid fraction of a lattice cell covered by a sphere (docs/model.md §4).
//!
//! Adaptive sub-cell sampling: a cell (or sub-cell) the surface cuts is split into 8
//! octants, down to `depth` levels, and its share is the mean of its leaves' ramps
//! (below). A (sub-)cell whose centre is so far outside or inside that every one of its
//! leaves' ramps is 0, or 1, counts 0 or 1 without being split — the same value, found
//! sooner. At the last level the surface is taken
//! as a plane normal to the radius through the sub-cell, and the covered share is the
//! linear ramp `clamp(½ + (r − d)/h, 0, 1)` of the centre distance `d` — exact for a
//! plane parallel to a cell face, and continuous in the sphere's position, so the
//! fraction changes smoothly as a sphere moves (no cell jumps from 0 to 1).
//!
//! Depth 0 is the plain ramp on whole cells (the cheap approximation of e.g. Strack &
//! Cook 2007, here with the curvature correction); depth 1 (the default of
//! `CouplerParams`) samples the 8 octants of each surface cell; depth 2 puts the error
//! of the covered volume at 1e-3 for a 6-cell sphere and 1e-4 for a 10-cell one, for
//! ~60 distance evaluations per surface cell (tests below; docs/validation.md).

/// `√3 / 2`.
pub(crate) const HALF_DIAGONAL: f64 = 0.866_025_403_784_438_6;

/// Share of the cube of side `h` centred at `c` (relative to the sphere centre) inside
/// the sphere of radius `r`, refined `depth` levels.
pub fn cell_fraction(c: [f64; 3], h: f64, r: f64, depth: u32) -> f64 {
    Sampler::new(r / h, depth).fraction([c[0] / h, c[1] / h, c[2] / h])
}

/// [`cell_fraction`] on unit cells for one sphere, with its constants computed once
/// (the hot path of the coupling: no division per cell, and no root for the cells
/// wholly inside or outside).
#[derive(Clone, Copy, Debug)]
pub struct Sampler {
    depth: u32,
    /// `(r ± √3/2 h)²` and the curvature-corrected ramp radius at each level.
    outer2: [f64; 6],
    inner2: [f64; 6],
    rho: [f64; 6],
}

impl Sampler {
    /// A sampler for a sphere of radius `r` (cell units) refined `depth` ≤ 5 levels.
    pub fn new(r: f64, depth: u32) -> Self {
        let depth = depth.min(5);
        let (mut outer2, mut inner2, mut rho) = ([0.0; 6], [0.0; 6], [0.0; 6]);
        // Radius of the ramp corrected for curvature: the ramp of radius ρ covers
        // (4π/3)(ρ³ + ρ h²/4), which equals the sphere's volume for ρ = r − h²/(12 r).
        let ramp_radius = |h: f64| r - h * h / (12.0 * r);
        // A leaf (side h_D) ramps to 0 beyond ρ_D + h_D/2 and to 1 within ρ_D − h_D/2;
        // the leaves of a level-l cell lie within √3/2 (h_l − h_D) of its centre. So a
        // level-l cell is wholly outside (0) or inside (1) beyond these radii, with a
        // margin for the rounding of the distance.
        let h_leaf = 0.5f64.powi(depth as i32);
        let rho_leaf = ramp_radius(h_leaf);
        let margin = 1e-9 * (1.0 + r);
        let mut h = 1.0;
        for l in 0..=depth as usize {
            rho[l] = ramp_radius(h);
            let spread = HALF_DIAGONAL * (h - h_leaf) + 0.5 * h_leaf + margin;
            let (outer, inner) = (rho_leaf + spread, rho_leaf - spread);
            outer2[l] = outer * outer;
            inner2[l] = if inner > 0.0 { inner * inner } else { -1.0 };
            h *= 0.5;
        }
        Self {
            depth,
            outer2,
            inner2,
            rho,
        }
    }

    /// Squared distance from the centre beyond which a unit cell's centre lies in an
    /// uncovered cell.
    pub fn reach2(&self) -> f64 {
        self.outer2[0]
    }

    /// Squared distance from the centre within which a unit cell's centre lies in a
    /// wholly covered cell (negative if there is none).
    pub fn inside2(&self) -> f64 {
        self.inner2[0]
    }

    /// Covered share of the unit cell centred at `c` (relative to the sphere centre).
    /// Cells wholly inside or outside are decided here, inline; only the cells the
    /// surface cuts go to the (recursive, out-of-line) sampling.
    #[inline(always)]
    pub fn fraction(&self, c: [f64; 3]) -> f64 {
        self.level(c[0], c[1], c[2], 0)
    }

    /// Share of the (sub-)cell at level `l` (side `2^−l`) centred at `(x, y, z)`:
    /// wholly inside or outside decided here, inline; a cut one refined by
    /// [`Sampler::cut`].
    #[inline(always)]
    fn level(&self, x: f64, y: f64, z: f64, l: usize) -> f64 {
        // Summed as x² + (y² + z²), as on a row ([`SampledRow`]).
        let d2 = x * x + (y * y + z * z);
        if d2 >= self.outer2[l] {
            0.0
        } else if d2 <= self.inner2[l] {
            1.0
        } else {
            self.cut(x, y, z, d2, l)
        }
    }

    /// A (sub-)cell the surface cuts, `d2` its centre's squared distance: the ramp at
    /// the last level, else the mean of its 8 octants (out of line, so that the
    /// inside/outside tests stay small where they are inlined). The centre comes in
    /// registers, not as an array in memory: the caller's three stores would not
    /// forward to the wider loads of the octants' arithmetic.
    #[inline(never)]
    fn cut(&self, x: f64, y: f64, z: f64, d2: f64, l: usize) -> f64 {
        // Level l has side h = 2^−l: 1/h is exact, and so is the product by it.
        let inv_h = (1u64 << l) as f64;
        if l == self.depth as usize {
            return (0.5 + (self.rho[l] - d2.sqrt()) * inv_h).clamp(0.0, 1.0);
        }
        let q = 0.25 / inv_h;
        if l + 1 == self.depth as usize {
            return self.leaves(x, y, z, l + 1, q);
        }
        let mut sum = 0.0;
        for sx in [-q, q] {
            for sy in [-q, q] {
                for sz in [-q, q] {
                    sum += self.level(x + sx, y + sy, z + sz, l + 1);
                }
            }
        }
        0.125 * sum
    }

    /// The mean of the 8 leaves (level `l`, centres `(x, y, z) ± q`) of a cell: the
    /// same values as [`Sampler::level`] on each, without its branches — the clamped
    /// ramp is already 0 and 1 where `level` decides outside and inside (at the last
    /// level those bounds are the ramp's own ends) — so that the 8 roots go through in
    /// vectors. The squares are shared between the octants, and dividing by
    /// the power of two `h` is exact as a product.
    #[inline(always)]
    fn leaves(&self, x: f64, y: f64, z: f64, l: usize, q: f64) -> f64 {
        let (rho, inv_h) = (self.rho[l], (1u64 << l) as f64);
        Self::ramps(squares(x, q), cross_sums(y, z, q), rho, inv_h)
    }

    /// The mean of the 8 leaf ramps whose squared distances are `xs[i] + yz[j]`.
    #[inline(always)]
    fn ramps(xs: [f64; 2], yz: [f64; 4], rho: f64, inv_h: f64) -> f64 {
        let mut v = [0.0; 8];
        for (k, out) in v.iter_mut().enumerate() {
            let d2 = xs[k >> 2] + yz[k & 3];
            *out = (0.5 + (rho - d2.sqrt()) * inv_h).clamp(0.0, 1.0);
        }
        0.125 * (((v[0] + v[1]) + (v[2] + v[3])) + ((v[4] + v[5]) + (v[6] + v[7])))
    }

    /// What the cells of one row `(y, z)` (relative to the centre) share, for
    /// [`Sampler::fraction_on`].
    #[inline(always)]
    pub fn row(&self, y: f64, z: f64) -> SampledRow {
        SampledRow {
            y,
            z,
            yz2: y * y + z * z,
            yz: cross_sums(y, z, DEPTH_1_Q),
        }
    }

    /// [`Sampler::fraction`] of the cell at `x` on `row`, bit for bit, with the row's
    /// squares computed once (at the default depth 1 the 8 leaves need only the two
    /// squares in x).
    #[inline(always)]
    pub fn fraction_on(&self, row: &SampledRow, x: f64) -> f64 {
        let d2 = x * x + row.yz2;
        if d2 >= self.outer2[0] {
            0.0
        } else if d2 <= self.inner2[0] {
            1.0
        } else if self.depth == 1 {
            self.cut_on(row, x)
        } else {
            self.cut(x, row.y, row.z, d2, 0)
        }
    }

    /// A cut cell of a row at depth 1 (out of line, as [`Sampler::cut`]).
    #[inline(never)]
    fn cut_on(&self, row: &SampledRow, x: f64) -> f64 {
        Self::ramps(squares(x, DEPTH_1_Q), row.yz, self.rho[1], 2.0)
    }
}

/// The octants' offset from the centre of a whole cell (side 1): the leaves of depth 1.
const DEPTH_1_Q: f64 = 0.25;

/// `(a − q)², (a + q)²`.
#[inline(always)]
fn squares(a: f64, q: f64) -> [f64; 2] {
    [(a - q) * (a - q), (a + q) * (a + q)]
}

/// `(y ∓ q)² + (z ∓ q)²`, the 4 combinations, in the order of the octants.
#[inline(always)]
fn cross_sums(y: f64, z: f64, q: f64) -> [f64; 4] {
    let (ys, zs) = (squares(y, q), squares(z, q));
    [ys[0] + zs[0], ys[0] + zs[1], ys[1] + zs[0], ys[1] + zs[1]]
}

/// The squares one row of cells shares ([`Sampler::row`]).
#[derive(Clone, Copy, Debug)]
pub struct SampledRow {
    y: f64,
    z: f64,
    /// `y² + z²`.
    yz2: f64,
    /// `(y ∓ ¼)² + (z ∓ ¼)²`, the 4 combinations.
    yz: [f64; 4],
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Σ γ over the cells around a sphere of radius `r` centred at `centre`.
    fn covered_volume(r: f64, centre: [f64; 3], depth: u32) -> f64 {
        let n = (r + 2.0).ceil() as i64;
        let mut v = 0.0;
        for i in -n..=n {
            for j in -n..=n {
                for k in -n..=n {
                    let c = [
                        i as f64 - centre[0],
                        j as f64 - centre[1],
                        k as f64 - centre[2],
                    ];
                    v += cell_fraction(c, 1.0, r, depth);
                }
            }
        }
        v
    }

    #[test]
    fn covered_volume_converges_to_the_sphere_volume() {
        let offsets = [[0.0, 0.0, 0.0], [0.5, 0.5, 0.5], [0.13, 0.37, 0.71]];
        for r in [3.0, 5.0, 8.0] {
            let exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
            let mut errors = Vec::new();
            for depth in [0, 1, 2, 4] {
                let worst = offsets
                    .iter()
                    .map(|&o| (covered_volume(r, o, depth) / exact - 1.0).abs())
                    .fold(0.0, f64::max);
                errors.push(worst);
            }
            // The ramp at depth 0 is within 1%; refining shrinks the error further.
            assert!(errors[0] < 1e-2, "r {r}: {errors:?}");
            eprintln!("r {r}: {errors:?}");
            assert!(errors[2] < 2e-3, "r {r}: {errors:?}");
            assert!(errors[3] < errors[0], "r {r}: {errors:?}");
        }
    }

    /// The mean of the ramps of all 8^depth leaves of the unit cell at `c`, one by one.
    fn mean_of_leaf_ramps(c: [f64; 3], r: f64, depth: u32) -> f64 {
        let n = 1usize << depth;
        let h = 1.0 / n as f64;
        let rho = r - h * h / (12.0 * r);
        let mut sum = 0.0;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let at = |m: usize, c: f64| c - 0.5 + (m as f64 + 0.5) * h;
                    let (x, y, z) = (at(i, c[0]), at(j, c[1]), at(k, c[2]));
                    let d = (x * x + y * y + z * z).sqrt();
                    sum += (0.5 + (rho - d) / h).clamp(0.0, 1.0);
                }
            }
        }
        sum / (n * n * n) as f64
    }

    #[test]
    fn the_sampled_fraction_is_the_mean_of_the_leaf_ramps() {
        // The early decisions (wholly inside or outside) must not change the value: the
        // sampler against every leaf evaluated, at random cells around the surface.
        let mut rng = testkit::Lcg::new(5u64);
        let mut rnd = || rng.uniform();
        for depth in 0..=3 {
            for r in [0.7, 3.0, 4.7] {
                let s = Sampler::new(r, depth);
                for _ in 0..3000 {
                    let c = [0, 1, 2].map(|_| (2.0 * r + 3.0) * (rnd() - 0.5));
                    let (got, want) = (s.fraction(c), mean_of_leaf_ramps(c, r, depth));
                    assert!(
                        (got - want).abs() < 1e-14,
                        "depth {depth}, r {r}, cell {c:?}: {got} vs {want}"
                    );
                    // Whatever the sampler leaves out of its reach is uncovered.
                    let d2 = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
                    if d2 >= s.reach2() {
                        assert_eq!(want, 0.0, "depth {depth}, r {r}, cell {c:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_row_path_is_the_cell_path_bit_for_bit() {
        for depth in 0..=3 {
            for r in [0.7, 3.0, 4.7] {
                let s = Sampler::new(r, depth);
                for (y, z) in [(0.13, -0.77), (1.5, 2.25), (-2.9, 0.4), (0.0, 0.0)] {
                    let row = s.row(y, z);
                    for k in -80..=80 {
                        let x = k as f64 * 0.0731;
                        let (a, b) = (s.fraction_on(&row, x), s.fraction([x, y, z]));
                        assert_eq!(
                            a.to_bits(),
                            b.to_bits(),
                            "depth {depth} r {r} ({x}, {y}, {z})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn fraction_is_continuous_as_the_sphere_moves() {
        // Move a sphere of radius 5 by 1/100 cell: no cell's fraction jumps.
        let r = 5.0;
        let cell = [4.6, 1.2, -0.3];
        for depth in [0, 2] {
            let mut prev = cell_fraction(cell, 1.0, r, depth);
            let mut worst = 0.0f64;
            for s in 1..=200 {
                let dx = s as f64 * 0.01;
                let now = cell_fraction([cell[0] - dx, cell[1], cell[2]], 1.0, r, depth);
                worst = worst.max((now - prev).abs());
                prev = now;
            }
            assert!(worst < 0.03, "depth {depth}: step {worst}");
        }
        // Exact on a face-parallel cut: a cell centred 0.25 outside a huge sphere's
        // surface along x is 25% covered.
        let big = 1e6;
        let f = cell_fraction([big + 0.25, 0.0, 0.0], 1.0, big, 0);
        assert!((f - 0.25).abs() < 1e-6, "{f}");
    }
}
