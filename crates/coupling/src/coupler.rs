//! The coupler: particles onto a lattice as partially saturated cells, and the
//! exchange of a step back to forces — orchestrated plane by plane (docs/model.md §4;
//! the stages are `mapping.rs`, `hydro_force.rs`, `weighting.rs`).

use dem::Particles;
use dem::math::Vec3;
use lbm::{SolidCells, Solver};
use rayon::prelude::*;

use crate::mapping::{Fill, Plane, ceil_i64, floor_i64, lattice_position, mapped_centre, wrap};
use crate::units::Units;
use crate::weighting::{SurfacePoint, Weighting};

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
    /// Spacing (Δx) of the grid the particles' centres are rounded to before they are
    /// mapped; 0 (default) maps them where they are. A plane is covered anew only when
    /// the rounded centre of a particle it holds has changed (or the particles it holds
    /// have); otherwise only its cells' surface velocities are refreshed. The cells are
    /// a function of the particles alone, whatever was mapped before (docs/model.md §4).
    pub map_grid: f64,
}

impl Default for CouplerParams {
    fn default() -> Self {
        Self {
            weighting: Weighting::default(),
            surface_point: SurfacePoint::default(),
            depth: 1,
            periodic: [true; 3],
            origin: [0.0; 3],
            map_grid: 0.0,
        }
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
    pub(crate) units: Units,
    tau: f64,
    params: CouplerParams,
    cells: SolidCells,
    pub(crate) planes: Vec<Plane>,
    /// Ids and mapped centres of the particles at the last [`Coupler::bin`], and which
    /// of them have changed since the one before.
    ids: Vec<u64>,
    centres: Vec<[f64; 3]>,
    moved: Vec<bool>,
    /// Particles (by index) left off the lattice ([`Coupler::leave_out`]).
    left_out: Vec<bool>,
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
            ids: Vec::new(),
            centres: Vec::new(),
            moved: Vec::new(),
            left_out: Vec::new(),
        }
    }

    /// Leaves the particles whose index is `true` in `mask` off the lattice in the next
    /// [`Coupler::map`] or [`Coupler::step`] and those after, until called again: they
    /// cover no cell and get no force or torque (the fluid does not see them). An
    /// empty mask couples every particle, as does a new coupler.
    pub fn leave_out(&mut self, mask: &[bool]) {
        self.left_out.clear();
        self.left_out.extend_from_slice(mask);
    }

    /// How many planes the last [`Coupler::map`] or [`Coupler::step`] covered anew, of
    /// [`Coupler::plane_count`]: the others only had their surface velocities
    /// refreshed, and in these only the rows of a sphere that moved were sampled anew
    /// ([`Coupler::remapped_rows`]).
    pub fn remapped_planes(&self) -> usize {
        self.planes.iter().filter(|p| p.remap).count()
    }

    /// Makes the next [`Coupler::map`] or [`Coupler::step`] cover every plane anew, as
    /// a new coupler would (the same cells: a covering is kept only where it would be
    /// the same); for timing the whole covering.
    pub fn forget_coverings(&mut self) {
        for plane in &mut self.planes {
            plane.covered = false;
        }
    }

    /// How many rows (y of a plane) with covered cells the last [`Coupler::map`] or
    /// [`Coupler::step`] sampled anew, and how many it kept (copied, with their
    /// surface velocities anew) in the planes it covered anew.
    pub fn remapped_rows(&self) -> (usize, usize) {
        self.planes
            .iter()
            .filter(|p| p.remap)
            .fold((0, 0), |(a, b), p| (a + p.rows_sampled, b + p.rows_kept))
    }

    /// In the rows [`Coupler::remapped_rows`] sampled anew, how many runs of
    /// overlapping pieces (most often one sphere's cells on the row) it sampled anew,
    /// and how many it kept (copied from the covering before: their spheres did not
    /// move).
    pub fn remapped_runs(&self) -> (usize, usize) {
        self.planes
            .iter()
            .filter(|p| p.remap)
            .fold((0, 0), |(a, b), p| (a + p.runs_sampled, b + p.runs_kept))
    }

    /// The number of planes (z) of the lattice.
    pub fn plane_count(&self) -> usize {
        self.planes.len()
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
        self.planes
            .iter()
            .flat_map(|p| p.now.cover.iter().map(|c| c.0))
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
        self.bin(particles);
        let fill = Fill::new(
            particles,
            &self.centres,
            self.units,
            &self.params,
            self.tau,
            self.dims,
        );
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
        self.bin(particles);
        let fill = Fill::new(
            particles,
            &self.centres,
            self.units,
            &self.params,
            self.tau,
            self.dims,
        );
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
    /// covered cell, see `Plane::map`), in index order, at their mapped centres
    /// ([`mapped_centre`], into `centres`); marks the planes to cover anew (a particle
    /// of the plane whose id or mapped centre changed, or another bin).
    fn bin(&mut self, particles: &Particles) {
        let dims = self.dims.map(|n| n as i64);
        let (dx, origin, grid) = (self.units.dx, self.params.origin, self.params.map_grid);
        let n = particles.len();
        self.moved.clear();
        self.moved.resize(n, true);
        self.ids.resize(n, u64::MAX);
        self.centres.resize(n, [f64::NAN; 3]);
        for p in 0..n {
            let c = mapped_centre(&particles.position[p], origin, dx, grid);
            let id = particles.id[p];
            // NaN never equals itself: a new index always counts as moved.
            self.moved[p] = self.ids[p] != id || self.centres[p] != c;
            self.ids[p] = id;
            self.centres[p] = c;
        }
        for plane in &mut self.planes {
            std::mem::swap(&mut plane.bin, &mut plane.last_bin);
            plane.bin.clear();
        }
        for p in 0..n {
            if self.left_out.get(p) == Some(&true) {
                continue;
            }
            let c = self.centres[p];
            let r = particles.radius[p] / dx;
            for k in ceil_i64(c[2] - r - 1.0)..=floor_i64(c[2] + r + 1.0) {
                if let Some(kz) = wrap(k, dims[2], self.params.periodic[2]) {
                    self.planes[kz as usize].bin.push((p as u32, k));
                }
            }
        }
        for plane in &mut self.planes {
            plane.slot_moved.clear();
            plane
                .slot_moved
                .extend(plane.bin.iter().map(|&(p, _)| self.moved[p as usize]));
            plane.remap = !plane.covered
                || plane.bin != plane.last_bin
                || plane.slot_moved.iter().any(|&m| m);
        }
    }

    /// The solid fraction of every node (x fastest), 0 where no particle is.
    pub fn solid_fraction_field(&self) -> Vec<f64> {
        let [nx, ny, nz] = self.dims;
        let mut out = vec![0.0; nx * ny * nz];
        for (plane, cells) in self.planes.iter().zip(self.cells.planes()) {
            for (&node, &(g, _)) in cells.nodes().iter().zip(&plane.now.cover) {
                out[node as usize] = g;
            }
        }
        out
    }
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

    /// Nodes, weights and velocities of every cell, as bits.
    fn covering(c: &Coupler) -> Vec<(u32, u64, [u64; 3])> {
        let cells = c.cells();
        cells
            .nodes()
            .zip(cells.weights())
            .zip(cells.velocities())
            .map(|((n, b), v)| (n, b.to_bits(), v.map(f64::to_bits)))
            .collect()
    }

    #[test]
    fn a_kept_covering_is_the_covering_made_anew_bit_for_bit() {
        // One coupler kept over the steps (planes whose particles did not move only
        // refresh their velocities, rows whose particles did not move are copied, and
        // in the other rows the runs of pieces whose particles did not move)
        // against a new coupler at every step: the same
        // cells, weights, velocities, fractions and forces to the last bit — with some
        // spheres still and some moving, every velocity changing, a sphere removed
        // and one added, on the exact centres and on a rounding grid.
        let units = LATTICE_UNITS;
        let n = SEAM_N;
        for grid in [0.0, 0.05] {
            let params = CouplerParams {
                map_grid: grid,
                ..CouplerParams::default()
            };
            let mut p = seam_spheres();
            p.add(Vec3::new(8.0, 3.0, 3.0), 1.5, 1.0, 0);
            let mut kept = Coupler::new([n; 3], units, 0.8, params);
            let mut kept_solver = swirling_solver([1e-5, 0.0, 0.0]);
            let mut fresh_solver = swirling_solver([1e-5, 0.0, 0.0]);
            let (mut fa, mut ta, mut fb, mut tb) = (vec![], vec![], vec![], vec![]);
            let (mut refreshed, mut kept_rows, mut kept_runs) = (0, 0, 0);
            for step in 0..8 {
                let mut fresh = Coupler::new([n; 3], units, 0.8, params);
                kept.step(&mut kept_solver, &p, p.len(), &mut fa, &mut ta);
                fresh.step(&mut fresh_solver, &p, p.len(), &mut fb, &mut tb);
                assert_eq!(
                    covering(&kept),
                    covering(&fresh),
                    "grid {grid}, step {step}"
                );
                assert!(kept.solid_fractions().eq(fresh.solid_fractions()));
                assert_eq!((&fa, &ta), (&fb, &tb), "grid {grid}, step {step}");
                assert_eq!(fresh.remapped_planes(), fresh.plane_count());
                refreshed += kept.plane_count() - kept.remapped_planes();
                kept_rows += kept.remapped_rows().1;
                kept_runs += kept.remapped_runs().1;
                // Sphere 0 moves a little (less than the grid: on the grid it may stay
                // on its rounded centre), sphere 3 a lot, the others stay; all spin
                // and move at new velocities.
                p.position[0] += Vec3::new(0.01, 0.0, -0.007);
                p.position[3] += Vec3::new(0.3, 0.2, 0.1);
                for i in 0..p.len() {
                    p.velocity[i] *= 1.1;
                    p.angular_velocity[i] *= -0.9;
                }
                if step == 3 {
                    p.swap_remove(1);
                }
                if step == 5 {
                    p.add(Vec3::new(12.0, 12.0, 5.0), 2.0, 1.0, 0);
                }
            }
            // The kept coupler did keep coverings: the test compares something.
            assert!(
                refreshed >= 8 && kept_rows >= 8 && kept_runs >= 8,
                "grid {grid}: {refreshed} planes refreshed, {kept_rows} rows and {kept_runs} runs kept"
            );
            eprintln!(
                "grid {grid}: {refreshed} planes refreshed, {kept_rows} rows and {kept_runs} runs kept"
            );
            for idx in 0..n * n * n {
                assert_eq!(kept_solver.populations(idx), fresh_solver.populations(idx));
            }
        }
    }

    #[test]
    fn a_sphere_is_mapped_at_its_centre_rounded_to_the_grid() {
        let units = LATTICE_UNITS;
        let params = CouplerParams {
            map_grid: 0.25,
            ..CouplerParams::default()
        };
        let exact = CouplerParams::default();
        let at = |x: f64, params| {
            let mut p = Particles::new();
            p.add(Vec3::new(x, 8.3, 7.9), 3.0, 1.0, 0);
            let mut c = Coupler::new([SEAM_N; 3], units, 0.8, params);
            c.map(&p);
            covering(&c)
        };
        // 8.1 rounds to 8.0 and 8.2 to 8.25; 8.3 and 7.9 are rounded in y and z too.
        assert_eq!(at(8.1, params), at(8.0, params));
        assert_eq!(at(8.1, params), {
            let mut p = Particles::new();
            p.add(Vec3::new(8.0, 8.25, 8.0), 3.0, 1.0, 0);
            let mut c = Coupler::new([SEAM_N; 3], units, 0.8, exact);
            c.map(&p);
            covering(&c)
        });
        assert_ne!(at(8.2, params), at(8.1, params));
        assert_ne!(at(8.1, exact), at(8.0, exact));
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
