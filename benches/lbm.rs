//! `cargo bench --bench lbm`: D3Q19 throughput (MLUPS) against the memory roofline
//! measured in the same run.
//!
//! For each lattice size, collision model and thread count it prints the median MLUPS
//! of several timed repetitions of a periodic lattice with a body force, the median
//! bandwidth of the AA pattern's own access — an in-place update `a[i] = a[i]·s + t`
//! of 19 arrays laid out as the populations, each thread streaming its nodes through
//! all 19 (1.2 GiB, 16 bytes per value, no write-allocate traffic; `testkit::Bandwidth`)
//! — on the same thread count, and the fraction of the D3Q19 f64 limit
//! `bandwidth / 304 bytes per node update`.
//!
//! Then the Shan–Chen two-component step (`lbm::shanchen`) on 128³ with 2 threads:
//! its node updates per second, the bytes its sweep moves per node update, its
//! own roofline fraction against the same bandwidth, and its ratio to the
//! single-phase BGK step measured alongside (goal ≤ 2.5×); then the same step on the
//! same box holding a simple-cubic array of spheres (cell 32, solid fraction 0.2),
//! where most fluid nodes are next to a wall — the lattices `benches/palabos/run.sh`
//! runs Palabos's Shan–Chen code on (docs/performance.md, "Side by side with Palabos").
//!
//! Environment: `LBDEM_BENCH_SIZES=128,256` (default), `LBDEM_BENCH_REPS=5`,
//! `LBDEM_BENCH_TWO=128` (the two-component lattice's edge; 0 skips it),
//! `LBDEM_BENCH_SERIAL=1` (the two-component lattices on one thread too). An empty
//! `LBDEM_BENCH_SIZES=` runs the two-component comparison alone.

use std::sync::Arc;
use std::time::Instant;

use testkit::{Bandwidth, median};

use lbdem::structure::{Sphere, voxelize};
use lbm::shanchen::{TwoComponent, TwoComponentParams};
use lbm::{Collision, Geometry, Params, Solver};

/// Bytes a two-component node update moves from memory in its one sweep: both
/// components' 19 populations read and written in place (AA pattern, no write-allocate
/// traffic), the node's two current densities read and its two next ones written. The
/// neighbours' densities and the re-read of the populations by the density sum behind
/// the sweep come from cache (a tile of rows behind it), and are not counted.
const TWO_BYTES_PER_NODE: f64 = (2.0 * 2.0 * 19.0 + 4.0) * 8.0;

/// The two-component lattice of the bench: periodic `n³`, two layers along x, with the
/// solid nodes of `solid` (none, or the simple-cubic array of [`sc_array`]).
fn two_component(n: usize, solid: Vec<bool>, pool: Arc<rayon::ThreadPool>) -> TwoComponent {
    let params = TwoComponentParams {
        tau: [1.0, 1.0],
        g: 0.9,
        g_solid: [0.0; 2],
        acceleration: [[1e-6, 0.0, 0.0]; 2],
        forcing: Default::default(),
        relaxation: Default::default(),
    };
    TwoComponent::new([n, n, n], solid, params, |i| {
        if (i % n) < n / 2 {
            [2.04, 0.058]
        } else {
            [0.058, 2.04]
        }
    })
    .with_pool(pool)
}

/// A simple-cubic array of spheres filling the periodic `n³` box: unit cells of `cell`
/// nodes, solid fraction `phi`, voxelised by `structure::voxelize` (a node solid when
/// its centre is inside a sphere, as `benches/palabos/sc_bench.cpp` builds it).
fn sc_array(n: usize, cell: usize, phi: f64) -> Vec<bool> {
    let radius = cell as f64 * (3.0 * phi / (4.0 * std::f64::consts::PI)).cbrt();
    let centre = |k: usize| (k as f64 + 0.5) * cell as f64;
    let per_edge = n / cell;
    let spheres: Vec<Sphere> = (0..per_edge.pow(3))
        .map(|k| Sphere {
            centre: [
                centre(k % per_edge),
                centre(k / per_edge % per_edge),
                centre(k / per_edge.pow(2)),
            ],
            radius,
        })
        .collect();
    voxelize(&spheres, [0.0; 3], 1.0, [n, n, n])
}

/// MLUPS of one timed repetition: 4 two-component steps, every node counted.
fn two_rep(two: &mut TwoComponent) -> f64 {
    let cells = two.dims().iter().product::<usize>() as f64;
    let t0 = Instant::now();
    for _ in 0..4 {
        two.step();
    }
    cells * 4.0 / t0.elapsed().as_secs_f64() / 1e6
}

/// Median MLUPS of the two-component step alone.
fn measure_two_alone(mut two: TwoComponent, reps: usize) -> f64 {
    two.step();
    let a = (0..reps).map(|_| two_rep(&mut two)).collect();
    std::hint::black_box(two.mass());
    median(a)
}

/// Two-component MLUPS and the single-phase BGK MLUPS on the same lattice, sampled
/// alternately, with the bandwidth.
fn measure_two(
    n: usize,
    pool: Arc<rayon::ThreadPool>,
    stream: &mut Bandwidth,
    reps: usize,
) -> (f64, f64, f64) {
    let cells = n * n * n;
    let mut two = two_component(n, vec![false; cells], pool.clone());
    let mut one = Solver::new(
        Geometry::new(n, n, n),
        Params {
            tau: 1.0,
            collision: Collision::Bgk,
            force: [1e-6, 0.0, 0.0],
        },
    )
    .unwrap()
    .with_pool(pool.clone());
    two.step();
    one.run(2);
    stream.sample(&pool);
    let (mut a, mut b, mut w) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..reps {
        a.push(two_rep(&mut two));
        let t0 = Instant::now();
        one.run(10);
        b.push(cells as f64 * 10.0 / t0.elapsed().as_secs_f64() / 1e6);
        w.push(stream.sample(&pool));
    }
    std::hint::black_box((two.mass(), one.moments(0)));
    (median(a), median(b), median(w))
}

const BYTES_PER_NODE: f64 = 2.0 * 19.0 * 8.0;

/// Median MLUPS and median bandwidth, sampled alternately so both see the same load.
fn measure(
    n: usize,
    collision: Collision,
    pool: Arc<rayon::ThreadPool>,
    stream: &mut Bandwidth,
    reps: usize,
) -> (f64, f64) {
    let params = Params {
        tau: 0.8,
        collision,
        force: [1e-6, 0.0, 0.0],
    };
    let mut solver = Solver::new(Geometry::new(n, n, n), params)
        .unwrap()
        .with_pool(pool.clone());
    let cells = (n * n * n) as f64;
    let steps = if n <= 128 { 20 } else { 4 };
    solver.run(2);
    stream.sample(&pool);
    let (mut m, mut b) = (Vec::new(), Vec::new());
    for _ in 0..reps {
        let t0 = Instant::now();
        solver.run(steps);
        m.push(cells * steps as f64 / t0.elapsed().as_secs_f64() / 1e6);
        b.push(stream.sample(&pool));
    }
    std::hint::black_box(solver.moments(0));
    (median(m), median(b))
}

fn main() {
    let sizes: Vec<usize> = std::env::var("LBDEM_BENCH_SIZES")
        .unwrap_or_else(|_| "128,256".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let reps: usize = std::env::var("LBDEM_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    println!(
        "lbdem lbm bench: D3Q19 f64, AA-pattern in-place streaming, vector path {:?}, {} repetitions (medians)",
        lbm::Isa::detect(),
        reps
    );
    println!(
        "{:>5} {:>6} {:>7} {:>9} {:>12} {:>12} {:>9}",
        "size", "model", "threads", "MLUPS", "bw GB/s", "limit MLUPS", "fraction"
    );
    let mut stream = Bandwidth::new();
    for threads in [1usize, 2] {
        let pool = Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap(),
        );
        for &n in &sizes {
            for (name, collision) in [("BGK", Collision::Bgk), ("TRT", Collision::TRT)] {
                let (m, bw) = measure(n, collision, pool.clone(), &mut stream, reps);
                let limit = bw * 1e9 / BYTES_PER_NODE / 1e6;
                println!(
                    "{:>5} {:>6} {:>7} {:>9.1} {:>12.1} {:>12.1} {:>8.1}%",
                    format!("{n}³"),
                    name,
                    threads,
                    m,
                    bw,
                    limit,
                    100.0 * m / limit
                );
            }
        }
    }
    let two: usize = std::env::var("LBDEM_BENCH_TWO")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(128);
    if two > 0 {
        let pool = Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .build()
                .unwrap(),
        );
        let (m2, m1, bw) = measure_two(two, pool, &mut stream, reps);
        let limit = bw * 1e9 / TWO_BYTES_PER_NODE / 1e6;
        println!(
            "two-component (Shan–Chen, AA sweep) {two}³, 2 threads: {m2:.2} MLUPS, {TWO_BYTES_PER_NODE:.0} B per node update, bw {bw:.1} GB/s → limit {limit:.1} MLUPS, fraction {:.1}%",
            100.0 * m2 / limit
        );
        println!(
            "two-component step / single-phase BGK step (same lattice, same run): {:.1}× (single phase {m1:.1} MLUPS; goal ≤ 2.5×)",
            m1 / m2
        );
        // The same box holding a simple-cubic array of spheres (most fluid nodes next to
        // a wall run the gathered path), and with `LBDEM_BENCH_SERIAL=1` both lattices
        // on one thread: the figures `benches/palabos/run.sh` sets beside Palabos's.
        let (cell, phi) = (32, 0.2);
        let mut threads = vec![2];
        if std::env::var("LBDEM_BENCH_SERIAL").is_ok_and(|v| v == "1") {
            threads.insert(0, 1);
        }
        for t in threads {
            let pool = Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .unwrap(),
            );
            let solid = sc_array(two, cell, phi);
            let nsolid = solid.iter().filter(|&&s| s).count();
            let porous = measure_two_alone(two_component(two, solid, pool.clone()), reps);
            let layers = if t == 2 {
                m2
            } else {
                measure_two_alone(two_component(two, vec![false; two * two * two], pool), reps)
            };
            println!(
                "two-component {two}³, {t} thread{}: layers {layers:.2} MLUPS; simple-cubic spheres (cell {cell}, solid fraction {phi}, {nsolid} solid nodes) {porous:.2} MLUPS (every node counted)",
                if t == 1 { "" } else { "s" }
            );
        }
    }
}
