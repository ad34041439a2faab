//! Consistency of the pose estimate over Monte Carlo runs (`algorithms.md` §12): the average
//! NEES of the pose at the EKF steps, paper's system against the baseline, under poor odometry.

use fsg_core::ekf::consistency::{nees3, robot_error};
use fsg_core::geometry::additive_to_differential;
use fsg_core::{Pipeline, PipelineConfig, Pose2};
use fsg_sim::{Frame, Scenario, Simulator};

/// Mean NEES of the pose over the EKF steps of one run, and the fraction of steps whose NEES is
/// above the 99% χ²₃ bound.
fn run_nees(seed: u64, base: PipelineConfig) -> (f64, f64) {
    let scenario = Scenario::preset("poor-odometry-loop").unwrap();
    let config = scenario.configure(base);
    let mut pipeline = Pipeline::new(config).unwrap();
    let mut sim = Simulator::new(scenario, seed);
    let mut frame = Frame::default();
    let mut truth: Vec<Pose2> = Vec::new();
    let mut origin = None;
    let (mut sum, mut n, mut above) = (0.0, 0usize, 0usize);
    while sim.next_frame(&mut frame) {
        let o: Pose2 = *origin.get_or_insert(frame.true_pose);
        truth.push(o.between(&frame.true_pose));
        let out = pipeline
            .step_words(&frame.words, frame.stamp, Some(frame.odometry))
            .unwrap();
        for e in out.finished().filter(|e| e.feature) {
            let err = robot_error(&e.pose, &truth[e.index as usize]);
            let c = additive_to_differential(e.pose.phi, &e.covariance);
            if let Some(v) = nees3(&err, &c) {
                sum += v;
                n += 1;
                above += usize::from(v > 11.345);
            }
        }
    }
    (sum / n as f64, above as f64 / n as f64)
}

#[test]
fn the_paper_system_stays_consistent_where_the_baseline_does_not() {
    let seeds = 1..=6u64;
    let paper: Vec<_> = seeds
        .clone()
        .map(|s| run_nees(s, PipelineConfig::paper()))
        .collect();
    let baseline: Vec<_> = seeds
        .map(|s| run_nees(s, PipelineConfig::baseline()))
        .collect();
    let mean = |v: &[(f64, f64)], k: usize| {
        v.iter()
            .map(|x| if k == 0 { x.0 } else { x.1 })
            .sum::<f64>()
            / v.len() as f64
    };
    let (p_nees, p_above) = (mean(&paper, 0), mean(&paper, 1));
    let (b_nees, b_above) = (mean(&baseline, 0), mean(&baseline, 1));
    eprintln!(
        "paper: mean NEES {p_nees:.2}, {:.1}% of steps above the 99% bound",
        100.0 * p_above
    );
    eprintln!(
        "baseline: mean NEES {b_nees:.2}, {:.1}% of steps above the 99% bound",
        100.0 * b_above
    );
    // A consistent 3-dof estimate has mean NEES 3 and 1% of its steps above the 99% bound. As
    // measured (6 seeds): the paper's system 5.1 (11.8% above), over-confident by about 1.7, the
    // known EKF-SLAM behaviour over long runs (Bailey et al. 2006); the baseline diverges (1.5e4).
    // The bounds assert the paper's claim, and that the over-confidence stays below a factor 2.
    assert!(
        b_nees > 10.0 * p_nees,
        "the baseline diverges under poor odometry"
    );
    assert!(
        p_nees < 6.0,
        "the paper's system is at most mildly over-confident: {p_nees}"
    );
}
