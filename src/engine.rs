//! The engines a case kind is built of — a fluid ([`lbm::Solver`]), particles
//! ([`dem::DemSystem`]), particles in fluid ([`coupling::CoupledSystem`]), a fluid
//! around held particles ([`coupling::HeldSystem`]) — behind one stepping interface,
//! with their state ([`State`]) apart from their scratch.

use coupling::{CoupledState, CoupledSystem, HeldState, HeldSystem};
use dem::math::Vec3;
use dem::{DemState, DemSystem, Particles};
use lbm::shanchen::{TwoComponent, TwoComponentState, TwoComponentStateView};
use lbm::{Solver, SolverState};

use crate::error::RunError;

/// What a checkpoint of a case holds: its engine's state.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum State {
    /// A fluid's populations, parity and step.
    Fluid(SolverState),
    /// Particles, walls, bonds and their history.
    Particles(Box<DemState>),
    /// Both, coupled, with the last hydrodynamic forces.
    Coupled(Box<CoupledState>),
    /// A fluid around held particles, with their last force and torque.
    Held(HeldState),
    /// Two fluid components (Shan–Chen).
    TwoComponent(TwoComponentState),
    /// Several two-component lattices stepped side by side (a relative-permeability
    /// run's saturations with `--jobs`), with the steps done together.
    Lanes(Vec<TwoComponentState>, u64),
}

/// A [`State`] borrowed from its engine ([`Engine::state_view`]): it serialises exactly
/// as the exported state does, without copying the fluid's populations (the particles'
/// state, small beside them, is exported). A checkpoint is written from it.
#[derive(serde::Serialize)]
#[serde(rename = "State")]
#[allow(clippy::large_enum_variant)] // a transient value, made once per checkpoint
pub enum StateView<'a> {
    /// [`State::Fluid`].
    Fluid(lbm::SolverStateView<'a>),
    /// [`State::Particles`].
    Particles(Box<DemState>),
    /// [`State::Coupled`], the fields of [`CoupledState`] in order.
    Coupled(CoupledView<'a>),
    /// [`State::Held`], the fields of [`HeldState`] in order.
    Held(HeldView<'a>),
    /// [`State::TwoComponent`].
    TwoComponent(TwoComponentStateView<'a>),
    /// [`State::Lanes`].
    Lanes(Vec<TwoComponentStateView<'a>>, u64),
}

/// [`CoupledState`] borrowed.
#[derive(serde::Serialize)]
#[serde(rename = "CoupledState")]
pub struct CoupledView<'a> {
    lbm: lbm::SolverStateView<'a>,
    dem: DemState,
    hydro_force: &'a [Vec3],
    hydro_torque: &'a [Vec3],
}

/// [`HeldState`] borrowed.
#[derive(serde::Serialize)]
#[serde(rename = "HeldState")]
pub struct HeldView<'a> {
    lbm: lbm::SolverStateView<'a>,
    force: &'a [Vec3],
    torque: &'a [Vec3],
}

impl State {
    fn name(&self) -> &'static str {
        match self {
            State::Fluid(_) => "a fluid",
            State::Particles(_) => "particles",
            State::Coupled(_) => "particles in fluid",
            State::Held(_) => "held particles in fluid",
            State::TwoComponent(_) => "two fluid components",
            State::Lanes(..) => "lanes of two fluid components",
        }
    }
}

/// A system that steps.
pub trait Engine: Send + Sync {
    /// Advances one step.
    fn advance(&mut self) -> Result<(), RunError>;
    /// Brings what is derived from the state on demand up to date (the held particles'
    /// force and torque), after a batch of steps.
    fn refresh(&mut self) {}
    /// Steps done.
    fn steps(&self) -> u64;
    /// Simulated time (s), where the engine keeps it.
    fn time(&self) -> Option<f64> {
        None
    }
    /// The fluid.
    fn solver(&self) -> Option<&Solver> {
        None
    }
    /// Lattice nodes updated per step (for the MLUPS figure); the fluid's, if any.
    fn lattice_nodes(&self) -> Option<usize> {
        self.solver().map(|s| s.geometry().len())
    }
    /// The moving particles.
    fn dem(&self) -> Option<&DemSystem> {
        None
    }
    /// The particles (moving or held).
    fn particles(&self) -> Option<&Particles> {
        self.dem().map(|d| &d.particles)
    }
    /// The hydrodynamic force (N) and torque (N m) on each particle.
    fn hydrodynamic(&self) -> Option<(&[Vec3], &[Vec3])> {
        None
    }
    /// The particles' solid fraction of every node (x fastest).
    fn solid_fraction_field(&self) -> Option<Vec<f64>> {
        None
    }
    /// The coupled system, for the kinds of particles in fluid (benches and tools that
    /// time its parts).
    fn coupled_mut(&mut self) -> Option<&mut CoupledSystem> {
        None
    }
    /// Ids of the particles the last coupled step left off the lattice in an exit
    /// (`coupling::CoupledSystem::released`); none for the other engines.
    fn released(&self) -> &[u64] {
        &[]
    }
    /// The state a checkpoint holds.
    fn export_state(&self) -> State;
    /// [`Engine::export_state`] borrowed, for writing it without a copy of the fluid.
    fn state_view(&self) -> StateView<'_>;
    /// Restores an exported state into an engine built from the same case.
    fn import_state(&mut self, state: &State) -> Result<(), RunError>;
}

pub(crate) fn mismatch(want: &str, got: &State) -> RunError {
    RunError::State(format!(
        "the state is of {}, this case's engine holds {want}",
        got.name()
    ))
}

impl Engine for Solver {
    fn advance(&mut self) -> Result<(), RunError> {
        self.step();
        Ok(())
    }
    fn steps(&self) -> u64 {
        self.time_step()
    }
    fn solver(&self) -> Option<&Solver> {
        Some(self)
    }
    fn export_state(&self) -> State {
        State::Fluid(Solver::export_state(self))
    }
    fn state_view(&self) -> StateView<'_> {
        StateView::Fluid(Solver::state_view(self))
    }
    fn import_state(&mut self, state: &State) -> Result<(), RunError> {
        match state {
            State::Fluid(s) => Ok(Solver::import_state(self, s)?),
            other => Err(mismatch("a fluid", other)),
        }
    }
}

impl Engine for TwoComponent {
    fn advance(&mut self) -> Result<(), RunError> {
        self.step();
        Ok(())
    }
    fn steps(&self) -> u64 {
        TwoComponent::steps(self)
    }
    fn lattice_nodes(&self) -> Option<usize> {
        let [nx, ny, nz] = self.dims();
        Some(nx * ny * nz)
    }
    fn export_state(&self) -> State {
        State::TwoComponent(TwoComponent::export_state(self))
    }
    fn state_view(&self) -> StateView<'_> {
        StateView::TwoComponent(TwoComponent::state_view(self))
    }
    fn import_state(&mut self, state: &State) -> Result<(), RunError> {
        match state {
            State::TwoComponent(s) => TwoComponent::import_state(self, s).map_err(RunError::State),
            other => Err(mismatch("two fluid components", other)),
        }
    }
}

impl Engine for DemSystem {
    fn advance(&mut self) -> Result<(), RunError> {
        self.step();
        Ok(())
    }
    fn steps(&self) -> u64 {
        self.steps
    }
    fn time(&self) -> Option<f64> {
        Some(self.time)
    }
    fn dem(&self) -> Option<&DemSystem> {
        Some(self)
    }
    fn export_state(&self) -> State {
        State::Particles(Box::new(DemSystem::export_state(self)))
    }
    fn state_view(&self) -> StateView<'_> {
        StateView::Particles(Box::new(DemSystem::export_state(self)))
    }
    fn import_state(&mut self, state: &State) -> Result<(), RunError> {
        match state {
            State::Particles(s) => Ok(DemSystem::import_state(self, s)?),
            other => Err(mismatch("particles", other)),
        }
    }
}

impl Engine for CoupledSystem {
    fn advance(&mut self) -> Result<(), RunError> {
        Ok(self.step()?)
    }
    fn steps(&self) -> u64 {
        self.lbm.time_step()
    }
    fn time(&self) -> Option<f64> {
        Some(CoupledSystem::time(self))
    }
    fn solver(&self) -> Option<&Solver> {
        Some(&self.lbm)
    }
    fn dem(&self) -> Option<&DemSystem> {
        Some(&self.dem)
    }
    fn hydrodynamic(&self) -> Option<(&[Vec3], &[Vec3])> {
        Some((&self.hydro_force, &self.hydro_torque))
    }
    fn solid_fraction_field(&self) -> Option<Vec<f64>> {
        Some(self.coupler.solid_fraction_field())
    }
    fn coupled_mut(&mut self) -> Option<&mut CoupledSystem> {
        Some(self)
    }
    fn released(&self) -> &[u64] {
        CoupledSystem::released(self)
    }
    fn export_state(&self) -> State {
        State::Coupled(Box::new(CoupledSystem::export_state(self)))
    }
    fn state_view(&self) -> StateView<'_> {
        StateView::Coupled(CoupledView {
            lbm: self.lbm.state_view(),
            dem: self.dem.export_state(),
            hydro_force: &self.hydro_force,
            hydro_torque: &self.hydro_torque,
        })
    }
    fn import_state(&mut self, state: &State) -> Result<(), RunError> {
        match state {
            State::Coupled(s) => Ok(CoupledSystem::import_state(self, s)?),
            other => Err(mismatch("particles in fluid", other)),
        }
    }
}

impl Engine for HeldSystem {
    fn advance(&mut self) -> Result<(), RunError> {
        self.step();
        Ok(())
    }
    fn refresh(&mut self) {
        self.update_forces();
    }
    fn steps(&self) -> u64 {
        self.lbm.time_step()
    }
    fn time(&self) -> Option<f64> {
        Some(HeldSystem::time(self))
    }
    fn solver(&self) -> Option<&Solver> {
        Some(&self.lbm)
    }
    fn particles(&self) -> Option<&Particles> {
        Some(&self.particles)
    }
    fn hydrodynamic(&self) -> Option<(&[Vec3], &[Vec3])> {
        Some((&self.force, &self.torque))
    }
    fn solid_fraction_field(&self) -> Option<Vec<f64>> {
        Some(self.coupler.solid_fraction_field())
    }
    fn export_state(&self) -> State {
        State::Held(HeldSystem::export_state(self))
    }
    fn state_view(&self) -> StateView<'_> {
        StateView::Held(HeldView {
            lbm: self.lbm.state_view(),
            force: &self.force,
            torque: &self.torque,
        })
    }
    fn import_state(&mut self, state: &State) -> Result<(), RunError> {
        match state {
            State::Held(s) => Ok(HeldSystem::import_state(self, s)?),
            other => Err(mismatch("held particles in fluid", other)),
        }
    }
}
