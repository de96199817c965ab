//! The engine's building blocks against references written straight from the
//! definitions: the velocity set, the collision kernels (BGK, TRT, Guo forcing,
//! partially saturated cells), the AA-pattern solver on every instruction set against
//! a plain two-lattice solver, the cells' bookkeeping, threads and state export.
//!
//! These were unit tests; they are an integration test so that `cargo test` compiles
//! the crate once (`lbm::testing`, docs/performance.md).

#![allow(clippy::needless_range_loop)]

use lbm::lattice::{C, CS2, OPP, PAIRS, Q, W};
use lbm::testing::*;
use lbm::*;

mod lattice {
    use super::*;

    #[test]
    fn weights_sum_to_one() {
        let s: Real = W.iter().sum();
        assert!((s - 1.0).abs() < 1e-15);
    }

    #[test]
    fn opposites_are_an_involution_and_pairs_are_adjacent() {
        for i in 0..Q {
            assert_eq!(OPP[OPP[i]], i);
            for d in 0..3 {
                assert_eq!(C[OPP[i]][d], -C[i][d]);
            }
        }
        assert_eq!(OPP[0], 0);
        for (k, &p) in PAIRS.iter().enumerate() {
            assert_eq!(p, 2 * k + 1);
            assert_eq!(OPP[p], p + 1);
        }
    }

    #[test]
    fn isotropy_of_second_and_fourth_moments() {
        // Σ w c_a c_b = c_s² δ_ab ; Σ w c = 0 ; Σ w c_a c_b c_c c_d = c_s⁴ (δδ + δδ + δδ)
        for a in 0..3 {
            let m1: Real = (0..Q).map(|i| W[i] * C[i][a] as Real).sum();
            assert!(m1.abs() < 1e-15);
            for b in 0..3 {
                let m2: Real = (0..Q).map(|i| W[i] * (C[i][a] * C[i][b]) as Real).sum();
                let expect = if a == b { CS2 } else { 0.0 };
                assert!((m2 - expect).abs() < 1e-15, "m2[{a}][{b}] = {m2}");
                for c in 0..3 {
                    for d in 0..3 {
                        let m4: Real = (0..Q)
                            .map(|i| W[i] * (C[i][a] * C[i][b] * C[i][c] * C[i][d]) as Real)
                            .sum();
                        let delta = |x: usize, y: usize| if x == y { 1.0 } else { 0.0 };
                        let expect = CS2
                            * CS2
                            * (delta(a, b) * delta(c, d)
                                + delta(a, c) * delta(b, d)
                                + delta(a, d) * delta(b, c));
                        assert!((m4 - expect).abs() < 1e-15);
                    }
                }
            }
        }
    }
}

mod psm {
    use super::*;

    #[test]
    fn cells_are_indexed_by_plane_and_row() {
        let dims = [4, 3, 2];
        let mut c = SolidCells::new(dims);
        // Plane 0: rows 0 and 2 (row 1 empty); plane 1: row 1.
        for (idx, b) in [(1, 0.5), (2, 1.0), (9, 0.25), (12 + 5, 0.75)] {
            c.push(idx, b, [0.0; 3]);
        }
        assert_eq!(c.len(), 4);
        let p0 = &c.planes()[0];
        assert_eq!(plane_row(p0, 0), (0, &[1u32, 2][..]));
        assert_eq!(plane_row(p0, 1), (2, &[][..]));
        assert_eq!(plane_row(p0, 2), (2, &[9u32][..]));
        let p1 = &c.planes()[1];
        assert_eq!(plane_row(p1, 0), (0, &[][..]));
        assert_eq!(plane_row(p1, 1), (0, &[17u32][..]));
        assert_eq!(plane_row(p1, 2), (1, &[][..]));
        assert_eq!(c.nodes().collect::<Vec<_>>(), [1, 2, 9, 17]);
        assert!(c.exchange().next().is_none(), "no exchange before a step");
        c.clear();
        assert!(c.is_empty());
        assert_eq!(plane_row(&c.planes()[0], 0), (0, &[][..]));
    }

    #[test]
    fn pushes_out_of_order_or_out_of_range_are_refused() {
        let dims = [4, 3, 2];
        let refused = |cells: &[(usize, Real)]| {
            let cells = cells.to_vec();
            std::panic::catch_unwind(move || {
                let mut c = SolidCells::new(dims);
                for (idx, b) in cells {
                    c.push(idx, b, [0.0; 3]);
                }
            })
            .is_err()
        };
        assert!(!refused(&[(3, 0.5), (4, 0.5)]));
        assert!(refused(&[(4, 0.5), (3, 0.5)]), "decreasing");
        assert!(refused(&[(4, 0.5), (4, 0.5)]), "repeated");
        assert!(refused(&[(24, 0.5)]), "outside the lattice");
        assert!(refused(&[(3, 1.5)]), "weight above 1");
        let mut plane = plane_cells(dims, 1);
        assert!(
            std::panic::catch_unwind(move || plane.push(3, 0.5, [0.0; 3])).is_err(),
            "node of another plane"
        );
    }

    #[test]
    fn a_row_run_is_the_same_as_its_pushes_and_is_checked() {
        let dims = [4, 3, 2];
        let cell = |k: usize| (0.25 * k as Real, [k as Real, 1.0, 2.0]);
        let mut pushed = plane_cells(dims, 1);
        let mut run = plane_cells(dims, 1);
        pushed.push(13, 0.5, [0.0; 3]);
        run.push(13, 0.5, [0.0; 3]);
        for k in 0..3 {
            let (b, v) = cell(k);
            pushed.push(17 + k, b, v);
        }
        run.extend_row(17, 3, cell);
        run.extend_row(20, 0, cell);
        assert_eq!(run.nodes(), pushed.nodes());
        assert_eq!(run.weights(), pushed.weights());
        assert_eq!(run.velocities(), pushed.velocities());
        for y in 0..3 {
            assert_eq!(plane_row(&run, y), plane_row(&pushed, y));
        }
        let refused = |first: usize, n: usize, b: Real| {
            std::panic::catch_unwind(move || {
                let mut p = plane_cells(dims, 1);
                p.push(14, 0.5, [0.0; 3]);
                p.extend_row(first, n, |_| (b, [0.0; 3]));
            })
            .is_err()
        };
        assert!(!refused(15, 1, 0.5));
        assert!(refused(14, 2, 0.5), "not after the last cell");
        assert!(refused(15, 2, 0.5), "leaves its row");
        assert!(refused(21, 4, 0.5), "leaves the plane");
        assert!(refused(16, 2, -0.1), "weight below 0");
    }
}

mod rates {
    use super::*;

    #[test]
    fn trt_rates_reproduce_the_magic_parameter() {
        for tau in [0.51, 0.8, 1.0, 3.0] {
            let r = Rates::new(tau, Collision::TRT);
            let lambda = (1.0 / r.omega_plus - 0.5) * (1.0 / r.omega_minus - 0.5);
            assert!((lambda - 3.0 / 16.0).abs() < 1e-14);
            let b = Rates::new(tau, Collision::Bgk);
            assert_eq!(b.omega_plus, b.omega_minus);
            assert!((Collision::Bgk.magic(tau) - (tau - 0.5).powi(2)).abs() < 1e-15);
        }
    }
}

mod kernel {
    use super::*;

    fn sample(seed: u64) -> [Real; Q] {
        // A perturbed equilibrium-like state from a small LCG.
        let mut s = seed;
        let mut f = [0.0; Q];
        for a in 0..Q {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let r = ((s >> 11) as Real) / ((1u64 << 53) as Real);
            f[a] = W[a] * (1.0 + 0.1 * (r - 0.5));
        }
        f
    }

    #[test]
    fn fused_kernel_matches_the_textbook_collision() {
        let force = [1e-3, -2e-4, 5e-4];
        for collision in [
            Collision::Bgk,
            Collision::TRT,
            Collision::Trt { magic: 0.25 },
        ] {
            for tau in [0.55, 1.0, 2.7] {
                let rates = Rates::new(tau, collision);
                for seed in 0..5 {
                    let f0 = sample(seed);
                    let mut reference = f0;
                    reference_collide(&mut reference, &rates, force);
                    let mut lanes = f0;
                    collide_cell(&mut lanes, &rates, force, true);
                    for a in 0..Q {
                        assert!(
                            (lanes[a] - reference[a]).abs() < 1e-15,
                            "{collision:?} tau {tau} a {a}"
                        );
                    }
                    // Unforced kernel equals the forced one at zero force.
                    let (mut un, mut fo) = (f0, f0);
                    collide_cell(&mut un, &rates, [0.0; 3], false);
                    collide_cell(&mut fo, &rates, [0.0; 3], true);
                    for a in 0..Q {
                        assert!((un[a] - fo[a]).abs() < 1e-16);
                    }
                }
            }
        }
    }

    /// Eqs. 21–23 straight from the definitions for one cell.
    fn reference_psm(
        f: &[Real; Q],
        rates: &Rates,
        force: [Real; 3],
        b: Real,
        v: [Real; 3],
    ) -> ([Real; Q], [Real; 3]) {
        let rho: Real = f.iter().sum();
        let mut u = [0.0; 3];
        for a in 0..Q {
            for d in 0..3 {
                u[d] += f[a] * C[a][d] as Real;
            }
        }
        let u = [0, 1, 2].map(|d| (u[d] + 0.5 * force[d]) / rho);
        let feq_u = equilibrium(rho, u);
        let feq_v = equilibrium(rho, v);
        let mut plain = *f;
        reference_collide(&mut plain, rates, force);
        let mut out = [0.0; Q];
        let mut ex = [0.0; 3];
        for a in 0..Q {
            let o = OPP[a];
            let omega_s = f[o] - f[a] + feq_v[a] - feq_u[o];
            out[a] = f[a] + (1.0 - b) * (plain[a] - f[a]) + b * omega_s;
            for d in 0..3 {
                ex[d] += b * omega_s * C[a][d] as Real;
            }
        }
        (out, ex)
    }

    #[test]
    fn psm_kernel_matches_eqs_21_to_23() {
        let v = [0.02, -0.01, 0.005];
        for collision in [Collision::Bgk, Collision::TRT] {
            for force in [[0.0; 3], [1e-3, -2e-4, 5e-4]] {
                let rates = Rates::new(0.7, collision);
                for (seed, b) in [(1, 0.0), (2, 0.3), (3, 0.77), (4, 1.0)] {
                    let f0 = sample(seed);
                    let (want, want_ex) = reference_psm(&f0, &rates, force, b, v);
                    let mut lanes = f0;
                    let ex = collide_psm_cell(&mut lanes, &rates, force, force != [0.0; 3], b, v);
                    for a in 0..Q {
                        assert!(
                            (lanes[a] - want[a]).abs() < 1e-15,
                            "{collision:?} B {b} a {a}: {} vs {}",
                            lanes[a],
                            want[a]
                        );
                    }
                    for d in 0..3 {
                        assert!((ex[d] - want_ex[d]).abs() < 1e-15);
                    }
                    // Mass is conserved; the fluid's momentum changes by (1 − B) F plus
                    // the exchange.
                    let m0: Real = f0.iter().sum();
                    let m1: Real = lanes.iter().sum();
                    assert!((m0 - m1).abs() < 1e-15);
                    for d in 0..3 {
                        let p0: Real = (0..Q).map(|a| f0[a] * C[a][d] as Real).sum();
                        let p1: Real = (0..Q).map(|a| lanes[a] * C[a][d] as Real).sum();
                        let expect = (1.0 - b) * force[d] + ex[d];
                        assert!((p1 - p0 - expect).abs() < 1e-15, "momentum {d}");
                    }
                }
            }
        }
    }

    #[test]
    fn collision_conserves_mass_and_adds_the_force_as_momentum() {
        let force = [1e-3, 2e-3, -1e-3];
        let rates = Rates::new(0.8, Collision::TRT);
        let f0 = sample(42);
        let mut f = f0;
        reference_collide(&mut f, &rates, force);
        let m0: Real = f0.iter().sum();
        let m1: Real = f.iter().sum();
        assert!((m0 - m1).abs() < 1e-15);
        for d in 0..3 {
            let p0: Real = (0..Q).map(|a| f0[a] * C[a][d] as Real).sum();
            let p1: Real = (0..Q).map(|a| f[a] * C[a][d] as Real).sum();
            assert!((p1 - p0 - force[d]).abs() < 1e-15, "momentum {d}");
        }
    }
}

mod solver {
    use super::*;
    use std::sync::Arc;

    /// A plain two-lattice solver straight from the definitions: collide every fluid
    /// node, then push each post-collision population to its neighbour or through the
    /// link rule.
    /// [`reference_step`] with partially saturated cells `(node, B, v)`; returns each
    /// cell's exchange `B Σ Ω^s e`.
    fn reference_step_psm(
        g: &Geometry,
        params: &Params,
        f: &mut Vec<[Real; Q]>,
        cells: &[(usize, Real, [Real; 3])],
    ) -> Vec<[Real; 3]> {
        let mut exchange = vec![[0.0; 3]; cells.len()];
        let rates = Rates::new(params.tau, params.collision);
        let [nx, ny, _] = g.dims();
        let mut next = vec![[0.0; Q]; f.len()];
        for idx in 0..g.len() {
            if !g.is_fluid(idx) {
                continue;
            }
            let pre = f[idx];
            let rho: Real = pre.iter().sum();
            let mut u = [0.0; 3];
            for a in 0..Q {
                for d in 0..3 {
                    u[d] += pre[a] * C[a][d] as Real;
                }
            }
            let u = [0, 1, 2].map(|d| (u[d] + 0.5 * params.force[d]) / rho);
            let mut post = pre;
            reference_collide(&mut post, &rates, params.force);
            if let Some(k) = cells.iter().position(|c| c.0 == idx) {
                let (_, b, v) = cells[k];
                let feq_u = equilibrium(rho, u);
                let feq_v = equilibrium(rho, v);
                for a in 0..Q {
                    let omega_s = pre[OPP[a]] - pre[a] + feq_v[a] - feq_u[OPP[a]];
                    post[a] = pre[a] + (1.0 - b) * (post[a] - pre[a]) + b * omega_s;
                    for d in 0..3 {
                        exchange[k][d] += b * omega_s * C[a][d] as Real;
                    }
                }
            }
            let (x, y, z) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
            for a in 0..Q {
                let to = neighbour(g.dims(), x, y, z, a);
                match link_return(g.node(to), a, post[a], rho, u) {
                    None => next[to][a] = post[a],
                    Some(back) => next[idx][OPP[a]] = back,
                }
            }
        }
        *f = next;
        exchange
    }

    fn test_geometry() -> Geometry {
        let (nx, ny, nz) = (13, 6, 5);
        let mut g = Geometry::new(nx, ny, nz);
        g.set_face(Face::ZMin, |_, _| Node::Wall);
        g.set_face(Face::ZMax, |x, _| {
            Node::Velocity([0.01 * (x as Real / 13.0), 0.0, 0.0])
        });
        g.set_face(Face::XMin, |y, z| {
            Node::Velocity([0.02 + 0.001 * (y + z) as Real, 0.0, 0.0])
        });
        g.set_face(Face::XMax, |_, _| Node::Pressure(1.0));
        g.set(5, 3, 2, Node::Wall);
        g.set(6, 3, 2, Node::Wall);
        g.set(9, 1, 3, Node::Wall);
        g
    }

    fn initial(x: usize, y: usize, z: usize) -> (Real, [Real; 3]) {
        let s = (x * 7 + y * 3 + z * 5) as Real;
        (
            1.0 + 0.01 * (s * 0.37).sin(),
            [0.01 * (s * 0.11).cos(), 0.005 * (s * 0.7).sin(), -0.003],
        )
    }

    /// Runs the AA-pattern solver and the two-lattice reference side by side for nine
    /// steps, on every collision model and instruction set, with the partially
    /// saturated `cells` (none: the plain step), and compares every population and
    /// every cell's exchange.
    fn compare_with_reference(cells: &[(usize, Real, [Real; 3])]) {
        let g = test_geometry();
        for collision in [Collision::Bgk, Collision::TRT] {
            for isa in [Isa::Baseline, Isa::Avx2, Isa::Avx512]
                .into_iter()
                .filter(|i| i.is_supported())
            {
                let params = Params {
                    tau: 0.8,
                    collision,
                    force: [1e-5, -2e-6, 3e-6],
                };
                let mut solver = Solver::new(g.clone(), params).unwrap().with_isa(isa);
                solver.initialize(initial);
                let mut reference: Vec<[Real; Q]> =
                    (0..g.len()).map(|i| solver.populations(i)).collect();
                let mut sc = SolidCells::new(g.dims());
                for &(i, b, v) in cells {
                    sc.push(i, b, v);
                }
                for step in 1..=9 {
                    if cells.is_empty() {
                        solver.step();
                    } else {
                        solver.step_with(&mut sc);
                    }
                    let ex = reference_step_psm(&g, &params, &mut reference, cells);
                    for (k, (e, got)) in ex.iter().zip(sc.exchange()).enumerate() {
                        for d in 0..3 {
                            assert!(
                                (got[d] - e[d]).abs() < 1e-14,
                                "{collision:?} {isa:?} step {step} cell {k} exchange"
                            );
                        }
                    }
                    for i in 0..g.len() {
                        if !g.is_fluid(i) {
                            continue;
                        }
                        let got = solver.populations(i);
                        for a in 0..Q {
                            assert!(
                                (got[a] - reference[i][a]).abs() < 1e-14,
                                "{collision:?} {isa:?} step {step} node {i} a {a}: {} vs {}",
                                got[a],
                                reference[i][a]
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn aa_pattern_matches_a_plain_two_lattice_solver() {
        compare_with_reference(&[]);
    }

    #[test]
    fn partially_saturated_cells_match_the_two_lattice_reference() {
        let g = test_geometry();
        let [nx, ny, _] = g.dims();
        // Bulk runs split in the middle and at their ends, the x seam, nodes beside
        // walls and inlets, a wall node (ignored) and a full cell (B = 1).
        let picks = [
            (0, 2, 2),
            (1, 2, 2),
            (2, 2, 2),
            (3, 2, 2),
            (7, 2, 2),
            (8, 2, 2),
            (12, 2, 2),
            (4, 3, 2),
            (5, 3, 2),
            (7, 3, 2),
            (6, 1, 1),
            (9, 1, 2),
            (3, 4, 3),
            (10, 5, 3),
        ];
        // A run of ten covered bulk nodes (row y = 5, z = 2): whole bundles in place.
        let run: Vec<(usize, usize, usize)> = (1..=10).map(|x| (x, 5, 2)).collect();
        let mut cells: Vec<(usize, Real, [Real; 3])> = picks
            .iter()
            .chain(run.iter())
            .enumerate()
            .map(|(k, &(x, y, z))| {
                let b = [0.0, 0.25, 0.6, 1.0][k % 4];
                let v = [0.01 * k as Real / 14.0, -0.004, 0.002 * (k % 3) as Real];
                (x + nx * (y + ny * z), b, v)
            })
            .collect();
        cells.sort_by_key(|c| c.0);
        compare_with_reference(&cells);
    }

    #[test]
    fn results_are_bitwise_identical_for_one_and_two_threads() {
        let run = |threads: usize| {
            let pool = Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap(),
            );
            let params = Params {
                tau: 0.7,
                collision: Collision::TRT,
                force: [1e-5, 0.0, 0.0],
            };
            let mut s = Solver::new(test_geometry(), params)
                .unwrap()
                .with_pool(pool);
            s.initialize(initial);
            s.run(11);
            s.macroscopic()
        };
        let (r1, u1) = run(1);
        let (r2, u2) = run(2);
        assert!(r1.iter().zip(&r2).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(
            u1.iter()
                .zip(&u2)
                .all(|(a, b)| (0..3).all(|d| a[d].to_bits() == b[d].to_bits()))
        );
    }

    #[test]
    fn exported_state_continues_bit_for_bit_at_either_parity() {
        let params = Params {
            tau: 0.7,
            collision: Collision::TRT,
            force: [1e-5, 0.0, 0.0],
        };
        for n in [6, 7] {
            let mut whole = Solver::new(test_geometry(), params).unwrap();
            whole.initialize(initial);
            whole.run(n);
            let state = whole.export_state();
            assert_eq!(state.swapped, n % 2 == 1);
            let mut resumed = Solver::new(test_geometry(), params).unwrap();
            resumed.import_state(&state).unwrap();
            assert_eq!(resumed.export_state(), state);
            whole.run(n);
            resumed.run(n);
            assert_eq!(resumed.time_step(), 2 * n);
            let (a, b) = (whole.export_state(), resumed.export_state());
            assert!(
                a.populations
                    .iter()
                    .zip(&b.populations)
                    .all(|(x, y)| x.to_bits() == y.to_bits())
            );
        }
        let mut s = Solver::new(test_geometry(), params).unwrap();
        let mut short = s.export_state();
        short.populations.pop();
        assert!(s.import_state(&short).is_err());
    }

    #[test]
    fn invalid_parameters_are_refused_with_the_key() {
        let bad = Params {
            tau: 0.5,
            ..Params::default()
        };
        let err = Solver::new(Geometry::new(4, 4, 4), bad).err().unwrap();
        assert!(
            err.to_string().starts_with("tau = 0.5: must be > 0.5"),
            "{err}"
        );
        let mut g = Geometry::new(2, 2, 2);
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..2 {
                    g.set(i, j, k, Node::Wall);
                }
            }
        }
        assert!(matches!(
            Solver::new(g, Params::default()),
            Err(LbmError::NoFluid)
        ));
    }
}
