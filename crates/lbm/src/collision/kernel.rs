//! The fused two-rate collision of one bundle of cells, with Guo forcing (Guo et al. 2002).
//!
//! For each opposite pair `(a, ā)` with `f^± = (f_a ± f_ā)/2`:
//! `f_a* = f_a − ω⁺(f⁺ − e⁺) − ω⁻(f⁻ − e⁻) + (1 − ω⁺/2) S⁺ + (1 − ω⁻/2) S⁻`, where
//! `e⁺ = w ρ (1 + (c·u)²/(2c_s⁴) − u²/(2c_s²))`, `e⁻ = w ρ (c·u)/c_s²` are the parts of the
//! second-order equilibrium (Eq. 7), and Guo's source splits into
//! `S⁺ = w [(c·u)(c·F)/c_s⁴ − (u·F)/c_s²]`, `S⁻ = w (c·F)/c_s²`.
//! The velocity is `u = (Σ f c + F/2)/ρ` (Eqs. 8–9 with the half-force shift).

use crate::Real;
use crate::collision::Rates;
use crate::lanes::Lanes;
use crate::lattice::Q;

/// Where a collision reads its pre-collision populations and writes the
/// post-collision ones: `get(a)` returns `f_a`, `set(a, v)` stores `f*_a`. The kernel
/// reads both members of a pair before it writes either.
pub(crate) trait Pops<const N: usize> {
    /// Pre-collision `f_a`.
    fn get(&self, a: usize) -> Lanes<N>;
    /// Stores post-collision `f*_a`.
    fn set(&mut self, a: usize, v: Lanes<N>);
}

impl<const N: usize> Pops<N> for [Lanes<N>; Q] {
    #[inline(always)]
    fn get(&self, a: usize) -> Lanes<N> {
        self[a]
    }
    #[inline(always)]
    fn set(&mut self, a: usize, v: Lanes<N>) {
        self[a] = v;
    }
}

/// Density and velocity of a bundle of cells, as used in its collision.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Moments<const N: usize> {
    pub rho: Lanes<N>,
    pub u: [Lanes<N>; 3],
}

/// Density and velocity (with Guo's half-force shift when `FORCED`) of the
/// pre-collision populations `f`, summed pair by pair in a fixed order.
#[inline(always)]
fn moments<const N: usize, const FORCED: bool>(f: &impl Pops<N>, force: [Real; 3]) -> Moments<N> {
    let mut s = [Lanes::<N>::splat(0.0); 9];
    let mut d = [Lanes::<N>::splat(0.0); 9];
    for k in 0..9 {
        let (fp, fm) = (f.get(2 * k + 1), f.get(2 * k + 2));
        s[k] = fp + fm;
        d[k] = fp - fm;
    }
    // Pairs: 0 (1,0,0) 1 (0,1,0) 2 (0,0,1) 3 (1,1,0) 4 (1,-1,0) 5 (1,0,1) 6 (1,0,-1)
    // 7 (0,1,1) 8 (0,1,-1) — the order of `lattice::C`.
    let rho = f.get(0) + (((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7])) + s[8]);
    let mut jx = (d[0] + d[3]) + (d[4] + d[5]) + d[6];
    let mut jy = (d[1] + d[3]) - d[4] + (d[7] + d[8]);
    let mut jz = (d[2] + d[5]) - d[6] + (d[7] - d[8]);
    if FORCED {
        jx = jx + 0.5 * force[0];
        jy = jy + 0.5 * force[1];
        jz = jz + 0.5 * force[2];
    }
    let inv_rho = rho.recip();
    Moments {
        rho,
        u: [jx * inv_rho, jy * inv_rho, jz * inv_rho],
    }
}

/// Collides `f` (pre-collision populations of `N` cells) in place and returns the
/// moments used. `FORCED` selects the Guo source with the uniform body force `force`;
/// `FUSED` uses fused multiply-adds (only in code compiled with `fma`).
///
/// Per pair, with `s = f_a + f_ā`, `d = f_a − f_ā`:
/// `A = ω⁺ (e⁺ − s/2) + (1 − ω⁺/2) S⁺`, `B = ω⁻ (e⁻ − d/2) + (1 − ω⁻/2) S⁻`,
/// `f_a* = f_a + A + B`, `f_ā* = f_ā + A − B`.
///
/// The populations are read and written through `f` ([`Pops`]) in two passes: the
/// moments from all 19, then pair by pair (read both, write both), so that few values
/// are live at once and `f` may be the lattice itself.
#[inline(always)]
pub(crate) fn collide<const N: usize, const FORCED: bool, const FUSED: bool>(
    f: &mut impl Pops<N>,
    rates: &Rates,
    force: [Real; 3],
) -> Moments<N> {
    type L<const M: usize> = Lanes<M>;
    let f0 = f.get(0);
    let Moments {
        rho,
        u: [ux, uy, uz],
    } = moments::<N, FORCED>(f, force);
    let usq = ux.mul_add::<FUSED>(ux, uy.mul_add::<FUSED>(uy, uz * uz));
    let base = usq.mul_add::<FUSED>(L::splat(-1.5), L::splat(1.0));
    let op = rates.omega_plus;
    let om = rates.omega_minus;
    let ap = rates.force_plus;
    let am = rates.force_minus;
    let (fx, fy, fz) = (force[0], force[1], force[2]);
    let uf = if FORCED {
        ux.mul_add::<FUSED>(L::splat(fx), uy.mul_add::<FUSED>(L::splat(fy), uz * fz))
    } else {
        L::splat(0.0)
    };

    // Rest population: f0* = f0 − ω⁺ (f0 − e0) + (1 − ω⁺/2) S0, S0 = −u·F.
    let e0 = rho * base * (1.0 / 3.0);
    let mut r0 = (f0 - e0).mul_add::<FUSED>(L::splat(-op), f0);
    if FORCED {
        r0 = uf.mul_add::<FUSED>(L::splat(-ap), r0);
    }
    f.set(0, r0);

    let half_op = L::splat(-0.5 * op);
    let half_om = L::splat(-0.5 * om);
    let ka_axis = rho * (op / 18.0);
    let ka_diag = rho * (op / 36.0);
    let kb_axis = rho * (3.0 * om / 18.0);
    let kb_diag = rho * (3.0 * om / 36.0);
    // Symmetric forcing constant per class: (1 − ω⁺/2) · 3 w (u·F).
    let (c2_axis, c2_diag) = if FORCED {
        (uf * (ap * 3.0 / 18.0), uf * (ap * 3.0 / 36.0))
    } else {
        (L::splat(0.0), L::splat(0.0))
    };
    macro_rules! pair {
        ($k:literal, $ka:expr, $kb:expr, $c2:expr, $w:expr, $cu:expr, $cf:expr) => {{
            let cu = $cu;
            let fp = f.get(2 * $k + 1);
            let fm = f.get(2 * $k + 2);
            let t = (cu * cu).mul_add::<FUSED>(L::splat(4.5), base);
            let mut a = $ka.mul_add::<FUSED>(t, (fp + fm) * half_op);
            let mut b = $kb.mul_add::<FUSED>(cu, (fp - fm) * half_om);
            if FORCED {
                let cf: Real = $cf;
                a = cu.mul_add::<FUSED>(L::splat(9.0 * $w * ap * cf), a) - $c2;
                b = b + 3.0 * $w * am * cf;
            }
            f.set(2 * $k + 1, (fp + a) + b);
            f.set(2 * $k + 2, (fm + a) - b);
        }};
    }
    pair!(0, ka_axis, kb_axis, c2_axis, 1.0 / 18.0, ux, fx);
    pair!(1, ka_axis, kb_axis, c2_axis, 1.0 / 18.0, uy, fy);
    pair!(2, ka_axis, kb_axis, c2_axis, 1.0 / 18.0, uz, fz);
    pair!(3, ka_diag, kb_diag, c2_diag, 1.0 / 36.0, ux + uy, fx + fy);
    pair!(4, ka_diag, kb_diag, c2_diag, 1.0 / 36.0, ux - uy, fx - fy);
    pair!(5, ka_diag, kb_diag, c2_diag, 1.0 / 36.0, ux + uz, fx + fz);
    pair!(6, ka_diag, kb_diag, c2_diag, 1.0 / 36.0, ux - uz, fx - fz);
    pair!(7, ka_diag, kb_diag, c2_diag, 1.0 / 36.0, uy + uz, fy + fz);
    pair!(8, ka_diag, kb_diag, c2_diag, 1.0 / 36.0, uy - uz, fy - fz);

    Moments {
        rho,
        u: [ux, uy, uz],
    }
}

/// The partially saturated collision (PSM, Eqs. 21–23) of one bundle of cells:
/// `f_a* = f_a + (1 − B) Δ_a + B Ω_a^s` with `Δ_a` the change [`collide`] makes and
/// `Ω_a^s = f_ā − f_a + f_a^eq(ρ, v) − f_ā^eq(ρ, u)`. Per pair, with the notation of
/// [`collide`], `Ω^s_{a,ā} = P ± M`, `P = e⁺(v) − e⁺(u)`, `M = e⁻(v) + e⁻(u) − d`
/// (`d = f_a − f_ā`), so `A' = (1 − B) A + B P` and `B' = (1 − B) B_Δ + B M`.
///
/// In the arithmetic: `A` and `B_Δ` as in [`collide`]; `P = ρ w (4.5 (c·v − c·u)(c·v +
/// c·u) + β_v − β_u)` with `β = 1 − 1.5 |·|²`; `M = 3 ρ w (c·v + c·u) − d`; then
/// `A' = A + B (P − A)`, `B' = B_Δ + B (M − B_Δ)`.
///
/// Returns the moments and the momentum the solid term gave the fluid,
/// `B Σ_a Ω_a^s e_a = B Σ_pairs 2 M c`. Reads each pair before it writes it, as
/// [`collide`], so `f` may be the lattice itself.
#[inline(always)]
pub(crate) fn collide_psm<const N: usize, const FORCED: bool, const FUSED: bool>(
    f: &mut impl Pops<N>,
    rates: &Rates,
    force: [Real; 3],
    weight: Lanes<N>,
    v: [Lanes<N>; 3],
) -> (Moments<N>, [Lanes<N>; 3]) {
    type L<const M: usize> = Lanes<M>;
    let f0 = f.get(0);
    let Moments {
        rho,
        u: [ux, uy, uz],
    } = moments::<N, FORCED>(f, force);
    let [vx, vy, vz] = v;
    let usq = ux.mul_add::<FUSED>(ux, uy.mul_add::<FUSED>(uy, uz * uz));
    let vsq = vx.mul_add::<FUSED>(vx, vy.mul_add::<FUSED>(vy, vz * vz));
    let base_u = usq.mul_add::<FUSED>(L::splat(-1.5), L::splat(1.0));
    // β_v − β_u.
    let dbase = (vsq - usq) * (-1.5);
    let (op, om, ap, am) = (
        rates.omega_plus,
        rates.omega_minus,
        rates.force_plus,
        rates.force_minus,
    );
    let (fx, fy, fz) = (force[0], force[1], force[2]);
    let uf = if FORCED {
        ux.mul_add::<FUSED>(L::splat(fx), uy.mul_add::<FUSED>(L::splat(fy), uz * fz))
    } else {
        L::splat(0.0)
    };

    // Rest population: Δ0 = −ω⁺ (f0 − e0) − (1 − ω⁺/2) u·F, Ω0 = e0(v) − e0(u).
    let e0u = rho * base_u * (1.0 / 3.0);
    let mut d0 = (f0 - e0u) * (-op);
    if FORCED {
        d0 = uf.mul_add::<FUSED>(L::splat(-ap), d0);
    }
    let p0 = rho * dbase * (1.0 / 3.0);
    f.set(0, f0 + (p0 - d0).mul_add::<FUSED>(weight, d0));

    let half_op = L::splat(-0.5 * op);
    let half_om = L::splat(0.5 * om);
    // Per class (axis w = 1/18, diagonal 1/36): ρ ω⁺ w, 3 ρ ω⁻ w, 4.5 ρ w, ρ w (β_v −
    // β_u), 3 ρ w.
    let class = |w: Real| {
        (
            rho * (op * w),
            rho * (3.0 * om * w),
            rho * (4.5 * w),
            rho * dbase * w,
            rho * (3.0 * w),
        )
    };
    let (axis, diag) = (class(1.0 / 18.0), class(1.0 / 36.0));
    let (c2_axis, c2_diag) = if FORCED {
        (uf * (ap * 3.0 / 18.0), uf * (ap * 3.0 / 36.0))
    } else {
        (L::splat(0.0), L::splat(0.0))
    };
    // Σ_pairs B M c, doubled at the end.
    let mut ex = [L::<N>::splat(0.0); 3];
    macro_rules! pair {
        ($k:literal, $class:expr, $c2:expr, $w:expr, $cu:expr, $cv:expr, $cf:expr, [$cx:expr, $cy:expr, $cz:expr]) => {{
            let (ka, kb, kp, kd, km) = $class;
            let (cu, cv) = ($cu, $cv);
            let fp = f.get(2 * $k + 1);
            let fm = f.get(2 * $k + 2);
            let t = (cu * cu).mul_add::<FUSED>(L::splat(4.5), base_u);
            // −d = f_ā − f_a.
            let nd = fm - fp;
            let mut a = ka.mul_add::<FUSED>(t, (fp + fm) * half_op);
            let mut b = kb.mul_add::<FUSED>(cu, nd * half_om);
            if FORCED {
                let cf: Real = $cf;
                a = cu.mul_add::<FUSED>(L::splat(9.0 * $w * ap * cf), a) - $c2;
                b = b + 3.0 * $w * am * cf;
            }
            let s = cv + cu;
            let p = kp.mul_add::<FUSED>((cv - cu) * s, kd);
            let m = km.mul_add::<FUSED>(s, nd);
            let a2 = (p - a).mul_add::<FUSED>(weight, a);
            let b2 = (m - b).mul_add::<FUSED>(weight, b);
            f.set(2 * $k + 1, (fp + a2) + b2);
            f.set(2 * $k + 2, (fm + a2) - b2);
            let wm = weight * m;
            let c: [Real; 3] = [$cx, $cy, $cz];
            for dd in 0..3 {
                if c[dd] > 0.0 {
                    ex[dd] = ex[dd] + wm;
                } else if c[dd] < 0.0 {
                    ex[dd] = ex[dd] - wm;
                }
            }
        }};
    }
    const AX: Real = 1.0 / 18.0;
    const DG: Real = 1.0 / 36.0;
    pair!(0, axis, c2_axis, AX, ux, vx, fx, [1.0, 0.0, 0.0]);
    pair!(1, axis, c2_axis, AX, uy, vy, fy, [0.0, 1.0, 0.0]);
    pair!(2, axis, c2_axis, AX, uz, vz, fz, [0.0, 0.0, 1.0]);
    pair!(
        3,
        diag,
        c2_diag,
        DG,
        ux + uy,
        vx + vy,
        fx + fy,
        [1.0, 1.0, 0.0]
    );
    pair!(
        4,
        diag,
        c2_diag,
        DG,
        ux - uy,
        vx - vy,
        fx - fy,
        [1.0, -1.0, 0.0]
    );
    pair!(
        5,
        diag,
        c2_diag,
        DG,
        ux + uz,
        vx + vz,
        fx + fz,
        [1.0, 0.0, 1.0]
    );
    pair!(
        6,
        diag,
        c2_diag,
        DG,
        ux - uz,
        vx - vz,
        fx - fz,
        [1.0, 0.0, -1.0]
    );
    pair!(
        7,
        diag,
        c2_diag,
        DG,
        uy + uz,
        vy + vz,
        fy + fz,
        [0.0, 1.0, 1.0]
    );
    pair!(
        8,
        diag,
        c2_diag,
        DG,
        uy - uz,
        vy - vz,
        fy - fz,
        [0.0, 1.0, -1.0]
    );
    (
        Moments {
            rho,
            u: [ux, uy, uz],
        },
        ex.map(|e| e * 2.0),
    )
}
