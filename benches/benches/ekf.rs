//! The EKF update step (association + joint update + centering) against map size, with 10
//! re-observed segments per update.

use criterion::{criterion_group, criterion_main, BatchSize, BenchmarkId, Criterion};
use fsg_core::ekf::{EkfConfig, EkfSlam};
use fsg_core::{Pose2, Segment};
use nalgebra::{Matrix2, Matrix3, Vector3};

fn seg(loc: Pose2) -> Segment {
    Segment {
        location: loc,
        covariance: Matrix2::new(4e-4, 0.0, 0.0, 1e-4),
        s_min: -0.5,
        s_max: 0.5,
        points: 30,
        first_beam: 0,
        last_beam: 29,
    }
}

/// A map of `n` short segments on a grid (built by augmentation from a moving, uncertain robot,
/// so P is dense and correlated), and 10 observations of segments near the robot.
fn setup(n: usize) -> (EkfSlam, Vec<Segment>) {
    let config = EkfConfig {
        capacity: n,
        max_observations: 32,
        ..EkfConfig::default()
    };
    let mut f = EkfSlam::new(config).unwrap();
    let q = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-4, 1e-5));
    let mut added = 0;
    while added < n {
        f.predict(&Pose2::new(0.01, 0.0, 0.001), &q).unwrap();
        let robot = f.robot();
        let batch: Vec<Segment> = (added..(added + 20).min(n))
            .map(|k| {
                let w = Pose2::new(3.0 * (k % 40) as f64, 3.0 * (k / 40) as f64, 0.3 * k as f64);
                seg(robot.inverse().compose(&w))
            })
            .collect();
        added += f.update(&batch).unwrap().added;
    }
    f.predict(&Pose2::new(0.05, 0.0, 0.002), &q).unwrap();
    let robot = f.robot();
    let obs = (0..10)
        .map(|k| {
            let w = f.map().feature(k * (n / 10)).location;
            seg(robot
                .inverse()
                .compose(&w.compose(&Pose2::new(0.1, 0.003, -0.002))))
        })
        .collect();
    (f, obs)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ekf_update_10_obs");
    g.sample_size(20);
    for n in [50usize, 200, 500, 1000] {
        let (f, obs) = setup(n);
        let check = f.clone().update(&obs).unwrap();
        assert_eq!(check.matched, 10, "benchmark observations must all pair");
        eprintln!("n = {n}: {check:?}");
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter_batched_ref(
                || f.clone(),
                |f| f.update(&obs).unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
