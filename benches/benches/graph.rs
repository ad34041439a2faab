//! `PoseGraph::optimize` from the odometry-only initial guess and `PoseGraph::relative_covariance`
//! after it, on 100, 400 and 1,600 nodes: a chain with seeded loop edges to distant nodes.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};
use fsg_core::global::graph::{EdgeKind, PoseGraph, PoseGraphConfig};
use fsg_core::Pose2;
use nalgebra::Matrix3;

/// Deterministic uniform noise in (−1, 1) (xorshift64*), to keep the bench free of rand.
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
        2.0 * (v as f64 / (1u64 << 53) as f64) - 1.0
    }
}

/// Laps of a 24 m × 12 m rectangle with bases 2 m apart (18 per lap, like local maps along the
/// corridors of a lab); noisy sequential edges; every 10th node gets a loop edge to the node at
/// the same place in a pseudo-random earlier lap, so loop edges reach distant nodes (the
/// envelope of the normal matrix is then nearly full).
fn setup(n: usize) -> PoseGraph {
    const LAP: usize = 18;
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15 ^ n as u64);
    let mut truth = Vec::with_capacity(n);
    let mut x = Pose2::IDENTITY;
    for k in 0..n {
        truth.push(x);
        let at = k % LAP;
        let turn = if at == 5 || at == 8 || at == 14 || at == 17 {
            std::f64::consts::FRAC_PI_2
        } else {
            0.0
        };
        x = x.compose(&Pose2::new(2.0, 0.0, turn));
    }
    let mut g = PoseGraph::new(PoseGraphConfig {
        max_nodes: n,
        max_edges: 2 * n,
        ..PoseGraphConfig::default()
    })
    .unwrap();
    let cs = Matrix3::new(9e-4, 0.0, 0.0, 0.0, 4e-4, 0.0, 0.0, 0.0, 1e-4);
    let cl = Matrix3::new(4e-4, 0.0, 0.0, 0.0, 4e-4, 0.0, 0.0, 0.0, 2.5e-5);
    let mut est = truth[0];
    g.add_node(est).unwrap();
    for k in 1..n {
        let z = truth[k - 1].between(&truth[k]).compose(&Pose2::new(
            0.05 * noise.next(),
            0.03 * noise.next(),
            0.017 * noise.next(),
        ));
        est = est.compose(&z);
        g.add_node(est).unwrap();
        g.add_edge(k - 1, k, z, &cs, EdgeKind::Sequential).unwrap();
    }
    for k in (LAP..n).step_by(10) {
        let laps = k / LAP;
        let back = 1 + ((noise.next().abs() * laps as f64) as usize).min(laps - 1);
        let j = k - back * LAP;
        let z = truth[j].between(&truth[k]).compose(&Pose2::new(
            0.03 * noise.next(),
            0.03 * noise.next(),
            0.008 * noise.next(),
        ));
        g.add_edge(j, k, z, &cl, EdgeKind::Loop).unwrap();
    }
    g
}

const SIZES: [usize; 3] = [100, 400, 1600];

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("graph_optimize");
    group.sample_size(10);
    for n in SIZES {
        let g = setup(n);
        let check = g.clone().optimize().unwrap();
        assert!(check.converged, "{check:?}");
        eprintln!("n = {n}, {} edges: {check:?}", g.edges().len());
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter_batched_ref(
                || g.clone(),
                |g| g.optimize().unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();

    // One relative covariance after a change of the graph: the factor at the estimate and six
    // solves.
    let mut group = c.benchmark_group("graph_relative_covariance");
    group.sample_size(10);
    for n in SIZES {
        let mut g = setup(n);
        g.optimize().unwrap();
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter_batched_ref(
                || g.clone(),
                |g| g.relative_covariance(n / 3, n - 1).unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();

    // Further covariances at the same estimate: the solves alone, as the loop search calls it.
    let mut group = c.benchmark_group("graph_relative_covariance_factored");
    for n in SIZES {
        let mut g = setup(n);
        g.optimize().unwrap();
        g.relative_covariance(1, 2).unwrap();
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| g.relative_covariance(n / 3, n - 1).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
