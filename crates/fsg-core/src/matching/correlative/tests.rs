use super::refine::Normal;
use super::search::floor_i64;
use super::*;

/// Points every 2 cm along the walls of a 6 × 4 m room with a box and a partition (m).
fn room() -> Vec<Vector2<f64>> {
    let walls = [
        ((-3.0, -2.0), (3.0, -2.0)),
        ((3.0, -2.0), (3.0, 2.0)),
        ((3.0, 2.0), (-3.0, 2.0)),
        ((-3.0, 2.0), (-3.0, -2.0)),
        ((0.5, 0.5), (1.3, 0.5)),
        ((1.3, 0.5), (1.3, 1.0)),
        ((-1.5, -2.0), (-1.5, -0.8)),
    ];
    let mut v = Vec::new();
    for ((ax, ay), (bx, by)) in walls {
        let (a, b) = (Vector2::new(ax, ay), Vector2::new(bx, by));
        let n = ((b - a).norm() / 0.02) as usize;
        v.extend((0..n).map(|i| a + (b - a) * (i as f64 / n as f64)));
    }
    v
}

#[test]
fn a_narrower_window_at_run_time_matches_a_matcher_built_with_it() {
    let narrow = LoopMatcherConfig {
        extent_m: 8.0,
        search_xy_m: 0.5,
        search_phi_rad: 0.2,
        max_reference_points: 2000,
        max_query_points: 2000,
        ..LoopMatcherConfig::default()
    };
    let wide = LoopMatcherConfig {
        search_xy_m: 3.0,
        search_phi_rad: 0.6,
        ..narrow
    };
    let r = room();
    let truth = Pose2::new(0.3, -0.2, 0.1);
    let q: Vec<_> = r
        .iter()
        .step_by(3)
        .map(|p| truth.inverse_transform_point(p))
        .collect();
    let (mut a, mut b) = (
        LoopMatcher::new(narrow).unwrap(),
        LoopMatcher::new(wide).unwrap(),
    );
    a.set_reference(&r).unwrap();
    b.set_reference(&r).unwrap();
    for guess in [Pose2::new(0.5, -0.1, 0.0), Pose2::new(0.1, 0.1, 0.2)] {
        let x = a.match_points(&q, &guess).unwrap();
        let y = b.match_points_within(&q, &guess, 0.5, 0.2).unwrap();
        assert!(
            x.pose.between(&y.pose).to_vector().norm() < 1e-9,
            "{x:?} {y:?}"
        );
        assert!((x.covariance - y.covariance).norm() < 1e-12);
        // The full window of the wide matcher finds the same place.
        let z = b.match_points(&q, &guess).unwrap();
        assert!(truth.between(&z.pose).to_vector().norm() < 0.02, "{z:?}");
    }
    assert_eq!(
        b.match_points_within(&q, &Pose2::IDENTITY, f64::NAN, 0.1),
        Err(LoopError::NotFinite)
    );
}

#[test]
fn branch_and_bound_finds_the_exhaustive_optimum() {
    let config = LoopMatcherConfig {
        extent_m: 5.0,
        search_xy_m: 0.4,
        search_phi_rad: 0.15,
        max_reference_points: 2000,
        max_query_points: 2000,
        ..LoopMatcherConfig::default()
    };
    let mut m = LoopMatcher::new(config).unwrap();
    let r = room();
    m.set_reference(&r).unwrap();
    let truth = Pose2::new(0.3, -0.2, 0.1);
    // Every third reference point seen from the query frame.
    let q: Vec<_> = r
        .iter()
        .step_by(3)
        .map(|p| truth.inverse_transform_point(p))
        .collect();
    for guess in [
        Pose2::new(0.5, -0.1, 0.0),
        Pose2::new(0.1, 0.1, 0.2),
        Pose2::new(-1.0, 1.0, 1.0),
    ] {
        let (_, best, _) = m.search(&q, &guess).unwrap();
        // The same rotations as the search, every translation of the window.
        let d_max = q.iter().map(|p| p.norm()).fold(0.0f64, f64::max);
        let n_half = (config.search_phi_rad * d_max / config.resolution_m).ceil() as usize;
        // The plain definition: every query point's padded fine cell, 0 outside the grid.
        let w = m.window as i64;
        let step = config.search_phi_rad / n_half as f64;
        let (res, ext, pad) = (config.resolution_m, config.extent_m, m.field.pad as i64);
        let mut brute = 0;
        for rot in 0..2 * n_half + 1 {
            let x = Pose2::new(
                guess.x,
                guess.y,
                guess.phi + (rot as f64 - n_half as f64) * step,
            );
            let cells: Vec<(i64, i64)> = q
                .iter()
                .map(|p| {
                    let t = x.transform_point(p);
                    (
                        ((t.x + ext) / res).floor() as i64 + pad,
                        ((t.y + ext) / res).floor() as i64 + pad,
                    )
                })
                .collect();
            for ix in -w..=w {
                for iy in -w..=w {
                    let s: u32 = cells
                        .iter()
                        .map(|&(ci, cj)| m.field.level_at(0, ci + ix, cj + iy) as u32)
                        .sum();
                    // The deduplicated score at the same offset is the same sum.
                    assert_eq!(m.score(0, rot, ix as i32, iy as i32), s);
                    brute = brute.max(s);
                }
            }
        }
        assert_eq!(best, brute, "guess {guess:?}");
    }
    // And the match itself lands on the truth.
    let res = m.match_points(&q, &Pose2::new(0.5, -0.1, 0.0)).unwrap();
    let e = res.pose.between(&truth);
    assert!(e.translation().norm() < 1e-3 && e.phi.abs() < 1e-4, "{e:?}");
    assert!(res.score > 0.99 && res.degenerate == 0);
}

#[test]
fn integer_floor_is_the_floor() {
    for v in [
        0.0,
        -0.0,
        0.5,
        -0.5,
        1.0,
        -1.0,
        2.999,
        -2.999,
        1e15 + 0.5,
        -1e15 - 0.5,
        4.5e15,
        -4.5e15,
        1e300,
        -1e300,
        f64::MAX,
        f64::MIN,
    ] {
        let f = v.floor();
        let want = if f >= i64::MAX as f64 {
            i64::MAX
        } else if f <= i64::MIN as f64 {
            i64::MIN
        } else {
            f as i64
        };
        assert_eq!(floor_i64(v), want, "{v}");
    }
}

#[test]
fn unobservable_directions_are_removed_from_the_information() {
    // Pairs on two walls along x only: x is unobservable.
    let mut acc = Normal::zero();
    let w = Matrix2::new(0.0, 0.0, 0.0, 1.0);
    for i in 0..50 {
        let p = Vector2::new(-2.0 + 0.08 * i as f64, if i % 2 == 0 { 1.0 } else { -1.0 });
        acc.add(&Pose2::IDENTITY, &p, &(p + Vector2::new(0.0, 0.001)), &w, 1);
    }
    // A tiny spurious x component, as noisy normals give.
    acc.h[(0, 0)] += 1e-6 * acc.h[(1, 1)];
    let (h, g, removed, pg) = acc.observable(1e-3);
    assert_eq!(removed, 1);
    assert!(h[(0, 0)].abs() < 1e-9 * acc.h[(1, 1)] && (g[0]).abs() < 1e-12);
    // The observable part is kept: y and φ information, and the projection is idempotent.
    assert!((h[(1, 1)] - acc.h[(1, 1)]).abs() < 1e-6 * acc.h[(1, 1)]);
    assert!(((pg * pg) - pg).norm() < 1e-9);
}
