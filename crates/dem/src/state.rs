//! A DEM system's state apart from its scratch: what a checkpoint holds.
//!
//! The state is everything that a freshly built system of the same case does not have
//! and that the next steps depend on: the particles (with the id counter and the forces
//! of the last step, which the first half kick uses), the walls with their servo state,
//! the bonds with their springs, the tangential springs of the contacts by particle ids,
//! the wall springs, the break and removal records, the time and step count, and the
//! positions of the last neighbour build (so that the Verlet list, its pair order — the
//! order forces are summed in — and the step of its next rebuild are the exported
//! system's). The neighbour list, gather tables, pair constants and per-item force
//! buffers are rebuilt on import.

use crate::bond::{Bond, BreakRecord};
use crate::error::DemError;
use crate::material::PairParams;
use crate::math::{Real, Vec3};
use crate::particles::Particles;
use crate::system::{DemParams, DemSystem, RemovalRecord};
use crate::wall::Wall;

/// The state of a [`DemSystem`] ([`DemSystem::export_state`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DemState {
    /// The particles, in their current order, with the next id to give.
    pub particles: Particles,
    /// The walls: position, velocity, servo, the force and stiffness of the last step.
    pub walls: Vec<Wall>,
    /// Every bond made, with its shear spring and the forces of the last step.
    pub bonds: Vec<Bond>,
    /// Parameters (the packing generator changes the damping and the step).
    pub params: DemParams,
    /// Simulated time (s).
    pub time: Real,
    /// Steps done.
    pub steps: u64,
    /// Bond failures, in order.
    pub breaks: Vec<BreakRecord>,
    /// Particles removed through holes, in order.
    pub removed: Vec<RemovalRecord>,
    /// The tangential spring of every listed pair that carries one, by particle ids
    /// (smaller first), in list order.
    pub springs: Vec<((u64, u64), Vec3)>,
    /// The wall springs, `walls` per particle in particle order.
    pub wall_springs: Vec<Vec3>,
    /// Bit w: the particle touched wall w in the last step.
    pub wall_touch: Vec<u8>,
    /// Particle positions at the last neighbour build.
    pub build_positions: Vec<Vec3>,
    /// Wall points at the last neighbour build.
    pub build_walls: Vec<Vec3>,
    /// Neighbour builds so far.
    pub builds: u64,
    /// Whether a rebuild is due at the next step (particles were removed or bonds made).
    pub rebuild_due: bool,
}

impl DemSystem {
    /// The state a checkpoint holds ([`DemState`]).
    pub fn export_state(&self) -> DemState {
        DemState {
            particles: self.particles.clone(),
            walls: self.walls.clone(),
            bonds: self.bonds.clone(),
            params: self.params.clone(),
            time: self.time,
            steps: self.steps,
            breaks: self.breaks.clone(),
            removed: self.removed.clone(),
            springs: self
                .pair_ids
                .iter()
                .zip(&self.springs)
                .filter(|(_, s)| **s != Vec3::zeros())
                .map(|(k, s)| (*k, *s))
                .collect(),
            wall_springs: self.wall_springs.clone(),
            wall_touch: self.wall_touch.clone(),
            build_positions: self.neighbors.reference().to_vec(),
            build_walls: self.wall_reference.clone(),
            builds: self.neighbors.builds,
            rebuild_due: self.dirty,
        }
    }

    /// Restores a state exported from a system of the same materials (e.g. built from
    /// the same case); the next steps continue bit for bit as that system's would.
    pub fn import_state(&mut self, state: &DemState) -> Result<(), DemError> {
        let n = state.particles.len();
        let nw = state.walls.len().max(1);
        let bad = |key: &'static str, value: usize, reason: String| DemError::InvalidParameter {
            key,
            value: value.to_string(),
            reason,
        };
        if state.wall_springs.len() != n * nw || state.wall_touch.len() != n {
            return Err(bad(
                "wall_springs",
                state.wall_springs.len(),
                format!(
                    "{n} particles and {nw} walls need {} wall springs and {n} touch masks",
                    n * nw
                ),
            ));
        }
        if state.build_positions.len() != n || state.build_walls.len() != state.walls.len() {
            return Err(bad(
                "build_positions",
                state.build_positions.len(),
                format!("one per particle ({n}) and one wall point per wall"),
            ));
        }
        if let Some(m) = state
            .particles
            .material
            .iter()
            .find(|&&m| m as usize >= self.materials.len())
        {
            return Err(bad(
                "material",
                *m as usize,
                "no such material in this system".into(),
            ));
        }
        self.particles = state.particles.clone();
        self.walls = state.walls.clone();
        self.bonds = state.bonds.clone();
        self.params = state.params.clone();
        self.time = state.time;
        self.steps = state.steps;
        self.breaks = state.breaks.clone();
        self.removed = state.removed.clone();
        self.wall_table = self
            .walls
            .iter()
            .flat_map(|w| {
                self.materials
                    .iter()
                    .map(|m| PairParams::new(m, &w.material))
            })
            .collect();
        // The rebuild carries these over by ids onto the rebuilt list.
        (self.pair_ids, self.springs) = state.springs.iter().copied().unzip();
        self.wall_springs = state.wall_springs.clone();
        self.wall_touch = state.wall_touch.clone();
        self.wall_out = vec![(Vec3::zeros(), 0.0); n * nw];
        self.rebuild_at(Some((&state.build_positions, &state.build_walls)));
        self.neighbors.builds = state.builds;
        self.dirty = state.rebuild_due;
        Ok(())
    }
}
