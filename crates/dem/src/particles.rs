//! Spheres in structure-of-arrays storage with stable ids.
//!
//! Particles leave through the outlet; removal swaps the last particle into the gap, so
//! indices change but ids never do. Everything that outlives a step (contact history,
//! bonds, records, output) refers to particles by id.

use std::collections::HashMap;

use crate::math::{Real, Vec3};

/// The particles of a DEM system.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "Stored")]
pub struct Particles {
    /// Stable id of each particle.
    pub id: Vec<u64>,
    /// Centre position (m).
    pub position: Vec<Vec3>,
    /// Velocity (m/s).
    pub velocity: Vec<Vec3>,
    /// Angular velocity (rad/s).
    pub angular_velocity: Vec<Vec3>,
    /// Radius (m).
    pub radius: Vec<Real>,
    /// Mass (kg).
    pub mass: Vec<Real>,
    /// Moment of inertia `2/5 m r²` (kg m²).
    pub inertia: Vec<Real>,
    /// Material index into the system's materials.
    pub material: Vec<u16>,
    /// Force of the last step (N): contacts, bonds, walls, body and external.
    pub force: Vec<Vec3>,
    /// Torque of the last step (N m).
    pub torque: Vec<Vec3>,
    /// External force per particle (N), e.g. hydrodynamic; held until changed.
    pub external_force: Vec<Vec3>,
    /// External torque per particle (N m).
    pub external_torque: Vec<Vec3>,
    /// Particles whose motion is frozen (position and velocity held), e.g. fixed spheres.
    pub fixed: Vec<bool>,
    #[serde(skip)]
    index: HashMap<u64, usize>,
    next: u64,
}

/// [`Particles`] as stored (a checkpoint): the arrays and the id counter; the index by
/// id is rebuilt, and arrays of unequal lengths are refused.
#[derive(serde::Deserialize)]
struct Stored {
    id: Vec<u64>,
    position: Vec<Vec3>,
    velocity: Vec<Vec3>,
    angular_velocity: Vec<Vec3>,
    radius: Vec<Real>,
    mass: Vec<Real>,
    inertia: Vec<Real>,
    material: Vec<u16>,
    force: Vec<Vec3>,
    torque: Vec<Vec3>,
    external_force: Vec<Vec3>,
    external_torque: Vec<Vec3>,
    fixed: Vec<bool>,
    next: u64,
}

impl TryFrom<Stored> for Particles {
    type Error = String;
    fn try_from(s: Stored) -> Result<Self, String> {
        let n = s.id.len();
        let lengths = [
            s.position.len(),
            s.velocity.len(),
            s.angular_velocity.len(),
            s.radius.len(),
            s.mass.len(),
            s.inertia.len(),
            s.material.len(),
            s.force.len(),
            s.torque.len(),
            s.external_force.len(),
            s.external_torque.len(),
            s.fixed.len(),
        ];
        if lengths.iter().any(|&l| l != n) {
            return Err(format!(
                "particle arrays of unequal lengths ({n} ids, {lengths:?})"
            ));
        }
        let index: HashMap<u64, usize> = s.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        if index.len() != n || s.id.iter().any(|&id| id >= s.next) {
            return Err("particle ids repeated or not below the id counter".into());
        }
        Ok(Self {
            id: s.id,
            position: s.position,
            velocity: s.velocity,
            angular_velocity: s.angular_velocity,
            radius: s.radius,
            mass: s.mass,
            inertia: s.inertia,
            material: s.material,
            force: s.force,
            torque: s.torque,
            external_force: s.external_force,
            external_torque: s.external_torque,
            fixed: s.fixed,
            index,
            next: s.next,
        })
    }
}

impl Particles {
    /// No particles.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.id.len()
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Adds a sphere of `radius` (m) and `density` (kg/m³) at rest at `position`;
    /// returns its id (ids count up from 0 and are never reused).
    pub fn add(&mut self, position: Vec3, radius: Real, density: Real, material: u16) -> u64 {
        let id = self.next_id();
        let mass = density * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        self.push(id, position, radius, mass, material);
        id
    }

    /// Adds a particle under a given `id` (a state read back from a file) with its
    /// mass; at rest, material `material`. Returns its index. Refuses a repeated id and
    /// a radius or mass that is not positive.
    pub fn insert(
        &mut self,
        id: u64,
        position: Vec3,
        radius: Real,
        mass: Real,
        material: u16,
    ) -> Result<usize, String> {
        if self.index.contains_key(&id) {
            return Err(format!("particle id {id} repeated"));
        }
        if !(radius > 0.0 && radius.is_finite() && mass > 0.0 && mass.is_finite())
            || !position.iter().all(|x| x.is_finite())
        {
            return Err(format!(
                "particle {id}: radius {radius} m and mass {mass} kg must be positive, the position finite"
            ));
        }
        self.next = self.next.max(id + 1);
        Ok(self.push(id, position, radius, mass, material))
    }

    /// Appends a particle at rest; returns its index.
    fn push(&mut self, id: u64, position: Vec3, radius: Real, mass: Real, material: u16) -> usize {
        let i = self.id.len();
        self.index.insert(id, i);
        self.id.push(id);
        self.position.push(position);
        self.velocity.push(Vec3::zeros());
        self.angular_velocity.push(Vec3::zeros());
        self.radius.push(radius);
        self.mass.push(mass);
        self.inertia.push(0.4 * mass * radius * radius);
        self.material.push(material);
        self.force.push(Vec3::zeros());
        self.torque.push(Vec3::zeros());
        self.external_force.push(Vec3::zeros());
        self.external_torque.push(Vec3::zeros());
        self.fixed.push(false);
        i
    }

    fn next_id(&mut self) -> u64 {
        let id = self.next;
        self.next += 1;
        id
    }

    /// The current index of particle `id`.
    pub fn index_of(&self, id: u64) -> Option<usize> {
        self.index.get(&id).copied()
    }

    /// Removes the particle at index `i` (the last one takes its index).
    pub fn swap_remove(&mut self, i: usize) {
        let id = self.id[i];
        self.index.remove(&id);
        self.id.swap_remove(i);
        self.position.swap_remove(i);
        self.velocity.swap_remove(i);
        self.angular_velocity.swap_remove(i);
        self.radius.swap_remove(i);
        self.mass.swap_remove(i);
        self.inertia.swap_remove(i);
        self.material.swap_remove(i);
        self.force.swap_remove(i);
        self.torque.swap_remove(i);
        self.external_force.swap_remove(i);
        self.external_torque.swap_remove(i);
        self.fixed.swap_remove(i);
        if i < self.id.len() {
            self.index.insert(self.id[i], i);
        }
    }

    /// Reorders the particles so that the one at index `k` is the one that was at
    /// `order[k]` (ids travel with their particles).
    ///
    /// # Panics
    /// If `order` is not a permutation of `0..len`.
    pub fn permute(&mut self, order: &[usize]) {
        let n = self.len();
        let mut seen = vec![false; n];
        assert!(
            order.len() == n
                && order
                    .iter()
                    .all(|&i| i < n && !std::mem::replace(&mut seen[i], true)),
            "not a permutation of the {n} particles"
        );
        fn take<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
            *v = order.iter().map(|&i| v[i]).collect();
        }
        take(&mut self.id, order);
        take(&mut self.position, order);
        take(&mut self.velocity, order);
        take(&mut self.angular_velocity, order);
        take(&mut self.radius, order);
        take(&mut self.mass, order);
        take(&mut self.inertia, order);
        take(&mut self.material, order);
        take(&mut self.force, order);
        take(&mut self.torque, order);
        take(&mut self.external_force, order);
        take(&mut self.external_torque, order);
        take(&mut self.fixed, order);
        self.index = self.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    }

    /// The smallest Rayleigh time step of the particles (s), `materials` indexed by
    /// each particle's material.
    pub fn rayleigh_time_step(&self, materials: &[crate::material::Material]) -> Real {
        (0..self.len())
            .map(|i| {
                crate::material::rayleigh_time_step(
                    self.radius[i],
                    &materials[self.material[i] as usize],
                )
            })
            .fold(Real::INFINITY, Real::min)
    }

    /// Total kinetic energy, translational and rotational (J).
    pub fn kinetic_energy(&self) -> Real {
        (0..self.len())
            .map(|i| {
                0.5 * self.mass[i] * self.velocity[i].norm_squared()
                    + 0.5 * self.inertia[i] * self.angular_velocity[i].norm_squared()
            })
            .sum()
    }
}
