//! Force evaluation of one step: contacts and bonds into per-item buffers, then a
//! gather per particle in fixed order with the walls, body and external forces.

use rayon::prelude::*;

use crate::bond::{BondModel, BreakMode, BreakRecord};
use crate::contact::{BondInput, Coefficients, ContactInput, bond_force, hertz_mindlin};
use crate::math::{Real, Vec3};
use crate::system::{DemSystem, NO_BOND, PairOut};

/// Linear-dashpot damping ratio for restitution `e`: `β = −ln e / √(π² + ln² e)`.
pub(crate) fn damping_ratio(e: Real) -> Real {
    if e >= 1.0 {
        return 0.0;
    }
    let l = e.ln();
    -l / (std::f64::consts::PI.powi(2) + l * l).sqrt()
}

/// One contact or bond of a snapshot, for network analysis and output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactRecord {
    /// First particle id.
    pub i: u64,
    /// Second particle id.
    pub j: u64,
    /// Normal force magnitude (N): compressive for contacts, |tension or compression| for bonds.
    pub normal_force: Real,
    /// Tangential force magnitude (N).
    pub tangential_force: Real,
    /// Whether an intact bond joins the pair.
    pub bonded: bool,
}

impl DemSystem {
    pub(crate) fn compute_forces(&mut self) {
        let dt = self.params.dt;
        let p = &self.particles;
        let (first, second) = (&self.neighbors.first, &self.neighbors.second);
        let coef = &self.pair_coef;
        let bonds = &self.bonds;
        // An intact bond replaces its pair's contact, or (parallel bonds) acts beside it.
        let replaces = self.params.bond_model == BondModel::Contact;
        // 1. Contacts.
        let mut rolling_out = std::mem::take(&mut self.pair_rolling);
        let pair_bond = &self.pair_bond;
        // One listed pair (its ends, bond, constants): fills `out`, updates the spring,
        // returns the rolling torque.
        let contact = |(i, j, b, k): (u32, u32, u32, &Coefficients),
                       out: &mut PairOut,
                       spring: &mut Vec3|
         -> Vec3 {
            let (i, j) = (i as usize, j as usize);
            if replaces && b != NO_BOND && bonds[b as usize].intact {
                *out = PairOut::default();
                *spring = Vec3::zeros();
                return Vec3::zeros();
            }
            let d = p.position[j] - p.position[i];
            let (ri, rj) = (p.radius[i], p.radius[j]);
            let reach = ri + rj;
            let d2 = d.norm_squared();
            // Most listed pairs within the skin do not touch: no root for them.
            if d2 >= reach * reach || d2 == 0.0 {
                *out = PairOut::default();
                *spring = Vec3::zeros();
                return Vec3::zeros();
            }
            let dist = d2.sqrt();
            let overlap = reach - dist;
            let n = d * (1.0 / dist);
            let vi = p.velocity[i] + p.angular_velocity[i].cross(&(n * ri));
            let vj = p.velocity[j] + p.angular_velocity[j].cross(&(-n * rj));
            let input = ContactInput {
                normal: n,
                overlap,
                relative_velocity: vj - vi,
                relative_spin: p.angular_velocity[j] - p.angular_velocity[i],
                dt,
            };
            let c = hertz_mindlin(k, &input, spring);
            out.force = c.force;
            out.arm = n.cross(&c.tangential);
            c.rolling_torque
        };
        let pairs = || {
            first
                .par_iter()
                .zip(second.par_iter())
                .zip(pair_bond.par_iter())
                .zip(coef.par_iter())
                .map(|(((&i, &j), &b), k)| (i, j, b, k))
        };
        if rolling_out.is_empty() {
            pairs()
                .zip(self.pair_out.par_iter_mut())
                .zip(self.springs.par_iter_mut())
                .for_each(|((pair, out), spring)| {
                    contact(pair, out, spring);
                });
        } else {
            pairs()
                .zip(self.pair_out.par_iter_mut())
                .zip(self.springs.par_iter_mut())
                .zip(rolling_out.par_iter_mut())
                .for_each(|(((pair, out), spring), roll)| *roll = contact(pair, out, spring));
        }

        // 2. Bonds.
        let index = &self.bond_index;
        self.bonds
            .par_iter_mut()
            .zip(self.bond_out.par_iter_mut())
            .enumerate()
            .for_each(|(k, (b, out))| {
                *out = PairOut::default();
                let [i, j] = index[k];
                if !b.intact || i == u32::MAX {
                    return;
                }
                let (i, j) = (i as usize, j as usize);
                let d = p.position[j] - p.position[i];
                let dist = d.norm();
                let n = d / dist;
                let (ri, rj) = (p.radius[i], p.radius[j]);
                let vi = p.velocity[i] + p.angular_velocity[i].cross(&(n * ri));
                let vj = p.velocity[j] + p.angular_velocity[j].cross(&(-n * rj));
                let input = BondInput {
                    normal: n,
                    distance: dist,
                    relative_velocity: vj - vi,
                    dt,
                };
                let force = bond_force(b, &input);
                let ft = force - n * force.dot(&n);
                out.force = force;
                out.arm = n.cross(&ft);
            });
        // Failures, checked after the forces of this step (the bond acted this step).
        for k in 0..self.bonds.len() {
            let b = &mut self.bonds[k];
            if !b.intact {
                continue;
            }
            let mode = if b.normal_force >= b.max_tension {
                Some(BreakMode::Tension)
            } else if b.shear_force >= b.max_shear {
                Some(BreakMode::Shear)
            } else {
                None
            };
            if let Some(mode) = mode {
                b.intact = false;
                let [i, j] = self.bond_index[k];
                let pos = 0.5 * (p.position[i as usize] + p.position[j as usize]);
                self.breaks.push(BreakRecord {
                    time: self.time + dt,
                    i: b.i,
                    j: b.j,
                    position: pos,
                    mode,
                    normal_force: b.normal_force,
                    shear_force: b.shear_force,
                });
            }
        }

        // 3. Gather per particle, with walls, body and external forces.
        let nw = self.walls.len().max(1);
        let walls = &self.walls;
        let wall_table = &self.wall_table;
        let g = self.params.gravity;
        let rho_f = self.params.fluid_density;
        let gamma = self.params.local_damping;
        let (pairs, inc_s, inc) = (&self.pair_out, &self.incidence_start, &self.incidence);
        let rolling = &rolling_out;
        let (bout, binc_s, binc) = (
            &self.bond_out,
            &self.bond_incidence_start,
            &self.bond_incidence,
        );
        let Self {
            particles,
            wall_springs,
            wall_out,
            wall_touch,
            wall_near,
            materials,
            ..
        } = self;
        let wall_near = &*wall_near;
        let nmat = materials.len();
        let materials = &*materials;
        let crate::particles::Particles {
            position,
            velocity,
            angular_velocity,
            radius,
            mass,
            material,
            force,
            torque,
            external_force,
            external_torque,
            ..
        } = particles;
        let (position, velocity, angular_velocity, radius, mass, material) = (
            &*position,
            &*velocity,
            &*angular_velocity,
            &*radius,
            &*mass,
            &*material,
        );
        force
            .par_iter_mut()
            .zip(torque.par_iter_mut())
            .zip(wall_springs.par_chunks_mut(nw))
            .zip(wall_out.par_chunks_mut(nw))
            .zip(wall_touch.par_iter_mut())
            .enumerate()
            .for_each(|(i, ((((fo, to), springs), wout), touch))| {
                let m = mass[i];
                let rho_s = materials[material[i] as usize].density;
                let mut f = external_force[i] + g * (m * (1.0 - rho_f / rho_s));
                let mut t = external_torque[i];
                let own = &inc[inc_s[i] as usize..inc_s[i + 1] as usize];
                gather(own, pairs, radius[i], &mut f, &mut t);
                if !rolling.is_empty() {
                    for &e in own {
                        let roll = rolling[(e >> 1) as usize];
                        if e & 1 == 0 { t -= roll } else { t += roll }
                    }
                }
                gather(
                    &binc[binc_s[i] as usize..binc_s[i + 1] as usize],
                    bout,
                    radius[i],
                    &mut f,
                    &mut t,
                );
                let x = position[i];
                let r = radius[i];
                // Bit w of `touch`: the particle touched wall w in the last step, so its
                // spring and output row hold data; other rows are zero and not read.
                let was = *touch;
                let mut now = 0u8;
                let candidates = wall_near[i] | was;
                for (w, wall) in walls.iter().enumerate() {
                    if candidates & (1 << w) == 0 {
                        continue;
                    }
                    // The plane, or over a hole its rim.
                    let (n, overlap) = wall.contact(&x, r);
                    if overlap <= 0.0 {
                        if was & (1 << w) != 0 {
                            springs[w] = Vec3::zeros();
                            wout[w] = (Vec3::zeros(), 0.0);
                        }
                        continue;
                    }
                    now |= 1 << w;
                    let vc = velocity[i] + angular_velocity[i].cross(&(-n * r)) - wall.velocity;
                    let k = Coefficients::new(&wall_table[w * nmat + material[i] as usize], r, m);
                    let input = ContactInput {
                        normal: n,
                        overlap,
                        relative_velocity: vc,
                        relative_spin: angular_velocity[i],
                        dt,
                    };
                    let c = hertz_mindlin(&k, &input, &mut springs[w]);
                    f += c.force;
                    t += (-n * r).cross(&c.tangential) + c.rolling_torque;
                    wout[w] = (-c.force, 1.5 * k.kn * overlap.sqrt());
                }
                *touch = now;
                if gamma > 0.0 {
                    for d in 0..3 {
                        f[d] -= gamma * f[d].abs() * velocity[i][d].signum();
                        t[d] -= gamma * t[d].abs() * angular_velocity[i][d].signum();
                    }
                }
                *fo = f;
                *to = t;
            });
        self.pair_rolling = rolling_out;
        // Wall totals, in particle order, over the particles touching a wall.
        let mut totals = [(Vec3::zeros(), 0.0); 8];
        for (i, &touch) in self.wall_touch.iter().enumerate() {
            if touch != 0 {
                for (w, t) in totals.iter_mut().enumerate().take(self.walls.len()) {
                    if touch & (1 << w) != 0 {
                        let (fi, ki) = self.wall_out[i * nw + w];
                        t.0 += fi;
                        t.1 += ki;
                    }
                }
            }
        }
        for (wall, t) in self.walls.iter_mut().zip(totals) {
            wall.force = t.0;
            wall.stiffness = t.1;
        }
    }

    pub(crate) fn update_servos(&mut self) {
        let dt = self.params.dt;
        for w in &mut self.walls {
            if let Some(s) = w.servo {
                let err = s.target_stress - w.stress();
                let speed = if w.stiffness > 0.0 {
                    s.relaxation * w.area.unwrap_or(0.0) * err / (w.stiffness * dt)
                } else {
                    Real::INFINITY * err.signum()
                };
                w.velocity = w.normal * speed.clamp(-s.max_speed, s.max_speed);
            }
        }
    }

    /// The neighbour pairs that interact by Hertz contact (without an intact bond, or
    /// every pair with parallel bonds), with their overlap `r_i + r_j − |x_j − x_i|`
    /// (negative when apart).
    fn unbonded_pairs(&self) -> impl Iterator<Item = (usize, usize, Real)> + '_ {
        let p = &self.particles;
        let replaces = self.params.bond_model == BondModel::Contact;
        (0..self.neighbors.first.len()).filter_map(move |k| {
            let b = self.pair_bond[k];
            if replaces && b != NO_BOND && self.bonds[b as usize].intact {
                return None;
            }
            let (i, j) = (
                self.neighbors.first[k] as usize,
                self.neighbors.second[k] as usize,
            );
            Some((
                i,
                j,
                ri_rj(p, i, j) - (p.position[j] - p.position[i]).norm(),
            ))
        })
    }

    /// The largest overlap of a sphere with a sphere (unbonded pairs) or with a wall
    /// (its plane, or over its hole its rim), from the current positions (m); 0 when
    /// nothing touches.
    pub fn max_overlap(&self) -> Real {
        let p = &self.particles;
        let mut most: Real = 0.0;
        for (_, _, d) in self.unbonded_pairs() {
            most = most.max(d);
        }
        for wall in &self.walls {
            for i in 0..p.len() {
                most = most.max(wall.contact(&p.position[i], p.radius[i]).1);
            }
        }
        most
    }

    /// The largest overlap relative to the smaller radius of the pair (unbonded pairs),
    /// or to the sphere's radius against a wall it is in front of (or against the rim
    /// of the wall's hole): `(δ / r, particle id, what it overlaps)`; `None` when
    /// nothing touches.
    pub fn worst_overlap(&self) -> Option<(Real, u64, Touching)> {
        let p = &self.particles;
        let mut worst: Option<(Real, u64, Touching)> = None;
        let mut see = |ratio: Real, id: u64, with: Touching| {
            if ratio > 0.0 && worst.is_none_or(|(w, _, _)| ratio > w) {
                worst = Some((ratio, id, with));
            }
        };
        for (i, j, d) in self.unbonded_pairs() {
            see(
                d / p.radius[i].min(p.radius[j]),
                p.id[i],
                Touching::Particle(p.id[j]),
            );
        }
        for (k, wall) in self.walls.iter().enumerate() {
            for i in 0..p.len() {
                let x = &p.position[i];
                if wall.distance(x) >= 0.0 || wall.in_hole(x) {
                    see(
                        wall.contact(x, p.radius[i]).1 / p.radius[i],
                        p.id[i],
                        Touching::Wall(k),
                    );
                }
            }
        }
        worst
    }

    /// A particle whose centre is behind a wall's plane outside the wall's hole — it
    /// left the domain other than through an outlet: `(particle id, wall index)`.
    pub fn escaped(&self) -> Option<(u64, usize)> {
        let p = &self.particles;
        self.walls.iter().enumerate().find_map(|(k, wall)| {
            (0..p.len())
                .find(|&i| wall.distance(&p.position[i]) < 0.0 && !wall.in_hole(&p.position[i]))
                .map(|i| (p.id[i], k))
        })
    }

    /// Elastic energy stored in contacts (Hertz `2/5 k_n δ^{5/2}`) and bonds (J);
    /// tangential springs are not counted.
    pub fn potential_energy(&self) -> Real {
        let p = &self.particles;
        let nm = self.materials.len();
        let mut e = 0.0;
        for (i, j, d) in self.unbonded_pairs() {
            if d > 0.0 {
                let r_star = p.radius[i] * p.radius[j] / (p.radius[i] + p.radius[j]);
                let kn = 4.0 / 3.0
                    * self.pair_table[p.material[i] as usize * nm + p.material[j] as usize].e_star
                    * r_star.sqrt();
                e += 0.4 * kn * d.powf(2.5);
            }
        }
        for (w, wall) in self.walls.iter().enumerate() {
            for i in 0..p.len() {
                let d = wall.contact(&p.position[i], p.radius[i]).1;
                if d > 0.0 {
                    let kn = 4.0 / 3.0
                        * self.wall_table[w * nm + p.material[i] as usize].e_star
                        * p.radius[i].sqrt();
                    e += 0.4 * kn * d.powf(2.5);
                }
            }
        }
        for b in self.bonds.iter().filter(|b| b.intact) {
            if let (Some(i), Some(j)) = (p.index_of(b.i), p.index_of(b.j)) {
                let s = (p.position[j] - p.position[i]).norm() - b.rest_length;
                e += 0.5 * b.kn * s * s + 0.5 * b.ks * b.shear.norm_squared();
            }
        }
        e
    }

    /// Kinetic plus elastic energy (J).
    pub fn total_energy(&self) -> Real {
        self.particles.kinetic_energy() + self.potential_energy()
    }

    /// Every force-carrying contact and every intact bond of the current state.
    pub fn contacts(&self) -> Vec<ContactRecord> {
        let p = &self.particles;
        let mut out = Vec::new();
        for k in 0..self.neighbors.first.len() {
            let (i, j) = (
                self.neighbors.first[k] as usize,
                self.neighbors.second[k] as usize,
            );
            let b = self.pair_bond[k];
            let o = &self.pair_out[k];
            let bonded = b != NO_BOND && self.bonds[b as usize].intact;
            let (fnorm, ft) = if bonded {
                // The bond's force, with a parallel bond's contact beside it (its
                // output is zero when the bond replaces the contact).
                let f = self.bond_out[b as usize].force + o.force;
                let n = (p.position[j] - p.position[i]).normalize();
                let fn_ = f.dot(&n);
                (fn_.abs(), (f - n * fn_).norm())
            } else {
                let n = (p.position[j] - p.position[i]).normalize();
                let fn_ = o.force.dot(&n);
                (fn_, (o.force - n * fn_).norm())
            };
            if bonded || fnorm > 0.0 {
                out.push(ContactRecord {
                    i: p.id[i],
                    j: p.id[j],
                    normal_force: fnorm,
                    tangential_force: ft,
                    bonded,
                });
            }
        }
        out
    }
}

/// Adds the share of a particle of radius `r` in the items it joins (`item << 1 |
/// side` entries): the force (opposite on the first side) and the torque `−r · arm`.
#[inline(always)]
fn gather(entries: &[u32], items: &[PairOut], r: Real, f: &mut Vec3, t: &mut Vec3) {
    for &e in entries {
        let o = &items[(e >> 1) as usize];
        if e & 1 == 0 {
            *f -= o.force;
        } else {
            *f += o.force;
        }
        *t -= o.arm * r;
    }
}

fn ri_rj(p: &crate::particles::Particles, i: usize, j: usize) -> Real {
    p.radius[i] + p.radius[j]
}

/// What a sphere overlaps ([`DemSystem::worst_overlap`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Touching {
    /// Another sphere, by id.
    Particle(u64),
    /// A wall, by index.
    Wall(usize),
}
