//! The paper's claims (Figs. 6–8), asserted on whole simulated runs of both systems.

use fsg_core::{Pipeline, PipelineConfig, Pose2};
use fsg_sim::{BeamLabel, Frame, Scenario, Simulator};

#[derive(Debug, Default)]
struct Outcome {
    rms_translation_m: f64,
    mean_matching_ratio: f64,
    map_size: usize,
    observations: usize,
    mostly_dynamic_or_mixed: usize,
    poses: Vec<Pose2>,
}

/// Runs a preset through a pipeline and scores it against the simulator's truth.
fn run(preset: &str, seed: u64, config: PipelineConfig) -> Outcome {
    let scenario = Scenario::preset(preset).unwrap();
    let config = scenario.configure(config);
    let mut pipeline = Pipeline::new(config).unwrap();
    let mut sim = Simulator::new(scenario, seed);
    let mut frame = Frame::default();
    let mut truth: Vec<Pose2> = Vec::new();
    let mut labels: Vec<Vec<BeamLabel>> = Vec::new();
    let mut origin = None;
    let mut out = Outcome::default();
    let (mut sq, mut ratios, mut steps) = (0.0, 0.0, 0usize);
    let mut score = |e: &fsg_core::ScanEstimate, truth: &[Pose2], out: &mut Outcome| {
        let d = truth[e.index as usize].between(&e.pose);
        sq += d.x * d.x + d.y * d.y;
        out.poses.push(e.pose);
    };
    while sim.next_frame(&mut frame) {
        let o: Pose2 = *origin.get_or_insert(frame.true_pose);
        truth.push(o.between(&frame.true_pose));
        labels.push(frame.labels.clone());
        let step = pipeline
            .step_words(&frame.words, frame.stamp, Some(frame.odometry))
            .expect("simulated scans are valid");
        for e in step.finished() {
            score(e, &truth, &mut out);
        }
        if let Some(ekf) = step.ekf {
            steps += 1;
            ratios += ekf.update.matching_ratio;
            let scan_labels = &labels[ekf.index as usize];
            for s in 0..pipeline.last_segments().len() {
                let beams = pipeline.extractor().segment_beams(s);
                let bad = beams
                    .iter()
                    .filter(|&&b| {
                        matches!(
                            scan_labels[b as usize],
                            BeamLabel::Dynamic { .. } | BeamLabel::MixedPixel
                        )
                    })
                    .count();
                out.observations += 1;
                if 2 * bad > beams.len() {
                    out.mostly_dynamic_or_mixed += 1;
                }
            }
        }
    }
    if let Some(e) = pipeline.finish().expect("the global level's last result") {
        score(&e, &truth, &mut out);
    }
    assert_eq!(out.poses.len(), truth.len(), "every scan gets a pose");
    out.rms_translation_m = (sq / truth.len() as f64).sqrt();
    out.mean_matching_ratio = ratios / steps.max(1) as f64;
    out.map_size = pipeline.ekf().map().len();
    out
}

#[test]
fn with_the_fsg_no_observed_segment_comes_from_people_or_mixed_pixels() {
    // Fig. 6: the corridor with people walking by.
    let paper = run("corridor-people", 1, PipelineConfig::paper());
    let baseline = run("corridor-people", 1, PipelineConfig::baseline());
    eprintln!(
        "paper {paper:?}\nbaseline {baseline:?}",
        paper = (paper.observations, paper.mostly_dynamic_or_mixed),
        baseline = (baseline.observations, baseline.mostly_dynamic_or_mixed)
    );
    assert!(
        paper.observations > 500,
        "the paper's system extracts segments"
    );
    assert_eq!(paper.mostly_dynamic_or_mixed, 0);
    assert!(
        baseline.mostly_dynamic_or_mixed > 0,
        "without the grid, people and mixed pixels make segments"
    );
}

#[test]
fn under_poor_odometry_the_paper_system_matches_more_with_fewer_features_and_less_error() {
    // Figs. 7 and 8: uncalibrated systematic odometry errors.
    let paper = run("poor-odometry-loop", 1, PipelineConfig::paper());
    let baseline = run("poor-odometry-loop", 1, PipelineConfig::baseline());
    eprintln!(
        "paper: rms {:.3} m, ratio {:.3}, map {}\nbaseline: rms {:.3} m, ratio {:.3}, map {}",
        paper.rms_translation_m,
        paper.mean_matching_ratio,
        paper.map_size,
        baseline.rms_translation_m,
        baseline.mean_matching_ratio,
        baseline.map_size
    );
    assert!(paper.mean_matching_ratio > baseline.mean_matching_ratio);
    assert!(paper.map_size < baseline.map_size);
    assert!(paper.rms_translation_m < 0.5 * baseline.rms_translation_m);
    assert!(
        paper.rms_translation_m < 0.5,
        "the paper's system stays on the loop"
    );
}

#[test]
fn same_input_same_bits() {
    let a = run("poor-odometry-loop", 3, PipelineConfig::paper());
    let b = run("poor-odometry-loop", 3, PipelineConfig::paper());
    assert_eq!(a.poses.len(), b.poses.len());
    for (p, q) in a.poses.iter().zip(&b.poses) {
        assert_eq!(p.x.to_bits(), q.x.to_bits());
        assert_eq!(p.y.to_bits(), q.y.to_bits());
        assert_eq!(p.phi.to_bits(), q.phi.to_bits());
    }
}

#[test]
fn the_grid_keeps_walking_people_out_of_scan_matching() {
    // People walking along the corridor would drag the matched translation with them; the
    // free-space veto leaves their returns out of WLSM. The EKF's prediction-fault test (not in
    // the paper) re-localises the robot after such a drag (without the veto: 0.006 m with the
    // test, against 0.013 m with the veto), so it is off in both runs: this test is about
    // the scan matching.
    let paper_ekf = PipelineConfig {
        ekf: fsg_core::ekf::EkfConfig {
            fault_sigma_m: 0.0,
            fault_sigma_rad: 0.0,
            ..PipelineConfig::paper().ekf
        },
        ..PipelineConfig::paper()
    };
    let with_veto = run("corridor-people", 1, paper_ekf.clone());
    let without = run(
        "corridor-people",
        1,
        PipelineConfig {
            free_space_veto: 2.0,
            ..paper_ekf
        },
    );
    eprintln!(
        "rms with the veto {:.3} m, without {:.3} m",
        with_veto.rms_translation_m, without.rms_translation_m
    );
    assert!(with_veto.rms_translation_m < 0.5 * without.rms_translation_m);
    assert!(with_veto.rms_translation_m < 0.4);
}
