//! WLSM and the alternative odometry on the simulator (fsg-sim):
//! displacement errors and NEES against the ground truth, degeneracy in the featureless
//! corridor, and lidar-only dead reckoning on `poor-odometry-loop` against the wheel odometry.

use fsg_core::geometry::wrap_angle;
use fsg_core::matching::wlsm::{Matcher, WlsmConfig};
use fsg_core::odometry::altodom::{AltOdomConfig, AltOdometry, IncrementSource, ScanRole};
use fsg_core::{Pose2, Scan};
use fsg_sim::{beam_time_offset, Frame, Scenario, Simulator};
use nalgebra::Vector3;

/// Runs a scenario, calling `f(frame, scan, beam_times)` with every frame, its corrected scan
/// and the time of each beam relative to the stamp (s; the LMS 200's two interleaved mirror
/// revolutions at 0.5°, from the simulator's timing model).
fn run(scenario: Scenario, seed: u64, mut f: impl FnMut(&Frame, &Scan, &[f64])) {
    let mount = scenario.mount;
    let mut sim = Simulator::new(scenario, seed);
    let model = *sim.sensor_model();
    let variant = model.config().variant;
    let mut frame = Frame::with_capacity(721);
    let mut scan = Scan::with_capacity(721);
    let mut times = Vec::with_capacity(721);
    while sim.next_frame(&mut frame) {
        times.clear();
        times.extend(
            (0..frame.words.len())
                .map(|i| frame.scan_start + beam_time_offset(variant, i) - frame.stamp),
        );
        scan.fill_from_words(&model, &mount, &frame.words, frame.stamp)
            .unwrap();
        f(&frame, &scan, &times);
    }
}

#[test]
fn lidar_only_dead_reckoning_on_poor_odometry_loop_is_far_better_than_the_wheels() {
    let s = Scenario::preset("poor-odometry-loop").unwrap();
    let mut alt = AltOdometry::new(AltOdomConfig::default(), WlsmConfig::default(), 721).unwrap();
    let (mut first, mut last): (Option<(Pose2, Pose2)>, (Pose2, Pose2)) =
        (None, Default::default());
    let mut counts = [0usize; 4];
    let (mut worst_lidar, mut worst_odo) = (0.0f64, 0.0f64);
    let mut times_set = false;
    run(s, 1, |frame, scan, times| {
        // The LMS 200 sweeps its beams over 26.6 ms: correct the scans for the motion.
        if !times_set {
            alt.set_beam_times(times).unwrap();
            times_set = true;
        }
        let r = alt.push(scan, ScanRole::Matching, None).unwrap();
        if let Some(src) = r.source {
            counts[src as usize] += 1;
        }
        let (t0, o0) = *first.get_or_insert((frame.true_pose, frame.odometry));
        let truth = t0.between(&frame.true_pose);
        worst_lidar = worst_lidar.max(alt.pose().between(&truth).translation().norm());
        worst_odo = worst_odo.max(
            o0.between(&frame.odometry)
                .between(&truth)
                .translation()
                .norm(),
        );
        last = (truth, o0.between(&frame.odometry));
    });
    let (truth, odo) = last;
    let e_l = alt.pose().between(&truth);
    let e_o = odo.between(&truth);
    println!(
        "poor-odometry-loop, lidar only: end error {:.3} m {:.2} deg (worst {:.3} m); wheels {:.3} m {:.2} deg (worst {:.3} m); \
         increments wlsm/fused/wheel/prior {counts:?}",
        e_l.translation().norm(),
        e_l.phi.to_degrees(),
        worst_lidar,
        e_o.translation().norm(),
        e_o.phi.to_degrees(),
        worst_odo
    );
    assert!(
        counts[IncrementSource::Wlsm as usize] as f64 > 0.98 * counts.iter().sum::<usize>() as f64
    );
    // "Far better": a tenth of the wheels' error, in position and heading, at the end and worst.
    assert!(e_l.translation().norm() < 0.1 * e_o.translation().norm());
    assert!(e_l.phi.abs() < 0.1 * e_o.phi.abs());
    assert!(worst_lidar < 0.1 * worst_odo);
}

#[test]
fn simulated_displacements_are_accurate_and_consistent() {
    // The office loops without people, mixed pixels or motion during the scan: the conditions of
    // the sensor model. Every 4th scan pair is matched (0.32 s apart), from the wheel odometry.
    let mut s = Scenario::preset("office-loops").unwrap();
    s.people.clear();
    s.mixed_pixel_rate = 0.0;
    s.motion_during_scan = false;
    let mut matcher = Matcher::new(WlsmConfig::default(), 721).unwrap();
    let mut prev: Option<(Pose2, Pose2, Scan)> = None;
    let (mut n, mut sum_nees, mut worst_t, mut worst_r, mut k) =
        (0usize, 0.0, 0.0f64, 0.0f64, 0usize);
    let mut degenerate = 0;
    run(s, 2, |frame, scan, _| {
        k += 1;
        if k % 4 != 0 || n >= 150 {
            return;
        }
        if let Some((t1, o1, s1)) = &prev {
            let truth = t1.between(&frame.true_pose);
            let guess = o1.between(&frame.odometry);
            let m = matcher.match_scans(s1, scan, &guess).unwrap();
            if m.degenerate {
                degenerate += 1;
            } else {
                let e = Vector3::new(
                    m.displacement.x - truth.x,
                    m.displacement.y - truth.y,
                    wrap_angle(m.displacement.phi - truth.phi),
                );
                worst_t = worst_t.max(e.fixed_rows::<2>(0).norm());
                worst_r = worst_r.max(e[2].abs());
                sum_nees += (e.transpose() * m.covariance.try_inverse().unwrap() * e)[0];
                n += 1;
            }
        }
        prev = Some((frame.true_pose, frame.odometry, scan.clone()));
    });
    let avg = sum_nees / n as f64;
    let k3 = (n * 3) as u32;
    let (lo, hi) = (
        fsg_core::chi2::chi2_quantile(0.025, k3) / n as f64,
        fsg_core::chi2::chi2_quantile(0.975, k3) / n as f64,
    );
    println!(
        "office-loops: {n} matches ({degenerate} degenerate), worst error {:.1} mm {:.3} deg, NEES {avg:.2} (95% [{lo:.2}, {hi:.2}])",
        worst_t * 1e3,
        worst_r.to_degrees()
    );
    assert!(n >= 100);
    assert!(worst_t < 0.02 && worst_r < 0.3f64.to_radians());
    assert!(avg > lo && avg < hi, "NEES {avg} outside [{lo}, {hi}]");
}

#[test]
fn featureless_corridor_is_degenerate_along_its_axis() {
    let s = Scenario::preset("featureless-corridor").unwrap();
    let mut matcher = Matcher::new(WlsmConfig::default(), 721).unwrap();
    let mut prev: Option<(Pose2, Pose2, Scan)> = None;
    let (mut n, mut flagged) = (0, 0);
    run(s, 3, |frame, scan, _| {
        if let Some((t1, o1, s1)) = &prev {
            let truth = t1.between(&frame.true_pose);
            let m = matcher
                .match_scans(s1, scan, &o1.between(&frame.odometry))
                .unwrap();
            n += 1;
            if m.degenerate {
                flagged += 1;
                // The weakest direction is the corridor axis (x; the robot drives along it).
                let axis = Vector3::new(truth.phi.cos(), -truth.phi.sin(), 0.0);
                assert!(m.weakest_direction.dot(&axis).abs() > 0.95, "{m:?}");
                assert!(
                    m.covariance[(0, 0)] >= 1.0,
                    "not large along the corridor: {m:?}"
                );
            }
            // Never falsely confident: the along-axis error is within 3 σ whatever the flag.
            let ex = m.displacement.x - truth.x;
            assert!(
                ex.abs() < 3.0 * m.covariance[(0, 0)].sqrt(),
                "{ex} vs {m:?}"
            );
        }
        prev = Some((frame.true_pose, frame.odometry, scan.clone()));
    });
    println!("featureless-corridor: {flagged} of {n} matches flagged degenerate");
    assert!(n > 20 && flagged * 10 >= n * 9, "{flagged} of {n}");
}

#[test]
fn lms200_beam_times_agree_with_the_simulator_timing() {
    let s = Scenario::preset("poor-odometry-loop").unwrap();
    let variant = s.sensor.variant;
    let mut ours = Vec::new();
    fsg_core::matching::wlsm::lms200_beam_times(variant, &mut ours);
    let mut checked = false;
    run(s, 4, |_, _, times| {
        if !checked {
            assert_eq!(ours.len(), times.len());
            for (a, b) in ours.iter().zip(times) {
                assert!((a - b).abs() < 1e-9, "{a} vs {b}");
            }
            checked = true;
        }
    });
    assert!(checked);
}
