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
//! Environment: `LBDEM_BENCH_REPS=5`, `LBDEM_BENCH_STEPS=5`, `LBDEM_BENCH_THREADS=2`,
//! `LBDEM_BENCH_CASE` (another case file of kind `sand_production`).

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
    println!(
        "solid-fraction update   {:9.2} ms  ({:.2}× plain)",
        1e3 * tm,
        tm / tp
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
}
