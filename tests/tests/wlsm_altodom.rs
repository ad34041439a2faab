//! The alternative odometry on synthetic paths: intervals between feature scans against the
//! ground truth, the independence of the feature scans, the wheel fallback in a corridor,
//! fusion, lidar-only dead reckoning against biased wheel odometry, and the lidar-only guess after
//! a sudden change of motion.

mod wlsm_common;

use fsg_core::geometry::{compound, wrap_angle};
use fsg_core::matching::wlsm::WlsmConfig;
use fsg_core::odometry::altodom::{AltOdomConfig, AltOdometry, IncrementSource, ScanRole};
use fsg_core::{Pose2, Scan, SensorModel};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use wlsm_common::*;

/// One scan of a path: true pose, the scan, and the wheel increment from the previous scan.
struct Step {
    truth: Pose2,
    scan: Scan,
    wheel: (Pose2, Matrix3<f64>),
}

/// A smooth path through `world` at 5 Hz: forward speed `v` (m/s) and turn rate `w(t)`
/// (rad/s). Wheel odometry has a systematic error (2 % distance scale, 0.05 rad/m heading drift)
/// and random noise; its reported covariance models only the random part (as a poorly
/// calibrated robot's would).
fn path(
    world: &World,
    start: Pose2,
    n: usize,
    v: f64,
    w: impl Fn(f64) -> f64,
    seed: u64,
) -> Vec<Step> {
    path_with_speed(world, start, n, |_| v, w, seed)
}

/// As [`path`], with the forward speed `v(t)` (m/s) varying too.
fn path_with_speed(
    world: &World,
    start: Pose2,
    n: usize,
    v: impl Fn(f64) -> f64,
    w: impl Fn(f64) -> f64,
    seed: u64,
) -> Vec<Step> {
    let model = SensorModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dt = 0.2;
    let mut truth = start;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let t = i as f64 * dt;
        let inc = if i == 0 {
            Pose2::IDENTITY
        } else {
            let (ds, dth) = (v(t) * dt, w(t) * dt);
            Pose2::new(ds * (dth / 2.0).cos(), ds * (dth / 2.0).sin(), dth)
        };
        truth = truth.compose(&inc);
        let ds = inc.translation().norm();
        let (sd, sth) = (
            0.01 * ds.sqrt() + 1e-4,
            0.01 * ds.sqrt() + 0.002 * inc.phi.abs().sqrt() + 1e-4,
        );
        let g = |rng: &mut ChaCha8Rng| rng.sample::<f64, _>(StandardNormal);
        let odo = Pose2::new(
            inc.x * 1.02 + sd * g(&mut rng),
            inc.y * 1.02 + sd * g(&mut rng),
            inc.phi + 0.05 * ds + sth * g(&mut rng),
        );
        let cov = Matrix3::from_diagonal(&Vector3::new(sd * sd, sd * sd, sth * sth));
        let mut scan = Scan::with_capacity(BEAMS);
        scan_at(
            world,
            &model,
            &truth,
            &Pose2::new(0.1, 0.0, 0.0),
            &mut rng,
            &mut scan,
            t,
        );
        out.push(Step {
            truth,
            scan,
            wheel: (odo, cov),
        });
    }
    out
}

fn role(i: usize) -> ScanRole {
    if i % 10 == 5 {
        ScanRole::Feature
    } else {
        ScanRole::Matching
    }
}

/// 1.4 loops of a circle of radius 0.8 m around (3.0, 5.0) in the office's upper leg, at
/// 0.3 m/s.
fn office_loop(seed: u64) -> Vec<Step> {
    path(
        &World::office(),
        Pose2::new(3.0, 4.2, 0.0),
        120,
        0.3,
        |_| 0.375,
        seed,
    )
}

#[test]
fn intervals_match_the_true_displacement_between_feature_scans() {
    for (accel, two_sided) in [
        (0.0, true),
        (AltOdomConfig::default().bridge_accel_m_s2, false),
    ] {
        interval_check(accel, two_sided);
    }
}

/// The intervals on the office loop, with the bridge's acceleration terms at `accel` (m/s², and
/// 1.5 × in rad/s²). Whatever the terms, the NEES must stay below the 95 % upper bound (never
/// over-confident). It is expected well below 3: consecutive increments share a scan, so their
/// errors are anti-correlated and the chain's error nearly telescopes, while the compounding
/// treats them as independent (measured: average 0.47 for ten increments per interval). With
/// the acceleration terms at 0 (exact here: the path has constant velocity) it must still be
/// above 0.15, i.e. not inflated by more than about the n/2 that telescoping explains.
fn interval_check(accel: f64, two_sided: bool) {
    let steps = office_loop(21);
    let cfg = AltOdomConfig {
        bridge_accel_m_s2: accel,
        bridge_accel_rad_s2: 1.5 * accel,
        ..Default::default()
    };
    let mut alt = AltOdometry::new(cfg, WlsmConfig::default(), BEAMS).unwrap();
    let mut last_feature: Option<Pose2> = None;
    let (mut n, mut sum_nees) = (0usize, 0.0);
    for (i, s) in steps.iter().enumerate() {
        let r = alt.push(&s.scan, role(i), Some(s.wheel)).unwrap();
        if role(i) == ScanRole::Feature && last_feature.is_none() {
            // The first interval starts at scan 0.
            last_feature = Some(s.truth);
            let _ = steps[0].truth;
        }
        if let Some(iv) = r.interval {
            // Completed by the scan after a feature scan.
            let fi = i - 1;
            assert_eq!(role(fi), ScanRole::Feature);
            assert_eq!(iv.end_stamp, steps[fi].scan.stamp);
            let start = if iv.start_stamp == 0.0 {
                steps[0].truth
            } else {
                last_feature.unwrap()
            };
            let truth = start.between(&steps[fi].truth);
            // SPmodel error e = ⊖x̂ ⊕ x (§12).
            let e = iv.displacement.between(&truth);
            let e = Vector3::new(e.x, e.y, wrap_angle(e.phi));
            let nees = (e.transpose() * iv.covariance.try_inverse().unwrap() * e)[0];
            println!(
                "interval {:.1}-{:.1} s: {} incr ({} wlsm, {} wheel), error {:.1} mm {:.1} mm {:.3} deg, NEES {nees:.2}",
                iv.start_stamp,
                iv.end_stamp,
                iv.increments,
                iv.wlsm,
                iv.wheel,
                e.x * 1e3,
                e.y * 1e3,
                e.z.to_degrees()
            );
            assert!(e.fixed_rows::<2>(0).norm() < 0.02, "interval error {e:?}");
            assert!(e.z.abs() < 0.5f64.to_radians());
            sum_nees += nees;
            n += 1;
            last_feature = Some(steps[fi].truth);
        }
    }
    assert!(n >= 10);
    let avg = sum_nees / n as f64;
    let (lo, hi) = nees_bounds(n, 3);
    let _ = lo;
    println!("bridge accel {accel}: average interval NEES {avg:.2} over {n} intervals (95% [{lo:.2}, {hi:.2}])");
    assert!(avg < hi, "interval NEES {avg} above {hi}");
    if two_sided {
        assert!(
            avg > 0.15,
            "interval NEES {avg}: the covariance is far too large"
        );
    }
}

#[test]
fn feature_scans_are_never_used() {
    // Replacing every feature scan by an empty one changes nothing: bit-identical intervals.
    let steps = office_loop(22);
    let run = |blank: bool| {
        let mut alt =
            AltOdometry::new(AltOdomConfig::default(), WlsmConfig::default(), BEAMS).unwrap();
        let mut blank_scan = Scan::with_capacity(BEAMS);
        let mut out = Vec::new();
        for (i, s) in steps.iter().enumerate() {
            let scan = if blank && role(i) == ScanRole::Feature {
                let model = SensorModel::default();
                blank_scan
                    .fill_from_ranges(
                        &model,
                        &Pose2::IDENTITY,
                        &[f64::NAN; BEAMS],
                        -1.5,
                        0.01,
                        s.scan.stamp,
                    )
                    .unwrap();
                &blank_scan
            } else {
                &s.scan
            };
            if let Some(iv) = alt.push(scan, role(i), Some(s.wheel)).unwrap().interval {
                out.push(iv);
            }
        }
        (out, alt.pose())
    };
    let (a, pa) = run(false);
    let (b, pb) = run(true);
    assert!(!a.is_empty());
    assert_eq!(a, b);
    assert_eq!(pa, pb);
}

#[test]
fn lidar_only_dead_reckoning_beats_biased_wheel_odometry() {
    let steps = office_loop(23);
    let mut alt = AltOdometry::new(AltOdomConfig::default(), WlsmConfig::default(), BEAMS).unwrap();
    let mut odo = Pose2::IDENTITY;
    let mut sources = [0usize; 4];
    for (i, s) in steps.iter().enumerate() {
        let r = alt.push(&s.scan, ScanRole::Matching, None).unwrap();
        if let Some(src) = r.source {
            sources[src as usize] += 1;
        }
        if i > 0 {
            odo = odo.compose(&s.wheel.0);
        }
    }
    let truth = steps[0].truth.between(&steps.last().unwrap().truth);
    let e_lidar = alt.pose().between(&truth);
    let e_odo = odo.between(&truth);
    println!(
        "lidar-only end error {:.3} m {:.2} deg; wheel odometry {:.3} m {:.2} deg; sources {sources:?}",
        e_lidar.translation().norm(),
        e_lidar.phi.to_degrees(),
        e_odo.translation().norm(),
        e_odo.phi.to_degrees()
    );
    assert_eq!(sources[IncrementSource::Wlsm as usize], steps.len() - 1);
    assert!(e_lidar.translation().norm() < 0.05);
    assert!(e_lidar.translation().norm() * 5.0 < e_odo.translation().norm());
}

#[test]
fn corridor_falls_back_to_the_wheels_and_fusion_uses_both() {
    let world = World::corridor(80.0, 2.4);
    let steps = path(&world, Pose2::new(-10.0, 0.0, 0.0), 30, 0.4, |_| 0.0, 24);
    // Fuse degenerate matches: off (the plain fallback), on (the default).
    for fuse_degenerate in [false, true] {
        let fuse = fuse_degenerate;
        let cfg = AltOdomConfig {
            fuse_degenerate,
            ..Default::default()
        };
        let mut alt = AltOdometry::new(cfg, WlsmConfig::default(), BEAMS).unwrap();
        let mut counts = [0usize; 4];
        for s in &steps {
            let r = alt
                .push(&s.scan, ScanRole::Matching, Some(s.wheel))
                .unwrap();
            if let Some(m) = r.matched {
                assert!(m.degenerate, "corridor match not degenerate");
            }
            if let (Some(src), Some((x, c))) = (r.source, r.increment) {
                counts[src as usize] += 1;
                // Along the corridor the increment is the wheel's, never the matcher's guess
                // dressed up as a measurement: its variance is the wheel's.
                assert!(
                    (c[(0, 0)] - s.wheel.1[(0, 0)]).abs() <= 0.05 * s.wheel.1[(0, 0)],
                    "{c:?}"
                );
                if fuse {
                    // Across it, the fused increment is much tighter than the wheels alone.
                    assert!(c[(1, 1)] < 0.1 * s.wheel.1[(1, 1)] + 1e-9);
                    assert!((x.x - s.wheel.0.x).abs() < 1e-3);
                }
            }
        }
        let expect = if fuse {
            IncrementSource::Fused
        } else {
            IncrementSource::Wheel
        };
        assert_eq!(
            counts[expect as usize],
            steps.len() - 1,
            "fuse {fuse}: {counts:?}"
        );
    }
}

#[test]
fn failed_matches_fall_back_with_their_covariance() {
    let steps = office_loop(25);
    let model = SensorModel::default();
    let mut empty = Scan::with_capacity(BEAMS);
    empty
        .fill_from_ranges(&model, &Pose2::IDENTITY, &[8.191; BEAMS], -1.5, 0.01, 0.0)
        .unwrap();
    // With wheels: the wheel increment and its covariance.
    let mut alt = AltOdometry::new(AltOdomConfig::default(), WlsmConfig::default(), BEAMS).unwrap();
    alt.push(&steps[0].scan, ScanRole::Matching, Some(steps[0].wheel))
        .unwrap();
    empty.stamp = steps[1].scan.stamp;
    let r = alt
        .push(&empty, ScanRole::Matching, Some(steps[1].wheel))
        .unwrap();
    assert_eq!(r.source, Some(IncrementSource::Wheel));
    assert!(r.match_error.is_some());
    assert_eq!(
        r.increment.unwrap().1,
        compound(
            &Pose2::IDENTITY,
            &Matrix3::zeros(),
            &steps[1].wheel.0,
            &steps[1].wheel.1
        )
        .1
    );
    // Lidar-only: the prior.
    let cfg = AltOdomConfig::default();
    let mut alt = AltOdometry::new(cfg, WlsmConfig::default(), BEAMS).unwrap();
    alt.push(&steps[0].scan, ScanRole::Matching, None).unwrap();
    let r = alt.push(&empty, ScanRole::Matching, None).unwrap();
    assert_eq!(r.source, Some(IncrementSource::Prior));
    assert_eq!(r.increment.unwrap().1[(0, 0)], cfg.prior_sigma_m.powi(2));
    // Bad input is a typed error.
    let mut bad = steps[2].scan.clone();
    bad.stamp = f64::NAN;
    assert!(alt.push(&bad, ScanRole::Matching, None).is_err());
    let nan = (
        Pose2 {
            x: f64::NAN,
            y: 0.0,
            phi: 0.0,
        },
        Matrix3::zeros(),
    );
    assert!(alt
        .push(&steps[2].scan, ScanRole::Matching, Some(nan))
        .is_err());
    alt.push(&steps[3].scan, ScanRole::Feature, None).unwrap();
    assert!(alt.push(&steps[4].scan, ScanRole::Feature, None).is_err());
}

/// A robot standing still for 60 s (300 scans, new sensor noise in every scan): matched with
/// one keyframe, its pose error is that of one match and it keeps a single keyframe, while
/// scan-to-scan chaining (`keyframe_translation_m = 0`) adds one match's error per scan and
/// random-walks. Also the interval covariances: each must cover its own error (NEES below the
/// 99.9 % χ²₃ bound) in both modes.
#[test]
fn standing_still_does_not_random_walk_with_a_keyframe() {
    let start = Pose2::new(3.0, 4.2, 0.3);
    let steps = path(&World::office(), start, 300, 0.0, |_| 0.0, 5);
    let mut errors = [0.0; 2];
    for (k, kf_t) in [AltOdomConfig::default().keyframe_translation_m, 0.0]
        .into_iter()
        .enumerate()
    {
        let cfg = AltOdomConfig {
            keyframe_translation_m: kf_t,
            ..Default::default()
        };
        let mut alt = AltOdometry::new(cfg, WlsmConfig::default(), BEAMS).unwrap();
        let (mut worst_nees, mut rms_heading, mut n) = (0.0f64, 0.0, 0);
        for (i, s) in steps.iter().enumerate() {
            let r = alt.push(&s.scan, role(i), None).unwrap();
            if let Some(iv) = r.interval {
                // The truth is no motion at all.
                let e = Vector3::new(
                    -iv.displacement.x,
                    -iv.displacement.y,
                    wrap_angle(-iv.displacement.phi),
                );
                let nees = (e.transpose() * iv.covariance.try_inverse().unwrap() * e)[0];
                worst_nees = worst_nees.max(nees);
            }
            rms_heading += alt.pose().phi.powi(2);
            n += 1;
        }
        rms_heading = (rms_heading / n as f64).sqrt();
        let end = alt.pose();
        errors[k] = end.translation().norm();
        println!(
            "keyframe_translation_m {kf_t}: {} keyframes, end error {:.2} mm {:.4} deg, RMS heading \
             {:.4} deg, worst interval NEES {worst_nees:.2}",
            alt.keyframes(),
            end.translation().norm() * 1e3,
            end.phi.to_degrees(),
            rms_heading.to_degrees()
        );
        assert!(
            worst_nees < fsg_core::chi2::chi2_quantile(0.999, 3),
            "{worst_nees}"
        );
        if k == 0 {
            assert_eq!(alt.keyframes(), 1);
            // One match's error (sub-millimetre, hundredths of a degree in this room).
            assert!(end.translation().norm() < 2e-3 && end.phi.abs() < 0.05f64.to_radians());
        }
    }
    // Chaining 270 matches random-walks: several times the error of one.
    assert!(errors[1] > 3.0 * errors[0], "{errors:?}");
}

/// A differential drive's increment covariance has rank 2 (two wheels, three pose components)
/// and is zero while the robot stands still. Fusing a degenerate corridor match with it must
/// neither fail (the information form inverted the wheel covariance; the degenerate match was
/// then used alone, with its 1 m floor along the corridor: on the Intel log the first interval
/// had σ_x = 3.2 m) nor be less certain than the wheels along any direction.
#[test]
fn degenerate_fusion_with_a_singular_wheel_covariance_never_exceeds_the_wheels() {
    use fsg_core::odometry::wheel::{increment_from_poses, OdometryNoise};
    let world = World::corridor(80.0, 2.4);
    // Standing still for 12 scans, then driving along the corridor.
    let mut steps = path(&world, Pose2::new(-10.0, 0.0, 0.0), 12, 0.0, |_| 0.0, 5);
    steps.extend(path(
        &world,
        Pose2::new(-10.0, 0.0, 0.0),
        30,
        0.4,
        |_| 0.0,
        6,
    ));
    let noise = OdometryNoise::default();
    let cfg = AltOdomConfig {
        fuse_degenerate: true,
        ..Default::default()
    };
    let mut alt = AltOdometry::new(cfg, WlsmConfig::default(), BEAMS).unwrap();
    let (mut intervals, mut fused) = (0, 0);
    let mut wheel_interval = (Pose2::IDENTITY, Matrix3::zeros());
    let mut odo = Pose2::IDENTITY;
    // The wheel increment since the last matching scan (across a feature scan, two).
    let mut since = (Pose2::IDENTITY, Matrix3::zeros());
    for (i, s) in steps.iter().enumerate() {
        // The pipeline's wheel model (rank 2), from cumulative poses.
        let next = odo.compose(&s.wheel.0);
        let (inc, cov) = increment_from_poses(&odo, &next, &noise);
        odo = next;
        let wheel = (i > 0).then_some((inc, cov));
        if let Some(w) = wheel {
            wheel_interval = compound(&wheel_interval.0, &wheel_interval.1, &w.0, &w.1);
            since = compound(&since.0, &since.1, &w.0, &w.1);
        }
        let r = alt.push(&s.scan, role(i), wheel).unwrap();
        if let (Some(src), Some((_, c))) = (r.source, r.increment) {
            // Never the degenerate match alone.
            assert_ne!(src, IncrementSource::Wlsm, "scan {i}");
            fused += usize::from(src == IncrementSource::Fused);
            // Not less certain than the wheels in any direction: wheel − fused ⪰ 0.
            let d = since.1 - c;
            let e = d.symmetric_eigen().eigenvalues;
            assert!(e.min() >= -1e-12, "scan {i}: {c:?} vs {:?}", since.1);
        }
        if role(i) == ScanRole::Matching {
            since = (Pose2::IDENTITY, Matrix3::zeros());
        }
        if let Some(iv) = r.interval {
            intervals += 1;
            let (cw, ci) = (wheel_interval.1, iv.additive_covariance);
            // The interval's σ along the corridor stays the wheels' order, not metres (the
            // bridge adds at most a few mm²).
            assert!(ci[(0, 0)] <= 4.0 * cw[(0, 0)] + 1e-5, "{ci:?} vs {cw:?}");
            wheel_interval = (Pose2::IDENTITY, Matrix3::zeros());
        }
    }
    assert!(
        intervals >= 3 && fused >= 20,
        "{intervals} intervals, {fused} fused"
    );
}

/// Runs `steps` lidar-only (every scan a matching scan): the end pose's error against the truth,
/// the increments by source, the recovery counts.
fn lidar_only_end_error(
    steps: &[Step],
    config: AltOdomConfig,
) -> (
    Pose2,
    [usize; 4],
    fsg_core::odometry::altodom::RecoveryCounts,
) {
    let mut alt = AltOdometry::new(config, WlsmConfig::default(), BEAMS).unwrap();
    let mut sources = [0usize; 4];
    for s in steps {
        let r = alt.push(&s.scan, ScanRole::Matching, None).unwrap();
        if let Some(src) = r.source {
            sources[src as usize] += 1;
        }
    }
    let truth = steps[0].truth.between(&steps.last().unwrap().truth);
    let e = alt.pose().between(&truth);
    println!(
        "lidar-only: end error {:.4} m {:.3} deg; sources {sources:?}; {:?}",
        e.translation().norm(),
        e.phi.to_degrees(),
        alt.recoveries()
    );
    (e, sources, alt.recoveries())
}

/// Lidar-only, the robot starts off abruptly (standing, then 0.4 m/s on a 0.8 m circle: the
/// constant-increment guess is 8 cm and 5.7° off, beyond the 5 cm jump gate). The recovery's
/// correlative search confirms the match, so no increment falls back to the prior; without it
/// the start's increment is the prior's guess and its error stays in the chain.
#[test]
fn lidar_only_recovery_follows_a_sudden_start() {
    let speed = |t: f64| if t < 2.0 { 0.0 } else { 0.4 };
    let steps = path_with_speed(
        &World::office(),
        Pose2::new(3.0, 4.2, 0.0),
        60,
        speed,
        |t| speed(t) / 0.8,
        5,
    );
    let run = |recovery: bool| {
        let config = AltOdomConfig {
            lidar_only_recovery: recovery,
            ..AltOdomConfig::default()
        };
        let (e, sources, rec) = lidar_only_end_error(&steps, config);
        (e.translation().norm(), sources, rec)
    };
    let (e_on, src_on, rec_on) = run(true);
    let (e_off, src_off, _) = run(false);
    assert_eq!(src_on[IncrementSource::Prior as usize], 0, "{src_on:?}");
    assert!(rec_on.confirmed + rec_on.rematched >= 1, "{rec_on:?}");
    assert!(e_on < 0.02, "{e_on}");
    // The test can fail: without the recovery the start is a prior increment.
    assert!(src_off[IncrementSource::Prior as usize] >= 1, "{src_off:?}");
    assert!(e_off > 2.0 * e_on, "{e_off} vs {e_on}");
}

/// Lidar-only, the robot turns in place ever faster (up to 0.45 rad per scan), then stops
/// turning at once and drives straight: the constant-increment guess is 26° off, beyond the
/// recovery's 20° window, so that scan falls back to the prior. Its guess, the last good
/// increment, is stale from then on: the next scans are matched from no motion, so no more than
/// a couple of increments fall back and the stale turn is not applied to the straight run.
#[test]
fn lidar_only_does_not_repeat_a_stale_turn() {
    let turn = |t: f64| {
        if t < 0.2 {
            0.0
        } else if t < 3.0 {
            (2.25 * t / 1.2).min(2.25)
        } else {
            0.0
        }
    };
    let speed = |t: f64| if t < 3.0 { 0.0 } else { 0.3 };
    let steps = path_with_speed(
        &World::office(),
        Pose2::new(2.0, 4.0, 0.0),
        36,
        speed,
        turn,
        11,
    );
    let (e, sources, _) = lidar_only_end_error(&steps, AltOdomConfig::default());
    assert!(sources[IncrementSource::Prior as usize] <= 2, "{sources:?}");
    assert!(wrap_angle(e.phi).abs() < 0.5, "{}", e.phi);
}
