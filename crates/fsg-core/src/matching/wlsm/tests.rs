use std::f64::consts::PI;

use crate::geometry::wrap_angle;

use super::reference::{fast_atan2, segment_distance2, FAST_ATAN2_ERROR};
use super::solve::{analyse, Accumulated};
use super::*;

#[test]
fn config_validation_catches_bad_values() {
    assert!(WlsmConfig::default().validate().is_ok());
    let bad = [
        WlsmConfig {
            max_iterations: 0,
            ..Default::default()
        },
        WlsmConfig {
            gate_final_m: f64::NAN,
            ..Default::default()
        },
        WlsmConfig {
            gate_initial_m: 0.01,
            ..Default::default()
        },
        WlsmConfig {
            gate_shrink: 1.5,
            ..Default::default()
        },
        WlsmConfig {
            chi2_gate_probability: 1.0,
            ..Default::default()
        },
        WlsmConfig {
            covariance_inflation: 0.5,
            ..Default::default()
        },
        WlsmConfig {
            degeneracy_ratio: 0.0,
            ..Default::default()
        },
        WlsmConfig {
            min_pairs: 2,
            ..Default::default()
        },
    ];
    for c in bad {
        assert!(c.validate().is_err(), "{c:?}");
        assert!(Matcher::new(c, 10).is_err());
    }
    assert!(Matcher::new(WlsmConfig::default(), 0).is_err());
}

#[test]
fn fast_atan2_is_accurate() {
    let mut worst: f64 = 0.0;
    for i in 0..20000 {
        let a = -PI + 2.0 * PI * (i as f64 + 0.5) / 20000.0;
        for r in [1e-3, 1.0, 30.0] {
            let (y, x) = (r * a.sin(), r * a.cos());
            worst = worst.max(wrap_angle(fast_atan2(y, x) - y.atan2(x)).abs());
        }
    }
    assert!(worst < 0.1 * FAST_ATAN2_ERROR, "worst error {worst}");
    assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    assert!((fast_atan2(0.0, -1.0) - PI).abs() < 1e-12);
    assert!((fast_atan2(1.0, 0.0) - 0.5 * PI).abs() < 1e-5);
}

#[test]
fn segment_distance_is_the_point_to_segment_distance() {
    let a = Vector2::new(1.0, 0.0);
    let t = Vector2::new(0.0, 1.0);
    let (d2, s) = segment_distance2(&Vector2::new(1.5, 0.5), &a, &t, 2.0);
    assert!((d2 - 0.25).abs() < 1e-12 && (s - 0.25).abs() < 1e-12);
    let (d2, s) = segment_distance2(&Vector2::new(1.0, 3.0), &a, &t, 2.0);
    assert!((d2 - 1.0).abs() < 1e-12 && (s - 1.5).abs() < 1e-12);
}

#[test]
fn step_and_covariance_invert_a_regular_information() {
    let m = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
    let acc = Accumulated {
        information: m,
        gradient: Vector3::new(1.0, -2.0, 0.5),
        pairs: 10,
        radius2: 40.0,
        ..Default::default()
    };
    let a = analyse(&acc, 1e-6).unwrap();
    assert!(!a.degenerate);
    let inv = m.try_inverse().unwrap();
    assert!((a.covariance(1.0) - inv).norm() < 1e-10);
    assert!((a.step(&acc.gradient) - inv * acc.gradient).norm() < 1e-10);
}

#[test]
fn a_null_direction_is_flagged_and_left_alone() {
    // No information along x at all.
    let m = Matrix3::new(0.0, 0.0, 0.0, 0.0, 3.0, 0.2, 0.0, 0.2, 2.0);
    let acc = Accumulated {
        information: m,
        gradient: Vector3::new(1.0, -2.0, 0.5),
        pairs: 10,
        radius2: 10.0,
        ..Default::default()
    };
    let a = analyse(&acc, 1e-3).unwrap();
    assert!(a.degenerate);
    assert!(a.weakest[0] > 0.999);
    assert!(a.step(&acc.gradient)[0].abs() < 1e-12);
    let c = a.covariance(1.0);
    assert!(c[(0, 0)] >= 1.0);
    assert!(c.iter().all(|v| v.is_finite()));
}
