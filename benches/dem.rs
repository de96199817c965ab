//! `cargo bench --bench dem`: particle-steps per second of a dense packing of ~15 000
//! spheres (radii uniform within ±5% of 0.5 mm, 2650 kg/m³, E = 1e8 Pa, ν = 0.3,
//! friction 0.45, Δt = 0.15 Δt_Rayleigh) in a box of six walls, unbonded and fully
//! bonded, on 1 and 2 threads: per wall-clock second and per CPU-second (process CPU
//! time from /proc/self/stat), medians of the repetitions.
//!
//! Environment: `LBDEM_BENCH_REPS=3`, `LBDEM_BENCH_STEPS=1000`, `LBDEM_BENCH_ONLY`
//! (e.g. `unbonded-1`: only that row, for profiling), `LBDEM_BENCH_LAMMPS=DIR`: write
//! the unbonded packing as `DIR/packing.data` and the matching LAMMPS parameters as
//! `DIR/vars` (`-var` arguments for `benches/lammps/in.hertz`), then stop — the
//! side-by-side run of `benches/lammps/run.sh`; `LBDEM_BENCH_SHUFFLE=1`: the spheres in
//! a random order in memory (as a generator without spatial order would leave them),
//! to measure what the memory order costs; `LBDEM_BENCH_SORT=1`: the spheres renumbered
//! in spatial order (`DemSystem::sort_spatially`) before bonding, as the sand-production
//! case does after its compaction.

use std::sync::Arc;
use std::time::Instant;

use testkit::median;

use dem::math::{Real, Vec3};
use dem::{BondParams, DemParams, DemSystem, Material, Particles, Wall};

/// Process CPU time (user + system) in seconds, Linux.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |k: usize| f.get(k).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn packing(bonded: bool, pool: Arc<rayon::ThreadPool>) -> DemSystem {
    let m = Material {
        density: 2650.0,
        young: 1e8,
        poisson: 0.3,
        friction: 0.45,
        restitution: 0.5,
        rolling_friction: 0.0,
    };
    let r = 5e-4;
    let (nx, ny, nz) = (25usize, 25usize, 24usize);
    let s = 1.975 * r;
    let mut rng = testkit::Lcg::new(99u64);
    let mut rnd = || rng.uniform();
    let mut p = Particles::new();
    let mut spheres = Vec::new();
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let x = Vec3::new(i as Real + 0.5, j as Real + 0.5, k as Real + 0.5) * s;
                spheres.push((x, r * (0.95 + 0.1 * rnd())));
            }
        }
    }
    if std::env::var("LBDEM_BENCH_SHUFFLE").is_ok() {
        for a in (1..spheres.len()).rev() {
            let b = ((rnd() * (a + 1) as Real) as usize).min(a);
            spheres.swap(a, b);
        }
    }
    for (x, rad) in spheres {
        p.add(x, rad, m.density, 0);
    }
    let hi = Vec3::new(nx as Real, ny as Real, nz as Real) * s;
    let walls = vec![
        Wall::new(Vec3::zeros(), Vec3::x(), m),
        Wall::new(hi, -Vec3::x(), m),
        Wall::new(Vec3::zeros(), Vec3::y(), m),
        Wall::new(hi, -Vec3::y(), m),
        Wall::new(Vec3::zeros(), Vec3::z(), m),
        Wall::new(hi, -Vec3::z(), m),
    ];
    let dt = 0.15 * p.rayleigh_time_step(&[m]);
    let mut sys = DemSystem::new(
        p,
        vec![m],
        walls,
        DemParams {
            dt,
            ..Default::default()
        },
    )
    .unwrap()
    .with_pool(pool);
    if std::env::var("LBDEM_BENCH_SORT").is_ok() {
        sys.sort_spatially();
    }
    if bonded {
        sys.bond_touching(&BondParams::new(1e9, 2e7), 0.0);
    }
    sys
}

fn main() {
    let reps: usize = std::env::var("LBDEM_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let steps: u64 = std::env::var("LBDEM_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1000);
    if let Ok(dir) = std::env::var("LBDEM_BENCH_LAMMPS") {
        write_lammps(std::path::Path::new(&dir));
        return;
    }
    println!("lbdem dem bench: dense packing, {steps} steps × {reps} repetitions (medians)");
    println!(
        "{:>9} {:>8} {:>10} {:>12} {:>18} {:>22}",
        "bonds", "threads", "particles", "coordination", "particle-steps/s", "particle-steps/CPU-s"
    );
    for bonded in [false, true] {
        for threads in [1usize, 2] {
            let name = format!("{}-{threads}", if bonded { "bonded" } else { "unbonded" });
            if std::env::var("LBDEM_BENCH_ONLY").is_ok_and(|only| only != name) {
                continue;
            }
            let pool = Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap(),
            );
            let mut sys = packing(bonded, pool);
            sys.run(20);
            let n = sys.particles.len() as f64;
            let contacts = sys.contacts().len() as f64;
            let (mut wall, mut cpu) = (Vec::new(), Vec::new());
            for _ in 0..reps {
                let (t0, c0) = (Instant::now(), cpu_seconds());
                sys.run(steps);
                let (dt, dc) = (t0.elapsed().as_secs_f64(), cpu_seconds() - c0);
                wall.push(n * steps as f64 / dt);
                cpu.push(n * steps as f64 / dc.max(1e-9));
            }
            println!(
                "{:>9} {:>8} {:>10} {:>12.2} {:>18.3e} {:>22.3e}",
                if bonded { "bonded" } else { "unbonded" },
                threads,
                n,
                2.0 * contacts / n,
                median(wall),
                median(cpu)
            );
        }
    }
    println!("goal: ≥ 8e6 (unbonded) and ≥ 5e6 (bonded) particle-steps per CPU-second on one core");
}

/// The unbonded bench packing for LAMMPS: its data file and the `gran/hertz/history`
/// parameters of the same law (`units si`): LAMMPS's Hertz force is
/// `√(δ R*) (k_n δ − m* γ_n v_n)` and its tangential spring `√(δ R*) k_t Δs`, so
/// `k_n = 4/3 E*` and `k_t = 8 G*` give lbdem's `4/3 E* √R* δ^{3/2}` and
/// `8 G* √(R* δ) ξ`; the same step, skin, friction and walls.
fn write_lammps(dir: &std::path::Path) {
    let pool = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap(),
    );
    let sys = packing(false, pool);
    let data = lbdem::output::lammps_data(&sys).expect("six walls");
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("packing.data"), data).unwrap();
    let m = &sys.materials[0];
    let e_star = m.young / (2.0 * (1.0 - m.poisson * m.poisson));
    let g_star = m.young / (4.0 * (2.0 - m.poisson) * (1.0 + m.poisson));
    let (kn, kt) = (4.0 / 3.0 * e_star, 8.0 * g_star);
    // Normal damping: a moderate γ_n (its value does not change the cost).
    let r_mean = sys.particles.radius.iter().sum::<Real>() / sys.particles.len() as Real;
    let skin = 0.2 * r_mean; // lbdem's default: 0.1 × the mean diameter
    let vars = format!(
        "-var data {} -var kn {kn:e} -var kt {kt:e} -var gn 1.0e5 -var mu {} -var dt {:e} -var skin {skin:e} \
         -var xlo {:e} -var xhi {:e} -var ylo {:e} -var yhi {:e} -var zlo {:e} -var zhi {:e}\n",
        dir.join("packing.data").display(),
        m.friction,
        sys.params.dt,
        sys.walls[0].point.x,
        sys.walls[1].point.x,
        sys.walls[2].point.y,
        sys.walls[3].point.y,
        sys.walls[4].point.z,
        sys.walls[5].point.z,
    );
    std::fs::write(dir.join("vars"), vars).unwrap();
    println!(
        "wrote {} ({} spheres) and {}",
        dir.join("packing.data").display(),
        sys.particles.len(),
        dir.join("vars").display()
    );
}
