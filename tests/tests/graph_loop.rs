//! The pose graph against ground truth: a robot driving twice around a square, sequential edges
//! with noise drawn from their covariance, loop edges between the two laps.

use fsg_core::chi2::chi2_quantile;
use fsg_core::global::graph::{EdgeKind, PoseGraph, PoseGraphConfig};
use fsg_core::Pose2;
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Nodes per side of the square (2 m apart) and laps.
const SIDE: usize = 10;
const LAPS: usize = 2;

/// True base locations: `LAPS` laps of a 20 m square, counter-clockwise, node 0 at the origin.
fn truth() -> Vec<Pose2> {
    let mut v = Vec::new();
    let mut x = Pose2::IDENTITY;
    for k in 0..4 * SIDE * LAPS {
        v.push(x);
        let turn = if k % SIDE == SIDE - 1 {
            std::f64::consts::FRAC_PI_2
        } else {
            0.0
        };
        x = x.compose(&Pose2::new(2.0, 0.0, turn));
    }
    v
}

/// Sequential edges: σ 3 cm along, 2 cm across, 0.01 rad, correlated (a local map's robot
/// estimate); loop edges: 2 cm, 2 cm, 0.005 rad.
fn seq_cov() -> Matrix3<f64> {
    Matrix3::new(9e-4, 1e-4, 0.0, 1e-4, 4e-4, 5e-5, 0.0, 5e-5, 1e-4)
}
fn loop_cov() -> Matrix3<f64> {
    Matrix3::new(4e-4, 0.0, 0.0, 0.0, 4e-4, 2e-5, 0.0, 2e-5, 2.5e-5)
}

/// `z` with `x_ij = z ⊕ d`, `d ~ N(0, c)`.
fn measure(xij: &Pose2, c: &Matrix3<f64>, rng: &mut ChaCha8Rng) -> Pose2 {
    let l = c.cholesky().unwrap().l();
    let n = Vector3::from_fn(|_, _| StandardNormal.sample(rng));
    let d = Pose2::from_vector(&(l * n));
    xij.compose(&d.inverse())
}

/// Loop edges: every node of lap 2 to the node of lap 1 at the same place (every
/// `loop_every`-th).
fn loop_pairs(loop_every: usize) -> Vec<(usize, usize)> {
    let lap = 4 * SIDE;
    (lap..LAPS * lap)
        .step_by(loop_every)
        .map(|k| (k - lap, k))
        .collect()
}

/// The graph initialised by composing the sequential measurements (odometry only); returns it
/// with its number of edges.
fn build(config: PoseGraphConfig, truth: &[Pose2], loop_every: usize, seed: u64) -> PoseGraph {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut g = PoseGraph::new(config).unwrap();
    let mut x = truth[0];
    g.add_node(x).unwrap();
    let mut seq = Vec::new();
    for k in 1..truth.len() {
        let z = measure(&truth[k - 1].between(&truth[k]), &seq_cov(), &mut rng);
        x = x.compose(&z);
        g.add_node(x).unwrap();
        seq.push(z);
    }
    for (k, z) in seq.iter().enumerate() {
        g.add_edge(k, k + 1, *z, &seq_cov(), EdgeKind::Sequential)
            .unwrap();
    }
    for (a, b) in loop_pairs(loop_every) {
        // Half of them measured the other way round.
        let (a, b) = if b % 2 == 0 { (a, b) } else { (b, a) };
        let z = measure(&truth[a].between(&truth[b]), &loop_cov(), &mut rng);
        g.add_edge(a, b, z, &loop_cov(), EdgeKind::Loop).unwrap();
    }
    g
}

/// RMS position error (m) of the graph's nodes against the truth.
fn rms(g: &PoseGraph, truth: &[Pose2]) -> f64 {
    let s: f64 = truth
        .iter()
        .enumerate()
        .map(|(k, t)| (g.node(k).translation() - t.translation()).norm_squared())
        .sum();
    (s / truth.len() as f64).sqrt()
}

/// Largest distance (m) between the positions of the same node in two graphs.
fn max_shift(a: &PoseGraph, b: &PoseGraph) -> f64 {
    (0..a.len())
        .map(|k| (a.node(k).translation() - b.node(k).translation()).norm())
        .fold(0.0, f64::max)
}

fn chi2_total(g: &PoseGraph) -> f64 {
    (0..g.edges().len()).map(|e| g.edge_chi2(e)).sum()
}

fn least_squares() -> PoseGraphConfig {
    PoseGraphConfig {
        robust_kernel: 0.0,
        ..PoseGraphConfig::default()
    }
}

/// Monte Carlo: the error to the truth drops far below the odometry-only error, and the χ² of
/// the least-squares solution follows χ² with `3m − 3(n − 1)` degrees of freedom.
#[test]
fn loop_closure_beats_odometry_and_chi2_matches_the_dof() {
    const RUNS: u64 = 40;
    let truth = truth();
    let n = truth.len();
    let (mut odo, mut ls, mut robust, mut chi2) = (0.0, 0.0, 0.0, 0.0);
    let mut dof = 0;
    for seed in 0..RUNS {
        let mut g = build(least_squares(), &truth, 2, seed);
        let m = g.edges().len();
        dof = 3 * (m - (n - 1));
        odo += rms(&g, &truth);
        let r = g.optimize().unwrap();
        assert!(r.converged && r.iterations <= 10, "seed {seed}: {r:?}");
        assert!((r.final_cost - chi2_total(&g)).abs() < 1e-9 * r.final_cost);
        ls += rms(&g, &truth);
        chi2 += r.final_cost;

        let mut h = build(PoseGraphConfig::default(), &truth, 2, seed);
        let r = h.optimize().unwrap();
        assert!(r.converged, "seed {seed}: {r:?}");
        robust += rms(&h, &truth);
    }
    let (odo, ls, robust) = (odo / RUNS as f64, ls / RUNS as f64, robust / RUNS as f64);
    eprintln!("RMS error: odometry {odo:.3} m, LS {ls:.4} m, robust {robust:.4} m");
    assert!(ls < 0.2 * odo, "LS {ls} vs odometry {odo}");
    // The kernel costs little on inliers.
    assert!(robust < 1.1 * ls, "robust {robust} vs LS {ls}");
    // Σ of RUNS independent χ²_dof is χ²_{RUNS·dof}: a two-sided 99.8 % interval.
    let total_dof = RUNS as u32 * dof as u32;
    let (lo, hi) = (
        chi2_quantile(0.001, total_dof),
        chi2_quantile(0.999, total_dof),
    );
    eprintln!(
        "χ² per dof {:.3} ({lo:.0} ≤ {chi2:.0} ≤ {hi:.0})",
        chi2 / total_dof as f64
    );
    assert!(chi2 > lo && chi2 < hi, "{lo} {chi2} {hi}");
}

/// One loop edge metres off: with the robust kernel the graph stays close to the solution
/// without that edge and the edge stands out by its χ²; without the kernel the graph is bent.
#[test]
fn a_wrong_loop_edge_does_not_bend_the_graph() {
    let truth = truth();
    for seed in 0..5 {
        let mut clean = build(PoseGraphConfig::default(), &truth, 4, 100 + seed);
        clean.optimize().unwrap();
        let base = rms(&clean, &truth);

        let wrong = |config| {
            let mut g = build(config, &truth, 4, 100 + seed);
            // Node 45 said to be 2.5 m and 0.4 rad off from node 15 (the aliasing of a
            // corridor), with the confidence of a good match.
            let z = truth[15]
                .between(&truth[45])
                .compose(&Pose2::new(2.0, -1.5, 0.4));
            let e = g.add_edge(15, 45, z, &loop_cov(), EdgeKind::Loop).unwrap();
            let r = g.optimize().unwrap();
            (g, e, r)
        };
        let (g, e, r) = wrong(PoseGraphConfig::default());
        let err = rms(&g, &truth);
        let shift = max_shift(&g, &clean);
        eprintln!(
            "seed {seed}: clean {base:.4} m, wrong edge {err:.4} m (shift {shift:.4} m), its χ² {:.0}, {r:?}",
            g.edge_chi2(e)
        );
        assert!(r.converged);
        // 4 cm measured: the Cauchy influence of an edge √s = 150σ off is c²/√s ≈ 0.08σ.
        assert!(shift < 0.1, "{shift}");
        assert!(g.edge_chi2(e) > 1e4, "{}", g.edge_chi2(e));
        // The other loop edges stay within the 99.9 % gate.
        for (k, edge) in g.edges().iter().enumerate() {
            if edge.kind == EdgeKind::Loop && k != e {
                assert!(g.edge_chi2(k) < chi2_quantile(0.999, 3), "edge {k}");
            }
        }
        // Rejecting it (what the hierarchy's loop check does) gives the clean solution back.
        let mut g = g;
        g.set_edge_active(e, false);
        g.optimize().unwrap();
        assert!((rms(&g, &truth) - base).abs() < 1e-6);

        let (g, _, _) = wrong(least_squares());
        let bent = max_shift(&g, &clean);
        eprintln!("least squares: shift {bent:.4} m");
        assert!(bent > 0.5, "least squares {bent}");
    }
}

/// Same input, bit-identical output.
#[test]
fn optimisation_is_deterministic() {
    let truth = truth();
    let mut a = build(PoseGraphConfig::default(), &truth, 3, 7);
    let mut b = build(PoseGraphConfig::default(), &truth, 3, 7);
    let ra = a.optimize().unwrap();
    let rb = b.optimize().unwrap();
    assert_eq!(ra, rb);
    for k in 0..truth.len() {
        assert_eq!(a.node(k), b.node(k));
    }
}

/// Differential error `d` of an estimate `est` of the relative location `truth` (`truth = est ⊕ d`).
fn differential_error(est: &Pose2, truth: &Pose2) -> Vector3<f64> {
    let d = est.between(truth);
    Vector3::new(d.x, d.y, d.phi)
}

/// Monte Carlo NEES of relative locations with [`PoseGraph::relative_covariance`]: for each
/// pair, Σ over runs of `dᵀ C⁻¹ d` is χ² with `3 · RUNS` degrees of freedom.
#[test]
fn relative_covariances_are_consistent() {
    const RUNS: u64 = 40;
    let truth = truth();
    let pairs = [(0, 79), (15, 45), (30, 70), (5, 6), (0, 20)];
    let mut nees = [0.0; 5];
    for seed in 0..RUNS {
        let mut g = build(least_squares(), &truth, 4, 200 + seed);
        g.optimize().unwrap();
        for (p, &(i, j)) in pairs.iter().enumerate() {
            let c = g.relative_covariance(i, j).unwrap();
            let d =
                differential_error(&g.node(i).between(&g.node(j)), &truth[i].between(&truth[j]));
            nees[p] += d.dot(&(c.try_inverse().unwrap() * d));
        }
    }
    let dof = 3 * RUNS as u32;
    let (lo, hi) = (chi2_quantile(0.001, dof), chi2_quantile(0.999, dof));
    for (p, v) in nees.iter().enumerate() {
        eprintln!("pair {:?}: NEES per dof {:.3}", pairs[p], v / dof as f64);
        assert!(*v > lo && *v < hi, "{:?}: {lo} {v} {hi}", pairs[p]);
    }
}

/// [`PoseGraph::innovation_chi2`] of correct loop candidates follows χ²₃ — on a graph of
/// sequential edges only (pure drift) and on one with loops — while a wrong candidate stands
/// out; a correct candidate's own `rᵀ Ω r` before the loop closes is far larger.
#[test]
fn innovation_chi2_gates_loop_candidates() {
    const RUNS: u64 = 40;
    let truth = truth();
    let lap = 4 * SIDE;
    for with_loops in [false, true] {
        let (mut sum, mut own) = (0.0, 0.0);
        let mut count = 0u32;
        let mut min_wrong = f64::INFINITY;
        for seed in 0..RUNS {
            let mut g = build(least_squares(), &truth, 8, 300 + seed);
            if !with_loops {
                // Keep the sequential edges only.
                for e in 0..g.edges().len() {
                    if g.edges()[e].kind == EdgeKind::Loop {
                        g.set_edge_active(e, false);
                    }
                }
            }
            g.optimize().unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
            for k in [lap + 3, lap + 22, 2 * lap - 1] {
                let (i, j) = (k - lap, k);
                let z = measure(&truth[i].between(&truth[j]), &loop_cov(), &mut rng);
                sum += g.innovation_chi2(i, j, &z, &loop_cov()).unwrap();
                let r = g.node(i).between(&g.node(j));
                let e = differential_error(&z, &r);
                own += e.dot(&(loop_cov().try_inverse().unwrap() * e));
                count += 1;
            }
            let wrong = truth[15]
                .between(&truth[45])
                .compose(&Pose2::new(2.0, -1.5, 0.4));
            let d2 = g.innovation_chi2(15, 45, &wrong, &loop_cov()).unwrap();
            min_wrong = min_wrong.min(d2);
        }
        let dof = 3 * count;
        let (lo, hi) = (chi2_quantile(0.001, dof), chi2_quantile(0.999, dof));
        eprintln!(
            "loop edges {with_loops}: innovation χ² per dof {:.3}, edge-only {:.1}, wrong ≥ {min_wrong:.0}",
            sum / dof as f64,
            own / dof as f64
        );
        // A 2.5 m, 0.4 rad error is far beyond the 99.9 % gate even under pure drift.
        assert!(
            min_wrong > 5.0 * chi2_quantile(0.999, 3),
            "wrong candidate: {min_wrong}"
        );
        assert!(sum > lo && sum < hi, "{lo} {sum} {hi}");
        if !with_loops {
            assert!(own > 10.0 * sum, "{own} vs {sum}");
        }
    }
}
