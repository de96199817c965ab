//! Collision operators: BGK (Eq. 6) and TRT, with Guo's forcing, as one two-rate kernel.
//!
//! BGK is the TRT operator with equal rates `ω⁺ = ω⁻ = 1/τ`; the kernel in
//! [`kernel`] relaxes the symmetric and antisymmetric parts of each opposite pair
//! separately, so one code path serves both (and costs the same as a plain BGK).

mod kernel;

pub(crate) use kernel::{Pops, collide, collide_psm};

use crate::Real;

/// The collision model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Collision {
    /// Single relaxation time (Bhatnagar–Gross–Krook), `ω = 1/τ` (Eq. 6).
    Bgk,
    /// Two relaxation times (Ginzburg 2005): `ω⁺ = 1/τ` sets the viscosity, `ω⁻` follows
    /// from the magic parameter `Λ = (1/ω⁺ − ½)(1/ω⁻ − ½)`. With `Λ = 3/16` halfway
    /// bounce-back walls sit exactly halfway for Poiseuille flow, whatever τ.
    Trt {
        /// Magic parameter Λ (dimensionless); 3/16 by default.
        magic: Real,
    },
}

impl Collision {
    /// TRT with the default magic parameter Λ = 3/16.
    pub const TRT: Collision = Collision::Trt { magic: 3.0 / 16.0 };

    /// The magic parameter Λ this model has at relaxation time `tau`
    /// (BGK: `Λ = (τ − ½)²`).
    pub fn magic(&self, tau: Real) -> Real {
        match *self {
            Collision::Bgk => (tau - 0.5) * (tau - 0.5),
            Collision::Trt { magic } => magic,
        }
    }
}

/// Relaxation rates and forcing prefactors of one collision model at one τ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rates {
    /// Symmetric rate `ω⁺ = 1/τ`.
    pub omega_plus: Real,
    /// Antisymmetric rate `ω⁻`.
    pub omega_minus: Real,
    /// Guo forcing prefactor of the symmetric part, `1 − ω⁺/2`.
    pub force_plus: Real,
    /// Guo forcing prefactor of the antisymmetric part, `1 − ω⁻/2`.
    pub force_minus: Real,
}

impl Rates {
    /// Rates for relaxation time `tau` (> ½) and the given model.
    pub fn new(tau: Real, collision: Collision) -> Self {
        let omega_plus = 1.0 / tau;
        let omega_minus = match collision {
            Collision::Bgk => omega_plus,
            Collision::Trt { magic } => 1.0 / (0.5 + magic / (tau - 0.5)),
        };
        Self {
            omega_plus,
            omega_minus,
            force_plus: 1.0 - 0.5 * omega_plus,
            force_minus: 1.0 - 0.5 * omega_minus,
        }
    }
}
