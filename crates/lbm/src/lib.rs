//! D3Q19 lattice-Boltzmann engine of lbdem: BGK and TRT collisions with Guo forcing,
//! in-place AA-pattern streaming over structure-of-arrays populations, halfway
//! bounce-back walls, velocity inlets and pressure outlets, and partially saturated
//! cells (Noble–Torczynski) collided in the same sweep. Knows nothing of particles.
//!
//! Everything inside is in lattice units (`Δx = Δt = 1`, `ρ₀ = 1`); conversion to SI
//! lives in the root package.

/// The floating-point type of every field.
pub type Real = f64;

pub mod boundary;
mod collision;
mod error;
mod field;
mod geometry;
mod lanes;
pub mod lattice;
mod psm;
pub mod shanchen;
mod solver;
mod streaming;
#[doc(hidden)]
pub mod testing;

pub use collision::{Collision, Rates};
pub use error::LbmError;
pub use geometry::{Face, Geometry, Node};
pub use psm::{PlaneCells, SolidCells};
pub use solver::{FluidSums, Params, Solver, SolverState, SolverStateView, equilibrium};
pub use streaming::Isa;
