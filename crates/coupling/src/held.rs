//! Particles held in a flow: mapped onto the lattice once, the fluid stepped with
//! their cells, the hydrodynamic force and torque reduced when asked for — the coupled
//! step of a fixed (or steadily spinning) obstacle, beside [`crate::CoupledSystem`]'s
//! moving one.

use std::sync::Arc;

use dem::Particles;
use dem::math::Vec3;
use lbm::{LbmError, Solver, SolverState};

use crate::coupler::Coupler;

/// A fluid around particles that do not move (their surface velocity is their rigid
/// motion `v + ω × r`, held as given).
pub struct HeldSystem {
    /// The lattice-Boltzmann fluid.
    pub lbm: Solver,
    /// The particles' cells, mapped once.
    pub coupler: Coupler,
    /// The held particles.
    pub particles: Particles,
    /// Hydrodynamic force on each particle at the last [`HeldSystem::update_forces`] (N).
    pub force: Vec<Vec3>,
    /// Hydrodynamic torque on each particle at the last update (N m).
    pub torque: Vec<Vec3>,
    pool: Option<Arc<rayon::ThreadPool>>,
}

/// The state of a [`HeldSystem`]: the fluid's and the last force and torque (the
/// particles and their cells are rebuilt from the case).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeldState {
    /// The fluid.
    pub lbm: SolverState,
    /// Hydrodynamic force per particle (N).
    pub force: Vec<Vec3>,
    /// Hydrodynamic torque per particle (N m).
    pub torque: Vec<Vec3>,
}

impl HeldSystem {
    /// Maps `particles` onto `coupler`'s lattice (in `pool` when given) and holds them
    /// there in the fluid of `lbm`.
    pub fn new(
        lbm: Solver,
        mut coupler: Coupler,
        particles: Particles,
        pool: Option<Arc<rayon::ThreadPool>>,
    ) -> Self {
        match &pool {
            Some(p) => p.install(|| coupler.map(&particles)),
            None => coupler.map(&particles),
        }
        let n = particles.len();
        Self {
            lbm,
            coupler,
            particles,
            force: vec![Vec3::zeros(); n],
            torque: vec![Vec3::zeros(); n],
            pool,
        }
    }

    /// One lattice step with the held particles' cells.
    pub fn step(&mut self) {
        self.lbm.step_with(self.coupler.cells_mut());
    }

    /// Reduces the hydrodynamic force and torque of the last step into
    /// [`HeldSystem::force`] and [`HeldSystem::torque`].
    pub fn update_forces(&mut self) {
        let n = self.particles.len();
        let (coupler, force, torque) = (&mut self.coupler, &mut self.force, &mut self.torque);
        match &self.pool {
            Some(p) => p.install(|| coupler.forces(n, force, torque)),
            None => coupler.forces(n, force, torque),
        }
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.lbm.time_step() as f64 * self.coupler.units().dt
    }

    /// The state a checkpoint holds.
    pub fn export_state(&self) -> HeldState {
        HeldState {
            lbm: self.lbm.export_state(),
            force: self.force.clone(),
            torque: self.torque.clone(),
        }
    }

    /// Restores an exported state into a system built from the same case.
    pub fn import_state(&mut self, state: &HeldState) -> Result<(), LbmError> {
        self.lbm.import_state(&state.lbm)?;
        self.force.clone_from(&state.force);
        self.torque.clone_from(&state.torque);
        Ok(())
    }
}
