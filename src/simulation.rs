//! A case as a steppable object: the state a run starts from, advanced step by step
//! by the caller, and read back in SI units. `lbdem run` and [`Simulation`] build the
//! same [`crate::kinds::Model`] through the kind and step its engine with the same call,
//! so `n` steps of a simulation reach the state a run of `n` steps writes (the tests
//! check it), and its [`State`] can be exported and imported bit for bit.
//!
//! One step is the case's own unit of time: a lattice step for the lattice kinds (one
//! coupled step — mapping, collision and streaming, forces, DEM sub-steps — for
//! `settling_sphere`), a DEM step for `dem` and `packing`. A `packing` simulation starts
//! from the finished (compacted and bonded) packing that `lbdem run` writes and steps it
//! between its fixed walls.

use std::sync::atomic::{AtomicBool, Ordering};

use dem::math::Vec3;
use dem::{Bond, ContactRecord, DemSystem, Particles};
use lbm::Solver;

use crate::case::Case;
use crate::driver::{Progress, check, fluid_si, thread_pool};
use crate::engine::State;
use crate::error::RunError;
use crate::kinds::{Build, Model};
use crate::output::to_c_order;
use crate::units::Units;

/// The fluid state in SI units, each field in the C order of an `(nx, ny, nz[, 3])`
/// array — the layout of `/fluid` in `results.h5`.
#[derive(Clone, Debug)]
pub struct FluidState {
    /// `[nx, ny, nz]` cells.
    pub dims: [usize; 3],
    /// Velocity (m/s), 3 per cell.
    pub velocity: Vec<f64>,
    /// Density (kg/m³).
    pub density: Vec<f64>,
    /// 1 on wall and structure nodes (`/fluid/solid`).
    pub solid: Vec<u8>,
    /// Solid fraction γ of each cell from the particles (`/fluid/solid_fraction`); zeros
    /// without particles.
    pub solid_fraction: Vec<f64>,
}

/// A validated case, built and ready to step.
pub struct Simulation {
    kind: &'static str,
    model: Box<dyn Model>,
}

impl Simulation {
    /// Builds the state `lbdem run` would start `case` from, on `threads` workers (all
    /// cores when `None`). A `packing` case is generated here (compaction and bonding).
    pub fn new(case: &Case, threads: Option<usize>) -> Result<Self, RunError> {
        Self::new_until(case, threads, &AtomicBool::new(false))
    }

    /// [`Simulation::new`] that gives up when `stop` is set (checked during a packing's
    /// compaction, the only long construction), with an error saying so.
    pub fn new_until(
        case: &Case,
        threads: Option<usize>,
        stop: &AtomicBool,
    ) -> Result<Self, RunError> {
        let pool = thread_pool(threads)?;
        let model = case.kind.build(&Build {
            pool: pool.as_ref(),
            stop,
            progress: &Progress::hidden(),
            restoring: false,
            jobs: 1,
        })?;
        if stop.load(Ordering::Relaxed) {
            return Err(RunError::Stopped(format!(
                "while building the {} case",
                case.kind()
            )));
        }
        Ok(Self {
            kind: case.kind(),
            model,
        })
    }

    /// The case kind.
    pub fn kind(&self) -> &'static str {
        self.kind
    }

    /// Advances `n` steps, then checks the state: a non-finite fluid or particle state,
    /// or a lattice Mach number above `lattice.max_mach`, is an error naming the step.
    pub fn step(&mut self, n: u64) -> Result<(), RunError> {
        self.step_until(n, &std::sync::atomic::AtomicBool::new(false))
            .map(|_| ())
    }

    /// [`Simulation::step`], stopping early once `stop` is set (looked at before every
    /// step): returns the steps done, the state checked after the last of them. A stop
    /// leaves the state at the last whole step, as a checkpoint would.
    pub fn step_until(
        &mut self,
        n: u64,
        stop: &std::sync::atomic::AtomicBool,
    ) -> Result<u64, RunError> {
        let mut done = 0;
        while done < n && !stop.load(std::sync::atomic::Ordering::Relaxed) {
            crate::kinds::advance(self.model.as_mut())?;
            done += 1;
        }
        self.model.engine_mut().refresh();
        let sums = self.model.engine().solver().map(Solver::fluid_sums);
        check(self.model.as_ref(), sums.as_ref()).map(|_| done)
    }

    /// The state a checkpoint holds.
    pub fn export_state(&self) -> State {
        self.model.engine().export_state()
    }

    /// The engine stepped.
    #[cfg(test)]
    pub(crate) fn engine(&self) -> &dyn crate::engine::Engine {
        self.model.engine()
    }

    /// Restores a state exported from a simulation of the same case: the next steps
    /// continue bit for bit as that simulation's would.
    pub fn import_state(&mut self, state: &State) -> Result<(), RunError> {
        self.model.engine_mut().import_state(state)
    }

    /// Steps done.
    pub fn steps(&self) -> u64 {
        self.model.engine().steps()
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.model.time()
    }

    /// The lattice units (`None` for the DEM-only kinds).
    pub fn units(&self) -> Option<&Units> {
        self.model.units()
    }

    /// The lattice solver, for the kinds with a fluid.
    pub fn solver(&self) -> Option<&Solver> {
        self.model.engine().solver()
    }

    /// The DEM system, for the kinds whose particles move.
    pub fn dem(&self) -> Option<&DemSystem> {
        self.model.engine().dem()
    }

    /// The coupled system of the kinds of particles in fluid (`settling_sphere`,
    /// `sand_production`), to time or inspect its parts; stepping it directly bypasses
    /// the guards.
    pub fn coupled_mut(&mut self) -> Option<&mut coupling::CoupledSystem> {
        self.model.engine_mut().coupled_mut()
    }

    /// Ids of the grains the last step's coupling let go of over the hole, too fast for
    /// the lattice (`sand_production`'s `outlet.fast_grains`); empty for other kinds.
    pub fn released(&self) -> &[u64] {
        self.model.engine().released()
    }

    /// The particles (the held sphere of `fixed_sphere_drag`), for kinds that have them.
    pub fn particles(&self) -> Option<&Particles> {
        self.model.engine().particles()
    }

    /// Force-carrying contacts and intact bonds, by particle id (empty without DEM).
    pub fn contacts(&self) -> Vec<ContactRecord> {
        self.dem().map(DemSystem::contacts).unwrap_or_default()
    }

    /// Every bond made, intact or broken (empty without DEM).
    pub fn bonds(&self) -> &[Bond] {
        self.dem().map_or(&[], |d| &d.bonds)
    }

    /// The hydrodynamic force (N) and torque (N m) on each particle from the last
    /// lattice step, for the kinds with particles in fluid.
    pub fn hydrodynamic(&self) -> Option<(&[Vec3], &[Vec3])> {
        self.model.engine().hydrodynamic()
    }

    /// The fluid in SI units, for the kinds with a fluid.
    pub fn fluid(&self) -> Option<FluidState> {
        let solver = self.solver()?;
        let units = self.units()?;
        let g = solver.geometry();
        let dims = g.dims();
        let (velocity, density) = fluid_si(solver, units);
        let velocity: Vec<f64> = velocity.into_iter().flatten().collect();
        let fraction = self
            .model
            .engine()
            .solid_fraction_field()
            .unwrap_or_else(|| vec![0.0; g.len()]);
        Some(FluidState {
            dims,
            velocity: to_c_order(&velocity, dims, 3),
            density: to_c_order(&density, dims, 1),
            solid: to_c_order(&g.solid_mask(), dims, 1),
            solid_fraction: to_c_order(&fraction, dims, 1),
        })
    }
}
