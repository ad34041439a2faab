//! The whole per-scan path allocates nothing after construction: sensor conversion, the FSG,
//! WLSM and the alternative odometry, extraction and the EKF step.

use fsg_core::{Pipeline, PipelineConfig};
use fsg_sim::{Frame, Scenario, Simulator};

#[global_allocator]
static GLOBAL: fsg_tests::CountingAllocator = fsg_tests::CountingAllocator;

use fsg_tests::allocations;

fn check(config: PipelineConfig, lidar_only: bool) -> Pipeline {
    check_on("corridor-people", 400, config, lidar_only)
}

fn check_on(name: &str, scans: usize, config: PipelineConfig, lidar_only: bool) -> Pipeline {
    let scenario = Scenario::preset(name).unwrap();
    let config = scenario.configure(config);
    let mut sim = Simulator::new(scenario, 7);
    // Frames are generated up front: only the pipeline is measured.
    let mut frames = Vec::new();
    let mut f = Frame::default();
    while frames.len() < scans && sim.next_frame(&mut f) {
        frames.push(f.clone());
    }
    let mut pipeline = Pipeline::new(config).unwrap();
    let mut steps = 0;
    let before = allocations();
    for fr in &frames {
        let odo = (!lidar_only).then_some(fr.odometry);
        let out = pipeline.step_words(&fr.words, fr.stamp, odo).unwrap();
        steps += usize::from(out.ekf.is_some());
    }
    pipeline.finish().unwrap();
    let allocs = allocations() - before;
    assert!(steps >= 30, "the run went through EKF steps ({steps})");
    let closed = pipeline
        .global_level()
        .map_or(0, |g| (0..g.maps()).map(|i| g.map_segments(i).len()).sum());
    assert!(pipeline.ekf().map().len() + closed > 5, "and built a map");
    assert_eq!(allocs, 0, "{allocs} allocations in the per-scan path");
    pipeline
}

#[test]
fn the_paper_pipeline_allocates_nothing_per_scan() {
    check(PipelineConfig::paper(), false);
}

/// Local maps, loop matching and the graph optimisation included, on the global level's worker
/// thread (the allocator counts every thread): the whole of `office-loops`, whose figure-eight
/// revisits close loops.
#[test]
fn the_hierarchical_pipeline_allocates_nothing_per_scan() {
    let p = check_on(
        "office-loops",
        usize::MAX,
        PipelineConfig::hierarchical(),
        false,
    );
    let h = p.hierarchy().unwrap();
    let loops = h
        .graph()
        .edges()
        .iter()
        .filter(|e| e.kind == fsg_core::global::graph::EdgeKind::Loop)
        .count();
    assert!(h.maps() > 20, "local maps were closed ({})", h.maps());
    assert!(loops > 0, "and loops matched");
}

#[test]
fn the_lidar_only_pipeline_allocates_nothing_per_scan() {
    check(PipelineConfig::paper(), true);
    check(PipelineConfig::hierarchical(), true);
}

#[test]
fn the_baseline_pipeline_allocates_nothing_per_scan() {
    check(PipelineConfig::baseline(), false);
}
