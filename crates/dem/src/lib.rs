//! Bonded discrete-element method of lbdem (docs/model.md §1): spheres with Hertz–Mindlin
//! contacts, friction and rotation, PFC-style contact bonds that break for good, plane
//! walls (servo-controlled to a target stress), an outlet with a hole, and velocity
//! Verlet integration with the Rayleigh step enforced. Knows nothing of fluid: an
//! external force and torque per particle is an input, which the coupling fills.

pub mod math;

mod bond;
pub mod contact;
mod error;
mod forces;
mod fragments;
mod id_map;
mod integrate;
mod material;
mod modes;
mod neighbor;
mod order;
mod outlet;
mod packing;
mod particles;
mod rebuild;
mod state;
mod system;
mod wall;

pub use bond::{
    BOND_STEP_SAFETY, Bond, BondModel, BondParams, BreakMode, BreakRecord, bond_modes,
    bond_springs, critical_step,
};
pub use error::DemError;
pub use forces::{ContactRecord, Touching};
pub use fragments::Fragments;
pub use material::{Material, PairParams, rayleigh_time_step, restitution_damping};
pub use modes::RITZ_MARGIN;
pub use neighbor::NeighborList;
pub use packing::{
    Compaction, Confinement, Packing, PackingSpec, RadiusDistribution, box_porosity, box_volume,
    compact, generate as generate_packing, generate_observed as generate_packing_observed,
    pack_observed, random_sample, unbalanced_force_ratio, update_areas,
};
pub use particles::Particles;
pub use state::DemState;
pub use system::{DemParams, DemSystem, RemovalRecord, validate};
pub use wall::{Outlet, Servo, Wall};
