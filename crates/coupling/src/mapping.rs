//! From particles to partially saturated cells, plane by plane: each particle's
//! x-interval on each row, the solid fraction of the cells it covers (the sampler),
//! shares where particles meet, the weight `B` and the surface velocity
//! (docs/model.md §4); and the lattice-position helpers.

use dem::Particles;
use dem::math::Vec3;
use lbm::PlaneCells;

use crate::coupler::CouplerParams;
use crate::fraction::Sampler;
use crate::units::Units;
use crate::weighting::{SurfacePoint, Weighting};

/// A particle of a plane's bin, with the constants its cells need.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Slot {
    /// Centre (lattice units).
    pub(crate) c: [f64; 3],
    pub(crate) sampler: Sampler,
    /// Velocity and `ω Δt` (lattice units): the surface velocity at arm `a` is
    /// `u + w × a`.
    pub(crate) u: [f64; 3],
    pub(crate) w: [f64; 3],
}

/// A particle's x-interval `lo ..= hi` (wrapped) on one row of a plane.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Piece {
    pub(crate) row: u32,
    pub(crate) slot: u32,
    pub(crate) lo: u32,
    pub(crate) hi: u32,
    /// Unwrapped x of node `idx` of the row: `idx + x0`.
    pub(crate) x0: i64,
    pub(crate) dy: f64,
    pub(crate) dz: f64,
}

impl Piece {
    /// `x_n − x_p` of node `idx` (lattice units, unwrapped).
    #[inline(always)]
    pub(crate) fn arm(&self, idx: u32, cx: f64) -> [f64; 3] {
        [(idx as i64 + self.x0) as f64 - cx, self.dy, self.dz]
    }
}

/// Marks an owner that is a list of shares rather than one piece.
pub(crate) const SHARED: u32 = 1 << 31;

/// The covered cells of one plane z, and the particles that cover them.
#[derive(Clone, Debug, Default)]
pub(crate) struct Plane {
    /// Particles overlapping the plane (index, unwrapped plane index), in index order.
    pub(crate) bin: Vec<(u32, i64)>,
    /// The bin of the map before.
    pub(crate) last_bin: Vec<(u32, i64)>,
    /// Whether the plane holds a covering (it has been mapped once), and whether this
    /// map covers it anew (else it refreshes the surface velocities of the covering).
    pub(crate) covered: bool,
    pub(crate) remap: bool,
    pub(crate) slots: Vec<Slot>,
    /// The covering this map makes.
    pub(crate) now: Covering,
    /// Buffer of the sort of the pieces by row.
    pub(crate) sorted: Vec<Piece>,
    /// Entries `(x, piece, γ)` of a row's overlapping pieces, to be merged.
    pub(crate) scratch: Vec<(u32, u32, f64)>,
    /// γ of the cells of a row one piece covers.
    pub(crate) gammas: Vec<f64>,
    /// Force and torque on each particle of the bin from this plane (lattice units).
    pub(crate) partial: Vec<(Vec3, Vec3)>,
    /// Per slot: whether its particle's id or mapped centre changed since the last map.
    pub(crate) slot_moved: Vec<bool>,
    /// The covering before this map, for the rows it keeps, and the nodes and
    /// weights it gave the lattice.
    pub(crate) prev: Covering,
    pub(crate) prev_nodes: Vec<u32>,
    pub(crate) prev_weights: Vec<f64>,
    /// Rows with cells sampled anew and rows kept by the last map (when it remapped),
    /// and, in the rows sampled anew, the runs of overlapping pieces sampled anew and
    /// the runs kept.
    pub(crate) rows_sampled: usize,
    pub(crate) rows_kept: usize,
    pub(crate) runs_sampled: usize,
    pub(crate) runs_kept: usize,
}

/// A plane's covering: the pieces by row, and the covered cells' fractions and shares.
#[derive(Clone, Debug, Default)]
pub(crate) struct Covering {
    /// Each particle's x-interval on each row it crosses, by row, then x, then
    /// particle.
    pub(crate) pieces: Vec<Piece>,
    /// `row_end[y]`: the end of row `y`'s pieces (while the pieces are sorted, the
    /// counting sort's counts).
    pub(crate) row_end: Vec<u32>,
    /// `row_cells[y]`: the first cell (of `cover`) of row `y`; `ny + 1` entries.
    pub(crate) row_cells: Vec<u32>,
    /// Per covered cell (in the order of the lattice's plane cells): its solid fraction
    /// `γ` (capped at 1), and its owner — the index of the one piece that covers it, or
    /// `SHARED | k` for the `k`-th shared cell, whose shares `(piece, γ_i / Σ γ, γ_i)`
    /// are `shared[shared_end[k − 1] .. shared_end[k]]`.
    pub(crate) cover: Vec<(f64, u32)>,
    pub(crate) shared: Vec<(u32, f64, f64)>,
    pub(crate) shared_end: Vec<u32>,
}

impl Covering {
    /// Empties it for a new map (`row_end` is rebuilt by the sort).
    fn clear(&mut self) {
        self.cover.clear();
        self.shared.clear();
        self.shared_end.clear();
        self.pieces.clear();
        self.row_cells.clear();
    }

    /// The shares `(piece, γ_i / Σ γ, γ_i)` of the `j`-th shared cell.
    pub(crate) fn shares(&self, j: usize) -> &[(u32, f64, f64)] {
        let from = if j == 0 {
            0
        } else {
            self.shared_end[j - 1] as usize
        };
        &self.shared[from..self.shared_end[j] as usize]
    }
}

/// What every plane's mapping shares.
pub(crate) struct MapContext {
    pub(crate) dims: [i64; 3],
    pub(crate) periodic: [bool; 3],
    pub(crate) tau: f64,
    pub(crate) weighting: Weighting,
    pub(crate) point: SurfacePoint,
}

/// Covering a plane: the particles, their mapped centres, and the constants of the
/// mapping.
pub(crate) struct Fill<'a> {
    pub(crate) particles: &'a Particles,
    /// Each particle's mapped centre ([`mapped_centre`], lattice units).
    pub(crate) centres: &'a [[f64; 3]],
    pub(crate) units: Units,
    pub(crate) depth: u32,
    pub(crate) context: MapContext,
}

impl<'a> Fill<'a> {
    /// What covering the planes of a lattice of `dims` nodes with `particles`, mapped
    /// at `centres`, needs.
    pub(crate) fn new(
        particles: &'a Particles,
        centres: &'a [[f64; 3]],
        units: Units,
        params: &CouplerParams,
        tau: f64,
        dims: [usize; 3],
    ) -> Self {
        Self {
            particles,
            centres,
            units,
            depth: params.depth,
            context: MapContext {
                dims: dims.map(|n| n as i64),
                periodic: params.periodic,
                tau,
                weighting: params.weighting,
                point: params.surface_point,
            },
        }
    }

    /// Covers plane `kz` with the particles of its bin into `out` — anew when
    /// [`Plane::remap`] says so, else by refreshing the surface velocities of its
    /// covering (the same cells, weights and shares: its particles' mapped centres
    /// have not changed).
    pub(crate) fn plane(&self, kz: usize, plane: &mut Plane, out: &mut PlaneCells) {
        let (p, dx, dt) = (self.particles, self.units.dx, self.units.dt);
        let motion = |i: usize| {
            let (u, w) = (p.velocity[i], p.angular_velocity[i]);
            (
                [0, 1, 2].map(|d| u[d] * dt / dx),
                [0, 1, 2].map(|d| w[d] * dt),
            )
        };
        if !plane.remap {
            for (slot, &(i, _)) in plane.slots.iter_mut().zip(&plane.bin) {
                (slot.u, slot.w) = motion(i as usize);
            }
            plane.refresh(out, self.context.point);
            return;
        }
        plane.slots.clear();
        for &(i, _) in &plane.bin {
            let i = i as usize;
            let (u, w) = motion(i);
            plane.slots.push(Slot {
                c: self.centres[i],
                sampler: Sampler::new(p.radius[i] / dx, self.depth),
                u,
                w,
            });
        }
        plane.map(kz, out, &self.context);
        plane.covered = true;
    }
}

impl Plane {
    /// Covers plane `kz` with the particles of its bin into `out` (the lattice's cells
    /// of the plane): each particle's x-interval on each row; then row by row in x
    /// order, so that the cells come out sorted with no sort of the plane. A cell one
    /// particle covers (most) is written at once; where intervals overlap, the few
    /// entries of the row are merged.
    pub(crate) fn map(&mut self, kz: usize, out: &mut PlaneCells, cx: &MapContext) {
        let dims = cx.dims;
        // Keep the covering before, for the rows whose spheres did not move.
        let keep = self.covered;
        if keep {
            std::mem::swap(&mut self.now, &mut self.prev);
            self.prev_nodes.clear();
            self.prev_nodes.extend_from_slice(out.nodes());
            self.prev_weights.clear();
            self.prev_weights.extend_from_slice(out.weights());
        }
        out.clear();
        self.now.clear();
        (self.rows_sampled, self.rows_kept) = (0, 0);
        (self.runs_sampled, self.runs_kept) = (0, 0);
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
                        self.now.pieces.push(Piece {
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
        self.now.row_end.clear();
        self.now.row_end.resize(ny + 1, 0);
        for q in &self.now.pieces {
            self.now.row_end[q.row as usize + 1] += 1;
        }
        for y in 0..ny {
            self.now.row_end[y + 1] += self.now.row_end[y];
        }
        self.sorted.clear();
        self.sorted.resize(
            self.now.pieces.len(),
            self.now.pieces.first().copied().unwrap_or_default(),
        );
        for q in &self.now.pieces {
            let at = &mut self.now.row_end[q.row as usize];
            self.sorted[*at as usize] = *q;
            *at += 1;
        }
        std::mem::swap(&mut self.now.pieces, &mut self.sorted);
        // Now row_end[y] is the end of row y's pieces.
        let mut start = 0;
        for y in 0..ny {
            let end = self.now.row_end[y] as usize;
            let row = &mut self.now.pieces[start..end];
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
        for y in 0..ny {
            let start = if y == 0 {
                0
            } else {
                self.now.row_end[y - 1] as usize
            };
            let end = self.now.row_end[y] as usize;
            self.now.row_cells.push(self.now.cover.len() as u32);
            if start == end {
                continue;
            }
            if keep && self.row_unchanged(y, start..end) {
                self.keep_row(y, start, out, cx.point);
                self.rows_kept += 1;
            } else {
                self.sample_row(y, start..end, kz, out, cx, full, keep);
                self.rows_sampled += 1;
            }
        }
        self.now.row_cells.push(self.now.cover.len() as u32);
    }

    /// Whether row `y`'s pieces `new` are the previous covering's: the same particles
    /// in the same order, none of them moved (a particle whose mapped centre and id
    /// are unchanged gives the same pieces and fractions).
    fn row_unchanged(&self, y: usize, new: std::ops::Range<usize>) -> bool {
        self.same_pieces(new, self.prev_row_start(y)..self.prev.row_end[y] as usize)
    }

    /// Whether the pieces `new` are the previous covering's pieces `old`: as many, of
    /// the same particles in the same order, none of which moved.
    fn same_pieces(&self, new: std::ops::Range<usize>, old: std::ops::Range<usize>) -> bool {
        new.len() == old.len()
            && self.now.pieces[new]
                .iter()
                .zip(&self.prev.pieces[old])
                .all(|(q, o)| {
                    !self.slot_moved[q.slot as usize]
                        && self.bin[q.slot as usize].0 == self.last_bin[o.slot as usize].0
                })
    }

    /// The first of the previous covering's pieces of row `y`.
    fn prev_row_start(&self, y: usize) -> usize {
        if y == 0 {
            0
        } else {
            self.prev.row_end[y - 1] as usize
        }
    }

    /// Row `y`'s cells copied from the previous covering (nodes, weights, fractions
    /// and shares; its pieces, now from `start`, are the same in the same order), with
    /// their surface velocities anew.
    fn keep_row(&mut self, y: usize, start: usize, out: &mut PlaneCells, point: SurfacePoint) {
        let old_start = self.prev_row_start(y);
        let cells = self.prev.row_cells[y] as usize..self.prev.row_cells[y + 1] as usize;
        self.keep_cells(cells, old_start, start, out, point);
    }

    /// The previous covering's cells `cells`, whose owners are its pieces from
    /// `old_start` on, copied as in [`Plane::keep_row`], the owners renumbered to the
    /// same pieces from `start` on.
    fn keep_cells(
        &mut self,
        cells: std::ops::Range<usize>,
        old_start: usize,
        start: usize,
        out: &mut PlaneCells,
        point: SurfacePoint,
    ) {
        let prev = &self.prev;
        let renumber = |q: u32| q - old_start as u32 + start as u32;
        let (a, b) = (cells.start, cells.end);
        let first = self.now.cover.len();
        for &(gamma, owner) in &prev.cover[a..b] {
            if owner & SHARED == 0 {
                self.now.cover.push((gamma, renumber(owner)));
                continue;
            }
            self.now.shared.extend(
                prev.shares((owner & !SHARED) as usize)
                    .iter()
                    .map(|&(q, share, g)| (renumber(q), share, g)),
            );
            self.now
                .cover
                .push((gamma, SHARED | self.now.shared_end.len() as u32));
            self.now.shared_end.push(self.now.shared.len() as u32);
        }
        // The cells into the lattice's plane by runs of consecutive nodes.
        let (nodes, weights) = (&self.prev_nodes[a..b], &self.prev_weights[a..b]);
        let cover = &self.now.cover[first..];
        let mut k = 0;
        while k < nodes.len() {
            let mut e = k + 1;
            while e < nodes.len() && nodes[e] == nodes[e - 1] + 1 {
                e += 1;
            }
            out.extend_row(nodes[k] as usize, e - k, |j| {
                let (gamma, owner) = cover[k + j];
                (
                    weights[k + j],
                    self.cell_velocity(nodes[k + j], gamma, owner, point),
                )
            });
            k = e;
        }
    }

    /// The end of the run of overlapping pieces that starts at piece `g` of `pieces`
    /// (sorted by row, then by `lo`), and the run's last node.
    fn run_end(pieces: &[Piece], g: usize, end: usize) -> (usize, u32) {
        let (row, mut hi) = (pieces[g].row, pieces[g].hi);
        let mut h = g + 1;
        while h < end && pieces[h].row == row && pieces[h].lo <= hi {
            hi = hi.max(pieces[h].hi);
            h += 1;
        }
        (h, hi)
    }

    /// Where the previous covering of row `y` had the run of pieces `g..h` (same
    /// particles, none of them moved, in the same order, and no other piece): its
    /// first piece and its cells. `cursor` walks the previous row's runs in step with
    /// the new row's (both in x order).
    fn kept_run(
        &self,
        y: usize,
        (g, h): (usize, usize),
        base: u32,
        cursor: &mut usize,
    ) -> Option<(usize, std::ops::Range<usize>)> {
        let prev = &self.prev;
        let end = prev.row_end[y] as usize;
        let lo = self.now.pieces[g].lo;
        // The previous runs before this one's first node are passed for good.
        while *cursor < end && prev.pieces[*cursor].lo < lo {
            *cursor = Self::run_end(&prev.pieces, *cursor, end).0;
        }
        if *cursor >= end || prev.pieces[*cursor].lo != lo {
            return None;
        }
        let og = *cursor;
        let (oh, hi) = Self::run_end(&prev.pieces, og, end);
        if !self.same_pieces(g..h, og..oh) {
            return None;
        }
        // The run's cells: those of the row's nodes (`base + x`) within its interval
        // (a row's cells are in node order, and runs do not overlap).
        let cells = prev.row_cells[y] as usize..prev.row_cells[y + 1] as usize;
        let nodes = &self.prev_nodes[cells.clone()];
        let (first, last) = (base + lo, base + hi);
        let a = nodes.partition_point(|&n| n < first);
        let b = nodes.partition_point(|&n| n <= last);
        Some((og, cells.start + a..cells.start + b))
    }

    /// The cells of row `y`'s pieces `row` sampled anew: a run of pieces whose
    /// intervals overlap is merged; a piece alone is written at once. With `keep` (the
    /// plane has a covering before), a run the previous covering had — the same
    /// particles, none of them moved — is copied from it instead.
    #[allow(clippy::too_many_arguments)]
    fn sample_row(
        &mut self,
        y: usize,
        row: std::ops::Range<usize>,
        kz: usize,
        out: &mut PlaneCells,
        cx: &MapContext,
        full: f64,
        keep: bool,
    ) {
        let dims = cx.dims;
        let mut cursor = if keep { self.prev_row_start(y) } else { 0 };
        let mut g = row.start;
        while g < row.end {
            // The run g..h of pieces on one row whose intervals overlap.
            let (h, _) = Self::run_end(&self.now.pieces, g, row.end);
            let row = self.now.pieces[g].row;
            let base = (dims[0] as u32) * (row + dims[1] as u32 * kz as u32);
            if keep && let Some((og, cells)) = self.kept_run(y, (g, h), base, &mut cursor) {
                self.keep_cells(cells, og, g, out, cx.point);
                self.runs_kept += 1;
                g = h;
                continue;
            }
            self.runs_sampled += 1;
            if h == g + 1 {
                let q = self.now.pieces[g];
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
                    self.now.cover.extend(run.iter().map(|&x| (x, g as u32)));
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
    pub(crate) fn merge(
        &mut self,
        run: std::ops::Range<usize>,
        base: u32,
        out: &mut PlaneCells,
        cx: &MapContext,
    ) {
        self.scratch.clear();
        for q in run {
            let piece = &self.now.pieces[q];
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
                let piece = &self.now.pieces[q as usize];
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
                self.now.cover.push((gamma, e[k].1));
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
                self.now.shared.extend(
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
                self.now
                    .cover
                    .push((gamma, SHARED | self.now.shared_end.len() as u32));
                self.now.shared_end.push(self.now.shared.len() as u32);
            }
            k = end;
        }
    }
}

impl Plane {
    /// The surface velocity of every cell of the covering in `out` anew, from its
    /// slots' velocities: what [`Plane::map`] computes for it, in the same order of
    /// operations, so that the result is the same to the last bit.
    pub(crate) fn refresh(&self, out: &mut PlaneCells, point: SurfacePoint) {
        let (nodes, velocities) = out.nodes_and_velocities_mut();
        for ((&idx, &(gamma, owner)), v) in nodes.iter().zip(&self.now.cover).zip(velocities) {
            *v = self.cell_velocity(idx, gamma, owner, point);
        }
    }

    /// The surface velocity of the cell of node `idx` with the cover entry
    /// `(gamma, owner)`: its one piece's, or the share-weighted one of its shares.
    #[inline(always)]
    fn cell_velocity(&self, idx: u32, gamma: f64, owner: u32, point: SurfacePoint) -> [f64; 3] {
        if owner & SHARED == 0 {
            return self.velocity_at(owner, idx, gamma, point);
        }
        self.shared_velocity(self.now.shares((owner & !SHARED) as usize), idx, point)
    }

    /// The surface velocity of piece `q`'s sphere at node `idx`, a cell it covers by
    /// `gamma`.
    #[inline(always)]
    pub(crate) fn velocity_at(
        &self,
        q: u32,
        idx: u32,
        gamma: f64,
        point: SurfacePoint,
    ) -> [f64; 3] {
        let piece = &self.now.pieces[q as usize];
        let s = &self.slots[piece.slot as usize];
        s.velocity(point.arm(piece.arm(idx, s.c[0]), gamma))
    }

    /// The share-weighted surface velocity of a cell several spheres cover, from its
    /// shares `(piece, share, γ_i)`: `Σ γ_i v_i / Σ γ_i`, as [`Plane::merge`] sums it.
    pub(crate) fn shared_velocity(
        &self,
        shares: &[(u32, f64, f64)],
        idx: u32,
        point: SurfacePoint,
    ) -> [f64; 3] {
        let (mut sum, mut v) = (0.0, [0.0; 3]);
        for &(q, _, gamma) in shares {
            let u = self.velocity_at(q, idx, gamma, point);
            for d in 0..3 {
                v[d] += gamma * u[d];
            }
            sum += gamma;
        }
        v.map(|x| x / sum)
    }
}

impl Slot {
    /// The surface velocity at arm `a` (lattice units).
    #[inline(always)]
    pub(crate) fn velocity(&self, a: [f64; 3]) -> [f64; 3] {
        let (u, w) = (self.u, self.w);
        [
            u[0] + w[1] * a[2] - w[2] * a[1],
            u[1] + w[2] * a[0] - w[0] * a[2],
            u[2] + w[0] * a[1] - w[1] * a[0],
        ]
    }
}

/// Node coordinates of the SI point `x` on a lattice of spacing `dx` whose node
/// (0, 0, 0) is at `origin`.
pub(crate) fn lattice_position(x: &Vec3, origin: [f64; 3], dx: f64) -> [f64; 3] {
    [0, 1, 2].map(|d| (x[d] - origin[d]) / dx)
}

/// The centre a particle at SI `x` is mapped at (lattice units): its
/// [`lattice_position`], rounded to a grid of spacing `grid` when that is positive
/// ([`crate::CouplerParams::map_grid`]).
pub(crate) fn mapped_centre(x: &Vec3, origin: [f64; 3], dx: f64, grid: f64) -> [f64; 3] {
    let c = lattice_position(x, origin, dx);
    if grid > 0.0 {
        c.map(|x| (x / grid).round() * grid)
    } else {
        c
    }
}

/// Index `i` on an axis of `n` nodes: wrapped if periodic, `None` outside otherwise.
pub(crate) fn wrap(i: i64, n: i64, periodic: bool) -> Option<i64> {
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
pub(crate) fn ceil_i64(x: f64) -> i64 {
    let t = x as i64;
    t + ((t as f64) < x) as i64
}

/// `⌊x⌋` as an integer, as [`ceil_i64`].
#[inline(always)]
pub(crate) fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    t - ((t as f64) > x) as i64
}
