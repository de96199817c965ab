//! The gathered path: nodes whose populations come from and go to arbitrary indices
//! (the heads and tails of bulk runs, the special nodes), collided in bundles.

use super::*;

/// A node whose populations are gathered from, and scattered to, arbitrary indices:
/// the tails of bulk runs and the special nodes.
#[derive(Clone, Copy)]
pub(crate) struct Pending<'a> {
    pub(crate) load: [usize; Q],
    pub(crate) store: [usize; Q],
    pub(crate) special: Option<&'a Special>,
    /// Index into the plane's [`PlaneCells`] of a partially saturated node.
    pub(crate) slot: u32,
}

/// Up to `N` pending nodes, collided together as one bundle. The nodes are written in
/// place (a node's 38 indices are not built aside and copied in); the slots past
/// `len` hold earlier nodes until [`PendingBundle::flush`] fills them with the first.
pub(crate) struct PendingBundle<'a, const N: usize> {
    pub(crate) cells: [Pending<'a>; N],
    pub(crate) len: usize,
}

impl<'a, const N: usize> PendingBundle<'a, N> {
    pub(crate) fn new() -> Self {
        Self {
            cells: [Pending {
                load: [0; Q],
                store: [0; Q],
                special: None,
                slot: 0,
            }; N],
            len: 0,
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// Pushes bulk node `x` of the row the offsets belong to; `slot` is its solid cell
    /// (ignored by plain bundles).
    #[inline(always)]
    pub(crate) fn push_bulk(&mut self, load: &[isize; Q], store: &[isize; Q], x: usize, slot: u32) {
        let p = &mut self.cells[self.len];
        p.special = None;
        p.slot = slot;
        for a in 0..Q {
            p.load[a] = (load[a] + x as isize) as usize;
            p.store[a] = (store[a] + x as isize) as usize;
        }
        self.len += 1;
    }

    /// Pushes special node `sp` of an even (`EVEN`) or odd sweep of a lattice whose
    /// directions are `n` apart; `slot` is its solid cell (ignored by plain bundles).
    #[inline(always)]
    pub(crate) fn push_special<const EVEN: bool>(&mut self, sp: &'a Special, n: usize, slot: u32) {
        let p = &mut self.cells[self.len];
        p.special = Some(sp);
        p.slot = slot;
        for a in 0..Q {
            if EVEN {
                p.load[a] = a * n + sp.idx;
                p.store[a] = OPP[a] * n + sp.idx;
            } else {
                p.load[a] = OPP[a] * n + sp.nbr[OPP[a]];
                p.store[a] = a * n + sp.nbr[a];
            }
        }
        self.len += 1;
    }

    /// Gathers, collides and scatters the pending nodes (unused lanes repeat the first).
    #[inline(always)]
    pub(crate) unsafe fn flush<
        const EVEN: bool,
        const FORCED: bool,
        const FUSED: bool,
        const PSM: bool,
    >(
        &mut self,
        base: *mut Real,
        n: usize,
        s: &Sweep<'_>,
        psm: &PlanePsm,
    ) {
        if self.len == 0 {
            return;
        }
        // Unused lanes repeat the first node (their results are not stored).
        for l in self.len..N {
            self.cells[l] = self.cells[0];
        }
        let mut f = [Lanes::<N>::splat(0.0); Q];
        // SAFETY: all indices were computed from the plan and lie inside 19 n; the
        // locations of different nodes are disjoint (module documentation).
        unsafe {
            for a in 0..Q {
                for l in 0..N {
                    f[a].0[l] = *base.add(self.cells[l].load[a]);
                }
            }
            let m = if PSM {
                let (wp, vp) = (psm.weight, psm.velocity);
                let mut b = Lanes::<N>::splat(0.0);
                let mut v = [Lanes::<N>::splat(0.0); 3];
                for l in 0..N {
                    let c = &self.cells[l];
                    b.0[l] = *wp.add(c.slot as usize);
                    let vl = *vp.add(c.slot as usize);
                    for d in 0..3 {
                        v[d].0[l] = vl[d];
                    }
                }
                let (m, ex) = collide_psm::<N, FORCED, FUSED>(&mut f, &s.rates, s.force, b, v);
                for l in 0..self.len {
                    let slot = self.cells[l].slot as usize;
                    *psm.exchange.add(slot) = [ex[0].0[l], ex[1].0[l], ex[2].0[l]];
                }
                m
            } else {
                collide::<N, FORCED, FUSED>(&mut f, &s.rates, s.force)
            };
            for l in 0..self.len {
                let c = &self.cells[l];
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
        self.len = 0;
    }
}

/// `N` consecutive bulk nodes of a row, read and written in the lattice itself.
pub(crate) struct RowBundle<'a> {
    pub(crate) base: *mut Real,
    pub(crate) load: &'a [isize; Q],
    pub(crate) store: &'a [isize; Q],
    pub(crate) x: isize,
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
pub(crate) unsafe fn bundle<const N: usize, const FORCED: bool, const FUSED: bool>(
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
pub(crate) unsafe fn bundle_psm<const N: usize, const FORCED: bool, const FUSED: bool>(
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
