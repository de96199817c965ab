//! The outlet: particles whose centre crosses a wall inside its hole leave the system,
//! and their id, mass, place and velocity are recorded.

use crate::system::{DemSystem, RemovalRecord};

impl DemSystem {
    /// Removes the particles that crossed a wall inside its hole (the last particle takes
    /// each one's index, and the per-particle wall rows follow).
    pub(crate) fn remove_through_holes(&mut self) {
        let nw = self.walls.len().max(1);
        let mut i = 0;
        while i < self.particles.len() {
            let x = self.particles.position[i];
            let gone = self
                .walls
                .iter()
                .any(|w| w.hole.is_some() && w.distance(&x) < 0.0 && w.in_hole(&x));
            if gone {
                let p = &self.particles;
                self.removed.push(RemovalRecord {
                    time: self.time,
                    id: p.id[i],
                    mass: p.mass[i],
                    position: x,
                    velocity: p.velocity[i],
                });
                self.particles.swap_remove(i);
                // Keep the per-particle wall rows aligned with the particles.
                let last = self.particles.len();
                for w in 0..nw {
                    self.wall_springs.swap(i * nw + w, last * nw + w);
                }
                for w in 0..nw {
                    self.wall_out.swap(i * nw + w, last * nw + w);
                }
                self.wall_touch.swap(i, last);
                self.wall_near.swap(i, last);
                self.wall_springs.truncate(last * nw);
                self.wall_out.truncate(last * nw);
                self.wall_touch.truncate(last);
                self.wall_near.truncate(last);
                self.dirty = true;
            } else {
                i += 1;
            }
        }
    }
}
