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

/// An exit of the particles — the hole of a wall seen from inside — where a particle
/// too fast for the coupling is let go of by it instead of stopping the step
/// ([`CoupledSystem::exit`]): one leaving through a hole may be ejected faster than a
/// lattice at τ near ½ follows, and is gone a step or two later.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exit {
    /// The hole's centre on its wall (m).
    pub centre: Vec3,
    /// Unit normal of the wall, pointing out of the domain through the hole.
    pub outward: Vec3,
    /// The hole's radius (m).
    pub radius: f64,
    /// How far before the wall a particle's centre may be and still be in the exit, in
    /// the particle's radii.
    pub depth: f64,
    /// The surface speed `|v| + |ω| r` (m/s) above which a particle in the exit is left
    /// off the lattice; at most [`CoupledSystem::max_displacement`] Δx a lattice step
    /// (a faster one is let go of whatever this says).
    pub speed: f64,
}

impl Exit {
    /// Whether a particle of radius `r` centred at `x` is in the exit: over the hole
    /// (its centre less than `radius + r` from the hole's axis, so that it overlaps the
    /// hole's circle — a grain at the rim too), less than `depth · r` before the wall or
    /// past it.
    pub fn contains(&self, x: &Vec3, r: f64) -> bool {
        let d = x - self.centre;
        let along = d.dot(&self.outward);
        let reach = self.radius + r;
        (d - self.outward * along).norm_squared() < reach * reach && along > -self.depth * r
    }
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
    /// Where a particle too fast for the coupling is let go of instead of stopping the
    /// step; none by default. A particle in the exit whose surface moves faster than
    /// [`Exit::speed`] or [`CoupledSystem::max_displacement`] Δx a lattice step is left
    /// off the lattice for the step ([`Coupler::leave_out`]: no cells, no force), and
    /// one that ends or starts a step in the exit is not held to the displacement limit.
    /// The choice is made from the particles' state at each step, so it is not state.
    pub exit: Option<Exit>,
    /// Ids of the particles left off the lattice in the last step, in index order.
    released: Vec<u64>,
    mask: Vec<bool>,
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
            exit: None,
            released: Vec::new(),
            mask: Vec::new(),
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

    /// Ids of the particles the last step left off the lattice in the exit
    /// ([`CoupledSystem::exit`]), in index order.
    pub fn released(&self) -> &[u64] {
        &self.released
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

    /// Leaves off the lattice the particles in the exit too fast for the coupling
    /// ([`CoupledSystem::exit`]).
    fn release(&mut self) {
        self.released.clear();
        self.mask.clear();
        if let Some(exit) = self.exit {
            let p = &self.dem.particles;
            let u = self.coupler.units();
            let per_step = exit.speed.min(self.max_displacement * u.dx / u.dt);
            for i in 0..p.len() {
                let (x, r) = (&p.position[i], p.radius[i]);
                let surface = p.velocity[i].norm() + p.angular_velocity[i].norm() * r;
                let out = surface > per_step && exit.contains(x, r);
                if out {
                    self.released.push(p.id[i]);
                }
                self.mask.push(out);
            }
        }
        if self.released.is_empty() {
            self.mask.clear();
        }
        self.coupler.leave_out(&self.mask);
    }

    fn step_inner(&mut self) -> Result<(), CouplingError> {
        let n = self.dem.particles.len();
        let w = self.force_relaxation;
        let blend = w > 0.0 && self.hydro_force.len() == n;
        if blend {
            std::mem::swap(&mut self.hydro_force, &mut self.before.0);
            std::mem::swap(&mut self.hydro_torque, &mut self.before.1);
        }
        self.release();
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
        let p = &self.dem.particles;
        for (k, id) in self.start_ids.iter().enumerate() {
            if let Some(i) = p.index_of(*id) {
                let moved = (p.position[i] - self.start[k]).norm() / dx;
                let exits = || {
                    self.exit.is_some_and(|e| {
                        e.contains(&p.position[i], p.radius[i])
                            || e.contains(&self.start[k], p.radius[i])
                    })
                };
                if moved > limit && !exits() {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CouplerParams, Units};
    use dem::{DemParams, Material, Particles, Wall};

    /// A sphere of radius 2 moving at `v` (lattice units) in a 16³ periodic fluid, a
    /// wall with a hole of radius 3 at x = 12.5 (normal −x, into the domain).
    fn system(start: Vec3, v: Vec3) -> CoupledSystem {
        let units = Units {
            dx: 1.0,
            dt: 1.0,
            rho: 1.0,
        };
        let n = 16;
        let lbm = Solver::new(
            lbm::Geometry::new(n, n, n),
            lbm::Params {
                tau: 0.8,
                collision: lbm::Collision::TRT,
                force: [0.0; 3],
            },
        )
        .unwrap();
        let soft = Material {
            young: 100.0,
            ..Material::default()
        };
        let mut p = Particles::new();
        p.add(start, 2.0, 2.65 * 4.0 / 3.0 * std::f64::consts::PI * 8.0, 0);
        p.velocity[0] = v;
        let mut wall = Wall::new(Vec3::new(12.5, 0.0, 0.0), Vec3::new(-1.0, 0.0, 0.0), soft);
        wall.hole = Some((Vec3::new(12.5, 7.5, 7.5), 3.0));
        let params = DemParams {
            dt: 0.25,
            ..DemParams::default()
        };
        let dem = DemSystem::new(p, vec![soft], vec![wall], params).unwrap();
        let coupler = Coupler::new([n; 3], units, 0.8, CouplerParams::default());
        CoupledSystem::new(lbm, dem, coupler, 4).unwrap()
    }

    fn exit() -> Exit {
        Exit {
            centre: Vec3::new(12.5, 7.5, 7.5),
            outward: Vec3::new(1.0, 0.0, 0.0),
            radius: 3.0,
            depth: 4.0,
            speed: 0.5,
        }
    }

    #[test]
    fn a_particle_too_fast_for_the_coupling_stops_the_step_unless_it_is_leaving_by_the_exit() {
        let toward_hole = (Vec3::new(6.0, 7.5, 7.5), Vec3::new(0.8, 0.0, 0.0));
        // Without an exit the step stops, as it always did.
        let mut sys = system(toward_hole.0, toward_hole.1);
        assert!(matches!(sys.step(), Err(CouplingError::TooFast { .. })));
        // With one, the particle is let go of by the fluid (no cells, no force) and
        // leaves through the hole a few steps later, recorded as any that leaves.
        let mut sys = system(toward_hole.0, toward_hole.1);
        sys.exit = Some(exit());
        for step in 0..12 {
            sys.step().unwrap_or_else(|e| panic!("step {step}: {e}"));
            if sys.dem.particles.is_empty() {
                break;
            }
            assert_eq!(sys.released(), &[0], "step {step}");
            assert_eq!(sys.hydro_force[0], Vec3::zeros(), "step {step}");
            assert_eq!(sys.coupler.cells().len(), 0, "step {step}");
        }
        assert!(
            sys.dem.particles.is_empty(),
            "the particle should have left"
        );
        assert_eq!(sys.dem.removed.len(), 1);
        // Slow, in the exit, it stays coupled: covered cells, a force.
        let mut sys = system(toward_hole.0, Vec3::new(0.1, 0.0, 0.0));
        sys.exit = Some(exit());
        sys.step().unwrap();
        assert!(sys.released().is_empty());
        assert!(sys.coupler.cells().len() > 0 && sys.hydro_force[0].norm() > 0.0);
        // Too fast away from the hole (across the flow, clear of its circle), it stops
        // the step even with the exit.
        let mut sys = system(Vec3::new(6.0, 1.5, 7.5), Vec3::new(0.0, 0.0, 0.8));
        sys.exit = Some(exit());
        assert!(matches!(sys.step(), Err(CouplingError::TooFast { .. })));
        assert!(sys.released().is_empty());
    }
}
