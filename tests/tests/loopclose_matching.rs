//! Loop-closure matching between simulated local maps (fsg-sim's `office-loops` world): the
//! match recovers the true `x_ref_query` from a guess off by up to 1.2 m and 15°, its
//! covariance is consistent (NEES over a Monte Carlo of seeds), a wrong place scores clearly
//! lower, and a featureless corridor shows its degeneracy in the covariance.

mod loopclose_common;

use fsg_core::matching::correlative::{LoopMatch, LoopMatcher, LoopMatcherConfig};
use fsg_core::Pose2;
use fsg_sim::{Scenario, World};
use loopclose_common::*;
use nalgebra::{SymmetricEigen, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{FRAC_PI_2, PI};

/// A revisit: the poses of the reference local map and of the query local map (world frame).
struct Scene {
    name: &'static str,
    reference: Vec<Pose2>,
    query: Vec<Pose2>,
    /// The two passes see different faces of the corridor's recesses (eastbound the west-facing
    /// ones, westbound the east-facing ones), so the walls they share are all along the
    /// corridor: the translation along it is unobservable to the refinement.
    degenerate: bool,
}

fn office() -> World {
    Scenario::preset("office-loops").unwrap().world
}

/// Revisits in the office: the robot passes a stretch again, in the same or the opposite
/// direction, on a slightly different line.
fn scenes() -> Vec<Scene> {
    vec![
        Scene {
            name: "middle corridor, northbound twice",
            reference: run(9.6, 2.0, 9.6, 6.0, FRAC_PI_2, 8, 0.04),
            query: run(9.9, 3.0, 9.9, 5.5, FRAC_PI_2 + 0.05, 4, 0.04),
            degenerate: false,
        },
        Scene {
            name: "south corridor, eastbound then westbound",
            reference: run(12.0, 1.25, 16.0, 1.25, 0.0, 8, 0.04),
            query: run(15.5, 1.1, 13.0, 1.1, PI, 4, 0.04),
            degenerate: true,
        },
        Scene {
            name: "north-west corner, north then east",
            reference: run(1.25, 9.0, 1.25, 12.6, FRAC_PI_2, 8, 0.04),
            query: run(1.5, 12.75, 4.5, 12.75, 0.0, 4, 0.04),
            degenerate: false,
        },
    ]
}

fn clouds(
    world: &World,
    scene: &Scene,
    sxy: f64,
    sphi: f64,
    rng: &mut ChaCha8Rng,
) -> (Vec<Vector2<f64>>, Vec<Vector2<f64>>, Pose2) {
    let (b_ref, r) = local_map(world, &scene.reference, sxy, sphi, rng);
    let (b_q, q) = local_map(world, &scene.query, sxy, sphi, rng);
    (r, q, b_ref.between(&b_q))
}

fn nees(m: &LoopMatch, truth: &Pose2) -> f64 {
    let e = differential_error(&m.pose, truth);
    (e.transpose() * m.covariance.try_inverse().unwrap() * e)[0]
}

/// Monte Carlo over seeds and scenes: accuracy and NEES, for local maps with pose errors
/// `(sxy, sphi)` of their scans.
fn monte_carlo(sxy: f64, sphi: f64, trials: u64) -> (f64, f64, f64, f64, usize) {
    let rigid = sxy == 0.0 && sphi == 0.0;
    let mut degenerate = 0;
    let world = office();
    let mut m = LoopMatcher::new(LoopMatcherConfig::default()).unwrap();
    let (mut sum, mut n, mut worst_xy, mut worst_phi, mut min_score) =
        (0.0, 0, 0.0f64, 0.0f64, 1.0f64);
    for scene in scenes() {
        for seed in 0..trials {
            let mut rng = ChaCha8Rng::seed_from_u64(seed * 7 + 1);
            let (r, q, truth) = clouds(&world, &scene, sxy, sphi, &mut rng);
            let guess = perturb(&truth, 1.2, 15f64.to_radians(), &mut rng);
            m.set_reference(&r).unwrap();
            let res = m.match_points(&q, &guess).unwrap();
            let e = differential_error(&res.pose, &truth);
            let nz = nees(&res, &truth);
            println!(
                "{} seed {seed}: {} ref, {} query, err ({:.4}, {:.4}) m {:.3}°, sd ({:.4}, {:.4}) m {:.3}°, score {:.3}, lik {:.3}, s {:.4} m, it {}, nees {:.2}",
                scene.name,
                r.len(),
                q.len(),
                e.x,
                e.y,
                e.z.to_degrees(),
                res.covariance[(0, 0)].sqrt(),
                res.covariance[(1, 1)].sqrt(),
                res.covariance[(2, 2)].sqrt().to_degrees(),
                res.score,
                res.likelihood,
                res.residual_sigma_m,
                res.iterations,
                nz
            );
            if rigid {
                assert_eq!(res.degenerate > 0, scene.degenerate, "{}", scene.name);
            }
            if res.degenerate > 0 {
                // Along the unobservable direction the error is within the (window's)
                // covariance; across it and in rotation the match is still good.
                for k in 0..3 {
                    assert!(
                        e[k].abs() < 4.0 * res.covariance[(k, k)].sqrt(),
                        "{e:?} {}",
                        res.covariance
                    );
                }
                assert!(e.z.abs() < 1f64.to_radians(), "{e:?}");
                degenerate += 1;
                continue;
            }
            worst_xy = worst_xy.max(e.x.hypot(e.y));
            worst_phi = worst_phi.max(e.z.abs());
            min_score = min_score.min(res.score);
            sum += nz;
            n += 1;
        }
    }
    (sum / n as f64, worst_xy, worst_phi, min_score, degenerate)
}

#[test]
fn rigid_local_maps_are_matched_to_the_truth_with_a_consistent_covariance() {
    let (nees, xy, phi, score, degenerate) = monte_carlo(0.0, 0.0, 10);
    println!(
        "rigid: mean NEES {nees:.2} (3 is consistent), worst {xy:.4} m {:.3}°, min score {score:.3}, {degenerate} degenerate",
        phi.to_degrees()
    );
    assert!(xy < 0.02, "worst translation error {xy} m");
    assert!(
        phi < 0.3f64.to_radians(),
        "worst rotation error {}°",
        phi.to_degrees()
    );
    // Partial overlap: the score is the fraction of the query the reference explains.
    assert!(score > 0.5, "{score}");
    assert!((0.75..12.0).contains(&nees), "mean NEES {nees}");
}

#[test]
fn noisy_local_maps_are_matched_to_the_truth_with_a_consistent_covariance() {
    // Each local map's scan poses carry 1 cm / 0.2° of estimation error.
    let (nees, xy, phi, score, degenerate) = monte_carlo(0.01, 0.2f64.to_radians(), 10);
    println!(
        "noisy: mean NEES {nees:.2} (3 is consistent), worst {xy:.4} m {:.3}°, min score {score:.3}, {degenerate} degenerate",
        phi.to_degrees()
    );
    // The south-corridor scene (10 runs) and at most a few others.
    assert!((10..=13).contains(&degenerate), "{degenerate}");
    assert!(xy < 0.05, "worst translation error {xy} m");
    assert!(
        phi < 0.75f64.to_radians(),
        "worst rotation error {}°",
        phi.to_degrees()
    );
    assert!(score > 0.5, "{score}");
    assert!((0.75..12.0).contains(&nees), "mean NEES {nees}");
}

/// Revisits with full overlap (the same stretch driven again in the same direction), in three
/// different corridors of the office.
fn revisits() -> Vec<Scene> {
    vec![
        Scene {
            name: "middle corridor",
            reference: run(9.6, 2.0, 9.6, 6.0, FRAC_PI_2, 8, 0.04),
            query: run(9.9, 3.0, 9.9, 5.5, FRAC_PI_2 + 0.05, 4, 0.04),
            degenerate: false,
        },
        Scene {
            name: "south corridor",
            reference: run(12.0, 1.25, 16.0, 1.25, 0.0, 8, 0.04),
            query: run(12.5, 1.4, 15.0, 1.4, -0.05, 4, 0.04),
            degenerate: false,
        },
        Scene {
            name: "west corridor",
            reference: run(1.25, 3.0, 1.25, 7.0, FRAC_PI_2, 8, 0.04),
            query: run(1.1, 3.5, 1.1, 6.0, FRAC_PI_2 - 0.05, 4, 0.04),
            degenerate: false,
        },
    ]
}

#[test]
fn a_wrong_place_scores_clearly_below_a_correct_match() {
    let world = office();
    let cfg = LoopMatcherConfig::default();
    let mut m = LoopMatcher::new(cfg).unwrap();
    let sc = revisits();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let other = Scenario::preset("corridor-people").unwrap().world;
    let (_, q_other) = local_map(
        &other,
        &run(5.0, 0.0, 8.0, 0.0, 0.0, 4, 0.04),
        0.0,
        0.0,
        &mut rng,
    );
    let mut correct = 1.0f64;
    let mut wrong = 0.0f64;
    // Every reference against every revisit's query, with the guess of the reference's own
    // revisit (the global level believes the robot is back there), off by up to 1 m and 10°.
    for (i, a) in sc.iter().enumerate() {
        let (b_ref, r) = local_map(&world, &a.reference, 0.0, 0.0, &mut rng);
        let (b_q, _) = local_map(&world, &a.query, 0.0, 0.0, &mut rng);
        let guess = perturb(&b_ref.between(&b_q), 1.0, 10f64.to_radians(), &mut rng);
        m.set_reference(&r).unwrap();
        for (j, b) in sc.iter().enumerate() {
            let (_, q) = local_map(&world, &b.query, 0.0, 0.0, &mut rng);
            let res = m.match_points(&q, &guess).unwrap();
            println!(
                "ref {} query {}: score {:.3} likelihood {:.3}",
                a.name, b.name, res.score, res.likelihood
            );
            if i == j {
                correct = correct.min(res.score);
            } else {
                wrong = wrong.max(res.score);
            }
        }
        // A query from another world (the corridor of `corridor-people`).
        let res = m.match_points(&q_other, &guess).unwrap();
        println!(
            "ref {} query other world: score {:.3} likelihood {:.3}",
            a.name, res.score, res.likelihood
        );
        wrong = wrong.max(res.score);
    }
    println!(
        "lowest correct score {correct:.3}, highest wrong score {wrong:.3}, min_score {}",
        cfg.min_score
    );
    assert!(
        correct > cfg.min_score && wrong < cfg.min_score,
        "{correct} {wrong}"
    );
    assert!(correct - wrong > 0.1, "{correct} {wrong}");
}

#[test]
fn a_featureless_corridor_is_uncertain_along_its_axis() {
    let world = Scenario::preset("featureless-corridor").unwrap().world;
    let mut m = LoopMatcher::new(LoopMatcherConfig::default()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (b_ref, r) = local_map(
        &world,
        &run(-4.0, 0.0, -1.0, 0.0, 0.0, 6, 0.04),
        0.0,
        0.0,
        &mut rng,
    );
    let (b_q, q) = local_map(
        &world,
        &run(-2.5, 0.2, -1.0, 0.2, 0.0, 3, 0.04),
        0.0,
        0.0,
        &mut rng,
    );
    let truth = b_ref.between(&b_q);
    let guess = perturb(&truth, 0.8, 10f64.to_radians(), &mut rng);
    m.set_reference(&r).unwrap();
    let res = m.match_points(&q, &guess).unwrap();
    let e = differential_error(&res.pose, &truth);
    let c = res.covariance;
    let eig = SymmetricEigen::new(c.fixed_view::<2, 2>(0, 0).into_owned());
    let (k_max, k_min) = if eig.eigenvalues[0] > eig.eigenvalues[1] {
        (0, 1)
    } else {
        (1, 0)
    };
    let axis = eig.eigenvectors.column(k_max);
    // The corridor runs along the world's x axis: its direction in the query frame.
    let along = Vector2::new(b_q.phi.cos(), -b_q.phi.sin());
    println!(
        "corridor: err ({:.3}, {:.3}) m {:.3}°; sd major {:.3} m, minor {:.4} m, phi {:.3}°; axis ({:.3}, {:.3}); score {:.3}",
        e.x, e.y, e.z.to_degrees(),
        eig.eigenvalues[k_max].sqrt(), eig.eigenvalues[k_min].sqrt(), c[(2, 2)].sqrt().to_degrees(),
        axis[0], axis[1], res.score
    );
    // Across the corridor and in rotation the match is as good as anywhere ...
    let across = Vector2::new(b_q.phi.sin(), b_q.phi.cos());
    let (e_along, e_across) = (e.xy().dot(&along), e.xy().dot(&across));
    assert!(
        e_across.abs() < 0.01 && e.z.abs() < 0.2f64.to_radians(),
        "{e:?}"
    );
    assert!(eig.eigenvalues[k_min].sqrt() < 0.02);
    // ... along it the covariance is that of the search window, and it says so.
    assert!(eig.eigenvalues[k_max].sqrt() > 0.3, "{c}");
    assert!(
        axis.dot(&along).abs() > 0.99,
        "major axis {axis:?} vs corridor {along:?}"
    );
    // The error along the corridor is within the covariance's reach.
    assert!(e_along.abs() < 3.0 * eig.eigenvalues[k_max].sqrt());
    assert_eq!(res.degenerate, 1);
}
