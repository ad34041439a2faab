//! Consistency of the pose estimate over Monte Carlo runs (`algorithms.md` §12): the average
//! NEES of the pose at the EKF steps, paper's system against the baseline, under poor odometry.

use fsg_core::ekf::consistency::{nees3, robot_error};
use fsg_core::geometry::additive_to_differential;
use fsg_core::{Pipeline, PipelineConfig, Pose2};
use fsg_sim::{Frame, Scenario, Simulator};

/// Mean NEES of the pose over the EKF steps of one run, the fraction of steps whose NEES is
/// above the 99% χ²₃ bound, and the NEES of every EKF step in order.
fn run_nees(seed: u64, base: PipelineConfig) -> (f64, f64, Vec<f64>) {
    let scenario = Scenario::preset("poor-odometry-loop").unwrap();
    let config = scenario.configure(base);
    let mut pipeline = Pipeline::new(config).unwrap();
    let mut sim = Simulator::new(scenario, seed);
    let mut frame = Frame::default();
    let mut truth: Vec<Pose2> = Vec::new();
    let mut origin = None;
    let (mut sum, mut n, mut above) = (0.0, 0usize, 0usize);
    let mut per_step = Vec::new();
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
                per_step.push(v);
                above += usize::from(v > 11.345);
            }
        }
    }
    (sum / n as f64, above as f64 / n as f64, per_step)
}

/// Two-sided 95% bounds of the average of `runs` independent χ²₃ NEES values:
/// `χ²_{3·runs}(0.025)/runs`, `χ²_{3·runs}(0.975)/runs` (Bar-Shalom et al. 2001).
fn nees_bounds_95(runs: usize) -> (f64, f64) {
    let dof = 3 * runs as u32;
    (
        fsg_core::chi2::chi2_quantile(0.025, dof) / runs as f64,
        fsg_core::chi2::chi2_quantile(0.975, dof) / runs as f64,
    )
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
    let mean = |v: &[(f64, f64, Vec<f64>)], k: usize| {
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
    // The 6-run average NEES of each EKF step against its 95% bounds [1.37, 5.25].
    let (lo, hi) = nees_bounds_95(paper.len());
    let steps = paper.iter().map(|p| p.2.len()).min().unwrap();
    let inside = (0..steps)
        .filter(|&k| {
            let avg = paper.iter().map(|p| p.2[k]).sum::<f64>() / paper.len() as f64;
            (lo..=hi).contains(&avg)
        })
        .count() as f64
        / steps as f64;
    eprintln!(
        "paper: 6-run average NEES inside [{lo:.2}, {hi:.2}] at {:.1}% of {steps} steps",
        100.0 * inside
    );
    // A consistent 3-dof estimate has mean NEES 3 and 1% of its steps above the 99% bound. As
    // measured (6 seeds): the paper's system 3.56 (2.0% above, the 6-run average inside its
    // bounds at 92.5% of the steps) with the EKF's prediction-fault test, 5.08 without it
    // (docs/ekf.md). The baseline diverges (1.5e4).
    assert!(
        b_nees > 10.0 * p_nees,
        "the baseline diverges under poor odometry"
    );
    assert!(
        (lo..=hi).contains(&p_nees),
        "the paper's system is consistent: mean NEES {p_nees} outside [{lo}, {hi}]"
    );
    assert!(
        inside > 0.8,
        "the 6-run average NEES is inside its 95% bounds at most steps: {inside}"
    );
}

/// The hierarchical system's online covariance (the local one compounded with the base's from
/// the graph) on the same runs, against the same 95 % bounds of the 6-run average. Measured
/// 2.44 (per run 2.82, 3.48, 1.59, 4.30, 1.41, 1.05; 0.6 % of the steps above the 99 % bound).
#[test]
fn the_hierarchical_system_reports_its_pose_nees() {
    let runs: Vec<_> = (1..=6u64)
        .map(|s| run_nees(s, PipelineConfig::hierarchical()))
        .collect();
    let nees = runs.iter().map(|r| r.0).sum::<f64>() / runs.len() as f64;
    let above = runs.iter().map(|r| r.1).sum::<f64>() / runs.len() as f64;
    let (lo, hi) = nees_bounds_95(runs.len());
    eprintln!(
        "hierarchical: mean NEES {nees:.2} (95% bounds of the 6-run average [{lo:.2}, {hi:.2}]), \
         {:.1}% of steps above the 99% bound; per run {:?}",
        100.0 * above,
        runs.iter()
            .map(|r| (r.0 * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    assert!(
        (lo..=hi).contains(&nees),
        "the hierarchical system is consistent: mean NEES {nees} outside [{lo}, {hi}]"
    );
}
