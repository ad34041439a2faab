//! Zero allocation in add_node / add_edge / optimize / relative_covariance / innovation_chi2 /
//! clear after construction (counting allocator).

use fsg_core::global::graph::{EdgeKind, PoseGraph, PoseGraphConfig};
use fsg_core::Pose2;
use nalgebra::{Matrix3, Vector3};

#[global_allocator]
static GLOBAL: fsg_tests::CountingAllocator = fsg_tests::CountingAllocator;

#[test]
fn graph_calls_allocate_nothing_after_construction() {
    const N: usize = 60;
    let mut g = PoseGraph::new(PoseGraphConfig {
        max_nodes: N,
        max_edges: 2 * N,
        ..PoseGraphConfig::default()
    })
    .unwrap();
    let c = Matrix3::new(1e-3, 1e-4, 0.0, 1e-4, 5e-4, 1e-5, 0.0, 1e-5, 1e-4);
    // A circle of N nodes, odometry biased so the loops have work to do; every 5th node closes
    // a loop to the first lap-like neighbour, one wrong loop edge for the kernel.
    let step = Pose2::new(1.0, 0.0, 2.0 * std::f64::consts::PI / N as f64);
    let biased = step.compose(&Pose2::new(0.01, 0.005, 0.002));
    let before = fsg_tests::allocations();
    for round in 0..2 {
        g.clear();
        let mut x = Pose2::IDENTITY;
        g.add_node(x).unwrap();
        for k in 1..N {
            x = x.compose(&biased);
            g.add_node(x).unwrap();
            g.add_edge(k - 1, k, biased, &c, EdgeKind::Sequential)
                .unwrap();
        }
        let mut truth = Pose2::IDENTITY;
        for k in 1..N {
            truth = truth.compose(&step);
            if k % 5 == 0 {
                g.add_edge(0, k, truth, &c, EdgeKind::Loop).unwrap();
            }
        }
        let bad = g
            .add_edge(3, 40, Pose2::new(5.0, 1.0, 0.3), &c, EdgeKind::Loop)
            .unwrap();
        let r = g.optimize().unwrap();
        assert!(
            r.converged && r.final_cost < r.initial_cost,
            "{round}: {r:?}"
        );
        assert!(g.edge_chi2(bad) > 100.0);
        g.set_edge_active(bad, false);
        g.optimize().unwrap();
        // Covariances and candidate gating (the factor, then the solves).
        let cov = g.relative_covariance(7, 33).unwrap();
        assert!(cov[(0, 0)] > 0.0);
        let d2 = g
            .innovation_chi2(2, 50, &Pose2::new(1.0, 2.0, 0.1), &c)
            .unwrap();
        assert!(d2.is_finite());
        // Errors allocate nothing either.
        assert!(g.add_edge(0, N + 3, step, &c, EdgeKind::Loop).is_err());
        assert!(g
            .add_edge(
                0,
                1,
                step,
                &Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0)),
                EdgeKind::Loop
            )
            .is_err());
    }
    let n = fsg_tests::allocations() - before;
    assert_eq!(
        n, 0,
        "{n} allocations in two rounds of graph building and optimisation"
    );
}
