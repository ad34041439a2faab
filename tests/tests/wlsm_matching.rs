//! WLSM on synthetic scans (ray-cast walls with the LMS 200 noise model): displacement errors
//! against ground truth, the Monte Carlo NEES on a scene other than the calibration room,
//! degeneracy in a featureless corridor, bad input, and determinism.

mod wlsm_common;

use fsg_core::matching::wlsm::{Match, MatchError, Matcher, WlsmConfig};
use fsg_core::{Pose2, Scan, SensorModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use wlsm_common::*;

fn gauss(rng: &mut ChaCha8Rng, s: f64) -> f64 {
    rng.sample::<f64, _>(StandardNormal) * s
}

/// One match in `world` between `p1` and `p1 ⊕ truth`, from a guess perturbed like wheel
/// odometry (5 cm, 1.7°).
fn one_match(
    world: &World,
    matcher: &mut Matcher,
    rng: &mut ChaCha8Rng,
    p1: &Pose2,
    truth: &Pose2,
    mount: &Pose2,
) -> Result<Match, MatchError> {
    let model = SensorModel::default();
    let mut s1 = Scan::with_capacity(BEAMS);
    let mut s2 = Scan::with_capacity(BEAMS);
    scan_at(world, &model, p1, mount, rng, &mut s1, 0.0);
    scan_at(world, &model, &p1.compose(truth), mount, rng, &mut s2, 0.2);
    let guess = Pose2::new(
        truth.x + gauss(rng, 0.05),
        truth.y + gauss(rng, 0.05),
        truth.phi + gauss(rng, 0.03),
    );
    matcher.match_scans(&s1, &s2, &guess)
}

#[test]
fn displacement_errors_against_ground_truth_are_millimetric() {
    let world = World::office();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut matcher = Matcher::new(WlsmConfig::default(), BEAMS).unwrap();
    let mount = Pose2::new(0.12, 0.0, 0.0);
    let cases = [
        (Pose2::new(2.0, 2.0, 0.2), Pose2::new(0.20, 0.00, 0.00)),
        (Pose2::new(1.5, 4.0, -1.2), Pose2::new(0.30, -0.05, 0.10)),
        (Pose2::new(3.0, 1.2, 2.5), Pose2::new(0.10, 0.02, -0.15)),
        (Pose2::new(2.2, 5.5, -0.4), Pose2::new(0.00, 0.00, 0.25)),
        (Pose2::new(5.0, 2.0, 3.0), Pose2::new(0.25, 0.05, 0.05)),
    ];
    for (p1, truth) in cases {
        let m = one_match(&world, &mut matcher, &mut rng, &p1, &truth, &mount).unwrap();
        let e = additive_error(&m.displacement, &truth);
        println!(
            "{truth:?}: error {:.2} mm {:.2} mm {:.4} deg, {} it, {} pairs, mean chi2 {:.2}",
            e[0] * 1e3,
            e[1] * 1e3,
            e[2].to_degrees(),
            m.iterations,
            m.pairs,
            m.mean_chi2
        );
        assert!(m.converged && !m.degenerate);
        assert!(
            e.fixed_rows::<2>(0).norm() < 0.01,
            "translation error {e:?}"
        );
        assert!(e[2].abs() < 0.2f64.to_radians(), "rotation error {e:?}");
        // Each component within 4 reported standard deviations.
        for k in 0..3 {
            assert!(
                e[k].abs() < 4.0 * m.covariance[(k, k)].sqrt(),
                "axis {k}: {e:?} vs {m:?}"
            );
        }
        // The residuals are on the scale of the sensor model. Below 1 at short range: among many
        // noisy segments a centimetre apart, the closest one is picked, which is biased small.
        assert!(
            m.mean_chi2 > 0.25 && m.mean_chi2 < 2.0,
            "mean chi2 {}",
            m.mean_chi2
        );
    }
}

#[test]
fn nees_on_another_scene_is_inside_the_95_percent_interval() {
    // The inflation factor was fixed on the calibration room; this scene, mount and these
    // displacements were not used to choose it.
    const N: usize = 50;
    let world = World::office();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut matcher = Matcher::new(WlsmConfig::default(), BEAMS).unwrap();
    let mount = Pose2::new(0.12, 0.0, 0.0);
    let mut sum = 0.0;
    let mut sum_raw = 0.0;
    for _ in 0..N {
        let p1 = Pose2::new(
            2.0 + rng.gen_range(-0.4..0.4),
            2.0 + rng.gen_range(-0.4..0.4),
            rng.gen_range(-3.0..3.0),
        );
        let truth = Pose2::new(0.25, -0.04, -0.08);
        let m = one_match(&world, &mut matcher, &mut rng, &p1, &truth, &mount).unwrap();
        let e = additive_error(&m.displacement, &truth);
        sum += nees(&e, &m.covariance);
        sum_raw += nees(&e, &m.raw_covariance);
    }
    let avg = sum / N as f64;
    let (lo, hi) = nees_bounds(N, 3);
    println!(
        "office NEES {avg:.2} (raw {:.2}); 95% [{lo:.2}, {hi:.2}]",
        sum_raw / N as f64
    );
    assert!(avg > lo && avg < hi, "NEES {avg} outside [{lo}, {hi}]");
}

#[test]
fn featureless_corridor_is_flagged_degenerate_and_never_confident_along_it() {
    let world = World::corridor(60.0, 2.4);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut matcher = Matcher::new(WlsmConfig::default(), BEAMS).unwrap();
    let truth = Pose2::new(0.30, 0.02, 0.03);
    let p1 = Pose2::new(0.0, 0.1, 0.05);
    let m = one_match(
        &world,
        &mut matcher,
        &mut rng,
        &p1,
        &truth,
        &Pose2::IDENTITY,
    )
    .unwrap();
    println!("{m:?}");
    assert!(
        m.degenerate,
        "corridor not flagged: ratio {}",
        m.information_ratio
    );
    // The weakest direction is the corridor axis (x of the world, rotated into frame 1).
    let axis = nalgebra::Vector2::new((-p1.phi).cos(), (-p1.phi).sin());
    let w = m.weakest_direction;
    assert!(
        (w.x * axis.x + w.y * axis.y).abs() > 0.99,
        "weakest direction {w:?}"
    );
    // Along it the covariance is large (≥ 1 m std), across it the lateral and angle are tight.
    let c = m.covariance.fixed_view::<2, 2>(0, 0);
    let along = (axis.transpose() * c * axis)[0];
    assert!(along >= 1.0, "variance along the corridor {along}");
    let across = nalgebra::Vector2::new(-axis.y, axis.x);
    let e = additive_error(&m.displacement, &truth);
    let lateral = e.x * across.x + e.y * across.y;
    assert!(
        lateral.abs() < 0.01 && e[2].abs() < 0.2f64.to_radians(),
        "{e:?}"
    );
    // A consistent estimate along the corridor, too: the error there is the guess's.
    assert!((e.x * axis.x + e.y * axis.y).powi(2) < along);
}

#[test]
fn a_corridor_with_an_end_wall_is_not_degenerate() {
    let mut world = World::corridor(60.0, 2.4);
    world.walls.push((
        nalgebra::Vector2::new(4.0, -1.2),
        nalgebra::Vector2::new(4.0, 1.2),
    ));
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut matcher = Matcher::new(WlsmConfig::default(), BEAMS).unwrap();
    let truth = Pose2::new(0.30, 0.02, 0.03);
    let m = one_match(
        &world,
        &mut matcher,
        &mut rng,
        &Pose2::IDENTITY,
        &truth,
        &Pose2::IDENTITY,
    )
    .unwrap();
    assert!(!m.degenerate, "ratio {}", m.information_ratio);
    let e = additive_error(&m.displacement, &truth);
    assert!(e.fixed_rows::<2>(0).norm() < 0.01, "{e:?}");
}

#[test]
fn bad_input_gives_typed_errors() {
    let model = SensorModel::default();
    let world = World::office();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut matcher = Matcher::new(WlsmConfig::default(), BEAMS).unwrap();
    let mut s1 = Scan::with_capacity(BEAMS);
    let p = Pose2::new(2.0, 2.0, 0.3);
    scan_at(&world, &model, &p, &Pose2::IDENTITY, &mut rng, &mut s1, 0.0);

    assert_eq!(
        matcher
            .match_to_reference(&s1, &Pose2::IDENTITY)
            .unwrap_err(),
        MatchError::NoReference
    );
    // Nothing in range at all.
    let mut empty = Scan::with_capacity(BEAMS);
    scan_at(
        &World { walls: vec![] },
        &model,
        &p,
        &Pose2::IDENTITY,
        &mut rng,
        &mut empty,
        0.0,
    );
    assert!(matches!(
        matcher.match_scans(&s1, &empty, &Pose2::IDENTITY),
        Err(MatchError::TooFewPoints { current: 0, .. })
    ));
    assert!(matches!(
        matcher.match_scans(&empty, &s1, &Pose2::IDENTITY),
        Err(MatchError::TooFewPoints { reference: 0, .. })
    ));
    // NaN and infinite ranges are invalid beams, never NaN points.
    let mut nan = Scan::with_capacity(BEAMS);
    let ranges = [f64::NAN; BEAMS];
    nan.fill_from_ranges(&model, &Pose2::IDENTITY, &ranges, -1.5, 0.01, 0.0)
        .unwrap();
    assert!(matches!(
        matcher.match_scans(&s1, &nan, &Pose2::IDENTITY),
        Err(MatchError::TooFewPoints { .. })
    ));
    let mut inf = Scan::with_capacity(BEAMS);
    inf.fill_from_ranges(
        &model,
        &Pose2::IDENTITY,
        &[f64::INFINITY; BEAMS],
        -1.5,
        0.01,
        0.0,
    )
    .unwrap();
    assert!(matcher.match_scans(&inf, &s1, &Pose2::IDENTITY).is_err());
    // Non-finite guesses.
    for g in [
        Pose2 {
            x: f64::NAN,
            y: 0.0,
            phi: 0.0,
        },
        Pose2 {
            x: 0.0,
            y: f64::INFINITY,
            phi: 0.0,
        },
    ] {
        assert_eq!(
            matcher.match_scans(&s1, &s1, &g).unwrap_err(),
            MatchError::NonFiniteGuess
        );
    }
    // No overlap: the guess puts the scan 20 m away.
    assert!(matches!(
        matcher.match_scans(&s1, &s1, &Pose2::new(20.0, 0.0, 0.0)),
        Err(MatchError::NoOverlap { .. })
    ));
    // Too many beams for the matcher.
    let mut small = Matcher::new(WlsmConfig::default(), 100).unwrap();
    assert!(matches!(
        small.match_scans(&s1, &s1, &Pose2::IDENTITY),
        Err(MatchError::TooManyBeams {
            got: 361,
            capacity: 100
        })
    ));
    // A scan matched to itself gives the identity.
    let m = matcher
        .match_scans(&s1, &s1, &Pose2::new(0.03, -0.02, 0.01))
        .unwrap();
    assert!(
        m.displacement.translation().norm() < 1e-5 && m.displacement.phi.abs() < 1e-5,
        "{m:?}"
    );
}

#[test]
fn matching_is_deterministic() {
    let world = World::office();
    let truth = Pose2::new(0.2, 0.05, 0.1);
    let run = || {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut matcher = Matcher::new(WlsmConfig::default(), BEAMS).unwrap();
        one_match(
            &world,
            &mut matcher,
            &mut rng,
            &Pose2::new(2.0, 2.0, 0.5),
            &truth,
            &Pose2::IDENTITY,
        )
        .unwrap()
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
}

/// A local map of two scans: the second is added at its true pose in the first's frame; a scan
/// taken beyond both, with a view the first lacks, matches it as accurately as a single scan;
/// the reference capacity is enforced.
#[test]
fn a_local_map_of_two_scans_is_matched_and_bounded() {
    use nalgebra::Vector3;
    let world = World::office();
    let model = SensorModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let p1 = Pose2::new(2.0, 2.0, 0.3);
    let link = Pose2::new(0.4, 0.05, 0.2);
    let truth = Pose2::new(0.7, 0.1, 0.35);
    let mut s = [0, 1, 2].map(|_| Scan::with_capacity(BEAMS));
    for (k, pose) in [p1, p1.compose(&link), p1.compose(&truth)]
        .iter()
        .enumerate()
    {
        scan_at(
            &world,
            &model,
            pose,
            &Pose2::IDENTITY,
            &mut rng,
            &mut s[k],
            0.0,
        );
    }
    let zero = Vector3::zeros();
    let mut m = Matcher::with_reference_capacity(WlsmConfig::default(), BEAMS, 2 * BEAMS).unwrap();
    assert!(matches!(
        m.add_to_reference_moving(&s[1], &link, &zero),
        Err(MatchError::NoReference)
    ));
    m.set_reference(&s[0]).unwrap();
    let one = m.reference_points().len();
    m.add_to_reference_moving(&s[1], &link, &zero).unwrap();
    assert!(m.reference_points().len() > one + BEAMS / 2);
    // Full: a third scan does not fit.
    assert!(matches!(
        m.add_to_reference_moving(&s[1], &link, &zero),
        Err(MatchError::TooManyBeams { .. })
    ));
    let guess = Pose2::new(truth.x + 0.03, truth.y - 0.02, truth.phi + 0.02);
    let r = m.match_to_reference(&s[2], &guess).unwrap();
    let e = additive_error(&r.displacement, &truth);
    assert!(r.converged && !r.degenerate);
    assert!(
        e.fixed_rows::<2>(0).norm() < 0.01 && e[2].abs() < 0.002,
        "{e:?}"
    );
    // The single-scan matcher cannot add anything.
    let mut single = Matcher::new(WlsmConfig::default(), BEAMS).unwrap();
    single.set_reference(&s[0]).unwrap();
    assert!(single.add_to_reference_moving(&s[1], &link, &zero).is_err());
}
