//! The case kinds: each is one file implementing [`Kind`], listed once in [`REGISTRY`].
//!
//! A kind parses and validates its case (deriving, once, everything its run needs — the
//! [`Kind::Setup`]), prints its derived parameters (`lbdem check`), and builds a
//! [`Model`]: the steppable state with the hooks the run driver
//! ([`crate::driver`]) calls — the schedule, a time-series row per check, the final
//! output and the kind's summary entries. `lbdem check`, `lbdem run`,
//! [`crate::Simulation`] and the Python package reach a kind only through here.
//! docs/architecture.md has the checklist for adding one.

pub mod channel;
pub mod dem;
pub mod fixed_sphere_drag;
pub mod packing;
pub mod permeability;
pub mod relative_permeability;
pub mod sand_production;
pub mod settling_sphere;

use std::any::Any;
use std::fmt::Debug;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use serde::de::DeserializeOwned;
use serde_json::{Map, Value};

use crate::case::{Context, Derived};
use crate::driver::{Progress, RunStats};
use crate::engine::Engine;
use crate::error::{CaseError, RunError};
use crate::output::{OutputDir, ResultsFile};
use crate::units::Units;

/// Every case kind, by its `kind` string: the one list to extend.
pub const REGISTRY: &[Registration] = &[
    register::<channel::ChannelCase>(),
    register::<dem::DemCase>(),
    register::<fixed_sphere_drag::FixedSphereDragCase>(),
    register::<packing::PackingCase>(),
    register::<permeability::PermeabilityCase>(),
    register::<relative_permeability::RelpermCase>(),
    register::<sand_production::SandProductionCase>(),
    register::<settling_sphere::SettlingSphereCase>(),
];

/// The `kind` strings of [`REGISTRY`], in order.
pub fn names() -> impl Iterator<Item = &'static str> {
    REGISTRY.iter().map(|r| r.name)
}

/// A case kind: the schema of its case file (deserialised strictly) and what its runs
/// need.
pub trait Kind: Clone + Debug + Send + Sync + DeserializeOwned + 'static {
    /// The `kind` string.
    const NAME: &'static str;
    /// Everything validation derives and the run uses (lattice size, units, …),
    /// computed once when the case is parsed.
    type Setup: Clone + Debug + Send + Sync + 'static;

    /// Checks every value and derives the setup; an error names the key and the fix.
    fn setup(&self, ctx: &Context) -> Result<Self::Setup, CaseError>;

    /// The table `lbdem check` prints.
    fn derived(&self, setup: &Self::Setup) -> Derived;

    /// The keys to set, and their values, so that the run stops within `steps` steps of
    /// the kind (`run.max_steps` or its equivalent); none when it already does.
    /// [`crate::Case::limit_steps`] writes them into the case text and parses that
    /// again, so that a limited case's text is the case it runs.
    fn step_limit(&self, setup: &Self::Setup, steps: u64) -> Vec<StepLimit>;

    /// Builds the state a run starts from.
    fn build(&self, setup: &Self::Setup, env: &Build) -> Result<Box<dyn Model>, RunError>;
}

/// A key of the case (dotted path) and the value [`Kind::step_limit`] sets it to.
#[derive(Clone, Debug, PartialEq)]
pub enum StepLimit {
    /// An integer key.
    Int(&'static str, u64),
    /// A real key.
    Real(&'static str, f64),
}

impl StepLimit {
    /// `key = min(current, cap)` for an integer key: the edit when it lowers `current`.
    pub fn int_at_most(key: &'static str, current: u64, cap: u64) -> Option<Self> {
        (cap < current).then_some(Self::Int(key, cap))
    }
}

/// What building a model gets.
pub struct Build<'a> {
    /// The run's thread pool (rayon's global pool when `None`).
    pub pool: Option<&'a Arc<rayon::ThreadPool>>,
    /// Set to abandon a long construction (a packing's compaction).
    pub stop: &'a AtomicBool,
    /// Where a long construction reports its progress.
    pub progress: &'a Progress,
    /// A checkpoint's state will be imported into the model (a resumed run): a long
    /// construction (a sample's preparation) may be skipped, as long as the engine
    /// built has the case's shape (lattice, materials, walls).
    pub restoring: bool,
    /// Independent parts to run side by side (`--jobs`: a relative-permeability run's
    /// saturations); 1 elsewhere.
    pub jobs: usize,
}

/// A built case: an engine and the run hooks of its kind.
pub trait Model: Send + Sync {
    /// The engine that steps.
    fn engine(&self) -> &dyn Engine;
    /// The engine, mutably.
    fn engine_mut(&mut self) -> &mut dyn Engine;
    /// The lattice units (`None` for the DEM-only kinds).
    fn units(&self) -> Option<&Units>;
    /// The units recorded in `results.h5`: the lattice units, or the DEM step.
    fn results_units(&self) -> Units {
        *self.units().expect("a lattice kind has units")
    }
    /// What the numerical guards check and which keys they name.
    fn guards(&self) -> Guards;
    /// How long the driver steps and how often it looks.
    fn schedule(&self) -> Schedule;
    /// The time-series row and the monitored value after a batch of `since` steps
    /// (`sums`: the fluid's, for the kinds with a lattice).
    fn observe(
        &mut self,
        sums: Option<&lbm::FluidSums>,
        since: u64,
    ) -> Result<Observation, RunError>;
    /// Called by the run driver after every step (a cheap per-step record, e.g. a
    /// flux to integrate); nothing by default.
    fn after_step(&mut self) {}
    /// A failure of the engine's step, told in the kind's terms (where, why, and the
    /// case keys that change it); as it is by default. Called by [`advance`].
    fn explain(&self, err: RunError) -> RunError {
        err
    }
    /// What the model holds beyond its engine's state and the case that a run's next
    /// steps and rows depend on (records accumulated row by row), for a checkpoint;
    /// nothing by default.
    fn extra_state(&self) -> Vec<u8> {
        Vec::new()
    }
    /// Restores [`Model::extra_state`] (after the engine's state was imported).
    fn restore_extra(&mut self, _bytes: &[u8]) -> Result<(), RunError> {
        Ok(())
    }
    /// Called at every check where [`Schedule::snapshots`], after its row: the kind
    /// writes a snapshot when one is due (and its logs).
    fn snapshot(&mut self, _results: &mut ResultsFile) -> Result<(), RunError> {
        Ok(())
    }
    /// Writes the final output and returns the kind's own summary entries.
    fn finish(
        &mut self,
        results: &ResultsFile,
        out: &OutputDir,
        stats: &RunStats,
    ) -> Result<Map<String, Value>, RunError>;

    /// Simulated time (s).
    fn time(&self) -> f64 {
        let e = self.engine();
        e.time()
            .unwrap_or_else(|| self.units().map_or(0.0, |u| u.time_to_si(e.steps() as f64)))
    }
}

/// One step of `model`'s engine, a failure told through [`Model::explain`]: how the run
/// driver and [`crate::Simulation`] step a model.
pub(crate) fn advance(model: &mut dyn Model) -> Result<(), RunError> {
    model.engine_mut().advance().map_err(|e| model.explain(e))
}

/// The guards' limits and the fixes they name.
#[derive(Clone, Debug)]
pub struct Guards {
    /// Largest lattice Mach number allowed (`lattice.max_mach`).
    pub max_mach: f64,
    /// The fix for a non-finite or non-positive fluid state.
    pub unstable_fix: String,
    /// The fix for a Mach number above `max_mach`.
    pub mach_fix: String,
    /// The fix for a non-finite particle state, an overlap above `max_overlap` or a
    /// particle that left through a wall.
    pub particle_fix: String,
    /// Largest overlap of two spheres (or a sphere and a wall) allowed, as a fraction of
    /// the smaller radius ([`MAX_OVERLAP`]).
    pub max_overlap: f64,
}

/// The overlap, as a fraction of the radius, at which a run stops as unphysical: Hertz
/// contact is meant for overlaps of a few percent (the sand cases are set for 1–2% at
/// the confining stress); a quarter of the radius means a DEM step too long for the
/// stiffness, or grains far too soft for the load.
pub const MAX_OVERLAP: f64 = 0.25;

impl Guards {
    /// Guards of a fluid driven by the force that `force_key` sets: reduce it (or raise
    /// τ) when the state goes unstable or too fast.
    pub fn lattice(max_mach: f64, force_key: &str) -> Self {
        Self {
            max_mach,
            unstable_fix: format!("reduce {force_key} or raise lattice.tau"),
            mach_fix: format!("reduce {force_key}"),
            particle_fix: String::new(),
            max_overlap: MAX_OVERLAP,
        }
    }

    /// Guards of a DEM-only kind.
    pub fn particles(fix: &str) -> Self {
        Self {
            max_mach: f64::INFINITY,
            unstable_fix: String::new(),
            mach_fix: String::new(),
            particle_fix: fix.into(),
            max_overlap: MAX_OVERLAP,
        }
    }
}

/// How the driver runs a model.
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    /// Step budget: the driver stops when the engine has done this many steps.
    pub max_steps: u64,
    /// Steps between checks (guards, a time-series row, the steady-state test).
    pub check_interval: u64,
    /// Steady when the monitored value changes by less than this (relative) between
    /// checks; `None`: run the whole budget (or to the kind's own end).
    pub tolerance: Option<f64>,
    /// The relative change is per step (divided by the steps between checks).
    pub per_step: bool,
    /// A row (and snapshot) of the initial state before any step.
    pub record_initial: bool,
    /// Call [`Model::snapshot`] at every check.
    pub snapshots: bool,
}

impl Schedule {
    /// The steady-state schedule of a `[run]` section: `run.max_steps`, checks every
    /// `run.check_interval` steps, steady below `run.tolerance`.
    pub fn steady(run: &crate::case::RunSection) -> Self {
        Self {
            max_steps: run.max_steps,
            check_interval: run.check_interval,
            tolerance: Some(run.tolerance),
            per_step: false,
            record_initial: false,
            snapshots: false,
        }
    }
}

/// What a model reports at a check.
#[derive(Clone, Debug, Default)]
pub struct Observation {
    /// The time-series row: `(column, value)` in SI.
    pub row: Vec<(&'static str, f64)>,
    /// Further rows at the same time (the lanes of a relative-permeability run with
    /// `--jobs`), after `row`.
    pub more_rows: Vec<Vec<(&'static str, f64)>>,
    /// The value whose relative change decides the steady state.
    pub monitor: Option<f64>,
    /// Text for the progress bar (the driver adds the change).
    pub message: String,
    /// The kind's own end has come (e.g. a sphere resting on the floor).
    pub done: bool,
}

/// A kind as the registry knows it: its name and its parser.
pub struct Registration {
    /// The `kind` string.
    pub name: &'static str,
    parse: fn(&Context) -> Result<Box<dyn ParsedCase>, CaseError>,
}

impl Registration {
    /// Deserialises and validates a case of this kind.
    pub(crate) fn parse(&self, ctx: &Context) -> Result<Box<dyn ParsedCase>, CaseError> {
        (self.parse)(ctx)
    }
}

const fn register<K: Kind>() -> Registration {
    Registration {
        name: K::NAME,
        parse: parse::<K>,
    }
}

fn parse<K: Kind>(ctx: &Context) -> Result<Box<dyn ParsedCase>, CaseError> {
    let case: K = ctx.deserialize()?;
    let setup = case.setup(ctx)?;
    Ok(Box::new(Parsed { case, setup }))
}

/// A validated case of some kind, with its setup.
pub trait ParsedCase: Debug + Send + Sync {
    /// The `kind` string.
    fn name(&self) -> &'static str;
    /// The table `lbdem check` prints.
    fn derived(&self) -> Derived;
    /// The keys that cap the run at `steps` steps ([`Kind::step_limit`]).
    fn step_limit(&self, steps: u64) -> Vec<StepLimit>;
    /// Builds the state a run starts from.
    fn build(&self, env: &Build) -> Result<Box<dyn Model>, RunError>;
    /// A copy.
    fn clone_box(&self) -> Box<dyn ParsedCase>;
    /// The typed case (`downcast_ref::<Parsed<K>>`).
    fn as_any(&self) -> &dyn Any;
}

/// A case of kind `K` and its setup.
#[derive(Clone, Debug)]
pub struct Parsed<K: Kind> {
    /// The case as read.
    pub case: K,
    /// What validation derived from it.
    pub setup: K::Setup,
}

impl<K: Kind> ParsedCase for Parsed<K> {
    fn name(&self) -> &'static str {
        K::NAME
    }
    fn derived(&self) -> Derived {
        self.case.derived(&self.setup)
    }
    fn step_limit(&self, steps: u64) -> Vec<StepLimit> {
        self.case.step_limit(&self.setup, steps)
    }
    fn build(&self, env: &Build) -> Result<Box<dyn Model>, RunError> {
        self.case.build(&self.setup, env)
    }
    fn clone_box(&self) -> Box<dyn ParsedCase> {
        Box::new(self.clone())
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
}

impl Clone for Box<dyn ParsedCase> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}
