//! Every shipped example case parses, checks, and runs a few steps; the validation
//! cases also run to the end where that is quick and meet their reference.

use std::path::{Path, PathBuf};

use lbdem::{Case, RunOptions};

fn example_cases() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut out = Vec::new();
    for dir in [root.clone(), root.join("validation")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                out.push(p);
            }
        }
    }
    out.sort();
    assert!(out.len() >= 6, "examples missing: {out:?}");
    out
}

use crate::run_summary as run;

#[test]
fn every_example_case_checks_and_runs_a_few_steps() {
    let _io = crate::io_lock();
    // A case that starts from a sample made apart (`preparation.from`) reads the
    // results of examples/sand_sample.toml, made here in full.
    let samples = tempfile::tempdir().unwrap();
    let sample = samples.path().join("sand_sample");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    crate::run_in(
        &Case::load(&root.join("sand_sample.toml")).unwrap(),
        &sample,
        2,
    );
    for path in example_cases() {
        let text = std::fs::read_to_string(&path).unwrap();
        let text = text.replace(
            "from = \"../out/sand_sample/results.h5\"",
            &format!(
                "from = {:?}",
                sample.join("results.h5").display().to_string()
            ),
        );
        // The sample's permeability solves at snapshots (36 s of the small example's
        // 65) are covered by tests/cases/snapshots.rs.
        let text = text.replace("permeability_every = 5", "permeability_every = 0");
        let mut case =
            Case::parse(&text, Some(&path)).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(!case.derived().entries.is_empty());
        case.limit_steps(20).unwrap();
        let start = std::time::Instant::now();
        let s = run(&case);
        eprintln!("{}: {:.1} s", path.display(), start.elapsed().as_secs_f64());
        assert_eq!(s["steps"], 20, "{}", path.display());
        assert_eq!(s["kind"], case.kind());
    }
}

#[test]
fn trt_channel_case_reproduces_the_parabola_and_bgk_case_its_slip() {
    let _io = crate::io_lock();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/validation");
    let trt = run(&Case::load(&root.join("channel_plates_trt.toml")).unwrap());
    assert_eq!(trt["converged"], true);
    assert!(trt["profile_error_rel"].as_f64().unwrap() < 1e-9, "{trt:?}");
    // The continuum k = H²/12 is off by the slip, +0.5/H² for TRT; the scheme's own
    // solution (H² + 8Λ − 1)/12 is met to round-off, for TRT and BGK alike.
    let h = trt["width_cells"].as_f64().unwrap();
    let continuum = trt["permeability_error_rel"].as_f64().unwrap();
    assert!(
        (continuum - 0.5 / (h * h)).abs() < 1e-9,
        "{continuum} vs {}",
        0.5 / (h * h)
    );
    assert!(
        trt["permeability_error_discrete_rel"]
            .as_f64()
            .unwrap()
            .abs()
            < 1e-9
    );
    let bgk = run(&Case::load(&root.join("channel_plates_bgk.toml")).unwrap());
    assert!(bgk["profile_error_rel"].as_f64().unwrap() > 1e-2);
    assert!(
        bgk["profile_error_after_slip_rel"].as_f64().unwrap() < 1e-9,
        "{bgk:?}"
    );
    assert!(bgk["permeability_error_rel"].as_f64().unwrap().abs() > 1e-3);
    assert!(
        bgk["permeability_error_discrete_rel"]
            .as_f64()
            .unwrap()
            .abs()
            < 1e-9,
        "{bgk:?}"
    );
}

#[test]
fn sphere_file_of_a_block_of_unit_cells_has_the_unit_cell_permeability() {
    let _io = crate::io_lock();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/validation");
    // The block's flow is the unit cell's repeated, step by step, so both stop at the
    // same step whatever the tolerance: a loose one (10⁻⁵, not the examples' 10⁻⁷ and
    // 10⁻⁸) tests the same and takes a third of the steps.
    let file = root.join("spheres_from_file.toml");
    let block_case = std::fs::read_to_string(&file)
        .unwrap()
        .replace("tolerance = 1e-7", "tolerance = 1e-5");
    let block = run(&Case::parse(&block_case, Some(&file)).unwrap());
    let cell_case = std::fs::read_to_string(root.join("sc_array_zick_homsy.toml"))
        .unwrap()
        .replace("dx = 1.0e-5", "dx = 2.0e-5")
        .replace("tolerance = 1e-8", "tolerance = 1e-5");
    let cell = run(&Case::parse(&cell_case, None).unwrap());
    assert_eq!(block["steps"], cell["steps"]);
    let (kb, kc) = (
        block["permeability_m2"].as_f64().unwrap(),
        cell["permeability_m2"].as_f64().unwrap(),
    );
    assert!((kb / kc - 1.0).abs() < 1e-5, "block {kb:e} vs cell {kc:e}");
    assert_eq!(block["porosity"], cell["porosity"]);
}

#[test]
fn a_packing_feeds_the_network_command_and_the_permeability_kind() {
    let _io = crate::io_lock();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pack");
    let case = Case::load(&root.join("packing_small.toml")).unwrap();
    let opts = RunOptions {
        threads: Some(2),
        progress: false,
        ..RunOptions::new(&out)
    };
    let s = lbdem::run(&case, &opts).unwrap().summary;
    assert_eq!(s["settled"], true, "{s:?}");
    assert!((s["mean_wall_stress_pa"].as_f64().unwrap() / 1e5 - 1.0).abs() < 0.01);
    let porosity = s["porosity"].as_f64().unwrap();
    assert!((0.34..0.47).contains(&porosity), "porosity {porosity}");
    assert!(s["bond_count"].as_u64().unwrap() > 400);
    // The contact network of the packing, with its bonds.
    let f = hdf5::File::open(out.join("results.h5")).unwrap();
    let bonded: Vec<u8> = f.dataset("contacts/bonded").unwrap().read_raw().unwrap();
    assert_eq!(
        bonded.iter().filter(|&&b| b == 1).count() as u64,
        s["bond_count"].as_u64().unwrap()
    );
    let ids: Vec<u64> = f.dataset("particles/id").unwrap().read_raw().unwrap();
    assert_eq!(ids.len(), 400);
    drop(f);
    let net = std::process::Command::new(env!("CARGO_BIN_EXE_lbdem"))
        .arg("network")
        .arg(out.join("results.h5"))
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        net.status.success(),
        "{}",
        String::from_utf8_lossy(&net.stderr)
    );
    // The LAMMPS data file lists every sphere.
    let data = std::fs::read_to_string(out.join("lammps.data")).unwrap();
    assert!(data.contains("400 atoms") && data.contains("Atoms # sphere"));
    // Its spheres.csv is a permeability structure.
    let [bx, by, bz] = ["box_x_m", "box_y_m", "box_z_m"].map(|k| s[k].as_f64().unwrap());
    let dx = 2.5e-4;
    let fit = |l: f64| (l / dx).floor() * dx;
    let perm = format!(
        "kind = \"permeability\"\n[lattice]\ndx = {dx}\n[structure]\ntype = \"spheres\"\nfile = \"{}\"\nbox_max = [{}, {}, {}]\n[run]\nmax_steps = 20\ncheck_interval = 10\n",
        out.join("spheres.csv").display(),
        fit(bx),
        fit(by),
        fit(bz)
    );
    let pc = Case::parse(&perm, None).unwrap();
    let ps = lbdem::run(
        &pc,
        &RunOptions {
            threads: Some(2),
            progress: false,
            ..RunOptions::new(dir.path().join("perm"))
        },
    )
    .unwrap()
    .summary;
    assert_eq!(ps["steps"], 20);
    assert!(ps["porosity"].as_f64().unwrap() < 0.6);
}

#[test]
fn dem_cases_rebound_with_the_restitution_and_drain_through_the_hole() {
    let _io = crate::io_lock();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let impact = run(&Case::load(&root.join("validation/dem_wall_impact.toml")).unwrap());
    let m = 2650.0 * 4.0 / 3.0 * std::f64::consts::PI * 5e-4f64.powi(3);
    let ratio = impact["kinetic_energy_j"].as_f64().unwrap() / (0.5 * m * 0.25);
    assert!(
        (ratio / 0.25 - 1.0).abs() < 0.02,
        "rebound energy ratio {ratio} vs e² = 0.25"
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("outlet");
    let case = Case::load(&root.join("dem_outlet.toml")).unwrap();
    let s = lbdem::run(
        &case,
        &RunOptions {
            threads: Some(2),
            progress: false,
            ..RunOptions::new(&out)
        },
    )
    .unwrap()
    .summary;
    assert!(s["removed_count"].as_u64().unwrap() > 0);
    let f = hdf5::File::open(out.join("results.h5")).unwrap();
    let snaps = f.group("snapshots").unwrap().member_names().unwrap();
    assert!(snaps.len() >= 10, "{} snapshots", snaps.len());
    let ids: Vec<u64> = f.dataset("removed/id").unwrap().read_raw().unwrap();
    assert_eq!(ids.len() as u64, s["removed_count"].as_u64().unwrap());
}
