//! The coupled LBM–DEM step, written once (docs/architecture.md, "One coupled step").

use dem::DemState;
use dem::DemSystem;
use dem::math::Vec3;
use lbm::{Solver, SolverState};

use crate::coupler::Coupler;

/// Why a coupled step cannot go on.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CouplingError {
    /// A setting is meaningless or unstable.
    #[error("{key} = {value}: {reason}")]
    InvalidParameter {
        /// The parameter.
        key: &'static str,
        /// Its value.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// A particle moved too far in one lattice step for the coupling to follow it.
    #[error(
        "particle {id} moved {moved:.3} Δx in lattice step {step} (limit {limit} Δx): \
         lower the time step (smaller τ or finer lattice) or the driving force"
    )]
    TooFast {
        /// The particle's id.
        id: u64,
        /// Its displacement (lattice spacings).
        moved: f64,
        /// The limit (lattice spacings).
        limit: f64,
        /// The lattice step.
        step: u64,
    },
}

/// The state of a [`CoupledSystem`] ([`CoupledSystem::export_state`]): the fluid's, the
/// particles', and the hydrodynamic force and torque of the last step (the coupler's
/// cells are a function of the particles, made from them at every step — where they
/// did not move, by keeping what was made — so they are not state).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CoupledState {
    /// The fluid.
    pub lbm: SolverState,
    /// The particles, walls, bonds and their history.
    pub dem: DemState,
    /// Hydrodynamic force per particle in the last step (N).
    pub hydro_force: Vec<Vec3>,
    /// Hydrodynamic torque per particle in the last step (N m).
    pub hydro_torque: Vec<Vec3>,
}

/// A fluid, particles, and the coupling between them.
pub struct CoupledSystem {
    /// The lattice-Boltzmann fluid.
    pub lbm: Solver,
    /// The particles.
    pub dem: DemSystem,
    /// Particles → cells → forces.
    pub coupler: Coupler,
    /// DEM steps per lattice step (the hydrodynamic force is held over them).
    pub substeps: u32,
    /// Largest displacement of a particle in one lattice step (Δx); 0.5 by default.
    pub max_displacement: f64,
    /// Weight `w` of the force applied in the step before ([`CoupledSystem::step`]);
    /// 0 by default.
    pub force_relaxation: f64,
    /// Hydrodynamic force applied to each particle in the last step (N), in the
    /// particles' order at its end.
    pub hydro_force: Vec<Vec3>,
    /// Hydrodynamic torque applied to each particle in the last step (N m).
    pub hydro_torque: Vec<Vec3>,
    /// The force and torque of the step before, while a step blends them in.
    before: (Vec<Vec3>, Vec<Vec3>),
    /// Ids and positions at the start of the last step, for the displacement check.
    start_ids: Vec<u64>,
    start: Vec<Vec3>,
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
}

impl CoupledSystem {
    /// Couples `lbm` and `dem` with `substeps` DEM steps per lattice step. The DEM step
    /// must be the lattice step divided by `substeps` (to a relative 1e-9).
    pub fn new(
        lbm: Solver,
        dem: DemSystem,
        coupler: Coupler,
        substeps: u32,
    ) -> Result<Self, CouplingError> {
        if substeps == 0 {
            return Err(CouplingError::InvalidParameter {
                key: "substeps",
                value: "0".into(),
                reason: "must be at least 1".into(),
            });
        }
        let want = coupler.units().dt / substeps as f64;
        if ((dem.params.dt - want) / want).abs() > 1e-9 {
            return Err(CouplingError::InvalidParameter {
                key: "dem.dt",
                value: dem.params.dt.to_string(),
                reason: format!(
                    "must be the lattice step {} s divided by {substeps} sub-steps ({want} s)",
                    coupler.units().dt
                ),
            });
        }
        Ok(Self {
            lbm,
            dem,
            coupler,
            substeps,
            max_displacement: 0.5,
            force_relaxation: 0.0,
            hydro_force: Vec::new(),
            hydro_torque: Vec::new(),
            before: (Vec::new(), Vec::new()),
            start_ids: Vec::new(),
            start: Vec::new(),
            pool: None,
        })
    }

    /// Runs the coupling's own parallel work (mapping, force reduction) inside `pool`;
    /// give the lattice and the DEM the same pool for a run on a fixed thread count.
    pub fn with_pool(mut self, pool: std::sync::Arc<rayon::ThreadPool>) -> Self {
        self.pool = Some(pool);
        self
    }

    /// Sub-steps so that the DEM step is at most `safety ×` its Rayleigh step: the
    /// smallest `n` with `Δt_LB / n ≤ safety Δt_R`.
    pub fn substeps_for(lattice_dt: f64, rayleigh_dt: f64, safety: f64) -> u32 {
        (lattice_dt / (safety * rayleigh_dt)).ceil().max(1.0) as u32
    }

    /// The state a checkpoint holds ([`CoupledState`]).
    pub fn export_state(&self) -> CoupledState {
        CoupledState {
            lbm: self.lbm.export_state(),
            dem: self.dem.export_state(),
            hydro_force: self.hydro_force.clone(),
            hydro_torque: self.hydro_torque.clone(),
        }
    }

    /// Restores an exported state into a system built from the same case; the next
    /// steps continue bit for bit.
    pub fn import_state(&mut self, state: &CoupledState) -> Result<(), CouplingError> {
        let invalid = |key: &'static str, e: String| CouplingError::InvalidParameter {
            key,
            value: "(imported state)".into(),
            reason: e,
        };
        self.lbm
            .import_state(&state.lbm)
            .map_err(|e| invalid("lbm", e.to_string()))?;
        self.dem
            .import_state(&state.dem)
            .map_err(|e| invalid("dem", e.to_string()))?;
        self.hydro_force.clone_from(&state.hydro_force);
        self.hydro_torque.clone_from(&state.hydro_torque);
        Ok(())
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.lbm.time_step() as f64 * self.coupler.units().dt
    }

    /// One coupled step: cover the lattice with the particles, stream and collide with
    /// the PSM term, reduce the hydrodynamic force and torque, then advance the DEM by
    /// `substeps` steps with them held fixed.
    ///
    /// With [`CoupledSystem::force_relaxation`] `w > 0`, what is applied is
    /// `(1 − w) F + w F_before`, `F` the exchange's and `F_before` what was applied in
    /// the step before (likewise the torque). The explicit coupling pushes a particle
    /// back for a whole lattice step with the momentum its covered fluid took up; where
    /// that fluid is a large share of the particle's mass (most of a grain's cells wholly
    /// covered, at 10 cells per diameter), each step's reply overshot the last and a
    /// packed sample shook itself apart (docs/model.md §4). Relaxed, a change of the
    /// particle's velocity is answered by `w − (1 − w) k` of itself per step instead of
    /// `−k`, `k` the covered fluid's share of the mass: stable up to `k = 3` at
    /// `w = ½` instead of `k = 1`, at the price of a lag of `w / (1 − w)` lattice steps.
    pub fn step(&mut self) -> Result<(), CouplingError> {
        match self.pool.clone() {
            Some(pool) => pool.install(|| self.step_inner()),
            None => self.step_inner(),
        }
    }

    fn step_inner(&mut self) -> Result<(), CouplingError> {
        let n = self.dem.particles.len();
        let w = self.force_relaxation;
        let blend = w > 0.0 && self.hydro_force.len() == n;
        if blend {
            std::mem::swap(&mut self.hydro_force, &mut self.before.0);
            std::mem::swap(&mut self.hydro_torque, &mut self.before.1);
        }
        self.coupler.step(
            &mut self.lbm,
            &self.dem.particles,
            n,
            &mut self.hydro_force,
            &mut self.hydro_torque,
        );
        if blend {
            let mix = |now: &mut [Vec3], before: &[Vec3]| {
                for (v, b) in now.iter_mut().zip(before) {
                    *v = *v * (1.0 - w) + b * w;
                }
            };
            mix(&mut self.hydro_force, &self.before.0);
            mix(&mut self.hydro_torque, &self.before.1);
        }
        let p = &mut self.dem.particles;
        p.external_force.copy_from_slice(&self.hydro_force);
        p.external_torque.copy_from_slice(&self.hydro_torque);
        self.start.clear();
        self.start.extend_from_slice(&p.position);
        self.start_ids.clear();
        self.start_ids.extend_from_slice(&p.id);
        self.dem.run(self.substeps as u64);
        if self.dem.particles.len() != n {
            // Particles left through a hole, others took their places: the applied
            // force follows its particles, for the next step's blend and the output.
            let at: std::collections::HashMap<u64, usize> =
                self.start_ids.iter().copied().zip(0..).collect();
            let p = &self.dem.particles;
            let follow = |v: &[Vec3]| p.id.iter().map(|id| v[at[id]]).collect::<Vec<_>>();
            self.hydro_force = follow(&self.hydro_force);
            self.hydro_torque = follow(&self.hydro_torque);
        }
        // Displacement check by id (particles may have left through a hole).
        let dx = self.coupler.units().dx;
        let limit = self.max_displacement;
        for (k, id) in self.start_ids.iter().enumerate() {
            if let Some(i) = self.dem.particles.index_of(*id) {
                let moved = (self.dem.particles.position[i] - self.start[k]).norm() / dx;
                if moved > limit {
                    return Err(CouplingError::TooFast {
                        id: *id,
                        moved,
                        limit,
                        step: self.lbm.time_step(),
                    });
                }
            }
        }
        Ok(())
    }
}
