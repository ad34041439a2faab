//! Localization on a saved map against the simulator's ground truth: one seed's run of a
//! world is mapped (hierarchical SLAM), its map cloud saved; another seed's run of the same
//! world is localized on it from an unknown start, and again with the robot carried to another
//! place in the middle of the run (a kidnap); a step allocates nothing.

use fsg_core::localize::{
    LocalizeEstimate, LocalizeStatus, Localizer, LocalizerConfig, MapCloudConfig,
};
use fsg_core::map_consistency::MapRecorder;
use fsg_core::{Pipeline, PipelineConfig, Pose2};
use fsg_sim::{Frame, Scenario, Simulator};
use nalgebra::Vector2;

#[global_allocator]
static GLOBAL: fsg_tests::CountingAllocator = fsg_tests::CountingAllocator;

const WORLD: &str = "office-loops";

fn frames(seed: u64) -> Vec<Frame> {
    let scenario = Scenario::preset(WORLD).unwrap();
    Simulator::new(scenario, seed).run_all()
}

/// The map cloud of seed 1's run and the configuration, with the first true pose (the map
/// frame W).
fn map() -> (Vec<Vector2<f64>>, PipelineConfig, Pose2) {
    let scenario = Scenario::preset(WORLD).unwrap();
    let config = scenario.configure(PipelineConfig::hierarchical());
    let mut pipeline = Pipeline::new(config.clone()).unwrap();
    let mut recorder = MapRecorder::new();
    let fr = frames(1);
    for f in &fr {
        let out = pipeline
            .step_words(&f.words, f.stamp, Some(f.odometry))
            .unwrap();
        recorder.record(&pipeline, &out);
    }
    let _ = pipeline.finish();
    let cloud = recorder
        .cloud(&pipeline, &MapCloudConfig::default())
        .unwrap();
    (cloud, config, fr[0].true_pose)
}

/// Every frame through the localizer (the estimates' buffer is allocated before).
/// Returns the estimates and the allocations the steps made.
fn localize(loc: &mut Localizer, input: &[Frame]) -> (Vec<LocalizeEstimate>, u64) {
    let mut out = Vec::with_capacity(input.len());
    let before = fsg_tests::allocations();
    for f in input {
        out.push(loc.step_words(&f.words, f.stamp, Some(f.odometry)).unwrap());
    }
    let allocs = fsg_tests::allocations() - before;
    (out, allocs as u64)
}

/// RMS translation error (m) of the localized scans from `from` on, against the truth in W.
fn ate(est: &[LocalizeEstimate], truth: &[Pose2], from: usize) -> (f64, usize) {
    let mut sq = 0.0;
    let mut n = 0;
    for (e, t) in est.iter().zip(truth).skip(from) {
        if let Some(p) = e.pose {
            let d = t.between(&p);
            sq += d.x * d.x + d.y * d.y;
            n += 1;
        }
    }
    ((sq / n.max(1) as f64).sqrt(), n)
}

fn first(est: &[LocalizeEstimate], from: usize, status: LocalizeStatus) -> Option<usize> {
    (from..est.len()).find(|&i| est[i].status == status)
}

#[test]
fn another_run_is_localized_from_an_unknown_start_and_after_a_kidnap() {
    let (cloud, config, origin) = map();
    println!("map cloud: {} points", cloud.len());
    let mut loc = Localizer::new(LocalizerConfig::default(), &config, &cloud).unwrap();
    let run = frames(2);
    let truth: Vec<Pose2> = run.iter().map(|f| origin.between(&f.true_pose)).collect();

    // From an unknown start.
    let (est, allocs) = localize(&mut loc, &run);
    let counts = loc.counts();
    println!("{counts:?}");
    let reloc = first(&est, 0, LocalizeStatus::Relocalized).expect("relocalized");
    let t_reloc = est[reloc].stamp - est[0].stamp;
    let (rms, n) = ate(&est, &truth, reloc);
    println!("relocalized at scan {reloc} ({t_reloc:.2} s); ATE {rms:.4} m over {n} scans");
    assert!(t_reloc <= 2.0, "relocalized within 2 s ({t_reloc:.2} s)");
    assert!(rms <= 0.02, "ATE after relocalization {rms:.4} m");
    assert!(
        n + reloc >= run.len() * 99 / 100,
        "localized nearly throughout ({n})"
    );
    assert_eq!(counts.losses, 0, "never lost on the undisturbed run");
    assert_eq!(allocs, 0, "{allocs} allocations in the localization steps");

    // A kidnap: after scan k the robot is carried to where it is at scan j (the odometry
    // stands still across the jump, the stamps go on).
    let (k, j) = (800, 1900);
    let mut spliced: Vec<Frame> = run[..k].to_vec();
    let last = run[k - 1].clone();
    let dt = run[k].stamp - run[k - 1].stamp;
    let mut kidnap_truth: Vec<Pose2> = truth[..k].to_vec();
    for (i, f) in run[j..].iter().enumerate() {
        let mut g = f.clone();
        g.stamp = last.stamp + dt * (i + 1) as f64;
        g.odometry = last.odometry.compose(&run[j].odometry.between(&f.odometry));
        spliced.push(g);
        kidnap_truth.push(truth[j + i]);
    }
    let gap = truth[k - 1].between(&truth[j]);
    println!("kidnap over {:.2} m", gap.x.hypot(gap.y));
    let mut loc = Localizer::new(LocalizerConfig::default(), &config, &cloud).unwrap();
    let (est, _) = localize(&mut loc, &spliced);
    let r0 = first(&est, 0, LocalizeStatus::Relocalized).unwrap();
    let lost = first(&est, k, LocalizeStatus::Lost).expect("the kidnap is detected");
    let again = first(&est, lost, LocalizeStatus::Relocalized).expect("and recovered");
    let t_lost = est[lost].stamp - est[k].stamp;
    let t_again = est[again].stamp - est[k].stamp;
    let (rms, n) = ate(&est, &kidnap_truth, again);
    println!(
        "first relocalized at {r0}; lost {t_lost:.2} s after the kidnap, relocalized after \
         {t_again:.2} s; ATE after {rms:.4} m over {n} scans; {:?}",
        loc.counts()
    );
    // Before the kidnap is detected, a wrong pose may be reported for at most lost_after_s.
    assert!(t_lost <= 1.0, "detected within 1 s ({t_lost:.2} s)");
    assert!(t_again <= 2.0, "recovered within 2 s ({t_again:.2} s)");
    assert!(rms <= 0.02, "ATE after recovery {rms:.4} m");
}
