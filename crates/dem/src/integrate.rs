//! Velocity Verlet, split into the halves before and after the force evaluation
//! (as mesa_pd's `VelocityVerlet`): `v += F/m Δt/2; x += v Δt` then `v += F/m Δt/2`.
//! Fixed particles keep their velocity and move kinematically.

use rayon::prelude::*;

use crate::math::Real;
use crate::particles::Particles;

/// Particles a thread takes at least in the per-particle loops whose work is a few
/// operations per particle (the two halves of the step, the neighbour list's move
/// check): below it a loop runs on the calling thread, as splitting it costs more than
/// it saves (a fork-join is ~10 µs, 2 000 particles' kicks about as much).
pub(crate) const LIGHT_MIN_LEN: usize = 2048;

/// First half: half kick with the last forces, then drift.
pub(crate) fn pre_force(p: &mut Particles, dt: Real) {
    let Particles {
        position,
        velocity,
        angular_velocity,
        force,
        torque,
        mass,
        inertia,
        fixed,
        ..
    } = p;
    position
        .par_iter_mut()
        .zip(velocity.par_iter_mut())
        .zip(angular_velocity.par_iter_mut())
        .enumerate()
        .with_min_len(LIGHT_MIN_LEN)
        .for_each(|(i, ((x, v), w))| {
            if !fixed[i] {
                *v += force[i] * (0.5 * dt / mass[i]);
                *w += torque[i] * (0.5 * dt / inertia[i]);
            }
            *x += *v * dt;
        });
}

/// Second half: half kick with the new forces.
pub(crate) fn post_force(p: &mut Particles, dt: Real) {
    let Particles {
        velocity,
        angular_velocity,
        force,
        torque,
        mass,
        inertia,
        fixed,
        ..
    } = p;
    velocity
        .par_iter_mut()
        .zip(angular_velocity.par_iter_mut())
        .enumerate()
        .with_min_len(LIGHT_MIN_LEN)
        .for_each(|(i, (v, w))| {
            if !fixed[i] {
                *v += force[i] * (0.5 * dt / mass[i]);
                *w += torque[i] * (0.5 * dt / inertia[i]);
            }
        });
}
