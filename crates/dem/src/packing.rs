//! Packing generation: a polydisperse random sample in a box, compacted by servo walls
//! to a target confining stress, then bonded (docs/model.md §6: generated, compacted,
//! bonded, then the fluid is switched on).

use crate::bond::BondParams;
use crate::error::DemError;
use crate::material::{Material, rayleigh_time_step};
use crate::math::{Real, Vec3};
use crate::particles::Particles;
use crate::system::{DemParams, DemSystem};
use crate::wall::{Servo, Wall};

/// Radius distribution of a sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RadiusDistribution {
    /// Uniform in `[min, max]` (m).
    Uniform {
        /// Smallest radius (m).
        min: Real,
        /// Largest radius (m).
        max: Real,
    },
    /// Log-normal with median `median` (m) and log standard deviation `sigma`, clipped
    /// to `[min, max]` (m).
    LogNormal {
        /// Median radius (m).
        median: Real,
        /// Standard deviation of ln r.
        sigma: Real,
        /// Smallest radius kept (m).
        min: Real,
        /// Largest radius kept (m).
        max: Real,
    },
}

impl RadiusDistribution {
    fn max(&self) -> Real {
        match *self {
            RadiusDistribution::Uniform { max, .. } | RadiusDistribution::LogNormal { max, .. } => {
                max
            }
        }
    }
    fn min(&self) -> Real {
        match *self {
            RadiusDistribution::Uniform { min, .. } | RadiusDistribution::LogNormal { min, .. } => {
                min
            }
        }
    }
}

/// Which walls are servo-controlled during compaction. The six walls of a box are
/// numbered x-lower, x-upper, y-lower, y-upper, z-lower, z-upper.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Confinement {
    /// The upper wall of each axis to the target stress (the lower ones fixed).
    Isotropic,
    /// The upper walls normal to y and z (lateral to the flow along x); the x walls fixed.
    Lateral,
    /// The walls marked `true` (at most one per axis, so that opposing servos cannot
    /// drive each other).
    Walls([bool; 6]),
}

impl Confinement {
    /// Which of the six walls a servo drives.
    pub fn servo_walls(&self) -> [bool; 6] {
        match *self {
            Confinement::Isotropic => [false, true, false, true, false, true],
            Confinement::Lateral => [false, false, false, true, false, true],
            Confinement::Walls(w) => w,
        }
    }
}

/// How to make a packing. Compaction runs with Cundall's local damping 0.3 and
/// frictionless walls, one servo wall per confined axis.
#[derive(Clone, Debug, PartialEq)]
pub struct PackingSpec {
    /// Number of spheres.
    pub count: usize,
    /// Radii.
    pub radii: RadiusDistribution,
    /// Initial (loose) box (m), from `origin`.
    pub box_size: Vec3,
    /// Lower corner of the box (m); the origin by default.
    pub origin: Vec3,
    /// A hole in one of the six walls from the start: `(wall, centre, radius)`; spheres
    /// that cross it leave (and are recorded in the system's `removed`).
    pub hole: Option<(usize, Vec3, Real)>,
    /// The spheres' material (walls use it too, frictionless).
    pub material: Material,
    /// Seed of the random generator.
    pub seed: u64,
    /// Target confining stress (Pa).
    pub stress: Real,
    /// Which walls the servo drives.
    pub confinement: Confinement,
    /// Settled when every servo wall is within this relative error of the target …
    pub stress_tolerance: Real,
    /// … and the box volume changed by less than this (relative) over the last check
    /// interval of 200 steps (the walls have stopped) …
    pub volume_tolerance: Real,
    /// … and the kinetic energy is below this fraction of the elastic energy (the motion
    /// has died down), for three checks in a row.
    pub kinetic_tolerance: Real,
    /// Step as a fraction of the Rayleigh step.
    pub dt_fraction: Real,
    /// Give up after this many steps.
    pub max_steps: u64,
    /// Bonds to make after compaction (`None`: unbonded), and the gap tolerance (m).
    pub bonds: Option<(BondParams, Real)>,
}

/// The packing and its statistics.
pub struct Packing {
    /// The compacted (and bonded) system; its walls are the compaction walls, now fixed.
    pub system: DemSystem,
    /// `1 − V_spheres / V_box`.
    pub porosity: Real,
    /// Mean number of force-carrying contacts or bonds per sphere.
    pub coordination: Real,
    /// Bonds made.
    pub bonds: usize,
    /// Steps of the compaction.
    pub steps: u64,
    /// Whether the stress and kinetic criteria were met.
    pub settled: bool,
    /// Final stress of each wall (Pa).
    pub wall_stress: Vec<Real>,
}

struct Lcg(u64);

impl Lcg {
    fn uniform(&mut self) -> Real {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as Real + 0.5) / (1u64 << 53) as Real
    }
    fn normal(&mut self) -> Real {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// Places the spheres at random without overlap (random sequential addition in cells).
pub fn random_sample(spec: &PackingSpec) -> Result<Particles, DemError> {
    let mut rng = Lcg(spec.seed ^ 0x5DEECE66D);
    let mut radii: Vec<Real> = (0..spec.count)
        .map(|_| match spec.radii {
            RadiusDistribution::Uniform { min, max } => min + (max - min) * rng.uniform(),
            RadiusDistribution::LogNormal {
                median,
                sigma,
                min,
                max,
            } => (median * (sigma * rng.normal()).exp()).clamp(min, max),
        })
        .collect();
    // Largest first: small spheres fill the gaps.
    radii.sort_by(|a, b| b.partial_cmp(a).unwrap());
    let rmax = spec.radii.max();
    let cell = 2.0 * rmax;
    let dims = [0, 1, 2].map(|d| ((spec.box_size[d] / cell).floor() as usize).max(1));
    let mut grid: Vec<Vec<usize>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
    let mut p = Particles::new();
    let cell_of = |x: &Vec3| [0, 1, 2].map(|d| ((x[d] / cell) as usize).min(dims[d] - 1));
    for &r in &radii {
        let mut placed = false;
        for _ in 0..10_000 {
            let x = Vec3::new(
                r + (spec.box_size.x - 2.0 * r) * rng.uniform(),
                r + (spec.box_size.y - 2.0 * r) * rng.uniform(),
                r + (spec.box_size.z - 2.0 * r) * rng.uniform(),
            );
            let c = cell_of(&x);
            let x = x + spec.origin;
            let mut free = true;
            'search: for dz in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let q = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                        if (0..3).any(|d| q[d] < 0 || q[d] >= dims[d] as i64) {
                            continue;
                        }
                        let f = q[0] as usize + dims[0] * (q[1] as usize + dims[1] * q[2] as usize);
                        for &k in &grid[f] {
                            let rr = p.radius[k] + r;
                            if (p.position[k] - x).norm_squared() < rr * rr {
                                free = false;
                                break 'search;
                            }
                        }
                    }
                }
            }
            if free {
                let id = p.add(x, r, spec.material.density, 0);
                grid[c[0] + dims[0] * (c[1] + dims[1] * c[2])].push(p.index_of(id).unwrap());
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(DemError::InvalidParameter {
                key: "count",
                value: spec.count.to_string(),
                reason: "the spheres do not fit loosely into the initial box; enlarge the box or place fewer".into(),
            });
        }
    }
    Ok(p)
}

/// Generates, compacts and (optionally) bonds a packing.
pub fn generate(
    spec: &PackingSpec,
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
) -> Result<Packing, DemError> {
    generate_observed(spec, pool, |_| true)
}

/// [`generate`] that reports the compaction's step count every 200 steps to
/// `observe`, which returns `false` to stop early (the packing is then finished,
/// bonded and returned as it is, `settled == false`).
pub fn generate_observed(
    spec: &PackingSpec,
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    observe: impl FnMut(u64) -> bool,
) -> Result<Packing, DemError> {
    pack_observed(spec, random_sample(spec)?, pool, observe)
}

/// [`generate_observed`] of given particles (e.g. a sample read back from a file)
/// instead of a random sample: the box of `spec.origin` and `spec.box_size`, its
/// compaction (none with `spec.max_steps == 0`) and bonds.
pub fn pack_observed(
    spec: &PackingSpec,
    particles: Particles,
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    mut observe: impl FnMut(u64) -> bool,
) -> Result<Packing, DemError> {
    let (o, l) = (spec.origin, spec.origin + spec.box_size);
    let wall_material = Material {
        friction: 0.0,
        ..spec.material
    };
    let mut walls = vec![
        Wall::new(o, Vec3::x(), wall_material),
        Wall::new(l, -Vec3::x(), wall_material),
        Wall::new(o, Vec3::y(), wall_material),
        Wall::new(l, -Vec3::y(), wall_material),
        Wall::new(o, Vec3::z(), wall_material),
        Wall::new(l, -Vec3::z(), wall_material),
    ];
    if let Some((k, centre, radius)) = spec.hole {
        if k >= 6 {
            return Err(DemError::InvalidParameter {
                key: "hole",
                value: k.to_string(),
                reason: "the wall of a hole is one of the six walls 0–5".into(),
            });
        }
        walls[k].hole = Some((centre, radius));
    }
    let rmin = spec.radii.min();
    let dt = spec.dt_fraction * rayleigh_time_step(rmin, &spec.material);
    let params = DemParams {
        dt,
        safety: spec.dt_fraction.max(0.25),
        local_damping: 0.3,
        ..Default::default()
    };
    let mut sys = DemSystem::new(particles, vec![spec.material], walls, params)?;
    if let Some(pool) = pool {
        sys = sys.with_pool(pool);
    }
    let compaction = Compaction::of(spec);
    let (steps, settled) = compact(&mut sys, &compaction, &mut observe);
    sys.params.local_damping = 0.0;
    let bonds = match &spec.bonds {
        Some((b, gap)) => {
            let made = sys.bond_touching(b, *gap);
            sys.params.dt = sys.params.dt.min(sys.bond_time_step());
            made
        }
        None => 0,
    };
    Ok(Packing {
        porosity: box_porosity(&sys),
        coordination: 2.0 * sys.contacts().len() as Real / sys.particles.len() as Real,
        bonds,
        steps,
        settled,
        wall_stress: sys.walls.iter().map(|w| w.stress()).collect(),
        system: sys,
    })
}

/// A compaction by servo walls: which walls, to what stress, and when it has settled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Compaction {
    /// Target compressive stress of every servo wall (Pa).
    pub stress: Real,
    /// Which of the six box walls a servo drives.
    pub servo: [bool; 6],
    /// Settled when every servo wall is within this relative error of the target …
    pub stress_tolerance: Real,
    /// … and the box volume changed by less than this (relative) over the last check
    /// interval of 200 steps …
    pub volume_tolerance: Real,
    /// … and the kinetic energy is below this fraction of the elastic energy, for three
    /// checks in a row.
    pub kinetic_tolerance: Real,
    /// Give up after this many steps (of this compaction).
    pub max_steps: u64,
}

impl Compaction {
    /// The compaction of a packing specification.
    pub fn of(spec: &PackingSpec) -> Self {
        Self {
            stress: spec.stress,
            servo: spec.confinement.servo_walls(),
            stress_tolerance: spec.stress_tolerance,
            volume_tolerance: spec.volume_tolerance,
            kinetic_tolerance: spec.kinetic_tolerance,
            max_steps: spec.max_steps,
        }
    }
}

/// Compacts a system whose first six walls are the faces of a box (x-lower, x-upper,
/// y-lower, …) by servos on the walls `c.servo` marks (relaxation 0.01, each wall
/// moving at most 0.002 r_min per step), in checks of 200 steps; `observe` gets the
/// steps done so far and returns `false` to stop. The walls are fixed again at the end
/// (servos off, at rest). The faces' areas follow the box (less a hole's area). Returns
/// the steps done and whether it settled.
pub fn compact(
    sys: &mut DemSystem,
    c: &Compaction,
    observe: &mut impl FnMut(u64) -> bool,
) -> (u64, bool) {
    let dt = sys.params.dt;
    let rmin = sys
        .particles
        .radius
        .iter()
        .copied()
        .fold(Real::INFINITY, Real::min);
    for (k, w) in sys.walls.iter_mut().take(6).enumerate() {
        if c.servo[k] {
            w.servo = Some(Servo {
                relaxation: 0.01,
                ..Servo::new(c.stress, 0.002 * rmin / dt)
            });
        }
    }
    let start = sys.steps;
    let mut settled = false;
    let check = 200;
    let mut calm = 0;
    let mut volume = box_volume(sys);
    while sys.steps - start < c.max_steps {
        update_areas(sys);
        sys.run(check.min(c.max_steps - (sys.steps - start)));
        if !observe(sys.steps - start) {
            break;
        }
        let v = box_volume(sys);
        let volume_change = ((v - volume) / v).abs();
        volume = v;
        let stress_ok = sys
            .walls
            .iter()
            .take(6)
            .enumerate()
            .filter(|(k, _)| c.servo[*k])
            .all(|(_, w)| (w.stress() / c.stress - 1.0).abs() < c.stress_tolerance);
        let calm_motion =
            sys.particles.kinetic_energy() < c.kinetic_tolerance * sys.potential_energy();
        if stress_ok && volume_change < c.volume_tolerance && calm_motion {
            calm += 1;
            if calm >= 3 {
                settled = true;
                break;
            }
        } else {
            calm = 0;
        }
    }
    for w in &mut sys.walls {
        w.servo = None;
        w.velocity = Vec3::zeros();
    }
    // The faces' areas where the walls stopped (the stresses reported are over them).
    update_areas(sys);
    (sys.steps - start, settled)
}

/// `1 − V_spheres / V_box` of a system in a box of six walls.
pub fn box_porosity(sys: &DemSystem) -> Real {
    let v_s: Real = sys
        .particles
        .radius
        .iter()
        .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
        .sum();
    1.0 - v_s / box_volume(sys)
}

/// PFC's mean unbalanced-force ratio: the mean net force on the particles over the
/// mean contact normal force (0 for a packing in equilibrium).
pub fn unbalanced_force_ratio(sys: &DemSystem) -> Real {
    let contacts = sys.contacts();
    if contacts.is_empty() {
        return Real::INFINITY;
    }
    let mean_contact =
        contacts.iter().map(|c| c.normal_force).sum::<Real>() / contacts.len() as Real;
    let mean_net =
        sys.particles.force.iter().map(|f| f.norm()).sum::<Real>() / sys.particles.len() as Real;
    mean_net / mean_contact
}

/// Volume of the box of the first six walls (m³).
pub fn box_volume(sys: &DemSystem) -> Real {
    (sys.walls[1].point.x - sys.walls[0].point.x)
        * (sys.walls[3].point.y - sys.walls[2].point.y)
        * (sys.walls[5].point.z - sys.walls[4].point.z)
}

/// Sets each of the six walls' area to the current cross-section of the box, less the
/// area of its hole.
pub fn update_areas(sys: &mut DemSystem) {
    let ext = Vec3::new(
        sys.walls[1].point.x - sys.walls[0].point.x,
        sys.walls[3].point.y - sys.walls[2].point.y,
        sys.walls[5].point.z - sys.walls[4].point.z,
    );
    let areas = [
        ext.y * ext.z,
        ext.y * ext.z,
        ext.x * ext.z,
        ext.x * ext.z,
        ext.x * ext.y,
        ext.x * ext.y,
    ];
    for (w, a) in sys.walls.iter_mut().zip(areas) {
        w.area = Some((a - w.hole_area()).max(0.0));
    }
}
