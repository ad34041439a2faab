//! Odometry error statistics against the configured E_d, E_b and wheel noise (§9.2, §9.3).

use fsg_core::geometry::wrap_angle;
use fsg_core::odometry::wheel::{OdometryNoise, SystematicErrors, WheelTravel};
use fsg_core::Pose2;
use fsg_sim::{Frame, OdometryErrorConfig, Path, Scenario, Simulator, World};
use nalgebra::{Matrix3, Vector2};

/// An empty world (nothing to cast against, so runs are cheap), scans decimated to ~1 Hz; the
/// odometry still runs at the native 37.5 Hz.
fn drive(waypoints: &[[f64; 2]], odometry: OdometryErrorConfig, seed: u64) -> (Pose2, Pose2) {
    let path = Path {
        start: Pose2::IDENTITY,
        waypoints: waypoints.iter().map(|p| Vector2::new(p[0], p[1])).collect(),
        end_pause_s: 2.0,
        ..Path::default()
    };
    let mut s = Scenario::new("odometry", World::new(), path);
    s.odometry = odometry;
    s.scan_rate_hz = 1.0;
    let mut sim = Simulator::new(s, seed);
    let mut f = Frame::default();
    let mut last = None;
    while sim.next_frame(&mut f) {
        last = Some((f.true_pose, f.odometry));
    }
    last.unwrap()
}

fn systematic(e_d: f64, e_b: f64) -> OdometryErrorConfig {
    let mut c = OdometryErrorConfig::perfect(0.5);
    c.systematic = SystematicErrors { e_d, e_b };
    c
}

#[test]
fn perfect_odometry_is_exact() {
    let (t, o) = drive(
        &[[3.0, 0.0], [3.0, 2.0], [0.0, 0.0]],
        OdometryErrorConfig::perfect(0.5),
        1,
    );
    assert!(
        (t.translation() - o.translation()).norm() < 1e-6,
        "{t:?} {o:?}"
    );
    assert!(wrap_angle(t.phi - o.phi).abs() < 1e-9);
}

#[test]
fn straight_line_heading_drift_follows_e_d() {
    // On a straight line the encoders report Δs/c_R and Δs/c_L, so the odometry turns by
    // L (1/c_R − 1/c_L)/b_n.
    let e = SystematicErrors {
        e_d: 1.01,
        e_b: 1.04,
    };
    let (t, o) = drive(&[[8.0, 0.0]], systematic(e.e_d, e.e_b), 1);
    let expect = 8.0 * (1.0 / e.c_r() - 1.0 / e.c_l()) / 0.5;
    let got = wrap_angle(o.phi - t.phi);
    assert!((got - expect).abs() < 1e-9, "{got} vs {expect}");
    assert!(expect.to_degrees() < -8.0); // poor odometry: ~9° over 8 m
}

#[test]
fn rotation_in_place_is_scaled_by_e_b() {
    // Turning in place, Δs_R = −Δs_L = b_actual Δθ/2; the odometry divides by b_n: E_b Δθ.
    let e = SystematicErrors {
        e_d: 1.0,
        e_b: 1.04,
    };
    // Three right-angle left turns (each a turn in place followed by a 1e-3 m step).
    let (t, o) = drive(
        &[[0.0, 0.0], [0.0, 1e-3], [-1e-3, 1e-3], [-1e-3, 0.0]],
        systematic(e.e_d, e.e_b),
        1,
    );
    let turned = std::f64::consts::FRAC_PI_2 * 3.0;
    let got = wrap_angle(o.phi - t.phi);
    assert!((got - 0.04 * turned).abs() < 1e-6, "{got}");
}

#[test]
fn umbmark_recovers_e_d_and_e_b() {
    // Borenstein & Feng's test: 4 m square, clockwise and counter-clockwise, return errors
    // ε = x_true − x_odometry; E_d and E_b from §9.2's formulas (first order in the errors).
    let l = 4.0;
    let cw = [[l, 0.0], [l, -l], [0.0, -l], [0.0, 0.0]];
    let ccw = [[l, 0.0], [l, l], [0.0, l], [0.0, 0.0]];
    // The formulas are first order: with errors of Borenstein's typical size (E_d − 1 of a few
    // 1e-3, E_b − 1 of about 1e-2) they recover the excess within 10 % (+ 1e-3).
    for (e_d, e_b) in [
        (1.004, 1.0),
        (1.0, 1.01),
        (1.003, 1.01),
        (0.997, 0.99),
        (1.0, 1.0),
    ] {
        let err = |w: &[[f64; 2]]| {
            let (t, o) = drive(w, systematic(e_d, e_b), 1);
            t.translation() - o.translation()
        };
        let est = SystematicErrors::from_umbmark(err(&cw), err(&ccw), l, 0.5);
        assert!(
            (est.e_d - e_d).abs() < 0.1 * (e_d - 1.0f64).abs() + 1e-3,
            "E_d {} vs {e_d} (E_b {e_b})",
            est.e_d
        );
        assert!(
            (est.e_b - e_b).abs() < 0.1 * (e_b - 1.0f64).abs() + 1e-3,
            "E_b {} vs {e_b} (E_d {e_d})",
            est.e_b
        );
    }
}

#[test]
fn random_odometry_error_matches_the_wheel_noise_model() {
    // Monte Carlo over seeds: the covariance of the odometry error at the end of an L-shaped
    // drive equals the §9.3(a) propagation of Σ_Δ = diag(k|Δs_R|, k|Δs_L|) along the path.
    let noise = OdometryNoise {
        k_r: 2e-4,
        k_l: 1e-4,
        wheelbase_m: 0.5,
    };
    let cfg = OdometryErrorConfig {
        systematic: SystematicErrors::default(),
        noise,
    };
    let wp = [[4.0, 0.0], [4.0, 2.0]];
    let n = 400;
    let mut c = Matrix3::zeros();
    let mut mean = nalgebra::Vector3::zeros();
    let mut truth = Pose2::IDENTITY;
    let mut errs = Vec::with_capacity(n);
    for seed in 0..n as u64 {
        let (t, o) = drive(&wp, cfg, seed);
        truth = t;
        let e = nalgebra::Vector3::new(o.x - t.x, o.y - t.y, wrap_angle(o.phi - t.phi));
        mean += e;
        errs.push(e);
    }
    mean /= n as f64;
    for e in &errs {
        c += (e - mean) * (e - mean).transpose();
    }
    c /= (n - 1) as f64;
    // The model: propagate along the true path in small steps (the odometry's own steps are
    // 26.6 ms; the propagation is step-size independent to first order).
    let path = Path {
        start: Pose2::IDENTITY,
        waypoints: wp.iter().map(|p| Vector2::new(p[0], p[1])).collect(),
        ..Path::default()
    };
    let tr = fsg_sim::Trajectory::new(&path);
    let (mut pose, mut sigma) = (Pose2::IDENTITY, Matrix3::zeros());
    let mut prev = tr.state_at(0.0);
    let dt = 0.01;
    let mut t = dt;
    while t < tr.duration() + dt {
        let s = tr.state_at(t);
        let w = WheelTravel::from_arc(s.distance - prev.distance, s.rotation - prev.rotation, 0.5);
        (pose, sigma) = noise.propagate(&pose, &sigma, &w);
        prev = s;
        t += dt;
    }
    assert!((pose.translation() - truth.translation()).norm() < 1e-6);
    for i in 0..3 {
        let r = c[(i, i)] / sigma[(i, i)];
        assert!(
            (0.75..1.3).contains(&r),
            "axis {i}: sample {} model {} ({r})",
            c[(i, i)],
            sigma[(i, i)]
        );
    }
    // The mean error is zero (no systematic part): within 4 standard errors.
    for i in 0..3 {
        assert!(
            mean[i].abs() < 4.0 * (sigma[(i, i)] / n as f64).sqrt(),
            "mean {i}: {}",
            mean[i]
        );
    }
}

#[test]
fn poor_odometry_preset_drifts_by_tens_of_degrees() {
    let s = Scenario::preset("poor-odometry-loop").unwrap();
    let mut sim = Simulator::new(s, 3);
    let mut f = Frame::default();
    let mut last = Frame::default();
    while sim.next_frame(&mut f) {
        std::mem::swap(&mut last, &mut f);
    }
    let drift = wrap_angle(last.odometry.phi - last.true_pose.phi).to_degrees();
    assert!(drift < -30.0, "heading drift {drift}°");
    assert!((last.odometry.translation() - last.true_pose.translation()).norm() > 3.0);
}
