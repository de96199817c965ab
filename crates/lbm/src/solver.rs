//! The single-phase solver: owns the populations and advances them in time.

use std::sync::Arc;

use rayon::prelude::*;

use crate::Real;
use crate::collision::{Collision, Rates};
use crate::error::LbmError;
use crate::field::PopulationField;
use crate::geometry::Geometry;
use crate::lattice::{C, CS2, OPP, Q, W};
use crate::psm::{PlaneCells, SolidCells};
use crate::streaming::{Isa, Plan, Populations, Sweep, neighbour};

/// Parameters of a single-phase solver, in lattice units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    /// Relaxation time τ (Eq. 10), `ν = c_s² (τ − ½)`; must exceed ½.
    pub tau: Real,
    /// Collision model; TRT with Λ = 3/16 is the default.
    pub collision: Collision,
    /// Uniform body force density on the fluid (lattice units), applied by Guo's scheme.
    pub force: [Real; 3],
}

impl Default for Params {
    fn default() -> Self {
        Self {
            tau: 1.0,
            collision: Collision::TRT,
            force: [0.0; 3],
        }
    }
}

impl Params {
    /// Kinematic viscosity `ν = c_s² (τ − ½)` (lattice units).
    pub fn viscosity(&self) -> Real {
        CS2 * (self.tau - 0.5)
    }

    /// Checks the ranges: τ > ½, a positive magic parameter, a finite force.
    pub fn validate(&self) -> Result<(), LbmError> {
        if !(self.tau > 0.5) || !self.tau.is_finite() {
            return Err(LbmError::InvalidParameter {
                key: "tau",
                value: self.tau.to_string(),
                reason: "must be > 0.5 (viscosity ν = c_s²(τ − ½) would be zero or negative)"
                    .into(),
            });
        }
        if let Collision::Trt { magic } = self.collision
            && (!(magic > 0.0) || !magic.is_finite())
        {
            return Err(LbmError::InvalidParameter {
                key: "magic",
                value: magic.to_string(),
                reason: "the TRT magic parameter Λ must be > 0 (3/16 is the usual choice)".into(),
            });
        }
        if self.force.iter().any(|v| !v.is_finite()) {
            return Err(LbmError::InvalidParameter {
                key: "force",
                value: format!("{:?}", self.force),
                reason: "must be finite".into(),
            });
        }
        Ok(())
    }
}

/// Sums over the fluid nodes of a lattice (lattice units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FluidSums {
    /// Number of fluid nodes.
    pub nodes: usize,
    /// `Σ ρ`.
    pub mass: Real,
    /// `Σ ρ u`.
    pub momentum: [Real; 3],
    /// `Σ u`.
    pub velocity: [Real; 3],
    /// `max |u|`.
    pub max_speed: Real,
    /// The first node (plane order) with a non-finite or non-positive state, if any.
    pub first_bad: Option<usize>,
}

/// What a [`Solver`] holds that a freshly built one on the same geometry and parameters
/// does not: the populations as stored, the parity of the AA pattern and the step count.
/// [`Solver::export_state`] and [`Solver::import_state`] round-trip it bit for bit (the
/// base of checkpoints, docs/architecture.md).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SolverState {
    /// Time steps done.
    pub step: u64,
    /// The AA pattern's parity: `false` after an even number of steps (populations at
    /// their own node), `true` after an odd one (each `f_a` stored at the neighbour along
    /// `−c_a` under the opposite direction).
    pub swapped: bool,
    /// The stored populations, direction-major and unpadded: `populations[a * n + node]`
    /// for the 19 directions and the `n` nodes, x fastest.
    pub populations: Vec<Real>,
}

/// A [`SolverState`] borrowed from its solver ([`Solver::state_view`]): it serialises
/// exactly as the exported state does (the same fields, in order; the populations as
/// one sequence), without copying the populations — a checkpoint of a large lattice
/// then needs no second copy of them in memory.
#[derive(Clone, Copy)]
pub struct SolverStateView<'a> {
    step: u64,
    swapped: bool,
    /// The 19 stored direction slices, each `n` long.
    slices: [&'a [Real]; Q],
}

impl serde::Serialize for SolverStateView<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::{SerializeSeq, SerializeStruct};
        struct Populations<'b>(&'b [&'b [Real]; Q]);
        impl serde::Serialize for Populations<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let n: usize = self.0.iter().map(|d| d.len()).sum();
                let mut seq = s.serialize_seq(Some(n))?;
                for d in self.0 {
                    for v in d.iter() {
                        seq.serialize_element(v)?;
                    }
                }
                seq.end()
            }
        }
        let mut st = serializer.serialize_struct("SolverState", 3)?;
        st.serialize_field("step", &self.step)?;
        st.serialize_field("swapped", &self.swapped)?;
        st.serialize_field("populations", &Populations(&self.slices))?;
        st.end()
    }
}

/// A D3Q19 lattice-Boltzmann solver on a fixed geometry.
pub struct Solver {
    geometry: Geometry,
    plan: Plan,
    params: Params,
    rates: Rates,
    f: PopulationField,
    /// `false`: natural layout (after an even number of steps).
    swapped: bool,
    step: u64,
    isa: Isa,
    pool: Option<Arc<rayon::ThreadPool>>,
}

impl Solver {
    /// A solver at rest (`ρ = 1`, `u = 0`) on `geometry`.
    pub fn new(geometry: Geometry, params: Params) -> Result<Self, LbmError> {
        params.validate()?;
        if geometry.fluid_count() == 0 {
            return Err(LbmError::NoFluid);
        }
        let plan = Plan::new(&geometry);
        let n = geometry.len();
        let mut solver = Self {
            rates: Rates::new(params.tau, params.collision),
            plan,
            params,
            f: PopulationField::new(n),
            swapped: false,
            step: 0,
            isa: Isa::detect(),
            pool: None,
            geometry,
        };
        solver.initialize(|_, _, _| (1.0, [0.0; 3]));
        Ok(solver)
    }

    /// Runs the sweeps inside `pool` (otherwise in rayon's global pool).
    pub fn with_pool(mut self, pool: Arc<rayon::ThreadPool>) -> Self {
        self.pool = Some(pool);
        self
    }

    /// The pool it runs in, if not rayon's global one.
    pub fn pool(&self) -> Option<&Arc<rayon::ThreadPool>> {
        self.pool.as_ref()
    }

    /// Forces an instruction set for the vector path (for tests and benchmarks).
    ///
    /// # Panics
    /// If the processor lacks it.
    pub fn with_isa(mut self, isa: Isa) -> Self {
        assert!(
            isa.is_supported(),
            "instruction set {isa:?} not supported here"
        );
        self.isa = isa;
        self
    }

    /// Sets every fluid node to the equilibrium of `init(x, y, z) = (ρ, u)`, resets the
    /// step counter.
    pub fn initialize(&mut self, init: impl Fn(usize, usize, usize) -> (Real, [Real; 3]) + Sync) {
        let [nx, ny, _] = self.geometry.dims();
        let n = self.geometry.len();
        let stride = self.f.stride();
        let mut columns: Vec<&mut [Real]> = self.f.as_mut_slice().chunks_mut(stride).collect();
        for idx in 0..n {
            let (x, y, z) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
            let (rho, u) = if self.geometry.is_fluid(idx) {
                init(x, y, z)
            } else {
                (0.0, [0.0; 3])
            };
            let feq = equilibrium(rho, u);
            for a in 0..Q {
                columns[a][idx] = feq[a];
            }
        }
        self.swapped = false;
        self.step = 0;
    }

    /// The state a checkpoint holds ([`SolverState`]).
    pub fn export_state(&self) -> SolverState {
        let n = self.geometry.len();
        let stride = self.f.stride();
        let raw = self.f.as_slice();
        let mut populations = Vec::with_capacity(Q * n);
        for a in 0..Q {
            populations.extend_from_slice(&raw[a * stride..a * stride + n]);
        }
        SolverState {
            step: self.step,
            swapped: self.swapped,
            populations,
        }
    }

    /// [`Solver::export_state`] borrowed: serialises as it, without the copy.
    pub fn state_view(&self) -> SolverStateView<'_> {
        let n = self.geometry.len();
        let stride = self.f.stride();
        let raw = self.f.as_slice();
        SolverStateView {
            step: self.step,
            swapped: self.swapped,
            slices: std::array::from_fn(|a| &raw[a * stride..a * stride + n]),
        }
    }

    /// Restores a state exported from a solver on the same geometry and parameters;
    /// the next step continues bit for bit as that solver would have.
    pub fn import_state(&mut self, state: &SolverState) -> Result<(), LbmError> {
        let n = self.geometry.len();
        if state.populations.len() != Q * n {
            return Err(LbmError::InvalidParameter {
                key: "populations",
                value: state.populations.len().to_string(),
                reason: format!("a state of this lattice holds {Q} × {n} = {} values", Q * n),
            });
        }
        let stride = self.f.stride();
        let raw = self.f.as_mut_slice();
        for a in 0..Q {
            raw[a * stride..a * stride + n].copy_from_slice(&state.populations[a * n..(a + 1) * n]);
        }
        self.step = state.step;
        self.swapped = state.swapped;
        Ok(())
    }

    /// Advances one time step (collision and streaming).
    pub fn step(&mut self) {
        let nz = self.geometry.dims()[2];
        self.sweep(|sweep, isa, even| {
            (0..nz).into_par_iter().for_each(|z| {
                // SAFETY: `f` is borrowed mutably for the whole sweep, holds 19 n
                // values, and `isa` was checked at construction.
                unsafe { sweep.plane(isa, z, even, None) }
            });
        });
    }

    /// Advances one time step with the partially saturated cells `cells` (PSM,
    /// [`crate::SolidCells`]) collided by Eqs. 21–23 inside the same sweep; afterwards
    /// `cells.exchange()` holds the momentum each gave the fluid.
    ///
    /// # Panics
    /// If `cells` was made for a lattice of other dimensions.
    pub fn step_with(&mut self, cells: &mut SolidCells) {
        let mut none = vec![(); cells.planes().len()];
        self.step_with_planes(cells, &mut none, |_, _, _| {}, |_, _, _| {});
    }

    /// [`Solver::step_with`], with each plane's cells handed to `fill` just before the
    /// plane is swept and to `read` just after (its exchange written), on the thread
    /// that sweeps it, with `state[z]` — one parallel pass in which a coupling fills a
    /// plane's cells and reduces their exchange while they are in cache. `fill` may
    /// rewrite the cells of its plane only (each plane's sweep reads its own cells).
    ///
    /// # Panics
    /// If `cells` was made for a lattice of other dimensions, or `state` does not hold
    /// one entry per plane.
    pub fn step_with_planes<T: Send>(
        &mut self,
        cells: &mut SolidCells,
        state: &mut [T],
        fill: impl Fn(usize, &mut T, &mut PlaneCells) + Sync,
        read: impl Fn(usize, &mut T, &PlaneCells) + Sync,
    ) {
        assert_eq!(
            cells.dims(),
            self.geometry.dims(),
            "the solid cells were made for another lattice"
        );
        assert_eq!(state.len(), cells.planes().len(), "one state per plane");
        self.sweep(|sweep, isa, even| {
            cells
                .planes_mut()
                .par_iter_mut()
                .zip(state.par_iter_mut())
                .enumerate()
                .for_each(|(z, (plane, t))| {
                    fill(z, t, plane);
                    // SAFETY: as in `step`; the plane's cells are this thread's alone.
                    unsafe { sweep.plane(isa, z, even, Some(plane)) };
                    read(z, t, plane);
                });
        });
    }

    /// One sweep: `planes` sweeps every plane with the shared state, the instruction
    /// set and the parity of the step, inside the solver's pool; then the step counts.
    fn sweep(&mut self, planes: impl FnOnce(&Sweep<'_>, Isa, bool) + Send) {
        let sweep = Sweep {
            f: Populations::new(self.f.as_mut_slice()),
            plan: &self.plan,
            rates: self.rates,
            force: self.params.force,
        };
        let (isa, even) = (self.isa, !self.swapped);
        match &self.pool {
            Some(pool) => pool.install(|| planes(&sweep, isa, even)),
            None => planes(&sweep, isa, even),
        }
        self.swapped = !self.swapped;
        self.step += 1;
    }

    /// Advances `n` time steps.
    pub fn run(&mut self, n: u64) {
        for _ in 0..n {
            self.step();
        }
    }

    /// Time steps done since the last initialisation.
    pub fn time_step(&self) -> u64 {
        self.step
    }

    /// The geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The instruction set of the vector path.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// The pre-collision populations `f_a` of node `idx` at the current time.
    pub fn populations(&self, idx: usize) -> [Real; Q] {
        let mut out = [0.0; Q];
        if !self.swapped {
            for a in 0..Q {
                out[a] = self.f.get(a, idx);
            }
        } else {
            let [nx, ny, _] = self.geometry.dims();
            let (x, y, z) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
            for a in 0..Q {
                let from = neighbour(self.geometry.dims(), x, y, z, OPP[a]);
                out[a] = self.f.get(OPP[a], from);
            }
        }
        out
    }

    /// Density and velocity of node `idx` (Eqs. 8–9, velocity with the half-force
    /// shift); `(0, 0)` on non-fluid nodes.
    pub fn moments(&self, idx: usize) -> (Real, [Real; 3]) {
        if !self.geometry.is_fluid(idx) {
            return (0.0, [0.0; 3]);
        }
        let f = self.populations(idx);
        let rho: Real = f.iter().sum();
        let mut j = [0.0; 3];
        for a in 0..Q {
            for d in 0..3 {
                j[d] += f[a] * C[a][d] as Real;
            }
        }
        let u = [
            (j[0] + 0.5 * self.params.force[0]) / rho,
            (j[1] + 0.5 * self.params.force[1]) / rho,
            (j[2] + 0.5 * self.params.force[2]) / rho,
        ];
        (rho, u)
    }

    /// Density and velocity of every node, x fastest (in parallel, deterministic).
    pub fn macroscopic(&self) -> (Vec<Real>, Vec<[Real; 3]>) {
        let n = self.geometry.len();
        let compute = || {
            (0..n)
                .into_par_iter()
                .map(|i| self.moments(i))
                .unzip::<Real, [Real; 3], Vec<_>, Vec<_>>()
        };
        match &self.pool {
            Some(pool) => pool.install(compute),
            None => compute(),
        }
    }

    /// Total mass `Σ ρ` over fluid nodes, summed in a fixed order.
    pub fn total_mass(&self) -> Real {
        (0..self.geometry.len())
            .map(|i| {
                if self.geometry.is_fluid(i) {
                    self.moments(i).0
                } else {
                    0.0
                }
            })
            .sum()
    }

    /// Sums over the fluid nodes, computed per plane in parallel and added in plane
    /// order (the same result for any thread count).
    pub fn fluid_sums(&self) -> FluidSums {
        let [nx, ny, nz] = self.geometry.dims();
        let plane = |z: usize| {
            let mut s = FluidSums::default();
            for i in z * nx * ny..(z + 1) * nx * ny {
                if !self.geometry.is_fluid(i) {
                    continue;
                }
                let (rho, u) = self.moments(i);
                s.nodes += 1;
                s.mass += rho;
                for d in 0..3 {
                    s.momentum[d] += rho * u[d];
                    s.velocity[d] += u[d];
                }
                let speed = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
                if !(rho > 0.0 && speed.is_finite()) {
                    s.first_bad.get_or_insert(i);
                }
                s.max_speed = s.max_speed.max(speed);
            }
            s
        };
        let compute = || (0..nz).into_par_iter().map(plane).collect::<Vec<_>>();
        let planes = match &self.pool {
            Some(pool) => pool.install(compute),
            None => compute(),
        };
        let mut total = FluidSums::default();
        for p in planes {
            total.nodes += p.nodes;
            total.mass += p.mass;
            for d in 0..3 {
                total.momentum[d] += p.momentum[d];
                total.velocity[d] += p.velocity[d];
            }
            total.max_speed = total.max_speed.max(p.max_speed);
            if total.first_bad.is_none() {
                total.first_bad = p.first_bad;
            }
        }
        total
    }

    /// Superficial mean velocity: `Σ u` over fluid nodes divided by the number of *all*
    /// nodes (Darcy's velocity for a periodic sample).
    pub fn superficial_velocity(&self) -> [Real; 3] {
        let s = self.fluid_sums();
        s.velocity.map(|v| v / self.geometry.len() as Real)
    }

    /// Checks that every fluid node has a finite, positive density and finite velocity.
    pub fn check_finite(&self) -> Result<(), LbmError> {
        self.check_sums(&self.fluid_sums())
    }

    /// The error for the first bad node recorded in `sums`, if any.
    pub fn check_sums(&self, sums: &FluidSums) -> Result<(), LbmError> {
        let [nx, ny, _] = self.geometry.dims();
        match sums.first_bad {
            None => Ok(()),
            Some(i) => Err(LbmError::NonFinite {
                step: self.step,
                x: i % nx,
                y: (i / nx) % ny,
                z: i / (nx * ny),
                rho: self.moments(i).0,
            }),
        }
    }
}

/// Second-order equilibrium `f_a^eq(ρ, u)` (Eq. 7).
pub fn equilibrium(rho: Real, u: [Real; 3]) -> [Real; Q] {
    let usq = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    let mut f = [0.0; Q];
    for a in 0..Q {
        let cu = C[a][0] as Real * u[0] + C[a][1] as Real * u[1] + C[a][2] as Real * u[2];
        f[a] = W[a] * rho * (1.0 + cu / CS2 + cu * cu / (2.0 * CS2 * CS2) - usq / (2.0 * CS2));
    }
    f
}
