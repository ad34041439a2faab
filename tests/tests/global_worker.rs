//! The global level on its worker thread (`HierarchyConfig::background`): the same input gives
//! bit-identical output on every run, the final trajectory and map equal those of the global
//! level run on the scan thread, and the results are taken at the fixed points of the input
//! that `HierarchyConfig::result_delay_s` sets.

use fsg_core::global::hierarchy::CloseReport;
use fsg_core::{Pipeline, PipelineConfig, Pose2, ScanEstimate, Segment};
use fsg_sim::{Frame, Scenario, Simulator};

struct Run {
    /// Every estimate as the pipeline gave it scan by scan.
    online: Vec<ScanEstimate>,
    /// The final (smoothed) poses, in scan order.
    poses: Vec<Pose2>,
    map: Vec<Segment>,
    /// The reports, with the stamp of the step that took each (None: taken by `finish`).
    taken: Vec<(CloseReport, Option<f64>)>,
    reports: Vec<CloseReport>,
    /// Stamp of each scan.
    stamps: Vec<f64>,
}

fn run(preset: &str, seed: u64, background: bool, delay_s: f64) -> Run {
    let scenario = Scenario::preset(preset).unwrap();
    let mut config = scenario.configure(PipelineConfig::hierarchical());
    config.hierarchy.background = background;
    config.hierarchy.result_delay_s = delay_s;
    let mut pipeline = Pipeline::new(config).unwrap();
    let mut sim = Simulator::new(scenario, seed);
    let mut frame = Frame::default();
    let (mut online, mut taken, mut stamps) = (Vec::new(), Vec::new(), Vec::new());
    while sim.next_frame(&mut frame) {
        stamps.push(frame.stamp);
        let step = pipeline
            .step_words(&frame.words, frame.stamp, Some(frame.odometry))
            .expect("simulated scans are valid");
        online.extend(step.finished().copied());
        if let Some(r) = step.closed_map {
            taken.push((r, Some(frame.stamp)));
        }
    }
    online.extend(pipeline.finish().unwrap());
    let g = pipeline.global_level().expect("local maps");
    let reports = g.reports().to_vec();
    if reports.len() == taken.len() + 1 {
        taken.push((*reports.last().unwrap(), None));
    }
    online.sort_by_key(|e| e.index);
    Run {
        poses: online.iter().map(|e| pipeline.smoothed_pose(e)).collect(),
        map: pipeline.world_map().collect(),
        online,
        taken,
        reports,
        stamps,
    }
}

#[test]
fn the_worker_gives_the_final_trajectory_of_the_scan_thread_bit_for_bit() {
    let inline = run("office-loops", 2, false, 0.25);
    let worker = run("office-loops", 2, true, 0.25);
    assert!(inline.reports.len() > 20, "maps were closed");
    assert!(
        inline.reports.iter().any(|r| r.loops_added > 0),
        "and loops added"
    );
    assert_eq!(worker.poses, inline.poses, "final poses");
    assert_eq!(worker.map, inline.map, "final map");
    assert_eq!(worker.reports, inline.reports, "the same closings");
    // Without delay, the worker's online estimates are those of the scan thread too.
    let prompt = run("office-loops", 2, true, 0.0);
    assert_eq!(
        prompt.online, inline.online,
        "online estimates without delay"
    );
    // With it, the scans just after a closing with loops sit on the chain, not yet on the
    // optimised bases: their online poses differ, their local poses do not.
    assert_ne!(worker.online, inline.online);
    for (a, b) in worker.online.iter().zip(&inline.online) {
        assert_eq!(
            (a.index, a.local_map, a.local_pose),
            (b.index, b.local_map, b.local_pose)
        );
    }
}

#[test]
fn results_are_taken_at_their_fixed_points_and_runs_repeat_bit_for_bit() {
    let delay = 0.4;
    let a = run("office-loops", 3, true, delay);
    let b = run("office-loops", 3, true, delay);
    assert_eq!(a.online, b.online, "online estimates");
    assert_eq!(a.poses, b.poses, "final poses");
    assert_eq!(a.taken.len(), a.reports.len());
    // Each result is taken at the first scan `delay` after its closing, or at the next closing
    // when that comes first, or at the end. A map is closed by the EKF step of feature scan
    // `scan`, which runs in the step of the next scan; results are looked for from the one after.
    for (k, (r, at)) in a.taken.iter().enumerate() {
        let closed_at = a.stamps[r.scan as usize];
        let next_close = a.reports.get(k + 1).map(|n| a.stamps[n.scan as usize + 1]);
        let later = &a.stamps[(r.scan as usize + 2).min(a.stamps.len())..];
        let due = later.iter().copied().find(|&t| t >= closed_at + delay);
        let expected = match (due, next_close) {
            (Some(d), Some(n)) => Some(d.min(n)),
            (d, n) => d.or(n),
        };
        assert_eq!(
            *at, expected,
            "result of map {} closed at {closed_at} s",
            r.map
        );
    }
}
