//! A DEM system and its time step: the one place where the stages are put together.
//!
//! One step: velocity-Verlet first half (kick, drift), walls move, particles that
//! crossed a hole are removed, the Verlet list is rebuilt if needed, forces are
//! evaluated — per contact and per bond into buffers, then gathered per particle in a
//! fixed order (no atomics, no locks; bitwise identical for any thread count) — the
//! second half kick, and the servos update their walls' velocities.

use std::sync::Arc;

use crate::bond::{Bond, BreakRecord};
use crate::error::DemError;
use crate::integrate::{post_force, pre_force};
use crate::material::{Material, PairParams, rayleigh_time_step};
use crate::math::{Real, Vec3};
use crate::neighbor::NeighborList;
use crate::particles::Particles;
use crate::wall::Wall;

/// Parameters of a DEM system (SI).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DemParams {
    /// Time step Δt (s).
    pub dt: Real,
    /// Gravitational acceleration (m/s²).
    pub gravity: Vec3,
    /// Density of the surrounding fluid for buoyancy (kg/m³); 0 for none.
    pub fluid_density: Real,
    /// Verlet skin (m); 0.1 × the mean diameter when `None`.
    pub skin: Option<Real>,
    /// Largest allowed `Δt / Δt_Rayleigh`; 0.25 by default.
    pub safety: Real,
    /// Cundall's local (non-viscous) damping γ: each component of a particle's force and
    /// torque is reduced by `γ |F| sign(v)` (PFC, YADE's NewtonIntegrator). 0 by default;
    /// used to settle packings quickly, not in dynamic runs.
    pub local_damping: Real,
    /// Whether an intact bond replaces its pair's contact or acts beside it; set by
    /// [`DemSystem::bond_touching`].
    #[serde(default)]
    pub bond_model: crate::bond::BondModel,
}

impl Default for DemParams {
    fn default() -> Self {
        Self {
            dt: 1e-6,
            gravity: Vec3::zeros(),
            fluid_density: 0.0,
            skin: None,
            safety: 0.25,
            local_damping: 0.0,
            bond_model: crate::bond::BondModel::Contact,
        }
    }
}

/// A particle that left through a hole.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RemovalRecord {
    /// Simulated time (s).
    pub time: Real,
    /// Its id.
    pub id: u64,
    /// Its mass (kg).
    pub mass: Real,
    /// Its radius (m).
    pub radius: Real,
    /// Where it crossed (m).
    pub position: Vec3,
    /// Its velocity (m/s).
    pub velocity: Vec3,
}

#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct PairOut {
    /// Force on the second particle.
    pub force: Vec3,
    /// `n × F_t`: the torque on either particle is `−r · arm` (its own radius r).
    pub arm: Vec3,
}

pub(crate) const NO_BOND: u32 = u32::MAX;

/// Spheres, walls, bonds and their time integration.
pub struct DemSystem {
    /// The particles.
    pub particles: Particles,
    /// The materials particles refer to by index.
    pub materials: Vec<Material>,
    /// The walls.
    pub walls: Vec<Wall>,
    /// Every bond made, intact or broken.
    pub bonds: Vec<Bond>,
    /// Parameters.
    pub params: DemParams,
    /// Simulated time (s).
    pub time: Real,
    /// Steps done.
    pub steps: u64,
    /// Bond failures, in order.
    pub breaks: Vec<BreakRecord>,
    /// Particles removed through holes, in order.
    pub removed: Vec<RemovalRecord>,
    pub(crate) pair_table: Vec<PairParams>,
    pub(crate) wall_table: Vec<PairParams>,
    pub(crate) neighbors: NeighborList,
    pub(crate) springs: Vec<Vec3>,
    pub(crate) pair_ids: Vec<(u64, u64)>,
    pub(crate) pair_bond: Vec<u32>,
    pub(crate) pair_coef: Vec<crate::contact::Coefficients>,
    pub(crate) pair_out: Vec<PairOut>,
    /// Rolling torque on the second particle of each pair (empty without rolling friction).
    pub(crate) pair_rolling: Vec<Vec3>,
    pub(crate) incidence_start: Vec<u32>,
    pub(crate) incidence: Vec<u32>,
    pub(crate) bond_index: Vec<[u32; 2]>,
    pub(crate) bond_out: Vec<PairOut>,
    pub(crate) bond_incidence_start: Vec<u32>,
    pub(crate) bond_incidence: Vec<u32>,
    pub(crate) wall_springs: Vec<Vec3>,
    pub(crate) wall_out: Vec<(Vec3, Real)>,
    pub(crate) wall_touch: Vec<u8>,
    /// Bit w: wall w was within `r + skin` at the last build (only those are checked).
    pub(crate) wall_near: Vec<u8>,
    /// Wall points at the last build.
    pub(crate) wall_reference: Vec<Vec3>,
    pub(crate) dirty: bool,
    pub(crate) pool: Option<Arc<rayon::ThreadPool>>,
}

impl DemSystem {
    /// A system; refuses a time step above `safety ×` the Rayleigh step of the
    /// smallest particle, and meaningless materials or radii.
    pub fn new(
        particles: Particles,
        materials: Vec<Material>,
        walls: Vec<Wall>,
        params: DemParams,
    ) -> Result<Self, DemError> {
        validate(&particles, &materials, &walls, &params)?;
        let nm = materials.len();
        let mut pair_table = Vec::with_capacity(nm * nm);
        for a in &materials {
            for b in &materials {
                pair_table.push(PairParams::new(a, b));
            }
        }
        let mut wall_table = Vec::new();
        for w in &walls {
            for m in &materials {
                wall_table.push(PairParams::new(m, &w.material));
            }
        }
        let mean_d = 2.0 * particles.radius.iter().sum::<Real>() / particles.len().max(1) as Real;
        let skin = params.skin.unwrap_or(0.1 * mean_d);
        let nw = walls.len().max(1);
        let n = particles.len();
        Ok(Self {
            neighbors: NeighborList::new(skin),
            wall_springs: vec![Vec3::zeros(); n * nw],
            wall_out: vec![(Vec3::zeros(), 0.0); n * nw],
            wall_touch: vec![0; n],
            wall_near: vec![0; n],
            wall_reference: Vec::new(),
            particles,
            materials,
            walls,
            bonds: Vec::new(),
            params,
            time: 0.0,
            steps: 0,
            breaks: Vec::new(),
            removed: Vec::new(),
            pair_table,
            wall_table,
            springs: Vec::new(),
            pair_ids: Vec::new(),
            pair_bond: Vec::new(),
            pair_coef: Vec::new(),
            pair_out: Vec::new(),
            pair_rolling: Vec::new(),
            incidence_start: Vec::new(),
            incidence: Vec::new(),
            bond_index: Vec::new(),
            bond_out: Vec::new(),
            bond_incidence_start: Vec::new(),
            bond_incidence: Vec::new(),
            dirty: true,
            pool: None,
        }
        .rebuilt())
    }

    /// Builds the neighbour list and evaluates the initial forces, so that the first
    /// half kick of velocity Verlet uses F(x₀).
    fn rebuilt(mut self) -> Self {
        self.rebuild();
        self.compute_forces();
        self
    }

    /// Runs the steps inside `pool`.
    pub fn with_pool(mut self, pool: Arc<rayon::ThreadPool>) -> Self {
        self.pool = Some(pool);
        self
    }

    /// The smallest Rayleigh time step of the particles (s).
    pub fn rayleigh_time_step(&self) -> Real {
        self.particles.rayleigh_time_step(&self.materials)
    }

    /// The critical step of the intact bonds (s): `2 (√(1 + ζ²) − ζ) / ω` with `ω²`
    /// Gershgorin's bound over the bonds' lone-pair modes
    /// ([`DemSystem::bond_gershgorin_bound`]) and `ζ` the largest damping ratio of a
    /// bond's lone-pair mode — and never above the critical step of the bonded system's
    /// highest mode ([`DemSystem::bond_network_critical_step`]). The bound overestimates
    /// ω² by 2–2.5× on packings and the lone ζ underestimates the highest mode's damping
    /// by half, so the two nearly cancel: on the sand samples the rule's step is 0.93× the
    /// highest mode's (docs/dem.md, "The bonds' time step"). Infinite without bonds.
    /// Contacts are left to the Rayleigh step.
    pub fn bond_critical_step(&self) -> Real {
        let (bound, zeta) = self.bond_gershgorin_bound();
        if bound == 0.0 {
            return Real::INFINITY;
        }
        let rule = crate::bond::critical_step(bound, zeta);
        // The network's own step is computed only where it could bind: it is at least
        // `2 (√(1 + ζ_n²) − ζ_n) / √bound`, ζ_n its damping ratio at the bound.
        let per_k = self.bond_damping_per_stiffness();
        let floor = crate::bond::critical_step(bound, 0.5 * per_k * bound.sqrt());
        if floor >= rule {
            return rule;
        }
        rule.min(self.network_critical_step(bound, per_k))
    }

    /// The critical step of the bonded system's highest mode (s): `ω²` the largest
    /// eigenvalue of the bonds' mass-scaled stiffness ([`DemSystem::bond_highest_mode`],
    /// raised by [`crate::RITZ_MARGIN`], no more than Gershgorin's bound) and `ζ` the
    /// damping ratio that mode has at most ([`DemSystem::bond_damping_per_stiffness`]).
    /// Validated on a bonded packing: stable just below it, unstable just above, damped
    /// and undamped. Infinite without bonds.
    pub fn bond_network_critical_step(&self) -> Real {
        let (bound, _) = self.bond_gershgorin_bound();
        if bound == 0.0 {
            return Real::INFINITY;
        }
        self.network_critical_step(bound, self.bond_damping_per_stiffness())
    }

    /// [`DemSystem::bond_network_critical_step`] given Gershgorin's bound (> 0) and the
    /// springs' largest `c/k`.
    fn network_critical_step(&self, bound: Real, per_k: Real) -> Real {
        let omega2 = ((1.0 + crate::modes::RITZ_MARGIN) * self.bond_highest_mode()).min(bound);
        crate::bond::critical_step(omega2, 0.5 * per_k * omega2.sqrt())
    }

    /// The largest `c / k` of the intact bonds' springs (s): a mode of frequency ω
    /// whose energy is in springs with this ratio or less has a damping ratio of at most
    /// `½ (c/k) ω` (its dissipation `Σ c (g·φ)² ≤ (c/k)_max Σ k (g·φ)² = (c/k)_max ω²`
    /// for the mass-normalised mode φ) — exact for a lone pair's stiffest mode. Stiff
    /// modes are damped more: a packing's highest mode about twice as much as a lone
    /// pair's (docs/dem.md, "The bonds' time step").
    pub fn bond_damping_per_stiffness(&self) -> Real {
        let p = &self.particles;
        self.bonds
            .iter()
            .filter(|b| b.intact)
            .filter_map(|b| Some(self.bond_springs_of(b, p.index_of(b.i)?, p.index_of(b.j)?)))
            .flat_map(|[kn, ks, cn, cs]| [(cn, kn), (cs, ks)])
            .filter(|&(_, k)| k > 0.0)
            .fold(0.0, |m, (c, k)| m.max(c / k))
    }

    /// The springs and dashpots `(k_n, k_s, c_n, c_s)` that act on the contact point of
    /// bond `b` between particles `i` and `j` (indices): the bond's own, and with
    /// parallel bonds ([`crate::BondModel::Parallel`]) those of the Hertz–Mindlin
    /// contact beside it, linearised at the current overlap
    /// ([`crate::contact::Coefficients::linearised`]), so that the bonds' step bounds the
    /// pair's whole stiffness.
    pub(crate) fn bond_springs_of(&self, b: &Bond, i: usize, j: usize) -> [Real; 4] {
        let own = [b.kn, b.ks, b.normal_damping, b.shear_damping];
        if self.params.bond_model != crate::bond::BondModel::Parallel {
            return own;
        }
        let p = &self.particles;
        let (ri, rj) = (p.radius[i], p.radius[j]);
        let overlap = ri + rj - (p.position[j] - p.position[i]).norm();
        if overlap <= 0.0 {
            return own;
        }
        let pair = &self.pair_table
            [p.material[i] as usize * self.materials.len() + p.material[j] as usize];
        let m_star = p.mass[i] * p.mass[j] / (p.mass[i] + p.mass[j]);
        let beside = crate::contact::Coefficients::new(pair, ri * rj / (ri + rj), m_star)
            .linearised(overlap);
        std::array::from_fn(|k| own[k] + beside[k])
    }

    /// Gershgorin's bound on the bonded system's highest `ω²` over the bonds' lone-pair
    /// modes ([`crate::bond::bond_modes`]: `ω² ≤ max_i Σ_{bonds of i} λ_b`, exact for a
    /// lone pair) and the largest damping ratio of a bond's mode: `(0, 0)` without
    /// bonds.
    pub fn bond_gershgorin_bound(&self) -> (Real, Real) {
        let p = &self.particles;
        let mobility = |i: usize| {
            if p.fixed[i] {
                (0.0, 0.0)
            } else {
                (1.0 / p.mass[i], p.radius[i] * p.radius[i] / p.inertia[i])
            }
        };
        let mut load = vec![0.0; p.len()];
        let mut zeta: Real = 0.0;
        for b in self.bonds.iter().filter(|b| b.intact) {
            if let (Some(i), Some(j)) = (p.index_of(b.i), p.index_of(b.j)) {
                let ((ai, bi), (aj, bj)) = (mobility(i), mobility(j));
                let (lambda, z) =
                    crate::bond::bond_modes(self.bond_springs_of(b, i, j), ai + aj, bi + bj);
                load[i] += lambda;
                load[j] += lambda;
                zeta = zeta.max(z);
            }
        }
        (load.into_iter().fold(0.0, Real::max), zeta)
    }

    /// The step the bonds allow (s): [`crate::bond::BOND_STEP_SAFETY`] ×
    /// [`DemSystem::bond_critical_step`]. Infinite without bonds.
    pub fn bond_time_step(&self) -> Real {
        crate::bond::BOND_STEP_SAFETY * self.bond_critical_step()
    }

    /// The neighbour list (for statistics).
    pub fn neighbor_list(&self) -> &NeighborList {
        &self.neighbors
    }

    /// Advances one step.
    pub fn step(&mut self) {
        self.run(1);
    }

    /// Advances `n` steps, in one visit to the system's thread pool (a visit from
    /// outside the pool hands the work to its threads and waits to be woken: ~10 µs,
    /// as long as a small sample's step).
    pub fn run(&mut self, n: u64) {
        let steps = |sys: &mut Self| {
            for _ in 0..n {
                sys.step_inner();
            }
        };
        match self.pool.clone() {
            Some(pool) => pool.install(|| steps(self)),
            None => steps(self),
        }
    }

    fn step_inner(&mut self) {
        let dt = self.params.dt;
        pre_force(&mut self.particles, dt);
        for w in &mut self.walls {
            w.point += w.velocity * dt;
        }
        self.remove_through_holes();
        // A wall that moved more than half the skin along its normal may reach spheres
        // its candidate masks left out.
        let half = 0.5 * self.neighbors.skin;
        let walls_moved = self.wall_reference.len() != self.walls.len()
            || self
                .walls
                .iter()
                .zip(&self.wall_reference)
                .any(|(w, r)| (w.point - r).dot(&w.normal).abs() > half);
        if self.dirty || walls_moved || self.neighbors.needs_rebuild(&self.particles.position) {
            self.rebuild();
        }
        self.compute_forces();
        post_force(&mut self.particles, dt);
        self.update_servos();
        self.time += dt;
        self.steps += 1;
    }
}

/// Checks a system's parts before it is built: meaningful materials (the particles' and
/// the walls'), radii and material indices, at most 8 walls, and a time step within
/// `safety ×` the Rayleigh step of the smallest particle. Returns that Rayleigh step
/// (infinite without particles). [`DemSystem::new`] calls it; a case can call it alone,
/// without building the neighbour list and the first forces.
pub fn validate(
    particles: &Particles,
    materials: &[Material],
    walls: &[Wall],
    params: &DemParams,
) -> Result<Real, DemError> {
    let bad = |key: &'static str, v: Real, reason: &str| DemError::InvalidParameter {
        key,
        value: v.to_string(),
        reason: reason.into(),
    };
    for m in materials.iter().chain(walls.iter().map(|w| &w.material)) {
        if !(m.density > 0.0) {
            return Err(bad("density", m.density, "must be positive (kg/m³)"));
        }
        if !(m.young > 0.0) {
            return Err(bad(
                "young",
                m.young,
                "Young's modulus must be positive (Pa)",
            ));
        }
        if !(m.poisson > -1.0 && m.poisson < 0.5) {
            return Err(bad(
                "poisson",
                m.poisson,
                "Poisson's ratio must be in (−1, 0.5)",
            ));
        }
        if !(m.friction >= 0.0) {
            return Err(bad("friction", m.friction, "must be ≥ 0"));
        }
        if !(m.restitution > 0.0 && m.restitution <= 1.0) {
            return Err(bad("restitution", m.restitution, "must be in (0, 1]"));
        }
    }
    for w in walls.iter().filter(|w| w.servo.is_some()) {
        let a = w.area.unwrap_or(Real::NAN);
        if !(a > 0.0 && a.is_finite()) {
            return Err(bad(
                "area",
                a,
                "a servo-controlled wall needs the positive area its stress is measured over (m²)",
            ));
        }
    }
    if walls.len() > 8 {
        return Err(bad(
            "walls",
            walls.len() as Real,
            "at most 8 walls (an outlet counts as one)",
        ));
    }
    if !(params.dt > 0.0) {
        return Err(bad("dt", params.dt, "must be positive (s)"));
    }
    let mut rayleigh = Real::INFINITY;
    for i in 0..particles.len() {
        let r = particles.radius[i];
        if !(r > 0.0) {
            return Err(bad("radius", r, "must be positive (m)"));
        }
        let m = particles.material[i] as usize;
        if m >= materials.len() {
            return Err(bad("material", m as Real, "no such material"));
        }
        rayleigh = rayleigh.min(rayleigh_time_step(r, &materials[m]));
    }
    if params.dt > params.safety * rayleigh {
        return Err(DemError::TimeStep {
            dt: params.dt,
            rayleigh,
            safety: params.safety,
            limit: params.safety * rayleigh,
        });
    }
    Ok(rayleigh)
}
