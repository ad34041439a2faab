//! Loop-closure matching on the real Intel Research Lab log (`../shared/data/intel`; skipped
//! when absent): for the Kümmerle et al. relations between poses more than 60 s apart and
//! closer than 1.2 m (the robot back at a place), a local map of the scans within ±1 s of
//! each pose (their odometry poses relative to the middle scan, as a short local map), matched
//! from the true relation perturbed by up to 1 m and 10°. The relations (from a corrected map,
//! accurate to about a centimetre and a degree) are the ground truth. The NEES of the accepted
//! matches is printed, not asserted: the odometry-built local maps are distorted and the
//! relations' angles are themselves uncertain by about a degree.

use fsg_core::matching::correlative::{LoopMatcher, LoopMatcherConfig};
use fsg_core::{geometry::wrap_angle, Pose2};
use fsg_io::carmen::{CarmenConfig, CarmenReader};
use fsg_io::record::LogRecord;
use fsg_io::relations::read_relations;
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

struct Logged {
    stamp: f64,
    odom: Pose2,
    /// Valid points in the robot frame (m).
    points: Vec<Vector2<f64>>,
}

/// The local map around `t`: the points of the scans within ±`half` s, in the robot frame at
/// the scan nearest `t`.
fn local_map(scans: &[Logged], t: f64, half: f64, out: &mut Vec<Vector2<f64>>) -> f64 {
    out.clear();
    let i = scans.partition_point(|s| s.stamp < t).min(scans.len() - 1);
    // The nearer of the neighbours around `t`.
    let k = if i > 0 && (scans[i - 1].stamp - t).abs() < (scans[i].stamp - t).abs() {
        i - 1
    } else {
        i
    };
    let base = scans[k].odom;
    for s in scans.iter().filter(|s| (s.stamp - t).abs() <= half) {
        let x = base.between(&s.odom);
        out.extend(s.points.iter().map(|p| x.transform_point(p)));
    }
    (scans[k].stamp - t).abs()
}

#[test]
fn intel_revisits_are_matched_to_the_relations() {
    let (Some(log), Some(rel)) = (
        fsg_tests::shared_data("intel/intel.clf.bz2"),
        fsg_tests::shared_data("intel/intel.relations"),
    ) else {
        return;
    };
    let mut scans = Vec::new();
    for rec in CarmenReader::open(&log, CarmenConfig::default()).unwrap() {
        let Ok(LogRecord::Scan(s)) = rec else {
            continue;
        };
        let Some(odom) = s.odom else {
            continue;
        };
        let points = (0..s.ranges.len())
            .filter(|&i| s.is_valid_range(s.ranges[i]) && s.ranges[i] < 20.0)
            .map(|i| {
                let r = f64::from(s.ranges[i]);
                let a = s.bearing(i);
                s.laser_offset
                    .transform_point(&Vector2::new(r * a.cos(), r * a.sin()))
            })
            .collect();
        scans.push(Logged {
            stamp: s.stamp,
            odom,
            points,
        });
    }
    let relations = read_relations(&rel).unwrap();
    let revisits: Vec<_> = relations
        .iter()
        .filter(|r| (r.t2 - r.t1).abs() > 60.0 && r.delta.translation().norm() < 1.2)
        .collect();
    let cfg = LoopMatcherConfig {
        max_reference_points: 8000,
        max_query_points: 8000,
        ..Default::default()
    };
    let mut m = LoopMatcher::new(cfg).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (mut r, mut q) = (Vec::new(), Vec::new());
    let (mut errors, mut nees, mut accepted, mut good_accepted) = (Vec::new(), Vec::new(), 0, 0);
    let mut failed = 0;
    let mut nees_xy = Vec::new();
    let step = (revisits.len() / 40).max(1);
    for rel in revisits.iter().step_by(step) {
        let d1 = local_map(&scans, rel.t1, 1.0, &mut r);
        let d2 = local_map(&scans, rel.t2, 1.0, &mut q);
        if d1 > 0.01 || d2 > 0.01 {
            println!(
                "relation {:.3} -> {:.3}: no scan at its stamps ({d1:.3}, {d2:.3} s off)",
                rel.t1, rel.t2
            );
            continue;
        }
        let truth = rel.delta;
        let a: f64 = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
        let s: f64 = rng.gen_range(0.0..1.0);
        let guess = Pose2::new(
            truth.x + s * a.cos(),
            truth.y + s * a.sin(),
            truth.phi + rng.gen_range(-0.17..0.17),
        );
        m.set_reference(&r).unwrap();
        let res = match m.match_points(&q, &guess) {
            Ok(res) => res,
            Err(e) => {
                println!(
                    "t {:.1} -> {:.1}: {} / {} points: {e}",
                    rel.t1,
                    rel.t2,
                    r.len(),
                    q.len()
                );
                failed += 1;
                continue;
            }
        };
        let d = res.pose.between(&truth);
        let e = Vector3::new(d.x, d.y, wrap_angle(d.phi));
        let err = e.xy().norm();
        // The relations' own angles are good to about a degree only: single-scan matches
        // here, with translation errors below 2 cm, differ from them by ±0.5–2°.
        let good = err < 0.1 && e.z.abs() < 3f64.to_radians();
        if res.score >= cfg.min_score {
            accepted += 1;
            good_accepted += usize::from(good);
            nees.push((e.transpose() * res.covariance.try_inverse().unwrap() * e)[0]);
            let cxy = res.covariance.fixed_view::<2, 2>(0, 0).into_owned();
            nees_xy.push((e.xy().transpose() * cxy.try_inverse().unwrap() * e.xy())[0]);
        }
        println!(
            "t {:.1} -> {:.1}: {} / {} points, err {:.3} m {:.2}°, score {:.3}, sd ({:.3}, {:.3}) m {:.2}°, s {:.4}",
            rel.t1, rel.t2, r.len(), q.len(), err, e.z.to_degrees(), res.score,
            res.covariance[(0, 0)].sqrt(), res.covariance[(1, 1)].sqrt(), res.covariance[(2, 2)].sqrt().to_degrees(),
            res.residual_sigma_m
        );
        errors.push(err);
    }
    errors.sort_by(f64::total_cmp);
    nees.sort_by(f64::total_cmp);
    nees_xy.sort_by(f64::total_cmp);
    println!(
        "translation-only NEES of the accepted (2 is consistent): median {:.2}, mean {:.2}",
        nees_xy.get(nees_xy.len() / 2).copied().unwrap_or(f64::NAN),
        nees_xy.iter().sum::<f64>() / nees_xy.len().max(1) as f64
    );
    let median = errors[errors.len() / 2];
    let within = errors.iter().filter(|&&e| e < 0.1).count();
    let mean_nees = nees.iter().sum::<f64>() / nees.len().max(1) as f64;
    println!(
        "{} revisits of {}: median error {median:.3} m, {within} within 0.1 m; {accepted} accepted at min_score ({good_accepted} good), \
         NEES of the accepted: median {:.2}, mean {mean_nees:.2}",
        errors.len(), revisits.len(), nees.get(nees.len() / 2).copied().unwrap_or(f64::NAN)
    );
    println!("{failed} failed");
    assert!(failed * 10 <= errors.len(), "{failed} failed");
    assert!(median < 0.05, "median error {median} m");
    assert!(
        within * 10 >= errors.len() * 8,
        "{within} of {} within 0.1 m",
        errors.len()
    );
    // One accepted revisit (976053166.8 -> 976053479.7) sits 0.166 m from its relation along
    // a corridor with score 0.92, from the perturbed guess and from the relation itself, with
    // single scans as with these local maps: the data, not the search, disagree with it.
    assert!(
        accepted >= 10 && good_accepted * 10 >= accepted * 9,
        "{good_accepted} of {accepted} accepted are right"
    );
}
