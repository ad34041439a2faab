//! Calibration of `LoopMatcherConfig::covariance_inflation` (ignored: a measurement, not a
//! check). Rigid local maps in fsg-sim's `corridor-people` world — not the office of the NEES
//! tests — matched from guesses off by up to 1.2 m and 15° with κ = 1: the mean NEES over 3
//! is the optimism of the independent-pairs model. Run with
//! `cargo test -p fsg-tests --test loopclose_calibration -- --ignored --nocapture`.

mod loopclose_common;

use fsg_core::matching::correlative::{LoopMatcher, LoopMatcherConfig};
use fsg_sim::Scenario;
use loopclose_common::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
#[ignore]
fn measure_the_optimism_of_the_raw_covariance() {
    let world = Scenario::preset("corridor-people").unwrap().world;
    let cfg = LoopMatcherConfig {
        covariance_inflation: 1.0,
        // The distortion term off: rigid maps, the raw model alone.
        point_sigma_m: 1.0,
        ..LoopMatcherConfig::default()
    };
    let mut m = LoopMatcher::new(cfg).unwrap();
    let scenes = [
        (
            run(2.0, 0.0, 6.0, 0.0, 0.0, 8, 0.04),
            run(3.0, 0.3, 5.5, 0.3, 0.05, 4, 0.04),
        ),
        (
            run(12.0, -0.3, 16.0, -0.3, 0.0, 8, 0.04),
            run(13.0, 0.0, 15.5, 0.0, -0.05, 4, 0.04),
        ),
        (
            run(24.0, 0.0, 19.0, 0.0, std::f64::consts::PI, 8, 0.04),
            run(23.0, 0.2, 20.0, 0.2, 3.1, 4, 0.04),
        ),
    ];
    let (mut sum, mut n) = (0.0, 0);
    for (k, (rp, qp)) in scenes.iter().enumerate() {
        let mut per = 0.0;
        for seed in 0..20u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + seed);
            let (b_ref, r) = local_map(&world, rp, 0.0, 0.0, &mut rng);
            let (b_q, q) = local_map(&world, qp, 0.0, 0.0, &mut rng);
            let truth = b_ref.between(&b_q);
            let guess = perturb(&truth, 1.2, 15f64.to_radians(), &mut rng);
            m.set_reference(&r).unwrap();
            let res = m.match_points(&q, &guess).unwrap();
            let e = differential_error(&res.pose, &truth);
            let nees = (e.transpose() * res.covariance.try_inverse().unwrap() * e)[0];
            per += nees;
            sum += nees;
            n += 1;
            if res.degenerate > 0 {
                println!("scene {k} seed {seed}: degenerate");
            }
        }
        println!("scene {k}: mean NEES {:.2}", per / 20.0);
    }
    println!(
        "mean NEES {:.2} over {n}: optimism {:.2}",
        sum / n as f64,
        sum / n as f64 / 3.0
    );
}
