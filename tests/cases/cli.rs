//! The `lbdem` binary: check, run, refusals and exit codes.

use std::path::Path;
use std::process::Command;

fn lbdem() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lbdem"))
}

#[test]
fn check_prints_derived_parameters_in_both_unit_systems() {
    let _io = crate::io_lock();
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/permeability_sc_array.toml");
    let out = lbdem().arg("check").arg(&case).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for row in [
        "lattice spacing Δx",
        "time step Δt",
        "relaxation time τ",
        "kinematic viscosity ν",
        "lattice Mach number",
        "Reynolds number",
        "cell count",
        "estimated memory",
        "estimated time per step",
    ] {
        assert!(text.contains(row), "check output lacks {row}:\n{text}");
    }
}

#[test]
fn run_writes_results_and_a_bad_case_fails_cleanly() {
    let _io = crate::io_lock();
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("bad.toml");
    std::fs::write(&case, "kind = \"channel\"\n[lattice]\ndx = 1e-4\ntau = 0.4\n[channel]\nwidth = 1.6e-3\nacceleration = 1e-4\n").unwrap();
    let out = lbdem()
        .arg("run")
        .arg(&case)
        .arg("--out")
        .arg(dir.path().join("o"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("bad.toml:4: lattice.tau = 0.4: must be > 0.5"),
        "{err}"
    );
    assert!(
        !dir.path().join("o").exists(),
        "a refused case must not create its output"
    );

    std::fs::write(&case, "kind = \"channel\"\n[lattice]\ndx = 1e-4\n[channel]\nwidth = 1.6e-3\nacceleration = 1e-4\n[run]\nmax_steps = 30\n").unwrap();
    let o = dir.path().join("good");
    let out = lbdem()
        .arg("run")
        .arg(&case)
        .arg("--out")
        .arg(&o)
        .arg("--threads")
        .arg("1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        o.join("summary.json").exists()
            && o.join("results.h5").exists()
            && o.join("case.toml").exists()
    );
    let again = lbdem()
        .arg("run")
        .arg(&case)
        .arg("--out")
        .arg(&o)
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8(again.stderr).unwrap().contains("--force"));
}

/// Off a terminal (a batch job's log) a run writes its progress as lines on stderr:
/// elapsed time, steps of the phase, rate, ETA and the run's message; every 30 s by
/// default, at every row with `--progress-every 0`; a bad interval is refused.
#[test]
fn a_run_off_a_terminal_logs_its_progress_as_lines() {
    let _io = crate::io_lock();
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("c.toml");
    std::fs::write(&case, "kind = \"channel\"\n[lattice]\ndx = 1e-4\n[channel]\nwidth = 1.6e-3\nacceleration = 1e-4\n[run]\nmax_steps = 300\ncheck_interval = 100\n").unwrap();
    let run = |every: &str| {
        lbdem()
            .arg("run")
            .arg(&case)
            .arg("--out")
            .arg(dir.path().join(format!("o{every}")))
            .args(["--threads", "1", "--progress-every", every])
            .output()
            .unwrap()
    };
    let out = run("0");
    assert!(out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("steps/s, ETA")).collect();
    assert!(lines.len() >= 3, "{err}");
    assert!(
        lines.last().unwrap().contains("300/300 steps (100.0%)"),
        "{err}"
    );
    // The default waits 30 s between lines: none in a run of a fraction of a second.
    let quiet = run("30");
    assert!(quiet.status.success());
    assert!(!String::from_utf8(quiet.stderr).unwrap().contains("ETA"));
    let bad = run("nan");
    assert!(!bad.status.success());
    assert!(
        String::from_utf8(bad.stderr)
            .unwrap()
            .contains("--progress-every")
    );
}

/// SIGTERM (what a scheduler sends at a job's time limit) stops a run like Ctrl-C: the
/// results so far are written and `summary.json` says it was interrupted.
#[test]
fn sigterm_stops_a_run_cleanly_with_its_summary() {
    let _io = crate::io_lock();
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("long.toml");
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples/permeability_sc_array.toml"),
    )
    .unwrap()
    .replace("dx = 2.0e-5", "dx = 5.0e-6")
    .replace("force_lattice = 1e-5", "force_lattice = 1e-6")
    .replace("max_steps = 50000", "max_steps = 100000000");
    std::fs::write(&case, text).unwrap();
    let out = dir.path().join("o");
    let mut child = lbdem()
        .arg("run")
        .arg(&case)
        .arg("--out")
        .arg(&out)
        .arg("--threads")
        .arg("1")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Let it start stepping.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended by itself"
    );
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
    let status = child.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{status:?}: {err}");
    assert!(err.contains("interrupted"), "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["interrupted"], true, "{s}");
    assert!(s["steps"].as_u64().unwrap() > 0);
    let f = hdf5::File::open(out.join("results.h5")).unwrap();
    assert!(f.dataset("fluid/velocity").is_ok());
}

/// Input the CLI must refuse with a message, never a panic or an abort: a lattice that
/// would not fit in memory, an empty file, a directory, a file that is not UTF-8, a
/// file that does not exist.
#[test]
fn the_cli_refuses_bad_files_and_huge_lattices_with_a_message() {
    let _io = crate::io_lock();
    let dir = tempfile::tempdir().unwrap();
    let huge = dir.path().join("huge.toml");
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("examples/permeability_sc_array.toml"),
    )
    .unwrap()
    .replace("dx = 2.0e-5", "dx = 2.0e-9");
    std::fs::write(&huge, text).unwrap();
    let empty = dir.path().join("empty.toml");
    std::fs::write(&empty, "").unwrap();
    let binary = dir.path().join("binary.toml");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x41]).unwrap();
    for (file, expect) in [
        (huge.as_path(), "lattice.dx = 0.000000002"),
        (empty.as_path(), "kind = (missing)"),
        (dir.path(), "directory"),
        (binary.as_path(), "UTF-8"),
        (dir.path().join("absent.toml").as_path(), "No such file"),
    ] {
        for cmd in ["check", "run"] {
            let mut c = lbdem();
            c.arg(cmd).arg(file);
            if cmd == "run" {
                c.arg("--out").arg(dir.path().join("never"));
            }
            let out = c.output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(1),
                "{cmd} {}: {err}",
                file.display()
            );
            assert!(err.contains(expect), "{cmd} {}: {err}", file.display());
            assert!(!err.contains("panicked"), "{err}");
            assert!(!dir.path().join("never").exists());
        }
    }
    // --jobs is for the saturations of a relative-permeability case, and at least 1.
    let case = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples/permeability_sc_array.toml");
    for (jobs, expect) in [
        ("2", "--jobs runs the saturations"),
        ("0", "--jobs must be ≥ 1"),
    ] {
        let out = lbdem()
            .args(["run", "--jobs", jobs, "--out"])
            .arg(dir.path().join("never"))
            .arg(&case)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "--jobs {jobs}: {err}");
        assert!(err.contains(expect), "--jobs {jobs}: {err}");
        assert!(!dir.path().join("never").exists());
    }
}
