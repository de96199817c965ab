//! Partially saturated cells (Noble & Torczynski 1998; docs/model.md §4, Eqs. 21–23).
//!
//! A [`SolidCells`] lists the nodes a moving solid covers, each with its weight `B`
//! and the solid's velocity there. [`crate::Solver::step_with`] collides those nodes with
//!
//! `f_a* = f_a + (1 − B) Δ_a + B Ω_a^s`,
//! `Ω_a^s = f_ā − f_a + f_a^eq(ρ, v_b) − f_ā^eq(ρ, u)`,
//!
//! where `Δ_a` is the ordinary (BGK or TRT, Guo-forced) collision change, inside the one
//! fused stream-collide sweep, and writes back the momentum each node gave the fluid
//! through the solid term, `B Σ_a Ω_a^s e_a` ([`PlaneCells::exchange`]). The reaction
//! on the solid is its negative (Eq. 24). How `B` follows from the solid fraction, and
//! how several solids share a node, is the coupling's business: this crate knows
//! nothing of particles.

use crate::Real;

/// The covered nodes of one plane `z`, sorted by node index.
///
/// Filled by [`PlaneCells::push`] in increasing node order (each push is checked), so
/// that the coupling can fill the planes in parallel and the sweep read them directly.
#[derive(Clone, Debug, Default)]
pub struct PlaneCells {
    /// First node of the plane, its end, and the row length `nx`.
    first: usize,
    end: usize,
    nx: usize,
    idx: Vec<u32>,
    weight: Vec<Real>,
    velocity: Vec<[Real; 3]>,
    /// One entry per cell after a step (written by the sweep), empty before.
    pub(crate) exchange: Vec<[Real; 3]>,
    /// `row_start[y]`: the first cell of row `y`, for the rows up to the last cell's.
    row_start: Vec<u32>,
    /// First node after the last row opened in `row_start`.
    row_end: usize,
}

impl PlaneCells {
    pub(crate) fn new(dims: [usize; 3], z: usize) -> Self {
        let [nx, ny, _] = dims;
        let first = z * nx * ny;
        Self {
            first,
            end: first + nx * ny,
            nx,
            row_end: first,
            ..Self::default()
        }
    }

    /// Removes every cell (keeps the allocations).
    pub fn clear(&mut self) {
        self.idx.clear();
        self.weight.clear();
        self.velocity.clear();
        self.exchange.clear();
        self.row_start.clear();
        self.row_end = self.first;
    }

    /// Appends node `idx` (linear, x fastest) with weight `b ∈ [0, 1]` and solid velocity
    /// `v` (lattice units).
    ///
    /// # Panics
    /// If `idx` lies outside this plane or does not exceed the previous node, or `b` is
    /// outside `[0, 1]`.
    #[inline(always)]
    pub fn push(&mut self, idx: usize, b: Real, v: [Real; 3]) {
        self.extend_row(idx, 1, |_| (b, v));
    }

    /// Appends the consecutive nodes `first .. first + n` of one row, the cell of node
    /// `first + k` with the weight and velocity `cell(k)`, the order and range checked
    /// once for the run ([`PlaneCells::push`] is a run of one).
    ///
    /// # Panics
    /// As [`PlaneCells::push`], and if the run leaves the row of `first`.
    #[inline(always)]
    pub fn extend_row(
        &mut self,
        first: usize,
        n: usize,
        mut cell: impl FnMut(usize) -> (Real, [Real; 3]),
    ) {
        if n == 0 {
            return;
        }
        let last = first + n - 1;
        let after_last = match self.idx.last() {
            Some(&l) => (l as usize) < first,
            None => first >= self.first,
        };
        // The rows to open up to the row of `first`, whose end the run must not reach
        // (no division: rows open one by one, at most ny per plane in all).
        let (mut opened, mut row_end) = (0, self.row_end);
        while first >= row_end {
            opened += 1;
            row_end += self.nx;
        }
        if !(last < self.end && after_last && first >= self.first && last < row_end) {
            self.refuse(first, 0.0);
        }
        let at = self.idx.len() as u32;
        self.row_start.extend(std::iter::repeat_n(at, opened));
        self.row_end = row_end;
        self.idx.extend(first as u32..=last as u32);
        let len = self.weight.len();
        self.weight.reserve(n);
        self.velocity.reserve(n);
        let mut ok = true;
        {
            let w = &mut self.weight.spare_capacity_mut()[..n];
            let v = &mut self.velocity.spare_capacity_mut()[..n];
            for k in 0..n {
                let (b, vel) = cell(k);
                ok &= (0.0..=1.0).contains(&b);
                w[k].write(b);
                v[k].write(vel);
            }
        }
        // SAFETY: the `n` entries after `len` were all written just above (a panic in
        // `cell` leaves the lengths unchanged).
        unsafe {
            self.weight.set_len(len + n);
            self.velocity.set_len(len + n);
        }
        if !ok {
            let b = self.weight[self.weight.len() - n..]
                .iter()
                .copied()
                .find(|b| !(0.0..=1.0).contains(b))
                .unwrap_or(Real::NAN);
            self.refuse(first, b);
        }
        self.exchange.clear();
    }

    /// The panic of a [`PlaneCells::push`] that breaks the rules.
    #[cold]
    #[inline(never)]
    fn refuse(&self, idx: usize, b: Real) -> ! {
        if (0.0..=1.0).contains(&b) {
            panic!(
                "solid cell {idx}: solid cells must lie in their plane ({} .. {}), in increasing node order",
                self.first, self.end
            );
        }
        panic!("weight B = {b} outside [0, 1]");
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.idx.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.idx.is_empty()
    }

    /// Node indices.
    pub fn nodes(&self) -> &[u32] {
        &self.idx
    }

    /// Weights `B`.
    pub fn weights(&self) -> &[Real] {
        &self.weight
    }

    /// Solid velocities (lattice units).
    pub fn velocities(&self) -> &[[Real; 3]] {
        &self.velocity
    }

    /// The nodes, and the solid velocities to change in place (lattice units): a
    /// covering whose cells and weights stay, with its surfaces moving anew.
    pub fn nodes_and_velocities_mut(&mut self) -> (&[u32], &mut [[Real; 3]]) {
        (&self.idx, &mut self.velocity)
    }

    /// Momentum each cell gave the fluid through the solid term in the last step,
    /// `B Σ_a Ω_a^s e_a` (lattice units); zero for cells on non-fluid nodes. Empty
    /// until a step has been made with these cells.
    pub fn exchange(&self) -> &[[Real; 3]] {
        &self.exchange
    }

    /// Room for the exchange of every cell, for the sweep to write (it zeroes them all
    /// first); [`PlaneCells::exchange_written`] ends it.
    pub(crate) fn exchange_room(&mut self) -> *mut [Real; 3] {
        self.exchange.clear();
        self.exchange.reserve(self.idx.len());
        self.exchange.as_mut_ptr()
    }

    /// Marks the exchange of every cell as written.
    ///
    /// # Safety
    /// All `len()` entries from [`PlaneCells::exchange_room`]'s pointer must have been
    /// written since.
    pub(crate) unsafe fn exchange_written(&mut self) {
        // SAFETY: the caller's promise; the room was reserved for len() entries.
        unsafe { self.exchange.set_len(self.idx.len()) };
    }

    /// The first cell of row `y` and the nodes of its cells.
    pub(crate) fn row(&self, y: usize) -> (usize, &[u32]) {
        let n = self.idx.len();
        let a = self.row_start.get(y).map_or(n, |&a| a as usize);
        let b = self.row_start.get(y + 1).map_or(n, |&b| b as usize);
        (a, &self.idx[a..b])
    }

    pub(crate) fn weight_ptr(&self) -> *const Real {
        self.weight.as_ptr()
    }

    pub(crate) fn velocity_ptr(&self) -> *const [Real; 3] {
        self.velocity.as_ptr()
    }
}

/// The covered nodes of one time step on a lattice, plane by plane (z), each plane's
/// sorted by node index.
#[derive(Clone, Debug, Default)]
pub struct SolidCells {
    dims: [usize; 3],
    planes: Vec<PlaneCells>,
}

impl SolidCells {
    /// An empty list for a lattice of `dims` nodes.
    pub fn new(dims: [usize; 3]) -> Self {
        Self {
            dims,
            planes: (0..dims[2]).map(|z| PlaneCells::new(dims, z)).collect(),
        }
    }

    /// The lattice's dimensions.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Removes every cell (keeps the allocations).
    pub fn clear(&mut self) {
        for p in &mut self.planes {
            p.clear();
        }
    }

    /// Appends node `idx` (linear, x fastest) with weight `b ∈ [0, 1]` and solid velocity
    /// `v` (lattice units) to its plane. Nodes must come in increasing order per plane,
    /// each once.
    ///
    /// # Panics
    /// If `idx` lies outside the lattice or does not exceed the previous node of its
    /// plane, or `b` is outside `[0, 1]`.
    pub fn push(&mut self, idx: usize, b: Real, v: [Real; 3]) {
        let plane = idx / (self.dims[0] * self.dims[1]).max(1);
        assert!(plane < self.planes.len(), "solid cell outside the lattice");
        self.planes[plane].push(idx, b, v);
    }

    /// The planes, z in order.
    pub fn planes(&self) -> &[PlaneCells] {
        &self.planes
    }

    /// The planes, to fill in place (e.g. in parallel).
    pub fn planes_mut(&mut self) -> &mut [PlaneCells] {
        &mut self.planes
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.planes.iter().map(PlaneCells::len).sum()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.planes.iter().all(PlaneCells::is_empty)
    }

    /// Node indices, in increasing order.
    pub fn nodes(&self) -> impl Iterator<Item = u32> + '_ {
        self.planes.iter().flat_map(|p| p.idx.iter().copied())
    }

    /// Weights `B`, in node order.
    pub fn weights(&self) -> impl Iterator<Item = Real> + '_ {
        self.planes.iter().flat_map(|p| p.weight.iter().copied())
    }

    /// Solid velocities (lattice units), in node order.
    pub fn velocities(&self) -> impl Iterator<Item = [Real; 3]> + '_ {
        self.planes.iter().flat_map(|p| p.velocity.iter().copied())
    }

    /// Momentum each cell gave the fluid through the solid term in the last step
    /// ([`PlaneCells::exchange`]), in node order; empty until a step.
    pub fn exchange(&self) -> impl Iterator<Item = [Real; 3]> + '_ {
        self.planes.iter().flat_map(|p| p.exchange.iter().copied())
    }
}
