use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_pose(rng: &mut ChaCha8Rng, t: f64) -> Pose2 {
    Pose2::new(
        rng.gen_range(-t..t),
        rng.gen_range(-t..t),
        rng.gen_range(-3.0..3.0),
    )
}

/// Central differences of the residual under right perturbations of each node.
#[test]
fn jacobians_match_central_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let h = 1e-6;
    for case in 0..200 {
        let xi = random_pose(&mut rng, 10.0);
        let xj = random_pose(&mut rng, 10.0);
        // Half the cases near the solution (small residual), half far from it.
        let z = if case % 2 == 0 {
            xi.between(&xj).compose(&Pose2::new(0.01, -0.02, 0.005))
        } else {
            random_pose(&mut rng, 5.0)
        };
        let (r, ji, jj) = edge_jacobians(&xi, &xj, &z);
        assert!((r - edge_residual(&xi, &xj, &z)).norm() < 1e-15);
        let mut ni = Matrix3::zeros();
        let mut nj = Matrix3::zeros();
        for c in 0..3 {
            let mut d = Vector3::zeros();
            d[c] = h;
            let dp = Pose2::from_vector(&d);
            let dm = Pose2::from_vector(&-d);
            let diff = |a: Vector3<f64>, b: Vector3<f64>| {
                let mut v = (a - b) / (2.0 * h);
                v[2] = wrap_angle(a[2] - b[2]) / (2.0 * h);
                v
            };
            ni.set_column(
                c,
                &diff(
                    edge_residual(&xi.compose(&dp), &xj, &z),
                    edge_residual(&xi.compose(&dm), &xj, &z),
                ),
            );
            nj.set_column(
                c,
                &diff(
                    edge_residual(&xi, &xj.compose(&dp), &z),
                    edge_residual(&xi, &xj.compose(&dm), &z),
                ),
            );
        }
        let mut nz = Matrix3::zeros();
        for c in 0..3 {
            let mut d = Vector3::zeros();
            d[c] = h;
            let (dp, dm) = (Pose2::from_vector(&d), Pose2::from_vector(&-d));
            let (a, b) = (
                edge_residual(&xi, &xj, &z.compose(&dp)),
                edge_residual(&xi, &xj, &z.compose(&dm)),
            );
            let mut v = (a - b) / (2.0 * h);
            v[2] = wrap_angle(a[2] - b[2]) / (2.0 * h);
            nz.set_column(c, &v);
        }
        let e = z.inverse().compose(&xi.between(&xj));
        let (jr, jz) = innovation_jacobians(&e);
        let tol = 1e-6 * (1.0 + ji.abs().max());
        assert!((ni - ji).abs().max() < tol, "case {case}: {ni} vs {ji}");
        assert!((nj - jj).abs().max() < tol, "case {case}: {nj} vs {jj}");
        assert!((jr - jj).abs().max() < 1e-12);
        assert!((nz - jz).abs().max() < tol, "case {case}: {nz} vs {jz}");
    }
}

#[test]
fn default_config_is_valid_and_bad_values_are_rejected() {
    PoseGraphConfig::default().validate().unwrap();
    let bad = [
        PoseGraphConfig {
            max_nodes: 0,
            ..Default::default()
        },
        PoseGraphConfig {
            max_nodes: MAX_NODES_LIMIT + 1,
            ..Default::default()
        },
        PoseGraphConfig {
            max_edges: 0,
            ..Default::default()
        },
        PoseGraphConfig {
            max_iterations: 0,
            ..Default::default()
        },
        PoseGraphConfig {
            robust_kernel: f64::NAN,
            ..Default::default()
        },
        PoseGraphConfig {
            robust_kernel: -1.0,
            ..Default::default()
        },
        PoseGraphConfig {
            tolerance: f64::INFINITY,
            ..Default::default()
        },
    ];
    for c in bad {
        assert!(c.validate().is_err(), "{c:?}");
        assert!(PoseGraph::new(c).is_err());
    }
    // The default kernel width is √χ²₃(0.99).
    let q = crate::chi2::chi2_quantile(0.99, 3).sqrt();
    assert!(
        (PoseGraphConfig::default().robust_kernel - q).abs() < 1e-3,
        "{q}"
    );
}

fn small() -> PoseGraph {
    PoseGraph::new(PoseGraphConfig {
        max_nodes: 3,
        max_edges: 2,
        ..Default::default()
    })
    .unwrap()
}

#[test]
fn bad_input_gives_typed_errors() {
    let mut g = small();
    let c = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-5));
    let u = Pose2::new(1.0, 0.0, 0.0);
    assert_eq!(
        g.add_node(Pose2 {
            x: f64::NAN,
            y: 0.0,
            phi: 0.0
        }),
        Err(GraphError::NotFinite)
    );
    assert_eq!(g.add_node(Pose2::IDENTITY), Ok(0));
    assert_eq!(
        g.add_edge(0, 1, u, &c, EdgeKind::Sequential),
        Err(GraphError::UnknownNode(1))
    );
    assert_eq!(g.add_node(u), Ok(1));
    assert_eq!(g.add_node(u.compose(&u)), Ok(2));
    assert_eq!(g.add_node(u), Err(GraphError::NodesFull));
    assert_eq!(
        g.add_edge(1, 1, u, &c, EdgeKind::Loop),
        Err(GraphError::SelfLoop(1))
    );
    let nan = Pose2 {
        x: 1.0,
        y: f64::INFINITY,
        phi: 0.0,
    };
    assert_eq!(
        g.add_edge(0, 1, nan, &c, EdgeKind::Sequential),
        Err(GraphError::NotFinite)
    );
    let mut cn = c;
    cn[(2, 2)] = f64::NAN;
    assert_eq!(
        g.add_edge(0, 1, u, &cn, EdgeKind::Sequential),
        Err(GraphError::NotFinite)
    );
    for bad in [
        Matrix3::zeros(),
        Matrix3::from_diagonal(&Vector3::new(1e-4, -1e-4, 1e-5)),
        Matrix3::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        Matrix3::new(1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        Matrix3::from_diagonal(&Vector3::new(1e-320, 1.0, 1.0)),
    ] {
        assert_eq!(
            g.add_edge(0, 1, u, &bad, EdgeKind::Sequential),
            Err(GraphError::NotPositiveDefinite),
            "{bad}"
        );
    }
    assert!(g.edges().is_empty());
    // Node 2 is not connected to the gauge: singular.
    assert_eq!(g.add_edge(0, 1, u, &c, EdgeKind::Sequential), Ok(0));
    assert_eq!(g.optimize(), Err(GraphError::Singular));
    assert_eq!(g.add_edge(1, 2, u, &c, EdgeKind::Sequential), Ok(1));
    assert_eq!(
        g.add_edge(0, 2, u, &c, EdgeKind::Loop),
        Err(GraphError::EdgesFull)
    );
    let r = g.optimize().unwrap();
    assert!(r.converged && r.final_cost < 1e-20, "{r:?}");
    // An inactive edge disconnects node 2 again.
    g.set_edge_active(1, false);
    g.set_edge_active(99, false);
    assert_eq!(g.optimize(), Err(GraphError::Singular));
    assert!(g.set_node(5, u).is_err());
    assert!(g
        .set_node(
            1,
            Pose2 {
                x: f64::NAN,
                y: 0.0,
                phi: 0.0
            }
        )
        .is_err());
    for e in GraphError::NodesFull.to_string().chars().take(1) {
        assert!(e.is_alphabetic());
    }
    g.clear();
    assert!(g.is_empty() && g.edges().is_empty());
}

/// A chain plus a loop edge, solved exactly when the measurements agree; the closed form of
/// the two-node case checks the factor and the solve.
#[test]
fn exact_measurements_are_reproduced() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = 40;
    let truth: Vec<Pose2> = (0..n)
        .map(|k| {
            let a = k as f64 * 0.3;
            Pose2::new(5.0 * a.cos(), 5.0 * a.sin(), a + 1.5)
        })
        .collect();
    let mut g = PoseGraph::new(PoseGraphConfig::default()).unwrap();
    for (k, t) in truth.iter().enumerate() {
        // Start far from the truth (0.5 m, 0.3 rad).
        let init = if k == 0 {
            *t
        } else {
            t.compose(&Pose2::new(
                rng.gen_range(-0.5..0.5),
                rng.gen_range(-0.5..0.5),
                rng.gen_range(-0.3..0.3),
            ))
        };
        g.add_node(init).unwrap();
    }
    let c = Matrix3::new(1e-4, 2e-5, 0.0, 2e-5, 2e-4, 1e-6, 0.0, 1e-6, 1e-5);
    for k in 1..n {
        g.add_edge(
            k - 1,
            k,
            truth[k - 1].between(&truth[k]),
            &c,
            EdgeKind::Sequential,
        )
        .unwrap();
    }
    for (a, b) in [(0, 20), (5, 35), (39, 2), (12, 30)] {
        g.add_edge(a, b, truth[a].between(&truth[b]), &c, EdgeKind::Loop)
            .unwrap();
    }
    let r = g.optimize().unwrap();
    assert!(r.converged, "{r:?}");
    assert!(r.final_cost < 1e-12 && r.initial_cost > 1e3, "{r:?}");
    for (k, t) in truth.iter().enumerate() {
        let d = t.between(&g.node(k));
        assert!(d.to_vector().norm() < 1e-7, "node {k}: {d:?}");
    }
}

/// The normal equations on the factor's structure against a dense assembly from the
/// edges, the sparse factor and solve against nalgebra's dense Cholesky of them, and the
/// covariance against the dense inverse.
#[test]
fn sparse_factor_matches_a_dense_reference() {
    use nalgebra::{DMatrix, DVector};
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let n = 30;
    let mut g = PoseGraph::new(PoseGraphConfig {
        max_nodes: n,
        ..Default::default()
    })
    .unwrap();
    let c = Matrix3::new(1e-3, 1e-4, 2e-5, 1e-4, 5e-4, 1e-5, 2e-5, 1e-5, 1e-4);
    for _ in 0..n {
        g.add_node(random_pose(&mut rng, 5.0)).unwrap();
    }
    for k in 1..n {
        let z = random_pose(&mut rng, 2.0);
        g.add_edge(k - 1, k, z, &c, EdgeKind::Sequential).unwrap();
    }
    for _ in 0..8 {
        let a = rng.gen_range(0..n);
        let b = (a + rng.gen_range(2..n - 1)) % n;
        let z = random_pose(&mut rng, 2.0);
        g.add_edge(a, b, z, &c, EdgeKind::Loop).unwrap();
    }
    // An edge to the gauge and a robust loop edge far off, so that the weights matter.
    g.add_edge(0, 9, random_pose(&mut rng, 2.0), &c, EdgeKind::Loop)
        .unwrap();
    let nv = 3 * (n - 1);
    let mut h = DMatrix::zeros(nv, nv);
    let mut b_ref = DVector::zeros(nv);
    for e in g.edges() {
        let (r, ji, jj) = edge_jacobians(&g.node(e.from), &g.node(e.to), &e.measurement);
        let om = e.information * g.weight(e.kind, r.dot(&(e.information * r)));
        let mut jac = DMatrix::zeros(3, nv);
        for (k, jk) in [(e.from, ji), (e.to, jj)] {
            if k > 0 {
                jac.fixed_view_mut::<3, 3>(0, 3 * (k - 1)).copy_from(&jk);
            }
        }
        let omd = DMatrix::from_column_slice(3, 3, om.as_slice());
        h += jac.transpose() * &omd * &jac;
        b_ref += jac.transpose() * &omd * DVector::from_column_slice(r.as_slice());
    }
    g.analyse();
    g.linearise(nv);
    let assembled = g.chol.dense();
    assert!((&assembled - &h).amax() < 1e-9 * h.amax());
    let b = DVector::from_column_slice(&g.b[..nv]);
    assert!((&b - &b_ref).amax() < 1e-9 * (1.0 + b_ref.amax()));
    // Fewer blocks than the lower triangle: the order keeps the fill down.
    assert!(
        g.chol.blocks() < (n - 1) * (n - 2) / 2,
        "{}",
        g.chol.blocks()
    );
    g.factor().unwrap();
    g.solve(nv);
    let chol = h.clone().cholesky().unwrap();
    let dx = chol.solve(&(-b));
    let err = (DVector::from_column_slice(&g.dx[..nv]) - &dx).amax();
    assert!(err < 1e-9 * (1.0 + dx.amax()), "{err}");
    // Covariance of node 7 (gauge frame) and of x_{4,19}.
    let inv = chol.inverse();
    let c7 = g.relative_covariance(0, 7).unwrap();
    let block = inv.fixed_view::<3, 3>(18, 18).into_owned();
    assert!(
        (c7 - block).abs().max() < 1e-9 * block.abs().max(),
        "{c7} {block}"
    );
    let c = g.relative_covariance(4, 19).unwrap();
    let (xi, xj) = (g.node(4), g.node(19));
    let (_, ji, jj) = edge_jacobians(&xi, &xj, &xi.between(&xj));
    let mut s = DMatrix::zeros(6, 6);
    for (r, rr) in [(0, 9), (3, 54)] {
        for (q, qq) in [(0, 9), (3, 54)] {
            for a in 0..3 {
                for bb in 0..3 {
                    s[(r + a, q + bb)] = inv[(rr + a, qq + bb)];
                }
            }
        }
    }
    let mut jac = DMatrix::zeros(3, 6);
    for a in 0..3 {
        for bb in 0..3 {
            jac[(a, bb)] = ji[(a, bb)];
            jac[(a, 3 + bb)] = jj[(a, bb)];
        }
    }
    let reference = &jac * s * jac.transpose();
    let scale = reference.amax();
    for a in 0..3 {
        for bb in 0..3 {
            assert!((c[(a, bb)] - reference[(a, bb)]).abs() < 1e-9 * scale);
        }
    }
    assert_eq!(g.relative_covariance(3, 3).unwrap(), Matrix3::zeros());
    assert_eq!(g.relative_covariance(3, n), Err(GraphError::UnknownNode(n)));
}

/// Two laps of a 60-node circle with exact measurements, initialised from a chain whose
/// heading drifts 0.01 or 0.02 rad per node (1.2 or 2.4 rad by the end): the optimum is the
/// truth. Least squares converges from both; the robust kernel, which at first down-weights
/// the correct but far-off loop edges, from 1.2 rad within the default iterations (measured:
/// 11 iterations; 23 from 2.4 rad, and no convergence in 30 from 4.8 rad).
#[test]
fn converges_from_a_drifted_chain() {
    let n = 60;
    let step = Pose2::new(1.0, 0.0, 2.0 * std::f64::consts::PI / n as f64);
    let c = Matrix3::from_diagonal(&Vector3::new(1e-3, 1e-3, 1e-4));
    let cl = Matrix3::from_diagonal(&Vector3::new(4e-4, 4e-4, 2.5e-5));
    for (bias, kernel) in [(0.01, 0.0), (0.02, 0.0), (0.01, 3.368)] {
        let mut g = PoseGraph::new(PoseGraphConfig {
            robust_kernel: kernel,
            ..Default::default()
        })
        .unwrap();
        let (mut x, mut t) = (Pose2::IDENTITY, Pose2::IDENTITY);
        let mut truth = vec![t];
        g.add_node(x).unwrap();
        for k in 1..2 * n {
            x = x.compose(&step.compose(&Pose2::new(0.0, 0.0, bias)));
            t = t.compose(&step);
            truth.push(t);
            g.add_node(x).unwrap();
            g.add_edge(k - 1, k, step, &c, EdgeKind::Sequential)
                .unwrap();
        }
        for k in (n..2 * n).step_by(6) {
            g.add_edge(k - n, k, Pose2::IDENTITY, &cl, EdgeKind::Loop)
                .unwrap();
        }
        let r = g.optimize().unwrap();
        assert!(r.converged, "bias {bias}, c {kernel}: {r:?}");
        for (k, t) in truth.iter().enumerate() {
            let d = t.between(&g.node(k)).to_vector().norm();
            assert!(d < 1e-9, "bias {bias}, c {kernel}, node {k}: {d}");
        }
    }
}
