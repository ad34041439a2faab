//! Zero allocation per match: a counting global allocator around the system one. The matcher
//! and the alternative odometry are built and warmed up, the counter is reset, scans are
//! matched, and the count must stay at zero.

mod wlsm_common;

use fsg_core::matching::wlsm::{Matcher, WlsmConfig};
use fsg_core::odometry::altodom::{AltOdomConfig, AltOdometry, ScanRole};
use fsg_core::{Pose2, Scan, SensorModel};
use nalgebra::Matrix3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use wlsm_common::*;

/// Counts per thread: the two tests run in parallel, and each must see only its own
/// allocations.
#[global_allocator]
static GLOBAL: fsg_tests::CountingAllocator = fsg_tests::CountingAllocator;

#[test]
fn matching_and_alternative_odometry_allocate_nothing_per_scan() {
    let world = World::office();
    let model = SensorModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    // A short path, scans prepared before counting (the scan buffers are the caller's).
    let mut scans: Vec<Scan> = (0..12).map(|_| Scan::with_capacity(BEAMS)).collect();
    let mut pose = Pose2::new(1.5, 1.5, 0.4);
    let step = Pose2::new(0.08, 0.0, 0.03);
    for (i, s) in scans.iter_mut().enumerate() {
        scan_at(
            &world,
            &model,
            &pose,
            &Pose2::IDENTITY,
            &mut rng,
            s,
            i as f64 * 0.2,
        );
        pose = pose.compose(&step);
    }
    let wheel = (
        step,
        Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-4, 1e-4, 1e-4)),
    );
    let mut matcher = Matcher::new(WlsmConfig::default(), BEAMS).unwrap();
    let mut alt = AltOdometry::new(AltOdomConfig::default(), WlsmConfig::default(), BEAMS).unwrap();
    // With the local map of two keyframes, and keyframes every 0.2 m so that it is used.
    let lm = AltOdomConfig {
        local_map: true,
        keyframe_translation_m: 0.2,
        ..Default::default()
    };
    let mut alt_lm = AltOdometry::new(lm, WlsmConfig::default(), BEAMS).unwrap();
    // Motion correction on (as for an LMS 200 at 0.5°: beams spread over 26.6 ms).
    let times: Vec<f64> = (0..BEAMS)
        .map(|i| (i as f64 / BEAMS as f64 - 0.5) * 0.0266)
        .collect();
    alt.set_beam_times(&times).unwrap();
    alt_lm.set_beam_times(&times).unwrap();
    matcher.set_beam_times(&times).unwrap();
    // Warm up.
    matcher.match_scans(&scans[0], &scans[1], &step).unwrap();
    alt.push(&scans[0], ScanRole::Matching, Some(wheel))
        .unwrap();
    alt_lm
        .push(&scans[0], ScanRole::Matching, Some(wheel))
        .unwrap();

    let before = fsg_tests::allocations();
    let mut ok = 0;
    for i in 1..scans.len() {
        if matcher.match_scans(&scans[i - 1], &scans[i], &step).is_ok() {
            ok += 1;
        }
        let role = if i % 5 == 0 {
            ScanRole::Feature
        } else {
            ScanRole::Matching
        };
        let _ = alt.push(&scans[i], role, Some(wheel)).unwrap();
        let _ = alt_lm.push(&scans[i], role, Some(wheel)).unwrap();
    }
    let n = fsg_tests::allocations() - before;
    assert_eq!(ok, scans.len() - 1);
    assert_eq!(n, 0, "{n} allocations while matching");
    assert!(alt_lm.keyframes() >= 3, "{} keyframes", alt_lm.keyframes());
    // Two keyframes' points in the reference.
    assert!(alt_lm.matcher().reference_points().len() > BEAMS);
    // The counter does count.
    let v: Vec<u64> = std::hint::black_box(vec![1, 2, 3]);
    assert!(fsg_tests::allocations() > before + n && v.len() == 3);
}

/// The lidar-only recovery (a correlative search against the keyframe) allocates nothing
/// either: the robot stands, then starts off abruptly (8 cm per scan, beyond the jump gate),
/// so that the match from the guess is arbitrated by the search.
#[test]
fn lidar_only_recovery_allocates_nothing() {
    let world = World::office();
    let model = SensorModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut scans: Vec<Scan> = (0..10).map(|_| Scan::with_capacity(BEAMS)).collect();
    let mut pose = Pose2::new(1.5, 1.5, 0.4);
    for (i, s) in scans.iter_mut().enumerate() {
        scan_at(
            &world,
            &model,
            &pose,
            &Pose2::IDENTITY,
            &mut rng,
            s,
            i as f64 * 0.2,
        );
        if i >= 4 {
            pose = pose.compose(&Pose2::new(0.08, 0.0, 0.05));
        }
    }
    let mut alt = AltOdometry::new(AltOdomConfig::default(), WlsmConfig::default(), BEAMS).unwrap();
    // Warm up.
    alt.push(&scans[0], ScanRole::Matching, None).unwrap();
    alt.push(&scans[1], ScanRole::Matching, None).unwrap();

    let before = fsg_tests::allocations();
    for (i, s) in scans.iter().enumerate().skip(2) {
        let role = if i == 7 {
            ScanRole::Feature
        } else {
            ScanRole::Matching
        };
        let _ = alt.push(s, role, None).unwrap();
    }
    let n = fsg_tests::allocations() - before;
    let r = alt.recoveries();
    assert!(r.confirmed + r.rematched >= 1, "{r:?}");
    assert_eq!(n, 0, "{n} allocations with the recovery");
}
