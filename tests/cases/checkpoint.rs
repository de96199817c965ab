//! Checkpoint and exact restart (docs/output.md, "Checkpoints"): a run stopped at an
//! arbitrary step and resumed — through the library, after SIGTERM, after kill -9 — ends
//! with every dataset of `results.h5` and every summary value of the run that was not
//! stopped, bit for bit; a kill at any moment leaves `results.h5` and the checkpoint
//! readable; a changed case, another version or a broken checkpoint is refused.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use lbdem::{Case, RunOptions};

fn example(name: &str) -> Case {
    Case::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples")
            .join(name),
    )
    .unwrap()
}

/// Every dataset of a results file as bits (reals by their bit patterns), by path.
pub(crate) fn datasets(path: &Path) -> BTreeMap<String, Vec<u64>> {
    fn walk(g: &hdf5::Group, prefix: &str, out: &mut BTreeMap<String, Vec<u64>>) {
        for name in g.member_names().unwrap() {
            let path = format!("{prefix}/{name}");
            if let Ok(sub) = g.group(&name) {
                walk(&sub, &path, out);
                continue;
            }
            let d = g.dataset(&name).unwrap();
            use hdf5::types::TypeDescriptor as T;
            let bits = match d.dtype().unwrap().to_descriptor().unwrap() {
                T::Float(_) => d
                    .read_raw::<f64>()
                    .unwrap()
                    .into_iter()
                    .map(f64::to_bits)
                    .collect(),
                T::Unsigned(_) | T::Integer(_) | T::Boolean => d.read_raw::<u64>().unwrap(),
                other => panic!("{path}: a dataset of {other:?}"),
            };
            out.insert(path, bits);
        }
    }
    let f = hdf5::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = BTreeMap::new();
    walk(&f, "", &mut out);
    out
}

fn summary(dir: &Path) -> serde_json::Map<String, serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// `b`'s results and summary are `a`'s, bit for bit (timings and the resume's own keys
/// aside).
fn assert_same_run(a: &Path, b: &Path, what: &str) {
    let (da, db) = (
        datasets(&a.join("results.h5")),
        datasets(&b.join("results.h5")),
    );
    assert_eq!(
        da.keys().collect::<Vec<_>>(),
        db.keys().collect::<Vec<_>>(),
        "{what}: datasets"
    );
    for (k, v) in &da {
        assert!(v == &db[k], "{what}: {k} differs");
    }
    let (sa, sb) = (summary(a), summary(b));
    let own = [
        "wall_time_s",
        "threads",
        "mlups",
        "resumed_from_step",
        "structure_permeability_wall_time_s",
    ];
    for (k, v) in &sa {
        if !own.contains(&k.as_str()) {
            assert_eq!(sb.get(k), Some(v), "{what}: summary {k}");
        }
    }
    assert!(
        sb.contains_key("resumed_from_step"),
        "{what}: says it was resumed"
    );
    assert!(
        !b.join(lbdem::checkpoint::CHECKPOINT_FILE).exists(),
        "{what}: a finished run keeps no checkpoint"
    );
    assert!(
        !b.join("results.h5.part").exists(),
        "{what}: no working copy left"
    );
}

/// A small two-saturation relative-permeability case (a slit).
pub(crate) const RELPERM: &str = r#"kind = "relative_permeability"
[lattice]
dx = 1.0e-5
[structure]
type = "slit"
height = 1.6e-4
[relative_permeability]
saturations = [0.4, 0.6]
[run]
check_interval = 100
max_steps = 300
"#;

fn opts(out: &Path, threads: usize) -> RunOptions {
    RunOptions {
        threads: Some(threads),
        progress: false,
        ..RunOptions::new(out)
    }
}

/// Every kind that steps: stopped at an arbitrary step (between two checks), resumed on
/// another thread count, it ends as the run that was not stopped.
#[test]
fn every_kind_stopped_anywhere_resumes_bit_for_bit() {
    let _io = crate::io_lock();
    let sand = Case::parse(crate::cases::sand_production::TINY, None).unwrap();
    let mut cases: Vec<(Case, u64, u64)> = vec![
        (example("validation/channel_plates_trt.toml"), 1300, 777),
        (example("dem_outlet.toml"), 3000, 1234),
        (example("validation/fixed_sphere_drag.toml"), 60, 37),
        (example("permeability_sc_array.toml"), 400, 213),
        (sand, 40, 23),
        (example("validation/settling_sphere_gap.toml"), 80, 53),
        // Stopped in its second saturation: the points done, the saturation and its
        // start are the kind's records.
        (Case::parse(RELPERM, None).unwrap(), 600, 437),
    ];
    let mut kinds: Vec<&str> = cases.iter().map(|(c, _, _)| c.kind()).collect();
    kinds.push("packing");
    kinds.sort();
    assert_eq!(
        kinds,
        lbdem::case::kinds(),
        "every kind (packing has no steps: below)"
    );
    let dir = tempfile::tempdir().unwrap();
    for (case, steps, stop) in &mut cases {
        let kind = case.kind();
        case.limit_steps(*steps).unwrap();
        let whole = dir.path().join(format!("{kind}-whole"));
        lbdem::run(case, &opts(&whole, 2)).unwrap();
        let part = dir.path().join(format!("{kind}-part"));
        let stopped = lbdem::run(
            case,
            &RunOptions {
                stop_at_step: Some(*stop),
                ..opts(&part, 2)
            },
        )
        .unwrap();
        assert_eq!(stopped.summary["interrupted"], true, "{kind}");
        assert_eq!(stopped.summary["checkpoint_step"], *stop, "{kind}");
        let header = lbdem::checkpoint::read_header(&part.join("checkpoint.lbdem")).unwrap();
        assert_eq!((header.kind.as_str(), header.steps), (kind, *stop));
        let resumed = lbdem::resume(None, &opts(&part, 1)).unwrap();
        assert_eq!(resumed.summary["resumed_from_step"], *stop, "{kind}");
        assert_same_run(&whole, &part, kind);
    }
}

/// A packing's run is its generation, with no steps after it: it writes no checkpoint,
/// and resuming it says so.
#[test]
fn a_packing_has_nothing_to_resume() {
    let _io = crate::io_lock();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p");
    let mut case = example("packing_small.toml");
    case.limit_steps(200).unwrap();
    lbdem::run(&case, &opts(&out, 2)).unwrap();
    let e = lbdem::resume(None, &opts(&out, 2)).unwrap_err().to_string();
    assert!(
        e.contains("no checkpoint") && e.contains("lbdem run"),
        "{e}"
    );
}

fn lbdem_run(args: &[&std::ffi::OsStr]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lbdem"));
    c.arg("run")
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

/// A case whose run takes a second or two, most of it stepping and writing rows,
/// checkpoints every `every` steps, and the fluid field (256 k cells) at the end.
fn long_case(dir: &Path, every: u64) -> PathBuf {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/permeability_sc_array.toml"),
    )
    .unwrap()
    .replace("dx = 2.0e-5", "dx = 5.0e-6")
    .replace("check_interval = 100", "check_interval = 10")
    .replace("max_steps = 50000", "max_steps = 400")
    .replace("tolerance = 1e-6", "tolerance = 1e-30")
    .replace("force_lattice = 1e-5", "force_lattice = 2e-6");
    let path = dir.join("case.toml");
    std::fs::write(
        &path,
        format!("{text}\n[checkpoint]\nevery_steps = {every}\n"),
    )
    .unwrap();
    path
}

#[cfg(unix)]
fn signal(child: &std::process::Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

fn wait_for(path: &Path, child: &mut std::process::Child) {
    let t0 = Instant::now();
    while !path.exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before {}",
            path.display()
        );
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// SIGTERM (a scheduler's time limit) mid-run, and separately kill -9 after a
/// checkpoint: `lbdem run --resume DIR` ends as the run that was not stopped.
#[cfg(unix)]
#[test]
fn sigterm_and_kill_9_runs_resume_bit_for_bit() {
    let _io = crate::io_lock();
    let dir = tempfile::tempdir().unwrap();
    let case = long_case(dir.path(), 100);
    let whole = dir.path().join("whole");
    let st = lbdem_run(&[case.as_os_str(), "--out".as_ref(), whole.as_os_str()])
        .status()
        .unwrap();
    assert!(st.success());
    for (sig, name) in [(libc::SIGTERM, "sigterm"), (libc::SIGKILL, "kill9")] {
        let out = dir.path().join(name);
        let mut child = lbdem_run(&[case.as_os_str(), "--out".as_ref(), out.as_os_str()])
            .spawn()
            .unwrap();
        if sig == libc::SIGTERM {
            // Anywhere after the first rows.
            wait_for(&out.join("results.h5"), &mut child);
            std::thread::sleep(Duration::from_millis(200));
        } else {
            wait_for(&out.join("checkpoint.lbdem"), &mut child);
            std::thread::sleep(Duration::from_millis(50));
        }
        signal(&child, sig);
        let status = child.wait().unwrap();
        if sig == libc::SIGTERM {
            assert!(status.success(), "{name}: a stopped run exits cleanly");
            assert_eq!(summary(&out)["interrupted"], true);
        } else {
            assert!(!status.success());
        }
        let header = lbdem::checkpoint::read_header(&out.join("checkpoint.lbdem")).unwrap();
        assert!(
            header.steps > 0 && header.steps < 400,
            "{name}: {}",
            header.steps
        );
        let r = lbdem_run(&[
            "--resume".as_ref(),
            out.as_os_str(),
            "--threads".as_ref(),
            "1".as_ref(),
        ])
        .output()
        .unwrap();
        assert!(
            r.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        assert_same_run(&whole, &out, name);
    }
}

/// kill -9 at moments spread over a run, its end (the fluid field) included: each time,
/// `results.h5` (when there is one yet) opens with whole time series and the checkpoint
/// (when there is one) reads back whole.
#[cfg(unix)]
#[test]
fn a_kill_at_any_moment_leaves_readable_files() {
    let _io = crate::io_lock();
    let dir = tempfile::tempdir().unwrap();
    let case = long_case(dir.path(), 50);
    let t0 = Instant::now();
    let probe = dir.path().join("probe");
    assert!(
        lbdem_run(&[case.as_os_str(), "--out".as_ref(), probe.as_os_str()])
            .status()
            .unwrap()
            .success()
    );
    let total = t0.elapsed();
    let kills = 8;
    let mut seen = (0, 0);
    for k in 0..kills {
        let out = dir.path().join(format!("k{k}"));
        let mut child = lbdem_run(&[case.as_os_str(), "--out".as_ref(), out.as_os_str()])
            .spawn()
            .unwrap();
        // From the start to past the end of a whole run (process start-up varies).
        std::thread::sleep(total.mul_f64(0.1 + 1.0 * k as f64 / kills as f64));
        signal(&child, libc::SIGKILL);
        let _ = child.wait();
        let results = out.join("results.h5");
        if results.exists() {
            let f = hdf5::File::open(&results).unwrap_or_else(|e| panic!("kill {k}: {e}"));
            let g = f.group("timeseries").unwrap();
            let rows = g.dataset("time_s").map(|d| d.size()).unwrap_or(0);
            for name in g.member_names().unwrap() {
                assert_eq!(g.dataset(&name).unwrap().size(), rows, "kill {k}: {name}");
            }
            seen.0 += 1;
        }
        let ck = out.join("checkpoint.lbdem");
        if ck.exists() {
            lbdem::checkpoint::verify(&ck).unwrap_or_else(|e| panic!("kill {k}: {e}"));
            seen.1 += 1;
        }
    }
    assert!(
        seen.0 >= kills / 2 && seen.1 >= 1,
        "kills that found files: {seen:?}"
    );
}

/// Resuming with a changed case, from a checkpoint of another version, from a damaged
/// checkpoint or from a folder without one is refused with what is wrong;
/// `[checkpoint]` may change, and --force resumes a changed case.
#[test]
fn resuming_refuses_a_changed_case_or_a_broken_checkpoint() {
    let _io = crate::io_lock();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut case = example("permeability_sc_array.toml");
    case.limit_steps(300).unwrap();
    let stopped = RunOptions {
        stop_at_step: Some(120),
        ..opts(&out, 2)
    };
    lbdem::run(&case, &stopped).unwrap();
    let ck = out.join("checkpoint.lbdem");
    let saved = std::fs::read(&ck).unwrap();
    let changed = Case::parse(
        &case.source.replace("max_steps = 300", "max_steps = 290"),
        None,
    )
    .unwrap();
    let e = lbdem::resume(Some(&changed), &opts(&out, 2)).unwrap_err();
    assert_eq!(e.variant(), "Resume");
    let e = e.to_string();
    assert!(
        e.contains("run.max_steps: 300 → 290") && e.contains("--force"),
        "{e}"
    );
    let recheck = Case::parse(
        &format!("{}\n[checkpoint]\nevery_minutes = 5.0\n", case.source),
        None,
    )
    .unwrap();
    // A broken checkpoint: truncated, or not one at all.
    std::fs::write(&ck, &saved[..saved.len() / 2]).unwrap();
    let e = lbdem::resume(None, &opts(&out, 2)).unwrap_err().to_string();
    assert!(e.contains("not a readable checkpoint"), "{e}");
    std::fs::write(&ck, b"kind = \"channel\"\n").unwrap();
    let e = lbdem::resume(None, &opts(&out, 2)).unwrap_err().to_string();
    assert!(e.contains("does not start as an lbdem checkpoint"), "{e}");
    let e = lbdem::resume(None, &opts(&dir.path().join("none"), 2))
        .unwrap_err()
        .to_string();
    assert!(e.contains("is not a run's output directory"), "{e}");
    // Another version: refused unless forced.
    let version = env!("CARGO_PKG_VERSION").as_bytes();
    let at = saved
        .windows(version.len())
        .position(|w| w == version)
        .expect("the header holds the version");
    let mut other = saved.clone();
    other[at..at + version.len()].copy_from_slice(&vec![b'9'; version.len()]);
    std::fs::write(&ck, &other).unwrap();
    let e = lbdem::resume(None, &opts(&out, 2)).unwrap_err().to_string();
    let nines = String::from_utf8(vec![b'9'; version.len()]).unwrap();
    assert!(
        e.contains(&format!(
            "was written by lbdem {nines}, this is lbdem {}",
            env!("CARGO_PKG_VERSION")
        )) && e.contains("pass --force"),
        "{e}"
    );
    std::fs::write(&ck, &saved).unwrap();
    lbdem::resume(Some(&recheck), &opts(&out, 2)).unwrap();
    assert_eq!(summary(&out)["steps"], 300);
    // --force: the changed case runs from the checkpoint.
    lbdem::run(
        &case,
        &RunOptions {
            force: true,
            ..stopped
        },
    )
    .unwrap();
    lbdem::resume(
        Some(&changed),
        &RunOptions {
            force: true,
            ..opts(&out, 2)
        },
    )
    .unwrap();
    assert_eq!(summary(&out)["steps"], 290);
}

/// An unphysical particle state stops the run with the step, the particle and the fix:
/// an overlap above a quarter of the radius, a particle behind a wall (not through an
/// outlet); the last checkpoint, written at a check that passed, is kept and named, and
/// `results.h5` is whole.
#[test]
fn an_unphysical_state_stops_naming_the_particle_and_keeps_the_last_checkpoint() {
    let _io = crate::io_lock();
    let impact = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/validation/dem_wall_impact.toml"),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, from: &str, to: &str, extra: &str| {
        assert!(impact.contains(from), "{from}");
        let text = format!("{}{extra}", impact.replace(from, to));
        let out = dir.path().join(name);
        let e = lbdem::run(&Case::parse(&text, None).unwrap(), &opts(&out, 1)).unwrap_err();
        assert_eq!(e.variant(), "Unstable", "{e}");
        (e.to_string(), out)
    };
    let (e, _) = run("overlap", "6.0e-4]", "3.0e-4]", "");
    for part in [
        "step 0",
        "an overlap of 40% of the radius",
        "particle 0 (centre",
        "and wall 0",
        "place the spheres apart",
    ] {
        assert!(e.contains(part), "{e}\nlacks {part}");
    }
    let (e, _) = run("escaped", "6.0e-4]", "-1.0e-4]", "");
    assert!(
        e.contains("a particle left the domain through wall 0 (not through an outlet)"),
        "{e}"
    );
    // At 40 m/s the impact's overlap passes a quarter of the radius between two rows.
    let fast = impact.replace("-0.5]", "-40.0]");
    let text = format!(
        "{}\n[checkpoint]\nevery_steps = 4\n",
        fast.replace("output_interval = 1.0e-4", "output_interval = 2.0e-7")
    );
    let out = dir.path().join("fast");
    let e = lbdem::run(&Case::parse(&text, None).unwrap(), &opts(&out, 1))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("an overlap of") && e.contains("reduce run.dt"),
        "{e}"
    );
    let header = lbdem::checkpoint::verify(&out.join("checkpoint.lbdem")).unwrap();
    assert!(
        e.contains(&format!(
            "the last checkpoint (step {}) is kept",
            header.steps
        )),
        "{e}"
    );
    let rows = datasets(&out.join("results.h5"))["/timeseries/time_s"].len();
    assert!(rows as u64 > header.steps, "{rows} rows");
    assert!(!out.join("results.h5.part").exists());
    // checkpoint.last_good: no periodic checkpoint, but the state of the last check that
    // passed is written when the guards stop the run; it resumes (to the same stop).
    let text = format!(
        "{}\n[checkpoint]\nevery_minutes = 0.0\nlast_good = true\n",
        fast.replace("output_interval = 1.0e-4", "output_interval = 2.0e-7")
    );
    let case = Case::parse(&text, None).unwrap();
    let out = dir.path().join("last_good");
    let e = lbdem::run(&case, &opts(&out, 1)).unwrap_err().to_string();
    let step: u64 = e["solver stopped at step ".len()..]
        .split(':')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let header = lbdem::checkpoint::verify(&out.join("checkpoint.lbdem")).unwrap();
    assert!(
        header.steps < step && step - header.steps <= 2,
        "{} / {step}: {e}",
        header.steps
    );
    assert!(
        e.contains(&format!(
            "the last checkpoint (step {}) is kept",
            header.steps
        )),
        "{e}"
    );
    let again = lbdem::resume(None, &opts(&out, 1)).unwrap_err().to_string();
    assert!(
        again.starts_with(&format!("solver stopped at step {step}:")),
        "{again}"
    );
}

/// `--jobs`: a relative-permeability case's saturations run side by side give the
/// curves of the run one after another, bit for bit, whatever the jobs (more jobs than
/// saturations included); such a run stopped anywhere resumes as the whole, and it
/// resumes only with its jobs.
#[test]
fn saturations_side_by_side_give_the_same_curves_and_resume_bit_for_bit() {
    let _io = crate::io_lock();
    let case = Case::parse(
        &RELPERM.replace("saturations = [0.4, 0.6]", "saturations = [0.3, 0.5, 0.7]"),
        None,
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let with_jobs = |out: &Path, jobs: usize, threads: usize| RunOptions {
        jobs,
        ..opts(out, threads)
    };
    let curve = |out: &Path| {
        let d = datasets(&out.join("results.h5"));
        let table: Vec<_> = d
            .into_iter()
            .filter(|(k, _)| k.starts_with("relative_permeability/"))
            .collect();
        let csv = std::fs::read_to_string(out.join("relative_permeability.csv")).unwrap();
        let s = summary(out);
        let keys = [
            "target_saturation",
            "water_saturation",
            "k_rw",
            "k_ro",
            "converged",
        ];
        (table, csv, keys.map(|k| s[k].clone()))
    };
    let one = dir.path().join("one");
    let s1 = lbdem::run(&case, &with_jobs(&one, 1, 2)).unwrap().summary;
    assert_eq!(s1["saturations_done"], 3);
    for jobs in [2, 3, 5] {
        let out = dir.path().join(format!("jobs{jobs}"));
        let s = lbdem::run(&case, &with_jobs(&out, jobs, 2))
            .unwrap()
            .summary;
        assert_eq!(curve(&out), curve(&one), "--jobs {jobs}");
        // Side by side, the run takes fewer steps of its own.
        assert!(s["steps"].as_u64() < s1["steps"].as_u64(), "{s:?}");
    }
    let whole = dir.path().join("jobs2");
    let part = dir.path().join("part");
    let stopped = lbdem::run(
        &case,
        &RunOptions {
            stop_at_step: Some(437),
            ..with_jobs(&part, 2, 2)
        },
    )
    .unwrap();
    assert_eq!(stopped.summary["checkpoint_step"], 437);
    let e = lbdem::resume(None, &opts(&part, 1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("--jobs 2"), "{e}");
    lbdem::resume(None, &with_jobs(&part, 2, 1)).unwrap();
    assert_same_run(&whole, &part, "relative_permeability, --jobs 2");
}
