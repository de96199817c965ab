//! Validation of the DEM against Hertz theory, restitution, rigid-body impact theory,
//! bond strength, servo walls, energy conservation, the outlet, and thread counts.

use std::sync::Arc;

use dem::math::{Real, Vec3};
use dem::{
    BondModel, BondParams, BreakMode, DemParams, DemSystem, Material, Particles, Servo, Wall,
};

fn material(young: Real, poisson: Real, density: Real, e: Real, friction: Real) -> Material {
    Material {
        density,
        young,
        poisson,
        friction,
        restitution: e,
        rolling_friction: 0.0,
    }
}

/// Hertz theory of an elastic normal impact at relative speed v of effective mass m*,
/// radius R* and modulus E*: (duration, max overlap, max force). Johnson (1985) §11.4:
/// δ_max = (15 m* v² / (16 E* √R*))^{2/5}, t_c = 2.9432 δ_max / v.
fn hertz(m: Real, r: Real, e_star: Real, v: Real) -> (Real, Real, Real) {
    let d = (15.0 * m * v * v / (16.0 * e_star * r.sqrt())).powf(0.4);
    let f = 4.0 / 3.0 * e_star * r.sqrt() * d.powf(1.5);
    (2.943_24 * d / v, d, f)
}

struct Impact {
    duration: Real,
    max_overlap: Real,
    max_force: Real,
    v_out: Vec3,
    w_out: Vec3,
}

/// Runs an impact of particle 0 (on particle 1 or a wall) until contact ends.
fn impact(
    mut sys: DemSystem,
    overlap_of: impl Fn(&DemSystem) -> Real,
    force_of: impl Fn(&DemSystem) -> Real,
) -> Impact {
    let (mut dur, mut dmax, mut fmax, mut touched) = (0.0, 0.0f64, 0.0f64, false);
    for _ in 0..2_000_000 {
        sys.step();
        let d = overlap_of(&sys);
        if d > 0.0 {
            touched = true;
            dur += sys.params.dt;
            dmax = dmax.max(d);
            fmax = fmax.max(force_of(&sys));
        } else if touched {
            break;
        }
    }
    Impact {
        duration: dur,
        max_overlap: dmax,
        max_force: fmax,
        v_out: sys.particles.velocity[0],
        w_out: sys.particles.angular_velocity[0],
    }
}

fn wall_impact(m: Material, r: Real, v: Vec3, dt_fraction: Real) -> (Impact, DemSystem) {
    let mut p = Particles::new();
    p.add(Vec3::new(0.0, 0.0, r * 1.0001), r, m.density, 0);
    p.velocity[0] = v;
    let wall = Wall::new(Vec3::zeros(), Vec3::z(), m);
    let dt = dt_fraction * p.rayleigh_time_step(&[m]);
    let sys = DemSystem::new(
        p,
        vec![m],
        vec![wall],
        DemParams {
            dt,
            ..Default::default()
        },
    )
    .unwrap();
    let copy = DemSystem::new(
        sys.particles.clone(),
        sys.materials.clone(),
        sys.walls.clone(),
        sys.params.clone(),
    )
    .unwrap();
    let res = impact(
        sys,
        |s| s.particles.radius[0] - s.particles.position[0].z,
        |s| s.walls[0].force.norm(),
    );
    (res, copy)
}

#[test]
fn elastic_normal_impact_matches_hertz_theory_sphere_sphere_and_sphere_wall() {
    let sets = [
        material(1e8, 0.3, 2650.0, 1.0, 0.0),
        material(7e10, 0.22, 2500.0, 1.0, 0.0),
    ];
    for (k, m) in sets.iter().enumerate() {
        let r = [5e-4, 1e-3][k];
        let v = [0.5, 2.0][k];
        let e_star = 1.0 / (2.0 * (1.0 - m.poisson * m.poisson) / m.young);
        // Sphere–sphere: two equal spheres approaching at ±v/2.
        let mut p = Particles::new();
        p.add(Vec3::new(-r * 1.0001, 0.0, 0.0), r, m.density, 0);
        p.add(Vec3::new(r * 1.0001, 0.0, 0.0), r, m.density, 0);
        p.velocity[0] = Vec3::new(0.5 * v, 0.0, 0.0);
        p.velocity[1] = Vec3::new(-0.5 * v, 0.0, 0.0);
        let mass = p.mass[0];
        let dt = 0.01 * p.rayleigh_time_step(&[*m]);
        let sys = DemSystem::new(
            p,
            vec![*m],
            vec![],
            DemParams {
                dt,
                ..Default::default()
            },
        )
        .unwrap();
        let res = impact(
            sys,
            |s| 2.0 * r - (s.particles.position[1] - s.particles.position[0]).norm(),
            |s| s.particles.force[1].norm(),
        );
        let (t, d, f) = hertz(0.5 * mass, 0.5 * r, e_star, v);
        for (name, got, want) in [
            ("duration", res.duration, t),
            ("overlap", res.max_overlap, d),
            ("force", res.max_force, f),
        ] {
            eprintln!(
                "set {k} sphere–sphere {name}: relative error {:.2e}",
                got / want - 1.0
            );
            assert!(
                (got / want - 1.0).abs() < 0.01,
                "set {k} sphere–sphere {name}: {got:e} vs Hertz {want:e}"
            );
        }
        // Sphere–wall of the same material: R* = r, m* = m.
        let (res, _) = wall_impact(*m, r, Vec3::new(0.0, 0.0, -v), 0.01);
        let (t, d, f) = hertz(mass, r, e_star, v);
        for (name, got, want) in [
            ("duration", res.duration, t),
            ("overlap", res.max_overlap, d),
            ("force", res.max_force, f),
        ] {
            eprintln!(
                "set {k} sphere–wall {name}: relative error {:.2e}",
                got / want - 1.0
            );
            assert!(
                (got / want - 1.0).abs() < 0.01,
                "set {k} sphere–wall {name}: {got:e} vs Hertz {want:e}"
            );
        }
        assert!(
            (res.v_out.z / v - 1.0).abs() < 1e-3,
            "elastic rebound {}",
            res.v_out.z
        );
    }
}

#[test]
fn measured_restitution_matches_the_requested_one() {
    for e in [0.2, 0.4, 0.6, 0.8, 0.95] {
        for v in [0.1, 1.0] {
            let m = material(1e8, 0.3, 2650.0, e, 0.0);
            let (res, _) = wall_impact(m, 5e-4, Vec3::new(0.0, 0.0, -v), 0.02);
            let measured = res.v_out.z / v;
            eprintln!(
                "restitution e = {e}, v = {v}: measured {measured:.5} (error {:.2e})",
                measured / e - 1.0
            );
            assert!(
                (measured / e - 1.0).abs() < 0.01,
                "e = {e}, v = {v}: measured {measured}"
            );
        }
    }
}

#[test]
fn oblique_impact_in_the_sliding_regime_follows_rigid_body_impulse_theory() {
    // Gross sliding throughout when tan θ > 7/2 μ (1 + e): the tangential impulse is
    // μ (1 + e) m v_n, so v_t' = v_t − μ(1+e) v_n and ω' = 5 μ (1+e) v_n / (2 r).
    let (mu, e, r) = (0.3, 0.5, 5e-4);
    let (vn, vt) = (0.5, 2.0);
    assert!(vt / vn > 3.5 * mu * (1.0 + e));
    let m = material(1e8, 0.3, 2650.0, e, mu);
    let (res, _) = wall_impact(m, r, Vec3::new(vt, 0.0, -vn), 0.02);
    let en = res.v_out.z / vn;
    let vt_exact = vt - mu * (1.0 + en) * vn;
    let w_exact = 2.5 * mu * (1.0 + en) * vn / r;
    eprintln!(
        "oblique sliding: v_t' error {:.2e}, ω' error {:.2e}",
        res.v_out.x / vt_exact - 1.0,
        res.w_out.y / w_exact - 1.0
    );
    assert!(
        (res.v_out.x / vt_exact - 1.0).abs() < 0.01,
        "v_t' {} vs {vt_exact}",
        res.v_out.x
    );
    // Friction at the bottom spins the sphere forward: +y for motion along +x.
    assert!(
        (res.w_out.y / w_exact - 1.0).abs() < 0.01,
        "ω' {} vs {w_exact}",
        res.w_out.y
    );
    let angle = (res.v_out.x / res.v_out.z).atan();
    let angle_exact = (vt_exact / (e * vn)).atan();
    assert!(
        (angle / angle_exact - 1.0).abs() < 0.01,
        "rebound angle {angle} vs {angle_exact}"
    );
}

#[test]
fn oblique_impact_in_the_sticking_regime_keeps_the_rigid_body_invariants() {
    // tan θ = v_t / v_n well below 7/2 μ (1 + e): rigid-body impulse theory has the
    // contact point stick (Walton 1993; Maw, Barber & Fawcett 1976). What holds for any
    // contact law acting at the contact point: the angular momentum about it is kept,
    // v_t' + (2/5) r ω' = v_t, and the tangential impulse stays inside the Coulomb bound
    // μ (1 + e) m v_n. Rigid bodies end rolling (v_t' = 5/7 v_t); with the Mindlin
    // spring's compliance the contact point rebounds instead (Maw et al.'s sticking
    // regime), so v_t' is checked against an independent fine-step integration of the
    // same law: Hertz normal force, tangential spring k_t √δ ξ capped at μ F_n. (The
    // contact does not slip at first: F_t / F_n starts at (k_t/k_n)(v_t/v_n) = 0.37 < μ.)
    let (mu, r, nu) = (0.45, 5e-4, 0.3);
    let m = material(1e8, nu, 2650.0, 1.0, mu);
    let (vn, vt) = (0.5, 0.15);
    assert!(vt / vn < 3.5 * mu * 2.0);
    // The net tangential impulse is a small difference of the spring's push and pull:
    // at Δt = 0.02 Δt_R the spin after impact is 5% low, at 0.005 1.1%, at 0.0025 0.2%
    // (first order in Δt, from the spring increment and the partial first and last
    // steps of the contact); this test checks the law at a converged step.
    let (res, _) = wall_impact(m, r, Vec3::new(vt, 0.0, -vn), 0.0025);
    let en = res.v_out.z / vn;
    assert!((en - 1.0).abs() < 1e-3, "elastic normal rebound {en}");
    let moment = res.v_out.x + 0.4 * r * res.w_out.y;
    let jt = vt - res.v_out.x; // tangential impulse per unit mass
    eprintln!(
        "oblique sticking: v_t'/v_t = {:.4} (rigid rolling 5/7 = {:.4}), r ω'/v_t = {:.4}, \
         angular momentum error {:.2e}, impulse / Coulomb bound {:.3}",
        res.v_out.x / vt,
        5.0 / 7.0,
        r * res.w_out.y / vt,
        moment / vt - 1.0,
        jt / (mu * (1.0 + en) * vn)
    );
    assert!(
        (moment / vt - 1.0).abs() < 1e-3,
        "angular momentum {moment} vs {vt}"
    );
    assert!(jt > 0.0 && jt < mu * (1.0 + en) * vn, "impulse {jt}");

    // The reference: the same contact law integrated by symplectic Euler at 200 000 steps per
    // Hertz contact time, from first contact to separation.
    let e_star = m.young / (2.0 * (1.0 - nu * nu));
    let g_star = m.young / (4.0 * (2.0 - nu) * (1.0 + nu));
    let mass = m.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let (kn, kt) = (4.0 / 3.0 * e_star * r.sqrt(), 8.0 * g_star * r.sqrt());
    let (hertz_t, _, _) = hertz(mass, r, e_star, vn);
    let h = hertz_t / 200_000.0;
    let (mut delta, mut u, mut xi, mut v, mut w) = (0.0f64, vn, 0.0f64, vt, 0.0f64);
    loop {
        delta += u * h;
        if delta <= 0.0 {
            break;
        }
        let f_n = kn * delta.powf(1.5);
        let k = kt * delta.sqrt();
        xi += (v - r * w) * h; // contact-point slip: v_x − r ω_y
        let mut f_t = -k * xi;
        if f_t.abs() > mu * f_n {
            f_t = -mu * f_n * xi.signum();
            xi = -f_t / k;
        }
        u -= f_n / mass * h;
        v += f_t / mass * h;
        w -= r * f_t / (0.4 * mass * r * r) * h;
    }
    eprintln!(
        "oblique sticking reference: v_t'/v_t = {:.4}, r ω'/v_t = {:.4}",
        v / vt,
        r * w / vt
    );
    assert!(
        (res.v_out.x / v - 1.0).abs() < 0.01,
        "v_t' {} vs {v}",
        res.v_out.x
    );
    assert!(
        (res.w_out.y / w - 1.0).abs() < 0.01,
        "ω' {} vs {w}",
        res.w_out.y
    );
}

/// Two held spheres of radius 0.5 mm (E = 10⁸ Pa, restitution 0.5, friction 0.45)
/// overlapping by `overlap` (m), unbonded, at 0.1 Rayleigh steps.
fn held_pair(overlap: Real) -> DemSystem {
    let m = material(1e8, 0.3, 2650.0, 0.5, 0.45);
    let r = 5e-4;
    let mut p = Particles::new();
    p.add(Vec3::zeros(), r, m.density, 0);
    p.add(Vec3::new(2.0 * r - overlap, 0.0, 0.0), r, m.density, 0);
    p.fixed[0] = true;
    p.fixed[1] = true;
    let dt = 0.1 * p.rayleigh_time_step(&[m]);
    DemSystem::new(
        p,
        vec![m],
        vec![],
        DemParams {
            dt,
            ..Default::default()
        },
    )
    .unwrap()
}

fn bonded_pair(sigma: Real) -> DemSystem {
    let mut sys = held_pair(0.0);
    assert_eq!(sys.bond_touching(&BondParams::new(sigma, 1e8), 1e-9), 1);
    sys
}

/// Two free touching spheres of radius `r` (E = 10⁸ Pa, restitution `e`), unbonded, at
/// a step of 1 ns.
fn free_pair(e: Real, r: Real) -> DemSystem {
    let m = material(1e8, 0.3, 2650.0, e, 0.45);
    let mut p = Particles::new();
    p.add(Vec3::zeros(), r, m.density, 0);
    p.add(Vec3::new(2.0 * r, 0.0, 0.0), r, m.density, 0);
    DemSystem::new(
        p,
        vec![m],
        vec![],
        DemParams {
            dt: 1e-9,
            ..Default::default()
        },
    )
    .unwrap()
}

/// A free bonded pair of equal spheres (restitution `e`) at `fraction` × the critical
/// step its lone-pair analysis gives, set moving sideways and apart: the largest
/// distance of sphere 1's contact point from where it was bonded, over `steps`, in units
/// of the initial relative speed over the shear mode's frequency (the amplitude the
/// motion starts with), or infinity once that passes 10⁶.
fn bonded_pair_amplitude(e: Real, fraction: Real, steps: usize) -> Real {
    let r = 5e-4;
    let mut sys = free_pair(e, r);
    // Stiff, unbreakable bonds: their step is far below the Rayleigh one.
    let mut bp = BondParams::new(1e30, 1e10);
    bp.stiffness_ratio = 2.5;
    assert_eq!(sys.bond_touching(&bp, 1e-9), 1);
    // The analysis by hand: normal mode ω² = k_n (2/m), shear–rotation mode
    // ω² = k_s (2/m + 2 r²/I) = 7 k_s / m = 2.8 k_n / m, damping ratio β √(7/2).
    let mass = sys.particles.mass[0];
    let kn = bp.modulus * std::f64::consts::PI * r * r / (2.0 * r);
    let w2 = 2.8 * kn / mass;
    let beta = {
        let l = e.ln();
        -l / (std::f64::consts::PI.powi(2) + l * l).sqrt()
    };
    let zeta = beta * 3.5f64.sqrt();
    let by_hand = 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta) / w2.sqrt();
    let critical = sys.bond_critical_step();
    // Lanczos finds the lone pair's stiffest mode exactly, and the network's critical
    // step of a lone pair is the pair's.
    let lanczos = sys.bond_highest_mode();
    assert!(
        (lanczos / w2 - 1.0).abs() < 1e-9,
        "Lanczos's highest mode {lanczos:e} against {w2:e} by hand"
    );
    let network = sys.bond_network_critical_step();
    assert!(
        (network / by_hand - 1.0).abs() < 1e-9,
        "the network's critical step {network:e} s against {by_hand:e} s by hand"
    );
    assert!(
        (critical / by_hand - 1.0).abs() < 1e-12,
        "critical step {critical:e} s against {by_hand:e} s by hand"
    );
    assert_eq!(sys.bond_time_step(), dem::BOND_STEP_SAFETY * critical);
    sys.params.dt = fraction * critical;
    let v = 1e-4;
    sys.particles.velocity[1] = Vec3::new(0.3 * v, v, 0.0);
    sys.particles.velocity[0] = -sys.particles.velocity[1];
    let scale = v / w2.sqrt();
    let start = sys.particles.position[1] - Vec3::new(r, 0.0, 0.0);
    let mut most: Real = 0.0;
    for _ in 0..steps {
        sys.step();
        let n = (sys.particles.position[1] - sys.particles.position[0]).normalize();
        let contact = sys.particles.position[1] - n * r;
        let d = (contact - start).norm() / scale;
        if !(d < 1e6) {
            return Real::INFINITY;
        }
        most = most.max(d);
    }
    most
}

/// A free bonded pair of equal spheres, the grains' contact restitution 0.3 and the
/// bonds' `bond_e`, set moving apart along its axis at `v`: the relative normal velocity
/// when the pair is back at its rest length, over `v` (negative: moving together).
/// The normal mode is a linear oscillator of damping ratio β(e), so that this is −e
/// of the restitution the dashpots were calibrated to (x = v/ω_d e^{−βωt} sin ω_d t).
fn bonded_pair_rebound(bond_e: Option<Real>) -> Real {
    let r = 5e-4;
    let mut sys = free_pair(0.3, r);
    let mut bp = BondParams::new(1e30, 1e9);
    bp.restitution = bond_e;
    assert_eq!(sys.bond_touching(&bp, 1e-9), 1);
    // A thousandth of the normal mode's period: ω² = 2 k_n / m.
    let kn = bp.modulus * std::f64::consts::PI * r * r / (2.0 * r);
    let w = (2.0 * kn / sys.particles.mass[0]).sqrt();
    sys.params.dt = 2.0 * std::f64::consts::PI / w / 1000.0;
    let v = 1e-3;
    sys.particles.velocity[1] = Vec3::new(0.5 * v, 0.0, 0.0);
    sys.particles.velocity[0] = -sys.particles.velocity[1];
    let rest = 2.0 * r;
    let state = |s: &DemSystem| {
        let p = &s.particles;
        (
            p.position[1].x - p.position[0].x - rest,
            p.velocity[1].x - p.velocity[0].x,
        )
    };
    let mut before = state(&sys);
    for _ in 0..2000 {
        sys.step();
        let now = state(&sys);
        if before.0 > 0.0 && now.0 <= 0.0 {
            // Back at the rest length between the two steps: interpolate.
            let t = before.0 / (before.0 - now.0);
            return (before.1 + t * (now.1 - before.1)) / v;
        }
        before = now;
    }
    panic!("the pair did not come back to its rest length in two periods");
}

#[test]
fn a_bonded_pair_rebounds_with_the_bonds_own_restitution() {
    for (bond_e, expected) in [
        (None, 0.3),
        (Some(1.0), 1.0),
        (Some(0.9), 0.9),
        (Some(0.5), 0.5),
    ] {
        let rebound = bonded_pair_rebound(bond_e);
        eprintln!("bonds' restitution {bond_e:?}: rebound {rebound:.5} (expected −{expected})");
        assert!(
            (rebound + expected).abs() < 2e-3,
            "bonds' restitution {bond_e:?}: the pair rebounds at {rebound} of its speed, not −{expected}"
        );
    }
}

#[test]
fn a_bonded_pair_is_stable_just_below_its_critical_step_and_unstable_just_above() {
    for e in [1.0, 0.5] {
        let below = bonded_pair_amplitude(e, 0.98, 4000);
        let above = bonded_pair_amplitude(e, 1.02, 4000);
        eprintln!(
            "e = {e}: amplitude at 0.98 × the critical step {below:.3}, at 1.02 × {above:.3e}"
        );
        assert!(
            below < 20.0,
            "e = {e}: unstable below the critical step ({below})"
        );
        assert!(
            above.is_infinite(),
            "e = {e}: stable above the critical step ({above})"
        );
    }
}

/// The generator's spec for `count` grains of 0.45–0.55 mm in a loose cube of `side`,
/// compacted isotropically to 0.1 MPa and bonded with `bonds`.
fn cube_packing(
    count: usize,
    side: Real,
    e: Real,
    seed: u64,
    bonds: BondParams,
) -> dem::PackingSpec {
    use dem::{Confinement, PackingSpec, RadiusDistribution};
    PackingSpec {
        count,
        radii: RadiusDistribution::Uniform {
            min: 4.5e-4,
            max: 5.5e-4,
        },
        box_size: Vec3::new(side, side, side),
        origin: Vec3::zeros(),
        hole: None,
        material: material(1e8, 0.3, 2650.0, e, 0.45),
        seed,
        stress: 1e5,
        confinement: Confinement::Isotropic,
        stress_tolerance: 0.01,
        volume_tolerance: 1e-5,
        kinetic_tolerance: 1e-3,
        dt_fraction: 0.2,
        max_steps: 100_000,
        bonds: Some((bonds, 1e-6)),
    }
}

/// A bonded random packing (the generator's, compacted to 0.1 MPa, then bonded where
/// its grains lie and without walls, so that only the bonds hold it), set vibrating at
/// random: the largest kinetic energy over `steps` at `fraction` of its highest mode's
/// critical step, over the energy it starts with, or infinity once that passes 10⁶;
/// with the highest ω² and Gershgorin's bound.
fn bonded_packing_growth(e: Real, fraction: Real, steps: usize) -> (Real, Real, Real) {
    let spec = cube_packing(150, 7e-3, e, 11, BondParams::new(1e30, 1e9));
    let packed = dem::generate_packing(&spec, None).unwrap().system;
    // Lanczos's largest Ritz value has converged at the default number of steps.
    let (at, long) = (
        packed.bond_highest_mode(),
        packed.bond_highest_mode_with(600),
    );
    assert!(
        at <= long * (1.0 + 1e-12) && (1.0 - at / long) < 1e-4,
        "the highest mode {at:e} at the default steps against {long:e} at 600"
    );
    // The compacted grains, bonded where they lie and without walls: only the
    // vibration set below moves them (the packing's own bonds were made before the
    // walls squeezed the sample further, and would give that energy back).
    let mut sys = DemSystem::new(
        packed.particles.clone(),
        vec![spec.material],
        vec![],
        DemParams {
            dt: packed.params.dt,
            gravity: Vec3::zeros(),
            local_damping: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    let made = sys.bond_touching(&spec.bonds.unwrap().0, 1e-6);
    assert_eq!(made, packed.bonds.iter().filter(|b| b.intact).count());
    let (bound, _) = sys.bond_gershgorin_bound();
    let highest = sys.bond_highest_mode();
    let critical = sys.bond_network_critical_step();
    // The step rule's critical step is the network's or below (undamped, Gershgorin's
    // overestimate makes it 0.66× the network's here; damped, 0.90×).
    let rule = sys.bond_critical_step();
    assert!(
        rule <= critical,
        "the rule's critical step {rule:e} s against the network's {critical:e} s"
    );
    eprintln!(
        "e = {e}: the rule's critical step {:.3} × the network's",
        rule / critical
    );
    sys.params.dt = fraction * critical;
    let mut seed = 99u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as Real / (1u64 << 53) as Real - 0.5
    };
    let n = sys.particles.len();
    for i in 0..n {
        sys.particles.velocity[i] = Vec3::new(rnd(), rnd(), rnd()) * 1e-4;
        sys.particles.angular_velocity[i] = Vec3::new(rnd(), rnd(), rnd()) * 0.2;
    }
    let start = sys.particles.kinetic_energy();
    let mut most: Real = 0.0;
    for _ in 0..steps {
        sys.step();
        let k = sys.particles.kinetic_energy() / start;
        if !(k < 1e6) {
            return (Real::INFINITY, highest, bound);
        }
        most = most.max(k);
    }
    (most, highest, bound)
}

#[test]
fn a_bonded_packing_is_stable_just_below_its_highest_modes_critical_step_and_unstable_above() {
    let (below, highest, bound) = bonded_packing_growth(1.0, 0.97, 3000);
    let (above, ..) = bonded_packing_growth(1.0, 1.05, 3000);
    let (damped, ..) = bonded_packing_growth(0.5, 0.97, 3000);
    let (damped_above, ..) = bonded_packing_growth(0.5, 1.1, 3000);
    eprintln!(
        "highest ω² {highest:.4e} (Gershgorin's bound {bound:.4e}, {:.2}×): kinetic energy \
         at most {below:.3}× at 0.97 × the critical step, {above:.3e}× at 1.05 ×; damped: at 0.97 × {damped:.3}×, at 1.1 × {damped_above:.3e}×",
        bound / highest
    );
    assert!(
        highest < bound,
        "the bound {bound} is below the mode {highest}"
    );
    assert!(below < 10.0, "unstable below the critical step ({below})");
    assert!(
        damped < 10.0,
        "damped: unstable below the critical step ({damped})"
    );
    assert!(
        above.is_infinite(),
        "stable above the critical step ({above})"
    );
    assert!(
        damped_above.is_infinite(),
        "damped: stable at 1.1 × the critical step ({damped_above})"
    );
}

#[test]
fn a_bond_breaks_in_tension_and_in_shear_at_its_strength() {
    let sigma = 1e6;
    let r_b: Real = 5e-4;
    let f_max = sigma * std::f64::consts::PI * r_b * r_b;
    // Tension: pull particle 1 away slowly.
    let mut sys = bonded_pair(sigma);
    sys.particles.velocity[1] = Vec3::new(1e-4, 0.0, 0.0);
    let mut steps = 0;
    while sys.breaks.is_empty() && steps < 10_000_000 {
        sys.step();
        steps += 1;
    }
    let b = sys.breaks[0];
    assert_eq!(b.mode, BreakMode::Tension);
    eprintln!(
        "bond tension at break / σ_max S_c = {:.6}",
        b.normal_force / f_max
    );
    assert!(
        b.normal_force >= f_max && b.normal_force / f_max - 1.0 < 0.005,
        "{} vs {f_max}",
        b.normal_force
    );
    assert_eq!((b.i, b.j), (0, 1));
    // After the break the pair carries no tension.
    sys.run(100);
    assert_eq!(sys.particles.force[1], Vec3::zeros());
    // Shear: slide particle 1 sideways.
    let mut sys = bonded_pair(sigma);
    sys.particles.velocity[1] = Vec3::new(0.0, 1e-4, 0.0);
    while sys.breaks.is_empty() {
        sys.step();
    }
    let b = sys.breaks[0];
    assert_eq!(b.mode, BreakMode::Shear);
    eprintln!(
        "bond shear at break / τ_max S_c = {:.6}",
        b.shear_force / f_max
    );
    assert!(
        b.shear_force >= f_max && b.shear_force / f_max - 1.0 < 0.005,
        "{} vs {f_max}",
        b.shear_force
    );
}

/// The Hertz force `k_n δ^{3/2}` of the held pair ([`held_pair`]) at overlap `overlap`:
/// `k_n = 4/3 E* √R*`, `E* = E / (2 (1 − ν²))`, `R* = r/2`.
fn held_pair_hertz(overlap: Real) -> Real {
    let e_star = 1e8 / (2.0 * (1.0 - 0.09));
    4.0 / 3.0 * e_star * (2.5e-4 as Real).sqrt() * overlap.powf(1.5)
}

/// The held pair pressed together to an overlap of 1 µm ([`held_pair`]), bonded by
/// `model` with a soft weak bond (σ_max = τ_max = 1 kPa, E_b = 1 MPa, undamped), then
/// slid apart sideways at 0.1 mm/s until the bond breaks: the pair's normal force just
/// after bonding, and at the step the bond broke the whole tangential force on the
/// moving sphere, the bond's shear force and the pair's Hertz normal force.
fn pressed_bonded_pair_sheared(model: BondModel) -> (Real, Real, Real, Real) {
    let r: Real = 5e-4;
    let mut sys = held_pair(1e-6);
    let mut bp = BondParams::new(1e3, 1e6);
    bp.model = model;
    bp.restitution = Some(1.0); // no dashpot: the bond's force is its springs'
    assert_eq!(sys.bond_touching(&bp, 1e-9), 1);
    let normal_at_bonding = sys.particles.force[1].x; // compression pushes sphere 1 to +x
    sys.particles.velocity[1] = Vec3::new(0.0, 1e-4, 0.0);
    while sys.breaks.is_empty() {
        sys.step();
    }
    let b = sys.breaks[0];
    assert_eq!(b.mode, BreakMode::Shear);
    let x = sys.particles.position[1] - sys.particles.position[0];
    let n = x / x.norm();
    let f = sys.particles.force[1];
    let tangential = (f - n * f.dot(&n)).norm();
    let hertz = held_pair_hertz(2.0 * r - x.norm());
    (normal_at_bonding, tangential, b.shear_force, hertz)
}

#[test]
fn a_parallel_bond_keeps_its_pairs_contact_so_that_pressure_adds_friction_to_the_cement() {
    // The bond replaces the contact: unloaded at bonding, and at the break the pair's
    // shear resistance is the bond's alone.
    let (normal, tangential, bond_shear, _) = pressed_bonded_pair_sheared(BondModel::Contact);
    eprintln!(
        "contact bond: F_n at bonding {normal:.3e} N, F_t at break {tangential:.4e} N (bond {bond_shear:.4e})"
    );
    assert!(normal.abs() < 1e-12, "{normal}");
    assert!(
        (tangential / bond_shear - 1.0).abs() < 1e-9,
        "{tangential} vs {bond_shear}"
    );
    // Beside the contact: the Hertz force is kept at bonding, and the contact slides
    // (its spring reaches f_r F_n at 0.36 µm, the bond breaks at 2.5 µm), so at the
    // break the pair resists with the cement's strength plus Coulomb's f_r F_n.
    let (normal, tangential, bond_shear, hertz) = pressed_bonded_pair_sheared(BondModel::Parallel);
    let want = bond_shear + 0.45 * hertz;
    // The Hertz force at the overlap the pair was bonded at, 1 µm.
    let hertz0 = held_pair_hertz(1e-6);
    eprintln!(
        "parallel bond: F_n at bonding {normal:.4e} N (Hertz {hertz0:.4e}), F_t at break {tangential:.4e} N, τ S_c + f_r F_n {want:.4e}"
    );
    assert!((normal / hertz0 - 1.0).abs() < 1e-9, "{normal} vs {hertz0}");
    assert!(
        (tangential / want - 1.0).abs() < 1e-3,
        "{tangential} vs {want}"
    );
    assert!(
        0.45 * hertz > 0.5 * bond_shear,
        "the friction is a sizeable share"
    );
}

#[test]
fn unbonded_pairs_carry_no_tension() {
    let m = material(1e8, 0.3, 2650.0, 0.5, 0.45);
    let r = 5e-4;
    let mut p = Particles::new();
    p.add(Vec3::zeros(), r, m.density, 0);
    p.add(Vec3::new(2.0 * r - 1e-6, 0.0, 0.0), r, m.density, 0);
    p.fixed[0] = true;
    p.fixed[1] = true;
    p.velocity[1] = Vec3::new(1e-3, 0.0, 0.0);
    let dt = 0.1 * p.rayleigh_time_step(&[m]);
    let mut sys = DemSystem::new(
        p,
        vec![m],
        vec![],
        DemParams {
            dt,
            ..Default::default()
        },
    )
    .unwrap();
    for _ in 0..5000 {
        sys.step();
        // The force on the receding particle never points back towards the other.
        assert!(
            sys.particles.force[1].x >= 0.0,
            "tension {}",
            sys.particles.force[1].x
        );
    }
}

/// A box of `n³` spheres on a jittered lattice inside six walls, the top one optional servo.
fn boxed(n: usize, e: Real, friction: Real, gravity: Real, servo: Option<Real>) -> DemSystem {
    let m = material(1e8, 0.3, 2650.0, e, friction);
    let r = 5e-4;
    let spacing = 2.05 * r;
    let mut p = Particles::new();
    let mut rng = testkit::Lcg::new(12345u64);
    let mut rnd = || rng.centred();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let x = Vec3::new(i as Real + 0.5, j as Real + 0.5, k as Real + 0.5) * spacing;
                let id = p.add(
                    x + Vec3::new(rnd(), rnd(), rnd()) * 0.02 * r,
                    r * (1.0 + 0.05 * rnd()),
                    m.density,
                    0,
                );
                let idx = p.index_of(id).unwrap();
                p.velocity[idx] = Vec3::new(rnd(), rnd(), rnd()) * 0.05;
            }
        }
    }
    let l = n as Real * spacing;
    let mut walls = vec![
        Wall::new(Vec3::zeros(), Vec3::x(), m),
        Wall::new(Vec3::new(l, 0.0, 0.0), -Vec3::x(), m),
        Wall::new(Vec3::zeros(), Vec3::y(), m),
        Wall::new(Vec3::new(0.0, l, 0.0), -Vec3::y(), m),
        Wall::new(Vec3::zeros(), Vec3::z(), m),
        Wall::new(Vec3::new(0.0, 0.0, l), -Vec3::z(), m),
    ];
    for w in &mut walls {
        w.area = Some(l * l);
    }
    if let Some(target) = servo {
        walls[5].servo = Some(Servo::new(target, 0.05));
    }
    let dt = 0.15 * p.rayleigh_time_step(&[m]);
    DemSystem::new(
        p,
        vec![m],
        walls,
        DemParams {
            dt,
            gravity: Vec3::new(0.0, 0.0, -gravity),
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn servo_wall_holds_the_target_stress() {
    let target = 2e4;
    let mut sys = boxed(5, 0.3, 0.3, 0.0, Some(target));
    sys.run(40_000);
    let mut stresses = Vec::new();
    for _ in 0..200 {
        sys.run(10);
        stresses.push(sys.walls[5].stress());
    }
    let mean = stresses.iter().sum::<Real>() / stresses.len() as Real;
    eprintln!("servo: mean stress / target = {:.5}", mean / target);
    assert!(
        (mean / target - 1.0).abs() < 0.02,
        "servo stress {mean} vs {target}"
    );
    // The fixed bottom wall carries the load less what wall friction takes to the sides.
    let bottom = sys.walls[4].stress();
    assert!(
        bottom < sys.walls[5].stress() && bottom > 0.7 * target,
        "bottom {bottom}"
    );
}

/// The particles `p` of material `m` over the plane z = 0 with a hole of radius `hole`
/// at the origin, stepped at `safety` times the Rayleigh step.
fn over_outlet(p: Particles, m: Material, hole: Real, safety: Real) -> DemSystem {
    let mut outlet = Wall::new(Vec3::zeros(), Vec3::z(), m);
    outlet.hole = Some((Vec3::zeros(), hole));
    let dt = safety * p.rayleigh_time_step(&[m]);
    DemSystem::new(
        p,
        vec![m],
        vec![outlet],
        DemParams {
            dt,
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn energy_is_conserved_without_damping_or_friction() {
    let mut sys = boxed(4, 1.0, 0.0, 0.0, None);
    let e0 = sys.total_energy();
    sys.run(20_000);
    let e1 = sys.total_energy();
    assert!(sys.neighbor_list().builds > 1 || e0 > 0.0);
    eprintln!("energy drift over 20 000 steps: {:.2e}", (e1 - e0) / e0);
    assert!(
        ((e1 - e0) / e0).abs() < 1e-3,
        "energy drift {:.2e}",
        (e1 - e0) / e0
    );
}

#[test]
fn particles_leave_only_through_the_outlet_hole() {
    let m = material(1e8, 0.3, 2650.0, 0.5, 0.0);
    let r = 5e-4;
    let mut p = Particles::new();
    p.add(Vec3::new(0.0, 0.0, 3.0 * r), r, m.density, 0); // above the hole
    p.add(Vec3::new(10.0 * r, 0.0, 3.0 * r), r, m.density, 0); // beside it
    for v in p.velocity.iter_mut() {
        *v = Vec3::new(0.0, 0.0, -0.5);
    }
    let mut sys = over_outlet(p, m, 2.0 * r, 0.1);
    let dt = sys.params.dt;
    sys.run((4.0 * r / 0.5 / dt) as u64 * 3);
    assert_eq!(sys.removed.len(), 1);
    assert_eq!(sys.removed[0].id, 0);
    assert!(
        (sys.removed[0].mass - 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3)).abs() < 1e-15
    );
    assert_eq!(sys.particles.len(), 1);
    assert_eq!(sys.particles.id[0], 1);
    assert!(
        sys.particles.velocity[0].z > 0.0,
        "the particle beside the hole bounced"
    );
}

/// A sphere over a hole, its centre within its radius of the plane (0.4 r), drifts
/// outward towards the rim: the rim is an edge, which turns it back elastically, its
/// energy kept (no damping, no friction) and never faster than it came. Before the rim
/// was an edge the sphere touched nothing over the hole, crossed the circle and met
/// the plane there with an overlap of 0.6 r at once: a kick of tens of m/s at this
/// stiffness (docs/dem.md).
#[test]
fn a_sphere_drifting_into_the_rim_of_a_hole_is_turned_back_by_the_edge() {
    let m = material(1e8, 0.3, 2650.0, 1.0, 0.0);
    let r = 5e-4;
    let hole = 2.0 * r;
    let v0 = 0.05;
    let mut p = Particles::new();
    // 1.2 r inside the circle, 0.4 r above the plane: 1.26 r from the edge.
    p.add(Vec3::new(hole - 1.2 * r, 0.0, 0.4 * r), r, m.density, 0);
    p.velocity[0] = Vec3::new(v0, 0.0, 0.0);
    let mut sys = over_outlet(p, m, hole, 0.05);
    let dt = sys.params.dt;
    let e0 = sys.total_energy();
    let (mut touched, mut fastest, mut furthest): (bool, Real, Real) = (false, 0.0, 0.0);
    // Until it is back where it started: 2 × 0.26 r at v₀, and the contact.
    let steps = (2.0 * 0.3 * r / v0 / dt) as usize;
    for _ in 0..steps {
        sys.step();
        touched |= sys.walls[0].normal_force().abs() > 0.0 || sys.potential_energy() > 0.0;
        fastest = fastest.max(sys.particles.velocity[0].norm());
        furthest = furthest.max(sys.particles.position[0].x);
    }
    let (e1, v) = (sys.total_energy(), sys.particles.velocity[0]);
    eprintln!(
        "rim: energy {e0:.6e} → {e1:.6e} J, fastest {fastest:.6} m/s, furthest x = {:.3} r, velocity now {v:?}",
        furthest / r
    );
    assert_eq!(sys.particles.len(), 1);
    assert!(touched, "the sphere never touched the rim");
    assert!(((e1 - e0) / e0).abs() < 1e-3, "energy {e0} → {e1}");
    assert!(fastest <= v0 * 1.0005, "fastest {fastest} m/s against {v0}");
    assert!(furthest < hole, "it crossed the circle: x = {furthest}");
    // Turned back: towards the axis, and pushed up off the edge.
    assert!(v.x < 0.0 && v.z > 0.0, "velocity {v:?}");
}

#[test]
fn results_are_bitwise_identical_on_one_and_two_threads() {
    let run = |threads: usize| {
        let pool = Arc::new(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap(),
        );
        let mut sys = boxed(6, 0.5, 0.45, 9.81, None).with_pool(pool);
        sys.bond_touching(&BondParams::new(1e4, 1e8), 2e-5);
        sys.run(3000);
        (
            sys.particles.position.clone(),
            sys.particles.angular_velocity.clone(),
            sys.breaks.len(),
        )
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.2, b.2);
    assert!(
        a.0.iter()
            .zip(&b.0)
            .all(|(x, y)| (0..3).all(|d| x[d].to_bits() == y[d].to_bits()))
    );
    assert!(
        a.1.iter()
            .zip(&b.1)
            .all(|(x, y)| (0..3).all(|d| x[d].to_bits() == y[d].to_bits()))
    );
}

#[test]
fn a_packing_is_compacted_to_the_target_stress_and_bonded() {
    use dem::generate_packing;
    let spec = cube_packing(400, 9e-3, 0.3, 7, BondParams::new(1e6, 1e8));
    let t0 = std::time::Instant::now();
    let p = generate_packing(&spec, None).unwrap();
    eprintln!(
        "packing: {} steps in {:.1} s, porosity {:.3}, coordination {:.2}, bonds {}, stresses {:?}",
        p.steps,
        t0.elapsed().as_secs_f64(),
        p.porosity,
        p.coordination,
        p.bonds,
        p.wall_stress
    );
    assert!(p.settled, "not settled in {} steps", p.steps);
    for s in &p.wall_stress {
        assert!((s / 1e5 - 1.0).abs() < 0.01, "wall stress {s}");
    }
    // A frictional random packing: porosity 0.36–0.46, coordination 4–6.
    assert!(
        (0.34..0.47).contains(&p.porosity),
        "porosity {}",
        p.porosity
    );
    assert!(p.bonds > 400, "bonds {}", p.bonds);
}

#[test]
fn a_static_frictional_damped_packing_stays_at_rest() {
    // Squeeze a box with friction and damping, stop the wall: the energy must not grow
    // and the stress must stay put (a tangential dashpot once pumped energy here).
    let mut sys = boxed(5, 0.3, 0.45, 0.0, None);
    sys.walls[5].velocity = Vec3::new(0.0, 0.0, -0.02);
    sys.run(20000);
    sys.walls[5].velocity = Vec3::zeros();
    sys.run(5000);
    let (e0, s0) = (sys.total_energy(), sys.walls[5].stress());
    sys.run(20000);
    let (e1, s1) = (sys.total_energy(), sys.walls[5].stress());
    assert!(e1 <= e0 * (1.0 + 1e-6), "energy grew from {e0:e} to {e1:e}");
    assert!(
        (s1 / s0 - 1.0).abs() < 1e-3,
        "stress moved from {s0} to {s1}"
    );
}

#[test]
fn rolling_resistance_decelerates_a_twisting_pair_and_a_rolling_sphere() {
    // Pair: particle 1 pressed on a fixed particle 0 by a constant force F along the
    // line of centres, twisting about it: the contact point does not slide, so only
    // the rolling torque μ_r R* F_n acts: ω(t) = ω₀ − μ_r R* F t / I.
    let mu_r = 0.1;
    let m = Material {
        rolling_friction: mu_r,
        ..material(1e8, 0.3, 2650.0, 0.3, 0.45)
    };
    let r = 5e-4;
    let force = 1e-3;
    let mut p = Particles::new();
    p.add(Vec3::zeros(), r, m.density, 0);
    p.add(Vec3::new(2.0 * r - 1e-6, 0.0, 0.0), r, m.density, 0);
    p.fixed[0] = true;
    p.external_force[1] = Vec3::new(-force, 0.0, 0.0);
    let w0 = 50.0;
    p.angular_velocity[1] = Vec3::new(w0, 0.0, 0.0);
    let inertia = p.inertia[1];
    let dt = 0.1 * p.rayleigh_time_step(&[m]);
    let mut sys = DemSystem::new(
        p,
        vec![m],
        vec![],
        DemParams {
            dt,
            ..Default::default()
        },
    )
    .unwrap();
    let t_half = 0.5 * w0 * inertia / (mu_r * 0.5 * r * force);
    sys.run((t_half / dt) as u64);
    let w = sys.particles.angular_velocity[1].x;
    assert!(
        (w / (0.5 * w0) - 1.0).abs() < 0.02,
        "twist {w} vs {}",
        0.5 * w0
    );

    // Sphere rolling on a floor under gravity: decelerates at (5/7) μ_r g.
    let g = 9.81;
    let mut p = Particles::new();
    p.add(Vec3::new(0.0, 0.0, r * 0.9999), r, m.density, 0);
    let v0 = 0.1;
    p.velocity[0] = Vec3::new(v0, 0.0, 0.0);
    p.angular_velocity[0] = Vec3::new(0.0, v0 / r, 0.0);
    let wall = Wall::new(Vec3::zeros(), Vec3::z(), m);
    let mut sys = DemSystem::new(
        p,
        vec![m],
        vec![wall],
        DemParams {
            dt,
            gravity: Vec3::new(0.0, 0.0, -g),
            ..Default::default()
        },
    )
    .unwrap();
    let t = 0.05;
    sys.run((t / dt) as u64);
    let v = sys.particles.velocity[0].x;
    let exact = v0 - 5.0 / 7.0 * mu_r * g * t;
    assert!((v / exact - 1.0).abs() < 0.02, "rolling {v} vs {exact}");
}

#[test]
fn an_exported_state_continues_bit_for_bit_in_a_fresh_system() {
    // Bonds that break under a strong gravity, a hole in the floor that grains leave
    // through, a servo on the lid: every kind of history a state has to carry.
    let build = || {
        let mut sys = boxed(6, 0.5, 0.45, 2000.0, Some(2e3));
        let r = 5e-4;
        let c = 3.0 * 2.05 * r;
        sys.walls[4].hole = Some((Vec3::new(c, c, 0.0), 2.5 * r));
        sys.bond_touching(&BondParams::new(3e2, 1e8), 2e-5);
        sys
    };
    let n = 1500;
    let mut whole = build();
    whole.run(n);
    let half = whole.export_state();
    let mut resumed = build();
    resumed.import_state(&half).unwrap();
    assert_eq!(
        resumed.export_state(),
        half,
        "import then export is the identity"
    );
    whole.run(n);
    resumed.run(n);
    let (a, b) = (whole.export_state(), resumed.export_state());
    eprintln!(
        "round trip: {} removed, {} bonds broken, {} builds",
        a.removed.len(),
        a.breaks.len(),
        a.builds
    );
    assert!(!a.removed.is_empty() && !a.breaks.is_empty());
    let bits = |v: &[Vec3]| -> Vec<u64> {
        v.iter()
            .flat_map(|x| x.iter().map(|c| c.to_bits()))
            .collect()
    };
    assert_eq!(bits(&a.particles.position), bits(&b.particles.position));
    assert_eq!(
        bits(&a.particles.angular_velocity),
        bits(&b.particles.angular_velocity)
    );
    assert_eq!(a, b);
    assert_eq!(whole.contacts(), resumed.contacts());
}
