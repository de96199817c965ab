//! The two-component sweep: both components' populations in place by the AA pattern
//! (as the single-phase engine, `crate::streaming`), structure of arrays, bulk nodes
//! in vector bundles, and the densities of the next step summed behind the sweep.
//!
//! **Layout.** Both components' populations are one [`PopulationField`] of `2 n`
//! values per direction, the components interleaved (`f[a * stride + 2 node + σ]`), and
//! the densities likewise: a sweep reads each direction as one sequential stream, not
//! one per component (the number of streams, not the bytes, limited the sweep with
//! separate arrays; docs/performance.md). A bundle of `N` nodes loads each direction's
//! `2N` values as two vectors (the *memory form*) and unpacks them into one vector per
//! component (the *component form*, [`unpack`]) where the moments and equilibria are
//! formed; the relaxation runs in memory form. After an even number of sweeps each node
//! holds its own `f_a` in slot `a` (natural); after an odd number `f_a` of node x sits
//! in slot `ā` of node `x − e_a` (swapped). A sweep over the natural layout reads a
//! node's own slots and writes `f*_a` into its slot `ā`; over the swapped layout it
//! reads from slot `ā` of `x − e_a` and writes `f*_a` into slot `a` of `x + e_a`. Each
//! node reads and writes the same 19 slots per component, and no two nodes share one, so
//! the nodes of a sweep may run in any order or concurrently.
//!
//! **Walls.** Halfway bounce-back: on the natural sweep `f*_a` of a link into a solid
//! node goes into that solid node's slot `a` (where the swapped sweep reads `f_ā`), on
//! the swapped sweep into the node's own slot `ā`.
//!
//! **Densities.** The force at x needs the densities of its 18 neighbours, so they
//! cannot be summed in the node's own collision. They are summed for the next step
//! *behind* the sweep instead: once rows `y − 1 ..= y + 1` of planes `z − 1 ..= z + 1`
//! have collided, every population of node (·, y, z) for the next step is in place.
//! Each thread sweeps a slab of planes in tiles of rows ([`TILE_NODES`]): a tile's rows
//! through every plane of the slab, summing the densities of the rows it completed in
//! the plane behind, while they are still in cache (summed a whole plane behind, they
//! had left it: a plane of both components is 5 MB at 128², two threads sweep two).
//! Row 0 waits for the last tile; the densities of a slab's first and last planes,
//! which need the neighbouring slabs, are summed after all slabs have swept. Each
//! node's density is the same sum in the same order whenever it is formed. The
//! densities are double-buffered: the sweep reads the current ones while the next ones
//! are written.
//!
//! **Collision.** The forcing and relaxation are fixed per sweep and compiled into it
//! (no branch in the bulk). Every node's arithmetic is the same whichever thread or
//! bundle runs it (bundles are fixed by the geometry, no fused multiply-add is used,
//! and the sums over both components are formed once per node), so the result does not
//! depend on the thread count.

use std::ops::{Add, Mul, Range, Sub};

use crate::Real;
use crate::lanes::Lanes;
use crate::lattice::{C, OPP, Q, W};
use crate::streaming::{Isa, RunCutter, neighbour, wrap};

use super::{Forcing, Relaxation, TwoComponentParams};

/// A fluid node that is not in a bulk run: next to a solid node or on the periodic
/// seam of x.
#[derive(Clone, Debug)]
pub(super) struct Special {
    pub idx: u32,
    /// Bit `a` set when `x + e_a` is solid.
    pub solid_links: u32,
    /// `Σ_a w_a s(x + e_a) e_a`: the adhesion's sum (Eq. 20), fixed by the geometry.
    pub wall: [Real; 3],
}

/// Which nodes of each row run in vector bundles, and which one by one.
#[derive(Clone, Debug)]
pub(super) struct Plan {
    pub dims: [usize; 3],
    pub stride: usize,
    row_runs: Vec<u32>,
    runs: Vec<(u32, u32)>,
    row_specials: Vec<u32>,
    specials: Vec<Special>,
}

impl Plan {
    pub(super) fn new(dims: [usize; 3], solid: &[bool], stride: usize) -> Self {
        let [nx, ny, nz] = dims;
        let mut plan = Plan {
            dims,
            stride,
            row_runs: vec![0],
            runs: Vec::new(),
            row_specials: vec![0],
            specials: Vec::new(),
        };
        for z in 0..nz {
            for y in 0..ny {
                let mut cut = RunCutter::default();
                for x in 0..nx {
                    let idx = x + nx * (y + ny * z);
                    let mut bulk = false;
                    if !solid[idx] {
                        let mut solid_links = 0u32;
                        let mut wall = [0.0; 3];
                        for a in 1..Q {
                            let j = neighbour(dims, x, y, z, a);
                            if solid[j] {
                                solid_links |= 1 << a;
                                for d in 0..3 {
                                    wall[d] += W[a] * C[a][d] as Real;
                                }
                            }
                        }
                        if solid_links == 0 && x >= 1 && x + 1 < nx {
                            bulk = true;
                        } else {
                            plan.specials.push(Special {
                                idx: idx as u32,
                                solid_links,
                                wall,
                            });
                        }
                    }
                    cut.node(x, bulk, &mut plan.runs);
                }
                cut.end(nx, &mut plan.runs);
                plan.row_runs.push(plan.runs.len() as u32);
                plan.row_specials.push(plan.specials.len() as u32);
            }
        }
        plan
    }

    fn runs_of(&self, row: usize) -> &[(u32, u32)] {
        &self.runs[self.row_runs[row] as usize..self.row_runs[row + 1] as usize]
    }

    fn specials_of(&self, row: usize) -> &[Special] {
        &self.specials[self.row_specials[row] as usize..self.row_specials[row + 1] as usize]
    }
}

/// The constants of the collision.
#[derive(Clone, Copy)]
pub(super) struct Consts {
    tau: [Real; 2],
    omega: [Real; 2],
    /// `1 − ω_σ`.
    keep: [Real; 2],
    g: Real,
    g_solid: [Real; 2],
    acceleration: [[Real; 3]; 2],
    explicit: bool,
    /// [`Relaxation::Mixture`] (when τ₀ ≠ τ₁): `(d, 1/(1 − 2d))`.
    mixture: Option<(Real, Real)>,
}

impl Consts {
    pub(super) fn new(p: &TwoComponentParams) -> Self {
        Self {
            tau: p.tau,
            omega: p.tau.map(|t| 1.0 / t),
            keep: p.tau.map(|t| 1.0 - 1.0 / t),
            g: p.g,
            g_solid: p.g_solid,
            acceleration: p.acceleration,
            explicit: p.forcing == Forcing::Explicit,
            mixture: match p.relaxation {
                Relaxation::Mixture { dissolved } if p.tau[0] != p.tau[1] => {
                    Some((dissolved, 1.0 / (1.0 - 2.0 * dissolved)))
                }
                _ => None,
            },
        }
    }
}

/// Pointers into the lattice shared by the threads of one sweep.
#[derive(Clone, Copy)]
pub(super) struct Shared {
    /// Both components' populations, interleaved.
    pub f: *mut Real,
    /// The current densities, interleaved (read by the collisions).
    pub rho: *const Real,
    /// The next step's densities, interleaved (written behind the sweep).
    pub next: *mut Real,
}
// SAFETY: the sweeps touch disjoint locations from different nodes (module
// documentation), and the current densities are only read while the sweep runs.
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

/// One sweep: the lattice, its plan, the constants and the layout it starts from.
pub(super) struct Sweep<'a> {
    pub plan: &'a Plan,
    pub k: Consts,
    pub p: Shared,
    /// `true` when the layout swept is the swapped one.
    pub swapped: bool,
}

/// Per-lane `num / den` where `den > 0`, else 0: the quotient is formed in every lane
/// and masked, so that it stays one vector division (a select let the compiler move the
/// division into a branch per lane).
#[inline(always)]
fn ratio<const N: usize>(num: Lanes<N>, den: Lanes<N>) -> Lanes<N> {
    let mut r = [0.0; N];
    for l in 0..N {
        let q = num.0[l] / den.0[l];
        let mask = if den.0[l] > 0.0 { u64::MAX } else { 0 };
        r[l] = Real::from_bits(q.to_bits() & mask);
    }
    Lanes(r)
}

/// The index of `f_a` of component `s` at `node` in the interleaved field.
#[inline(always)]
pub(super) fn slot(stride: usize, a: usize, node: usize, s: usize) -> usize {
    a * stride + 2 * node + s
}

/// `N` nodes' values of both components: in memory form, the `2N` values as stored
/// (`[a₀ b₀ a₁ b₁ …]`) split in two halves of `N` lanes; in component form, one vector
/// per component.
type Pair<const N: usize> = [Lanes<N>; 2];

/// The memory form of `N` nodes' values into the component form, and back (the same
/// map): lanes `2i` and `2i + 1` of `lo` are lane `2i` of `x` and of `y`, those of `hi`
/// lane `2i + 1` of `x` and of `y` (`unpacklo`/`unpackhi` of each 128-bit lane). The
/// component form's nodes come in the order `0, N/2, 1, N/2 + 1, …`, the same for every
/// vector of a bundle, so the per-node arithmetic between them is unaffected.
///
/// `N = 4` is instantiated only by the AVX2 sweep (`slab_avx2`, `densities_avx2`), and
/// takes the two instructions themselves: written lane by lane, the compiler's
/// vectoriser split the kernel around them into scalar code.
#[inline(always)]
fn unpack<const N: usize>([x, y]: Pair<N>) -> Pair<N> {
    if N == 1 {
        return [x, y];
    }
    #[cfg(target_arch = "x86_64")]
    if N == 4 {
        use std::arch::x86_64::{__m256d, _mm256_unpackhi_pd, _mm256_unpacklo_pd};
        // SAFETY: `Lanes<4>` and `__m256d` are four `f64`s alike; N = 4 runs only in
        // code compiled for AVX2 on a processor that has it (`slab_for`).
        unsafe {
            let (x, y): (__m256d, __m256d) =
                (std::mem::transmute_copy(&x), std::mem::transmute_copy(&y));
            return [
                std::mem::transmute_copy(&_mm256_unpacklo_pd(x, y)),
                std::mem::transmute_copy(&_mm256_unpackhi_pd(x, y)),
            ];
        }
    }
    let (mut lo, mut hi) = ([0.0; N], [0.0; N]);
    for l in (0..N).step_by(2) {
        (lo[l], lo[l + 1]) = (x.0[l], y.0[l]);
        (hi[l], hi[l + 1]) = (x.0[l + 1], y.0[l + 1]);
    }
    [Lanes(lo), Lanes(hi)]
}

/// `(1 − ω) f + e` of a bundle's populations `f` (memory form, as `keep` = `1 − ω` and
/// `e`).
#[inline(always)]
fn relax<const N: usize>(f: Pair<N>, keep: Pair<N>, e: Pair<N>) -> Pair<N> {
    [f[0] * keep[0] + e[0], f[1] * keep[1] + e[1]]
}

/// Where a collision reads and writes the populations of a bundle, in memory form
/// ([`Pair`]): `get(a)` is `f_a`, `set(a, v)` stores `f*_a`. The collision reads both
/// members of an opposite pair before it writes either.
trait Pops2<const N: usize> {
    fn get(&self, a: usize) -> Pair<N>;
    fn set(&mut self, a: usize, v: Pair<N>);
}

/// The weight of pair k (`lattice::PAIRS` order: three axes, then six diagonals).
#[inline(always)]
fn pair_weight(k: usize) -> Real {
    if k < 3 { 1.0 / 18.0 } else { 1.0 / 36.0 }
}

/// `c · v` for the positive member of each pair, in the order of `lattice::C`:
/// (1,0,0) (0,1,0) (0,0,1) (1,1,0) (1,−1,0) (1,0,1) (1,0,−1) (0,1,1) (0,1,−1).
#[inline(always)]
fn pair_dots<const N: usize>(v: [Lanes<N>; 3]) -> [Lanes<N>; 9] {
    let [x, y, z] = v;
    [x, y, z, x + y, x - y, x + z, x - z, y + z, y - z]
}

/// The arithmetic of [`pair_sum`]'s sums, written once for [`Lanes`] and for the AVX2
/// registers ([`Avx`]) that the sums of bundles of 4 run in.
trait Vector: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Real, Output = Self> {}

impl<const N: usize> Vector for Lanes<N> {}

/// One AVX2 register of four `f64`. LLVM's vectoriser split the sums over `Lanes<4>`
/// into 128-bit and scalar pieces, around the unpacking that follows them (half the
/// sweep's time sat there, 2026-12-23); written on the registers they stay whole.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Avx(std::arch::x86_64::__m256d);

#[cfg(target_arch = "x86_64")]
impl Vector for Avx {}

/// `Avx` arithmetic; only ever inlined into code compiled for AVX2 ([`unpack`]).
#[cfg(target_arch = "x86_64")]
macro_rules! avx_binop {
    ($tr:ident, $f:ident, $intrinsic:ident) => {
        impl $tr for Avx {
            type Output = Self;
            #[inline(always)]
            fn $f(self, rhs: Self) -> Self {
                // SAFETY: `Avx` values exist only in the AVX2 sweep ([`pair_sum`]).
                Self(unsafe { std::arch::x86_64::$intrinsic(self.0, rhs.0) })
            }
        }
    };
}
#[cfg(target_arch = "x86_64")]
avx_binop!(Add, add, _mm256_add_pd);
#[cfg(target_arch = "x86_64")]
avx_binop!(Sub, sub, _mm256_sub_pd);

#[cfg(target_arch = "x86_64")]
impl Mul<Real> for Avx {
    type Output = Self;
    #[inline(always)]
    fn mul(self, rhs: Real) -> Self {
        use std::arch::x86_64::{_mm256_mul_pd, _mm256_set1_pd};
        // SAFETY: as for the other operations.
        Self(unsafe { _mm256_mul_pd(self.0, _mm256_set1_pd(rhs)) })
    }
}

/// One of the two vector sums over the nine pairs' differences.
trait PairSum {
    fn sum<V: Vector>(d: [V; 9]) -> [V; 3];
}

/// `Σ_a w_a v(x + e_a) e_a` from the differences `D_k = v(x + e_k⁺) − v(x + e_k⁻)` of
/// the nine pairs.
struct Gradient;

impl PairSum for Gradient {
    #[inline(always)]
    fn sum<V: Vector>(d: [V; 9]) -> [V; 3] {
        let (axis, diag) = (1.0 / 18.0, 1.0 / 36.0);
        [
            d[0] * axis + ((d[3] + d[4]) + (d[5] + d[6])) * diag,
            d[1] * axis + ((d[3] - d[4]) + (d[7] + d[8])) * diag,
            d[2] * axis + ((d[5] - d[6]) + (d[7] - d[8])) * diag,
        ]
    }
}

/// `Σ_a f_a c_a` from the pair differences `d_k = f_k⁺ − f_k⁻`.
struct Momentum;

impl PairSum for Momentum {
    #[inline(always)]
    fn sum<V: Vector>(d: [V; 9]) -> [V; 3] {
        [
            (d[0] + d[3]) + (d[4] + d[5]) + d[6],
            (d[1] + d[3]) - d[4] + (d[7] + d[8]),
            (d[2] + d[5]) - d[6] + (d[7] - d[8]),
        ]
    }
}

/// A vector sum `S` (`Σ w_a v(x + e_a) e_a` or `Σ f_a c_a`) of both components, in
/// component form, from the values of each pair's members `[v(e_k⁺), v(e_k⁻)]` in
/// memory form. Bundles of 4 form it in AVX2 registers, the same operations in the same
/// order.
#[inline(always)]
fn pair_sum<const N: usize, S: PairSum>(pm: [[Pair<N>; 2]; 9]) -> [[Lanes<N>; 3]; 2] {
    #[cfg(target_arch = "x86_64")]
    if N == 4 {
        use std::arch::x86_64::_mm256_setzero_pd;
        // SAFETY: `Lanes<4>` and `__m256d` are four `f64`s alike; N = 4 runs only in
        // code compiled for AVX2 on a processor that has it ([`unpack`]).
        unsafe {
            let mut half = [[Avx(_mm256_setzero_pd()); 9]; 2];
            for q in 0..9 {
                for h in 0..2 {
                    let plus = Avx(std::mem::transmute_copy(&pm[q][0][h]));
                    let minus = Avx(std::mem::transmute_copy(&pm[q][1][h]));
                    half[h][q] = plus - minus;
                }
            }
            let halves = [S::sum(half[0]), S::sum(half[1])];
            let mut out = [[Lanes::<N>::splat(0.0); 3]; 2];
            for k in 0..3 {
                let (x, y) = (halves[0][k].0, halves[1][k].0);
                [out[0][k], out[1][k]] =
                    unpack([std::mem::transmute_copy(&x), std::mem::transmute_copy(&y)]);
            }
            return out;
        }
    }
    let mut half = [[Lanes::<N>::splat(0.0); 9]; 2];
    for q in 0..9 {
        for h in 0..2 {
            half[h][q] = pm[q][0][h] - pm[q][1][h];
        }
    }
    let halves = [S::sum(half[0]), S::sum(half[1])];
    let mut out = [[Lanes::<N>::splat(0.0); 3]; 2];
    for k in 0..3 {
        [out[0][k], out[1][k]] = unpack([halves[0][k], halves[1][k]]);
    }
    out
}

/// Collides one bundle of `N` nodes: `f` their populations, `rho` their densities
/// (memory form), `grad` = `Σ_a w_a ρ_σ(x + e_a) e_a` of both components (component
/// form, [`pair_sum`]), `wall` the adhesion's sum of each node, the same in both
/// components (memory form; read only when `WALL`). `EXPLICIT` and `MIXTURE` are the
/// forcing and relaxation of `k` ([`Consts::explicit`], [`Consts::mixture`]), fixed per
/// sweep.
///
/// The force per unit density on component σ is `a_σ = g_σ − G grad_σ̄ − G_s^σ wall`
/// (Eqs. 19–20 and the external acceleration; `F_σ = ρ_σ a_σ`), so the velocity shift
/// `τ_σ F_σ / ρ_σ` of Eq. 15 is `τ_σ a_σ`. Pair by pair, with `ρ̃ = ω ρ`,
/// `f*_a = (1 − ω) f_a + w ρ̃ (1 − 1.5 u² + 4.5 (c·u)²) + 3 w ρ̃ (c·u)` and `f*_ā` the
/// same with the last term's sign flipped; the explicit forcing adds `(1 − ω/2)` times
/// Guo's source, split the same way. The moments and the equilibria are formed in
/// component form, the relaxation of the populations in memory form.
#[inline(always)]
fn collide<const N: usize, const EXPLICIT: bool, const MIXTURE: bool, const WALL: bool>(
    f: &mut impl Pops2<N>,
    rho: Pair<N>,
    grad: [[Lanes<N>; 3]; 2],
    wall: [Pair<N>; 3],
    k: &Consts,
) {
    type L<const K: usize> = Lanes<K>;
    let zero = L::<N>::splat(0.0);
    let rho = unpack(rho);
    let mut accel = [[zero; 3]; 2];
    for d in 0..3 {
        // Both components' halves of the wall's sum are the same.
        let wall = if WALL { unpack(wall[d])[0] } else { zero };
        for s in 0..2 {
            accel[s][d] = L::<N>::splat(k.acceleration[s][d]) - grad[1 - s][d] * k.g;
            if WALL {
                accel[s][d] = accel[s][d] - wall * k.g_solid[s];
            }
        }
    }
    let j = {
        let mut pm = [[[zero; 2]; 2]; 9];
        for (q, v) in pm.iter_mut().enumerate() {
            *v = [f.get(2 * q + 1), f.get(2 * q + 2)];
        }
        pair_sum::<N, Momentum>(pm)
    };
    // Each component's relaxation rate and time: its own (Eqs. 13–14), or the node's
    // mixture's, τ₀ + x̂ (τ₁ − τ₀), for both (`Relaxation::Mixture`; docs/model.md §3).
    let (omega, tau, keep) = if MIXTURE {
        let (dissolved, inv_span) = k.mixture.unwrap_or((0.0, 1.0));
        let x1 = ratio(rho[1], rho[0] + rho[1]);
        let mut x = [0.0; N];
        for l in 0..N {
            x[l] = ((x1.0[l] - dissolved) * inv_span).clamp(0.0, 1.0);
        }
        let t = L::<N>::splat(k.tau[0]) + Lanes(x) * (k.tau[1] - k.tau[0]);
        let omega = t.recip();
        let keep = L::<N>::splat(1.0) - omega;
        ([omega; 2], [t; 2], [keep; 2])
    } else {
        let both = |c: [Real; 2]| [L::<N>::splat(c[0]), L::<N>::splat(c[1])];
        (both(k.omega), both(k.tau), both(k.keep))
    };
    let keep = unpack(keep);
    let rw = [rho[0] * omega[0], rho[1] * omega[1]];
    // The equilibrium velocity of each component.
    let mut u = [[zero; 3]; 2];
    let mut force = [[zero; 3]; 2];
    if EXPLICIT {
        let inv_total = ratio(L::<N>::splat(1.0), rho[0] + rho[1]);
        for s in 0..2 {
            for d in 0..3 {
                force[s][d] = rho[s] * accel[s][d];
            }
        }
        for d in 0..3 {
            let v = ((j[0][d] + j[1][d]) + (force[0][d] + force[1][d]) * 0.5) * inv_total;
            u[0][d] = v;
            u[1][d] = v;
        }
    } else {
        // Velocity shift (Eqs. 15–16); 0 where the divisor is not positive.
        let inv_weight = ratio(L::<N>::splat(1.0), rw[0] + rw[1]);
        for d in 0..3 {
            let common = (j[0][d] * omega[0] + j[1][d] * omega[1]) * inv_weight;
            for s in 0..2 {
                u[s][d] = common + accel[s][d] * tau[s];
            }
        }
    }
    let (mut base, mut cu) = ([zero; 2], [[zero; 9]; 2]);
    for s in 0..2 {
        let u = u[s];
        base[s] = L::<N>::splat(1.0) - (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) * 1.5;
        cu[s] = pair_dots(u);
    }
    // Guo's source (explicit forcing): rest −3 w (u·F); per pair
    // S⁺ = w (9 (c·u)(c·F) − 3 u·F), S⁻ = 3 w (c·F); scaled by 1 − ω/2.
    let mut scale = [zero; 2];
    let mut cf = [[zero; 9]; 2];
    let mut uf = [zero; 2];
    if EXPLICIT {
        for s in 0..2 {
            let (u, fs) = (u[s], force[s]);
            uf[s] = u[0] * fs[0] + u[1] * fs[1] + u[2] * fs[2];
            scale[s] = L::<N>::splat(1.0) - omega[s] * 0.5;
            cf[s] = pair_dots(fs);
        }
    }
    // The rest population.
    let mut r = [zero; 2];
    for s in 0..2 {
        r[s] = rw[s] * base[s] * (1.0 / 3.0);
        if EXPLICIT {
            r[s] = r[s] - uf[s] * scale[s]; // w₀ · 3 = 1
        }
    }
    f.set(0, relax(f.get(0), keep, unpack(r)));
    // `w ρ̃` and `3 w ρ̃` of the axes (w = 1/18) and of the diagonals (w = 1/36).
    let (mut even, mut odd) = ([[zero; 2]; 2], [[zero; 2]; 2]);
    for s in 0..2 {
        even[s] = [rw[s] * (1.0 / 18.0), rw[s] * (1.0 / 36.0)];
        odd[s] = [rw[s] * (1.0 / 6.0), rw[s] * (1.0 / 12.0)];
    }
    // Pair q, written out for each pair (a loop was left rolled, its weight class and
    // constants read at run time) so that the pairs compile to straight-line code.
    macro_rules! pair {
        ($q:literal) => {{
            let q: usize = $q;
            let class = usize::from(q >= 3);
            let mut plus = [zero; 2];
            let mut minus = [zero; 2];
            for s in 0..2 {
                let c = cu[s][q];
                let mut e = (base[s] + c * c * 4.5) * even[s][class];
                let mut o = c * odd[s][class];
                if EXPLICIT {
                    let w = pair_weight(q);
                    e = e + (c * cf[s][q] * 9.0 - uf[s] * 3.0) * (scale[s] * w);
                    o = o + cf[s][q] * (scale[s] * (3.0 * w));
                }
                plus[s] = e + o;
                minus[s] = e - o;
            }
            let (fp, fm) = (f.get(2 * q + 1), f.get(2 * q + 2));
            f.set(2 * q + 1, relax(fp, keep, unpack(plus)));
            f.set(2 * q + 2, relax(fm, keep, unpack(minus)));
        }};
    }
    pair!(0);
    pair!(1);
    pair!(2);
    pair!(3);
    pair!(4);
    pair!(5);
    pair!(6);
    pair!(7);
    pair!(8);
}

/// The offsets of a row (in values, to be added to `2x`): the load of `f_a` and the
/// store of `f*_a` in layout `swapped`, and the densities of `x + e_a`.
#[inline(always)]
fn row_offsets(
    dims: [usize; 3],
    stride: usize,
    y: usize,
    z: usize,
    swapped: bool,
) -> ([isize; Q], [isize; Q], [isize; Q]) {
    let [nx, ny, nz] = dims;
    // The first value of a row.
    let row_at = |y: usize, z: usize| (2 * nx * (y + ny * z)) as isize;
    let own = row_at(y, z);
    let (mut load, mut store, mut dens) = ([0isize; Q], [0isize; Q], [0isize; Q]);
    for a in 0..Q {
        let to = row_at(wrap(y, C[a][1], ny), wrap(z, C[a][2], nz));
        let from = row_at(wrap(y, -C[a][1], ny), wrap(z, -C[a][2], nz));
        let cx = 2 * C[a][0] as isize;
        dens[a] = to + cx;
        if swapped {
            load[a] = (OPP[a] * stride) as isize + from - cx;
            store[a] = (a * stride) as isize + to + cx;
        } else {
            load[a] = (a * stride) as isize + own;
            store[a] = (OPP[a] * stride) as isize + own;
        }
    }
    (load, store, dens)
}

/// `N` consecutive bulk nodes of a row, read and written in the lattice itself.
struct RowBundle<'a> {
    f: *mut Real,
    load: &'a [isize; Q],
    store: &'a [isize; Q],
    /// `2x` of the bundle's first node.
    x2: isize,
}

/// Loads `N` nodes' values of both components at `p` (memory form).
///
/// # Safety
/// `p .. p + 2N` must be readable.
#[inline(always)]
unsafe fn load_pair<const N: usize>(p: *const Real) -> Pair<N> {
    // SAFETY: forwarded.
    unsafe { [Lanes::load(p), Lanes::load(p.add(N))] }
}

impl<const N: usize> Pops2<N> for RowBundle<'_> {
    #[inline(always)]
    fn get(&self, a: usize) -> Pair<N> {
        // SAFETY: `bulk`'s caller checked the nodes; each offset stays in its array.
        unsafe { load_pair(self.f.offset(self.load[a] + self.x2)) }
    }
    #[inline(always)]
    fn set(&mut self, a: usize, v: Pair<N>) {
        // SAFETY: as for `get`; a pair's stores go to its own load locations.
        unsafe {
            let p = self.f.offset(self.store[a] + self.x2);
            v[0].store(p);
            v[1].store(p.add(N));
        }
    }
}

/// Up to `N` nodes' populations, gathered (memory form).
struct Gathered<const N: usize>([Pair<N>; Q]);

impl<const N: usize> Pops2<N> for Gathered<N> {
    #[inline(always)]
    fn get(&self, a: usize) -> Pair<N> {
        self.0[a]
    }
    #[inline(always)]
    fn set(&mut self, a: usize, v: Pair<N>) {
        self.0[a] = v;
    }
}

/// Collides and streams the bulk nodes `x .. x + N` of a row, with the forcing and
/// relaxation `E`, `X` ([`collide`]).
///
/// # Safety
/// The nodes must be bulk nodes of the row the offsets belong to.
#[inline(always)]
unsafe fn bulk<const N: usize, const E: bool, const X: bool>(
    p: &Shared,
    k: &Consts,
    (load, store, dens): (&[isize; Q], &[isize; Q], &[isize; Q]),
    own: usize,
    x: usize,
) {
    let x2 = 2 * x as isize;
    // SAFETY: bulk nodes satisfy 1 ≤ x, x + 1 < nx, so every offset stays inside its own
    // array; the locations are this bundle's alone (module documentation).
    unsafe {
        let rho = load_pair::<N>(p.rho.add(2 * (own + x)));
        let mut pm = [[[Lanes::<N>::splat(0.0); 2]; 2]; 9];
        for (q, v) in pm.iter_mut().enumerate() {
            *v = [
                load_pair::<N>(p.rho.offset(dens[2 * q + 1] + x2)),
                load_pair::<N>(p.rho.offset(dens[2 * q + 2] + x2)),
            ];
        }
        let grad = pair_sum::<N, Gradient>(pm);
        let mut io = RowBundle {
            f: p.f,
            load,
            store,
            x2,
        };
        let none = [[Lanes::<N>::splat(0.0); 2]; 3];
        collide::<N, E, X, false>(&mut io, rho, grad, none, k);
    }
}

/// Where component 0 of node (x, y, z)'s neighbour along `e_a` sits in an interleaved
/// array (`2 node`), for every `a` (`a = 0`: the node itself).
#[inline(always)]
fn neighbours_at(dims: [usize; 3], x: usize, y: usize, z: usize) -> [usize; Q] {
    let mut at = [0; Q];
    for (a, v) in at.iter_mut().enumerate() {
        *v = 2 * neighbour(dims, x, y, z, a);
    }
    at
}

/// Where a node with neighbours `nbr` ([`neighbours_at`]) reads its `f_a` (component
/// 0; component 1 is the next value) in a field of `stride` values a direction, in layout
/// `swapped` (module documentation).
#[inline(always)]
fn source(stride: usize, nbr: &[usize; Q], a: usize, swapped: bool) -> usize {
    if swapped {
        OPP[a] * stride + nbr[OPP[a]]
    } else {
        a * stride + nbr[0]
    }
}

/// Special nodes (next to a wall or on the x seam) waiting to be collided together as
/// one bundle of `N` nodes (forcing and relaxation `E`, `X`): each with where its
/// neighbours' values sit ([`neighbours_at`]).
struct Specials<'a, const N: usize, const E: bool, const X: bool> {
    nodes: [Option<(&'a Special, [usize; Q])>; N],
    len: usize,
}

impl<'a, const N: usize, const E: bool, const X: bool> Specials<'a, N, E, X> {
    fn new() -> Self {
        Self {
            nodes: [None; N],
            len: 0,
        }
    }

    /// Adds special node `sp` of the row (y, z) starting at node `row0`, and collides
    /// the bundle once it is full.
    ///
    /// # Safety
    /// `sp` must be a special node of the sweep's plan, in that row.
    #[inline(always)]
    unsafe fn push(&mut self, s: &Sweep<'_>, sp: &'a Special, (y, z, row0): (usize, usize, usize)) {
        let x = sp.idx as usize - row0;
        self.nodes[self.len] = Some((sp, neighbours_at(s.plan.dims, x, y, z)));
        self.len += 1;
        if self.len == N {
            // SAFETY: forwarded.
            unsafe { self.flush(s) };
        }
    }

    /// Gathers, collides and scatters the waiting nodes (unused lanes repeat the first
    /// node's values and are not stored). Node l's component c is value `2l + c` of
    /// the memory form, as in the lattice.
    ///
    /// # Safety
    /// As for [`Specials::push`].
    #[inline(always)]
    unsafe fn flush(&mut self, s: &Sweep<'_>) {
        if self.len == 0 {
            return;
        }
        let n = s.plan.stride;
        let p = &s.p;
        let first = self.nodes[0].unwrap();
        // The half and lane of node l's component c in the memory form.
        let place = |l: usize, c: usize| ((2 * l + c) / N, (2 * l + c) % N);
        // SAFETY: every index lies inside the lattice; the slots are these nodes' alone.
        unsafe {
            let zero = [Lanes::<N>::splat(0.0); 2];
            let mut f = Gathered([zero; Q]);
            let mut rho = zero;
            let mut pm = [[zero; 2]; 9];
            let mut wall = [zero; 3];
            for l in 0..N {
                let (sp, nbr) = self.nodes[l].unwrap_or(first);
                for c in 0..2 {
                    let (h, i) = place(l, c);
                    for a in 0..Q {
                        f.0[a][h].0[i] = *p.f.add(source(n, &nbr, a, s.swapped) + c);
                    }
                    let dens = |at: usize| *p.rho.add(at + c);
                    rho[h].0[i] = dens(nbr[0]);
                    for q in 0..9 {
                        pm[q][0][h].0[i] = dens(nbr[2 * q + 1]);
                        pm[q][1][h].0[i] = dens(nbr[2 * q + 2]);
                    }
                    for k in 0..3 {
                        wall[k][h].0[i] = sp.wall[k];
                    }
                }
            }
            let grad = pair_sum::<N, Gradient>(pm);
            collide::<N, E, X, true>(&mut f, rho, grad, wall, &s.k);
            for l in 0..self.len {
                let (sp, nbr) = self.nodes[l].unwrap();
                for a in 0..Q {
                    let wall = sp.solid_links & (1 << a) != 0;
                    let at = match (s.swapped, wall) {
                        (false, false) | (true, true) => OPP[a] * n + nbr[0],
                        (false, true) | (true, false) => a * n + nbr[a],
                    };
                    for c in 0..2 {
                        let (h, i) = place(l, c);
                        *p.f.add(at + c) = f.0[a][h].0[i];
                    }
                }
            }
        }
        self.nodes = [None; N];
        self.len = 0;
    }
}

/// Sums the densities of rows `rows` of plane z from layout `swapped` into `out`
/// (interleaved as the populations).
///
/// # Safety
/// No sweep may write the plane's populations meanwhile; `out` has room for the lattice.
#[inline(always)]
unsafe fn densities_plane<const N: usize>(
    plan: &Plan,
    f: *const Real,
    out: *mut Real,
    z: usize,
    rows: Range<usize>,
    swapped: bool,
) {
    let [nx, ny, _] = plan.dims;
    let n = plan.stride;
    /// Sums the `L` values from `2x` on (`L / 2` nodes) and stores them at `out`.
    #[inline(always)]
    unsafe fn sum<const L: usize>(f: *const Real, load: &[isize; Q], out: *mut Real, x2: isize) {
        // SAFETY: forwarded from the caller.
        unsafe {
            let mut r = Lanes::<L>::load(f.offset(load[0] + x2));
            for a in 1..Q {
                r = r + Lanes::<L>::load(f.offset(load[a] + x2));
            }
            r.store(out);
        }
    }
    for y in rows {
        let row = y + ny * z;
        let row0 = row * nx;
        let (load, _, _) = row_offsets(plan.dims, n, y, z, swapped);
        // SAFETY: as for the sweep: the offsets of bulk nodes stay inside their arrays.
        unsafe {
            for &(xs, xe) in plan.runs_of(row) {
                let (xs, xe) = (xs as usize, xe as usize);
                let mut x = xs;
                // Two vectors of `N` values at a time: `N` nodes.
                while x + N <= xe {
                    let x2 = 2 * x as isize;
                    sum::<N>(f, &load, out.add(2 * (row0 + x)), x2);
                    sum::<N>(f, &load, out.add(2 * (row0 + x) + N), x2 + N as isize);
                    x += N;
                }
                while x < xe {
                    sum::<2>(f, &load, out.add(2 * (row0 + x)), 2 * x as isize);
                    x += 1;
                }
            }
            for sp in plan.specials_of(row) {
                let nbr = neighbours_at(plan.dims, sp.idx as usize - row0, y, z);
                let mut r = Lanes::<2>::load(f.add(source(n, &nbr, 0, swapped)));
                for a in 1..Q {
                    r = r + Lanes::<2>::load(f.add(source(n, &nbr, a, swapped)));
                }
                r.store(out.add(nbr[0]));
            }
        }
    }
}

/// Collides and streams every fluid node of rows `rows` of plane z.
///
/// # Safety
/// The sweep's pointers must address a lattice of the plan's size, and no other thread
/// may touch this plane's nodes' slots meanwhile.
#[inline(always)]
unsafe fn plane<const N: usize, const E: bool, const X: bool>(
    s: &Sweep<'_>,
    z: usize,
    rows: Range<usize>,
) {
    let [nx, ny, _] = s.plan.dims;
    let mut specials = Specials::<N, E, X>::new();
    for y in rows {
        let row = y + ny * z;
        let own = row * nx;
        let (load, store, dens) = row_offsets(s.plan.dims, s.plan.stride, y, z, s.swapped);
        let offsets = (&load, &store, &dens);
        // SAFETY: the plan's runs are bulk nodes of this row, its specials this row's.
        unsafe {
            for &(xs, xe) in s.plan.runs_of(row) {
                let (xs, xe) = (xs as usize, xe as usize);
                let mut x = xs;
                while x + N <= xe {
                    bulk::<N, E, X>(&s.p, &s.k, offsets, own, x);
                    x += N;
                }
                while x < xe {
                    bulk::<1, E, X>(&s.p, &s.k, offsets, own, x);
                    x += 1;
                }
            }
            for sp in s.plan.specials_of(row) {
                specials.push(s, sp, (y, z, own));
            }
        }
    }
    // SAFETY: as above.
    unsafe { specials.flush(s) };
}

/// Nodes a tile of rows holds in each plane (`⌈TILE_NODES / nx⌉` rows): small enough
/// that the planes a tile sweeps between a row's collision and its density sum
/// (~3 × 16 rows × 128 nodes × 38 values, 1.9 MB) stay in the cache beside the other
/// thread's, large enough that the streams the prefetcher follows (a tile's rows are
/// contiguous in each direction's array) stay long. At 128³ on the 2-core reference
/// machine, in one run (docs/performance.md, 2026-12-23): a whole plane 3.32× the
/// single-phase step, 512 nodes 3.47×, 1 024 3.18×, 2 048 3.02×, 4 096 2.97×.
const TILE_NODES: usize = 2048;

/// Sweeps planes `z0 .. z1` in tiles of rows and sums the next densities of
/// `z0 + 1 ..= z1 − 2` behind.
///
/// # Safety
/// As for [`plane`], for the slab; other threads may sweep other slabs.
#[inline(always)]
unsafe fn slab<const N: usize>(s: &Sweep<'_>, z0: usize, z1: usize) {
    match (s.k.explicit, s.k.mixture.is_some()) {
        // SAFETY: forwarded.
        (false, false) => unsafe { slab_with::<N, false, false>(s, z0, z1) },
        (false, true) => unsafe { slab_with::<N, false, true>(s, z0, z1) },
        (true, false) => unsafe { slab_with::<N, true, false>(s, z0, z1) },
        (true, true) => unsafe { slab_with::<N, true, true>(s, z0, z1) },
    }
}

/// [`slab`] for the forcing and relaxation `E`, `X` ([`collide`]).
///
/// # Safety
/// As for [`slab`].
#[inline(always)]
unsafe fn slab_with<const N: usize, const E: bool, const X: bool>(
    s: &Sweep<'_>,
    z0: usize,
    z1: usize,
) {
    let f = s.p.f as *const Real;
    let ny = s.plan.dims[1];
    let tile = TILE_NODES.div_ceil(s.plan.dims[0]);
    let mut y0 = 0;
    while y0 < ny {
        let y1 = (y0 + tile).min(ny);
        // The rows whose populations are all written once this tile has swept a plane:
        // those with both neighbouring rows in this tile or in the tiles before it
        // (row 0 waits for row ny − 1, the last tile's).
        let done = if y0 == 0 { 1 } else { y0 - 1 }..if y1 == ny { ny } else { y1 - 1 };
        for z in z0..z1 {
            // SAFETY: forwarded; the rows `done` of plane z − 1 had their next
            // populations all written by rows `done` ± 1 of planes z − 2 ..= z.
            unsafe {
                plane::<N, E, X>(s, z, y0..y1);
                if z >= z0 + 2 {
                    densities_plane::<N>(s.plan, f, s.p.next, z - 1, done.clone(), !s.swapped);
                }
            }
        }
        y0 = y1;
    }
    for z in z0 + 1..z1.saturating_sub(1) {
        // SAFETY: the slab is swept.
        unsafe { densities_plane::<N>(s.plan, f, s.p.next, z, 0..1, !s.swapped) };
    }
}

/// [`slab`] for the instruction set `isa`.
///
/// # Safety
/// As for [`slab`], and `isa` must be supported.
pub(super) unsafe fn slab_for(isa: Isa, s: &Sweep<'_>, z0: usize, z1: usize) {
    // SAFETY: forwarded.
    unsafe {
        match isa {
            #[cfg(all(target_arch = "x86_64", feature = "avx512"))]
            Isa::Avx512 => slab_avx512(s, z0, z1),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => slab_avx2(s, z0, z1),
            _ => slab::<2>(s, z0, z1),
        }
    }
}

/// [`densities_plane`] for the instruction set `isa`.
///
/// # Safety
/// As for [`densities_plane`], and `isa` must be supported.
pub(super) unsafe fn densities_for(
    isa: Isa,
    plan: &Plan,
    f: *const Real,
    out: *mut Real,
    z: usize,
    swapped: bool,
) {
    // SAFETY: forwarded.
    unsafe {
        match isa {
            #[cfg(all(target_arch = "x86_64", feature = "avx512"))]
            Isa::Avx512 => densities_avx512(plan, f, out, z, swapped),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => densities_avx2(plan, f, out, z, swapped),
            _ => densities_plane::<2>(plan, f, out, z, 0..plan.dims[1], swapped),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn slab_avx2(s: &Sweep<'_>, z0: usize, z1: usize) {
    // SAFETY: forwarded.
    unsafe { slab::<4>(s, z0, z1) }
}

#[cfg(all(target_arch = "x86_64", feature = "avx512"))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn slab_avx512(s: &Sweep<'_>, z0: usize, z1: usize) {
    // SAFETY: forwarded.
    unsafe { slab::<8>(s, z0, z1) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn densities_avx2(plan: &Plan, f: *const Real, out: *mut Real, z: usize, swapped: bool) {
    // SAFETY: forwarded.
    unsafe { densities_plane::<4>(plan, f, out, z, 0..plan.dims[1], swapped) }
}

#[cfg(all(target_arch = "x86_64", feature = "avx512"))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn densities_avx512(plan: &Plan, f: *const Real, out: *mut Real, z: usize, swapped: bool) {
    // SAFETY: forwarded.
    unsafe { densities_plane::<8>(plan, f, out, z, 0..plan.dims[1], swapped) }
}
