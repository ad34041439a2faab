use super::*;
use crate::sensor::SensorModel;

#[test]
fn dombi_union_matches_the_table() {
    // Check 16 of §13.
    let table = [
        (0.5, [0.6316, 0.8, 0.8043, 0.8571]),
        (1.0, [0.4615, 0.6667, 0.7209, 0.75]),
        (2.0, [0.3774, 0.5858, 0.7012, 0.6796]),
        (5.0, [0.3299, 0.5346, 0.7, 0.6328]),
        (50.0, [0.3029, 0.5035, 0.7, 0.6033]),
    ];
    let pairs = [(0.3, 0.3), (0.5, 0.5), (0.2, 0.7), (0.6, 0.6)];
    for (lambda, want) in table {
        for (k, &(a, b)) in pairs.iter().enumerate() {
            assert!(
                (dombi_union(a, b, lambda) - want[k]).abs() < 6e-5,
                "λ={lambda} {a} {b}"
            );
        }
    }
    for lambda in [0.5, 1.0, 3.0] {
        assert!((dombi_union(0.37, 0.0, lambda) - 0.37).abs() < 1e-12);
        assert_eq!(dombi_union(0.37, 1.0, lambda), 1.0);
    }
    for (lambda, want) in [(0.5, 0.9615), (1.0, 0.7143), (2.0, 0.4415)] {
        let mut a = 0.0;
        for _ in 0..10 {
            a = dombi_union(a, 0.2, lambda);
        }
        assert!((a - want).abs() < 6e-5, "{lambda}: {a}");
    }
}

#[test]
fn the_additive_form_is_the_dombi_union() {
    for lambda in [0.5, 1.0, 2.5] {
        let g = FuzzyGrid::new(GridConfig {
            lambda,
            decay: 1.0,
            ..GridConfig::default()
        })
        .unwrap();
        let (a, b) = (0.3, 0.65);
        let z = g.generator(a) + g.generator(b);
        let q = z.powf(1.0 / lambda);
        assert!((q / (1.0 + q) - dombi_union(a, b, lambda)).abs() < 1e-12);
    }
}

#[test]
fn fast_floor_and_ceil_agree_with_libm() {
    for x in [
        -3.5, -3.0, -2.999, -0.2, -0.0, 0.0, 0.2, 1.0, 1.5, 7.9999, 123456.7,
    ] {
        assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        if x >= 0.0 {
            assert_eq!(ceil_usize(x), x.ceil() as usize, "{x}");
        }
    }
}

#[test]
fn derived_sets_follow_eqs_5_and_6() {
    let s = CellSets::from_memberships(0.2, 0.9);
    assert!((s.ambiguous - 0.2).abs() < 1e-15);
    assert!((s.indeterminate - 0.1).abs() < 1e-15);
    assert!((s.support - 0.8).abs() < 1e-15);
    assert_eq!(CellSets::from_memberships(0.0, 0.0).support, 0.0);
    assert!(CellSets::from_memberships(0.9, 0.9).support < 0.11);
}

/// A scan of a wall y = `wall_y` (world) from `pose`, 361 beams over 180°.
fn wall_scan(model: &SensorModel, pose: &Pose2, wall_y: f64, scan: &mut Scan) {
    let mut ranges = [f64::INFINITY; 361];
    for (i, r) in ranges.iter_mut().enumerate() {
        let th = pose.phi - std::f64::consts::FRAC_PI_2 + (i as f64 * 0.5).to_radians();
        let s = th.sin();
        if s > 1e-9 {
            let d = (wall_y - pose.y) / s;
            if d < 8.0 {
                *r = d;
            }
        }
    }
    scan.fill_from_ranges(
        model,
        &Pose2::IDENTITY,
        &ranges,
        -std::f64::consts::FRAC_PI_2,
        0.5f64.to_radians(),
        0.0,
    )
    .unwrap();
}

#[test]
fn a_wall_seen_from_several_poses_is_supported_and_the_free_space_is_empty() {
    let model = SensorModel::default();
    let mut grid = FuzzyGrid::new(GridConfig::default()).unwrap();
    let mut scan = Scan::with_capacity(361);
    for k in 0..40 {
        let pose = Pose2::new(0.01 * k as f64, 0.0, std::f64::consts::FRAC_PI_2);
        wall_scan(&model, &pose, 2.0, &mut scan);
        grid.update(&scan, &pose).unwrap();
    }
    for x in [-2.0, -1.0, 0.0, 0.5, 1.0, 2.0] {
        let s = grid.sets_at(&Vector2::new(x, 2.0 - 0.003));
        assert!(s.support > 0.7, "wall at x={x}: {s:?}");
        let f = grid.sets_at(&Vector2::new(x * 0.5, 1.0));
        assert!(f.empty > 0.85 && f.support < 0.01, "free at x={x}: {f:?}");
    }
    // Behind the wall nothing is known.
    assert!(grid.sets_at(&Vector2::new(0.0, 2.5)).indeterminate > 0.99);
    // Outside the window, no evidence.
    assert_eq!(grid.support_at(&Vector2::new(100.0, 0.0)), 0.0);
    // The fast tests agree with the full computation everywhere.
    for i in 0..400 {
        let p = Vector2::new(-3.0 + 0.015 * i as f64, 0.5 + 0.004 * i as f64);
        assert_eq!(grid.empty_at(&p), grid.sets_at(&p).empty, "{p}");
    }
    assert_eq!(grid.empty_at(&Vector2::new(100.0, 0.0)), 0.0);
    for i in 0..400 {
        let p = Vector2::new(-3.0 + 0.015 * i as f64, 1.9 + 0.0005 * i as f64);
        for tau in [0.0, 0.3, 0.6, 0.9] {
            assert_eq!(
                grid.supports(&p, tau),
                grid.support_at(&p) >= tau,
                "{p} {tau}"
            );
        }
    }
}

#[test]
fn one_scan_marks_every_cell_in_front_of_a_wall_empty() {
    // The multi-resolution start of the empty rays leaves no hole: one scan of a wall 3 m
    // ahead marks every cell wholly inside the field of view, short of the stand-off, empty.
    let model = SensorModel::default();
    let mut grid = FuzzyGrid::new(GridConfig {
        decay: 1.0,
        ..GridConfig::default()
    })
    .unwrap();
    let mut scan = Scan::with_capacity(361);
    let pose = Pose2::new(0.013, -0.007, std::f64::consts::FRAC_PI_2);
    wall_scan(&model, &pose, 3.0, &mut scan);
    grid.update(&scan, &pose).unwrap();
    let c = 0.05;
    let mut checked = 0;
    for i in -50..50 {
        for j in 0..60 {
            let centre = Vector2::new((i as f64 + 0.5) * c, (j as f64 + 0.5) * c);
            let d = centre - pose.translation();
            // On beams that reach the wall within 8 m (the others carry no reading here),
            // beyond the first cell, and short of the empty region's end (3 m minus the
            // stand-off and the taper).
            if d.y < 0.45 * d.norm() || d.norm() < 2.0 * c || centre.y > 3.0 - 0.25 - 2.0 * c {
                continue;
            }
            checked += 1;
            assert!(grid.sets_at(&centre).empty > 0.3, "hole at {centre}");
        }
    }
    assert!(checked > 4000, "{checked}");
}

#[test]
fn evidence_keeps_its_world_position_while_the_window_moves() {
    let model = SensorModel::default();
    let cfg = GridConfig {
        half_extent_m: 3.0,
        decay: 1.0,
        ..GridConfig::default()
    };
    let mut grid = FuzzyGrid::new(cfg).unwrap();
    let mut scan = Scan::with_capacity(361);
    let pose = Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    for _ in 0..20 {
        wall_scan(&model, &pose, 2.0, &mut scan);
        grid.update(&scan, &pose).unwrap();
    }
    let p = Vector2::new(0.4, 2.0 - 0.003);
    let before = grid.sets_at(&p);
    assert!(before.support > 0.5);
    // Readings that carry no information (not finite) move the window without evidence.
    let nothing = [f64::NAN; 361];
    scan.fill_from_ranges(&model, &Pose2::IDENTITY, &nothing, -1.5, 0.01, 0.0)
        .unwrap();
    for k in 1..=20 {
        let moved = Pose2::new(0.037 * k as f64, -0.021 * k as f64, 0.3);
        grid.update(&scan, &moved).unwrap();
        assert_eq!(grid.sets_at(&p), before, "step {k}");
    }
    // The point leaves the window: when it comes back, the cell was cleared.
    grid.update(&scan, &Pose2::new(10.0, 0.0, 0.0)).unwrap();
    assert_eq!(grid.sets_at(&p).occupied, 0.0);
    grid.update(&scan, &pose).unwrap();
    assert_eq!(grid.sets_at(&p).occupied, 0.0);
    // And a window shifted by less than its side clears exactly the cells that entered.
    for _ in 0..5 {
        wall_scan(&model, &pose, 2.0, &mut scan);
        grid.update(&scan, &pose).unwrap();
    }
    scan.fill_from_ranges(&model, &Pose2::IDENTITY, &nothing, -1.5, 0.01, 0.0)
        .unwrap();
    let v = grid.sets_at(&p);
    grid.update(&scan, &Pose2::new(2.0, 0.0, 0.0)).unwrap();
    assert_eq!(grid.sets_at(&p), v, "still inside the window");
    grid.update(&scan, &Pose2::new(3.6, 0.0, 0.0)).unwrap();
    assert_eq!(grid.sets_at(&p).occupied, 0.0, "left the window");
    grid.update(&scan, &Pose2::new(2.0, 0.0, 0.0)).unwrap();
    assert_eq!(grid.sets_at(&p).occupied, 0.0, "re-entered cleared");
    let view = grid.view();
    assert_eq!(view.cells_per_side(), 120);
    let c = view.cell_center(60, 60).unwrap();
    assert!((c - Vector2::new(2.025, 0.025)).norm() < 1e-9, "{c}");
    assert!(view.sets(120, 0).is_none());
}

#[test]
fn rate_scaling_keeps_the_evidence_per_second() {
    let d = GridConfig::default();
    let same = d.scaled_to_rate(REFERENCE_RATE_HZ);
    assert!((same.k_occupied - d.k_occupied).abs() < 1e-12 && (same.decay - d.decay).abs() < 1e-12);
    let slow = d.scaled_to_rate(REFERENCE_RATE_HZ / 4.0);
    // Four times fewer updates: each carries four times the generator, and decays as much
    // as four reference updates.
    let z = |k: f64| k / (1.0 - k);
    assert!((z(slow.k_occupied) - 4.0 * z(d.k_occupied)).abs() < 1e-9);
    assert!((slow.decay - d.decay.powi(4)).abs() < 1e-12);
    assert!(slow.validate().is_ok());
    assert_eq!(d.scaled_to_rate(f64::NAN), d);
}

#[test]
fn bad_input_is_rejected() {
    assert!(FuzzyGrid::new(GridConfig {
        cell_size_m: 0.0,
        ..GridConfig::default()
    })
    .is_err());
    assert!(FuzzyGrid::new(GridConfig {
        decay: 1.5,
        ..GridConfig::default()
    })
    .is_err());
    assert!(FuzzyGrid::new(GridConfig {
        k_empty: 1.0,
        ..GridConfig::default()
    })
    .is_err());
    assert!(FuzzyGrid::new(GridConfig {
        half_extent_m: 1e6,
        ..GridConfig::default()
    })
    .is_err());
    let mut g = FuzzyGrid::new(GridConfig::default()).unwrap();
    let scan = Scan::with_capacity(4);
    assert_eq!(
        g.update(&scan, &Pose2::new(f64::NAN, 0.0, 0.0)),
        Err(GridError::NonFinitePose)
    );
}
