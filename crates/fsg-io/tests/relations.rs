//! The relations metric against synthetic trajectories with known errors, and on the Intel data.

mod common;

use fsg_core::Pose2;
use fsg_io::carmen::{CarmenConfig, CarmenReader};
use fsg_io::relations::{
    evaluate, parse_relations, read_relations, Relation, RelationsConfig, RelationsErrorKind,
    Stats, SHORT_RELATIONS_S,
};
use fsg_io::{LogRecord, StampedPose};

/// A wiggly true trajectory: 50 poses, 0.2 s apart.
fn truth() -> Vec<StampedPose> {
    (0..50)
        .map(|i| {
            let t = i as f64;
            StampedPose::new(
                100.0 + 0.2 * t,
                Pose2::new(0.3 * t, (0.2 * t).sin() * 2.0, 0.37 * t),
            )
        })
        .collect()
}

/// Relations between pose i and pose i + k, for a few k, from the true trajectory.
fn relations_of(traj: &[StampedPose]) -> Vec<Relation> {
    let mut out = Vec::new();
    for k in [1, 3, 7] {
        for i in 0..traj.len() - k {
            out.push(Relation {
                t1: traj[i].stamp,
                t2: traj[i + k].stamp,
                delta: traj[i].pose.between(&traj[i + k].pose),
            });
        }
    }
    out
}

#[test]
fn perfect_trajectory_scores_zero_in_any_frame() {
    let gt = truth();
    let rel = relations_of(&gt);
    // The same trajectory in another world frame, shuffled: still exact.
    let g = Pose2::new(5.0, -3.0, 2.0);
    let mut est: Vec<StampedPose> = gt
        .iter()
        .map(|p| StampedPose::new(p.stamp + 1e-6, g.compose(&p.pose)))
        .collect();
    est.reverse();
    let rep = evaluate(&rel, &est, &RelationsConfig::default()).unwrap();
    assert_eq!(rep.errors.len(), rel.len());
    assert!(rep.unmatched.is_empty());
    assert!(rep.translation_m.max < 1e-12, "{}", rep);
    assert!(rep.rotation_deg.max < 1e-9, "{}", rep);
}

#[test]
fn known_perturbations_give_the_predicted_errors() {
    let gt = truth();
    let cfg = RelationsConfig::default();
    let rel = vec![Relation {
        t1: gt[10].stamp,
        t2: gt[13].stamp,
        delta: gt[10].pose.between(&gt[13].pose),
    }];
    // x̂_2 shifted by d in the world: ‖ε_t‖ = ‖d‖, no rotation error.
    let mut est = gt.clone();
    est[13].pose.x += 0.03;
    est[13].pose.y -= 0.04;
    let rep = evaluate(&rel, &est, &cfg).unwrap();
    assert!((rep.translation_m.mean - 0.05).abs() < 1e-12);
    assert!(rep.rotation_deg.mean < 1e-12);

    // x̂_2 turned on the spot by α: no translation error, rotation |α| in degrees.
    let mut est = gt.clone();
    est[13].pose = Pose2::new(est[13].pose.x, est[13].pose.y, est[13].pose.phi - 0.1);
    let rep = evaluate(&rel, &est, &cfg).unwrap();
    assert!(rep.translation_m.mean < 1e-12);
    assert!((rep.rotation_deg.mean - 0.1f64.to_degrees()).abs() < 1e-9);
    assert!((rep.rotation_sq_deg2.mean - 0.1f64.to_degrees().powi(2)).abs() < 1e-7);

    // x̂_1 turned by α: the relation swings about x̂_1, ‖ε_t‖ = 2‖δ*_t‖ sin(α/2), |ε_φ| = α.
    let mut est = gt.clone();
    let a = 0.2;
    est[10].pose = Pose2::new(est[10].pose.x, est[10].pose.y, est[10].pose.phi + a);
    let rep = evaluate(&rel, &est, &cfg).unwrap();
    let expect = 2.0 * rel[0].delta.translation().norm() * (a / 2.0).sin();
    assert!((rep.translation_m.mean - expect).abs() < 1e-12);
    assert!((rep.rotation_deg.mean - a.to_degrees()).abs() < 1e-9);

    // Angle errors wrap: a heading off by 2π − 0.01 is 0.01 rad off.
    let mut est = gt.clone();
    est[13].pose.phi += 2.0 * std::f64::consts::PI - 0.01;
    let rep = evaluate(&rel, &est, &cfg).unwrap();
    assert!((rep.rotation_deg.mean - 0.01f64.to_degrees()).abs() < 1e-9);
}

#[test]
fn statistics_of_several_relations() {
    let gt = truth();
    let rel = relations_of(&gt)[..3].to_vec(); // (0,1), (1,2), (2,3)
    let mut est = gt.clone();
    // Pose 3 off by 0.1 m: only relation (2,3) is wrong, by 0.1 m.
    est[3].pose.y += 0.1;
    let rep = evaluate(&rel, &est, &RelationsConfig::default()).unwrap();
    let t: Vec<f64> = rep.errors.iter().map(|e| e.translation_m).collect();
    assert!(t[0] < 1e-12 && t[1] < 1e-12 && (t[2] - 0.1).abs() < 1e-12);
    let mean: f64 = 0.1 / 3.0;
    let std = ((2.0 * mean * mean + (0.1 - mean) * (0.1 - mean)) / 2.0).sqrt();
    assert!((rep.translation_m.mean - mean).abs() < 1e-12);
    assert!((rep.translation_m.std - std).abs() < 1e-12);
    assert_eq!(rep.translation_m.count, 3);
    assert!((rep.translation_m.max - 0.1).abs() < 1e-12);
    assert_eq!(Stats::of([].into_iter()), Stats::default());
}

#[test]
fn short_relations_are_those_within_ten_seconds_either_way() {
    assert_eq!(SHORT_RELATIONS_S, 10.0);
    let at = |t: f64, x: f64| StampedPose::new(t, Pose2::new(x, 0.0, 0.0));
    let gt = [
        at(0.0, 0.0),
        at(4.0, 1.0),
        at(9.0, 2.0),
        at(14.0, 3.0),
        at(25.0, 5.0),
    ];
    let rel_of = |i: usize, j: usize| Relation {
        t1: gt[i].stamp,
        t2: gt[j].stamp,
        delta: gt[i].pose.between(&gt[j].pose),
    };
    // (0, 4) 4 s, (4, 9) 5 s, (9, 0) −9 s, (4, 14) exactly 10 s: short; (9, 25), (0, 25): long.
    let rel = [
        rel_of(0, 1),
        rel_of(1, 2),
        rel_of(2, 0),
        rel_of(1, 3),
        rel_of(2, 4),
        rel_of(0, 4),
    ];
    let mut est = gt.to_vec();
    est[2].pose.y += 0.1; // 0.1 m on (4, 9) and (9, 0)
    est[3].pose.phi += 0.01; // 0.01 rad on (4, 14), no translation
    est[4].pose.x += 0.5; // only the long relations
    let rep = evaluate(&rel, &est, &RelationsConfig::default()).unwrap();
    let want_t = Stats::of([0.0, 0.1, 0.1, 0.0].into_iter());
    let want_r = Stats::of([0.0, 0.0, 0.0, 0.01f64.to_degrees()].into_iter());
    assert_eq!(rep.short_translation_m.count, 4);
    assert!((rep.short_translation_m.mean - 0.05).abs() < 1e-12);
    assert!((rep.short_translation_m.std - want_t.std).abs() < 1e-12);
    assert!((rep.short_rotation_deg.mean - want_r.mean).abs() < 1e-9);
    assert!((rep.short_rotation_deg.std - want_r.std).abs() < 1e-9);
    // All relations: the long ones add ‖(0.5, −0.1)‖ ((9, 25)) and 0.5 m ((0, 25)).
    let long = 0.26f64.sqrt();
    assert_eq!(rep.translation_m.count, 6);
    assert!((rep.translation_m.mean - (0.7 + long) / 6.0).abs() < 1e-12);
    assert!((rep.translation_m.max - long).abs() < 1e-12);
}

#[test]
fn unmatched_stamps_are_reported_not_guessed() {
    let gt = truth();
    let rel = relations_of(&gt);
    // Keep every other pose: relations touching a dropped pose cannot be evaluated.
    let est: Vec<StampedPose> = gt.iter().step_by(2).copied().collect();
    let rep = evaluate(&rel, &est, &RelationsConfig::default()).unwrap();
    assert!(!rep.unmatched.is_empty());
    assert_eq!(rep.errors.len() + rep.unmatched.len(), rel.len());
    assert!(rep.translation_m.max < 1e-12);
    // A stamp 2 ms off is outside the 1 ms default, inside a 5 ms tolerance.
    let shifted: Vec<StampedPose> = gt
        .iter()
        .map(|p| StampedPose::new(p.stamp + 2e-3, p.pose))
        .collect();
    let rep = evaluate(&rel, &shifted, &RelationsConfig::default()).unwrap();
    assert_eq!(rep.errors.len(), 0);
    let rep = evaluate(&rel, &shifted, &RelationsConfig { tolerance_s: 5e-3 }).unwrap();
    assert_eq!(rep.errors.len(), rel.len());
    assert!(evaluate(&rel, &gt, &RelationsConfig { tolerance_s: -1.0 }).is_err());
}

#[test]
fn parse_both_forms_and_report_bad_lines() {
    let text = "# comment\n1.5 2.5 0.1 0.2 0 0 0 0.3\n\n3 4 1 2 -0.5\n";
    let r = parse_relations(text.as_bytes()).unwrap();
    assert_eq!(r.len(), 2);
    assert_eq!((r[0].t1, r[0].t2), (1.5, 2.5));
    assert_eq!(
        (r[0].delta.x, r[0].delta.y, r[0].delta.phi),
        (0.1, 0.2, 0.3)
    );
    assert_eq!(r[1].delta.phi, -0.5);
    let e = parse_relations("1 2 3 4 5 6 7 8\n1 2 3\n".as_bytes()).unwrap_err();
    assert_eq!((e.line, e.kind), (2, RelationsErrorKind::ColumnCount(3)));
    let e = parse_relations("1 2 x 4 5\n".as_bytes()).unwrap_err();
    assert_eq!(e.kind, RelationsErrorKind::BadNumber { column: 3 });
    let e = parse_relations("1 2 inf 4 5\n".as_bytes()).unwrap_err();
    assert_eq!(e.kind, RelationsErrorKind::NotFinite { column: 3 });
    let e = parse_relations("1 2 3 4 5 6 7 8 9\n".as_bytes()).unwrap_err();
    assert_eq!(e.kind, RelationsErrorKind::ColumnCount(9));
}

#[test]
fn intel_raw_odometry_against_the_benchmark() {
    let (Some(log), Some(rel)) = (
        common::shared_data("intel/intel.clf.bz2"),
        common::shared_data("intel/intel.relations"),
    ) else {
        return;
    };
    let rel = read_relations(&rel).unwrap();
    assert_eq!(rel.len(), 2984);
    let traj: Vec<StampedPose> = CarmenReader::open(&log, CarmenConfig::default())
        .unwrap()
        .filter_map(|r| match r.unwrap() {
            LogRecord::Scan(s) => Some(StampedPose::new(s.stamp, s.odom.unwrap())),
            _ => None,
        })
        .collect();
    let cfg = RelationsConfig::default();
    let rep = evaluate(&rel, &traj, &cfg).unwrap();
    eprintln!("Intel raw odometry, all relations: {rep}");
    assert!(rep.unmatched.is_empty());
    // About 1200 relations span minutes (loop closures): there raw odometry has drifted by
    // metres, far worse than the published scan-matching figure (0.220 m).
    assert!(rep.translation_m.mean > 1.0, "{rep}");
    // Over relations shorter than 3 s, wheel odometry is good to a few centimetres (measured
    // 0.021 ± 0.019 m), and only under the stated convention (δ* = pose at t2 in the frame at
    // t1): taking the relation the other way round gives errors of about half a metre.
    let short: Vec<Relation> = rel
        .iter()
        .filter(|r| (r.t2 - r.t1).abs() < 3.0)
        .copied()
        .collect();
    let rep = evaluate(&short, &traj, &cfg).unwrap();
    eprintln!("Intel raw odometry, relations under 3 s: {rep}");
    assert!(short.len() > 1000 && rep.translation_m.mean < 0.05, "{rep}");
    let flipped: Vec<Relation> = short
        .iter()
        .map(|r| Relation {
            delta: r.delta.inverse(),
            ..*r
        })
        .collect();
    let bad = evaluate(&flipped, &traj, &cfg).unwrap();
    assert!(
        bad.translation_m.mean > 10.0 * rep.translation_m.mean,
        "{bad}"
    );
}
