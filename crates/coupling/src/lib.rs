//! LBM–DEM coupling of lbdem by partially saturated cells (Noble & Torczynski 1998;
//! docs/model.md §4): the solid fraction of every cell from the spheres that overlap it,
//! the PSM weight `B`, the hydrodynamic force and torque per particle, DEM sub-cycling,
//! and the one physical ↔ lattice unit converter every case uses.
//!
//! The modified collision itself runs inside the lattice-Boltzmann sweep
//! ([`lbm::Solver::step_with`] on an [`lbm::SolidCells`]); this crate fills the cells and
//! reads the exchange back.

mod coupler;
mod fraction;
mod held;
mod hydro_force;
mod mapping;
mod system;
pub mod units;
mod weighting;

pub use coupler::{Coupler, CouplerParams};
pub use fraction::{SampledRow, Sampler, cell_fraction};
pub use held::{HeldState, HeldSystem};
pub use system::{CoupledState, CoupledSystem, CouplingError, Exit};
pub use units::Units;
pub use weighting::{SurfacePoint, Weighting};
