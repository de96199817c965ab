//! Validation of the Shan–Chen two-component model (docs/validation.md, "Two-component
//! flow"): Laplace's law for static drops, the contact angle against Huang et al.
//! (2007), layered co-current flow in a slit against its analytical solution, and mass
//! conservation. Quasi-two-dimensional (one node along z, periodic): the drops are
//! cylinders, Δp = σ / R.

use lbm::shanchen::{Forcing, Relaxation, TwoComponent, TwoComponentParams};

/// The calibrated set: G = 0.9 with majority density 2.04 and dissolved 0.058, the
/// coexisting densities this model reaches across a flat interface at τ = 1 from a
/// total of about 2 (docs/validation.md).
const G: f64 = 0.9;
const HI: f64 = 2.04;
const LO: f64 = 0.058;
/// G of the explicit forcing (its critical G is higher than the velocity shift's).
const EF_G: f64 = 1.5;

/// The densities `[ρ₀, ρ₁]` at signed distance `d` from an interface (component 0 at
/// d < 0), a tanh profile two lattice units wide.
fn profile(d: f64) -> [f64; 2] {
    let phi = 0.5 * (1.0 - (d / 2.0).tanh());
    [LO + (HI - LO) * phi, HI - (HI - LO) * phi]
}

fn params(tau: [f64; 2], g_solid: [f64; 2], acceleration: f64) -> TwoComponentParams {
    TwoComponentParams {
        tau,
        g: G,
        g_solid,
        acceleration: [[acceleration, 0.0, 0.0]; 2],
        forcing: Default::default(),
        relaxation: Default::default(),
    }
}

fn pool(threads: usize) -> std::sync::Arc<rayon::ThreadPool> {
    std::sync::Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap(),
    )
}

/// The phase field of component 0: 0 where it is dissolved, 1 where it is the majority
/// (the order parameter (ρ₀ − ρ₁)/(ρ₀ + ρ₁) scaled between its bulk values).
fn phase(sim: &TwoComponent, i: usize) -> f64 {
    phase_of(sim, i, (HI, LO))
}

/// [`phase`] for the bulk densities `(hi, lo)`.
fn phase_of(sim: &TwoComponent, i: usize, (hi, lo): (f64, f64)) -> f64 {
    let [a, b] = sim.density_at(i);
    if a + b == 0.0 {
        return 0.0;
    }
    let bulk = (hi - lo) / (hi + lo);
    (((a - b) / (a + b) / bulk + 1.0) / 2.0).clamp(0.0, 1.0)
}

/// Least-squares line y = a + b x and its R².
fn fit(x: &[f64], y: &[f64]) -> (f64, f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let syy: f64 = y.iter().map(|b| (b - my).powi(2)).sum();
    let b = sxy / sxx;
    (my - b * mx, b, sxy * sxy / (sxx * syy))
}

#[test]
fn laplace_law_holds_for_four_drops_and_mass_is_conserved() {
    let n = 64;
    let (mut inv_r, mut dp) = (Vec::new(), Vec::new());
    for r0 in [8.0, 11.0, 14.0, 17.0] {
        let c = n as f64 / 2.0;
        let distance = |i: usize| {
            let (x, y) = ((i % n) as f64 + 0.5 - c, ((i / n) % n) as f64 + 0.5 - c);
            (x * x + y * y).sqrt() - r0
        };
        let mut sim = TwoComponent::new(
            [n, n, 1],
            vec![false; n * n],
            params([1.0, 1.0], [0.0; 2], 0.0),
            |i| profile(distance(i)),
        )
        .with_pool(pool(2));
        let m0 = sim.mass();
        let steps = 4000;
        for _ in 0..steps {
            sim.step();
        }
        let m1 = sim.mass();
        // Round-off: the collision conserves each node's mass to an ulp or so a step.
        for s in 0..2 {
            assert!(
                ((m1[s] - m0[s]) / m0[s]).abs() < 1e-15 * steps as f64,
                "component {s}: mass {} → {}",
                m0[s],
                m1[s]
            );
        }
        // The drop's radius from its area (the phase field summed), Δp centre − corner.
        let area: f64 = (0..n * n).map(|i| phase(&sim, i)).sum();
        let r = (area / std::f64::consts::PI).sqrt();
        let centre = sim.index(n / 2, n / 2, 0);
        let p = sim.pressure(centre) - sim.pressure(0);
        // No spurious growth: the largest velocity stays small.
        let umax = (0..n * n)
            .map(|i| {
                let u = sim.velocity(i).1;
                (u[0] * u[0] + u[1] * u[1]).sqrt()
            })
            .fold(0.0, f64::max);
        eprintln!(
            "R₀ = {r0}: R = {r:.3}, Δp = {p:.6e}, σ = Δp R = {:.5}, |u|max = {umax:.2e}",
            p * r
        );
        assert!(umax < 1e-2, "spurious currents {umax}");
        inv_r.push(1.0 / r);
        dp.push(p);
    }
    let (a, sigma, r2) = fit(&inv_r, &dp);
    eprintln!("Laplace: Δp = {a:.3e} + {sigma:.5} / R, R² = {r2:.6}");
    assert!(r2 >= 0.999, "R² = {r2}");
    // Through the origin: σ₀ of the fit Δp = σ₀ / R, and every drop within 3% of it
    // (the smallest drops deviate most: an interface ~3 nodes wide against R = 8).
    let sigma0 = inv_r.iter().zip(&dp).map(|(x, y)| x * y).sum::<f64>()
        / inv_r.iter().map(|x| x * x).sum::<f64>();
    for (x, y) in inv_r.iter().zip(&dp) {
        let off = (y - sigma0 * x) / y;
        eprintln!("R = {:.3}: Δp off σ₀/R by {:+.2}%", 1.0 / x, 100.0 * off);
        assert!(off.abs() < 0.03, "R = {}: {off}", 1.0 / x);
    }
    eprintln!("surface tension σ₀ = {sigma0:.5} (lattice units)");
}

/// Walls (solid rows) at y = 0 and y = ny − 1 of an `nx × ny × 1` lattice.
fn slit(nx: usize, ny: usize) -> Vec<bool> {
    (0..nx * ny)
        .map(|i| i / nx == 0 || i / nx == ny - 1)
        .collect()
}

/// Kåsa's algebraic circle fit: centre and radius.
fn circle(points: &[(f64, f64)]) -> ((f64, f64), f64) {
    // Minimise Σ (x² + y² + D x + E y + F)²: normal equations of (D, E, F).
    let mut m = [[0.0f64; 3]; 3];
    let mut v = [0.0f64; 3];
    for &(x, y) in points {
        let row = [x, y, 1.0];
        let rhs = -(x * x + y * y);
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += row[a] * row[b];
            }
            v[a] += row[a] * rhs;
        }
    }
    // Cramer's rule.
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    let solve = |k: usize| {
        let mut mk = m;
        for a in 0..3 {
            mk[a][k] = v[a];
        }
        det(&mk) / d
    };
    let (dd, ee, ff) = (solve(0), solve(1), solve(2));
    let (cx, cy) = (-dd / 2.0, -ee / 2.0);
    ((cx, cy), (cx * cx + cy * cy - ff).sqrt())
}

/// The contact angle (degrees, through component 0) of a drop of component 0 sitting on
/// the lower wall, with adhesions `g_solid`: from a circle fitted to the interface
/// (phase 0.5, interpolated along rows and columns, away from the wall).
fn contact_angle(g_solid: [f64; 2], r0: f64, steps: u64) -> f64 {
    let (nx, ny) = ((6.5 * r0) as usize, (3.3 * r0) as usize);
    let wall = 0.5; // the halfway wall of the solid row y = 0
    let cx = nx as f64 / 2.0;
    let mut sim = TwoComponent::new(
        [nx, ny, 1],
        slit(nx, ny),
        params([1.0, 1.0], g_solid, 0.0),
        |i| {
            let (x, y) = ((i % nx) as f64 + 0.5 - cx, (i / nx) as f64 + 0.5 - wall);
            profile((x * x + y * y).sqrt() - r0)
        },
    )
    .with_pool(pool(2));
    for _ in 0..steps {
        sim.step();
    }
    let phi = |x: usize, y: usize| phase(&sim, sim.index(x, y, 0));
    let mut pts = Vec::new();
    // Along columns and rows, where the phase crosses ½ (node centres at +½).
    // The interface away from the wall (y ≥ 5: the macroscopic cap, not the wall layer).
    for x in 0..nx {
        for y in 5..ny - 2 {
            let (a, b) = (phi(x, y), phi(x, y + 1));
            if (a - 0.5) * (b - 0.5) < 0.0 {
                pts.push((x as f64 + 0.5, y as f64 + 0.5 + (0.5 - a) / (b - a)));
            }
        }
    }
    for y in 5..ny - 2 {
        for x in 0..nx - 1 {
            let (a, b) = (phi(x, y), phi(x + 1, y));
            if (a - 0.5) * (b - 0.5) < 0.0 {
                pts.push((x as f64 + 0.5 + (0.5 - a) / (b - a), y as f64 + 0.5));
            }
        }
    }
    let ((_, yc), r) = circle(&pts);
    ((wall - yc) / r).acos().to_degrees()
}

/// The contact angle (degrees, through component 0) of the two menisci of a slab of
/// component 0 across a channel: solid rows y = 0 and y = ny − 1 (halfway walls at
/// y = ½ and ny − 3/2, H = ny − 2), periodic in x, component 0 in the middle half of
/// the length. Each meniscus is an arc of a circle meeting both walls at the angle,
/// cos θ = ±(H/2)/R, the sign + when the circle's centre lies in component 1. Unlike a
/// sessile drop this is symmetric: at a neutral wall both menisci are flat with no
/// pressure difference, and swapping the adhesions swaps the two components' roles
/// exactly. Returns the two menisci's angles and sagittas (the spread in x of the
/// interface between the centre line and the rows nearest the walls that are fitted).
fn meniscus_angles(g_solid: [f64; 2], ny: usize, nx: usize, steps: u64) -> [(f64, f64); 2] {
    meniscus_angles_with(
        (Forcing::VelocityShift, G, (HI, LO)),
        g_solid,
        ny,
        nx,
        steps,
    )
}

/// [`meniscus_angles`] with the forcing, coupling and bulk densities `model`.
fn meniscus_angles_with(
    (forcing, g, (hi, lo)): (Forcing, f64, (f64, f64)),
    g_solid: [f64; 2],
    ny: usize,
    nx: usize,
    steps: u64,
) -> [(f64, f64); 2] {
    let (x1, x2) = (nx as f64 / 4.0, 3.0 * nx as f64 / 4.0);
    let mut sim = TwoComponent::new(
        [nx, ny, 1],
        slit(nx, ny),
        TwoComponentParams {
            forcing,
            g,
            ..params([1.0, 1.0], g_solid, 0.0)
        },
        |i| {
            let x = (i % nx) as f64 + 0.5;
            // Component 0 (d < 0) between x1 and x2.
            let d = (x - x1).abs().min((x - x2).abs()) * if x > x1 && x < x2 { -1.0 } else { 1.0 };
            let phi = 0.5 * (1.0 - (d / 2.0).tanh());
            [lo + (hi - lo) * phi, hi - (hi - lo) * phi]
        },
    )
    .with_pool(pool(2));
    for _ in 0..steps {
        sim.step();
    }
    let phi = |x: usize, y: usize| phase_of(&sim, sim.index(x, y, 0), (hi, lo));
    let half = (ny as f64 - 1.0) / 2.0; // the channel's centre line
    let a = (ny - 2) as f64 / 2.0;
    [(0, nx / 2), (nx / 2, nx)].map(|(lo, hi)| {
        // The crossings of ½ along the rows of this half of the channel, away from the
        // wall layers (5 nodes).
        let mut pts = Vec::new();
        for y in 6..ny - 6 {
            for x in lo..hi - 1 {
                let (p, q) = (phi(x, y), phi(x + 1, y));
                if (p - 0.5) * (q - 0.5) < 0.0 {
                    pts.push((x as f64 + 0.5 + (0.5 - p) / (q - p), y as f64 + 0.5));
                }
            }
        }
        let ((xc, _), r) = circle(&pts);
        // Where the arc crosses the centre line, and which side of it component 0 is.
        let xm = pts
            .iter()
            .min_by(|p, q| (p.1 - half).abs().total_cmp(&(q.1 - half).abs()))
            .unwrap()
            .0;
        let zero_right = phi((xm.round() as usize + 3).min(nx - 1), ny / 2) > 0.5;
        // The centre lies in component 1 when it is on the side away from component 0.
        let centre_in_one = (xc < xm) == zero_right;
        let (x_lo, x_hi) = pts
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), p| {
                (l.min(p.0), h.max(p.0))
            });
        let sagitta = x_hi - x_lo;
        // A flat meniscus (neutral wall) is a circle of infinite radius, where the
        // algebraic fit is degenerate: cos θ = 0. Below a sagitta of 10⁻³ over the
        // fitted rows, R > 10⁵ and θ is within 0.02° of 90°.
        let c = if sagitta < 1e-3 || !r.is_finite() {
            0.0
        } else {
            (a / r).min(1.0)
        };
        (
            (if centre_in_one { c } else { -c }).acos().to_degrees(),
            sagitta,
        )
    })
}

/// Huang, Thorne, Schaap & Sukop (2007), Phys. Rev. E 76, 066701, Eq. 10:
/// cos θ₀ = (G_s¹ − G_s⁰) / (G (ρ_hi − ρ_lo) / 2).
fn huang(g_solid: [f64; 2]) -> f64 {
    ((g_solid[1] - g_solid[0]) / (G * (HI - LO) / 2.0))
        .acos()
        .to_degrees()
}

/// The sessile-drop measure, not met at this size (docs/validation.md, "Contact
/// angle"): at R₀ = 18 the non-wetting drop is 5.2° above Huang's estimate and the
/// neutral one 2.9° above 90° (a drop compressed by its Laplace pressure, so its phase
/// and the surrounding one are not mirror images); run with `--ignored`. The asserted
/// measure is the menisci's (`meniscus_contact_angles_…`).
#[test]
#[ignore]
fn contact_angles_follow_huang_and_opposite_adhesions_are_supplementary() {
    let cases = [[0.0, 0.0], [-0.3, 0.3], [0.3, -0.3], [-0.15, 0.15]];
    let mut angles = Vec::new();
    for g in cases {
        let (theta, expected) = (contact_angle(g, 18.0, 10_000), huang(g));
        eprintln!("G_s = {g:?}: θ = {theta:.2}°, Huang et al. (2007) {expected:.2}°");
        assert!(
            (theta - expected).abs() < 5.0,
            "G_s = {g:?}: θ = {theta:.2}° vs {expected:.2}°"
        );
        angles.push(theta);
    }
    assert!((angles[0] - 90.0).abs() < 2.0, "neutral: {}", angles[0]);
    assert!(
        angles[1] < 80.0 && angles[2] > 100.0,
        "wetting / non-wetting: {angles:?}"
    );
    assert!(
        (angles[1] + angles[2] - 180.0).abs() < 1.0,
        "supplementary: {angles:?}"
    );
}

/// The contact angle against Huang et al. (2007) from the menisci of a slab across a
/// channel (H = 40): within 5° for wetting and non-wetting walls, 90° ± 1° at a
/// neutral wall, and opposite adhesions supplementary to 1° (docs/validation.md,
/// "Contact angle").
#[test]
fn meniscus_contact_angles_follow_huang_and_opposite_adhesions_are_supplementary() {
    let cases = [
        [0.0, 0.0],
        [-0.3, 0.3],
        [0.3, -0.3],
        [-0.15, 0.15],
        [0.15, -0.15],
    ];
    let mut angles = Vec::new();
    for g in cases {
        let [(t1, s1), (t2, s2)] = meniscus_angles(g, 42, 120, 12_000);
        let (theta, expected) = (0.5 * (t1 + t2), huang(g));
        eprintln!(
            "G_s = {g:?}: θ = {theta:.2}° ({t1:.2}°, {t2:.2}°; sagittas {s1:.3}, {s2:.3}), Huang et al. (2007) {expected:.2}°"
        );
        if g == [0.0, 0.0] {
            // Flat: measured directly, not only through the fit.
            assert!(s1.max(s2) < 0.05, "neutral menisci not flat: {s1} {s2}");
        }
        assert!((t1 - t2).abs() < 1.0, "the two menisci: {t1} {t2}");
        assert!(
            (theta - expected).abs() < 5.0,
            "G_s = {g:?}: θ = {theta:.2}° vs {expected:.2}°"
        );
        angles.push(theta);
    }
    assert!((angles[0] - 90.0).abs() < 1.0, "neutral: {}", angles[0]);
    for (w, n) in [(1, 2), (3, 4)] {
        assert!(angles[w] < 85.0 && angles[n] > 95.0, "{angles:?}");
        assert!(
            (angles[w] + angles[n] - 180.0).abs() < 1.0,
            "supplementary: {angles:?}"
        );
    }
}

/// The menisci at twice the CI size (H = 80, 48 000 steps), for docs/validation.md;
/// `--ignored`, 2 min.
#[test]
#[ignore]
fn full_size_menisci() {
    for g in [[0.0, 0.0], [-0.3, 0.3], [-0.15, 0.15]] {
        let [(t1, s1), (t2, s2)] = meniscus_angles(g, 82, 240, 48_000);
        eprintln!(
            "H = 80, G_s = {g:?}: θ = {t1:.2}°, {t2:.2}° (sagittas {s1:.4}, {s2:.4}), Huang et al. {:.2}°",
            huang(g)
        );
    }
}

/// Layered co-current flow in a slit of half-width a: wetting films (component 0,
/// viscosity ν₀) on the walls, a non-wetting core (component 1, ν₁) of half-width b,
/// the same acceleration on both. k_rw = (3/2)(1 − s) − (1 − s³)/2 and
/// k_rn = s³ + (3/2) M s (1 − s²), s = b/a = 1 − S_w, M = μ₁/μ₀ (e.g. Yiotis et al.
/// 2007, Eqs. 12–13).
fn layered(tau: [f64; 2], s_w: f64, ny: usize, steps: u64) -> ((f64, f64), (f64, f64)) {
    layered_with(
        (Forcing::VelocityShift, G, (HI, LO)),
        Relaxation::default(),
        tau,
        s_w,
        ny,
        steps,
    )
}

/// Layered flow with the forcing, coupling and bulk densities `model`.
fn layered_with(
    (forcing, g, (hi, lo)): (Forcing, f64, (f64, f64)),
    relaxation: Relaxation,
    tau: [f64; 2],
    s_w: f64,
    ny: usize,
    steps: u64,
) -> ((f64, f64), (f64, f64)) {
    let nx = 4;
    let h = (ny - 2) as f64;
    let (a, yc) = (h / 2.0, ny as f64 / 2.0);
    let b = a * (1.0 - s_w);
    let accel = 1e-6;
    let mut sim = TwoComponent::new(
        [nx, ny, 1],
        slit(nx, ny),
        TwoComponentParams {
            forcing,
            g,
            relaxation,
            ..params(tau, [0.0; 2], accel)
        },
        |i| {
            let y = (i / nx) as f64 + 0.5;
            let phi = 0.5 * (1.0 - ((b - (y - yc).abs()) / 2.0).tanh());
            [lo + (hi - lo) * phi, hi - (hi - lo) * phi]
        },
    )
    .with_pool(pool(2));
    for _ in 0..steps {
        sim.step();
    }
    let nu = tau.map(|t| (t - 0.5) / 3.0);
    // The flux of each phase (nodes where it is the majority) per unit depth and length.
    let mut q = [0.0; 2];
    let mut force = 0.0;
    for y in 1..ny - 1 {
        let i = sim.index(0, y, 0);
        let (rho, u) = sim.velocity(i);
        let s = usize::from(phase_of(&sim, i, (hi, lo)) < 0.5);
        q[s] += u[0];
        force += rho * accel;
    }
    let force = force / h; // the mean force density
    let rho_phase = hi + lo;
    let k = |s: usize| q[s] * 12.0 * nu[s] * rho_phase / (force * h * h * h);
    // The saturation reached (the phase field summed across the slit), not the one
    // the layers started from.
    let s_w: f64 = (1..ny - 1)
        .map(|y| phase_of(&sim, sim.index(0, y, 0), (hi, lo)))
        .sum::<f64>()
        / h;
    eprintln!("  S_w reached {s_w:.4}");
    let sb = 1.0 - s_w;
    let m = (tau[1] - 0.5) / (tau[0] - 0.5); // μ₁/μ₀ at equal phase densities
    let exact = (
        1.5 * (1.0 - sb) - (1.0 - sb.powi(3)) / 2.0,
        sb.powi(3) + 1.5 * m * sb * (1.0 - sb * sb),
    );
    ((k(0), k(1)), exact)
}

/// M = 1 at CI size; M ≠ 1 misses the analytical solution by up to 18% and is in the
/// ignored full-size test (docs/validation.md, "Layered co-current flow").
#[test]
fn layered_flow_gives_the_analytical_relative_permeabilities() {
    for s_w in [0.3, 0.5, 0.7] {
        let ((kw, kn), (ew, en)) = layered([1.0, 1.0], s_w, 42, 30_000);
        eprintln!(
            "M = 1, S_w = {s_w}: k_rw = {kw:.4} (exact {ew:.4}), k_rn = {kn:.4} (exact {en:.4}), sum {:.4}",
            kw + kn
        );
        assert!((kw - ew).abs() < 0.02 + 0.05 * ew, "k_rw {kw} vs {ew}");
        assert!((kn - en).abs() < 0.02 + 0.05 * en, "k_rn {kn} vs {en}");
    }
}

/// M ≠ 1: the explicit forcing with the mixture's relaxation (`Relaxation::Mixture`)
/// at M = 2.2 (τ = 1 and 1.6) against the analytical solution, at H = 40 and 80: within
/// 0.02 + 5% at H = 80, and the error falls with H (first order: the interface's
/// width). The paper's scheme (velocity shift, each component its own τ) misses by
/// 7–23% and does not converge (docs/validation.md, "Layered co-current flow").
#[test]
fn layered_flow_at_a_viscosity_ratio_converges_with_the_mixture_relaxation() {
    let (hi, lo) = coexistence_with(Forcing::Explicit, 1.0, EF_G, (HI, LO), 20_000);
    let model = (Forcing::Explicit, EF_G, (hi, lo));
    let relaxation = Relaxation::Mixture {
        dissolved: lo / (hi + lo),
    };
    for s_w in [0.3, 0.5, 0.7] {
        let mut misses = Vec::new();
        for ny in [42, 82] {
            let steps = (30_000.0 * ((ny - 2) as f64 / 40.0).powi(2)) as u64;
            let ((kw, kn), (ew, en)) = layered_with(model, relaxation, [1.0, 1.6], s_w, ny, steps);
            eprintln!(
                "M = 2.2, H = {}, S_w = {s_w}: k_rw = {kw:.4} (exact {ew:.4}), k_rn = {kn:.4} (exact {en:.4})",
                ny - 2
            );
            misses.push(((kw - ew).abs(), (kn - en).abs(), (ew, en)));
        }
        let (dw, dn, (ew, en)) = misses[1];
        assert!(dw < 0.02 + 0.05 * ew, "S_w {s_w}: k_rw off by {dw}");
        assert!(dn < 0.02 + 0.05 * en, "S_w {s_w}: k_rn off by {dn}");
        assert!(
            misses[1].0 + misses[1].1 < misses[0].0 + misses[0].1,
            "S_w {s_w}: no convergence with H: {misses:?}"
        );
    }
}

/// The full-size figures of docs/validation.md (`cargo test --release -p lbdem-lbm
/// --test shanchen -- --ignored --nocapture`): larger drops and a wider slit.
#[test]
#[ignore]
fn full_size_contact_angles_and_layered_flow() {
    for g in [
        [0.0, 0.0],
        [-0.3, 0.3],
        [0.3, -0.3],
        [-0.15, 0.15],
        [0.15, -0.15],
    ] {
        for r0 in [18.0, 30.0] {
            let theta = contact_angle(g, r0, (10_000.0 * (r0 / 18.0).powi(2)) as u64);
            eprintln!(
                "R₀ = {r0}, G_s = {g:?}: θ = {theta:.2}°, Huang et al. {:.2}°",
                huang(g)
            );
        }
    }
    for ny in [42, 82] {
        for tau in [[1.0, 1.0], [1.0, 1.6]] {
            for s_w in [0.3, 0.5, 0.7] {
                let steps = (30_000.0 * ((ny - 2) as f64 / 40.0).powi(2)) as u64;
                let ((kw, kn), (ew, en)) = layered(tau, s_w, ny, steps);
                eprintln!(
                    "H = {}, τ = {tau:?}, S_w = {s_w}: k_rw = {kw:.4} ({ew:.4}), k_rn = {kn:.4} ({en:.4}), sum {:.4}",
                    ny - 2,
                    kw + kn
                );
            }
        }
    }
}

/// Solid nodes of a lattice of `dims`: the wall y = 0 and about one node in `every`
/// scattered (runs of fluid of every length between them).
fn wall_and_scattered(dims: [usize; 3], every: usize) -> Vec<bool> {
    let n = dims[0] * dims[1] * dims[2];
    (0..n)
        .map(|i| (i / dims[0]) % dims[1] == 0 || (i * 7919) % every == 0)
        .collect()
}

/// One and two threads give the same state, bit for bit (no reduction crosses nodes),
/// and walls with adhesion conserve each component's mass.
#[test]
fn one_and_two_threads_agree_bit_for_bit() {
    let dims = [24, 20, 6];
    let n = dims[0] * dims[1] * dims[2];
    let solid = wall_and_scattered(dims, 23);
    let run = |threads: usize, relaxation: Relaxation| {
        let mut sim = TwoComponent::new(
            dims,
            solid.clone(),
            TwoComponentParams {
                relaxation,
                ..params([1.0, 1.3], [-0.2, 0.2], 1e-5)
            },
            |i| {
                let d = ((i % 24) as f64 - 12.0).abs() - 5.0;
                profile(d)
            },
        )
        .with_pool(pool(threads));
        let m0 = sim.mass();
        for _ in 0..200 {
            sim.step();
        }
        let m1 = sim.mass();
        for s in 0..2 {
            assert!(
                ((m1[s] - m0[s]) / m0[s]).abs() < 1e-14 * 200.0,
                "component {s}: {m0:?} → {m1:?}"
            );
        }
        (0..n)
            .flat_map(|i| {
                let (r, u) = sim.velocity(i);
                [r.to_bits(), u[0].to_bits(), u[1].to_bits(), u[2].to_bits()]
            })
            .collect::<Vec<u64>>()
    };
    for relaxation in [
        Relaxation::Component,
        Relaxation::Mixture { dissolved: 0.03 },
    ] {
        assert!(
            run(1, relaxation) == run(2, relaxation),
            "{relaxation:?}: 1 and 2 threads differ"
        );
    }
}

/// The densities the sweep sums for the next step, a row tile at a time behind it, are
/// the sums of the populations in place once it is over, bit for bit, at every fluid
/// node: a lattice of three row tiles (the kernel's tiles hold 2 048 nodes a plane:
/// 32 rows of 64), walls and scattered solids, slabs of 3 and 4 planes on two threads
/// (their seam planes summed after the sweep), after odd and even steps.
#[test]
fn the_densities_kept_are_the_populations_sums() {
    let dims = [64, 80, 7];
    let n = dims[0] * dims[1] * dims[2];
    let solid = wall_and_scattered(dims, 37);
    for threads in [1, 2] {
        let mut sim = TwoComponent::new(
            dims,
            solid.clone(),
            params([1.0, 1.3], [-0.2, 0.2], 1e-5),
            |i| profile(((i % 64) as f64 - 32.0).abs() - 12.0),
        )
        .with_pool(pool(threads));
        for step in 1..=6 {
            sim.step();
            for i in (0..n).filter(|&i| !solid[i]) {
                let kept = sim.density_at(i);
                for (s, &kept) in kept.iter().enumerate() {
                    let sum =
                        (1..19).fold(sim.population(s, 0, i), |r, q| r + sim.population(s, q, i));
                    assert!(
                        kept.to_bits() == sum.to_bits(),
                        "{threads} threads, step {step}, node {i}, component {s}: kept {kept}, populations' sum {sum}"
                    );
                }
            }
        }
    }
}

/// A state exported after an odd number of steps (the AA pattern's swapped layout) and
/// imported into a fresh lattice continues bit for bit as the original.
#[test]
fn an_exported_state_continues_bit_for_bit() {
    let dims = [16, 10, 4];
    let n = dims[0] * dims[1] * dims[2];
    let solid: Vec<bool> = (0..n).map(|i| (i / dims[0]) % dims[1] == 0).collect();
    let p = params([1.0, 1.0], [-0.1, 0.1], 1e-5);
    let start = |i: usize| profile(((i % 16) as f64 - 8.0).abs() - 4.0);
    let mut a = TwoComponent::new(dims, solid.clone(), p, start);
    for _ in 0..7 {
        a.step();
    }
    let state = a.export_state();
    let mut b = TwoComponent::new(dims, solid, p, |_| [1.0, 1.0]);
    b.import_state(&state).unwrap();
    assert_eq!(b.steps(), 7);
    assert!(a.density(0) == b.density(0) && a.density(1) == b.density(1));
    for _ in 0..10 {
        a.step();
        b.step();
    }
    assert!(
        a.export_state() == b.export_state(),
        "the restored lattice diverged"
    );
}

/// The vector path gives the scalar path's state bit for bit: every instruction set
/// the processor has (bundles of 2, 4, 8) against the baseline, on a lattice with walls,
/// scattered solid nodes and runs of every length, both forcings.
#[test]
fn every_instruction_set_gives_the_same_state() {
    use lbm::Isa;
    let dims = [29, 12, 5];
    let solid = wall_and_scattered(dims, 31);
    for (forcing, relaxation) in [
        (Forcing::VelocityShift, Relaxation::Component),
        (Forcing::Explicit, Relaxation::Component),
        (Forcing::Explicit, Relaxation::Mixture { dissolved: 0.03 }),
    ] {
        let run = |isa: Isa| {
            let mut sim = TwoComponent::new(
                dims,
                solid.clone(),
                TwoComponentParams {
                    forcing,
                    relaxation,
                    ..params([1.0, 1.3], [-0.2, 0.2], 1e-5)
                },
                |i| profile(((i % 29) as f64 - 14.0).abs() - 6.0),
            )
            .with_isa(isa);
            for _ in 0..41 {
                sim.step();
            }
            let state = sim.export_state();
            [state.populations[0].clone(), state.populations[1].clone()]
                .concat()
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<u64>>()
        };
        let reference = run(Isa::Baseline);
        for isa in [Isa::Avx2, Isa::Avx512] {
            if isa.is_supported() {
                assert!(
                    run(isa) == reference,
                    "{forcing:?}, {relaxation:?}: {isa:?} differs from the baseline"
                );
            }
        }
    }
}

/// The coexisting bulk densities `(majority, dissolved)` of a flat interface: two
/// slabs of a 64 × 1 × 1 lattice started from `start` (majority, minority), relaxed
/// for `steps`, read at the slabs' centres.
fn coexistence(tau: f64, g: f64, start: (f64, f64), steps: u64) -> (f64, f64) {
    coexistence_with(Forcing::VelocityShift, tau, g, start, steps)
}

fn coexistence_with(
    forcing: Forcing,
    tau: f64,
    g: f64,
    start: (f64, f64),
    steps: u64,
) -> (f64, f64) {
    let n = 64;
    let p = TwoComponentParams {
        tau: [tau, tau],
        g,
        g_solid: [0.0; 2],
        acceleration: [[0.0; 3]; 2],
        forcing,
        relaxation: Default::default(),
    };
    let mut sim = TwoComponent::new([n, 1, 1], vec![false; n], p, |i| {
        if (16..48).contains(&i) {
            [start.0, start.1]
        } else {
            [start.1, start.0]
        }
    });
    for _ in 0..steps {
        sim.step();
    }
    let [a, b] = sim.density_at(32);
    (a, b)
}

/// σ of drops of radii 10, 14, 18 (Δp = σ/R through the origin) at `tau`, `g`, from
/// the coexisting densities `(hi, lo)`; and the fit's R².
fn surface_tension(tau: f64, g: f64, (hi, lo): (f64, f64), steps: u64) -> (f64, f64) {
    let n = 64;
    let p = TwoComponentParams {
        tau: [tau, tau],
        g,
        g_solid: [0.0; 2],
        acceleration: [[0.0; 3]; 2],
        forcing: Default::default(),
        relaxation: Default::default(),
    };
    let (mut inv_r, mut dp) = (Vec::new(), Vec::new());
    for r0 in [10.0, 14.0, 18.0] {
        let c = n as f64 / 2.0;
        let mut sim = TwoComponent::new([n, n, 1], vec![false; n * n], p, |i| {
            let (x, y) = ((i % n) as f64 + 0.5 - c, ((i / n) % n) as f64 + 0.5 - c);
            let phi = 0.5 * (1.0 - (((x * x + y * y).sqrt() - r0) / 2.0).tanh());
            [lo + (hi - lo) * phi, hi - (hi - lo) * phi]
        })
        .with_pool(pool(2));
        for _ in 0..steps {
            sim.step();
        }
        let bulk = (hi - lo) / (hi + lo);
        let area: f64 = (0..n * n)
            .map(|i| {
                let [a, b] = sim.density_at(i);
                (((a - b) / (a + b) / bulk + 1.0) / 2.0).clamp(0.0, 1.0)
            })
            .sum();
        let r = (area / std::f64::consts::PI).sqrt();
        inv_r.push(1.0 / r);
        dp.push(sim.pressure(sim.index(n / 2, n / 2, 0)) - sim.pressure(0));
    }
    let sigma = inv_r.iter().zip(&dp).map(|(x, y)| x * y).sum::<f64>()
        / inv_r.iter().map(|x| x * x).sum::<f64>();
    (sigma, fit(&inv_r, &dp).2)
}

/// How the surface tension depends on τ and G (docs/validation.md, "Surface tension
/// against τ and G"): the coexisting densities of a flat interface from a total of
/// about 2.1, then Laplace's law with drops of three radii. `--ignored --nocapture`.
#[test]
#[ignore]
fn surface_tension_against_tau_and_g() {
    for (tau, g) in [
        (1.0, 0.9),
        (0.7, 0.9),
        (0.8, 0.9),
        (1.3, 0.9),
        (1.6, 0.9),
        (1.0, 0.8),
        (1.0, 1.0),
        (1.0, 1.2),
    ] {
        let (hi, lo) = coexistence(tau, g, (HI, LO), 20_000);
        let (sigma, r2) = surface_tension(tau, g, (hi, lo), 4000);
        eprintln!(
            "τ = {tau}, G = {g}: coexisting ρ {hi:.4} / {lo:.4} (ratio {:.1}), σ = {sigma:.4}, R² = {r2:.5}",
            hi / lo
        );
    }
}

/// The explicit (Guo-type) forcing against the velocity shift (docs/validation.md,
/// "Explicit forcing"): the coexisting densities at τ = 0.8, 1, 1.6 (G = 0.9 for the
/// velocity shift; G = 0.9, 1.5 and 1.8 for the explicit forcing, whose critical G is
/// higher), then layered flow at M = 1 and 2.2 from the coexisting densities at τ = 1.
/// An experiment, printed, not asserted: `--ignored --nocapture`.
#[test]
#[ignore]
fn explicit_forcing_experiment() {
    for (forcing, g) in [
        (Forcing::VelocityShift, G),
        (Forcing::Explicit, 0.9),
        (Forcing::Explicit, 1.5),
        (Forcing::Explicit, 1.8),
    ] {
        let mut at_one = (HI, LO);
        for tau in [0.8, 1.0, 1.6] {
            let (hi, lo) = coexistence_with(forcing, tau, g, (HI, LO), 20_000);
            eprintln!("{forcing:?}, G = {g}, τ = {tau}: coexisting ρ {hi:.4} / {lo:.4}");
            if tau == 1.0 {
                at_one = (hi, lo);
            }
        }
        if at_one.0 < 4.0 * at_one.1 {
            continue; // barely separated: layered flow means nothing
        }
        for tau in [[1.0, 1.0], [1.0, 1.6]] {
            for s_w in [0.3, 0.5, 0.7] {
                let ((kw, kn), (ew, en)) = layered_with(
                    (forcing, g, at_one),
                    Relaxation::Component,
                    tau,
                    s_w,
                    42,
                    30_000,
                );
                eprintln!(
                    "{forcing:?}, G = {g}, τ = {tau:?}, S_w = {s_w}: k_rw = {kw:.4} ({ew:.4}), k_rn = {kn:.4} ({en:.4}), sum {:.4}",
                    kw + kn
                );
            }
        }
    }
}

/// Layered flow at M = 2.2 against H, for both forcings (an experiment, printed):
/// does the miss fall with H?
#[test]
#[ignore]
fn layered_convergence_experiment() {
    let ef = coexistence_with(Forcing::Explicit, 1.0, 1.5, (HI, LO), 20_000);
    eprintln!("explicit, G = 1.5: {ef:?}");
    let mixture = Relaxation::Mixture {
        dissolved: ef.1 / (ef.0 + ef.1),
    };
    for (forcing, g, dens, relaxation) in [(Forcing::Explicit, 1.5, ef, mixture)] {
        for ny in [42, 82, 162] {
            for tau in [[1.0, 1.6], [1.6, 1.0], [1.0, 2.0]] {
                for s_w in [0.3, 0.5, 0.7] {
                    let steps = (30_000.0 * ((ny - 2) as f64 / 40.0).powi(2)) as u64;
                    let ((kw, kn), (ew, en)) =
                        layered_with((forcing, g, dens), relaxation, tau, s_w, ny, steps);
                    eprintln!(
                        "{forcing:?} {relaxation:?} H = {}, τ = {tau:?}, S_w = {s_w}: k_rw = {kw:.4} ({ew:.4}, {:+.1}%), k_rn = {kn:.4} ({en:.4}, {:+.1}%)",
                        ny - 2,
                        100.0 * (kw / ew - 1.0),
                        100.0 * (kn / en - 1.0),
                    );
                }
            }
        }
    }
}

/// The explicit forcing's menisci (G = 1.5, from its coexisting densities) for each
/// of `g_solids`: the two angles and Huang et al.'s `cos θ` for those densities.
fn explicit_menisci(g_solids: &[[f64; 2]]) -> Vec<(f64, f64, f64)> {
    let (hi, lo) = coexistence_with(Forcing::Explicit, 1.0, EF_G, (HI, LO), 20_000);
    g_solids
        .iter()
        .map(|&g_solid| {
            let model = (Forcing::Explicit, EF_G, (hi, lo));
            let [(t1, _), (t2, _)] = meniscus_angles_with(model, g_solid, 42, 120, 12_000);
            (t1, t2, (g_solid[1] - g_solid[0]) / (EF_G * (hi - lo) / 2.0))
        })
        .collect()
}

/// The explicit forcing's menisci meet its calibration, `cos θ =
/// Forcing::angle_calibration() ×` Huang's estimate, within 1.5° at a wetting and a
/// non-wetting wall; Huang's estimate alone is 15° off at 51° (docs/validation.md,
/// "Contact angle with the explicit forcing").
#[test]
fn explicit_forcing_menisci_meet_their_calibration() {
    let g_solids = [[-0.3, 0.3], [0.15, -0.15]];
    for (g_solid, (t1, t2, huang)) in g_solids.iter().zip(explicit_menisci(&g_solids)) {
        let want = (Forcing::Explicit.angle_calibration() * huang)
            .acos()
            .to_degrees();
        eprintln!("explicit, G_s = {g_solid:?}: θ = {t1:.2}°, {t2:.2}°; calibrated {want:.2}°");
        assert!(
            (t1 - want).abs() < 1.5 && (t2 - want).abs() < 1.5,
            "G_s {g_solid:?}: {t1}°, {t2}° against {want}°"
        );
    }
}

/// The explicit forcing's menisci against Huang et al.'s estimate, the series its
/// calibration is fitted to (an experiment, printed).
#[test]
#[ignore]
fn explicit_forcing_menisci() {
    let g_solids = [
        [-0.075, 0.075],
        [-0.15, 0.15],
        [-0.225, 0.225],
        [-0.3, 0.3],
        [-0.375, 0.375],
        [0.15, -0.15],
    ];
    for (g_solid, (t1, t2, c)) in g_solids.iter().zip(explicit_menisci(&g_solids)) {
        eprintln!(
            "explicit, G_s = {g_solid:?}: θ = {t1:.2}°, {t2:.2}°; Huang {:.2}°",
            c.clamp(-1.0, 1.0).acos().to_degrees()
        );
    }
}
