//! Errors of the root package: case files and runs.

use std::path::PathBuf;

/// A case file that cannot be run, with where and why.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not valid TOML, or keys and types that do not fit the schema (the message names
    /// the line and the key).
    #[error("{file}: {key}{message}", key = key.as_ref().map(|k| format!("key '{k}': ")).unwrap_or_default())]
    Syntax {
        /// The file (or `<case>`, or `<case from dict>`).
        file: String,
        /// Dotted path of the key the error is at (`lattice.tau`, `walls[1].normal`),
        /// when it is at one.
        key: Option<String>,
        /// toml's message, with line, column and the offending text.
        message: String,
    },
    /// A value outside its allowed range, or parameters that would be unstable.
    #[error("{file}{line}: {key} = {value}: {reason}", line = line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The file (or `<case>`).
        file: String,
        /// Line of the key, when it is in the file.
        line: Option<usize>,
        /// Dotted key path, e.g. `lattice.tau`.
        key: String,
        /// The value given (or derived).
        value: String,
        /// What is allowed, and how to fix it.
        reason: String,
    },
}

/// A run that failed after it started.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The case was refused.
    #[error(transparent)]
    Case(#[from] CaseError),
    /// The output directory exists and `--force` was not given.
    #[error(
        "output directory {0} exists; pass --force to overwrite it, or choose another with --out"
    )]
    OutputExists(PathBuf),
    /// Writing results, or reading a results file, failed.
    #[error("{path}: {message}")]
    Output {
        /// The file.
        path: PathBuf,
        /// The cause.
        message: String,
    },
    /// The lattice-Boltzmann solver refused its parameters or state.
    #[error("solver stopped: {0}")]
    Lbm(#[from] lbm::LbmError),
    /// The DEM refused its parameters or state.
    #[error("solver stopped: {0}")]
    Dem(#[from] dem::DemError),
    /// The coupling refused its parameters, or a particle outran it.
    #[error("solver stopped: {0}")]
    Coupling(#[from] coupling::CouplingError),
    /// The state became non-finite or left the range the model is valid in.
    #[error("solver stopped at step {step}: {what} at {place}; {hint}")]
    Unstable {
        /// The step at which it was found.
        step: u64,
        /// What went wrong (e.g. `lattice Mach number 0.31 > lattice.max_mach = 0.1`).
        what: String,
        /// Where: a node `(x, y, z)` or a particle id.
        place: String,
        /// The likely cause and the keys to change.
        hint: String,
    },
    /// An exported state does not fit the case it is imported into.
    #[error("cannot import the state: {0}")]
    State(String),
    /// A run cannot be resumed from its output directory (no or a broken checkpoint, a
    /// changed case, another version).
    #[error("cannot resume: {0}")]
    Resume(String),
    /// The run was stopped (Ctrl-C or a stop flag) before it could start.
    #[error("stopped {0}")]
    Stopped(String),
    /// The worker threads could not be started.
    #[error("cannot start {threads} threads: {message}")]
    Threads {
        /// Threads asked for.
        threads: usize,
        /// The cause.
        message: String,
    },
}

impl RunError {
    /// The variant's name, for bindings that map variants to exception classes.
    pub fn variant(&self) -> &'static str {
        match self {
            RunError::Case(_) => "Case",
            RunError::OutputExists(_) => "OutputExists",
            RunError::Output { .. } => "Output",
            RunError::Lbm(_) | RunError::Dem(_) | RunError::Coupling(_) => "Solver",
            RunError::Unstable { .. } => "Unstable",
            RunError::State(_) => "State",
            RunError::Resume(_) => "Resume",
            RunError::Stopped(_) => "Stopped",
            RunError::Threads { .. } => "Threads",
        }
    }
}
