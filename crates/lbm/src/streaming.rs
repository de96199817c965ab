//! In-place streaming by the AA pattern (Bailey et al. 2009), fused with the collision.
//!
//! One array of populations, structure of arrays (`f[a * stride + node]`, x fastest), and two
//! alternating sweeps:
//! - **even** (natural layout in): each node reads its own `f_a`, collides, and stores
//!   `f*_a` into its own slot `ā` — no neighbour is touched;
//! - **odd**: each node reads `f_a` from slot `ā` of node `x − e_a` (the even sweep's
//!   output, streamed), collides, and stores `f*_a` into slot `a` of node `x + e_a`,
//!   which leaves the natural layout again.
//!
//! Both sweeps read and write the same 19 locations per node, so the traffic is
//! 2 × 19 × 8 = 304 bytes per node update with no write-allocate, and the sets of
//! different nodes are disjoint (`x ↦ x + e_a` is a bijection on the periodic lattice).
//! Links into non-fluid nodes are closed by [`LinkRule`]s: in the even sweep the rule's
//! value goes into the boundary node's slot `a` (read back by the odd sweep as the
//! streamed population), in the odd sweep into the node's own slot `ā`.
//!
//! Bulk nodes (all 18 neighbours fluid, not on the x seam) run in vector bundles of
//! 4 or 8 with the instruction set picked at run time; the rest run one by one.

use crate::Real;
use crate::boundary::LinkRule;
use crate::collision::{Pops, Rates, collide, collide_psm};
use crate::geometry::Geometry;
use crate::lanes::Lanes;
use crate::lattice::{C, OPP, Q};
use crate::psm::PlaneCells;

/// A node that needs the general (scalar) path: next to a non-fluid node or on the
/// periodic seam of x.
#[derive(Clone, Debug)]
pub(crate) struct Special {
    pub idx: usize,
    /// Linear index of `x + e_a`, periodic.
    pub nbr: [usize; Q],
    /// Bit `a` set when link `a` is closed by a rule.
    pub link_mask: u32,
    /// Range into [`Plan::links`].
    pub links: (u32, u32),
}

/// What each sweep does, row by row, precomputed from the geometry.
#[derive(Clone, Debug)]
pub(crate) struct Plan {
    pub dims: [usize; 3],
    /// Distance between two directions' arrays ([`crate::field::PopulationField`]).
    pub stride: usize,
    row_runs: Vec<u32>,
    runs: Vec<(u32, u32)>,
    row_specials: Vec<u32>,
    pub specials: Vec<Special>,
    pub links: Vec<(u8, LinkRule)>,
}

/// `i + c` on a periodic axis of length `len`, for `c ∈ {−1, 0, 1}`.
#[inline(always)]
fn wrap(i: usize, c: i32, len: usize) -> usize {
    match c {
        0 => i,
        1 => {
            if i + 1 == len {
                0
            } else {
                i + 1
            }
        }
        _ => {
            if i == 0 {
                len - 1
            } else {
                i - 1
            }
        }
    }
}

/// Linear index of the periodic neighbour `x + e_a`.
#[inline]
pub(crate) fn neighbour(dims: [usize; 3], x: usize, y: usize, z: usize, a: usize) -> usize {
    let [nx, ny, nz] = dims;
    let xn = (x as isize + C[a][0] as isize).rem_euclid(nx as isize) as usize;
    let yn = (y as isize + C[a][1] as isize).rem_euclid(ny as isize) as usize;
    let zn = (z as isize + C[a][2] as isize).rem_euclid(nz as isize) as usize;
    xn + nx * (yn + ny * zn)
}

impl Plan {
    pub(crate) fn new(geometry: &Geometry) -> Self {
        let dims = geometry.dims();
        let [nx, ny, nz] = dims;
        let mut plan = Plan {
            dims,
            stride: crate::field::stride_for(nx * ny * nz),
            row_runs: vec![0],
            runs: Vec::new(),
            row_specials: vec![0],
            specials: Vec::new(),
            links: Vec::new(),
        };
        for z in 0..nz {
            for y in 0..ny {
                let mut run_start: Option<usize> = None;
                for x in 0..nx {
                    let idx = geometry.index(x, y, z);
                    let mut bulk = false;
                    if geometry.is_fluid(idx) {
                        let mut nbr = [0usize; Q];
                        let mut link_mask = 0u32;
                        let first = plan.links.len() as u32;
                        for a in 0..Q {
                            nbr[a] = neighbour(dims, x, y, z, a);
                            if let Some(rule) = LinkRule::for_node(geometry.node(nbr[a])) {
                                link_mask |= 1 << a;
                                plan.links.push((a as u8, rule));
                            }
                        }
                        if link_mask == 0 && x >= 1 && x + 1 < nx {
                            bulk = true;
                        } else {
                            plan.specials.push(Special {
                                idx,
                                nbr,
                                link_mask,
                                links: (first, plan.links.len() as u32),
                            });
                        }
                    }
                    match (bulk, run_start) {
                        (true, None) => run_start = Some(x),
                        (false, Some(s)) => {
                            plan.runs.push((s as u32, x as u32));
                            run_start = None;
                        }
                        _ => {}
                    }
                }
                if let Some(s) = run_start {
                    plan.runs.push((s as u32, nx as u32));
                }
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

/// The population array as a raw pointer shared by the threads of one sweep.
#[derive(Clone, Copy)]
pub(crate) struct Populations(*mut Real);
// SAFETY: the sweeps below only ever touch disjoint locations from different nodes
// (module documentation), so sharing the pointer between threads is race-free.
unsafe impl Send for Populations {}
unsafe impl Sync for Populations {}

impl Populations {
    pub(crate) fn new(f: &mut [Real]) -> Self {
        Self(f.as_mut_ptr())
    }
}

/// Everything one sweep needs.
pub(crate) struct Sweep<'a> {
    pub f: Populations,
    pub plan: &'a Plan,
    pub rates: Rates,
    pub force: [Real; 3],
}

/// The solid cells of the plane being swept (indexed by the plane's cell slots).
#[derive(Clone, Copy)]
struct PlanePsm {
    weight: *const Real,
    velocity: *const [Real; 3],
    exchange: *mut [Real; 3],
}

impl PlanePsm {
    const NONE: Self = Self {
        weight: std::ptr::null(),
        velocity: std::ptr::null(),
        exchange: std::ptr::null_mut(),
    };
}

/// The instruction set the vector path is compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// Portable baseline, bundles of 2.
    Baseline,
    /// AVX2, bundles of 4.
    Avx2,
    /// AVX-512F, bundles of 8.
    Avx512,
}

impl Isa {
    /// The instruction set the solvers use by default: AVX2 with FMA where present.
    /// AVX-512 is not the default: on the reference machine (docs/performance.md) its
    /// 64-byte unaligned accesses of the odd sweep, each splitting a cache line, make it
    /// ~15% slower than AVX2.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }

    /// Whether this processor can run `self`.
    pub fn is_supported(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

impl Sweep<'_> {
    /// Updates every fluid node of plane `z`.
    ///
    /// # Safety
    /// `self.f` must point to `19 n` populations laid out as in the module
    /// documentation, with no other access to them while sweeps run, and `isa` must be
    /// supported by the processor. Different planes may run concurrently.
    pub(crate) unsafe fn plane(
        &self,
        isa: Isa,
        z: usize,
        even: bool,
        cells: Option<&mut PlaneCells>,
    ) {
        let forced = self.force != [0.0; 3];
        let Some(cells) = cells else {
            // SAFETY: forwarded.
            unsafe { self.plane_with(isa, z, even, forced, None) };
            return;
        };
        // The exchange of every cell is zeroed, then written, by the kernel.
        let exchange = cells.exchange_room();
        let pointers = PlanePsm {
            weight: cells.weight_ptr(),
            velocity: cells.velocity_ptr(),
            exchange,
        };
        // SAFETY: forwarded; `pointers` are the plane's own, with room for the
        // exchange of each of its cells.
        unsafe {
            self.plane_with(isa, z, even, forced, Some((&*cells, pointers)));
            cells.exchange_written();
        }
    }

    /// [`Sweep::plane`] with the plane's covered cells, if any, and their pointers.
    unsafe fn plane_with(
        &self,
        isa: Isa,
        z: usize,
        even: bool,
        forced: bool,
        psm: Option<(&PlaneCells, PlanePsm)>,
    ) {
        // SAFETY: forwarded from the caller; the vector variants are only chosen when
        // `Isa::detect` found the instruction set.
        unsafe {
            match isa {
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512 => plane_avx512(self, z, even, forced, psm),
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => plane_avx2(self, z, even, forced, psm),
                _ => plane_dispatch::<2, false>(self, z, even, forced, psm),
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn plane_avx512(
    s: &Sweep<'_>,
    z: usize,
    even: bool,
    forced: bool,
    psm: Option<(&PlaneCells, PlanePsm)>,
) {
    // SAFETY: forwarded.
    unsafe { plane_dispatch::<8, true>(s, z, even, forced, psm) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn plane_avx2(
    s: &Sweep<'_>,
    z: usize,
    even: bool,
    forced: bool,
    psm: Option<(&PlaneCells, PlanePsm)>,
) {
    // SAFETY: forwarded.
    unsafe { plane_dispatch::<4, true>(s, z, even, forced, psm) }
}

#[inline(always)]
unsafe fn plane_dispatch<const N: usize, const FUSED: bool>(
    s: &Sweep<'_>,
    z: usize,
    even: bool,
    forced: bool,
    psm: Option<(&PlaneCells, PlanePsm)>,
) {
    // SAFETY: forwarded.
    unsafe {
        match (even, forced, psm.is_some()) {
            (true, false, false) => plane_kernel::<N, true, false, FUSED, false>(s, z, psm),
            (true, true, false) => plane_kernel::<N, true, true, FUSED, false>(s, z, psm),
            (false, false, false) => plane_kernel::<N, false, false, FUSED, false>(s, z, psm),
            (false, true, false) => plane_kernel::<N, false, true, FUSED, false>(s, z, psm),
            (true, false, true) => plane_kernel::<N, true, false, FUSED, true>(s, z, psm),
            (true, true, true) => plane_kernel::<N, true, true, FUSED, true>(s, z, psm),
            (false, false, true) => plane_kernel::<N, false, false, FUSED, true>(s, z, psm),
            (false, true, true) => plane_kernel::<N, false, true, FUSED, true>(s, z, psm),
        }
    }
}

#[inline(always)]
unsafe fn plane_kernel<
    const N: usize,
    const EVEN: bool,
    const FORCED: bool,
    const FUSED: bool,
    const PSM: bool,
>(
    s: &Sweep<'_>,
    z: usize,
    psm: Option<(&PlaneCells, PlanePsm)>,
) {
    let [nx, ny, nz] = s.plan.dims;
    let n = s.plan.stride;
    let base = s.f.0;
    let mut pending = PendingBundle::<N>::new();
    let mut pending_psm = PendingBundle::<N>::new();
    let (cells, pp) = match psm {
        Some((cells, pp)) => {
            // SAFETY: this thread alone sweeps plane z, and the exchange has room for
            // one entry per cell of the plane (`Sweep::plane`); all-zero bytes are 0.0.
            unsafe { std::ptr::write_bytes(pp.exchange, 0, cells.len()) };
            (Some(cells), pp)
        }
        None => (None, PlanePsm::NONE),
    };
    for y in 0..ny {
        let row = y + ny * z;
        // Offsets (relative to `base`, to be added to x) of the load of f_a and of the
        // store of f*_a.
        let mut load = [0isize; Q];
        let mut store = [0isize; Q];
        for a in 0..Q {
            if EVEN {
                load[a] = (a * n + row * nx) as isize;
                store[a] = (OPP[a] * n + row * nx) as isize;
            } else {
                // f_a comes from slot ā of x − e_a; f*_a goes to slot a of x + e_a.
                let row_to = (wrap(y, C[a][1], ny) + ny * wrap(z, C[a][2], nz)) * nx;
                let row_from = (wrap(y, -C[a][1], ny) + ny * wrap(z, -C[a][2], nz)) * nx;
                load[a] = (OPP[a] * n + row_from) as isize - C[a][0] as isize;
                store[a] = (a * n + row_to) as isize + C[a][0] as isize;
            }
        }
        let (cov_first, cov) = match cells {
            Some(c) => c.row(y),
            None => (0, &[][..]),
        };
        let row0 = row * nx;
        let mut ci = 0usize;
        for &(xs, xe) in s.plan.runs_of(row) {
            // SAFETY: `xs .. xe` are bulk nodes of this row, `cov` its covered nodes in
            // order, from slot `cov_first`.
            unsafe {
                bulk_range::<N, EVEN, FORCED, FUSED, PSM>(
                    s,
                    base,
                    n,
                    &load,
                    &store,
                    row0,
                    (xs as usize, xe as usize),
                    (cov_first, cov, &mut ci),
                    &pp,
                    (&mut pending, &mut pending_psm),
                )
            };
        }
        let mut cj = 0usize;
        for sp in s.plan.specials_of(row) {
            let mut p = Pending {
                load: [0; Q],
                store: [0; Q],
                special: Some(sp),
                slot: 0,
            };
            for a in 0..Q {
                if EVEN {
                    p.load[a] = a * n + sp.idx;
                    p.store[a] = OPP[a] * n + sp.idx;
                } else {
                    p.load[a] = OPP[a] * n + sp.nbr[OPP[a]];
                    p.store[a] = a * n + sp.nbr[a];
                }
            }
            while cj < cov.len() && (cov[cj] as usize) < sp.idx {
                cj += 1;
            }
            if cov.get(cj).is_some_and(|&c| c as usize == sp.idx) {
                p.slot = (cov_first + cj) as u32;
                pending_psm.push(p);
                if pending_psm.len() == N {
                    // SAFETY: indices come from the plan and lie inside the lattice.
                    unsafe { pending_psm.flush::<EVEN, FORCED, FUSED, true>(base, n, s, &pp) };
                }
            } else {
                pending.push(p);
                if pending.len() == N {
                    // SAFETY: indices come from the plan and lie inside the lattice.
                    unsafe { pending.flush::<EVEN, FORCED, FUSED, false>(base, n, s, &pp) };
                }
            }
        }
    }
    // SAFETY: as above.
    unsafe {
        pending.flush::<EVEN, FORCED, FUSED, false>(base, n, s, &pp);
        pending_psm.flush::<EVEN, FORCED, FUSED, true>(base, n, s, &pp);
    }
}

/// Bulk nodes `xs .. xe` of the row starting at node `row0`: vector bundles aligned on
/// the node index, the head and tail through the gathered path. A bundle holding
/// partially saturated nodes is collided as one PSM bundle, its other lanes with
/// `B = 0` (the plain collision); `cov[*ci..]` are the row's covered nodes from
/// `*ci` on (slot `cov_first + ci`), and `*ci` is left past the nodes swept.
///
/// # Safety
/// `xs .. xe` must be bulk nodes of the row the offsets were computed for, and `cov`
/// the row's covered nodes in order, in the plane `psm` points into.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn bulk_range<
    'a,
    const N: usize,
    const EVEN: bool,
    const FORCED: bool,
    const FUSED: bool,
    const PSM: bool,
>(
    s: &Sweep<'_>,
    base: *mut Real,
    n: usize,
    load: &[isize; Q],
    store: &[isize; Q],
    row0: usize,
    (xs, xe): (usize, usize),
    (cov_first, cov, ci): (usize, &[u32], &mut usize),
    psm: &PlanePsm,
    (pending, pending_psm): (&mut PendingBundle<'a, N>, &mut PendingBundle<'a, N>),
) {
    let node = |x: usize| (row0 + x) as u32; // integer only: no target features needed
    // One node through the gathered path, PSM or plain (a macro, not a closure: a
    // closure is compiled without the caller's target features, e.g. without FMA).
    macro_rules! gather {
        ($x:expr) => {{
            let x: usize = $x;
            while PSM && cov.get(*ci).is_some_and(|&c| c < node(x)) {
                *ci += 1;
            }
            if PSM && cov.get(*ci) == Some(&node(x)) {
                pending_psm.push_bulk(load, store, x, (cov_first + *ci) as u32);
                *ci += 1;
                if pending_psm.len() == N {
                    // SAFETY: as below.
                    unsafe { pending_psm.flush::<EVEN, FORCED, FUSED, true>(base, n, s, psm) };
                }
            } else {
                pending.push_bulk(load, store, x, 0);
                if pending.len() == N {
                    // SAFETY: as below.
                    unsafe { pending.flush::<EVEN, FORCED, FUSED, false>(base, n, s, psm) };
                }
            }
        }};
    }
    let head = (N - (row0 + xs) % N) % N;
    let mut x = (xs + head).min(xe);
    for x in xs..x {
        gather!(x);
    }
    // SAFETY: bulk nodes satisfy 1 ≤ x and x + 1 < nx, so every offset stays inside its
    // own array; locations are disjoint between nodes (module doc).
    unsafe {
        while x + N <= xe {
            if !PSM {
                bundle::<N, FORCED, FUSED>(base, load, store, x as isize, s);
                x += N;
                continue;
            }
            while cov.get(*ci).is_some_and(|&c| c < node(x)) {
                *ci += 1;
            }
            let mut k = 0;
            while cov.get(*ci + k).is_some_and(|&c| c < node(x + N)) {
                k += 1;
            }
            if k == 0 {
                bundle::<N, FORCED, FUSED>(base, load, store, x as isize, s);
            } else {
                bundle_psm::<N, FORCED, FUSED>(
                    base,
                    load,
                    store,
                    x as isize,
                    (cov_first + *ci, &cov[*ci..*ci + k], node(x)),
                    s,
                    psm,
                );
            }
            *ci += k;
            x += N;
        }
    }
    for x in x..xe {
        gather!(x);
    }
}

/// A node whose populations are gathered from, and scattered to, arbitrary indices:
/// the tails of bulk runs and the special nodes.
#[derive(Clone, Copy)]
struct Pending<'a> {
    load: [usize; Q],
    store: [usize; Q],
    special: Option<&'a Special>,
    /// Index into the plane's [`PlaneCells`] of a partially saturated node.
    slot: u32,
}

/// Up to `N` pending nodes, collided together as one bundle.
struct PendingBundle<'a, const N: usize> {
    cells: [Option<Pending<'a>>; N],
    len: usize,
}

impl<'a, const N: usize> PendingBundle<'a, N> {
    fn new() -> Self {
        Self {
            cells: [None; N],
            len: 0,
        }
    }

    fn len(&self) -> usize {
        self.len
    }

    /// Pushes bulk node `x` of the row the offsets belong to; `slot` is its solid cell
    /// (ignored by plain bundles).
    fn push_bulk(&mut self, load: &[isize; Q], store: &[isize; Q], x: usize, slot: u32) {
        let mut p = Pending {
            load: [0; Q],
            store: [0; Q],
            special: None,
            slot,
        };
        for a in 0..Q {
            p.load[a] = (load[a] + x as isize) as usize;
            p.store[a] = (store[a] + x as isize) as usize;
        }
        self.push(p);
    }

    fn push(&mut self, p: Pending<'a>) {
        self.cells[self.len] = Some(p);
        self.len += 1;
    }

    /// Gathers, collides and scatters the pending nodes (unused lanes repeat the first).
    #[inline(always)]
    unsafe fn flush<const EVEN: bool, const FORCED: bool, const FUSED: bool, const PSM: bool>(
        &mut self,
        base: *mut Real,
        n: usize,
        s: &Sweep<'_>,
        psm: &PlanePsm,
    ) {
        if self.len == 0 {
            return;
        }
        let first = self.cells[0].unwrap();
        let mut f = [Lanes::<N>::splat(0.0); Q];
        // SAFETY: all indices were computed from the plan and lie inside 19 n; the
        // locations of different nodes are disjoint (module documentation).
        unsafe {
            for a in 0..Q {
                for l in 0..N {
                    let c = self.cells[l].as_ref().unwrap_or(&first);
                    f[a].0[l] = *base.add(c.load[a]);
                }
            }
            let m = if PSM {
                let (wp, vp) = (psm.weight, psm.velocity);
                let mut b = Lanes::<N>::splat(0.0);
                let mut v = [Lanes::<N>::splat(0.0); 3];
                for l in 0..N {
                    let c = self.cells[l].as_ref().unwrap_or(&first);
                    b.0[l] = *wp.add(c.slot as usize);
                    let vl = *vp.add(c.slot as usize);
                    for d in 0..3 {
                        v[d].0[l] = vl[d];
                    }
                }
                let (m, ex) = collide_psm::<N, FORCED, FUSED>(&mut f, &s.rates, s.force, b, v);
                for l in 0..self.len {
                    let slot = self.cells[l].unwrap().slot as usize;
                    *psm.exchange.add(slot) = [ex[0].0[l], ex[1].0[l], ex[2].0[l]];
                }
                m
            } else {
                collide::<N, FORCED, FUSED>(&mut f, &s.rates, s.force)
            };
            for l in 0..self.len {
                let c = self.cells[l].unwrap();
                match c.special {
                    None => {
                        for a in 0..Q {
                            *base.add(c.store[a]) = f[a].0[l];
                        }
                    }
                    Some(sp) => {
                        let rho = m.rho.0[l];
                        let u = [m.u[0].0[l], m.u[1].0[l], m.u[2].0[l]];
                        let links = &s.plan.links[sp.links.0 as usize..sp.links.1 as usize];
                        for a in 0..Q {
                            if EVEN || sp.link_mask & (1 << a) == 0 {
                                *base.add(c.store[a]) = f[a].0[l];
                            }
                        }
                        for &(a, rule) in links {
                            let a = a as usize;
                            let value = rule.apply(a, f[a].0[l], rho, u);
                            if EVEN {
                                *base.add(a * n + sp.nbr[a]) = value;
                            } else {
                                *base.add(OPP[a] * n + sp.idx) = value;
                            }
                        }
                    }
                }
            }
        }
        self.cells = [None; N];
        self.len = 0;
    }
}

/// `N` consecutive bulk nodes of a row, read and written in the lattice itself.
struct RowBundle<'a> {
    base: *mut Real,
    load: &'a [isize; Q],
    store: &'a [isize; Q],
    x: isize,
}

impl<const N: usize> Pops<N> for RowBundle<'_> {
    #[inline(always)]
    fn get(&self, a: usize) -> Lanes<N> {
        // SAFETY: `bundle`'s caller checked the bounds of x .. x + N for every offset.
        unsafe { Lanes::load(self.base.offset(self.load[a] + self.x)) }
    }
    #[inline(always)]
    fn set(&mut self, a: usize, v: Lanes<N>) {
        // SAFETY: as for `get`; a pair's store locations are its own load locations
        // (module documentation), and the kernel reads a pair before writing it.
        unsafe { v.store(self.base.offset(self.store[a] + self.x)) }
    }
}

/// Collides and streams `N` bulk nodes starting at `x`.
///
/// # Safety
/// `x .. x + N` must be bulk nodes of the row the offsets were computed for.
#[inline(always)]
unsafe fn bundle<const N: usize, const FORCED: bool, const FUSED: bool>(
    base: *mut Real,
    load: &[isize; Q],
    store: &[isize; Q],
    x: isize,
    s: &Sweep<'_>,
) {
    let mut io = RowBundle {
        base,
        load,
        store,
        x,
    };
    collide::<N, FORCED, FUSED>(&mut io, &s.rates, s.force);
}

/// Collides and streams `N` consecutive bulk nodes starting at `x`, of which the nodes
/// `covered` (in order, from node `first`) are partially saturated with the slots from
/// `slot` on; the others collide with `B = 0`, the plain collision.
///
/// # Safety
/// As for [`bundle`], the covered nodes must lie in `first .. first + N`, and the slots
/// must exist in the sweep's solid cells.
#[inline(always)]
unsafe fn bundle_psm<const N: usize, const FORCED: bool, const FUSED: bool>(
    base: *mut Real,
    load: &[isize; Q],
    store: &[isize; Q],
    x: isize,
    (slot, covered, first): (usize, &[u32], u32),
    s: &Sweep<'_>,
    psm: &PlanePsm,
) {
    let mut io = RowBundle {
        base,
        load,
        store,
        x,
    };
    // SAFETY: the caller's bounds; the kernel reads each pair before it writes it, and
    // a pair's stores go to its own load locations (module documentation).
    unsafe {
        let mut b = Lanes::<N>::splat(0.0);
        let mut v = [Lanes::<N>::splat(0.0); 3];
        if covered.len() == N {
            b = Lanes::<N>::load(psm.weight.add(slot));
            for l in 0..N {
                let vl = *psm.velocity.add(slot + l);
                for d in 0..3 {
                    v[d].0[l] = vl[d];
                }
            }
        } else {
            for (j, &c) in covered.iter().enumerate() {
                let l = (c - first) as usize;
                b.0[l] = *psm.weight.add(slot + j);
                let vl = *psm.velocity.add(slot + j);
                for d in 0..3 {
                    v[d].0[l] = vl[d];
                }
            }
        }
        let (_, ex) = collide_psm::<N, FORCED, FUSED>(&mut io, &s.rates, s.force, b, v);
        for (j, &c) in covered.iter().enumerate() {
            let l = (c - first) as usize;
            *psm.exchange.add(slot + j) = [ex[0].0[l], ex[1].0[l], ex[2].0[l]];
        }
    }
}
