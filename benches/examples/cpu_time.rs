//! Thread CPU time per FSG update and per pipeline scan, for a machine shared with other work
//! (criterion measures wall clock, which a loaded machine inflates by the time spent waiting
//! for a core). Linux only: reads `/proc/thread-self/stat` (10 ms ticks, so run long enough).
//!
//! `cargo run --release -p fsg-benches --example cpu_time -- fsg 20000`
//! `cargo run --release -p fsg-benches --example cpu_time -- pipeline corridor-people 3`
//!
//! The pipeline run also prints a hash of every scan's estimate and EKF step report (not the
//! timings), to check that a speed change left the results bit-identical.

use fsg_core::frontend::grid::{FuzzyGrid, GridConfig};
use fsg_core::{Pipeline, PipelineConfig, Pose2, Scan, SensorModel};
use fsg_sim::{Frame, Scenario, Simulator};
use std::hint::black_box;
use std::time::Instant;

/// User + system CPU time of this thread (s).
fn thread_cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").expect("Linux /proc");
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

/// 200 consecutive `corridor-people` scans from frame 600 with their true poses, as the
/// criterion bench `frontend/fsg_update_361`.
fn fsg(updates: usize) {
    let scenario = Scenario::preset("corridor-people").expect("preset");
    let model = SensorModel::new(scenario.sensor).expect("sensor");
    let mount = scenario.mount;
    let mut sim = Simulator::new(scenario, 1);
    let mut frame = Frame::with_capacity(361);
    let mut scan = Scan::with_capacity(361);
    let mut data: Vec<(Scan, Pose2)> = Vec::new();
    while sim.next_frame(&mut frame) && data.len() < 200 {
        if frame.index >= 600 {
            scan.fill_from_words(&model, &mount, &frame.words, frame.stamp)
                .expect("scan");
            data.push((scan.clone(), frame.true_pose));
        }
    }
    let mut grid = FuzzyGrid::new(GridConfig::default()).expect("grid");
    for (s, p) in &data {
        grid.update(s, p).expect("update");
    }
    let (c0, t0) = (thread_cpu_s(), Instant::now());
    for k in 0..updates {
        let (s, p) = &data[k % data.len()];
        grid.update(black_box(s), black_box(p)).expect("update");
    }
    let n = updates as f64;
    println!(
        "FSG update: {:.1} µs wall, {:.1} µs thread CPU per update ({updates} updates)",
        t0.elapsed().as_secs_f64() / n * 1e6,
        (thread_cpu_s() - c0) / n * 1e6
    );
}

/// Whole runs of the paper's system on a scenario, as the criterion bench `pipeline/…/paper`.
fn pipeline(name: &str, runs: usize) {
    let scenario = Scenario::preset(name).expect("preset");
    let frames = Simulator::new(scenario.clone(), 1).run_all();
    let config = scenario.configure(PipelineConfig::paper());
    let mut hash: u64 = 0xcbf29ce484222325;
    let (c0, t0) = (thread_cpu_s(), Instant::now());
    for _ in 0..runs {
        let mut p = Pipeline::new(config.clone()).expect("pipeline");
        for f in &frames {
            let out = p
                .step_words(&f.words, f.stamp, Some(f.odometry))
                .expect("step");
            let mut text = String::new();
            for e in out.finished() {
                text += &format!("{e:?}");
            }
            if let Some(k) = &out.ekf {
                text += &format!("{:?}{:?}", k.extraction, k.update);
            }
            for b in text.bytes() {
                hash = (hash ^ u64::from(b)).wrapping_mul(0x100000001b3);
            }
        }
        black_box(p.finish().unwrap());
    }
    let n = (frames.len() * runs) as f64;
    println!(
        "pipeline {name} (paper): {:.1} µs wall, {:.1} µs thread CPU per scan ({runs} × {} scans); \
         results hash {hash:016x}",
        t0.elapsed().as_secs_f64() / n * 1e6,
        (thread_cpu_s() - c0) / n * 1e6,
        frames.len()
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("pipeline") => pipeline(
            args.get(1).map_or("corridor-people", String::as_str),
            args.get(2).and_then(|a| a.parse().ok()).unwrap_or(1),
        ),
        _ => fsg(args.get(1).and_then(|a| a.parse().ok()).unwrap_or(20_000)),
    }
}
