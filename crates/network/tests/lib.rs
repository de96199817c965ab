//! Network metrics against hand-checkable graphs, Zachary's karate club (the values
//! networkx reports) and an independent brute-force reference on random geometric graphs.

use network::{Contact, ContactGraph, NetworkOptions, evolution, metrics};

fn contacts(edges: &[(u64, u64)]) -> Vec<Contact> {
    edges
        .iter()
        .map(|&(i, j)| Contact {
            i,
            j,
            normal_force: 1.0,
            tangential_force: 0.0,
            bonded: false,
        })
        .collect()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn triangle_star_path_complete_and_two_triangles() {
    let o = NetworkOptions::default();
    let tri = metrics(None, &contacts(&[(0, 1), (1, 2), (2, 0)]), &o);
    assert_eq!((tri.nodes, tri.edges), (3, 3));
    assert_eq!(tri.clustering.average, 1.0);
    assert_eq!(tri.clustering.transitivity, 1.0);
    assert_eq!(tri.paths.mean_lcc, 1.0);
    assert_eq!(tri.degree.mean_degree, 2.0);

    // Star: centre of degree 4, leaves of degree 1; no triangle; L = (8·1 + 12·2)/20.
    let star = metrics(None, &contacts(&[(0, 1), (0, 2), (0, 3), (0, 4)]), &o);
    assert_eq!(star.clustering.average, 0.0);
    assert_eq!(star.degree.histogram, vec![0, 4, 0, 0, 1]);
    assert!(close(star.paths.mean_lcc, 32.0 / 20.0, 1e-15));
    assert_eq!(
        star.degree.rattler_fraction, 1.0,
        "peeling removes the whole star"
    );

    // Path of 5 nodes: L = 2·(4·1 + 3·2 + 2·3 + 1·4)/(5·4) = 2.
    let path = metrics(None, &contacts(&[(0, 1), (1, 2), (2, 3), (3, 4)]), &o);
    assert!(close(path.paths.mean_lcc, 2.0, 1e-15));
    assert_eq!(path.paths.diameter, 4);

    // Complete graph K6: C = 1, L = 1, degree 5.
    let mut k6 = Vec::new();
    for i in 0..6 {
        for j in i + 1..6 {
            k6.push((i, j));
        }
    }
    let k = metrics(None, &contacts(&k6), &o);
    assert_eq!(
        (k.clustering.average, k.paths.mean_lcc, k.degree.mean_degree),
        (1.0, 1.0, 5.0)
    );
    assert_eq!(k.clustering.triangles, 20);

    // Two disjoint triangles: two components, L over the largest = 1, LCC fraction ½,
    // efficiency = (2 · 6 pairs at distance 1) / (6 · 5).
    let two = metrics(
        None,
        &contacts(&[(0, 1), (1, 2), (2, 0), (10, 11), (11, 12), (12, 10)]),
        &o,
    );
    assert_eq!(two.paths.components, 2);
    assert_eq!(two.paths.mean_lcc, 1.0);
    assert_eq!(two.paths.lcc_fraction, 0.5);
    assert!(close(two.paths.efficiency, 12.0 / 30.0, 1e-15));
    assert_eq!(two.clustering.average, 1.0);

    // Isolated particles count as nodes of degree 0 when listed.
    let with_isolated = metrics(
        Some(&[0, 1, 2, 3]),
        &contacts(&[(0, 1), (1, 2), (2, 0)]),
        &o,
    );
    assert_eq!(with_isolated.nodes, 4);
    assert!(close(with_isolated.clustering.average, 0.75, 1e-15));
    assert!(close(with_isolated.degree.mean_degree, 1.5, 1e-15));
}

/// Zachary's karate club (Zachary 1977), the 78 edges of networkx's karate_club_graph.
const KARATE: &[(u64, u64)] = &[
    (0, 1),
    (0, 2),
    (0, 3),
    (0, 4),
    (0, 5),
    (0, 6),
    (0, 7),
    (0, 8),
    (0, 10),
    (0, 11),
    (0, 12),
    (0, 13),
    (0, 17),
    (0, 19),
    (0, 21),
    (0, 31),
    (1, 2),
    (1, 3),
    (1, 7),
    (1, 13),
    (1, 17),
    (1, 19),
    (1, 21),
    (1, 30),
    (2, 3),
    (2, 7),
    (2, 8),
    (2, 9),
    (2, 13),
    (2, 27),
    (2, 28),
    (2, 32),
    (3, 7),
    (3, 12),
    (3, 13),
    (4, 6),
    (4, 10),
    (5, 6),
    (5, 10),
    (5, 16),
    (6, 16),
    (8, 30),
    (8, 32),
    (8, 33),
    (9, 33),
    (13, 33),
    (14, 32),
    (14, 33),
    (15, 32),
    (15, 33),
    (18, 32),
    (18, 33),
    (19, 33),
    (20, 32),
    (20, 33),
    (22, 32),
    (22, 33),
    (23, 25),
    (23, 27),
    (23, 29),
    (23, 32),
    (23, 33),
    (24, 25),
    (24, 27),
    (24, 31),
    (25, 31),
    (26, 29),
    (26, 33),
    (27, 33),
    (28, 31),
    (28, 33),
    (29, 32),
    (29, 33),
    (30, 32),
    (30, 33),
    (31, 32),
    (31, 33),
    (32, 33),
];

#[test]
fn karate_club_matches_the_published_values() {
    assert_eq!(KARATE.len(), 78);
    let m = metrics(None, &contacts(KARATE), &NetworkOptions::default());
    assert_eq!(m.nodes, 34);
    assert!(
        close(m.clustering.average, 0.5706384782, 1e-9),
        "{}",
        m.clustering.average
    );
    assert!(
        close(m.clustering.transitivity, 0.2556818182, 1e-9),
        "{}",
        m.clustering.transitivity
    );
    assert!(
        close(m.paths.mean_lcc, 2.4082, 5e-5),
        "{}",
        m.paths.mean_lcc
    );
    assert_eq!(m.paths.components, 1);
    assert_eq!(m.clustering.triangles, 45);
    // Degree histogram of the karate club graph (networkx degree_histogram).
    assert_eq!(
        m.degree.histogram,
        vec![0, 1, 11, 6, 6, 3, 2, 0, 0, 1, 1, 0, 1, 0, 0, 0, 1, 1]
    );
    assert!(close(m.degree.mean_degree, 156.0 / 34.0, 1e-12));
}

/// A random geometric graph: n points in a unit cube, edges closer than r, forces from
/// a small LCG.
fn random_geometric(n: usize, r: f64, seed: u64) -> Vec<Contact> {
    let mut rng = testkit::Lcg::new(seed);
    let mut next = || rng.uniform();
    let pts: Vec<[f64; 3]> = (0..n).map(|_| [next(), next(), next()]).collect();
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let d2: f64 = (0..3).map(|k| (pts[i][k] - pts[j][k]).powi(2)).sum();
            if d2 < r * r {
                out.push(Contact {
                    i: i as u64 * 7 + 3,
                    j: j as u64 * 7 + 3,
                    normal_force: next() * 10.0,
                    tangential_force: 0.0,
                    bonded: false,
                });
            }
        }
    }
    out
}

#[test]
fn random_geometric_graphs_match_floyd_warshall_and_triple_loops() {
    for (n, r, seed) in [(300usize, 0.12, 1u64), (250, 0.17, 2), (400, 0.10, 3)] {
        let c = random_geometric(n, r, seed);
        let o = NetworkOptions::default();
        let m = metrics(None, &c, &o);
        let g = ContactGraph::new(None, &c, &o);
        let nn = g.node_count();
        // Dense adjacency and weights.
        let mut adj = vec![vec![false; nn]; nn];
        let mut w = vec![vec![0.0; nn]; nn];
        let mut wmax: f64 = 0.0;
        for (a, b, f) in g.edges() {
            adj[a][b] = true;
            adj[b][a] = true;
            w[a][b] = f;
            w[b][a] = f;
            wmax = wmax.max(f);
        }
        // Floyd–Warshall distances.
        const INF: u32 = u32::MAX / 2;
        let mut d = vec![vec![INF; nn]; nn];
        for i in 0..nn {
            d[i][i] = 0;
            for j in 0..nn {
                if adj[i][j] {
                    d[i][j] = 1;
                }
            }
        }
        for k in 0..nn {
            for i in 0..nn {
                for j in 0..nn {
                    if d[i][k] + d[k][j] < d[i][j] {
                        d[i][j] = d[i][k] + d[k][j];
                    }
                }
            }
        }
        // Components from the distances; the largest one.
        let mut comp = vec![usize::MAX; nn];
        let mut sizes = Vec::new();
        for i in 0..nn {
            if comp[i] == usize::MAX {
                let c = sizes.len();
                let mut size = 0;
                for j in 0..nn {
                    if d[i][j] < INF {
                        comp[j] = c;
                        size += 1;
                    }
                }
                sizes.push(size);
            }
        }
        let big = (0..sizes.len())
            .max_by_key(|&c| (sizes[c], std::cmp::Reverse(c)))
            .unwrap();
        let (mut sum_lcc, mut pairs_lcc, mut sum_all, mut pairs_all, mut inv) =
            (0u64, 0u64, 0u64, 0u64, 0.0);
        for i in 0..nn {
            for j in 0..nn {
                if i != j && d[i][j] < INF {
                    sum_all += d[i][j] as u64;
                    pairs_all += 1;
                    inv += 1.0 / d[i][j] as f64;
                    if comp[i] == big {
                        sum_lcc += d[i][j] as u64;
                        pairs_lcc += 1;
                    }
                }
            }
        }
        assert!(
            sizes.len() > 1,
            "the test graphs should include disconnected pieces"
        );
        assert!(close(
            m.paths.mean_lcc,
            sum_lcc as f64 / pairs_lcc as f64,
            1e-12
        ));
        assert!(close(
            m.paths.mean_connected,
            sum_all as f64 / pairs_all as f64,
            1e-12
        ));
        assert!(close(
            m.paths.efficiency,
            inv / (nn * (nn - 1)) as f64,
            1e-12
        ));
        assert_eq!(m.paths.components, sizes.len());
        // Triple loops for triangles and (weighted) clustering.
        let (mut csum, mut wsum, mut tri, mut triples) = (0.0, 0.0, 0u64, 0u64);
        for i in 0..nn {
            let k = (0..nn).filter(|&j| adj[i][j]).count();
            let (mut t, mut wt) = (0u64, 0.0);
            for j in 0..nn {
                for h in 0..nn {
                    if adj[i][j] && adj[i][h] && adj[j][h] {
                        t += 1;
                        wt += (w[i][j] / wmax * w[i][h] / wmax * w[j][h] / wmax).cbrt();
                    }
                }
            }
            if k >= 2 {
                csum += t as f64 / (k * (k - 1)) as f64;
                wsum += wt / (k * (k - 1)) as f64;
            }
            tri += t;
            triples += (k * k.saturating_sub(1)) as u64;
        }
        assert!(close(m.clustering.average, csum / nn as f64, 1e-12));
        assert!(close(
            m.clustering.weighted_average,
            wsum / nn as f64,
            1e-12
        ));
        assert!(close(
            m.clustering.transitivity,
            tri as f64 / triples as f64,
            1e-12
        ));
        assert_eq!(m.clustering.triangles, tri / 6);
        // Strong contacts: above the mean force.
        let forces: Vec<f64> = g.edges().map(|e| e.2).collect();
        let mean = forces.iter().sum::<f64>() / forces.len() as f64;
        assert_eq!(
            m.chains.strong_count,
            forces.iter().filter(|&&f| f > mean).count()
        );
    }
}

#[test]
fn metrics_do_not_depend_on_the_thread_count() {
    let c = random_geometric(600, 0.09, 9);
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
            .install(|| metrics(None, &c, &NetworkOptions::default()))
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn rupture_and_reorganisation_between_two_hand_made_snapshots() {
    let f = |i, j, normal_force| Contact {
        i,
        j,
        normal_force,
        tangential_force: 0.0,
        bonded: true,
    };
    // Mean force before: (10 + 10 + 1 + 1 + 2)/5 = 4.8: strong (1,2), (2,3).
    let before = [
        f(1, 2, 10.0),
        f(2, 3, 10.0),
        f(3, 4, 1.0),
        f(4, 5, 1.0),
        f(5, 6, 2.0),
    ];
    // After: (1,2) lost, (2,3) weakened, (4,5) weak → strong, (6,7) new and strong, (3,4) weak.
    // Mean: (1 + 1 + 9 + 2 + 9)/5 = 4.4: strong (4,5), (6,7).
    let after = [
        f(2, 3, 1.0),
        f(3, 4, 1.0),
        f(4, 5, 9.0),
        f(5, 6, 2.0),
        f(6, 7, 9.0),
    ];
    let e = evolution(&before, &after, &NetworkOptions::default());
    assert_eq!(e.ruptured_lost, vec![(1, 2)]);
    assert_eq!(e.ruptured_weakened, vec![(2, 3)]);
    assert_eq!(e.reorganised_from_weak, vec![(4, 5)]);
    assert_eq!(e.reorganised_new, vec![(6, 7)]);
    assert_eq!(e.new_contacts, vec![(6, 7)]);
    assert_eq!(e.lost_contacts, vec![(1, 2)]);
    assert_eq!((e.ruptures(), e.reorganisations()), (2, 2));
}
