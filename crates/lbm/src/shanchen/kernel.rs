//! The two-component sweep: both components' populations in place by the AA pattern
//! (as the single-phase engine, `crate::streaming`), structure of arrays, bulk nodes
//! in vector bundles, and the densities of the next step summed behind the sweep.
//!
//! **Layout.** Both components' populations are one [`PopulationField`] of `2 n`
//! values per direction, the components interleaved (`f[a * stride + 2 node + σ]`): a
//! bundle of `N` nodes reads each direction as `M = 2N` consecutive values, one stream
//! per direction instead of one per direction and component, and collides its lanes —
//! each a (node, component) pair — as one vector (the cross-component sums by swapping
//! a lane with its partner). After an even number of sweeps each node holds its own
//! `f_a` in slot `a` (natural); after an odd number `f_a` of node x sits in slot `ā` of
//! node `x − e_a` (swapped). A sweep over the natural layout reads a node's own slots and
//! writes `f*_a` into its slot `ā`; over the swapped layout it reads from slot `ā` of
//! `x − e_a` and writes `f*_a` into slot `a` of `x + e_a`. Each node reads and writes the
//! same 19 slots per component, and no two nodes share one, so the nodes of a sweep may
//! run in any order or concurrently.
//!
//! **Walls.** Halfway bounce-back: on the natural sweep `f*_a` of a link into a solid
//! node goes into that solid node's slot `a` (where the swapped sweep reads `f_ā`), on
//! the swapped sweep into the node's own slot `ā`.
//!
//! **Densities.** The force at x needs the densities of its 18 neighbours, so they
//! cannot be summed in the node's own collision. They are summed for the next step
//! *behind* the sweep instead: once planes `z − 1 ..= z + 1` have collided, every
//! population of plane z for the next step is in place, and plane z's densities are
//! summed while those planes are still in cache. Each thread sweeps a slab of planes;
//! the densities of its first and last planes, which need the neighbouring slabs, are
//! summed after all slabs have swept. The densities are double-buffered: the sweep
//! reads the current ones while the next ones are written.
//!
//! Every node's arithmetic is the same whichever thread or bundle runs it (bundles are
//! fixed by the geometry, no fused multiply-add is used, and a node's two lanes compute
//! the same commutative sums), so the result does not depend on the thread count.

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
    g: Real,
    explicit: bool,
    /// [`Relaxation::Mixture`] (when τ₀ ≠ τ₁): `(d, 1/(1 − 2d))`.
    mixture: Option<(Real, Real)>,
    /// Per-component constants repeated lane pair by lane pair (`[c₀, c₁, c₀, c₁, …]`),
    /// for bundles of up to [`MAX_LANES`] lanes.
    tau_l: [Real; MAX_LANES],
    omega_l: [Real; MAX_LANES],
    g_solid_l: [Real; MAX_LANES],
    acceleration_l: [[Real; MAX_LANES]; 3],
}

/// The widest bundle: 8 nodes × 2 components (AVX-512).
const MAX_LANES: usize = 16;

/// `[c[0], c[1], c[0], c[1], …]`.
fn by_lane(c: [Real; 2]) -> [Real; MAX_LANES] {
    std::array::from_fn(|l| c[l % 2])
}

impl Consts {
    pub(super) fn new(p: &TwoComponentParams) -> Self {
        Self {
            tau: p.tau,
            g: p.g,
            explicit: p.forcing == Forcing::Explicit,
            mixture: match p.relaxation {
                Relaxation::Mixture { dissolved } if p.tau[0] != p.tau[1] => {
                    Some((dissolved, 1.0 / (1.0 - 2.0 * dissolved)))
                }
                _ => None,
            },
            tau_l: by_lane(p.tau),
            omega_l: by_lane(p.tau.map(|t| 1.0 / t)),
            g_solid_l: by_lane(p.g_solid),
            acceleration_l: [0, 1, 2]
                .map(|d| by_lane([p.acceleration[0][d], p.acceleration[1][d]])),
        }
    }
}

/// Pointers into the lattice shared by the threads of one sweep.
#[derive(Clone, Copy)]
pub(super) struct Shared {
    /// Both components' populations, interleaved.
    pub f: *mut Real,
    /// The current densities (read by the collisions).
    pub rho: [*const Real; 2],
    /// The next step's densities (written behind the sweep).
    pub next: [*mut Real; 2],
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

/// Per-lane `num / den` where `den > 0`, else 0.
#[inline(always)]
fn ratio<const N: usize>(num: Lanes<N>, den: Lanes<N>) -> Lanes<N> {
    let mut r = [0.0; N];
    for l in 0..N {
        r[l] = if den.0[l] > 0.0 {
            num.0[l] / den.0[l]
        } else {
            0.0
        };
    }
    Lanes(r)
}

/// Each lane's partner: the other component of the same node.
#[inline(always)]
fn partner<const M: usize>(v: Lanes<M>) -> Lanes<M> {
    Lanes(std::array::from_fn(|l| v.0[l ^ 1]))
}

/// Component 1's value of each node in both of its lanes.
#[inline(always)]
fn second<const M: usize>(v: Lanes<M>) -> Lanes<M> {
    Lanes(std::array::from_fn(|l| v.0[l | 1]))
}

/// Node l's `a` and `b` in lanes `2l` and `2l + 1`.
#[inline(always)]
fn interleave<const N: usize, const M: usize>(a: Lanes<N>, b: Lanes<N>) -> Lanes<M> {
    Lanes(std::array::from_fn(|l| {
        if l % 2 == 0 { a.0[l / 2] } else { b.0[l / 2] }
    }))
}

/// Loads `M` per-component constants (`[c₀, c₁, …]`).
#[inline(always)]
fn lanes_of<const M: usize>(c: &[Real; MAX_LANES]) -> Lanes<M> {
    Lanes(std::array::from_fn(|l| c[l]))
}

/// The index of `f_a` of component `s` at `node` in the interleaved field.
#[inline(always)]
pub(super) fn slot(stride: usize, a: usize, node: usize, s: usize) -> usize {
    a * stride + 2 * node + s
}

/// A bundle's lanes from its nodes' per-component densities `rho[σ]` and gradients
/// `other[σ]` (`Σ_a w_a ρ_σ(x + e_a) e_a`): each lane's density, and the gradient of
/// its *other* component (what pulls on it, Eq. 19).
#[inline(always)]
fn lane_inputs<const N: usize, const M: usize>(
    rho: [Lanes<N>; 2],
    other: [[Lanes<N>; 3]; 2],
) -> (Lanes<M>, [Lanes<M>; 3]) {
    (
        interleave::<N, M>(rho[0], rho[1]),
        [0, 1, 2].map(|d| interleave::<N, M>(other[1][d], other[0][d])),
    )
}

/// Where a collision reads and writes the populations of a bundle, both components
/// interleaved lane by lane: `get(a)` is `f_a`, `set(a, v)` stores `f*_a`. The
/// collision reads both members of an opposite pair before it writes either.
trait Pops2<const M: usize> {
    fn get(&self, a: usize) -> Lanes<M>;
    fn set(&mut self, a: usize, v: Lanes<M>);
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

/// `Σ_a w_a v(x + e_a) e_a` from the differences `D_k = v(x + e_k⁺) − v(x + e_k⁻)` of
/// the nine pairs.
#[inline(always)]
fn pair_gradient<const N: usize>(d: [Lanes<N>; 9]) -> [Lanes<N>; 3] {
    let (axis, diag) = (1.0 / 18.0, 1.0 / 36.0);
    [
        d[0] * axis + ((d[3] + d[4]) + (d[5] + d[6])) * diag,
        d[1] * axis + ((d[3] - d[4]) + (d[7] + d[8])) * diag,
        d[2] * axis + ((d[5] - d[6]) + (d[7] - d[8])) * diag,
    ]
}

/// `Σ_a f_a c_a` from the pair differences `d_k = f_k⁺ − f_k⁻`.
#[inline(always)]
fn pair_momentum<const N: usize>(d: [Lanes<N>; 9]) -> [Lanes<N>; 3] {
    [
        (d[0] + d[3]) + (d[4] + d[5]) + d[6],
        (d[1] + d[3]) - d[4] + (d[7] + d[8]),
        (d[2] + d[5]) - d[6] + (d[7] - d[8]),
    ]
}

/// Collides one bundle: `f` its populations (lanes: (node, component) pairs), `rho`
/// each lane's density, `pull[d]` = `Σ_a w_a ρ_σ̄(x + e_a) e_a` of the lane's *other*
/// component σ̄, `wall` the adhesion's sum (the same in a node's two lanes).
/// Pair by pair, `f*_a = f_a − ω (f_a − e⁺ − e⁻)`, `f*_ā = f_ā − ω (f_ā − e⁺ + e⁻)`, with
/// `e⁺ = w ρ (1 − 1.5 u² + 4.5 (c·u)²)` and `e⁻ = 3 w ρ (c·u)`; the explicit forcing
/// adds `(1 − ω/2)` times Guo's source, split the same way. The sums over both
/// components add a lane and its partner, in either order (the same value).
#[inline(always)]
fn collide<const M: usize>(
    f: &mut impl Pops2<M>,
    rho: Lanes<M>,
    pull: [Lanes<M>; 3],
    wall: [Lanes<M>; 3],
    k: &Consts,
) {
    type L<const K: usize> = Lanes<K>;
    let g_solid = lanes_of::<M>(&k.g_solid_l);
    let mut force = [L::<M>::splat(0.0); 3];
    for d in 0..3 {
        force[d] =
            -rho * (pull[d] * k.g + wall[d] * g_solid) + rho * lanes_of::<M>(&k.acceleration_l[d]);
    }
    let j = {
        let mut d = [L::<M>::splat(0.0); 9];
        for (q, v) in d.iter_mut().enumerate() {
            *v = f.get(2 * q + 1) - f.get(2 * q + 2);
        }
        pair_momentum(d)
    };
    // Each lane's relaxation rate and time: its component's own (Eqs. 13–14), or the
    // node's mixture's, τ₀ + x̂ (τ₁ − τ₀) (`Relaxation::Mixture`; docs/model.md §3).
    let (omega, tau) = if let Some((dissolved, inv_span)) = k.mixture {
        let x1 = ratio(second(rho), rho + partner(rho));
        let mut x = [0.0; M];
        for l in 0..M {
            x[l] = ((x1.0[l] - dissolved) * inv_span).clamp(0.0, 1.0);
        }
        let t = L::<M>::splat(k.tau[0]) + Lanes(x) * (k.tau[1] - k.tau[0]);
        (t.recip(), t)
    } else {
        (lanes_of::<M>(&k.omega_l), lanes_of::<M>(&k.tau_l))
    };
    // The equilibrium velocity of each lane's component.
    let mut u = [L::<M>::splat(0.0); 3];
    if k.explicit {
        let inv_total = ratio(L::<M>::splat(1.0), rho + partner(rho));
        for d in 0..3 {
            u[d] = (j[d] + partner(j[d]) + (force[d] + partner(force[d])) * 0.5) * inv_total;
        }
    } else {
        // Velocity shift (Eqs. 15–16).
        // One division each (0 where the divisor is not positive).
        let rw = rho * omega;
        let inv_weight = ratio(L::<M>::splat(1.0), rw + partner(rw));
        let shift = ratio(tau, rho);
        for d in 0..3 {
            let jw = j[d] * omega;
            let common = (jw + partner(jw)) * inv_weight;
            u[d] = common + force[d] * shift;
        }
    }
    let base = L::<M>::splat(1.0) - (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) * 1.5;
    let cu = pair_dots(u);
    // Guo's source (explicit forcing): rest −3 w (u·F); per pair
    // S⁺ = w (9 (c·u)(c·F) − 3 u·F), S⁻ = 3 w (c·F); scaled by 1 − ω/2.
    let (keep, cf, uf) = if k.explicit {
        let fs = force;
        let uf = u[0] * fs[0] + u[1] * fs[1] + u[2] * fs[2];
        (L::<M>::splat(1.0) - omega * 0.5, pair_dots(fs), uf)
    } else {
        (
            L::<M>::splat(0.0),
            [L::<M>::splat(0.0); 9],
            L::<M>::splat(0.0),
        )
    };
    let f0 = f.get(0);
    let mut r0 = f0 - (f0 - rho * base * (1.0 / 3.0)) * omega;
    if k.explicit {
        r0 = r0 - uf * keep; // w₀ · 3 = 1
    }
    f.set(0, r0);
    for q in 0..9 {
        let w = pair_weight(q);
        let wr = rho * w;
        let plus = wr * (base + cu[q] * cu[q] * 4.5);
        let minus = wr * cu[q] * 3.0;
        let fp = f.get(2 * q + 1);
        let fm = f.get(2 * q + 2);
        let mut a = fp - (fp - plus - minus) * omega;
        let mut b = fm - (fm - plus + minus) * omega;
        if k.explicit {
            let sp = (cu[q] * cf[q] * 9.0 - uf * 3.0) * (keep * w);
            let sm = cf[q] * (keep * (3.0 * w));
            a = a + sp + sm;
            b = b + sp - sm;
        }
        f.set(2 * q + 1, a);
        f.set(2 * q + 2, b);
    }
}

/// The offsets of a row (in values, to be added to `2x`): the load of `f_a` and the
/// store of `f*_a` in layout `swapped`; and (in nodes, to be added to x) the density of
/// `x + e_a`.
#[inline(always)]
fn row_offsets(
    dims: [usize; 3],
    stride: usize,
    y: usize,
    z: usize,
    swapped: bool,
) -> ([isize; Q], [isize; Q], [isize; Q]) {
    let [nx, ny, nz] = dims;
    let row0 = (y + ny * z) * nx;
    let (mut load, mut store, mut dens) = ([0isize; Q], [0isize; Q], [0isize; Q]);
    for a in 0..Q {
        let row_to = (wrap(y, C[a][1], ny) + ny * wrap(z, C[a][2], nz)) * nx;
        let row_from = (wrap(y, -C[a][1], ny) + ny * wrap(z, -C[a][2], nz)) * nx;
        dens[a] = row_to as isize + C[a][0] as isize;
        if swapped {
            load[a] = (OPP[a] * stride + 2 * row_from) as isize - 2 * C[a][0] as isize;
            store[a] = (a * stride + 2 * row_to) as isize + 2 * C[a][0] as isize;
        } else {
            load[a] = (a * stride + 2 * row0) as isize;
            store[a] = (OPP[a] * stride + 2 * row0) as isize;
        }
    }
    (load, store, dens)
}

/// `M / 2` consecutive bulk nodes of a row, read and written in the lattice itself.
struct RowBundle<'a> {
    f: *mut Real,
    load: &'a [isize; Q],
    store: &'a [isize; Q],
    /// `2x`.
    x2: isize,
}

impl<const M: usize> Pops2<M> for RowBundle<'_> {
    #[inline(always)]
    fn get(&self, a: usize) -> Lanes<M> {
        // SAFETY: `bulk`'s caller checked the nodes; each offset stays in its array.
        unsafe { Lanes::load(self.f.offset(self.load[a] + self.x2)) }
    }
    #[inline(always)]
    fn set(&mut self, a: usize, v: Lanes<M>) {
        // SAFETY: as for `get`; a pair's stores go to its own load locations.
        unsafe { v.store(self.f.offset(self.store[a] + self.x2)) }
    }
}

/// Up to `M / 2` nodes' populations, gathered lane by lane.
struct Gathered<const M: usize>([Lanes<M>; Q]);

impl<const M: usize> Pops2<M> for Gathered<M> {
    #[inline(always)]
    fn get(&self, a: usize) -> Lanes<M> {
        self.0[a]
    }
    #[inline(always)]
    fn set(&mut self, a: usize, v: Lanes<M>) {
        self.0[a] = v;
    }
}

/// Collides and streams the bulk nodes `x .. x + N` of a row (`M = 2N` lanes).
///
/// # Safety
/// The nodes must be bulk nodes of the row the offsets belong to.
#[inline(always)]
unsafe fn bulk<const N: usize, const M: usize>(
    p: &Shared,
    k: &Consts,
    (load, store, dens): (&[isize; Q], &[isize; Q], &[isize; Q]),
    own: usize,
    x: usize,
) {
    let xi = x as isize;
    // SAFETY: bulk nodes satisfy 1 ≤ x, x + 1 < nx, so every offset stays inside its own
    // array; the locations are this bundle's alone (module documentation).
    unsafe {
        let mut rho = [Lanes::<N>::splat(0.0); 2];
        let mut other = [[Lanes::<N>::splat(0.0); 3]; 2];
        for s in 0..2 {
            rho[s] = Lanes::load(p.rho[s].add(own + x));
            let mut d = [Lanes::<N>::splat(0.0); 9];
            for (q, v) in d.iter_mut().enumerate() {
                *v = Lanes::<N>::load(p.rho[s].offset(dens[2 * q + 1] + xi))
                    - Lanes::<N>::load(p.rho[s].offset(dens[2 * q + 2] + xi));
            }
            other[s] = pair_gradient(d);
        }
        let (rho, pull) = lane_inputs::<N, M>(rho, other);
        let mut io = RowBundle {
            f: p.f,
            load,
            store,
            x2: 2 * xi,
        };
        collide::<M>(&mut io, rho, pull, [Lanes::<M>::splat(0.0); 3], k);
    }
}

/// Special nodes (next to a wall or on the x seam) waiting to be collided together as
/// one bundle: each with its neighbours' indices.
struct Specials<'a, const N: usize> {
    nodes: [Option<(&'a Special, [usize; Q])>; N],
    len: usize,
}

impl<'a, const N: usize> Specials<'a, N> {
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
    unsafe fn push<const M: usize>(
        &mut self,
        s: &Sweep<'_>,
        sp: &'a Special,
        (y, z, row0): (usize, usize, usize),
    ) {
        let x = sp.idx as usize - row0;
        let mut nbr = [0usize; Q];
        for (a, v) in nbr.iter_mut().enumerate() {
            *v = neighbour(s.plan.dims, x, y, z, a);
        }
        self.nodes[self.len] = Some((sp, nbr));
        self.len += 1;
        if self.len == N {
            // SAFETY: forwarded.
            unsafe { self.flush::<M>(s) };
        }
    }

    /// Gathers, collides and scatters the waiting nodes (unused lanes repeat the first
    /// node's values and are not stored).
    ///
    /// # Safety
    /// As for [`Specials::push`].
    #[inline(always)]
    unsafe fn flush<const M: usize>(&mut self, s: &Sweep<'_>) {
        if self.len == 0 {
            return;
        }
        let n = s.plan.stride;
        let p = &s.p;
        let first = self.nodes[0].unwrap();
        // SAFETY: every index lies inside the lattice; the slots are these nodes' alone.
        unsafe {
            let mut f = Gathered([Lanes::<M>::splat(0.0); Q]);
            let mut rho = [Lanes::<N>::splat(0.0); 2];
            let mut d = [[Lanes::<N>::splat(0.0); 9]; 2];
            let mut wall = [Lanes::<M>::splat(0.0); 3];
            for l in 0..N {
                let (sp, nbr) = self.nodes[l].unwrap_or(first);
                let idx = sp.idx as usize;
                for c in 0..2 {
                    for a in 0..Q {
                        let at = if s.swapped {
                            slot(n, OPP[a], nbr[OPP[a]], c)
                        } else {
                            slot(n, a, idx, c)
                        };
                        f.0[a].0[2 * l + c] = *p.f.add(at);
                    }
                    rho[c].0[l] = *p.rho[c].add(idx);
                    for q in 0..9 {
                        d[c][q].0[l] =
                            *p.rho[c].add(nbr[2 * q + 1]) - *p.rho[c].add(nbr[2 * q + 2]);
                    }
                }
                for k in 0..3 {
                    wall[k].0[2 * l] = sp.wall[k];
                    wall[k].0[2 * l + 1] = sp.wall[k];
                }
            }
            let other = [pair_gradient(d[0]), pair_gradient(d[1])];
            let (rho, pull) = lane_inputs::<N, M>(rho, other);
            collide::<M>(&mut f, rho, pull, wall, &s.k);
            for l in 0..self.len {
                let (sp, nbr) = self.nodes[l].unwrap();
                let idx = sp.idx as usize;
                for c in 0..2 {
                    for a in 0..Q {
                        let wall = sp.solid_links & (1 << a) != 0;
                        let at = match (s.swapped, wall) {
                            (false, false) | (true, true) => slot(n, OPP[a], idx, c),
                            (false, true) | (true, false) => slot(n, a, nbr[a], c),
                        };
                        *p.f.add(at) = f.0[a].0[2 * l + c];
                    }
                }
            }
        }
        self.nodes = [None; N];
        self.len = 0;
    }
}

/// Sums the densities of plane z from layout `swapped` into `out` (`M = 2N`).
///
/// # Safety
/// No sweep may write the plane's populations meanwhile; `out` has room for the lattice.
#[inline(always)]
unsafe fn densities_plane<const N: usize, const M: usize>(
    plan: &Plan,
    f: *const Real,
    out: [*mut Real; 2],
    z: usize,
    swapped: bool,
) {
    let [nx, ny, _] = plan.dims;
    let n = plan.stride;
    /// Sums nodes `at .. at + K` (`L = 2K` lanes) and stores each component's density.
    #[inline(always)]
    unsafe fn sum<const K: usize, const L: usize>(
        f: *const Real,
        load: &[isize; Q],
        out: [*mut Real; 2],
        (at, x): (usize, usize),
    ) {
        // SAFETY: forwarded from the caller.
        unsafe {
            let x2 = 2 * x as isize;
            let mut r = Lanes::<L>::load(f.offset(load[0] + x2));
            for a in 1..Q {
                r = r + Lanes::<L>::load(f.offset(load[a] + x2));
            }
            for l in 0..K {
                *out[0].add(at + l) = r.0[2 * l];
                *out[1].add(at + l) = r.0[2 * l + 1];
            }
        }
    }
    for y in 0..ny {
        let row = y + ny * z;
        let row0 = row * nx;
        let (load, _, _) = row_offsets(plan.dims, n, y, z, swapped);
        // SAFETY: as for the sweep: the offsets of bulk nodes stay inside their arrays.
        unsafe {
            for &(xs, xe) in plan.runs_of(row) {
                let (xs, xe) = (xs as usize, xe as usize);
                let mut x = xs;
                while x + N <= xe {
                    sum::<N, M>(f, &load, out, (row0 + x, x));
                    x += N;
                }
                while x < xe {
                    sum::<1, 2>(f, &load, out, (row0 + x, x));
                    x += 1;
                }
            }
            for sp in plan.specials_of(row) {
                let idx = sp.idx as usize;
                let x = idx - row0;
                for c in 0..2 {
                    let at = |a: usize| {
                        if swapped {
                            slot(n, OPP[a], neighbour(plan.dims, x, y, z, OPP[a]), c)
                        } else {
                            slot(n, a, idx, c)
                        }
                    };
                    let mut r = *f.add(at(0));
                    for a in 1..Q {
                        r += *f.add(at(a));
                    }
                    *out[c].add(idx) = r;
                }
            }
        }
    }
}

/// Collides and streams every fluid node of plane z.
///
/// # Safety
/// The sweep's pointers must address a lattice of the plan's size, and no other thread
/// may touch this plane's nodes' slots meanwhile.
#[inline(always)]
unsafe fn plane<const N: usize, const M: usize>(s: &Sweep<'_>, z: usize) {
    let [nx, ny, _] = s.plan.dims;
    let mut specials = Specials::<N>::new();
    for y in 0..ny {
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
                    bulk::<N, M>(&s.p, &s.k, offsets, own, x);
                    x += N;
                }
                while x < xe {
                    bulk::<1, 2>(&s.p, &s.k, offsets, own, x);
                    x += 1;
                }
            }
            for sp in s.plan.specials_of(row) {
                specials.push::<M>(s, sp, (y, z, own));
            }
        }
    }
    // SAFETY: as above.
    unsafe { specials.flush::<M>(s) };
}

/// Sweeps planes `z0 .. z1` and sums the next densities of `z0 + 1 ..= z1 − 2` behind.
///
/// # Safety
/// As for [`plane`], for the slab; other threads may sweep other slabs.
#[inline(always)]
unsafe fn slab<const N: usize, const M: usize>(s: &Sweep<'_>, z0: usize, z1: usize) {
    let f = s.p.f as *const Real;
    for z in z0..z1 {
        // SAFETY: forwarded; plane z − 1's next populations were all written by planes
        // z − 2 ..= z of this slab.
        unsafe {
            plane::<N, M>(s, z);
            if z >= z0 + 2 {
                densities_plane::<N, M>(s.plan, f, s.p.next, z - 1, !s.swapped);
            }
        }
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
            _ => slab::<2, 4>(s, z0, z1),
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
    out: [*mut Real; 2],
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
            _ => densities_plane::<2, 4>(plan, f, out, z, swapped),
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn slab_avx2(s: &Sweep<'_>, z0: usize, z1: usize) {
    // SAFETY: forwarded.
    unsafe { slab::<4, 8>(s, z0, z1) }
}

#[cfg(all(target_arch = "x86_64", feature = "avx512"))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn slab_avx512(s: &Sweep<'_>, z0: usize, z1: usize) {
    // SAFETY: forwarded.
    unsafe { slab::<8, 16>(s, z0, z1) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn densities_avx2(
    plan: &Plan,
    f: *const Real,
    out: [*mut Real; 2],
    z: usize,
    swapped: bool,
) {
    // SAFETY: forwarded.
    unsafe { densities_plane::<4, 8>(plan, f, out, z, swapped) }
}

#[cfg(all(target_arch = "x86_64", feature = "avx512"))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn densities_avx512(
    plan: &Plan,
    f: *const Real,
    out: [*mut Real; 2],
    z: usize,
    swapped: bool,
) {
    // SAFETY: forwarded.
    unsafe { densities_plane::<8, 16>(plan, f, out, z, swapped) }
}
