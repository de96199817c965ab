//! The bonded system's highest frequency (docs/dem.md, "The bonds' time step"): the
//! largest eigenvalue of the intact bonds' stiffness over the particles' masses and
//! moments of inertia, by Lanczos iteration on the linearised springs.
//!
//! A bond's springs act on the relative displacement of its contact point (the force
//! law of [`crate::contact::bond_force`], linearised at the current positions):
//! `δ = (u_j + r_j n × θ_j) − (u_i − r_i n × θ_i)` for translations `u` and small
//! rotations `θ`, `n` the unit normal from `i` to `j`, so that the energy
//! `½ k_n (δ·n)² + ½ k_s |δ − (δ·n) n|²` gives the stiffness `K` of the whole system.
//! Its largest eigenvalue over the masses, `max ω²` of `M⁻¹ K`, is what the explicit
//! integrator's stability depends on. Gershgorin's bound over the bonds' lone-pair modes
//! (what [`DemSystem::bond_critical_step`] takes) is exact for a lone pair, but in a
//! packing the neighbours of a grain do not all move against it at once: there the bound
//! is 2–2.5× the highest eigenvalue.

use crate::math::{Real, Vec3};
use crate::system::DemSystem;

/// Lanczos steps: the largest Ritz value of a bonded packing is within 10⁻⁴ of 600
/// steps' (asserted in the DEM tests' bonded packing).
const LANCZOS_STEPS: usize = 120;

/// The Ritz value is a lower bound of the highest eigenvalue; it is raised by this
/// fraction before the critical step is taken from it.
pub const RITZ_MARGIN: Real = 0.02;

/// One bond's linearised springs: the particles' indices, the normal, the contact
/// point's arms and the stiffnesses.
struct Link {
    i: usize,
    j: usize,
    n: Vec3,
    ri: Real,
    rj: Real,
    kn: Real,
    ks: Real,
}

/// The mass-scaled stiffness `M^{-1/2} K M^{-1/2}` of the intact bonds, applied to
/// vectors of six values a particle (translation, then rotation).
struct Operator {
    links: Vec<Link>,
    /// `1/√m` and `1/√I` of each particle (0 for a fixed one).
    scale: Vec<(Real, Real)>,
}

impl Operator {
    fn new(sys: &DemSystem) -> Self {
        let p = &sys.particles;
        let scale = (0..p.len())
            .map(|i| {
                if p.fixed[i] {
                    (0.0, 0.0)
                } else {
                    (1.0 / p.mass[i].sqrt(), 1.0 / p.inertia[i].sqrt())
                }
            })
            .collect();
        let links = sys
            .bonds
            .iter()
            .filter(|b| b.intact)
            .filter_map(|b| {
                let (i, j) = (p.index_of(b.i)?, p.index_of(b.j)?);
                let d = p.position[j] - p.position[i];
                let dist = d.norm();
                let [kn, ks, _, _] = sys.bond_springs_of(b, i, j);
                (dist > 0.0).then(|| Link {
                    i,
                    j,
                    n: d / dist,
                    ri: p.radius[i],
                    rj: p.radius[j],
                    kn,
                    ks,
                })
            })
            .collect();
        Self { links, scale }
    }

    fn dofs(&self) -> usize {
        6 * self.scale.len()
    }

    /// `out = A y`.
    fn apply(&self, y: &[Real], out: &mut [Real]) {
        out.fill(0.0);
        let get = |v: &[Real], k: usize, at: usize| {
            Vec3::new(v[6 * k + at], v[6 * k + at + 1], v[6 * k + at + 2])
        };
        for l in &self.links {
            let (si, sj) = (self.scale[l.i], self.scale[l.j]);
            let (ui, ti) = (get(y, l.i, 0) * si.0, get(y, l.i, 3) * si.1);
            let (uj, tj) = (get(y, l.j, 0) * sj.0, get(y, l.j, 3) * sj.1);
            let n = l.n;
            let delta = (uj + n.cross(&tj) * l.rj) - (ui - n.cross(&ti) * l.ri);
            let dn = delta.dot(&n);
            // The springs' pull `g` = ∂E/∂δ; K y is its work-conjugate per particle.
            let g = n * (l.kn * dn) + (delta - n * dn) * l.ks;
            let (ti_out, tj_out) = (n.cross(&g) * l.ri, n.cross(&g) * l.rj);
            for d in 0..3 {
                out[6 * l.i + d] -= g[d] * si.0;
                out[6 * l.j + d] += g[d] * sj.0;
                // δ = … + r_j n × θ_j − … + r_i n × θ_i: ∂δ/∂θ = r [n]×, whose transpose
                // maps g to −r n × g.
                out[6 * l.i + 3 + d] -= ti_out[d] * si.1;
                out[6 * l.j + 3 + d] -= tj_out[d] * sj.1;
            }
        }
    }
}

fn dot(a: &[Real], b: &[Real]) -> Real {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A fixed start vector, the same on every run: a SplitMix64 sequence in (−1, 1).
fn start_vector(n: usize) -> Vec<Real> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    (0..n)
        .map(|_| {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as Real / (1u64 << 52) as Real - 1.0
        })
        .collect()
}

/// The largest eigenvalue of the symmetric tridiagonal matrix with diagonal `a` and
/// off-diagonal `b` (`b[k]` joins `k` and `k + 1`), by bisection on Sturm counts.
fn tridiagonal_max(a: &[Real], b: &[Real]) -> Real {
    let n = a.len();
    let off = |k: usize| if k < b.len() { b[k].abs() } else { 0.0 };
    let mut hi: Real = 0.0;
    let mut lo = Real::INFINITY;
    for k in 0..n {
        let r = off(k) + if k > 0 { off(k - 1) } else { 0.0 };
        hi = hi.max(a[k] + r);
        lo = lo.min(a[k] - r);
    }
    // How many eigenvalues lie below x.
    let below = |x: Real| {
        let mut count = 0;
        let mut d = 1.0;
        for k in 0..n {
            let bb = if k > 0 { b[k - 1] * b[k - 1] } else { 0.0 };
            d = a[k] - x - if k > 0 { bb / d } else { 0.0 };
            if d == 0.0 {
                d = Real::EPSILON * (x.abs() + 1.0);
            }
            if d < 0.0 {
                count += 1;
            }
        }
        count
    };
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if below(mid) == n {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

impl DemSystem {
    /// The bonded system's highest `ω²` (1/s²): the largest Ritz value of `steps`
    /// Lanczos steps on the intact bonds' mass-scaled stiffness, from a fixed start (so
    /// the same on every run). A lower bound of the highest eigenvalue that converges
    /// to it; 0 without bonds.
    pub fn bond_highest_mode_with(&self, steps: usize) -> Real {
        let op = Operator::new(self);
        if op.links.is_empty() {
            return 0.0;
        }
        let n = op.dofs();
        let mut q = start_vector(n);
        for (k, s) in op.scale.iter().enumerate() {
            if s.0 == 0.0 {
                q[6 * k..6 * k + 6].fill(0.0);
            }
        }
        let norm = dot(&q, &q).sqrt();
        if norm == 0.0 {
            return 0.0;
        }
        q.iter_mut().for_each(|v| *v /= norm);
        let mut prev = vec![0.0; n];
        let mut w = vec![0.0; n];
        let (mut alpha, mut beta) = (Vec::new(), Vec::new());
        let mut beta_prev = 0.0;
        for _ in 0..steps.min(n) {
            op.apply(&q, &mut w);
            let a = dot(&w, &q);
            for k in 0..n {
                w[k] -= a * q[k] + beta_prev * prev[k];
            }
            alpha.push(a);
            let b = dot(&w, &w).sqrt();
            if b <= 1e-12 * a.abs().max(Real::MIN_POSITIVE) {
                break;
            }
            beta.push(b);
            std::mem::swap(&mut prev, &mut q);
            for k in 0..n {
                q[k] = w[k] / b;
            }
            beta_prev = b;
        }
        beta.truncate(alpha.len().saturating_sub(1));
        tridiagonal_max(&alpha, &beta)
    }

    /// [`DemSystem::bond_highest_mode_with`] at the default number of steps.
    pub fn bond_highest_mode(&self) -> Real {
        self.bond_highest_mode_with(LANCZOS_STEPS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tridiagonal_maximum_is_found() {
        // [[2, 1], [1, 2]]: 1 and 3.
        assert!((tridiagonal_max(&[2.0, 2.0], &[1.0]) - 3.0).abs() < 1e-12);
        // The 1-D Laplacian of size 10: 2 − 2 cos(kπ/11), k = 10.
        let n = 10;
        let top = 2.0 - 2.0 * (10.0 * std::f64::consts::PI / 11.0).cos();
        let got = tridiagonal_max(&vec![2.0; n], &vec![-1.0; n - 1]);
        assert!((got - top).abs() < 1e-12, "{got} against {top}");
    }
}
