//! lbdem: coupled lattice-Boltzmann / discrete-element simulation of sand production.
//!
//! The root package holds what the engines do not: case files (TOML in SI units) and
//! their validation, unit conversion, the case kinds and the run driver, HDF5 output
//! and the `lbdem` command line. The engines live in their own crates and are
//! re-exported here. docs/architecture.md is the map.

pub mod analysis;
pub mod case;
pub mod checkpoint;
pub mod driver;
pub mod engine;
pub mod error;
pub mod kinds;
pub mod output;
pub mod reference;
pub mod simulation;
pub mod snapshots;
pub mod structure;
pub mod units;

pub use case::Case;
pub use coupling;
pub use dem;
pub use driver::{RunOptions, RunOutcome, RunProgress, resume, run};
pub use engine::State;
pub use error::{CaseError, RunError};
pub use lbm;
pub use network;
pub use simulation::{FluidState, Simulation};
