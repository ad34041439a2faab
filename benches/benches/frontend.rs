//! Front-end stages on 361-beam `corridor-people` scans (people and mixed pixels in view):
//! FSG update, RANGECLUSTERING, and clustering + IEPF + fit with and without the FSG filter.
//! Targets on the 2-core machine: FSG update ≤ 100 µs, clustering + IEPF + fit ≤ 30 µs per scan.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use fsg_core::frontend::cluster::{ClusterConfig, RangeClustering, RangePoint};
use fsg_core::frontend::grid::{FuzzyGrid, GridConfig};
use fsg_core::{Extractor, ExtractorConfig, Pose2, Scan, SegmentBuffer, SensorModel};
use fsg_sim::{Frame, Scenario, Simulator};

/// Consecutive scans from the middle of the run, with their true poses.
fn scans() -> Vec<(Scan, Pose2)> {
    let scenario = Scenario::preset("corridor-people").expect("preset");
    let model = SensorModel::new(scenario.sensor).unwrap();
    let mount = scenario.mount;
    let mut sim = Simulator::new(scenario, 1);
    let mut frame = Frame::with_capacity(361);
    let mut scan = Scan::with_capacity(361);
    let mut out = Vec::new();
    while sim.next_frame(&mut frame) && out.len() < 200 {
        if frame.index >= 600 {
            scan.fill_from_words(&model, &mount, &frame.words, frame.stamp)
                .unwrap();
            out.push((scan.clone(), frame.true_pose));
        }
    }
    assert_eq!(out[0].0.len(), 361);
    out
}

fn bench(c: &mut Criterion) {
    let data = scans();
    let mut g = c.benchmark_group("frontend");

    let mut grid = FuzzyGrid::new(GridConfig::default()).unwrap();
    let mut k = 0;
    g.bench_function("fsg_update_361", |b| {
        b.iter(|| {
            let (s, p) = &data[k % data.len()];
            k += 1;
            grid.update(black_box(s), black_box(p)).unwrap();
        })
    });

    // A grid warmed up on the scans before the one extracted, for the filter.
    let mut warm = FuzzyGrid::new(GridConfig::default()).unwrap();
    for (s, p) in &data[..100] {
        warm.update(s, p).unwrap();
    }
    let (scan, pose) = &data[99];

    let mut clustering = RangeClustering::new(ClusterConfig::default()).unwrap();
    let pts: Vec<RangePoint> = scan
        .beams()
        .iter()
        .enumerate()
        .filter(|(_, b)| b.is_valid())
        .map(|(i, b)| RangePoint {
            beam: i as u32,
            range: b.range,
            sigma_r: b.sigma_r,
        })
        .collect();
    let mut groups = Vec::with_capacity(361);
    g.bench_function("rangeclustering_361", |b| {
        b.iter(|| clustering.cluster(black_box(&pts), scan.angle_increment, &mut groups))
    });

    let mut out = SegmentBuffer::with_capacity(64);
    let mut with = Extractor::new(ExtractorConfig::default(), 361).unwrap();
    g.bench_function("extract_fsg_filter_cluster_iepf_fit_361", |b| {
        b.iter(|| {
            with.extract(black_box(scan), Some((&warm, pose)), &mut out)
                .unwrap()
        })
    });
    let mut no_filter = Extractor::new(
        ExtractorConfig {
            use_support: false,
            ..ExtractorConfig::default()
        },
        361,
    )
    .unwrap();
    g.bench_function("extract_cluster_iepf_fit_361", |b| {
        b.iter(|| no_filter.extract(black_box(scan), None, &mut out).unwrap())
    });
    let mut baseline = Extractor::new(ExtractorConfig::baseline(), 361).unwrap();
    g.bench_function("extract_baseline_split_and_merge_361", |b| {
        b.iter(|| baseline.extract(black_box(scan), None, &mut out).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
