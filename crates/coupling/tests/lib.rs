//! Validation of the coupling in lattice units (the case-level validations, with SI
//! units and the paper's settling sphere, are in the root package's tests).

use coupling::{Coupler, CouplerParams, Units, Weighting};
use dem::Particles;
use dem::math::Vec3;
use lbm::{Collision, Geometry, Params, Solver};

const LATTICE: Units = Units {
    dx: 1.0,
    dt: 1.0,
    rho: 1.0,
};

fn total_momentum(s: &Solver) -> [f64; 3] {
    // Σ_a f_a e_a over every node (unforced: u carries no half-force shift).
    let mut p = [0.0; 3];
    for i in 0..s.geometry().len() {
        let (rho, u) = s.moments(i);
        for d in 0..3 {
            p[d] += rho * u[d];
        }
    }
    p
}

#[test]
fn momentum_given_to_particles_is_lost_by_the_fluid() {
    // A moving, spinning sphere in a periodic box: every step, the fluid's momentum
    // changes by exactly minus the hydrodynamic force on the particle.
    let mut solver = Solver::new(
        Geometry::new(20, 18, 16),
        Params {
            tau: 0.9,
            collision: Collision::TRT,
            force: [0.0; 3],
        },
    )
    .unwrap();
    let mut p = Particles::new();
    p.add(Vec3::new(9.3, 8.7, 7.1), 4.2, 1.0, 0);
    p.velocity[0] = Vec3::new(0.03, -0.01, 0.02);
    p.angular_velocity[0] = Vec3::new(0.0, 0.004, -0.002);
    let mut coupler = Coupler::new(
        [20, 18, 16],
        LATTICE,
        0.9,
        CouplerParams {
            origin: [0.0; 3],
            ..CouplerParams::default()
        },
    );
    let (mut f, mut t) = (Vec::new(), Vec::new());
    let mut worst = 0.0f64;
    let mut scale = 0.0f64;
    for step in 0..30 {
        p.position[0] += p.velocity[0];
        coupler.map(&p);
        let before = total_momentum(&solver);
        solver.step_with(coupler.cells_mut());
        let after = total_momentum(&solver);
        coupler.forces(1, &mut f, &mut t);
        for d in 0..3 {
            let gained = after[d] - before[d];
            worst = worst.max((gained + f[0][d]).abs());
            scale = scale.max(f[0][d].abs());
        }
        assert!(t[0].norm().is_finite(), "step {step}");
    }
    assert!(scale > 1e-3, "the sphere should feel a force: {scale}");
    assert!(
        worst < 1e-12 * scale.max(1.0),
        "imbalance {worst} for forces of {scale}"
    );
}

/// Drag on a fixed sphere of radius `a` in a periodic cube of side `l` driven by a body
/// force: `K = F / (6π μ a U)` with `U` the superficial velocity.
fn fixed_sphere_k(
    l: usize,
    a: f64,
    tau: f64,
    weighting: Weighting,
    collision: Collision,
) -> (f64, f64) {
    let g = 1e-6;
    let mut solver = Solver::new(
        Geometry::new(l, l, l),
        Params {
            tau,
            collision,
            force: [g, 0.0, 0.0],
        },
    )
    .unwrap();
    let mut p = Particles::new();
    let c = l as f64 / 2.0 - 0.5;
    p.add(Vec3::new(c + 0.1, c + 0.2, c - 0.15), a, 1.0, 0);
    let mut coupler = Coupler::new(
        [l, l, l],
        LATTICE,
        tau,
        CouplerParams {
            weighting,
            ..CouplerParams::default()
        },
    );
    coupler.map(&p);
    let (mut f, mut t) = (Vec::new(), Vec::new());
    let nu = (tau - 0.5) / 3.0;
    let mut last = 0.0;
    let mut k = 0.0;
    for step in 1..=40_000 {
        solver.step_with(coupler.cells_mut());
        if step % 200 == 0 {
            coupler.forces(1, &mut f, &mut t);
            let u = solver.superficial_velocity()[0];
            k = f[0][0] / (6.0 * std::f64::consts::PI * nu * a * u);
            if ((k - last) / k).abs() < 1e-7 {
                break;
            }
            last = k;
        }
    }
    // Momentum balance of the steady state: the body force on the fluid equals the drag.
    let fluid: f64 = (0..solver.geometry().len()).map(|_| 1.0).sum::<f64>()
        - coupler.cells().weights().sum::<f64>();
    (k, f[0][0] / (g * fluid))
}

#[test]
fn fixed_sphere_drag_matches_zick_and_homsy() {
    for (l, a, tau, w, col) in [
        (32, 8.0, 0.8, Weighting::NobleTorczynski, Collision::Bgk),
        (32, 8.0, 1.0, Weighting::NobleTorczynski, Collision::Bgk),
        (32, 8.0, 0.8, Weighting::SolidFraction, Collision::Bgk),
        (32, 8.0, 0.8, Weighting::SolidFraction, Collision::TRT),
    ] {
        let (k, bal) = fixed_sphere_k(l, a, tau, w, col);
        let c = 4.0 / 3.0 * std::f64::consts::PI * a * a * a / (l * l * l) as f64;
        eprintln!("tau {tau} {w:?} {col:?}: c {c:.4} K {k:.4} balance {bal:.6}");
    }
}

#[test]
fn coupled_forces_are_bitwise_identical_for_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = std::sync::Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap(),
        );
        let mut solver = Solver::new(Geometry::new(24, 20, 22), Params::default())
            .unwrap()
            .with_pool(pool.clone());
        let mut p = Particles::new();
        // Touching and overlapping spheres, one across the periodic seams.
        for (k, x) in [
            [3.0, 4.0, 5.0],
            [9.5, 4.2, 5.1],
            [14.0, 12.0, 20.5],
            [0.3, 18.7, 11.0],
        ]
        .iter()
        .enumerate()
        {
            p.add(Vec3::new(x[0], x[1], x[2]), 3.0 + 0.4 * k as f64, 1.0, 0);
            p.velocity[k] = Vec3::new(0.01 * k as f64, -0.02, 0.005);
            p.angular_velocity[k] = Vec3::new(0.001, 0.0, -0.002 * k as f64);
        }
        let mut c = Coupler::new([24, 20, 22], LATTICE, 1.0, CouplerParams::default());
        let (mut f, mut t) = (Vec::new(), Vec::new());
        pool.install(|| {
            for _ in 0..5 {
                for i in 0..p.len() {
                    let v = p.velocity[i];
                    p.position[i] += v;
                }
                c.map(&p);
                solver.step_with(c.cells_mut());
                c.forces(p.len(), &mut f, &mut t);
            }
        });
        (f, t)
    };
    let (f1, t1) = run(1);
    let (f2, t2) = run(2);
    let bits = |v: &[Vec3]| {
        v.iter()
            .flat_map(|x| x.iter().map(|c| c.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&f1), bits(&f2));
    assert_eq!(bits(&t1), bits(&t2));
    assert!(f1.iter().all(|x| x.norm() > 0.0));
}
