//! Contact laws, one pure function per model.

mod bond;
mod hertz_mindlin;

pub use bond::{BondInput, bond_force};

pub use hertz_mindlin::{Coefficients, ContactForce, ContactInput, hertz_mindlin};
