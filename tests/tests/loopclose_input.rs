//! Bad input to the loop matcher gives typed errors, never a panic; bad configurations are
//! refused by `validate`.

use fsg_core::matching::correlative::{LoopError, LoopMatcher, LoopMatcherConfig};
use fsg_core::Pose2;
use nalgebra::Vector2;

/// A reference of two walls at right angles (m).
fn corner(n: usize) -> Vec<Vector2<f64>> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.02;
            if i % 2 == 0 {
                Vector2::new(t, 1.0)
            } else {
                Vector2::new(2.0, t - 1.0)
            }
        })
        .collect()
}

fn small() -> LoopMatcherConfig {
    LoopMatcherConfig {
        max_reference_points: 500,
        max_query_points: 300,
        extent_m: 5.0,
        ..LoopMatcherConfig::default()
    }
}

#[test]
fn bad_points_and_calls_give_typed_errors() {
    let mut m = LoopMatcher::new(small()).unwrap();
    let r = corner(200);
    let q = corner(150);
    assert_eq!(
        m.match_points(&q, &Pose2::IDENTITY),
        Err(LoopError::NoReference)
    );
    assert!(matches!(
        m.set_reference(&corner(501)),
        Err(LoopError::TooManyPoints)
    ));
    assert!(matches!(
        m.set_reference(&r[..10]),
        Err(LoopError::TooFewPoints)
    ));
    let mut bad = r.clone();
    bad[7].x = f64::NAN;
    assert_eq!(m.set_reference(&bad), Err(LoopError::NotFinite));
    bad[7].x = f64::INFINITY;
    assert_eq!(m.set_reference(&bad), Err(LoopError::NotFinite));
    // All points outside the field: none usable.
    let far: Vec<_> = r.iter().map(|p| p + Vector2::new(100.0, 0.0)).collect();
    assert!(matches!(
        m.set_reference(&far),
        Err(LoopError::TooFewPoints)
    ));
    // A failed set_reference leaves no reference behind.
    assert_eq!(
        m.match_points(&q, &Pose2::IDENTITY),
        Err(LoopError::NoReference)
    );

    m.set_reference(&r).unwrap();
    assert!(matches!(
        m.match_points(&corner(301), &Pose2::IDENTITY),
        Err(LoopError::TooManyPoints)
    ));
    assert!(matches!(
        m.match_points(&q[..3], &Pose2::IDENTITY),
        Err(LoopError::TooFewPoints)
    ));
    assert!(matches!(
        m.match_points(&[], &Pose2::IDENTITY),
        Err(LoopError::TooFewPoints)
    ));
    let mut bq = q.clone();
    bq[0].y = f64::NEG_INFINITY;
    assert_eq!(
        m.match_points(&bq, &Pose2::IDENTITY),
        Err(LoopError::NotFinite)
    );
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
        Pose2 {
            x: 0.0,
            y: 0.0,
            phi: f64::NAN,
        },
    ] {
        assert_eq!(m.match_points(&q, &g), Err(LoopError::NotFinite));
    }
    // A guess far outside the field: nothing overlaps.
    assert_eq!(
        m.match_points(&q, &Pose2::new(1e6, -1e6, 0.3)),
        Err(LoopError::NoOverlap)
    );
    // An unwrapped guess angle is fine.
    let ok = m
        .match_points(
            &q,
            &Pose2 {
                x: 0.05,
                y: -0.05,
                phi: 4.0 * std::f64::consts::PI + 0.05,
            },
        )
        .unwrap();
    assert!(ok.pose.x.abs() < 0.02 && ok.pose.phi.abs() < 0.01, "{ok:?}");
    assert!(ok.score > 0.9 && (0.0..=1.0).contains(&ok.likelihood));
    // The truth 2 m beyond a 0.5 m window: the best pose the window holds is on its border.
    let mut narrow = LoopMatcher::new(LoopMatcherConfig {
        search_xy_m: 0.5,
        ..small()
    })
    .unwrap();
    narrow.set_reference(&r).unwrap();
    assert_eq!(
        narrow.match_points(&q, &Pose2::new(-0.8, 0.0, 0.0)),
        Err(LoopError::WindowEdge)
    );
    // Every error displays.
    for e in [
        LoopError::WindowEdge,
        LoopError::Unstable,
        LoopError::NoReference,
        LoopError::NotFinite,
        LoopError::NoOverlap,
        LoopError::TooFewPoints,
        LoopError::TooManyPoints,
    ] {
        assert!(!e.to_string().is_empty());
        let _: &dyn std::error::Error = &e;
    }
}

#[test]
fn bad_configurations_are_refused() {
    assert!(LoopMatcherConfig::default().validate().is_ok());
    let d = LoopMatcherConfig::default();
    let bad = [
        LoopMatcherConfig {
            resolution_m: 0.0,
            ..d
        },
        LoopMatcherConfig {
            resolution_m: f64::NAN,
            ..d
        },
        LoopMatcherConfig { sigma_m: -1.0, ..d },
        LoopMatcherConfig {
            search_xy_m: f64::INFINITY,
            ..d
        },
        LoopMatcherConfig {
            search_phi_rad: 4.0,
            ..d
        },
        LoopMatcherConfig { extent_m: 0.0, ..d },
        LoopMatcherConfig { extent_m: 1e4, ..d },
        LoopMatcherConfig {
            max_reference_points: 0,
            ..d
        },
        LoopMatcherConfig {
            max_query_points: 0,
            ..d
        },
        LoopMatcherConfig {
            inlier_distance_m: 0.0,
            ..d
        },
        LoopMatcherConfig {
            min_score: 1.5,
            ..d
        },
        LoopMatcherConfig {
            correspondence_m: f64::NAN,
            ..d
        },
        LoopMatcherConfig {
            normal_radius_m: 0.01,
            ..d
        },
        LoopMatcherConfig { min_points: 2, ..d },
        LoopMatcherConfig {
            max_iterations: 0,
            ..d
        },
        LoopMatcherConfig {
            degeneracy_ratio: 1.0,
            ..d
        },
        LoopMatcherConfig {
            covariance_inflation: 0.5,
            ..d
        },
        LoopMatcherConfig {
            map_sigma_m: -0.1,
            ..d
        },
        LoopMatcherConfig {
            map_sigma_rad: f64::NAN,
            ..d
        },
        LoopMatcherConfig {
            point_sigma_m: f64::INFINITY,
            ..d
        },
    ];
    for c in bad {
        assert!(c.validate().is_err(), "{c:?}");
        assert!(LoopMatcher::new(c).is_err());
    }
}

#[test]
fn matching_is_deterministic() {
    let mut a = LoopMatcher::new(small()).unwrap();
    let mut b = LoopMatcher::new(small()).unwrap();
    let r = corner(200);
    let q: Vec<_> = corner(150)
        .iter()
        .map(|p| Pose2::new(0.1, -0.2, 0.05).inverse().transform_point(p))
        .collect();
    a.set_reference(&r).unwrap();
    b.set_reference(&r).unwrap();
    let g = Pose2::new(0.4, 0.3, -0.1);
    let x = a.match_points(&q, &g).unwrap();
    let y = b.match_points(&q, &g).unwrap();
    assert_eq!(x, y);
    assert_eq!(x, a.match_points(&q, &g).unwrap());
}
