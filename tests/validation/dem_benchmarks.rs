//! The DEM benchmarks of Chung & Ooi (2011) that need a wall of its own material,
//! run through the `dem` kind with `walls.material = "rigid"`: test 2 (elastic
//! impact on a rigid plane: contact duration, largest overlap and force against Hertz
//! theory) and test 3 (the rebound coefficient against the restitution the damping is
//! calibrated to), each for both of the paper's materials, within 1%.

use std::path::Path;

use lbdem::Case;

/// Runs a case into a temporary folder and returns its time series columns.
fn series(text: &str, names: &[&str]) -> Vec<Vec<f64>> {
    let case = Case::parse(text, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    crate::run_in(&case, &out, 1);
    let f = hdf5::File::open(out.join("results.h5")).unwrap();
    names
        .iter()
        .map(|n| {
            f.dataset(&format!("timeseries/{n}"))
                .unwrap()
                .read_raw()
                .unwrap()
        })
        .collect()
}

fn example(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples/validation")
        .join(name);
    std::fs::read_to_string(p).unwrap()
}

/// `∫₀¹ (1 − x^{5/2})^{−1/2} dx` (= (2/5) B(2/5, 1/2) ≈ 1.4716), by Simpson's rule
/// after `x = 1 − s²`, which removes the singularity at x = 1.
fn hertz_duration_integral() -> f64 {
    let f = |s: f64| {
        if s == 0.0 {
            2.0 / 2.5f64.sqrt()
        } else {
            2.0 * s / (1.0 - (1.0 - s * s).powf(2.5)).sqrt()
        }
    };
    let n = 20_000;
    let h = 1.0 / n as f64;
    let mut sum = f(0.0) + f(1.0);
    for k in 1..n {
        sum += f(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
    }
    sum * h / 3.0
}

/// Hertz theory of a sphere (density, E, η, R) hitting a rigid plane at `v`: contact
/// duration (s), largest overlap (m), largest force (N) (Johnson 1985, §11.4; the
/// analytical solution of Chung & Ooi's tests 1–2).
fn hertz(density: f64, young: f64, poisson: f64, r: f64, v: f64) -> (f64, f64, f64) {
    let m = density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    let e_star = young / (1.0 - poisson * poisson);
    let delta = (15.0 * m * v * v / (16.0 * e_star * r.sqrt())).powf(0.4);
    let force = 4.0 / 3.0 * e_star * r.sqrt() * delta.powf(1.5);
    let duration = 2.0 * delta / v * hertz_duration_integral();
    (duration, delta, force)
}

/// Contact start at t = 0 (the sphere starts touching); end halfway between the last
/// row with a force and the next.
fn contact_duration(t: &[f64], force: &[f64]) -> f64 {
    let last = force.iter().rposition(|&f| f > 0.0).unwrap();
    assert!(last + 1 < t.len(), "the contact had not ended");
    0.5 * (t[last] + t[last + 1])
}

#[test]
fn chung_ooi_test2_sphere_on_a_rigid_plane_follows_hertz() {
    let _io = crate::io_lock();
    assert!((hertz_duration_integral() - 1.471_64).abs() < 1e-4);
    let al = example("chung_ooi_test2.toml");
    let mg = al
        .replace("density = 2699.0", "density = 1800.0")
        .replace("young = 7.0e10", "young = 4.0e10")
        .replace("poisson = 0.3", "poisson = 0.35");
    for (name, text, (rho, e, nu)) in [
        ("aluminium alloy", al, (2699.0, 7.0e10, 0.3)),
        ("magnesium alloy", mg, (1800.0, 4.0e10, 0.35)),
    ] {
        let (tc, dmax, fmax) = hertz(rho, e, nu, 0.1, 0.2);
        let c = series(
            &text,
            &[
                "time_s",
                "wall_0_force_n",
                "max_overlap_m",
                "kinetic_energy_j",
            ],
        );
        let got_tc = contact_duration(&c[0], &c[1]);
        let got_d = c[2].iter().copied().fold(0.0, f64::max);
        let got_f = c[1].iter().copied().fold(0.0, f64::max);
        let e_rebound = (c[3].last().unwrap() / c[3][0]).sqrt();
        eprintln!(
            "{name}: t_c {got_tc:.5e} vs {tc:.5e} s ({:+.3}%), δ_max {got_d:.5e} vs {dmax:.5e} m ({:+.3}%), F_max {got_f:.5e} vs {fmax:.5e} N ({:+.3}%), e {e_rebound:.5}",
            100.0 * (got_tc / tc - 1.0),
            100.0 * (got_d / dmax - 1.0),
            100.0 * (got_f / fmax - 1.0),
        );
        for (what, got, want) in [
            ("t_c", got_tc, tc),
            ("δ_max", got_d, dmax),
            ("F_max", got_f, fmax),
        ] {
            assert!(
                (got / want - 1.0).abs() < 0.01,
                "{name}: {what} {got:e} vs {want:e}"
            );
        }
        assert!(
            (e_rebound - 1.0).abs() < 0.01,
            "{name}: elastic rebound {e_rebound}"
        );
    }
}

#[test]
fn chung_ooi_test3_rebound_is_the_calibrated_restitution() {
    let _io = crate::io_lock();
    let alumina = example("chung_ooi_test3.toml");
    let iron = alumina
        .replace("density = 4000.0", "density = 7000.0")
        .replace("young = 3.8e11", "young = 1.0e11")
        .replace("poisson = 0.23", "poisson = 0.25")
        .replace("duration = 1.0e-5", "duration = 2.0e-5");
    for (name, text, (rho, e, nu)) in [
        ("alumina", alumina, (4000.0, 3.8e11, 0.23)),
        ("cast iron", iron, (7000.0, 1.0e11, 0.25)),
    ] {
        for cor in [0.2, 0.4, 0.6, 0.8, 1.0] {
            let case = text.replace("restitution = 0.6", &format!("restitution = {cor:.1}"));
            let c = series(&case, &["time_s", "wall_0_force_n", "kinetic_energy_j"]);
            let got = (c[2].last().unwrap() / c[2][0]).sqrt();
            eprintln!(
                "{name}: e {cor} → rebound {got:.5} ({:+.3}%)",
                100.0 * (got / cor - 1.0)
            );
            assert!(
                (got / cor - 1.0).abs() < 0.01,
                "{name}: e {cor}: rebound {got}"
            );
            if cor == 1.0 {
                let (tc, _, _) = hertz(rho, e, nu, 2.5e-3, 3.9);
                let got_tc = contact_duration(&c[0], &c[1]);
                eprintln!("{name}: t_c {got_tc:.5e} vs {tc:.5e} s");
                assert!(
                    (got_tc / tc - 1.0).abs() < 0.01,
                    "{name}: t_c {got_tc:e} vs {tc:e}"
                );
            }
        }
    }
}
