//! The fused stream-collide kernel of one plane: the populations, the sweep's shared
//! state, the plane's partially saturated cells, and the bulk rows in vector bundles.

use super::*;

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
pub(crate) struct PlanePsm {
    pub(crate) weight: *const Real,
    pub(crate) velocity: *const [Real; 3],
    pub(crate) exchange: *mut [Real; 3],
}

impl PlanePsm {
    pub(crate) const NONE: Self = Self {
        weight: std::ptr::null(),
        velocity: std::ptr::null(),
        exchange: std::ptr::null_mut(),
    };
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
    pub(crate) unsafe fn plane_with(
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
                #[cfg(all(target_arch = "x86_64", feature = "avx512"))]
                Isa::Avx512 => plane_avx512(self, z, even, forced, psm),
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => plane_avx2(self, z, even, forced, psm),
                _ => plane_dispatch::<2, false>(self, z, even, forced, psm),
            }
        }
    }
}

#[inline(always)]
pub(crate) unsafe fn plane_kernel<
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
            while cj < cov.len() && (cov[cj] as usize) < sp.idx {
                cj += 1;
            }
            if cov.get(cj).is_some_and(|&c| c as usize == sp.idx) {
                pending_psm.push_special::<EVEN>(sp, n, (cov_first + cj) as u32);
                if pending_psm.len() == N {
                    // SAFETY: indices come from the plan and lie inside the lattice.
                    unsafe { pending_psm.flush::<EVEN, FORCED, FUSED, true>(base, n, s, &pp) };
                }
            } else {
                pending.push_special::<EVEN>(sp, n, 0);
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
pub(crate) unsafe fn bulk_range<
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
