//! Hierarchical SLAM (`PipelineConfig::hierarchical`) against the simulator's ground truth:
//! local maps are closed, loops between them are found and kept, and the final (smoothed)
//! trajectory stays at the single map's accuracy on the office with revisits, and in the
//! corridor with people.

use fsg_core::global::graph::EdgeKind;
use fsg_core::{Pipeline, PipelineConfig, Pose2, ScanEstimate};
use fsg_sim::{Frame, Scenario, Simulator};

struct Run {
    /// RMS translation error of the final poses against the truth (m).
    rms_m: f64,
    maps: usize,
    loops: usize,
    rejected: usize,
    /// Largest difference between the final trajectory's step and the chain's step across a
    /// map boundary whose sequential edge the optimum leaves within its gate (m): the final
    /// poses as `smoothed_pose` gives them, and placed rigidly on their maps' bases.
    boundary_step_m: (f64, f64),
}

fn run(preset: &str, seed: u64, config: PipelineConfig) -> Run {
    let scenario = Scenario::preset(preset).unwrap();
    let config = scenario.configure(config);
    let mut pipeline = Pipeline::new(config).unwrap();
    let mut sim = Simulator::new(scenario, seed);
    let mut frame = Frame::default();
    let (mut truth, mut estimates): (Vec<Pose2>, Vec<ScanEstimate>) = (Vec::new(), Vec::new());
    let mut origin = None;
    while sim.next_frame(&mut frame) {
        let o: Pose2 = *origin.get_or_insert(frame.true_pose);
        truth.push(o.between(&frame.true_pose));
        let step = pipeline
            .step_words(&frame.words, frame.stamp, Some(frame.odometry))
            .expect("simulated scans are valid");
        estimates.extend(step.finished().copied());
    }
    estimates.extend(pipeline.finish().unwrap());
    assert_eq!(estimates.len(), truth.len(), "every scan gets a pose");
    let sq: f64 = estimates
        .iter()
        .map(|e| {
            let d = truth[e.index as usize].between(&pipeline.smoothed_pose(e));
            d.x * d.x + d.y * d.y
        })
        .sum();
    let (maps, loops, rejected) = pipeline.hierarchy().map_or((1, 0, 0), |h| {
        let count = |active: bool| {
            h.graph()
                .edges()
                .iter()
                .filter(|e| e.kind == EdgeKind::Loop && e.active == active)
                .count()
        };
        (h.maps(), count(true), count(false))
    });
    let mut boundary_step_m = (0.0f64, 0.0f64);
    if let Some(h) = pipeline.hierarchy() {
        let mut sorted = estimates.clone();
        sorted.sort_by_key(|e| e.index);
        for w in sorted.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            let Some(z) = h.sequential_end(a.local_map as usize) else {
                continue;
            };
            if b.local_map != a.local_map + 1 || !h.sequential_within_gate(a.local_map as usize) {
                continue;
            }
            // The chain's step: from `a` to the end of its map, then into the next map.
            let chain = a.local_pose.between(&z).compose(&b.local_pose);
            let step =
                |pa: Pose2, pb: Pose2| (pa.between(&pb).translation() - chain.translation()).norm();
            let smooth = step(pipeline.smoothed_pose(a), pipeline.smoothed_pose(b));
            let rigid = step(
                h.to_world(a.local_map as usize, &a.local_pose),
                h.to_world(b.local_map as usize, &b.local_pose),
            );
            boundary_step_m = (boundary_step_m.0.max(smooth), boundary_step_m.1.max(rigid));
        }
    }
    Run {
        boundary_step_m,
        rms_m: (sq / truth.len() as f64).sqrt(),
        maps,
        loops,
        rejected,
    }
}

/// `office-loops` drives a figure eight twice: its revisits are loops between local maps.
/// Measured: 0.013 m RMS with 42 maps and 38 loop edges (the single map: 0.020 m).
#[test]
fn office_loops_are_closed_between_local_maps() {
    let single = run("office-loops", 1, PipelineConfig::paper());
    let h = run("office-loops", 1, PipelineConfig::hierarchical());
    eprintln!(
        "office-loops: hierarchical {:.4} m ({} maps, {} loops, {} rejected), single map {:.4} m",
        h.rms_m, h.maps, h.loops, h.rejected, single.rms_m
    );
    assert!(h.maps > 30, "maps of 2 m over 92 m ({})", h.maps);
    // The final trajectory has no step at a map boundary that the chain does not have (where
    // the edge's residual is within its gate); placed rigidly on the optimised bases it would
    // jump by the sequential edges' residuals.
    let (smooth, rigid) = h.boundary_step_m;
    eprintln!("largest step at a map boundary: {smooth:.5} m (rigid maps: {rigid:.5} m)");
    assert!(
        smooth < 0.1 * rigid && smooth < 0.005,
        "{smooth} vs {rigid}"
    );
    assert!(h.loops >= 4, "the revisits close loops ({})", h.loops);
    assert!(h.rms_m < 0.05, "{}", h.rms_m);
    assert!(
        h.rms_m < 2.0 * single.rms_m + 0.01,
        "{} vs {}",
        h.rms_m,
        single.rms_m
    );
}

/// People walking by must not break the chain of local maps (their points are not in the
/// clouds: only the grid's supported points are). Measured 0.008 m RMS (single map 0.009 m).
#[test]
fn corridor_people_with_local_maps() {
    let h = run("corridor-people", 1, PipelineConfig::hierarchical());
    eprintln!(
        "corridor-people: {:.4} m, {} maps, {} loops",
        h.rms_m, h.maps, h.loops
    );
    assert!(h.maps > 5);
    assert!(h.rms_m < 0.03, "{}", h.rms_m);
}

/// Each sequential edge admits the front end's rotation-scale error
/// (`HierarchyConfig::turn_scale_sigma`): its heading variance grows by `(k · Σ|Δφ|)²`, the
/// angle the robot turned in the map, and nothing else in the chain changes. On the figure
/// eight the angles so recovered add up to the true path's absolute rotation.
#[test]
fn sequential_edges_admit_the_heading_error_of_the_turns() {
    let k = 0.01;
    let edges = |turn_scale_sigma: f64| {
        let scenario = Scenario::preset("office-loops").unwrap();
        let mut config = scenario.configure(PipelineConfig::hierarchical());
        config.hierarchy.turn_scale_sigma = turn_scale_sigma;
        let mut pipeline = Pipeline::new(config).unwrap();
        let mut sim = Simulator::new(scenario, 1);
        let mut frame = Frame::default();
        let (mut truth_turn, mut last) = (0.0, None::<f64>);
        while sim.next_frame(&mut frame) {
            if let Some(phi) = last {
                truth_turn += fsg_core::geometry::wrap_angle(frame.true_pose.phi - phi).abs();
            }
            last = Some(frame.true_pose.phi);
            pipeline
                .step_words(&frame.words, frame.stamp, Some(frame.odometry))
                .expect("simulated scans are valid");
        }
        let h = pipeline.hierarchy().expect("hierarchical");
        let sequential: Vec<(Pose2, f64)> = h
            .graph()
            .edges()
            .iter()
            .filter(|e| e.kind == EdgeKind::Sequential)
            .map(|e| (e.measurement, e.information.try_inverse().unwrap()[(2, 2)]))
            .collect();
        (sequential, truth_turn)
    };
    let (plain, truth_turn) = edges(0.0);
    let (admitted, _) = edges(k);
    assert_eq!(plain.len(), admitted.len(), "the same maps");
    assert!(plain.len() > 30);
    let mut turned = 0.0;
    for (i, ((z0, v0), (z1, v1))) in plain.iter().zip(&admitted).enumerate() {
        assert_eq!(z0, z1, "edge {i}: the chain is the same");
        assert!(v1 >= v0, "edge {i}: {v1} < {v0}");
        let t = (v1 - v0).sqrt() / k;
        // The angle turned in a map is at least its net rotation.
        assert!(
            t >= z0.phi.abs() - 1e-6,
            "edge {i}: turned {t} < |{}|",
            z0.phi
        );
        turned += t;
    }
    eprintln!("angle turned by the edges {turned:.3} rad, by the true path {truth_turn:.3} rad");
    assert!(
        (turned - truth_turn).abs() < 0.1 * truth_turn,
        "{turned} vs {truth_turn}"
    );
}
