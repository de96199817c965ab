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

use crate::case::{Case, CheckpointSection};
use crate::checkpoint::{self, CHECKPOINT_FILE, Position};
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
    /// Show a progress bar on a terminal, or a progress line every `progress_every`
    /// when stderr is not one (a batch job's log).
    pub progress: bool,
    /// Wall time between two progress lines off a terminal ([`PROGRESS_LOG_INTERVAL`]
    /// by default; zero: a line at every time-series row).
    pub progress_every: std::time::Duration,
    /// Set to `true` (e.g. from a Ctrl-C handler) to stop the run at the next step;
    /// the results so far are written and `summary.json` says `"interrupted": true`.
    pub stop: Arc<AtomicBool>,
    /// Where the run reports its progress for another thread to show (e.g. a notebook
    /// progress bar); independent of `progress`.
    pub watch: Option<Arc<RunProgress>>,
    /// Stop as `stop` would once the engine has done this many steps (a run in chunks
    /// of a wall-time budget, or a test of the checkpoints): the run ends interrupted,
    /// with its checkpoint.
    pub stop_at_step: Option<u64>,
    /// Independent parts of the case to run side by side: the saturations of a
    /// `relative_permeability` case (`lbdem run --jobs`); 1 by default. The results do
    /// not depend on it.
    pub jobs: usize,
}

/// A run's progress as another thread sees it: steps done of the run's step budget.
#[derive(Debug, Default)]
pub struct RunProgress {
    /// Steps done.
    pub position: AtomicU64,
    /// The run's step budget (its `max_steps` or duration in steps); 0 while the run
    /// builds, before its budget is known. Stored after `position` with `Release`
    /// ordering: load it first, with `Acquire`.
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
            progress_every: PROGRESS_LOG_INTERVAL,
            stop: Arc::default(),
            watch: None,
            stop_at_step: None,
            jobs: 1,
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
    execute(case, opts, &out, None)
}

/// Continues the run in `opts.out` from its checkpoint (`checkpoint.lbdem`): the case
/// is the checkpoint's, or `case` when given; a case that differs from the
/// checkpoint's (but for `[checkpoint]`), or a checkpoint of another lbdem version, is
/// refused with what differs unless `opts.force`. The results are, bit for bit, those
/// of the run had it not been stopped.
pub fn resume(case: Option<&Case>, opts: &RunOptions) -> Result<RunOutcome, RunError> {
    let dir = &opts.out;
    if !dir.is_dir() {
        return Err(RunError::Resume(format!(
            "{} is not a run's output directory",
            dir.display()
        )));
    }
    let path = dir.join(CHECKPOINT_FILE);
    let header = checkpoint::read_header(&path)?;
    let version = env!("CARGO_PKG_VERSION");
    if header.lbdem_version != version && !opts.force {
        return Err(RunError::Resume(format!(
            "{} was written by lbdem {}, this is lbdem {version}; pass --force to resume it anyway (the results may then differ from an uninterrupted run's)",
            path.display(),
            header.lbdem_version
        )));
    }
    let stored = Case::parse(&header.case_toml, header.case_path.as_deref())?;
    let case = match case {
        Some(c) => {
            let changed = case_differences(&stored.source, &c.source);
            if c.kind() != stored.kind() {
                return Err(RunError::Resume(format!(
                    "the checkpoint is of a {} case, the case given is {}",
                    stored.kind(),
                    c.kind()
                )));
            }
            if !changed.is_empty() && !opts.force {
                return Err(RunError::Resume(format!(
                    "the case differs from the checkpoint's: {}; pass --force to resume with it anyway, or leave the case out to resume the checkpoint's",
                    changed.join("; ")
                )));
            }
            c.clone()
        }
        None => stored,
    };
    let out = OutputDir::existing(dir);
    out.write_case(&case.source)?;
    execute(&case, opts, &out, Some(&path))
}

/// The keys (dotted paths) whose values differ between two case texts, `[checkpoint]`
/// aside, as `key: old → new`.
fn case_differences(old: &str, new: &str) -> Vec<String> {
    fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
        match v {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    flatten(&key, v, out);
                }
            }
            toml::Value::Array(items) if items.iter().any(|i| i.is_table()) => {
                for (i, v) in items.iter().enumerate() {
                    flatten(&format!("{prefix}[{i}]"), v, out);
                }
            }
            other => out.push((prefix.to_string(), other.to_string())),
        }
    }
    let keys = |text: &str| {
        let mut out = Vec::new();
        if let Ok(t) = text.parse::<toml::Table>() {
            flatten("", &toml::Value::Table(t), &mut out);
        }
        out.retain(|(k, _)| !(k == "checkpoint" || k.starts_with("checkpoint.")));
        out.into_iter()
            .collect::<std::collections::BTreeMap<_, _>>()
    };
    let (a, b) = (keys(old), keys(new));
    let mut diff = Vec::new();
    for (k, v) in &a {
        match b.get(k) {
            Some(w) if w == v => {}
            Some(w) => diff.push(format!("{k}: {v} → {w}")),
            None => diff.push(format!("{k}: {v} → (left out)")),
        }
    }
    for (k, w) in &b {
        if !a.contains_key(k) {
            diff.push(format!("{k}: (left out) → {w}"));
        }
    }
    diff
}

/// Builds the model (and restores a checkpoint into it), steps it, writes the final
/// output and the summary.
fn execute(
    case: &Case,
    opts: &RunOptions,
    out: &OutputDir,
    resumed: Option<&std::path::Path>,
) -> Result<RunOutcome, RunError> {
    let pool = thread_pool(opts.threads)?;
    let threads = pool
        .as_ref()
        .map_or_else(rayon::current_num_threads, |p| p.current_num_threads());
    let started = Instant::now();
    let progress = Progress::new(0, opts.progress, opts.progress_every, opts.watch.clone());
    let mut model = case.kind.build(&Build {
        pool: pool.as_ref(),
        stop: &opts.stop,
        progress: &progress,
        restoring: resumed.is_some(),
        jobs: opts.jobs,
    })?;
    let results_path = out.file(RESULTS_FILE);
    let (mut results, start, prior) = match resumed {
        None => (
            ResultsFile::create(
                &results_path,
                case.kind(),
                &case.source,
                &model.results_units(),
            )?,
            None,
            None,
        ),
        Some(path) => {
            // The checkpoint is read once the model is built, so that what is left of
            // the memory is known: the state is held beside the engine while imported.
            let need = std::fs::metadata(path).map_or(0, |m| m.len());
            let available = crate::case::available_memory_bytes();
            if need > available {
                return Err(RunError::Resume(format!(
                    "reading the checkpoint needs {:.3} GB of memory beside the run's lattice, and {:.3} GB are left once it is built (LBDEM_MAX_MEMORY overrides this figure); free memory or resume on a larger machine",
                    need as f64 / 1e9,
                    available as f64 / 1e9
                )));
            }
            let c = checkpoint::read(path)?;
            model.engine_mut().import_state(&c.state)?;
            model.restore_extra(&c.extra)?;
            if !c.results.is_empty() {
                let work = crate::output::working_path(&results_path);
                crate::output::write_synced(&work, &c.results)?;
            }
            (
                ResultsFile::open_working(&results_path)?,
                Some(c.position),
                Some(c.header),
            )
        }
    };
    let mut saver = Checkpointer {
        path: out.file(CHECKPOINT_FILE),
        policy: case.checkpoint.clone(),
        kind: case.kind(),
        case_toml: case.source.clone(),
        case_path: case
            .path
            .as_ref()
            .map(|p| std::path::absolute(p).unwrap_or_else(|_| p.clone())),
        started,
        prior_wall: prior.as_ref().map_or(0.0, |h| h.wall_time_s),
        last: Instant::now(),
        last_step: model.engine().steps(),
        sequence: prior.as_ref().map_or(0, |h| h.sequence),
        enabled: !opts.stop.load(Ordering::Relaxed),
        written: None,
        good: None,
    };
    let driven = drive(
        model.as_mut(),
        &mut results,
        &progress,
        &opts.stop,
        opts.stop_at_step,
        Some(&mut saver),
        start,
    );
    let stats = match driven {
        Ok(s) => s,
        Err(mut e) => {
            if !matches!(e, RunError::Output { .. }) {
                saver.save_good(&mut results);
            }
            // What was written stays readable; the last checkpoint, if any, is kept.
            let _ = results.close();
            if let (RunError::Unstable { hint, .. }, Some(step)) = (&mut e, saver.written) {
                hint.push_str(&format!(
                    "; the last checkpoint (step {step}) is kept: change the case and continue from it with lbdem run --resume {} CASE --force",
                    out.path().display()
                ));
            }
            return Err(e);
        }
    };
    let mut summary = common_summary(model.as_ref(), &stats);
    summary.extend(model.finish(&results, out, &stats)?);
    results.close()?;
    summary.insert("threads".into(), json!(threads));
    summary.insert(
        "wall_time_s".into(),
        json!(saver.prior_wall + started.elapsed().as_secs_f64()),
    );
    if let Some(h) = &prior {
        summary.insert("resumed_from_step".into(), json!(h.steps));
    }
    if stats.interrupted && saver.written.is_some() {
        summary.insert("checkpoint_step".into(), json!(saver.written));
    } else if !stats.interrupted {
        // The run is whole: its checkpoint is of no more use.
        let _ = std::fs::remove_file(&saver.path);
    }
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

/// When and where the driver saves checkpoints.
pub(crate) struct Checkpointer {
    path: PathBuf,
    policy: CheckpointSection,
    kind: &'static str,
    case_toml: String,
    case_path: Option<PathBuf>,
    started: Instant,
    prior_wall: f64,
    last: Instant,
    last_step: u64,
    sequence: u64,
    /// False when the run was stopped before stepping (an unfinished preparation is
    /// not a state to resume).
    enabled: bool,
    /// The step of the last checkpoint written by this run.
    written: Option<u64>,
    /// The last good state, kept with `checkpoint.last_good`.
    good: Option<Good>,
}

impl Checkpointer {
    /// Whether a checkpoint is due at a check at `step`.
    fn due(&self, step: u64) -> bool {
        let p = &self.policy;
        self.enabled
            && step > self.last_step
            && (p.every_steps.is_some_and(|n| step - self.last_step >= n)
                || (p.every_minutes > 0.0
                    && self.last.elapsed().as_secs_f64() >= 60.0 * p.every_minutes))
    }

    /// With `checkpoint.last_good`, keeps a copy of `model`'s state at a check that
    /// passed the guards (`position`).
    fn remember(&mut self, model: &dyn Model, position: Position) {
        if self.enabled && self.policy.last_good {
            self.good = Some(Good {
                state: model.engine().export_state(),
                extra: model.extra_state(),
                at: (model.engine().steps(), model.time()),
                position,
            });
        }
    }

    /// Writes the kept last good state as the final checkpoint of a run its guards or
    /// a solver stopped; best effort (the run's error is what the user hears, and a
    /// failed write leaves the older checkpoint).
    fn save_good(&mut self, results: &mut ResultsFile) {
        if let Some(g) = self.good.take() {
            let _ = self.save_state(&g.state, &g.extra, g.at, results, &g.position);
        }
    }

    /// Writes the checkpoint of `model` at `position`, with the results as they are.
    fn save(
        &mut self,
        model: &dyn Model,
        results: &mut ResultsFile,
        position: &Position,
    ) -> Result<(), RunError> {
        let view = model.engine().state_view();
        let extra = model.extra_state();
        let at = (model.engine().steps(), model.time());
        self.save_state(&view, &extra, at, results, position)
    }

    /// Writes a checkpoint of `state` (at `(steps, time)`) with `extra` and the
    /// results as they are.
    fn save_state(
        &mut self,
        state: &impl serde::Serialize,
        extra: &[u8],
        (steps, time): (u64, f64),
        results: &mut ResultsFile,
        position: &Position,
    ) -> Result<(), RunError> {
        self.sequence += 1;
        let header = checkpoint::Header {
            format: checkpoint::FORMAT,
            lbdem_version: env!("CARGO_PKG_VERSION").into(),
            kind: self.kind.into(),
            case_toml: self.case_toml.clone(),
            case_path: self.case_path.clone(),
            steps,
            time_s: time,
            wall_time_s: self.prior_wall + self.started.elapsed().as_secs_f64(),
            sequence: self.sequence,
        };
        checkpoint::write(
            &self.path,
            &header,
            position,
            state,
            extra,
            results.flushed()?,
        )?;
        results.publish()?;
        self.last = Instant::now();
        self.last_step = steps;
        self.written = Some(steps);
        Ok(())
    }
}

/// The state at the last check that passed the guards (`checkpoint.last_good`).
struct Good {
    state: crate::engine::State,
    extra: Vec<u8>,
    at: (u64, f64),
    position: Position,
}

/// Steps `model` by its schedule: batches up to the next check (every
/// `check_interval` steps from the start; a stop request ends a batch at once), then
/// the guards, a time-series row (and a snapshot), the progress, a checkpoint when due,
/// and the steady-state and end tests. `start`: where a resumed run stood.
pub(crate) fn drive(
    model: &mut dyn Model,
    results: &mut ResultsFile,
    progress: &Progress,
    stop: &AtomicBool,
    stop_at: Option<u64>,
    mut saver: Option<&mut Checkpointer>,
    start: Option<Position>,
) -> Result<RunStats, RunError> {
    let schedule = model.schedule();
    let steps0 = model.engine().steps();
    let mut pos = start.unwrap_or(Position {
        origin: steps0,
        last_check: steps0,
        last_monitor: None,
        relative_change: f64::INFINITY,
        rows: 0,
    });
    let mut stats = RunStats {
        steps: steps0,
        converged: false,
        done: false,
        interrupted: false,
        relative_change: pos.relative_change,
        mach: 0.0,
        mlups: 0.0,
    };
    progress.set_length(schedule.max_steps);
    let mut last: Option<f64> = pos.last_monitor;
    let mut stepping = 0.0;
    let mut stepped = 0u64;
    let mut look =
        |model: &mut dyn Model, results: &mut ResultsFile, since: u64, stats: &mut RunStats| {
            model.engine_mut().refresh();
            let sums = model.engine().solver().map(Solver::fluid_sums);
            stats.mach = check(model, sums.as_ref())?;
            let obs = model.observe(sums.as_ref(), since)?;
            results.append(model.time(), &obs.row)?;
            for row in &obs.more_rows {
                results.append(model.time(), row)?;
            }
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
                    stats.relative_change = relative_change(v, l) / per;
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
            Ok::<(Option<f64>, usize), RunError>((last, results.rows()))
        };
    if start.is_none() && schedule.record_initial {
        let (monitor, rows) = look(model, results, 0, &mut stats)?;
        (pos.last_monitor, pos.rows) = (monitor, rows as u64);
    }
    if (start.is_some() || schedule.record_initial)
        && let Some(s) = saver.as_deref_mut()
    {
        s.remember(model, pos);
    }
    while model.engine().steps() < schedule.max_steps {
        let next = (pos.last_check + schedule.check_interval).min(schedule.max_steps);
        let n = next.saturating_sub(model.engine().steps());
        let t0 = Instant::now();
        let before = model.engine().steps();
        for _ in 0..n {
            if stop.load(Ordering::Relaxed) || stop_at.is_some_and(|s| model.engine().steps() >= s)
            {
                stats.interrupted = true;
                break;
            }
            crate::kinds::advance(model)?;
            model.after_step();
        }
        stepping += t0.elapsed().as_secs_f64();
        stepped += model.engine().steps() - before;
        let since = model.engine().steps() - pos.last_check;
        if stats.interrupted {
            // The state between two checks; the row of the stop is not part of it.
            if let Some(s) = saver.as_deref_mut()
                && s.enabled
                && s.policy.on_stop
            {
                s.save(model, results, &pos)?;
            }
            look(model, results, since, &mut stats)?;
            break;
        }
        let (monitor, rows) = look(model, results, since, &mut stats)?;
        pos = Position {
            last_check: model.engine().steps(),
            last_monitor: monitor,
            relative_change: stats.relative_change,
            rows: rows as u64,
            ..pos
        };
        if let Some(s) = saver.as_deref_mut() {
            s.remember(model, pos);
        }
        if stats.done {
            break;
        }
        if schedule
            .tolerance
            .is_some_and(|tol| stats.relative_change < tol)
        {
            stats.converged = true;
            break;
        }
        if model.engine().steps() < schedule.max_steps
            && let Some(s) = saver.as_deref_mut()
            && s.due(model.engine().steps())
        {
            s.save(model, results, &pos)?;
        }
    }
    progress.finish();
    stats.steps = model.engine().steps();
    if let Some(nodes) = model.engine().lattice_nodes()
        && stepping > 0.0
    {
        stats.mlups = nodes as f64 * stepped as f64 / stepping / 1e6;
    }
    Ok(stats)
}

/// The relative change of a monitored value from `last` to `v`, the steady-state test
/// of [`drive`] and [`converge`].
fn relative_change(v: f64, last: f64) -> f64 {
    (v - last).abs() / v.abs().max(f64::MIN_POSITIVE)
}

/// Steps `model` as [`drive`] would by its steady-state schedule — checks every
/// `check_interval` steps, the guards, steady when the monitored value's relative
/// change falls below the tolerance, at most `max_steps` — but with no results file,
/// progress or checkpoint: for a solve inside another run (a sand-production
/// sample's permeability). Returns the last monitored value and the steps taken; the
/// same steps and value as `lbdem run` of the same case.
pub(crate) fn converge(
    model: &mut dyn Model,
    stop: &AtomicBool,
) -> Result<(f64, u64, bool), RunError> {
    let schedule = model.schedule();
    let mut last: Option<f64> = None;
    let mut value = f64::NAN;
    let mut converged = false;
    while model.engine().steps() < schedule.max_steps && !stop.load(Ordering::Relaxed) {
        let next = (model.engine().steps() + schedule.check_interval).min(schedule.max_steps);
        while model.engine().steps() < next {
            crate::kinds::advance(model)?;
            model.after_step();
        }
        model.engine_mut().refresh();
        let sums = model.engine().solver().map(Solver::fluid_sums);
        check(model, sums.as_ref())?;
        let obs = model.observe(sums.as_ref(), schedule.check_interval)?;
        let Some(v) = obs.monitor else { break };
        value = v;
        if let Some(l) = last {
            let change = relative_change(v, l);
            if schedule.tolerance.is_some_and(|tol| change < tol) {
                converged = true;
                break;
            }
        }
        last = Some(v);
    }
    Ok((value, model.engine().steps(), converged))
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
    if let Some(d) = e.dem() {
        let at = |id: u64| {
            let x = d.particles.index_of(id).map(|i| d.particles.position[i]);
            x.map_or(format!("particle {id}"), |x| {
                format!(
                    "particle {id} (centre ({:.4e}, {:.4e}, {:.4e}) m)",
                    x.x, x.y, x.z
                )
            })
        };
        let hint = if e.steps() == 0 {
            "in the initial state: place the spheres apart and in front of every wall".to_string()
        } else {
            guards.particle_fix.clone()
        };
        if let Some((id, k)) = d.escaped() {
            return Err(RunError::Unstable {
                step: e.steps(),
                what: format!(
                    "a particle left the domain through wall {k} (not through an outlet)"
                ),
                place: at(id),
                hint,
            });
        }
        if let Some((ratio, id, with)) = d.worst_overlap()
            && ratio > guards.max_overlap
        {
            let other = match with {
                dem::Touching::Particle(j) => format!("particle {j}"),
                dem::Touching::Wall(k) => format!("wall {k}"),
            };
            return Err(RunError::Unstable {
                step: e.steps(),
                what: format!(
                    "an overlap of {:.0}% of the radius (the limit is {:.0}%: the contacts have left Hertz's range)",
                    100.0 * ratio,
                    100.0 * guards.max_overlap
                ),
                place: format!("{} and {other}", at(id)),
                hint,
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

/// Wall time between two progress lines when stderr is not a terminal (a batch job's
/// log, `nohup`): the bar's figures as one line.
pub const PROGRESS_LOG_INTERVAL: std::time::Duration = std::time::Duration::from_secs(30);

/// A progress bar on stderr: steps, rate and ETA. When stderr is not a terminal, the
/// same as a line every [`PROGRESS_LOG_INTERVAL`] instead.
pub struct Progress {
    bar: ProgressBar,
    watch: Option<Arc<RunProgress>>,
    /// The line mode's clock: the run's and the phase's start, and the last line's
    /// time (the phase's length is the bar's, hidden then).
    log: Option<std::sync::Mutex<LogLines>>,
}

struct LogLines {
    start: Instant,
    phase: Instant,
    last: Instant,
    every: std::time::Duration,
}

/// `seconds` as `h:mm:ss`.
fn clock(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// One progress line: elapsed, steps of the phase, rate, ETA and the run's message.
fn progress_line(elapsed: f64, phase: f64, step: u64, len: u64, msg: &str) -> String {
    let rate = step as f64 / phase.max(1e-9);
    let eta = if step > 0 && len >= step {
        clock((len - step) as f64 / rate)
    } else {
        "?".to_string()
    };
    let pct = if len > 0 {
        100.0 * step as f64 / len as f64
    } else {
        0.0
    };
    format!(
        "[{}] {step}/{len} steps ({pct:.1}%), {rate:.1} steps/s, ETA {eta} {msg}",
        clock(elapsed)
    )
}

impl Progress {
    /// A bar over `len` steps, drawn when `enabled` and on a terminal, or written as a
    /// line every `every` when `enabled` and not; reported to `watch` always.
    pub fn new(
        len: u64,
        enabled: bool,
        every: std::time::Duration,
        watch: Option<Arc<RunProgress>>,
    ) -> Self {
        let terminal = std::io::stderr().is_terminal();
        let log = (enabled && !terminal).then(|| {
            let now = Instant::now();
            std::sync::Mutex::new(LogLines {
                start: now,
                phase: now,
                last: now,
                every,
            })
        });
        let bar = if enabled && terminal {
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
        let p = Self { bar, watch, log };
        p.set_length(len);
        p
    }

    /// A bar that shows nothing and reports nowhere.
    pub fn hidden() -> Self {
        Self::new(0, false, PROGRESS_LOG_INTERVAL, None)
    }

    /// Starts a phase of `len` steps.
    pub fn set_length(&self, len: u64) {
        if let Some(w) = &self.watch {
            // The position first: a watcher that reads the new length (Acquire)
            // then sees this phase's position, not the last phase's.
            w.position.store(0, Ordering::Relaxed);
            w.length.store(len, Ordering::Release);
        }
        self.bar.set_length(len);
        self.bar.set_position(0);
        if let Some(l) = &self.log {
            let mut l = l.lock().unwrap_or_else(|e| e.into_inner());
            l.phase = Instant::now();
        }
    }

    /// `step` steps done, with a message.
    pub fn update(&self, step: u64, msg: String) {
        if let Some(w) = &self.watch {
            w.position.store(step, Ordering::Relaxed);
        }
        if let Some(l) = &self.log {
            let mut l = l.lock().unwrap_or_else(|e| e.into_inner());
            if l.last.elapsed() >= l.every {
                l.last = Instant::now();
                let line = progress_line(
                    l.start.elapsed().as_secs_f64(),
                    l.phase.elapsed().as_secs_f64(),
                    step,
                    self.bar.length().unwrap_or(0),
                    &msg,
                );
                eprintln!("{line}");
            }
        }
        self.bar.set_position(step);
        self.bar.set_message(msg);
    }

    /// Clears the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// The final fluid state in SI, for `/fluid`, computed and written one x-plane at a
/// time (the rows of a plane in parallel): the run's peak memory stays that of its
/// lattice.
pub(crate) fn write_fluid(
    results: &ResultsFile,
    solver: &Solver,
    units: &Units,
) -> Result<(), RunError> {
    write_fluid_in(results, "fluid", solver, units)
}

/// [`write_fluid`] as the group `group` (e.g. a snapshot's `snapshots/<step>/fluid`).
pub(crate) fn write_fluid_in(
    results: &ResultsFile,
    group: &str,
    solver: &Solver,
    units: &Units,
) -> Result<(), RunError> {
    use rayon::prelude::*;
    let g = solver.geometry();
    let [_, _, nz] = g.dims();
    results.write_fluid_planes(group, g.dims(), |x, velocity, density, solid| {
        let mut fill = || {
            velocity
                .par_chunks_mut(3 * nz)
                .zip(density.par_chunks_mut(nz))
                .zip(solid.par_chunks_mut(nz))
                .enumerate()
                .for_each(|(y, ((u, rho), flag))| {
                    for z in 0..nz {
                        let i = g.index(x, y, z);
                        let (r, v) = solver.moments(i);
                        rho[z] = units.density_to_si(r);
                        for c in 0..3 {
                            u[3 * z + c] = units.velocity_to_si(v[c]);
                        }
                        flag[z] = u8::from(!g.is_fluid(i));
                    }
                })
        };
        match solver.pool() {
            Some(p) => p.install(fill),
            None => fill(),
        }
    })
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
