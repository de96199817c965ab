//! The run driver: one loop for every case kind. It owns the output directory, the
//! thread pool, the stop flag (Ctrl-C), the progress bar, the check interval, the
//! numerical guards, the time-series appends, the steady-state and budget criteria,
//! and the summary's common keys; the kind's [`Model`] supplies the rest.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lbm::Solver;
use serde_json::{Map, Value, json};

use crate::case::Case;
use crate::error::RunError;
use crate::kinds::{Build, Guards, Model};
use crate::output::{OutputDir, RESULTS_FILE, ResultsFile};
use crate::units::Units;

/// How to run a case.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory.
    pub out: PathBuf,
    /// Worker threads (all cores when `None`).
    pub threads: Option<usize>,
    /// Overwrite an existing output directory.
    pub force: bool,
    /// Show a progress bar (only ever on a terminal).
    pub progress: bool,
    /// Set to `true` (e.g. from a Ctrl-C handler) to stop the run at the next step;
    /// the results so far are written and `summary.json` says `"interrupted": true`.
    pub stop: Arc<AtomicBool>,
    /// Where the run reports its progress for another thread to show (e.g. a notebook
    /// progress bar); independent of `progress`.
    pub watch: Option<Arc<RunProgress>>,
}

/// A run's progress as another thread sees it: steps done of the run's step budget.
#[derive(Debug, Default)]
pub struct RunProgress {
    /// Steps done.
    pub position: AtomicU64,
    /// The run's step budget (its `max_steps` or duration in steps).
    pub length: AtomicU64,
}

impl RunOptions {
    /// Options for running into `out` on all cores, with a progress bar.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        Self {
            out: out.into(),
            threads: None,
            force: false,
            progress: true,
            stop: Arc::default(),
            watch: None,
        }
    }
}

/// What a finished (or interrupted) run reports.
#[derive(Clone, Debug)]
pub struct RunOutcome {
    /// The output directory.
    pub out: PathBuf,
    /// The contents of `summary.json`.
    pub summary: Map<String, Value>,
}

/// How the driver's loop ended.
#[derive(Clone, Copy, Debug)]
pub struct RunStats {
    /// Steps done (the engine's count).
    pub steps: u64,
    /// The monitored value settled below the tolerance.
    pub converged: bool,
    /// The kind's own end came (e.g. a sphere resting on the floor).
    pub done: bool,
    /// A stop was requested.
    pub interrupted: bool,
    /// Relative change of the monitored value at the last check (per step where the
    /// schedule says so); infinite before two checks.
    pub relative_change: f64,
    /// Lattice Mach number at the last check (0 without a lattice).
    pub mach: f64,
    /// Million lattice-node updates per second of stepping (0 without a lattice).
    pub mlups: f64,
}

/// Runs a validated case into `opts.out`.
pub fn run(case: &Case, opts: &RunOptions) -> Result<RunOutcome, RunError> {
    let out = OutputDir::prepare(&opts.out, opts.force)?;
    out.write_case(&case.source)?;
    let pool = thread_pool(opts.threads)?;
    let threads = pool
        .as_ref()
        .map_or_else(rayon::current_num_threads, |p| p.current_num_threads());
    let started = Instant::now();
    let progress = Progress::new(0, opts.progress, opts.watch.clone());
    let mut model = case.kind.build(&Build {
        pool: pool.as_ref(),
        stop: &opts.stop,
        progress: &progress,
    })?;
    let mut results = ResultsFile::create(
        &out.file(RESULTS_FILE),
        case.kind(),
        &case.source,
        &model.results_units(),
    )?;
    let stats = drive(model.as_mut(), &mut results, &progress, &opts.stop)?;
    let mut summary = common_summary(model.as_ref(), &stats);
    summary.extend(model.finish(&results, &out, &stats)?);
    summary.insert("threads".into(), json!(threads));
    summary.insert("wall_time_s".into(), json!(started.elapsed().as_secs_f64()));
    let mut full = Map::new();
    full.insert("kind".into(), json!(case.kind()));
    full.insert("lbdem_version".into(), json!(env!("CARGO_PKG_VERSION")));
    full.extend(summary);
    out.write_summary(&full)?;
    Ok(RunOutcome {
        out: out.path().to_path_buf(),
        summary: full,
    })
}

/// Steps `model` by its schedule: batches of `check_interval` steps (a stop request
/// ends a batch at once), then the guards, a time-series row (and a snapshot), the
/// progress, and the steady-state and end tests.
pub(crate) fn drive(
    model: &mut dyn Model,
    results: &mut ResultsFile,
    progress: &Progress,
    stop: &AtomicBool,
) -> Result<RunStats, RunError> {
    let schedule = model.schedule();
    let mut stats = RunStats {
        steps: model.engine().steps(),
        converged: false,
        done: false,
        interrupted: false,
        relative_change: f64::INFINITY,
        mach: 0.0,
        mlups: 0.0,
    };
    progress.set_length(schedule.max_steps);
    let mut last: Option<f64> = None;
    let mut stepping = 0.0;
    let mut stepped = 0u64;
    let mut look = |model: &mut dyn Model, since: u64, stats: &mut RunStats| {
        model.engine_mut().refresh();
        let sums = model.engine().solver().map(Solver::fluid_sums);
        stats.mach = check(model, sums.as_ref())?;
        let obs = model.observe(sums.as_ref(), since)?;
        results.append(model.time(), &obs.row)?;
        if schedule.snapshots {
            model.snapshot(results)?;
        }
        let mut message = obs.message;
        if let Some(v) = obs.monitor {
            if let Some(l) = last {
                let per = if schedule.per_step {
                    since.max(1) as f64
                } else {
                    1.0
                };
                stats.relative_change = (v - l).abs() / v.abs().max(f64::MIN_POSITIVE) / per;
            }
            last = Some(v);
            let unit = if schedule.per_step { "/step" } else { "" };
            if !message.is_empty() {
                message.push_str(", ");
            }
            message.push_str(&format!("change {:.2e}{unit}", stats.relative_change));
        }
        stats.steps = model.engine().steps();
        progress.update(stats.steps, message);
        stats.done = obs.done;
        Ok::<(), RunError>(())
    };
    if schedule.record_initial {
        look(model, 0, &mut stats)?;
    }
    while model.engine().steps() < schedule.max_steps {
        let n = schedule
            .check_interval
            .min(schedule.max_steps - model.engine().steps());
        let t0 = Instant::now();
        let before = model.engine().steps();
        for _ in 0..n {
            if stop.load(Ordering::Relaxed) {
                stats.interrupted = true;
                break;
            }
            model.engine_mut().advance()?;
            model.after_step();
        }
        stepping += t0.elapsed().as_secs_f64();
        let since = model.engine().steps() - before;
        stepped += since;
        look(model, since, &mut stats)?;
        if stats.interrupted || stats.done {
            break;
        }
        if schedule
            .tolerance
            .is_some_and(|tol| stats.relative_change < tol)
        {
            stats.converged = true;
            break;
        }
    }
    progress.finish();
    stats.steps = model.engine().steps();
    if let Some(solver) = model.engine().solver()
        && stepping > 0.0
    {
        stats.mlups = solver.geometry().len() as f64 * stepped as f64 / stepping / 1e6;
    }
    Ok(stats)
}

/// The numerical guards: a non-finite fluid or particle state, a lattice Mach number
/// above the limit. Returns the Mach number (0 without a lattice).
pub(crate) fn check(model: &dyn Model, sums: Option<&lbm::FluidSums>) -> Result<f64, RunError> {
    let guards = model.guards();
    let e = model.engine();
    let mut mach = 0.0;
    if let (Some(solver), Some(sums)) = (e.solver(), sums) {
        mach = lattice_guard(solver, sums, &guards)?;
    }
    if let Some(p) = e.particles() {
        let bad = (0..p.len()).find(|&i| {
            !(p.position[i].iter().all(|c| c.is_finite())
                && p.velocity[i].iter().all(|c| c.is_finite()))
        });
        if let Some(i) = bad {
            return Err(RunError::Unstable {
                step: e.steps(),
                what: "non-finite position or velocity".into(),
                place: format!("particle {}", p.id[i]),
                hint: guards.particle_fix.clone(),
            });
        }
    }
    Ok(mach)
}

/// A non-finite fluid state or a Mach number above `guards.max_mach` is an error
/// naming the step, the node and the fix; returns the Mach number.
fn lattice_guard(solver: &Solver, sums: &lbm::FluidSums, guards: &Guards) -> Result<f64, RunError> {
    let [nx, ny, _] = solver.geometry().dims();
    let place = |i: usize| format!("node ({}, {}, {})", i % nx, (i / nx) % ny, i / (nx * ny));
    if let Some(i) = sums.first_bad {
        return Err(RunError::Unstable {
            step: solver.time_step(),
            what: format!(
                "the solution became non-finite (density {})",
                solver.moments(i).0
            ),
            place: place(i),
            hint: guards.unstable_fix.clone(),
        });
    }
    let mach = sums.max_speed * 3f64.sqrt();
    if mach > guards.max_mach {
        return Err(RunError::Unstable {
            step: solver.time_step(),
            what: format!(
                "lattice Mach number {mach:.3} exceeded lattice.max_mach = {}",
                guards.max_mach
            ),
            place: "the fastest node".into(),
            hint: guards.mach_fix.clone(),
        });
    }
    Ok(mach)
}

/// The summary entries every run has: steps and time, whether it was interrupted; for
/// the lattice kinds Δx, Δt and MLUPS; where a value is monitored, whether it settled
/// and its last relative change.
fn common_summary(model: &dyn Model, stats: &RunStats) -> Map<String, Value> {
    let schedule = model.schedule();
    let mut m = Map::new();
    if let Some(u) = model.units() {
        m.insert("dx_m".into(), json!(u.dx));
    }
    m.insert("dt_s".into(), json!(model.results_units().dt));
    m.insert("steps".into(), json!(stats.steps));
    m.insert("simulated_time_s".into(), json!(model.time()));
    if schedule.tolerance.is_some() || schedule.per_step {
        m.insert("converged".into(), json!(stats.converged));
    }
    m.insert("interrupted".into(), json!(stats.interrupted));
    if schedule.tolerance.is_some() || schedule.per_step {
        let key = if schedule.per_step {
            "relative_change_per_step"
        } else {
            "relative_change"
        };
        m.insert(key.into(), finite_or_null(stats.relative_change));
    }
    if model.units().is_some() {
        m.insert("mlups".into(), json!(stats.mlups));
    }
    m
}

/// A pool of `threads` workers, or `None` for rayon's global pool (all cores).
pub(crate) fn thread_pool(
    threads: Option<usize>,
) -> Result<Option<Arc<rayon::ThreadPool>>, RunError> {
    threads
        .map(|n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map(Arc::new)
                .map_err(|e| RunError::Threads {
                    threads: n,
                    message: e.to_string(),
                })
        })
        .transpose()
}

/// A lattice solver on `geometry` with the case's `[lattice]` and a body force along
/// x, in `pool` when given.
pub(crate) fn lattice_solver(
    geometry: lbm::Geometry,
    lattice: &crate::case::LatticeSection,
    force_x: f64,
    pool: Option<&Arc<rayon::ThreadPool>>,
) -> Result<Solver, RunError> {
    let params = lbm::Params {
        tau: lattice.tau,
        collision: lattice.collision(),
        force: [force_x, 0.0, 0.0],
    };
    let solver = Solver::new(geometry, params)?;
    Ok(match pool {
        Some(p) => solver.with_pool(p.clone()),
        None => solver,
    })
}

/// A progress bar on stderr: steps, rate and ETA; hidden when not on a terminal.
pub struct Progress {
    bar: ProgressBar,
    watch: Option<Arc<RunProgress>>,
}

impl Progress {
    /// A bar over `len` steps, drawn when `enabled` and on a terminal; reported to
    /// `watch` always.
    pub fn new(len: u64, enabled: bool, watch: Option<Arc<RunProgress>>) -> Self {
        let bar = if enabled && std::io::stderr().is_terminal() {
            let b = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
            b.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:30}] {pos}/{len} steps, {per_sec}, ETA {eta} {msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            b
        } else {
            ProgressBar::hidden()
        };
        let p = Self { bar, watch };
        p.set_length(len);
        p
    }

    /// A bar that shows nothing and reports nowhere.
    pub fn hidden() -> Self {
        Self::new(0, false, None)
    }

    /// Starts a phase of `len` steps.
    pub fn set_length(&self, len: u64) {
        if let Some(w) = &self.watch {
            w.length.store(len, Ordering::Relaxed);
            w.position.store(0, Ordering::Relaxed);
        }
        self.bar.set_length(len);
        self.bar.set_position(0);
    }

    /// `step` steps done, with a message.
    pub fn update(&self, step: u64, msg: String) {
        if let Some(w) = &self.watch {
            w.position.store(step, Ordering::Relaxed);
        }
        self.bar.set_position(step);
        self.bar.set_message(msg);
    }

    /// Clears the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// The final fluid state in SI, for `/fluid`.
pub(crate) fn write_fluid(
    results: &ResultsFile,
    solver: &Solver,
    units: &Units,
) -> Result<(), RunError> {
    let (velocity, density) = fluid_si(solver, units);
    let g = solver.geometry();
    results.write_fluid(g.dims(), &velocity, &density, &g.solid_mask())
}

/// The velocity (m/s) and density (kg/m³) of every node, x fastest.
pub(crate) fn fluid_si(solver: &Solver, units: &Units) -> (Vec<[f64; 3]>, Vec<f64>) {
    let (rho, u) = solver.macroscopic();
    let density = rho.iter().map(|&r| units.density_to_si(r)).collect();
    let velocity = u
        .iter()
        .map(|v| v.map(|c| units.velocity_to_si(c)))
        .collect();
    (velocity, density)
}

/// JSON has no infinity: a non-finite number becomes null.
pub(crate) fn finite_or_null(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}
