use super::*;

#[test]
fn interpolation_follows_the_constant_velocity_arc() {
    let x = Pose2::new(0.4, 0.1, 0.3);
    let h = interpolate(&x, 0.5);
    // Two halves compose to the whole.
    let w = h.compose(&h);
    assert!(
        (w.x - x.x).abs() < 1e-12 && (w.y - x.y).abs() < 1e-12 && (w.phi - x.phi).abs() < 1e-12
    );
    assert_eq!(interpolate(&x, 0.0), Pose2::new(0.0, 0.0, 0.0));
    let one = interpolate(&x, 1.0);
    assert!((one.x - x.x).abs() < 1e-12 && (one.y - x.y).abs() < 1e-12);
    let tiny = Pose2::new(0.1, 0.0, 1e-12);
    assert!((interpolate(&tiny, 0.25).x - 0.025).abs() < 1e-12);
}

#[test]
fn fusion_weights_by_information() {
    let xo = Pose2::new(1.0, 0.0, 0.0);
    let xs = Pose2::new(1.2, 0.0, 0.0);
    let q = Matrix3::identity() * 0.01;
    let (x, c) = fuse(&xo, &q, &xs, &(q * 3.0)).unwrap();
    // Weights 3:1 towards the more precise one.
    assert!((x.x - 1.05).abs() < 1e-12);
    assert!((c[(0, 0)] - 0.0075).abs() < 1e-12);
    // Angles are fused across ±π.
    let (x, _) = fuse(
        &Pose2::new(0.0, 0.0, 3.1),
        &q,
        &Pose2::new(0.0, 0.0, -3.1),
        &q,
    )
    .unwrap();
    assert!(x.phi.abs() > 3.1);
    // A zero (standing still) or singular wheel covariance is kept as is: the fusion is
    // never less certain than the wheels (it failed and fell back to the match alone).
    let (x, c) = fuse(&xo, &Matrix3::zeros(), &xs, &q).unwrap();
    assert_eq!(x, xo);
    assert!(c.iter().all(|v| v.abs() < 1e-18));
    let rank2 = Matrix3::from_diagonal(&Vector3::new(0.01, 0.0, 0.001));
    let wide = Matrix3::from_diagonal(&Vector3::new(1.0, 1e-4, 1e-4));
    let (x, c) = fuse(&xo, &rank2, &Pose2::new(1.3, 0.02, 0.01), &wide).unwrap();
    assert!(c[(0, 0)] <= 0.01 && c[(1, 1)] == 0.0 && c[(2, 2)] <= 1e-4);
    assert_eq!(x.y, 0.0);
    // Equal to the information form when both are invertible.
    let qs = Matrix3::new(
        0.02, 0.003, 0.001, 0.003, 0.01, -0.002, 0.001, -0.002, 0.005,
    );
    let (_, c) = fuse(&xo, &q, &xs, &qs).unwrap();
    let info = (q.try_inverse().unwrap() + qs.try_inverse().unwrap())
        .try_inverse()
        .unwrap();
    assert!((c - info).norm() < 1e-15);
    assert!(fuse(&xo, &Matrix3::zeros(), &xs, &Matrix3::zeros()).is_none());
}

#[test]
fn config_validation() {
    assert!(AltOdomConfig::default().validate().is_ok());
    for c in [
        AltOdomConfig {
            min_overlap: 1.5,
            ..Default::default()
        },
        AltOdomConfig {
            prior_sigma_m: 0.0,
            ..Default::default()
        },
        AltOdomConfig {
            bridge_accel_rad_s2: f64::NAN,
            ..Default::default()
        },
        AltOdomConfig {
            recovery_search_m: 0.0,
            ..Default::default()
        },
        AltOdomConfig {
            recovery_search_m: 6.0,
            ..Default::default()
        },
        AltOdomConfig {
            recovery_search_rad: f64::NAN,
            ..Default::default()
        },
    ] {
        assert!(c.validate().is_err());
    }
}
