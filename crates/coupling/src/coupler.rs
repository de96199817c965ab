//! From particles to partially saturated cells and back to forces (PHYSICS.md §4).

use dem::Particles;
use dem::math::Vec3;
use lbm::{PlaneCells, SolidCells, Solver};
use rayon::prelude::*;

use crate::fraction::Sampler;
use crate::units::Units;

/// How the PSM weight `B` follows from the solid fraction `γ`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Weighting {
    /// `B = γ (τ − ½) / ((1 − γ) + (τ − ½))` (Noble & Torczynski 1998, Eq. 22).
    #[default]
    NobleTorczynski,
    /// `B = γ`.
    SolidFraction,
}

impl Weighting {
    /// `B(γ)` at relaxation time `tau`.
    pub fn weight(self, gamma: f64, tau: f64) -> f64 {
        match self {
            Weighting::NobleTorczynski => {
                let t = tau - 0.5;
                gamma * t / ((1.0 - gamma) + t)
            }
            Weighting::SolidFraction => gamma,
        }
    }
}

/// Where in a covered cell the particle's rigid motion is taken: the point `x` of the
/// surface velocity `v + ω × (x − x_p)` given to the cell, and of the arm `x − x_p` of
/// the cell's share of the torque (the two kept the same, so the power the particle
/// gives the cells is `F · v + T · ω`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SurfacePoint {
    /// The node (cell centre), Eq. 25 as written.
    #[default]
    Node,
    /// The centroid of the cell's covered part, from `γ` and the outward normal as for
    /// a slab of the cell: `x_n − n (1 − γ) Δx / 2` (the node where `γ = 1`). The mean
    /// of the rigid motion over the covered part; halves the torque error of a
    /// spinning sphere (docs/validation.md).
    Centroid,
}

impl SurfacePoint {
    /// The arm `x − x_p` of a cell whose node is at arm `node` and whose solid
    /// fraction (own share) is `gamma`.
    #[inline(always)]
    pub fn arm(self, node: [f64; 3], gamma: f64) -> [f64; 3] {
        match self {
            SurfacePoint::Node => node,
            SurfacePoint::Centroid if gamma < 1.0 => {
                let r2 = node[0] * node[0] + node[1] * node[1] + node[2] * node[2];
                if r2 == 0.0 {
                    return node;
                }
                let k = 1.0 - 0.5 * (1.0 - gamma) / r2.sqrt();
                node.map(|x| x * k)
            }
            SurfacePoint::Centroid => node,
        }
    }
}

/// Settings of the coupling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CouplerParams {
    /// `B(γ)`.
    pub weighting: Weighting,
    /// The point of a cell whose rigid-body velocity the cell is given.
    pub surface_point: SurfacePoint,
    /// Sub-cell refinement levels of the solid fraction ([`crate::cell_fraction`]); 1 by
    /// default (docs/validation.md: accuracy and cost per depth).
    pub depth: u32,
    /// Which lattice axes are periodic (particles are wrapped onto them).
    pub periodic: [bool; 3],
    /// SI position of the centre of node (0, 0, 0) (m).
    pub origin: [f64; 3],
}

impl Default for CouplerParams {
    fn default() -> Self {
        Self {
            weighting: Weighting::default(),
            surface_point: SurfacePoint::default(),
            depth: 1,
            periodic: [true; 3],
            origin: [0.0; 3],
        }
    }
}

/// A particle of a plane's bin, with the constants its cells need.
#[derive(Clone, Copy, Debug)]
struct Slot {
    /// Centre (lattice units).
    c: [f64; 3],
    sampler: Sampler,
    /// Velocity and `ω Δt` (lattice units): the surface velocity at arm `a` is
    /// `u + w × a`.
    u: [f64; 3],
    w: [f64; 3],
}

/// A particle's x-interval `lo ..= hi` (wrapped) on one row of a plane.
#[derive(Clone, Copy, Debug, Default)]
struct Piece {
    row: u32,
    slot: u32,
    lo: u32,
    hi: u32,
    /// Unwrapped x of node `idx` of the row: `idx + x0`.
    x0: i64,
    dy: f64,
    dz: f64,
}

impl Piece {
    /// `x_n − x_p` of node `idx` (lattice units, unwrapped).
    #[inline(always)]
    fn arm(&self, idx: u32, cx: f64) -> [f64; 3] {
        [(idx as i64 + self.x0) as f64 - cx, self.dy, self.dz]
    }
}

/// Marks an owner that is a list of shares rather than one piece.
const SHARED: u32 = 1 << 31;

/// The covered cells of one plane z, and the particles that cover them.
#[derive(Clone, Debug, Default)]
struct Plane {
    /// Particles overlapping the plane (index, unwrapped plane index), in index order.
    bin: Vec<(u32, i64)>,
    slots: Vec<Slot>,
    pieces: Vec<Piece>,
    /// Buffers of the sort of the pieces by row.
    sorted: Vec<Piece>,
    row_count: Vec<u32>,
    /// Per covered cell (in the order of the lattice's plane cells): its solid fraction
    /// `γ` (capped at 1), and its owner — the index of the one piece that covers it, or
    /// `SHARED | k` for the `k`-th shared cell, whose shares `(piece, γ_i / Σ γ, γ_i)`
    /// are `shared[shared_end[k − 1] .. shared_end[k]]`.
    cover: Vec<(f64, u32)>,
    shared: Vec<(u32, f64, f64)>,
    shared_end: Vec<u32>,
    /// Entries `(x, piece, γ)` of a row's overlapping pieces, to be merged.
    scratch: Vec<(u32, u32, f64)>,
    /// γ of the cells of a row one piece covers.
    gammas: Vec<f64>,
    /// Force and torque on each particle of the bin from this plane (lattice units).
    partial: Vec<(Vec3, Vec3)>,
}

/// What every plane's mapping shares.
struct MapContext {
    dims: [i64; 3],
    periodic: [bool; 3],
    tau: f64,
    weighting: Weighting,
    point: SurfacePoint,
}

/// Covering a plane: the particles, and the constants of the mapping.
struct Fill<'a> {
    particles: &'a Particles,
    units: Units,
    origin: [f64; 3],
    depth: u32,
    context: MapContext,
}

impl Fill<'_> {
    /// Covers plane `kz` with the particles of its bin into `out`.
    fn plane(&self, kz: usize, plane: &mut Plane, out: &mut PlaneCells) {
        let (p, dx, dt) = (self.particles, self.units.dx, self.units.dt);
        plane.slots.clear();
        for &(i, _) in &plane.bin {
            let i = i as usize;
            let c = lattice_position(&p.position[i], self.origin, dx);
            let (u, w) = (p.velocity[i], p.angular_velocity[i]);
            plane.slots.push(Slot {
                c,
                sampler: Sampler::new(p.radius[i] / dx, self.depth),
                u: [0, 1, 2].map(|d| u[d] * dt / dx),
                w: [0, 1, 2].map(|d| w[d] * dt),
            });
        }
        plane.map(kz, out, &self.context);
    }
}

impl Plane {
    /// Covers plane `kz` with the particles of its bin into `out` (the lattice's cells
    /// of the plane): each particle's x-interval on each row; then row by row in x
    /// order, so that the cells come out sorted with no sort of the plane. A cell one
    /// particle covers (most) is written at once; where intervals overlap, the few
    /// entries of the row are merged.
    fn map(&mut self, kz: usize, out: &mut PlaneCells, cx: &MapContext) {
        let dims = cx.dims;
        out.clear();
        self.cover.clear();
        self.shared.clear();
        self.shared_end.clear();
        self.pieces.clear();
        for (slot, (&(_, k), s)) in self.bin.iter().zip(&self.slots).enumerate() {
            let c = s.c;
            // A cell can be covered only if its centre lies within the sampler's reach.
            let reach2 = s.sampler.reach2();
            let dz = k as f64 - c[2];
            if dz * dz >= reach2 {
                continue;
            }
            let ry = (reach2 - dz * dz).sqrt();
            for j in ceil_i64(c[1] - ry)..=floor_i64(c[1] + ry) {
                let Some(jy) = wrap(j, dims[1], cx.periodic[1]) else {
                    continue;
                };
                let dy = j as f64 - c[1];
                let syz = dz * dz + dy * dy;
                if syz >= reach2 {
                    continue;
                }
                let rx = (reach2 - syz).sqrt();
                let (lo, hi) = (ceil_i64(c[0] - rx), floor_i64(c[0] + rx));
                let base = dims[0] * (jy + dims[1] * kz as i64);
                let mut push = |lo: i64, hi: i64, shift: i64| {
                    if lo <= hi {
                        self.pieces.push(Piece {
                            row: jy as u32,
                            slot: slot as u32,
                            lo: lo as u32,
                            hi: hi as u32,
                            x0: shift - base,
                            dy,
                            dz,
                        });
                    }
                };
                if cx.periodic[0] {
                    // Pieces of [lo, hi] in each period, in lattice coordinates.
                    let mut a = lo;
                    while a <= hi {
                        let shift = match a {
                            a if (0..dims[0]).contains(&a) => 0,
                            a => a.div_euclid(dims[0]) * dims[0],
                        };
                        let b = hi.min(shift + dims[0] - 1);
                        push(a - shift, b - shift, shift);
                        a = b + 1;
                    }
                } else {
                    push(lo.max(0), hi.min(dims[0] - 1), 0);
                }
            }
        }
        // Pieces by row (a counting sort: they come per particle, row by row), then by
        // x and particle within a row (an insertion sort of the row's few).
        let ny = dims[1] as usize;
        self.row_count.clear();
        self.row_count.resize(ny + 1, 0);
        for q in &self.pieces {
            self.row_count[q.row as usize + 1] += 1;
        }
        for y in 0..ny {
            self.row_count[y + 1] += self.row_count[y];
        }
        self.sorted.clear();
        self.sorted.resize(
            self.pieces.len(),
            self.pieces.first().copied().unwrap_or_default(),
        );
        for q in &self.pieces {
            let at = &mut self.row_count[q.row as usize];
            self.sorted[*at as usize] = *q;
            *at += 1;
        }
        std::mem::swap(&mut self.pieces, &mut self.sorted);
        // Now row_count[y] is the end of row y's pieces.
        let mut start = 0;
        for y in 0..ny {
            let end = self.row_count[y] as usize;
            let row = &mut self.pieces[start..end];
            for i in 1..row.len() {
                let mut j = i;
                while j > 0 && (row[j - 1].lo, row[j - 1].slot) > (row[j].lo, row[j].slot) {
                    row.swap(j - 1, j);
                    j -= 1;
                }
            }
            start = end;
        }
        let full = cx.weighting.weight(1.0, cx.tau);
        let mut g = 0;
        while g < self.pieces.len() {
            // The run g..h of pieces on one row whose intervals overlap.
            let (row, mut hi) = (self.pieces[g].row, self.pieces[g].hi);
            let mut h = g + 1;
            while h < self.pieces.len() && self.pieces[h].row == row && self.pieces[h].lo <= hi {
                hi = hi.max(self.pieces[h].hi);
                h += 1;
            }
            let base = (dims[0] as u32) * (row + dims[1] as u32 * kz as u32);
            if h == g + 1 {
                let q = self.pieces[g];
                let s = &self.slots[q.slot as usize];
                let (first, last) = (base + q.lo, base + q.hi);
                // The cells wholly inside need no sampling: the nodes idx with
                // |idx + x0 − cx| ≤ w, clipped to the piece.
                let w2 = s.sampler.inside2() - q.dy * q.dy - q.dz * q.dz;
                let (a, b) = if w2 > 0.0 {
                    let w = w2.sqrt();
                    let a = (ceil_i64(s.c[0] - w) - q.x0).max(first as i64);
                    let b = (floor_i64(s.c[0] + w) - q.x0).min(last as i64);
                    if a <= b {
                        (a as u32, b as u32 + 1)
                    } else {
                        (first, first)
                    }
                } else {
                    (first, first)
                };
                // γ of the row's cells: sampled at the ends, 1 inside; each run of
                // covered cells (for a sphere, the one run the row meets) goes in at
                // once.
                let gammas = &mut self.gammas;
                let on = s.sampler.row(q.dy, q.dz);
                let at = |idx: u32| s.sampler.fraction_on(&on, q.arm(idx, s.c[0])[0]);
                gammas.clear();
                gammas.extend((first..a).map(at));
                gammas.resize(gammas.len() + (b - a) as usize, 1.0);
                gammas.extend((b.max(first)..last + 1).map(at));
                let covered = |x: f64| x > 0.0;
                let mut lo = 0;
                while lo < gammas.len() {
                    if !covered(gammas[lo]) {
                        lo += 1;
                        continue;
                    }
                    let hi = gammas[lo..]
                        .iter()
                        .position(|&x| !covered(x))
                        .map_or(gammas.len(), |m| lo + m);
                    let run = &gammas[lo..hi];
                    let start = first + lo as u32;
                    out.extend_row(start as usize, run.len(), |k| {
                        let (gamma, arm) = (run[k], q.arm(start + k as u32, s.c[0]));
                        if gamma == 1.0 {
                            (full, s.velocity(arm))
                        } else {
                            let w = cx.weighting.weight(gamma, cx.tau);
                            (w, s.velocity(cx.point.arm(arm, gamma)))
                        }
                    });
                    self.cover.extend(run.iter().map(|&x| (x, g as u32)));
                    lo = hi;
                }
            } else {
                self.merge(g..h, base, out, cx);
            }
            g = h;
        }
    }

    /// The cells of the overlapping pieces `run` of one row (whose first node is
    /// `base`): entries sorted by node, then by piece; a cell of several particles gets
    /// `γ = min(Σ γ_i, 1)` and the share-weighted surface velocity.
    fn merge(
        &mut self,
        run: std::ops::Range<usize>,
        base: u32,
        out: &mut PlaneCells,
        cx: &MapContext,
    ) {
        self.scratch.clear();
        for q in run {
            let piece = &self.pieces[q];
            let s = &self.slots[piece.slot as usize];
            for idx in base + piece.lo..=base + piece.hi {
                let gamma = s.sampler.fraction(piece.arm(idx, s.c[0]));
                if gamma > 0.0 {
                    self.scratch.push((idx, q as u32, gamma));
                }
            }
        }
        // Runs sorted by node, one per piece in piece order: a stable sort by node
        // merges them and keeps the pieces in order within a node.
        self.scratch.sort_by_key(|e| e.0);
        let e = &self.scratch;
        let mut k = 0;
        while k < e.len() {
            let idx = e[k].0;
            let mut end = k + 1;
            while end < e.len() && e[end].0 == idx {
                end += 1;
            }
            let velocity = |&(idx, q, gamma): &(u32, u32, f64)| {
                let piece = &self.pieces[q as usize];
                let s = &self.slots[piece.slot as usize];
                s.velocity(cx.point.arm(piece.arm(idx, s.c[0]), gamma))
            };
            if end == k + 1 {
                let gamma = e[k].2;
                out.push(
                    idx as usize,
                    cx.weighting.weight(gamma, cx.tau),
                    velocity(&e[k]),
                );
                self.cover.push((gamma, e[k].1));
            } else {
                let (mut sum, mut v) = (0.0, [0.0; 3]);
                for entry in &e[k..end] {
                    let vs = velocity(entry);
                    for d in 0..3 {
                        v[d] += entry.2 * vs[d];
                    }
                    sum += entry.2;
                }
                let inv = 1.0 / sum;
                self.shared.extend(
                    e[k..end]
                        .iter()
                        .map(|entry| (entry.1, entry.2 * inv, entry.2)),
                );
                let gamma = sum.min(1.0);
                out.push(
                    idx as usize,
                    cx.weighting.weight(gamma, cx.tau),
                    v.map(|x| x / sum),
                );
                self.cover
                    .push((gamma, SHARED | self.shared_end.len() as u32));
                self.shared_end.push(self.shared.len() as u32);
            }
            k = end;
        }
    }

    /// Force and torque on each particle of the bin from this plane's cells, whose
    /// exchange the lattice step left in `cells` (lattice units): `−share · exchange`
    /// and the arm's cross product with it, summed in cell order.
    fn forces(&mut self, cells: &PlaneCells, point: SurfacePoint) {
        self.partial.clear();
        self.partial
            .resize(self.slots.len(), (Vec3::zeros(), Vec3::zeros()));
        let (nodes, exchange) = (cells.nodes(), cells.exchange());
        let mut k = 0;
        while k < self.cover.len() {
            let owner = self.cover[k].1;
            if owner & SHARED == 0 && point == SurfacePoint::Node {
                // The run of cells of one piece (one row of one particle): with the
                // arm (x_k, dy, dz), Σ arm × f needs only Σ f and Σ x_k f.
                let piece = &self.pieces[owner as usize];
                let x0 = piece.x0 as f64 - self.slots[piece.slot as usize].c[0];
                let (mut sum, mut xy, mut xz) = ([0.0f64; 3], 0.0, 0.0);
                while k < self.cover.len() && self.cover[k].1 == owner {
                    let (e, x) = (exchange[k], nodes[k] as f64 + x0);
                    for d in 0..3 {
                        sum[d] -= e[d];
                    }
                    xy -= x * e[1];
                    xz -= x * e[2];
                    k += 1;
                }
                let (dy, dz) = (piece.dy, piece.dz);
                let part = &mut self.partial[piece.slot as usize];
                part.0 += Vec3::from(sum);
                part.1 += Vec3::new(
                    dy * sum[2] - dz * sum[1],
                    dz * sum[0] - xz,
                    xy - dy * sum[0],
                );
                continue;
            }
            let (idx, ex, gamma) = (nodes[k], exchange[k], self.cover[k].0);
            let mut add = |q: u32, f: [f64; 3], gamma: f64| {
                let piece = &self.pieces[q as usize];
                let node = piece.arm(idx, self.slots[piece.slot as usize].c[0]);
                let arm = point.arm(node, gamma);
                let (f, arm) = (Vec3::from(f), Vec3::from(arm));
                let part = &mut self.partial[piece.slot as usize];
                part.0 += f;
                part.1 += arm.cross(&f);
            };
            if owner & SHARED == 0 {
                add(owner, ex.map(|x| -x), gamma);
            } else {
                let j = (owner & !SHARED) as usize;
                let start = if j == 0 {
                    0
                } else {
                    self.shared_end[j - 1] as usize
                };
                for &(q, share, gamma) in &self.shared[start..self.shared_end[j] as usize] {
                    add(q, ex.map(|x| x * -share), gamma);
                }
            }
            k += 1;
        }
    }
}

impl Slot {
    /// The surface velocity at arm `a` (lattice units).
    #[inline(always)]
    fn velocity(&self, a: [f64; 3]) -> [f64; 3] {
        let (u, w) = (self.u, self.w);
        [
            u[0] + w[1] * a[2] - w[2] * a[1],
            u[1] + w[2] * a[0] - w[0] * a[2],
            u[2] + w[0] * a[1] - w[1] * a[0],
        ]
    }
}

/// Maps particles onto a lattice as partially saturated cells and reduces the
/// momentum exchange of a step back to a force and a torque per particle.
///
/// Both directions work plane by plane (z), in parallel, straight into the lattice's
/// plane cells, with buffers kept between steps; every sum runs in a fixed order (cells,
/// then particles by index, then planes in order), so the results do not depend on the
/// thread count.
#[derive(Clone, Debug)]
pub struct Coupler {
    dims: [usize; 3],
    units: Units,
    tau: f64,
    params: CouplerParams,
    cells: SolidCells,
    planes: Vec<Plane>,
}

impl Coupler {
    /// A coupler for a lattice of `dims` nodes with `units`, at relaxation time `tau`.
    pub fn new(dims: [usize; 3], units: Units, tau: f64, params: CouplerParams) -> Self {
        Self {
            dims,
            units,
            tau,
            params,
            cells: SolidCells::new(dims),
            planes: vec![Plane::default(); dims[2]],
        }
    }

    /// The settings.
    pub fn params(&self) -> &CouplerParams {
        &self.params
    }

    /// The unit conversion.
    pub fn units(&self) -> &Units {
        &self.units
    }

    /// The covered cells of the last [`Coupler::map`].
    pub fn cells(&self) -> &SolidCells {
        &self.cells
    }

    /// The covered cells, for the lattice step.
    pub fn cells_mut(&mut self) -> &mut SolidCells {
        &mut self.cells
    }

    /// Solid fraction `γ` of each covered cell (capped at 1), in the order of
    /// [`Coupler::cells`].
    pub fn solid_fractions(&self) -> impl Iterator<Item = f64> + '_ {
        self.planes.iter().flat_map(|p| p.cover.iter().map(|c| c.0))
    }

    /// The lattice position (node units) of an SI point.
    pub fn to_lattice(&self, x: &Vec3) -> [f64; 3] {
        lattice_position(x, self.params.origin, self.units.dx)
    }

    /// Covers the lattice with `particles`: the solid fraction of every cell they
    /// overlap, shared by several particles where they meet (the sum capped at 1, each
    /// particle's share `γ_i / Σ γ`), the weight `B`, and the share-weighted surface
    /// velocity `v_p + ω_p × (x − x_p)`.
    pub fn map(&mut self, particles: &Particles) {
        let fill = self.bin(particles);
        self.planes
            .par_iter_mut()
            .zip(self.cells.planes_mut())
            .enumerate()
            .for_each(|(kz, (plane, out))| fill.plane(kz, plane, out));
    }

    /// Hydrodynamic force and torque on each of `n` particles (SI) from the exchange of
    /// the last lattice step (Eqs. 24–25): `F = −Σ_cells share · B Σ_a Ω_a^s e_a`,
    /// `T = −Σ (x − x_p) × share · B Σ_a Ω_a^s e_a` (`x` the node, or the cell's
    /// [`SurfacePoint`]), each converted with
    /// `ρ₀ Δx⁴/Δt²` (force) and `ρ₀ Δx⁵/Δt²` (torque). Summed per plane in cell
    /// order, then over planes in order: the same for any thread count.
    pub fn forces(&mut self, n: usize, force: &mut Vec<Vec3>, torque: &mut Vec<Vec3>) {
        let point = self.params.surface_point;
        self.planes
            .par_iter_mut()
            .zip(self.cells.planes())
            .for_each(|(plane, cells)| plane.forces(cells, point));
        self.reduce(n, force, torque);
    }

    /// One lattice step coupled with `particles`: [`Coupler::map`], then
    /// [`lbm::Solver::step_with`] on the cells, then [`Coupler::forces`] of the
    /// first `n` particles — the same values, bit for bit — in one parallel pass over
    /// the planes, each plane covered just before it is swept and its force reduced
    /// just after, while its cells are in cache.
    pub fn step(
        &mut self,
        solver: &mut Solver,
        particles: &Particles,
        n: usize,
        force: &mut Vec<Vec3>,
        torque: &mut Vec<Vec3>,
    ) {
        let fill = self.bin(particles);
        let point = self.params.surface_point;
        solver.step_with_planes(
            &mut self.cells,
            &mut self.planes,
            |kz, plane, out| fill.plane(kz, plane, out),
            |_, plane, cells| plane.forces(cells, point),
        );
        self.reduce(n, force, torque);
    }

    /// Bins the particles by the planes they overlap (|z − c| < r + 1 bounds every
    /// covered cell, see `Plane::map`), in index order; returns what covering a plane
    /// needs.
    fn bin<'a>(&mut self, particles: &'a Particles) -> Fill<'a> {
        let dims = self.dims.map(|n| n as i64);
        let (dx, origin) = (self.units.dx, self.params.origin);
        for plane in &mut self.planes {
            plane.bin.clear();
        }
        for p in 0..particles.len() {
            let c = lattice_position(&particles.position[p], origin, dx);
            let r = particles.radius[p] / dx;
            for k in ceil_i64(c[2] - r - 1.0)..=floor_i64(c[2] + r + 1.0) {
                if let Some(kz) = wrap(k, dims[2], self.params.periodic[2]) {
                    self.planes[kz as usize].bin.push((p as u32, k));
                }
            }
        }
        Fill {
            particles,
            units: self.units,
            origin,
            depth: self.params.depth,
            context: MapContext {
                dims,
                periodic: self.params.periodic,
                tau: self.tau,
                weighting: self.params.weighting,
                point: self.params.surface_point,
            },
        }
    }

    /// Sums the planes' partial forces and torques per particle, planes in order, and
    /// converts them to SI.
    fn reduce(&self, n: usize, force: &mut Vec<Vec3>, torque: &mut Vec<Vec3>) {
        force.clear();
        force.resize(n, Vec3::zeros());
        torque.clear();
        torque.resize(n, Vec3::zeros());
        for plane in &self.planes {
            for (&(p, _), (f, t)) in plane.bin.iter().zip(&plane.partial) {
                force[p as usize] += f;
                torque[p as usize] += t;
            }
        }
        let fs = self.units.force_to_si(1.0);
        let ts = self.units.torque_to_si(1.0);
        for f in force.iter_mut() {
            *f *= fs;
        }
        for t in torque.iter_mut() {
            *t *= ts;
        }
    }

    /// The solid fraction of every node (x fastest), 0 where no particle is.
    pub fn solid_fraction_field(&self) -> Vec<f64> {
        let [nx, ny, nz] = self.dims;
        let mut out = vec![0.0; nx * ny * nz];
        for (plane, cells) in self.planes.iter().zip(self.cells.planes()) {
            for (&node, &(g, _)) in cells.nodes().iter().zip(&plane.cover) {
                out[node as usize] = g;
            }
        }
        out
    }
}

/// Node coordinates of the SI point `x` on a lattice of spacing `dx` whose node
/// (0, 0, 0) is at `origin`.
fn lattice_position(x: &Vec3, origin: [f64; 3], dx: f64) -> [f64; 3] {
    [0, 1, 2].map(|d| (x[d] - origin[d]) / dx)
}

/// Index `i` on an axis of `n` nodes: wrapped if periodic, `None` outside otherwise.
fn wrap(i: i64, n: i64, periodic: bool) -> Option<i64> {
    if (0..n).contains(&i) {
        Some(i)
    } else if periodic {
        Some(i.rem_euclid(n))
    } else {
        None
    }
}

/// `⌈x⌉` as an integer, for |x| < 2⁶³ (NaN gives 0, as `x.ceil() as i64` does) —
/// by the integer conversion instead of a call to `ceil` on processors whose baseline
/// lacks a rounding instruction.
#[inline(always)]
fn ceil_i64(x: f64) -> i64 {
    let t = x as i64;
    t + ((t as f64) < x) as i64
}

/// `⌊x⌋` as an integer, as [`ceil_i64`].
#[inline(always)]
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t - ((t as f64) > x) as i64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fraction::cell_fraction;

    const LATTICE_UNITS: Units = Units {
        dx: 1.0,
        dt: 1.0,
        rho: 1.0,
    };

    /// The lattice of [`seam_spheres`] and [`swirling_solver`] is `SEAM_N`³.
    const SEAM_N: usize = 16;

    /// Moving, spinning spheres that overlap one another and cross the periodic seams.
    fn seam_spheres() -> Particles {
        let mut p = Particles::new();
        for (x, r) in [
            ([0.2, 8.0, 8.3], 3.0),
            ([5.9, 8.1, 8.0], 3.0),
            ([9.6, 15.7, 0.4], 2.4),
            ([11.0, 4.5, 12.2], 3.7),
        ] {
            let id = p.add(Vec3::new(x[0], x[1], x[2]), r, 1.0, 0);
            let i = p.index_of(id).unwrap();
            p.velocity[i] = Vec3::new(0.01, -0.02 * x[1] / 16.0, 0.005);
            p.angular_velocity[i] = Vec3::new(0.001, 0.002, -0.003 * r / 3.0);
        }
        p
    }

    /// A TRT solver (τ = 0.8) on the `SEAM_N`³ periodic lattice with a swirling
    /// initial flow and the body force `force`.
    fn swirling_solver(force: [f64; 3]) -> lbm::Solver {
        let params = lbm::Params {
            tau: 0.8,
            collision: lbm::Collision::TRT,
            force,
        };
        let n = SEAM_N;
        let mut solver = lbm::Solver::new(lbm::Geometry::new(n, n, n), params).unwrap();
        solver.initialize(|x, y, z| {
            let s = (x * 7 + y * 3 + z * 5) as f64;
            (
                1.0,
                [0.01 * (0.3 * s).sin(), 0.02 * (0.11 * s).cos(), -0.004],
            )
        });
        solver
    }

    #[test]
    fn integer_ceil_and_floor_agree_with_the_library() {
        let xs = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999_999,
            -2.000_000_001,
            1e15 + 0.5,
        ];
        for x in xs
            .into_iter()
            .chain((0..2000).map(|k| (k as f64 - 1000.0) * 0.0137))
        {
            assert_eq!(ceil_i64(x), x.ceil() as i64, "{x}");
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
        assert_eq!((ceil_i64(f64::NAN), floor_i64(f64::NAN)), (0, 0));
    }

    #[test]
    fn weights_follow_eq_22() {
        let w = Weighting::NobleTorczynski;
        assert_eq!(w.weight(0.0, 0.8), 0.0);
        assert!((w.weight(1.0, 0.8) - 1.0).abs() < 1e-15);
        // τ = 1: B = γ/2 / (1.5 − γ).
        assert!((w.weight(0.5, 1.0) - 0.25).abs() < 1e-15);
        assert_eq!(Weighting::SolidFraction.weight(0.3, 0.7), 0.3);
    }

    #[test]
    fn the_centroid_point_is_the_covered_part_s_centroid_for_a_face_parallel_cut() {
        // A sphere so large that its surface is a plane x = R across the cell: the
        // covered part of the cell of node (R + s, 0, 0) is a slab, whose centroid a
        // midpoint rule over the cell finds.
        let r = 1e4;
        for s in [-0.45, -0.2, 0.0, 0.13, 0.4] {
            let m = 200;
            let (mut vol, mut moment) = (0.0, 0.0);
            for i in 0..m {
                let x = r + s - 0.5 + (i as f64 + 0.5) / m as f64;
                if x < r {
                    vol += 1.0 / m as f64;
                    moment += x / m as f64;
                }
            }
            let arm = SurfacePoint::Centroid.arm([r + s, 0.0, 0.0], vol);
            assert!(
                (arm[0] - moment / vol).abs() < 1e-9,
                "s = {s}: {arm:?} vs {}",
                moment / vol
            );
            assert_eq!(
                SurfacePoint::Node.arm([r + s, 0.0, 0.0], vol),
                [r + s, 0.0, 0.0]
            );
        }
        assert_eq!(
            SurfacePoint::Centroid.arm([0.3, 0.2, 0.1], 1.0),
            [0.3, 0.2, 0.1]
        );
    }

    #[test]
    fn pruned_cell_ranges_lose_no_covered_cell() {
        let units = LATTICE_UNITS;
        for (r, c, depth) in [(3.3, [9.71, 10.13, 10.52], 0), (5.0, [10.5, 9.9, 10.02], 2)] {
            let mut p = Particles::new();
            p.add(Vec3::new(c[0], c[1], c[2]), r, 1.0, 0);
            let params = CouplerParams {
                depth,
                ..CouplerParams::default()
            };
            let mut cp = Coupler::new([24, 24, 24], units, 0.8, params);
            cp.map(&p);
            let mapped: f64 = cp.solid_fractions().sum();
            // Brute force over a generous box.
            let mut brute = 0.0;
            let mut count = 0;
            for k in 0..24 {
                for j in 0..24 {
                    for i in 0..24 {
                        let g = cell_fraction(
                            [i as f64 - c[0], j as f64 - c[1], k as f64 - c[2]],
                            1.0,
                            r,
                            depth,
                        );
                        brute += g;
                        count += usize::from(g > 0.0);
                    }
                }
            }
            assert_eq!(cp.cells().len(), count);
            assert!((mapped - brute).abs() < 1e-9, "{mapped} vs {brute}");
        }
    }

    #[test]
    fn overlapping_particles_share_cells_and_wrap_periodically() {
        let units = LATTICE_UNITS;
        let mut p = Particles::new();
        // Two touching spheres of radius 3 near the x seam of a 16³ periodic lattice.
        p.add(Vec3::new(0.2, 8.0, 8.0), 3.0, 1.0, 0);
        p.add(Vec3::new(5.9, 8.0, 8.0), 3.0, 1.0, 0);
        let mut c = Coupler::new([16, 16, 16], units, 0.8, CouplerParams::default());
        c.map(&p);
        let total: f64 = c.solid_fractions().sum();
        let exact = 2.0 * 4.0 / 3.0 * std::f64::consts::PI * 27.0;
        // The overlap region of the two spheres is capped (each cell at most 1).
        assert!(total <= exact * (1.0 + 2e-3), "{total} vs {exact}");
        assert!(total > exact * 0.99);
        assert!(c.solid_fractions().all(|g| g > 0.0 && g <= 1.0));
        // The first sphere wraps to x = 13..15.
        let [nx, ny, _] = [16usize, 16, 16];
        let wrapped = c.cells().nodes().any(|n| n as usize % nx == 15);
        assert!(wrapped);
        // Nodes are sorted and unique.
        let nodes: Vec<u32> = c.cells().nodes().collect();
        assert!(nodes.windows(2).all(|w| w[0] < w[1]));
        let _ = ny;
    }

    #[test]
    fn forces_and_torques_are_the_share_weighted_sums_over_the_cells() {
        // Eqs. 24–25 summed cell by cell from scratch — each particle's share γ_i / Σγ
        // of a cell, the arm to the nearest periodic image — against the coupler's
        // reduction (by runs of a row, at the node), for overlapping spheres across
        // the seams, after a real lattice step.
        let units = LATTICE_UNITS;
        let n = SEAM_N;
        let p = seam_spheres();
        let mut solver = swirling_solver([0.0; 3]);
        let mut c = Coupler::new([n; 3], units, 0.8, CouplerParams::default());
        c.map(&p);
        solver.step_with(c.cells_mut());
        let (mut f, mut t) = (Vec::new(), Vec::new());
        c.forces(p.len(), &mut f, &mut t);

        let wrap = |d: f64| d - n as f64 * (d / n as f64).round();
        let (mut fr, mut tr) = (vec![Vec3::zeros(); p.len()], vec![Vec3::zeros(); p.len()]);
        for (idx, ex) in c.cells().nodes().zip(c.cells().exchange()) {
            let node = [
                idx as usize % n,
                idx as usize / n % n,
                idx as usize / (n * n),
            ];
            let arms: Vec<[f64; 3]> = (0..p.len())
                .map(|i| [0, 1, 2].map(|d| wrap(node[d] as f64 - p.position[i][d])))
                .collect();
            let gammas: Vec<f64> = (0..p.len())
                .map(|i| cell_fraction(arms[i], 1.0, p.radius[i], 1))
                .collect();
            let sum: f64 = gammas.iter().sum();
            for i in 0..p.len() {
                let fi = Vec3::from(ex) * (-gammas[i] / sum);
                fr[i] += fi;
                tr[i] += Vec3::from(arms[i]).cross(&fi);
            }
        }
        let scale = tr.iter().chain(&fr).map(|v| v.norm()).fold(0.0, f64::max);
        assert!(scale > 0.0);
        for i in 0..p.len() {
            assert!(
                (f[i] - fr[i]).norm() < 1e-12 * scale,
                "force {i}: {} vs {}",
                f[i],
                fr[i]
            );
            assert!(
                (t[i] - tr[i]).norm() < 1e-12 * scale,
                "torque {i}: {} vs {}",
                t[i],
                tr[i]
            );
        }
    }

    #[test]
    fn the_fused_step_is_map_step_and_forces_bit_for_bit() {
        // Coupler::step (one pass, on 2 threads) against map, step_with and forces
        // one after the other (1 thread), over two steps with the particles moved in
        // between: the same populations, cells and forces to the last bit.
        let units = LATTICE_UNITS;
        let n = SEAM_N;
        let mut p = seam_spheres();
        let solver = || swirling_solver([1e-5, 0.0, 0.0]);
        let pool = |k| {
            std::sync::Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(k)
                    .build()
                    .unwrap(),
            )
        };
        let (mut a, mut b) = (solver().with_pool(pool(1)), solver().with_pool(pool(2)));
        let (mut ca, mut cb) = (
            Coupler::new([n; 3], units, 0.8, CouplerParams::default()),
            Coupler::new([n; 3], units, 0.8, CouplerParams::default()),
        );
        let (mut fa, mut ta, mut fb, mut tb) = (vec![], vec![], vec![], vec![]);
        for _ in 0..2 {
            ca.map(&p);
            a.step_with(ca.cells_mut());
            ca.forces(p.len(), &mut fa, &mut ta);
            cb.step(&mut b, &p, p.len(), &mut fb, &mut tb);
            assert_eq!((&fa, &ta), (&fb, &tb));
            assert!(ca.cells().nodes().eq(cb.cells().nodes()));
            assert!(ca.cells().exchange().eq(cb.cells().exchange()));
            for idx in 0..n * n * n {
                assert_eq!(a.populations(idx), b.populations(idx), "node {idx}");
            }
            for i in 0..p.len() {
                let v = p.velocity[i];
                p.position[i] += v * 10.0;
            }
        }
        assert!(fa.iter().all(|f| f.norm() > 0.0));
    }
}
