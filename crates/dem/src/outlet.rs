//! The outlet: particles whose centre crosses a wall inside its hole leave the system,
//! and their id, mass, radius, place and velocity are recorded. Walls can be taken
//! away (a sample's face set free).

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
                    radius: p.radius[i],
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

impl DemSystem {
    /// Takes wall `k` away (its contacts end; the other walls keep their springs and
    /// their order, shifted down by one). Returns the wall.
    ///
    /// # Panics
    /// If there is no wall `k`.
    pub fn remove_wall(&mut self, k: usize) -> crate::wall::Wall {
        let nw = self.walls.len();
        assert!(k < nw, "no wall {k} of {nw}");
        let n = self.particles.len();
        fn keep<T: Copy>(rows: &mut Vec<T>, n: usize, width: usize, k: usize) {
            *rows = (0..n)
                .flat_map(|i| {
                    (0..width)
                        .filter(move |&w| w != k)
                        .map(move |w| i * width + w)
                })
                .map(|r| rows[r])
                .collect();
        }
        let nwk = nw.max(1);
        keep(&mut self.wall_springs, n, nwk, k);
        keep(&mut self.wall_out, n, nwk, k);
        if nw == 1 {
            // One row per particle is kept for the empty wall set.
            self.wall_springs = vec![crate::math::Vec3::zeros(); n];
            self.wall_out = vec![(crate::math::Vec3::zeros(), 0.0); n];
        }
        let drop_bit = |m: u8| {
            let low = m & ((1u8 << k) - 1);
            let high = (m >> (k + 1)) << k;
            low | high
        };
        for m in self.wall_touch.iter_mut().chain(self.wall_near.iter_mut()) {
            *m = drop_bit(*m);
        }
        let nm = self.materials.len();
        self.wall_table.drain(k * nm..(k + 1) * nm);
        if k < self.wall_reference.len() {
            self.wall_reference.remove(k);
        }
        self.dirty = true;
        self.walls.remove(k)
    }
}
