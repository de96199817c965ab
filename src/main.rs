//! `lbdem`: run, check and analyse lbdem case files.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use lbdem::{Case, RunOptions};

/// Coupled lattice-Boltzmann / discrete-element simulation of sand production.
#[derive(Parser)]
#[command(name = "lbdem", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a case file; results go to DIR (default: out/<case name>). With --resume DIR,
    /// continue the run in DIR from its checkpoint (the case file, if given, must be the
    /// checkpoint's unless --force).
    Run {
        /// The case file (TOML).
        #[arg(required_unless_present = "resume")]
        case: Option<PathBuf>,
        /// Output directory.
        #[arg(long, conflicts_with = "resume")]
        out: Option<PathBuf>,
        /// Continue the run in DIR from its checkpoint.lbdem, bit for bit as if it had
        /// not stopped.
        #[arg(long, value_name = "DIR")]
        resume: Option<PathBuf>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Saturations of a relative_permeability case to run side by side, sharing the
        /// threads (default 1: one after another); the curves do not depend on it.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Overwrite an existing output directory; with --resume, resume a checkpoint of
        /// another version or with a changed case.
        #[arg(long)]
        force: bool,
        /// Print the summary as JSON on stdout when done.
        #[arg(long)]
        json: bool,
        /// When stderr is not a terminal (a batch job, nohup), write a progress line
        /// to it every SECONDS of wall time (0: at every time-series row).
        #[arg(long, value_name = "SECONDS", default_value_t = 30.0)]
        progress_every: f64,
    },
    /// Validate a case file and print every derived parameter, in SI and lattice units.
    Check {
        /// The case file (TOML).
        case: PathBuf,
    },
    /// Force-chain network metrics of the contact snapshots in a results file; the
    /// time series go into the file under /timeseries/network_*.
    Network {
        /// A results.h5 with /contacts or /snapshots/*/contacts.
        results: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
        /// Analyse only snapshot K (0-based; negative counts from the end).
        #[arg(long, allow_hyphen_values = true)]
        snapshot: Option<i64>,
        /// Contacts count as edges above this normal force (N).
        #[arg(long, default_value_t = 0.0)]
        threshold: f64,
        /// Strong contacts carry more than this factor times the mean force.
        #[arg(long, default_value_t = 1.0)]
        strong_factor: f64,
    },
}

fn main() -> ExitCode {
    // Die quietly on a closed pipe (`lbdem network f.h5 | head`), as Unix tools do.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    match cli.command {
        Command::Check { case } => match Case::load(&case) {
            Ok(c) => {
                println!("{}: kind = \"{}\" is valid", case.display(), c.kind());
                let mut out = std::io::stdout().lock();
                let _ = c.derived().print(&mut out);
                ExitCode::SUCCESS
            }
            Err(e) => fail(&e),
        },
        Command::Network {
            results,
            json,
            snapshot,
            threshold,
            strong_factor,
        } => {
            let options = lbdem::network::NetworkOptions {
                force_threshold: threshold,
                strong_factor,
            };
            match lbdem::analysis::analyse(&results, snapshot, &options) {
                Ok(report) => {
                    print_network(&report, json);
                    ExitCode::SUCCESS
                }
                Err(e) => fail(&e),
            }
        }
        Command::Run {
            case,
            out,
            resume,
            threads,
            jobs,
            force,
            json,
            progress_every,
        } => {
            let c = match case.as_deref().map(Case::load).transpose() {
                Ok(c) => c,
                Err(e) => return fail(&e),
            };
            if threads == Some(0) {
                eprintln!("error: --threads must be ≥ 1");
                return ExitCode::FAILURE;
            }
            if !(progress_every >= 0.0 && progress_every.is_finite()) {
                eprintln!("error: --progress-every must be a number of seconds ≥ 0");
                return ExitCode::FAILURE;
            }
            if jobs == 0 {
                eprintln!("error: --jobs must be ≥ 1");
                return ExitCode::FAILURE;
            }
            if let Some(c) = c
                .as_ref()
                .filter(|c| jobs > 1 && c.kind() != "relative_permeability")
            {
                eprintln!(
                    "error: --jobs runs the saturations of a relative_permeability case side by side; this case is kind = \"{}\": leave --jobs out",
                    c.kind()
                );
                return ExitCode::FAILURE;
            }
            if let Some(c) = &c {
                let _ = c.derived().print_warnings(&mut std::io::stderr());
            }
            let out = match (&resume, out, &case) {
                (Some(dir), _, _) => dir.clone(),
                (None, Some(out), _) => out,
                (None, None, Some(case)) => default_out(case),
                (None, None, None) => return fail(&"give a case file, or --resume DIR"),
            };
            let opts = RunOptions {
                threads,
                force,
                jobs,
                progress_every: std::time::Duration::from_secs_f64(progress_every),
                ..RunOptions::new(out)
            };
            let stop = opts.stop.clone();
            let _ = ctrlc::set_handler(move || {
                eprintln!(
                    "\ninterrupted: stopping at the next step, writing a checkpoint and the results so far"
                );
                stop.store(true, std::sync::atomic::Ordering::SeqCst);
            });
            let outcome = match (&resume, &c) {
                (Some(_), c) => lbdem::resume(c.as_ref(), &opts),
                (None, Some(c)) => lbdem::run(c, &opts),
                (None, None) => return fail(&"give a case file, or --resume DIR"),
            };
            match outcome {
                Ok(outcome) => {
                    if json {
                        println!(
                            "{}",
                            serde_json::to_string_pretty(&outcome.summary).unwrap()
                        );
                    } else {
                        print_summary(&outcome);
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => fail(&e),
            }
        }
    }
}

fn default_out(case: &Path) -> PathBuf {
    let stem = case
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "case".into());
    PathBuf::from("out").join(stem)
}

fn print_summary(outcome: &lbdem::RunOutcome) {
    println!("results in {}", outcome.out.display());
    for (k, v) in &outcome.summary {
        println!("  {k:<32} {v}");
    }
}

fn print_network(r: &lbdem::analysis::NetworkReport, json: bool) {
    if json {
        let snaps: Vec<serde_json::Value> = r
            .snapshots
            .iter()
            .zip(&r.metrics)
            .zip(&r.evolution)
            .map(|(((name, t), m), ev)| {
                let mut o = serde_json::Map::new();
                o.insert("name".into(), serde_json::json!(name));
                o.insert(
                    "time_s".into(),
                    if t.is_finite() {
                        serde_json::json!(t)
                    } else {
                        serde_json::Value::Null
                    },
                );
                for (k, v) in m.scalars() {
                    o.insert(k.into(), serde_json::json!(v));
                }
                o.insert(
                    "degree_histogram".into(),
                    serde_json::json!(m.degree.histogram),
                );
                if let Some(e) = ev {
                    o.insert("ruptures".into(), serde_json::json!(e.ruptures()));
                    o.insert(
                        "reorganisations".into(),
                        serde_json::json!(e.reorganisations()),
                    );
                    o.insert(
                        "new_contacts".into(),
                        serde_json::json!(e.new_contacts.len()),
                    );
                    o.insert(
                        "lost_contacts".into(),
                        serde_json::json!(e.lost_contacts.len()),
                    );
                }
                serde_json::Value::Object(o)
            })
            .collect();
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "snapshots": snaps })).unwrap()
        );
        return;
    }
    print!("{:<32}", "metric");
    for (name, _) in &r.snapshots {
        print!(" {name:>14}");
    }
    println!();
    let rows = r.metrics[0].scalars().len();
    for i in 0..rows {
        print!("{:<32}", r.metrics[0].scalars()[i].0);
        for m in &r.metrics {
            let v = m.scalars()[i].1;
            if v.fract() == 0.0 && v.abs() < 1e12 {
                print!(" {v:>14.0}")
            } else {
                print!(" {v:>14.6}")
            }
        }
        println!();
    }
    for (label, f) in [
        (
            "ruptures",
            (|e: &lbdem::network::Evolution| e.ruptures())
                as fn(&lbdem::network::Evolution) -> usize,
        ),
        ("reorganisations", |e| e.reorganisations()),
        ("new_contacts", |e| e.new_contacts.len()),
        ("lost_contacts", |e| e.lost_contacts.len()),
    ] {
        if r.evolution.len() > 1 {
            print!("{label:<32}");
            for e in &r.evolution {
                print!(
                    " {:>14}",
                    e.as_ref().map_or("-".to_string(), |e| f(e).to_string())
                );
            }
            println!();
        }
    }
    if let Some(p) = &r.written_to {
        println!(
            "time series written to {} under /timeseries/network_*",
            p.display()
        );
    }
}

fn fail(e: &dyn std::fmt::Display) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::FAILURE
}
