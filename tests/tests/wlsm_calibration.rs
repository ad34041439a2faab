//! The Monte Carlo measurement behind the fixed covariance inflation factor (§8.8, §13 item 15):
//! §8.8's calibration room, the LMS 200 model, displacement (0.35 m, 0.12 m, 6°). The raw NEES of
//! both correspondence models is printed; the test asserts that the default (point-to-line with
//! the default inflation) is inside the 95 % interval of the average NEES, as a regression guard.

mod wlsm_common;

use fsg_core::matching::wlsm::{CorrespondenceModel, Matcher, WlsmConfig};
use fsg_core::{Pose2, Scan, SensorModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use wlsm_common::*;

const RUNS: usize = 400;

/// Average raw NEES, average NEES with the configured inflation, and RMS errors.
fn monte_carlo(config: WlsmConfig, seed: u64) -> (f64, f64, [f64; 3]) {
    let world = World::calibration_room();
    let model = SensorModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut matcher = Matcher::new(config, BEAMS).unwrap();
    let mut s1 = Scan::with_capacity(BEAMS);
    let mut s2 = Scan::with_capacity(BEAMS);
    let truth = Pose2::new(0.35, 0.12, 6f64.to_radians());
    let (mut raw, mut infl) = (0.0, 0.0);
    let mut sq = [0.0; 3];
    let mut converged = 0;
    for _ in 0..RUNS {
        // Anywhere in the room at least 0.6 m from the walls and the pillar, any heading.
        let p1 = loop {
            let p = Pose2::new(
                rng.gen_range(0.6..6.5),
                rng.gen_range(0.6..5.0),
                rng.gen_range(-3.1..3.1),
            );
            let q = p.compose(&truth);
            let clear = |x: f64, y: f64| !(4.4..6.0).contains(&x) || !(1.4..3.0).contains(&y);
            if clear(p.x, p.y)
                && clear(q.x, q.y)
                && q.x > 0.6
                && q.x < 7.4
                && q.y > 0.6
                && q.y < 5.4
            {
                break p;
            }
        };
        let p2 = p1.compose(&truth);
        scan_at(
            &world,
            &model,
            &p1,
            &Pose2::IDENTITY,
            &mut rng,
            &mut s1,
            0.0,
        );
        scan_at(
            &world,
            &model,
            &p2,
            &Pose2::IDENTITY,
            &mut rng,
            &mut s2,
            0.2,
        );
        let n = |rng: &mut ChaCha8Rng, s: f64| rng.sample::<f64, _>(StandardNormal) * s;
        let guess = Pose2::new(
            truth.x + n(&mut rng, 0.05),
            truth.y + n(&mut rng, 0.05),
            truth.phi + n(&mut rng, 0.03),
        );
        let m = matcher.match_scans(&s1, &s2, &guess).expect("match");
        assert!(!m.degenerate, "{m:?}");
        converged += usize::from(m.converged);
        let e = additive_error(&m.displacement, &truth);
        raw += nees(&e, &m.raw_covariance);
        infl += nees(&e, &m.covariance);
        for k in 0..3 {
            sq[k] += e[k] * e[k];
        }
    }
    assert!(
        converged * 10 >= RUNS * 9,
        "only {converged} of {RUNS} runs converged"
    );
    let n = RUNS as f64;
    (raw / n, infl / n, sq.map(|s| (s / n).sqrt()))
}

#[test]
fn default_inflation_makes_the_calibration_room_consistent() {
    let (raw, infl, rms) = monte_carlo(WlsmConfig::default(), 1);
    let (lo, hi) = nees_bounds(RUNS, 3);
    println!(
        "point-to-line: raw NEES {raw:.2}, inflated {infl:.2} (95% [{lo:.2}, {hi:.2}]); RMS error {:.2} mm {:.2} mm {:.4} deg",
        rms[0] * 1e3,
        rms[1] * 1e3,
        rms[2].to_degrees()
    );
    assert!(
        infl > lo && infl < hi,
        "inflated NEES {infl} outside [{lo}, {hi}]"
    );
    // The raw estimate is optimistic, as §8.8 warns: the factor is needed, and not by chance.
    assert!(
        raw > hi,
        "raw NEES {raw} is already consistent: the inflation factor is stale"
    );
}

#[test]
fn uniform_tangent_model_is_more_optimistic_than_point_to_line() {
    let cfg = WlsmConfig {
        model: CorrespondenceModel::Uniform,
        covariance_inflation: 1.0,
        // A 2-D residual to the foot point converges linearly along the surfaces (like
        // point-to-point ICP): re-associate at every step and allow many more of them.
        freeze_after: u32::MAX,
        max_iterations: 400,
        tolerance_mahalanobis: 1e-4,
        ..Default::default()
    };
    let (raw_u, _, rms) = monte_carlo(cfg, 2);
    let (raw_pl, _, _) = monte_carlo(WlsmConfig::default(), 2);
    println!(
        "uniform (Pfister) tangent model: raw NEES {raw_u:.2}; point-to-line {raw_pl:.2}; RMS error {:.2} mm {:.2} mm {:.4} deg",
        rms[0] * 1e3,
        rms[1] * 1e3,
        rms[2].to_degrees()
    );
    assert!(
        raw_u > raw_pl,
        "§8.8: the uniform model should be the more optimistic"
    );
}
