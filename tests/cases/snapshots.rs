//! What a sand-production run records at its snapshots: the in-run force-chain network
//! equals `lbdem network` on the same snapshots, the in-run permeability of the sample
//! equals the `permeability` kind on the structure it wrote, and the snapshots, the
//! detached-sand series and the ParaView collections are what docs/output.md and
//! docs/paraview.md say.

use std::path::Path;

use lbdem::Case;

use crate::cases::sand_production::TINY;

fn series(path: &Path, prefix: &str) -> Vec<(String, Vec<f64>)> {
    let f = hdf5::File::open(path).unwrap();
    let ts = f.group("timeseries").unwrap();
    let mut names: Vec<String> = ts
        .member_names()
        .unwrap()
        .into_iter()
        .filter(|n| n.starts_with(prefix))
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|n| {
            let v = ts.dataset(&n).unwrap().read_raw::<f64>().unwrap();
            (n, v)
        })
        .collect()
}

#[test]
fn the_in_run_network_and_permeability_equal_the_offline_ones() {
    let _io = crate::io_lock();
    let text = format!(
        "{TINY}\n[snapshots]\ninterval = 0.0008\nfluid_every = 2\npermeability_every = 2\n\
         [relative_permeability]\nsaturations = [0.5]\ncontact_angle = 60.0\nmax_steps = 300\ncheck_interval = 100\n"
    );
    let case = Case::parse(&text, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let s = crate::run_in(&case, &out, 2);
    let results = out.join("results.h5");

    // Snapshots every 2 rows (0.0008 s) and at the end; the fluid with every other one.
    let f = hdf5::File::open(&results).unwrap();
    let mut names = f.group("snapshots").unwrap().member_names().unwrap();
    names.sort();
    let steps = s["steps"].as_u64().unwrap();
    assert_eq!(names.first().unwrap(), "000000000");
    assert_eq!(*names.last().unwrap(), format!("{steps:09}"));
    assert_eq!(names.len() as u64, s["snapshots"].as_u64().unwrap());
    for (k, n) in names.iter().enumerate() {
        let g = f.group(&format!("snapshots/{n}")).unwrap();
        for sub in [
            "particles",
            "bonds",
            "contacts",
            "walls",
            "fragments",
            "network",
        ] {
            assert!(g.link_exists(sub), "{n}/{sub}");
        }
        let with_fluid = k % 2 == 0 || k == names.len() - 1;
        assert_eq!(g.link_exists("fluid"), with_fluid, "{n}/fluid");
        // The fragments' masses add up to the grains present.
        let m: f64 = g
            .dataset("fragments/mass_kg")
            .unwrap()
            .read_raw::<f64>()
            .unwrap()
            .iter()
            .sum();
        let p: f64 = g
            .dataset("particles/mass")
            .unwrap()
            .read_raw::<f64>()
            .unwrap()
            .iter()
            .sum();
        assert!(
            (m - p).abs() <= 1e-12 * p,
            "{n}: fragments {m} ≠ grains {p}"
        );
    }
    drop(f);

    // The network: the in-run rows are lbdem network's, value for value.
    let in_run = series(&results, "network_");
    assert!(in_run.len() > 20, "{} network series", in_run.len());
    let time = &in_run
        .iter()
        .find(|(n, _)| n == "network_time_s")
        .unwrap()
        .1;
    assert_eq!(time.len(), names.len());
    let copy = dir.path().join("copy.h5");
    std::fs::copy(&results, &copy).unwrap();
    let hdf5 = hdf5::File::open_rw(&copy).unwrap();
    let ts = hdf5.group("timeseries").unwrap();
    for (n, _) in &in_run {
        ts.unlink(n).unwrap();
    }
    drop((ts, hdf5));
    lbdem::analysis::analyse(&copy, None, &Default::default()).unwrap();
    let offline = series(&copy, "network_");
    assert_eq!(
        in_run.iter().map(|x| &x.0).collect::<Vec<_>>(),
        offline.iter().map(|x| &x.0).collect::<Vec<_>>()
    );
    for ((n, a), (_, b)) in in_run.iter().zip(&offline) {
        let (a, b): (Vec<u64>, Vec<u64>) = (
            a.iter().map(|x| x.to_bits()).collect(),
            b.iter().map(|x| x.to_bits()).collect(),
        );
        assert_eq!(a, b, "{n}: in the run vs lbdem network");
    }
    // Something happened between the snapshots, so that the evolution compared is not
    // empty: contacts were lost or made, or strong contacts ruptured or formed. Which of
    // them in 0.004 s is up to the run's details (bonds at the hole's rim break in some
    // runs of the tiny sample and not in others: docs/sand_production.md).
    let total = |name: &str| -> f64 {
        in_run
            .iter()
            .find(|(n, _)| n == name)
            .unwrap()
            .1
            .iter()
            .sum()
    };
    let changes = [
        "network_ruptures",
        "network_reorganisations",
        "network_lost_contacts",
        "network_new_contacts",
    ]
    .map(total);
    eprintln!("ruptures, reorganisations, lost and new contacts: {changes:?}");
    assert!(
        changes.iter().sum::<f64>() > 0.0,
        "the network did not change: {changes:?}"
    );
    // The ruptures and reorganisations counted are the pairs listed by ids.
    let col = |n: &str| &in_run.iter().find(|(m, _)| m == n).unwrap().1;
    let f = hdf5::File::open(&results).unwrap();
    for (k, n) in names.iter().enumerate() {
        let len = |d: &str| {
            f.dataset(&format!("snapshots/{n}/network/{d}"))
                .unwrap()
                .size() as f64
        };
        assert_eq!(
            len("ruptured_i"),
            col("network_ruptures")[k],
            "{n}: ruptures"
        );
        assert_eq!(len("ruptured_j"), col("network_ruptures")[k]);
        assert_eq!(
            len("reorganised_i"),
            col("network_reorganisations")[k],
            "{n}: reorganisations"
        );
    }
    drop(f);

    // The sample's permeability: every in-run value is the permeability kind's on the
    // structure written, bit for bit.
    let st = series(&results, "structure_");
    let get = |n: &str| &st.iter().find(|(m, _)| m == n).unwrap().1;
    let (t, k) = (get("structure_time_s"), get("structure_permeability_m2"));
    assert!(t.len() >= 3, "{} permeability evaluations", t.len());
    assert!(get("structure_converged").iter().all(|&c| c == 1.0));
    let last = format!("{steps:09}");
    let toml = out
        .join("structures")
        .join(format!("structure_{last}.toml"));
    let kind = crate::run_summary(&Case::load(&toml).unwrap());
    assert_eq!(
        kind["permeability_m2"].as_f64().unwrap().to_bits(),
        k.last().unwrap().to_bits(),
        "the permeability kind on {}",
        toml.display()
    );
    assert_eq!(
        s["structure_permeability_final_m2"]
            .as_f64()
            .unwrap()
            .to_bits(),
        k.last().unwrap().to_bits()
    );
    // A loose sand pack: Kozeny–Carman's order of magnitude (1 mm grains, φ ≈ 0.45).
    assert!(k.iter().all(|&k| k > 1e-10 && k < 1e-8), "{k:?}");
    let share = s["structure_permeability_wall_time_s"].as_f64().unwrap()
        / s["wall_time_s"].as_f64().unwrap();
    eprintln!("permeability: {k:?}, {:.1}% of the run", 100.0 * share);

    // Produced sand by two definitions: what left through the hole is part of what
    // detached from the sample, unless it was loose from the start.
    let main = series(&results, "");
    let col = |n: &str| &main.iter().find(|(m, _)| m == n).unwrap().1;
    let (sample, detached) = (col("sample_mass_kg"), col("detached_mass_kg"));
    assert_eq!(detached[0], 0.0);
    for r in 0..sample.len() {
        assert_eq!(detached[r], sample[0] - sample[r], "row {r}");
        if r > 0 {
            assert!(sample[r] <= sample[r - 1], "the sample grew at row {r}");
        }
    }
    assert_eq!(
        s["detached_mass_kg"].as_f64().unwrap(),
        *detached.last().unwrap()
    );

    // ParaView: one collection per picture, a frame per snapshot (the fluid with some).
    for (collection, frames) in [
        ("particles", names.len()),
        ("contacts", names.len()),
        ("bonds", names.len()),
        (
            "fluid",
            names.len().div_ceil(2) + usize::from(names.len() % 2 == 0),
        ),
    ] {
        let pvd = std::fs::read_to_string(out.join("paraview").join(format!("{collection}.pvd")))
            .unwrap();
        assert_eq!(pvd.matches("<DataSet").count(), frames, "{collection}.pvd");
        for line in pvd.lines().filter(|l| l.contains("<DataSet")) {
            let file = line
                .split("file=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap();
            assert!(out.join("paraview").join(file).exists(), "{file}");
        }
    }
    // The relative permeability of the first and last structures (Fig. 10b): in the
    // summary and the results, and what `lbdem run` of the written case gives.
    for which in ["first", "last"] {
        let entry = &s[&format!("relative_permeability_{which}")];
        let krw: Vec<f64> = entry["k_rw"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(krw.len(), 1, "{which}: {entry:?}");
        assert!(krw[0].is_finite(), "{which}: {entry:?}");
        let stored: Vec<f64> = hdf5::File::open(&results)
            .unwrap()
            .dataset(&format!("relative_permeability/{which}/k_rw"))
            .unwrap()
            .read_raw()
            .unwrap();
        assert_eq!(stored, krw, "{which}");
        let case = Case::load(&out.join(format!("relative_permeability/{which}.toml"))).unwrap();
        let again = crate::run_in(&case, &dir.path().join(format!("rp-{which}")), 1);
        assert_eq!(again["k_rw"], entry["k_rw"], "{which}");
        assert_eq!(again["k_ro"], entry["k_ro"], "{which}");
    }
}
