use super::*;

#[test]
fn a_graph_error_is_the_source_and_not_repeated() {
    use std::error::Error;
    let e = HierarchyError::Graph(GraphError::Singular);
    let source = e.source().expect("the graph's error").to_string();
    assert_eq!(source, GraphError::Singular.to_string());
    assert!(!e.to_string().contains(&source), "{e}");
    let chain = crate::error_with_causes(&crate::PipelineError::Hierarchy(e));
    assert_eq!(
        chain,
        format!(
            "the global level (local maps, pose graph) failed: \
             the pose graph refused the closed map: {source}"
        )
    );
}

/// A hierarchy whose graph holds `n` bases along a straight line 2 m apart, joined by exact
/// sequential edges with σ 1 cm, 0.2°.
fn chain(n: usize) -> Hierarchy {
    let mut h = Hierarchy::new(HierarchyConfig {
        enabled: true,
        ..HierarchyConfig::default()
    })
    .unwrap();
    let step = Pose2::new(2.0, 0.0, 0.1);
    let cov = Matrix3::from_diagonal(&nalgebra::Vector3::new(
        1e-4,
        1e-4,
        0.2f64.to_radians().powi(2),
    ));
    for k in 1..n {
        let prev = h.graph.node(k - 1);
        h.graph.add_node(prev.compose(&step)).unwrap();
        h.graph
            .add_edge(k - 1, k, step, &cov, EdgeKind::Sequential)
            .unwrap();
    }
    h
}

fn exact(h: &Hierarchy, from: usize, to: usize) -> Candidate {
    Candidate {
        from,
        to,
        measurement: h.graph.node(from).between(&h.graph.node(to)),
        covariance: Matrix3::from_diagonal(&nalgebra::Vector3::new(
            4e-4,
            4e-4,
            0.5f64.to_radians().powi(2),
        )),
    }
}

#[test]
fn a_cycle_of_two_right_matches_is_consistent_and_a_wrong_one_is_not() {
    let mut h = chain(30);
    let a = exact(&h, 2, 20);
    let b = exact(&h, 3, 21);
    assert!(h.consistent(&a, &b).unwrap());
    // The second match off by 30 cm: a look-alike place.
    let mut wrong = b;
    wrong.measurement = wrong.measurement.compose(&Pose2::new(0.3, 0.0, 0.0));
    assert!(!h.consistent(&a, &wrong).unwrap());
    // Off by 3°.
    let mut turned = b;
    turned.measurement = turned.measurement.compose(&Pose2::new(0.0, 0.0, 0.05));
    assert!(!h.consistent(&a, &turned).unwrap());
}

#[test]
fn a_lone_match_waits_for_a_partner_and_a_wrong_one_never_enters() {
    let mut h = chain(30);
    let loops = |h: &Hierarchy| {
        h.graph
            .edges()
            .iter()
            .filter(|e| e.kind == EdgeKind::Loop)
            .count()
    };
    assert_eq!(h.confirm(exact(&h, 2, 20)).unwrap(), 0, "waits");
    assert_eq!(loops(&h), 0);
    let mut wrong = exact(&h, 9, 21);
    wrong.measurement = wrong.measurement.compose(&Pose2::new(0.5, 0.2, 0.1));
    assert_eq!(h.confirm(wrong).unwrap(), 0, "no partner agrees");
    assert_eq!(h.confirm(exact(&h, 3, 21)).unwrap(), 2, "both enter");
    assert_eq!(loops(&h), 2);
    // Agrees with an edge already in the graph: enters at once.
    assert_eq!(h.confirm(exact(&h, 4, 22)).unwrap(), 1);
    // A match far along the chain from every other one waits.
    assert_eq!(h.confirm(exact(&h, 0, 28)).unwrap(), 0);
    assert_eq!(loops(&h), 3);
    assert_eq!(h.loop_stats().accepted, 3);
}

/// Loop edges `from → to` (pairs) that all see map `to` shifted by `shift` against the
/// exact chain, as a slip of the front end between maps 19 and 20 or a look-alike place.
fn shifted(h: &mut Hierarchy, pairs: &[(usize, usize)], shift: f64) -> usize {
    let first = h.graph.edges().len();
    let slip = Pose2::new(shift, 0.0, 0.0);
    for &(from, to) in pairs {
        let mut c = exact(h, from, to);
        // The maps from 20 on sit `shift` farther along the first map's x axis.
        let w = h.graph.node(0).compose(&slip);
        c.measurement = h
            .graph
            .node(from)
            .between(&w.compose(&h.graph.node(0).between(&h.graph.node(to))));
        h.add_loop(&c).unwrap();
    }
    first
}

fn active_loops(h: &Hierarchy) -> usize {
    h.edge_count(EdgeKind::Loop, true)
}

#[test]
fn a_pair_of_loop_edges_cannot_break_the_chain() {
    let mut h = chain(30);
    let first = shifted(&mut h, &[(2, 20), (3, 21)], 1.0);
    let mut report = CloseReport::default();
    h.settle(first, &mut report).unwrap();
    assert_eq!(active_loops(&h), 0, "{report:?}");
    assert_eq!(report.loops_rejected, 2);
}

#[test]
fn several_consistent_loop_edges_from_two_maps_outvote_a_slip() {
    let mut h = chain(30);
    let first = shifted(&mut h, &[(2, 20), (3, 20), (3, 21), (4, 21)], 1.0);
    let mut report = CloseReport::default();
    h.settle(first, &mut report).unwrap();
    assert_eq!(active_loops(&h), 4, "{report:?}");
    // The chain broke between 19 and 20, where the slip is.
    let seq = h
        .graph
        .edges()
        .iter()
        .position(|e| e.kind == EdgeKind::Sequential && e.from == 19)
        .unwrap();
    assert!(h.graph.edge_chi2(seq) > h.gate_chi2);
}

#[test]
fn clouds_keep_their_spacing_and_capacity() {
    let mut h = Hierarchy::new(HierarchyConfig {
        enabled: true,
        cloud_points: 16,
        ..HierarchyConfig::default()
    })
    .unwrap();
    let pose = Pose2::new(1.0, 0.0, std::f64::consts::FRAC_PI_2);
    // Points 1 cm apart along x: one in five is kept at 5 cm spacing.
    h.add_points(&pose, (0..40).map(|k| Vector2::new(0.01 * k as f64, 0.0)));
    let c = h.cloud(0);
    assert_eq!(c.len(), 8);
    assert!(
        (c[1] - Vector2::new(1.0, 0.05)).norm() < 1e-12,
        "{:?}",
        c[1]
    );
    h.add_points(&pose, (0..400).map(|k| Vector2::new(0.1 * k as f64, 1.0)));
    assert_eq!(h.cloud(0).len(), 16, "capped at cloud_points");
}

#[test]
fn closing_a_map_adds_the_sequential_edge() {
    let mut h = Hierarchy::new(HierarchyConfig {
        enabled: true,
        ..HierarchyConfig::default()
    })
    .unwrap();
    let end = Pose2::new(2.0, 0.5, 0.3);
    let r = h
        .close(&end, &(Matrix3::identity() * 1e-4))
        .unwrap()
        .unwrap();
    assert_eq!((r.map, h.maps(), h.current()), (1, 2, 1));
    assert_eq!(h.base(1), end);
    let local = Pose2::new(1.0, 0.0, 0.0);
    assert_eq!(h.to_world(1, &local), end.compose(&local));
}

#[test]
fn bad_values_are_rejected() {
    let ok = HierarchyConfig::default();
    assert!(ok.validate().is_ok());
    for bad in [
        HierarchyConfig {
            local_map_travel_m: 0.0,
            ..ok.clone()
        },
        HierarchyConfig {
            local_map_travel_m: f64::NAN,
            ..ok.clone()
        },
        HierarchyConfig {
            confirm_window: 0,
            ..ok.clone()
        },
        HierarchyConfig {
            max_candidates: 17,
            ..ok.clone()
        },
        HierarchyConfig {
            min_score: 1.5,
            ..ok.clone()
        },
        HierarchyConfig {
            loop_gate_probability: 1.0,
            ..ok.clone()
        },
        HierarchyConfig {
            cloud_points: 1 << 20,
            ..ok.clone()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
}
