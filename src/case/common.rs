//! Sections shared by every kind: `[fluid]`, `[lattice]`, `[run]`, and the table of
//! derived parameters that `lbdem check` prints.

use serde::Deserialize;

use super::Context;
use crate::error::CaseError;
use crate::kinds::StepLimit;
use crate::units::Units;
use lbm::Collision;

/// `[fluid]`: the fluid's properties (SI).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidSection {
    /// Density ρ (kg/m³); 1000 by default.
    #[serde(default = "default_density")]
    pub density: f64,
    /// Kinematic viscosity ν (m²/s); give this or `dynamic_viscosity`; 1e-6 (water)
    /// when neither is given.
    pub kinematic_viscosity: Option<f64>,
    /// Dynamic viscosity μ (Pa·s).
    pub dynamic_viscosity: Option<f64>,
}

fn default_density() -> f64 {
    1000.0
}

impl Default for FluidSection {
    fn default() -> Self {
        Self {
            density: default_density(),
            kinematic_viscosity: None,
            dynamic_viscosity: None,
        }
    }
}

impl FluidSection {
    /// Kinematic viscosity (m²/s).
    pub fn nu(&self) -> f64 {
        match (self.kinematic_viscosity, self.dynamic_viscosity) {
            (Some(nu), _) => nu,
            (None, Some(mu)) => mu / self.density,
            (None, None) => 1e-6,
        }
    }

    pub(crate) fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        positive(ctx, "fluid.density", self.density, "kg/m³")?;
        if self.kinematic_viscosity.is_some() && self.dynamic_viscosity.is_some() {
            return Err(ctx.invalid(
                "fluid.dynamic_viscosity",
                format!("{}", self.dynamic_viscosity.unwrap()),
                "give either fluid.kinematic_viscosity (m²/s) or fluid.dynamic_viscosity (Pa·s), not both".into(),
            ));
        }
        if let Some(nu) = self.kinematic_viscosity {
            positive(ctx, "fluid.kinematic_viscosity", nu, "m²/s")?;
        }
        if let Some(mu) = self.dynamic_viscosity {
            positive(ctx, "fluid.dynamic_viscosity", mu, "Pa·s")?;
        }
        Ok(())
    }
}

/// Collision model names of `lattice.collision`.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum CollisionName {
    /// BGK (single relaxation time).
    Bgk,
    /// TRT (two relaxation times), the default.
    #[default]
    Trt,
}

/// `[lattice]`: resolution and collision model.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatticeSection {
    /// Lattice spacing Δx (m); required.
    pub dx: f64,
    /// Relaxation time τ (> ½); 1.0 by default.
    #[serde(default = "default_tau")]
    pub tau: f64,
    /// `"trt"` (default) or `"bgk"`.
    #[serde(default)]
    pub collision: CollisionName,
    /// TRT magic parameter Λ; 3/16 by default.
    #[serde(default = "default_magic")]
    pub magic: f64,
    /// Largest lattice Mach number `|u| / c_s` allowed; 0.1 by default.
    #[serde(default = "default_max_mach")]
    pub max_mach: f64,
}

fn default_tau() -> f64 {
    1.0
}
fn default_magic() -> f64 {
    3.0 / 16.0
}
fn default_max_mach() -> f64 {
    0.1
}

impl LatticeSection {
    /// The collision model.
    pub fn collision(&self) -> Collision {
        match self.collision {
            CollisionName::Bgk => Collision::Bgk,
            CollisionName::Trt => Collision::Trt { magic: self.magic },
        }
    }

    /// Lattice viscosity `c_s²(τ − ½)`.
    pub fn nu_lattice(&self) -> f64 {
        (self.tau - 0.5) / 3.0
    }

    pub(crate) fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        positive(ctx, "lattice.dx", self.dx, "m")?;
        if !(self.tau > 0.5) || !self.tau.is_finite() {
            return Err(ctx.invalid(
                "lattice.tau",
                self.tau.to_string(),
                "must be > 0.5 (viscosity ν = c_s²(τ − ½) would be zero or negative); 0.6 to 1.5 is the usual range".into(),
            ));
        }
        if self.collision == CollisionName::Trt && !(self.magic > 0.0 && self.magic.is_finite()) {
            return Err(ctx.invalid(
                "lattice.magic",
                self.magic.to_string(),
                "the TRT magic parameter Λ must be > 0; 3/16 = 0.1875 puts bounce-back walls exactly halfway".into(),
            ));
        }
        if !(self.max_mach > 0.0 && self.max_mach <= 0.3) {
            return Err(ctx.invalid(
                "lattice.max_mach",
                self.max_mach.to_string(),
                "must be in (0, 0.3]: the lattice-Boltzmann method is only accurate at low Mach number".into(),
            ));
        }
        Ok(())
    }
}

/// `[checkpoint]`: when a run saves its whole state to `checkpoint.lbdem` in its output
/// directory, from which `lbdem run --resume DIR` continues it bit for bit. A checkpoint
/// is taken at a check (a time-series row) once `every_steps` steps or `every_minutes`
/// of wall time have passed since the last one, and when the run is stopped (Ctrl-C,
/// SIGTERM) if `on_stop`. Only the newest is kept.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CheckpointSection {
    /// Steps of the kind between checkpoints; none by default.
    pub every_steps: Option<u64>,
    /// Minutes of wall time between checkpoints; 30 by default, 0 for none.
    #[serde(default = "default_checkpoint_minutes")]
    pub every_minutes: f64,
    /// A checkpoint when the run is stopped; true by default.
    #[serde(default = "default_true")]
    pub on_stop: bool,
    /// Keep a copy of the state at every check that passes the guards, and write it as
    /// the final checkpoint when the run goes unstable or a solver stops it; false by
    /// default (a copy of the populations: 152 more bytes per cell).
    #[serde(default)]
    pub last_good: bool,
}

fn default_checkpoint_minutes() -> f64 {
    30.0
}
fn default_true() -> bool {
    true
}

impl Default for CheckpointSection {
    fn default() -> Self {
        Self {
            every_steps: None,
            every_minutes: default_checkpoint_minutes(),
            on_stop: true,
            last_good: false,
        }
    }
}

impl CheckpointSection {
    /// Refuses a zero step interval and a negative or non-finite wall-time one.
    pub(crate) fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        if self.every_steps == Some(0) {
            return Err(ctx.invalid(
                "checkpoint.every_steps",
                "0".into(),
                "must be at least 1 (leave it out for no step interval)".into(),
            ));
        }
        if !(self.every_minutes.is_finite() && self.every_minutes >= 0.0) {
            return Err(ctx.invalid(
                "checkpoint.every_minutes",
                self.every_minutes.to_string(),
                "must be a finite number of minutes ≥ 0 (0: none by wall time)".into(),
            ));
        }
        Ok(())
    }
}

/// `[run]`: how long and how often.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Hard limit on time steps; 200 000 by default.
    #[serde(default = "default_max_steps")]
    pub max_steps: u64,
    /// Steps between convergence checks and time-series rows; 100 by default.
    #[serde(default = "default_check_interval")]
    pub check_interval: u64,
    /// Steady when the relative change of the monitored quantity between two checks
    /// falls below this; 1e-6 by default.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Body force density along x in lattice units (permeability: 1e-5 by default, the
    /// paper's value; channel: see `channel.acceleration`).
    pub force_lattice: Option<f64>,
    /// Largest memory the run may take (bytes); the memory available when absent.
    #[serde(default)]
    pub max_memory: Option<f64>,
}

pub(crate) fn default_max_steps() -> u64 {
    200_000
}
pub(crate) fn default_check_interval() -> u64 {
    100
}
pub(crate) fn default_tolerance() -> f64 {
    1e-6
}

impl Default for RunSection {
    fn default() -> Self {
        Self {
            max_steps: default_max_steps(),
            check_interval: default_check_interval(),
            tolerance: default_tolerance(),
            force_lattice: None,
            max_memory: None,
        }
    }
}

/// `run.max_steps` and `run.check_interval` capped at `steps`.
pub(crate) fn run_step_limit(max_steps: u64, check_interval: u64, steps: u64) -> Vec<StepLimit> {
    [
        StepLimit::int_at_most("run.max_steps", max_steps, steps),
        StepLimit::int_at_most("run.check_interval", check_interval, steps.max(1)),
    ]
    .into_iter()
    .flatten()
    .collect()
}

impl RunSection {
    /// The keys that cap the run at `steps` steps (and check at least that often).
    pub fn step_limit(&self, steps: u64) -> Vec<StepLimit> {
        run_step_limit(self.max_steps, self.check_interval, steps)
    }

    pub(crate) fn validate(&self, ctx: &Context) -> Result<(), CaseError> {
        validate_run_control(ctx, self.max_steps, self.check_interval, self.tolerance)?;
        if let Some(f) = self.force_lattice
            && !(f.is_finite() && f > 0.0)
        {
            return Err(ctx.invalid(
                "run.force_lattice",
                f.to_string(),
                "must be a positive lattice force density, e.g. 1e-5".into(),
            ));
        }
        Ok(())
    }
}

/// The checks every `[run]` section shares: a step cap and a check interval of at
/// least one step, and a relative tolerance in (0, 1).
pub(crate) fn validate_run_control(
    ctx: &Context,
    max_steps: u64,
    check_interval: u64,
    tolerance: f64,
) -> Result<(), CaseError> {
    if max_steps == 0 {
        return Err(ctx.invalid("run.max_steps", "0".into(), "must be ≥ 1".into()));
    }
    if check_interval == 0 {
        return Err(ctx.invalid("run.check_interval", "0".into(), "must be ≥ 1".into()));
    }
    if !(tolerance > 0.0 && tolerance < 1.0) {
        return Err(ctx.invalid(
            "run.tolerance",
            tolerance.to_string(),
            "must be in (0, 1), e.g. 1e-6".into(),
        ));
    }
    Ok(())
}

pub(crate) fn positive(ctx: &Context, key: &str, v: f64, unit: &str) -> Result<(), CaseError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ctx.invalid(
            key,
            v.to_string(),
            format!("must be a positive size in {unit}"),
        ))
    }
}

/// Cells spanning `length` metres at spacing `dx`; refuses lengths that are not a whole
/// number of cells (to 0.1%) or fewer than `min` cells.
pub(crate) fn cells(
    ctx: &Context,
    key: &str,
    length: f64,
    dx: f64,
    min: usize,
) -> Result<usize, CaseError> {
    positive(ctx, key, length, "m")?;
    let n = length / dx;
    let r = n.round();
    if (n - r).abs() > 1e-3 * r.max(1.0) {
        return Err(ctx.invalid(
            key,
            length.to_string(),
            format!(
                "is {n:.4} lattice spacings (lattice.dx = {dx}); make it a whole number of cells, e.g. {}",
                r.max(1.0) * dx
            ),
        ));
    }
    let r = r as usize;
    if r < min {
        return Err(ctx.invalid(
            key,
            length.to_string(),
            format!("is {r} cells; at least {min} are needed (refine lattice.dx)"),
        ));
    }
    Ok(r)
}

/// A derived parameter: its value in SI (with unit) and/or lattice units.
#[derive(Clone, Debug, PartialEq)]
pub struct DerivedEntry {
    /// What it is.
    pub name: String,
    /// SI value and unit.
    pub si: Option<(f64, String)>,
    /// Lattice-unit value.
    pub lattice: Option<f64>,
}

/// Everything `lbdem check` prints about a case.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Derived {
    /// The rows, in print order.
    pub entries: Vec<DerivedEntry>,
    /// What the case may run into although it is valid (a combination seen to be
    /// unstable, say), each with its fix: printed after the rows as `warning: …`.
    pub warnings: Vec<String>,
}

impl Derived {
    /// Adds a row.
    pub fn push(&mut self, name: &str, si: Option<(f64, &str)>, lattice: Option<f64>) {
        self.entries.push(DerivedEntry {
            name: name.into(),
            si: si.map(|(v, u)| (v, u.to_string())),
            lattice,
        });
    }

    /// The rows common to all lattice cases.
    pub(crate) fn lattice_rows(
        &mut self,
        units: &Units,
        lattice: &LatticeSection,
        nu_si: f64,
        dims: [usize; 3],
    ) {
        self.push("lattice spacing Δx", Some((units.dx, "m")), Some(1.0));
        self.push("time step Δt", Some((units.dt, "s")), Some(1.0));
        self.push("relaxation time τ", None, Some(lattice.tau));
        let collision = lattice.collision();
        self.push(
            "magic parameter Λ",
            None,
            Some(collision.magic(lattice.tau)),
        );
        self.push(
            "kinematic viscosity ν",
            Some((nu_si, "m²/s")),
            Some(lattice.nu_lattice()),
        );
        self.push("lattice nx", None, Some(dims[0] as f64));
        self.push("lattice ny", None, Some(dims[1] as f64));
        self.push("lattice nz", None, Some(dims[2] as f64));
        let cells = (dims[0] * dims[1] * dims[2]) as f64;
        self.push("cell count", None, Some(cells));
        self.push(
            "estimated memory",
            Some((estimated_memory_bytes(dims) as f64 / 1e6, "MB")),
            None,
        );
        self.push(
            "estimated time per step (2 threads)",
            Some((cells / (NOMINAL_MLUPS_PER_THREAD * 2.0 * 1e6), "s")),
            None,
        );
    }

    /// Prints the table.
    pub fn print(&self, out: &mut impl std::io::Write) -> std::io::Result<()> {
        writeln!(out, "{:<44} {:>26} {:>14}", "parameter", "SI", "lattice")?;
        for e in &self.entries {
            let si =
                e.si.as_ref()
                    .map(|(v, u)| format!("{} {u}", fmt_num(*v)))
                    .unwrap_or_default();
            let lat = e.lattice.map(fmt_num).unwrap_or_default();
            writeln!(out, "{:<44} {:>26} {:>14}", e.name, si, lat)?;
        }
        self.print_warnings(out)
    }

    /// The warnings alone, a `warning: …` line each (what `lbdem run` prints first).
    pub fn print_warnings(&self, out: &mut impl std::io::Write) -> std::io::Result<()> {
        for w in &self.warnings {
            writeln!(out, "warning: {w}")?;
        }
        Ok(())
    }

    /// The lattice value of the row named `name`.
    pub fn lattice(&self, name: &str) -> Option<f64> {
        self.entries
            .iter()
            .find(|e| e.name == name)
            .and_then(|e| e.lattice)
    }
}

/// MLUPS per thread assumed by the time estimate (docs/performance.md: ~70 measured).
pub const NOMINAL_MLUPS_PER_THREAD: f64 = 60.0;

/// Bytes per lattice cell of a run: the 19 populations (f64), the node kind, and one
/// scalar field of f64 (the particles' solid fraction that the coupled kinds map for
/// their output and guards). The output is written a plane at a time and a checkpoint
/// streams the populations, so neither adds a field of the lattice.
pub const BYTES_PER_CELL: usize = 19 * 8 + 1 + 8;
/// What a run needs beside its lattice: the program, the HDF5 library, the threads'
/// stacks and buffers.
pub const BASE_BYTES: usize = 16_000_000;

/// Bytes a run on a lattice of `dims` needs at its peak: [`BYTES_PER_CELL`] per cell
/// and [`BASE_BYTES`] (saturating at `usize::MAX`). docs/errors.md ("Memory") gives
/// the measured peaks it is checked against.
pub fn estimated_memory_bytes(dims: [usize; 3]) -> usize {
    lattice_bytes(dims, 0).unwrap_or(usize::MAX)
}

/// [`estimated_memory_bytes`] with `extra` more bytes per cell, `None` where it
/// overflows `usize`.
fn lattice_bytes(dims: [usize; 3], extra: usize) -> Option<usize> {
    dims.iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))?
        .checked_mul(BYTES_PER_CELL + extra)?
        .checked_add(BASE_BYTES)
}

/// The memory this machine can give a run (bytes): `MemAvailable` of /proc/meminfo, or
/// `LBDEM_MAX_MEMORY` (bytes) when set; unbounded where neither is known.
pub fn available_memory_bytes() -> u64 {
    if let Some(v) = std::env::var("LBDEM_MAX_MEMORY")
        .ok()
        .and_then(|s| s.trim().parse::<f64>().ok())
    {
        return v.max(0.0) as u64;
    }
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            m.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map_or(u64::MAX, |kb| kb.saturating_mul(1024))
}

/// Refuses, before anything is allocated, a lattice of `dims` cells whose estimated
/// memory exceeds what the machine has ([`available_memory_bytes`]), naming `key`
/// (the spacing) and the fix.
pub(crate) fn lattice_fits(
    ctx: &Context,
    key: &str,
    value: f64,
    dims: [usize; 3],
) -> Result<(), CaseError> {
    lattice_fits_with(ctx, key, value, dims, 0, STATE_BYTES_PER_CELL)
}

/// The single-phase solver's state per cell (its populations): what
/// `checkpoint.last_good` copies.
pub const STATE_BYTES_PER_CELL: usize = 19 * 8;

/// [`lattice_fits`] for a solver that needs `extra` bytes per cell more than the
/// single-phase one and whose state (what `checkpoint.last_good` copies) is
/// `state_bytes` per cell (the two-component lattice: both components' populations).
pub(crate) fn lattice_fits_with(
    ctx: &Context,
    key: &str,
    value: f64,
    dims: [usize; 3],
    extra: usize,
    state_bytes: usize,
) -> Result<(), CaseError> {
    // `checkpoint.last_good` keeps a copy of the state.
    let copy = if ctx.value("checkpoint.last_good").and_then(|v| v.as_bool()) == Some(true) {
        state_bytes
    } else {
        0
    };
    let bytes = lattice_bytes(dims, copy + extra);
    let (limit, source) = memory_limit(ctx)?;
    match bytes {
        Some(b) if (b as u64) <= limit => Ok(()),
        _ => Err(ctx.invalid(
            key,
            value.to_string(),
            format!(
                "the lattice of {} × {} × {} cells needs an estimated {} of memory, more than {source}; use a coarser {key} or a smaller domain",
                dims[0],
                dims[1],
                dims[2],
                bytes.map_or("more than 2^64 bytes".to_string(), |b| format!("{:.3} GB", b as f64 / 1e9)),
            ),
        )),
    }
}

/// The memory a run may take (bytes) and how to say it: `run.max_memory` when the case
/// gives it (checked to be a positive number of bytes), else what the machine has.
fn memory_limit(ctx: &Context) -> Result<(u64, String), CaseError> {
    let number = |v: toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    if let Some(v) = ctx.value("run.max_memory").and_then(number) {
        if !(v.is_finite() && v > 0.0) {
            return Err(ctx.invalid(
                "run.max_memory",
                v.to_string(),
                "must be a positive number of bytes, e.g. 8e9".into(),
            ));
        }
        return Ok((v as u64, format!("run.max_memory = {:.3} GB", v / 1e9)));
    }
    let available = available_memory_bytes();
    Ok((
        available,
        format!(
            "the {:.3} GB available (LBDEM_MAX_MEMORY overrides)",
            available as f64 / 1e9
        ),
    ))
}

/// Refuses, before anything is allocated, `count` particles whose estimated memory
/// (about 1 kB each with their neighbour lists and contact histories) exceeds what the
/// machine has (or `run.max_memory`), naming `key`.
pub(crate) fn particles_fit(ctx: &Context, key: &str, count: f64) -> Result<(), CaseError> {
    let (limit, source) = memory_limit(ctx)?;
    let bytes = count * 1024.0;
    if !(bytes <= limit as f64) {
        return Err(ctx.invalid(
            key,
            format!("{count:.0}"),
            format!(
                "{count:.3e} particles need an estimated {:.3} GB, more than {source}; use fewer or larger particles",
                bytes / 1e9,
            ),
        ));
    }
    Ok(())
}

fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.fract() == 0.0 && v.abs() < 1e9 {
        format!("{v:.0}")
    } else if (1e-3..1e5).contains(&v.abs()) {
        format!("{v:.6}")
    } else {
        format!("{v:.4e}")
    }
}
