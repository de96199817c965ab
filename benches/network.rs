//! `cargo bench --bench network`: all metrics of a 20 000-particle contact network of
//! mean degree ≈ 6 (a random geometric graph on a periodic unit cube, like a contact
//! network), on 1 and 2 threads: median time per stage and the speed-up.
//!
//! Environment: `LBDEM_BENCH_NODES=20000`, `LBDEM_BENCH_REPS=5`.

use std::time::Instant;

use testkit::median;

use network::{Contact, NetworkOptions, Timings, metrics_timed};

/// `n` points on the periodic unit cube joined when closer than the radius giving
/// mean degree `k`; binned in cells of that radius.
fn contact_network(n: usize, k: f64, seed: u64) -> Vec<Contact> {
    let r = (k / (n as f64 * 4.0 / 3.0 * std::f64::consts::PI)).cbrt();
    let mut rng = testkit::Lcg::new(seed);
    let mut next = || rng.uniform();
    let pts: Vec<[f64; 3]> = (0..n).map(|_| [next(), next(), next()]).collect();
    let m = (1.0 / r).floor() as usize;
    let cell = |p: &[f64; 3]| p.map(|x| ((x * m as f64) as usize).min(m - 1));
    let mut bins = vec![Vec::new(); m * m * m];
    for (i, p) in pts.iter().enumerate() {
        let c = cell(p);
        bins[c[0] + m * (c[1] + m * c[2])].push(i);
    }
    let mut out = Vec::new();
    for (i, p) in pts.iter().enumerate() {
        let c = cell(p);
        for dz in [m - 1, 0, 1] {
            for dy in [m - 1, 0, 1] {
                for dx in [m - 1, 0, 1] {
                    let b = (c[0] + dx) % m + m * ((c[1] + dy) % m + m * ((c[2] + dz) % m));
                    for &j in &bins[b] {
                        if j <= i {
                            continue;
                        }
                        let d2: f64 = (0..3)
                            .map(|a| {
                                let d = (p[a] - pts[j][a]).abs();
                                d.min(1.0 - d).powi(2)
                            })
                            .sum();
                        if d2 < r * r {
                            out.push(Contact {
                                i: i as u64,
                                j: j as u64,
                                normal_force: 1.0 + next(),
                                tangential_force: 0.0,
                                bonded: false,
                            });
                        }
                    }
                }
            }
        }
    }
    out
}

fn main() {
    let n: usize = std::env::var("LBDEM_BENCH_NODES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20_000);
    let reps: usize = std::env::var("LBDEM_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let contacts = contact_network(n, 6.0, 7);
    let ids: Vec<u64> = (0..n as u64).collect();
    println!(
        "lbdem network bench: {n} particles, {} contacts, {reps} repetitions (medians)",
        contacts.len()
    );
    let mut totals = Vec::new();
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut runs: Vec<(Timings, f64)> = Vec::new();
        let mut last = None;
        for _ in 0..reps {
            let t0 = Instant::now();
            let (m, t) =
                pool.install(|| metrics_timed(Some(&ids), &contacts, &NetworkOptions::default()));
            runs.push((t, t0.elapsed().as_secs_f64()));
            last = Some(m);
        }
        let m = last.unwrap();
        let med = |f: &dyn Fn(&Timings) -> f64| median(runs.iter().map(|r| f(&r.0)).collect());
        let total = median(runs.iter().map(|r| r.1).collect());
        println!(
            "threads {threads}: build {:.3} s, degree {:.4} s, clustering {:.4} s, shortest paths {:.3} s, chains {:.4} s, total {:.3} s",
            med(&|t| t.build),
            med(&|t| t.degree),
            med(&|t| t.clustering),
            med(&|t| t.paths),
            med(&|t| t.chains),
            total
        );
        if threads == 1 {
            println!(
                "  mean degree {:.3}, C {:.4}, L(LCC) {:.3} over {:.1}% of nodes, strong fraction {:.3}",
                m.degree.mean_degree,
                m.clustering.average,
                m.paths.mean_lcc,
                100.0 * m.paths.lcc_fraction,
                m.chains.strong_fraction
            );
        }
        totals.push(total);
    }
    println!(
        "speed-up 2 threads over 1: {:.2}×  (goal: all metrics < 2 s on 2 cores)",
        totals[0] / totals[1]
    );
}
