//! TUM and KITTI files: exact round trips, the column layout evo expects, and bad input.

use fsg_core::Pose2;
use fsg_io::kitti::{read_kitti, read_times, write_kitti, write_times};
use fsg_io::tum::{quaternion_yaw, read_tum, write_tum, TrajectoryErrorKind};
use fsg_io::StampedPose;

fn poses() -> Vec<StampedPose> {
    let mut out = Vec::new();
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut u = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    for i in 0..200 {
        let phi = (u() * 2.0 - 1.0) * std::f64::consts::PI;
        out.push(StampedPose::new(
            976052857.337530 + i as f64 * 0.2131 + u() * 1e-6,
            Pose2::new((u() - 0.5) * 1e3, (u() - 0.5) * 1e-4, phi),
        ));
    }
    out.push(StampedPose::new(
        0.0,
        Pose2::new(0.0, 0.0, std::f64::consts::PI),
    ));
    out.push(StampedPose::new(1e-7, Pose2::new(-0.0, 1e-300, -3.1)));
    out
}

#[test]
fn tum_round_trip_is_exact_and_has_eight_columns() {
    let p = poses();
    let bytes = write_tum(Vec::new(), &p).unwrap();
    let text = String::from_utf8(bytes.clone()).unwrap();
    for line in text.lines() {
        assert_eq!(line.split(' ').count(), 8, "{line:?}");
        assert!(!line.ends_with(' ') && !line.contains('e') && !line.contains("  "));
    }
    let back = read_tum(&bytes[..]).unwrap();
    assert_eq!(back.len(), p.len());
    for (a, b) in p.iter().zip(&back) {
        assert_eq!(a.stamp.to_bits(), b.stamp.to_bits());
        assert_eq!((a.pose.x, a.pose.y), (b.pose.x, b.pose.y));
        let d = fsg_core::geometry::wrap_angle(a.pose.phi - b.pose.phi);
        assert!(d.abs() < 1e-15, "{} vs {}", a.pose.phi, b.pose.phi);
    }
    // The documented 2D mapping: θ = π/2 → qz = qw = √½.
    let one = write_tum(
        Vec::new(),
        &[StampedPose::new(
            1.5,
            Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2),
        )],
    )
    .unwrap();
    let cols: Vec<f64> = std::str::from_utf8(&one)
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect();
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert_eq!(&cols[..6], &[1.5, 1.0, 2.0, 0.0, 0.0, 0.0]);
    assert!((cols[6] - h).abs() < 3e-16 && (cols[7] - h).abs() < 3e-16);
}

#[test]
fn tum_reader_handles_comments_non_unit_quaternions_and_errors() {
    let text = "# timestamp tx ty tz qx qy qz qw\n1 2 3 9 0 0 2 2\n\n";
    let p = read_tum(text.as_bytes()).unwrap();
    assert_eq!(p.len(), 1);
    assert!((p[0].pose.phi - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    // A rotation about x only has no yaw.
    assert!(quaternion_yaw(1.0, 0.0, 0.0, 0.0).unwrap().abs() < 1e-15);
    let e = read_tum("1 2 3 4 5 6 7\n".as_bytes()).unwrap_err();
    assert_eq!(
        (e.line, e.kind),
        (
            1,
            TrajectoryErrorKind::ColumnCount {
                expected: 8,
                found: 7
            }
        )
    );
    let e = read_tum("# c\n1 2 3 4 0 0 0 0\n".as_bytes()).unwrap_err();
    assert_eq!(
        (e.line, e.kind),
        (2, TrajectoryErrorKind::DegenerateRotation)
    );
    let e = read_tum("1 2 nan 4 0 0 0 1\n".as_bytes()).unwrap_err();
    assert_eq!(e.kind, TrajectoryErrorKind::NotFinite { column: 3 });
    let e = read_tum("1 2 x 4 0 0 0 1\n".as_bytes()).unwrap_err();
    assert_eq!(e.kind, TrajectoryErrorKind::BadNumber { column: 3 });
    let e = write_tum(Vec::new(), &[StampedPose::new(f64::NAN, Pose2::IDENTITY)]).unwrap_err();
    assert_eq!(e.kind, TrajectoryErrorKind::NonFinitePose);
}

#[test]
fn kitti_round_trip_and_layout() {
    let p = poses();
    let bytes = write_kitti(Vec::new(), &p).unwrap();
    let text = std::str::from_utf8(&bytes).unwrap();
    for line in text.lines() {
        let v: Vec<f64> = line.split(' ').map(|t| t.parse().unwrap()).collect();
        assert_eq!(v.len(), 12);
        // [R | t] with R a rotation about z: orthonormal, last row (0 0 1 0).
        assert_eq!(
            (v[2], v[6], v[8], v[9], v[10], v[11]),
            (0.0, 0.0, 0.0, 0.0, 1.0, 0.0)
        );
        assert!((v[0] * v[0] + v[4] * v[4] - 1.0).abs() < 1e-15);
        assert_eq!((v[0], v[1]), (v[5], -v[4]));
    }
    let back = read_kitti(&bytes[..]).unwrap();
    for (a, b) in p.iter().zip(&back) {
        assert_eq!((a.pose.x, a.pose.y), (b.x, b.y));
        assert!(fsg_core::geometry::wrap_angle(a.pose.phi - b.phi).abs() < 1e-15);
    }
    let times = read_times(&write_times(Vec::new(), &p).unwrap()[..]).unwrap();
    assert_eq!(times, p.iter().map(|s| s.stamp).collect::<Vec<_>>());
    let e = read_kitti("1 0 0 1 0 1 0 2 0 0 1\n".as_bytes()).unwrap_err();
    assert_eq!(
        e.kind,
        TrajectoryErrorKind::ColumnCount {
            expected: 12,
            found: 11
        }
    );
    let e = read_kitti("0 0 0 1 0 0 0 2 0 0 1 0\n".as_bytes()).unwrap_err();
    assert_eq!(e.kind, TrajectoryErrorKind::DegenerateRotation);
}
