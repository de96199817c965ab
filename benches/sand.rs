//! `cargo bench --bench sand`: the coupled step of the default sand-production case
//! (`examples/sand_production.toml`, prepared as `lbdem run` prepares it: generated,
//! compacted, bonded, settled) and its parts, against a plain LBM step on the same
//! lattice (the same inlet, outlet and walls, no grains) — medians of the repetitions,
//! measured in the same run (the machine is shared: read the ratios, not lone timings).
//!
//! Per lattice step: the solid-fraction update (`Coupler::map`), the coupled sweep
//! (`Solver::step_with`), the force reduction (`Coupler::forces`) and the DEM sub-steps
//! (`DemSystem::run(substeps)`), each timed in turn; and the whole coupled step
//! (`CoupledSystem::step`).
//!
//! Then what a snapshot adds (issue 16): the force-chain network metrics of the live
//! contacts (`network::metrics`, every grain a node), and one evaluation of the
//! sample's absolute permeability (its structure mirrored about the outlet plane and
//! solved by the `permeability` kind, as the run does: docs/sand_production.md), next
//! to the cost of the lattice steps between two snapshots (the default interval:
//! a tenth of the run).
//!
//! Environment: `LBDEM_BENCH_REPS=5`, `LBDEM_BENCH_STEPS=5`, `LBDEM_BENCH_THREADS=2`,
//! `LBDEM_BENCH_CASE` (another case file of kind `sand_production`),
//! `LBDEM_BENCH_PERMEABILITY=0` to leave out the sample's permeability solve. The DEM
//! sub-steps are also timed with the grains' storage shuffled (the order the generator
//! leaves them in before the case sorts them), in the same run.

use std::time::Instant;

use lbdem::{Case, Simulation};
use testkit::{env_or, median};

fn main() {
    let reps = env_or("LBDEM_BENCH_REPS", 5);
    let steps = env_or("LBDEM_BENCH_STEPS", 5);
    let threads = env_or("LBDEM_BENCH_THREADS", 2);
    let path = std::env::var("LBDEM_BENCH_CASE").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/examples/sand_production.toml").into()
    });
    let case = Case::load(std::path::Path::new(&path)).expect("the sand case");
    let t0 = Instant::now();
    let mut sim = Simulation::new(&case, Some(threads)).expect("the case builds");
    let prepared = t0.elapsed().as_secs_f64();
    // A few steps first, so that the flow and the first remap have happened.
    sim.step(3).expect("steps");
    let dt = sim.units().expect("a lattice").dt;
    let sys = sim.coupled_mut().expect("a coupled kind");
    let pool = std::sync::Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap(),
    );
    let mut plain_solver = lbm::Solver::new(sys.lbm.geometry().clone(), *sys.lbm.params())
        .unwrap()
        .with_pool(pool.clone());
    let [nx, ny, nz] = sys.lbm.geometry().dims();
    let nodes = (nx * ny * nz) as f64;
    let grains = sys.dem.particles.len();
    let substeps = sys.substeps;
    sys.coupler.map(&sys.dem.particles);
    let covered = sys.coupler.cells().len() as f64 / nodes;
    println!(
        "{path}: lattice {nx} × {ny} × {nz}, {grains} grains, {substeps} DEM sub-steps per lattice step, {threads} threads; {:.1}% of the cells covered; preparation {prepared:.1} s",
        100.0 * covered
    );
    let (mut plain, mut mapped, mut swept, mut reduced, mut dem_t, mut whole) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    let (mut full_map, mut remapped, mut maps) = (vec![], 0usize, 0usize);
    let (mut rows_sampled, mut rows_kept) = (0usize, 0usize);
    let (mut runs_sampled, mut runs_kept) = (0usize, 0usize);
    let (mut f, mut t) = (Vec::new(), Vec::new());
    for _ in 0..reps {
        let a = Instant::now();
        for _ in 0..steps {
            plain_solver.step();
        }
        plain.push(a.elapsed().as_secs_f64() / steps as f64);

        let (mut tm, mut ts, mut tr, mut td) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..steps {
            let a = Instant::now();
            pool.install(|| sys.coupler.map(&sys.dem.particles));
            let b = Instant::now();
            remapped += sys.coupler.remapped_planes();
            maps += sys.coupler.plane_count();
            let (sampled, kept) = sys.coupler.remapped_rows();
            rows_sampled += sampled;
            rows_kept += kept;
            let (sampled, kept) = sys.coupler.remapped_runs();
            runs_sampled += sampled;
            runs_kept += kept;
            sys.lbm.step_with(sys.coupler.cells_mut());
            let c = Instant::now();
            let n = sys.dem.particles.len();
            pool.install(|| sys.coupler.forces(n, &mut f, &mut t));
            let d = Instant::now();
            let p = &mut sys.dem.particles;
            p.external_force.copy_from_slice(&f);
            p.external_torque.copy_from_slice(&t);
            sys.dem.run(substeps as u64);
            let e = Instant::now();
            tm += (b - a).as_secs_f64();
            ts += (c - b).as_secs_f64();
            tr += (d - c).as_secs_f64();
            td += (e - d).as_secs_f64();
        }
        mapped.push(tm / steps as f64);
        // The same update with every plane covered anew (what it was before coverings
        // were kept: `coupling.map_grid`).
        let a = Instant::now();
        for _ in 0..steps {
            sys.coupler.forget_coverings();
            pool.install(|| sys.coupler.map(&sys.dem.particles));
        }
        full_map.push(a.elapsed().as_secs_f64() / steps as f64);
        swept.push(ts / steps as f64);
        reduced.push(tr / steps as f64);
        dem_t.push(td / steps as f64);

        let a = Instant::now();
        for _ in 0..steps {
            sys.step().expect("a coupled step");
        }
        whole.push(a.elapsed().as_secs_f64() / steps as f64);
    }
    let (tp, tm, ts, tr, td, tw) = (
        median(plain),
        median(mapped),
        median(swept),
        median(reduced),
        median(dem_t),
        median(whole),
    );
    println!(
        "plain LBM step          {:9.2} ms  {:6.1} MLUPS",
        1e3 * tp,
        nodes / tp / 1e6
    );
    let tf = median(full_map);
    println!(
        "solid-fraction update   {:9.2} ms  ({:.2}× plain; {:.1}% of the planes covered anew, {:.1}% of their covered rows sampled anew, in those {:.1}% of the runs, map_grid {} Δx; every plane anew {:.2} ms, {:.2}× plain)",
        1e3 * tm,
        tm / tp,
        100.0 * remapped as f64 / maps as f64,
        100.0 * rows_sampled as f64 / (rows_sampled + rows_kept).max(1) as f64,
        100.0 * runs_sampled as f64 / (runs_sampled + runs_kept).max(1) as f64,
        sys.coupler.params().map_grid,
        1e3 * tf,
        tf / tp
    );
    println!(
        "coupled sweep           {:9.2} ms  ({:.2}× plain)",
        1e3 * ts,
        ts / tp
    );
    println!(
        "force reduction         {:9.3} ms  ({:.2}× plain)",
        1e3 * tr,
        tr / tp
    );
    println!(
        "DEM sub-steps ({substeps:>5})   {:9.2} ms  ({:.2}× plain; {:.2e} particle-steps/s)",
        1e3 * td,
        td / tp,
        grains as f64 * substeps as f64 / td
    );
    println!(
        "fluid side of the step  {:9.2} ms  ratio to plain {:.2} (map + sweep + forces)",
        1e3 * (tm + ts + tr),
        (tm + ts + tr) / tp
    );
    println!(
        "whole coupled step      {:9.2} ms  ratio to plain {:.2} (goal ≤ 2; CoupledSystem::step)",
        1e3 * tw,
        tw / tp
    );

    // The DEM sub-steps with the grains in a random order in memory, as the generator
    // placed them (the case sorts them before bonding: `DemSystem::sort_spatially`),
    // in the same run: what the sort saves. Then sorted again, the coverings forgotten.
    let n = sys.dem.particles.len();
    let mut order: Vec<usize> = (0..n).collect();
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    for a in (1..n).rev() {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        order.swap(a, (seed % (a as u64 + 1)) as usize);
    }
    sys.dem.reorder(&order);
    let shuffled: Vec<f64> = (0..reps)
        .map(|_| {
            let a = Instant::now();
            for _ in 0..steps {
                sys.dem.run(substeps as u64);
            }
            a.elapsed().as_secs_f64() / steps as f64
        })
        .collect();
    sys.dem.sort_spatially();
    sys.coupler.forget_coverings();
    let tu = median(shuffled);
    println!(
        "DEM, grains unsorted    {:9.2} ms  (random order in memory; sorted {:.2} ms, {:.2}× faster)",
        1e3 * tu,
        1e3 * td,
        tu / td
    );

    // What a snapshot adds.
    let contacts = lbdem::snapshots::contacts_of(&sys.dem);
    let ids = sys.dem.particles.id.clone();
    let options = network::NetworkOptions::default();
    let net: Vec<f64> = (0..reps)
        .map(|_| {
            let a = Instant::now();
            std::hint::black_box(
                pool.install(|| network::metrics(Some(&ids), &contacts, &options)),
            );
            a.elapsed().as_secs_f64()
        })
        .collect();
    let tn = median(net);

    let t: toml::Table = toml::from_str(&case.source).expect("the case");
    let duration = t["run"]["duration"].as_float().expect("run.duration");
    let run_steps = (duration / dt).ceil();
    let between = run_steps / 10.0 * tw;
    println!(
        "network metrics         {:9.2} ms  ({} grains, {} contacts; {:.2}% of the {:.0} steps between snapshots, {:.1} s)",
        1e3 * tn,
        ids.len(),
        contacts.len(),
        100.0 * tn / between,
        run_steps / 10.0,
        between
    );
    if env_or("LBDEM_BENCH_PERMEABILITY", 1) == 0 {
        return;
    }
    let dir = tempfile::tempdir().expect("a temporary folder");
    let (perm, perm_steps, perm_cells) = structure_permeability(&case, sys, dir.path(), &pool);
    println!(
        "sample permeability     {:9.2} s   ({perm_steps} steps on {perm_cells} cells; {:.1}% of the steps between snapshots; the default evaluates the first, middle and last snapshot)",
        perm,
        100.0 * perm / between
    );
}

/// One evaluation of the sample's permeability as the run makes it
/// (`SampleStructure::write` and `solve_structure`, docs/sand_production.md), the
/// upstream face at the rearmost grain's back. Returns its wall time (s), steps and
/// cells.
fn structure_permeability(
    case: &Case,
    sys: &coupling::CoupledSystem,
    dir: &std::path::Path,
    pool: &std::sync::Arc<rayon::ThreadPool>,
) -> (f64, u64, usize) {
    use lbdem::kinds::sand_production::{BrineSection, SampleStructure, solve_structure};
    let t: toml::Table = toml::from_str(&case.source).expect("the case");
    let len = t["domain"]["length"].as_float().expect("domain.length");
    let width = t["domain"]["width"].as_float().expect("domain.width");
    let dx = t["lattice"]["dx"].as_float().expect("lattice.dx");
    let p = &sys.dem.particles;
    let face = (0..p.len())
        .map(|i| p.position[i].x - p.radius[i])
        .fold(len, f64::min);
    let fluid = BrineSection::default();
    let structure = SampleStructure {
        particles: p,
        outlet_x: len,
        face_x: face,
        extent: [width; 2],
        dx,
        fluid: &fluid,
        tolerance: 1e-5,
        time: 0.0,
    };
    let a = Instant::now();
    let path = structure.write(dir, "bench").expect("the structure");
    let (_, _, steps, _) = solve_structure(&path, Some(pool)).expect("the permeability solve");
    let took = a.elapsed().as_secs_f64();
    let half = ((len - face) / dx).round().max(2.0);
    let n = (width / dx).round().max(4.0);
    (took, steps, (2.0 * half * n * n) as usize)
}
