//! The whole per-scan path allocates nothing after construction: sensor conversion, the FSG,
//! WLSM and the alternative odometry, extraction and the EKF step.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use fsg_core::{Pipeline, PipelineConfig};
use fsg_sim::{Frame, Scenario, Simulator};

struct Counting;

thread_local! {
    // Per thread: the tests run in parallel and only this thread's allocations count.
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.with(|n| n.set(n.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.with(|n| n.set(n.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn check(config: PipelineConfig, lidar_only: bool) {
    let scenario = Scenario::preset("corridor-people").unwrap();
    let mut config = config;
    config.sensor = scenario.sensor;
    config.mount = scenario.mount;
    let mut sim = Simulator::new(scenario, 7);
    // Frames are generated up front: only the pipeline is measured.
    let mut frames = Vec::new();
    let mut f = Frame::default();
    while frames.len() < 400 && sim.next_frame(&mut f) {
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
    let _ = pipeline.finish();
    let allocs = allocations() - before;
    assert!(steps >= 30, "the run went through EKF steps ({steps})");
    assert!(pipeline.ekf().map().len() > 5, "and built a map");
    assert_eq!(allocs, 0, "{allocs} allocations in the per-scan path");
}

#[test]
fn the_paper_pipeline_allocates_nothing_per_scan() {
    check(PipelineConfig::paper(), false);
}

#[test]
fn the_lidar_only_pipeline_allocates_nothing_per_scan() {
    check(PipelineConfig::paper(), true);
}

#[test]
fn the_baseline_pipeline_allocates_nothing_per_scan() {
    check(PipelineConfig::baseline(), false);
}
