//! The EKF of the stochastic map on a synthetic world with exact ground truth (§10–§12).

mod ekf_world;

use ekf_world::*;
use fsg_core::chi2::chi2_quantile;
use fsg_core::ekf::consistency::{feature_nees, mean_nees_interval, robot_error, robot_nees};
use fsg_core::ekf::{EkfConfig, EkfSlam, UpdateReport};
use fsg_core::{Pose2, Segment};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const PER_LOOP: usize = 60;

/// Runs `steps` EKF steps from the first true pose; `check(k, filter, truth_in_W, report)`.
fn run(
    seed: u64,
    steps: usize,
    config: EkfConfig,
    mut check: impl FnMut(usize, &EkfSlam, &Pose2, &UpdateReport),
) {
    let walls = room();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut f = EkfSlam::new(config).unwrap();
    let x0 = true_pose(0, PER_LOOP);
    let mut obs: Vec<Segment> = Vec::with_capacity(64);
    for k in 0..steps {
        let x = true_pose(k, PER_LOOP);
        if k > 0 {
            let u = true_pose(k - 1, PER_LOOP).between(&x);
            let q = odometry_covariance(&u);
            let u_hat = noisy_odometry(&u, &q, &mut rng);
            f.predict(&u_hat, &q).unwrap();
        }
        observe(&walls, &x, &mut rng, &mut obs);
        let rep = f.update(&obs).unwrap();
        check(k, &f, &x0.between(&x), &rep);
    }
}

#[test]
fn pose_error_stays_within_three_sigma_and_the_map_does_not_duplicate() {
    let steps = 2 * PER_LOOP;
    let (mut inside, mut total, mut worst) = (0usize, 0usize, 0.0f64);
    let mut second_loop = (0usize, 0usize);
    let mut last_size = 0;
    let (mut ambiguous, mut total_obs) = (0, 0);
    run(7, steps, EkfConfig::default(), |k, f, truth, rep| {
        ambiguous += rep.ambiguous;
        total_obs += rep.observations;
        let e = robot_error(&f.robot(), truth);
        let p = f.map().robot_covariance();
        for i in 0..3 {
            let z = e[i].abs() / p[(i, i)].sqrt().max(1e-12);
            total += 1;
            inside += usize::from(z <= 3.0);
            if k > 0 {
                worst = worst.max(z);
            }
        }
        if k >= PER_LOOP {
            second_loop.0 += rep.observations;
            second_loop.1 += rep.matched;
        }
        last_size = rep.map_size;
    });
    let frac = inside as f64 / total as f64;
    eprintln!(
        "within 3σ: {frac:.4}, worst {worst:.2}σ, second-loop matched {second_loop:?}, map {last_size}, \
         ambiguous {ambiguous}"
    );
    assert!(frac >= 0.99, "pose error within 3σ only {frac}");
    assert!(worst < 4.5, "worst pose error {worst}σ");
    // The room has 9 walls: once mapped, re-observations pair instead of adding duplicates.
    // A duplicate can only come from a gate miss, whose rate is 1 − α = 1% per test (IC and
    // joint), as in the paper's scheme: allow twice that.
    let ratio = second_loop.1 as f64 / second_loop.0 as f64;
    assert!(ratio > 0.95, "second-loop matching ratio {ratio}");
    let extra = last_size - 9;
    assert!(
        extra as f64 <= 0.02 * total_obs as f64,
        "{extra} duplicates for {total_obs} observations"
    );
    // Not augmenting the ambiguous observations can only reduce the duplicates.
    let config = EkfConfig {
        augment_ambiguous: false,
        ..EkfConfig::default()
    };
    let mut size = 0;
    run(7, steps, config, |_, _, _, rep| size = rep.map_size);
    assert!(
        size >= 9 && size <= last_size - ambiguous.min(last_size - 9),
        "{size}"
    );
}

#[test]
fn monte_carlo_pose_nees_is_consistent_early_in_the_run() {
    const RUNS: usize = 30;
    const STEPS: usize = 40;
    // "Early": the first fifth of the loop, before the filter has re-linearised many times.
    const EARLY: usize = 12;
    let mut sum = [0.0f64; STEPS];
    let mut nis = (0.0f64, 0usize);
    for run_i in 0..RUNS {
        run(
            1000 + run_i as u64,
            STEPS,
            EkfConfig::default(),
            |k, f, truth, rep| {
                if k > 0 {
                    sum[k] += robot_nees(f.map(), truth).unwrap();
                }
                nis.0 += rep.nis;
                nis.1 += rep.nis_dof;
            },
        );
    }
    let (lo, hi) = mean_nees_interval(RUNS, 3, 0.95);
    let all: Vec<f64> = sum[1..].iter().map(|s| s / RUNS as f64).collect();
    let eps = &all[..EARLY];
    let inside = eps.iter().filter(|&&e| e >= lo && e <= hi).count();
    let mean = eps.iter().sum::<f64>() / eps.len() as f64;
    let late = all[EARLY..].iter().sum::<f64>() / (all.len() - EARLY) as f64;
    // The gates truncate the innovations' χ² tail (E[χ²₂ | χ²₂ < 9.21] = 1.907), so the NIS sum
    // is a few per cent below its dof: use a 5% allowance below, none above.
    let nis_ratio = nis.0 / nis.1 as f64;
    eprintln!(
        "NEES bounds [{lo:.3}, {hi:.3}], early mean {mean:.3}, inside {inside}/{EARLY}, later mean \
         {late:.3}: {all:.2?}; NIS/dof {nis_ratio:.3} over {} dof",
        nis.1
    );
    assert!(
        inside >= EARLY - 2,
        "only {inside}/{EARLY} early steps inside"
    );
    assert!(mean >= lo && mean <= hi, "early time-averaged NEES {mean}");
    let (nlo, nhi) = (
        chi2_quantile(0.005, nis.1 as u32),
        chi2_quantile(0.995, nis.1 as u32),
    );
    assert!(
        nis.0 > 0.95 * nlo && nis.0 < nhi,
        "NIS sum {} over {} dof",
        nis.0,
        nis.1
    );
}

#[test]
fn covariance_stays_symmetric_psd_over_a_long_run() {
    let steps = 8 * PER_LOOP;
    let mut checked = 0;
    let mut feat_nees = Vec::new();
    let walls = room();
    let x0 = true_pose(0, PER_LOOP);
    run(42, steps, EkfConfig::default(), |k, f, _truth, _| {
        if k % 40 != 39 {
            return;
        }
        let n = f.map().dim();
        let mut v = vec![0.0; n * n];
        f.map().copy_covariance_into(&mut v);
        let p = nalgebra::DMatrix::from_row_slice(n, n, &v);
        assert_eq!(p, p.transpose(), "P not exactly symmetric at step {k}");
        let eig = p.clone().symmetric_eigen().eigenvalues;
        let (min, max) = (eig.min(), eig.max());
        assert!(
            min > -1e-12 * max,
            "P not PSD at step {k}: min eigenvalue {min}, max {max}"
        );
        // Variances never grow beyond the first loop's: the loop closes, the map converges.
        assert!(p[(0, 0)] < 0.1 && p[(2, 2)] < 0.01);
        checked += 1;
        if k == steps - 1 {
            // Features against the true walls: the nearest wall of the same orientation.
            for j in 0..f.map().len() {
                let loc = f.map().feature(j).location;
                let best = walls
                    .iter()
                    .map(|w| x0.between(&w.frame()))
                    .filter(|w| fsg_core::geometry::wrap_angle(w.phi - loc.phi).abs() < 0.2)
                    .map(|w| (feature_nees(f.map(), j, &w).unwrap(), w))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .unwrap();
                feat_nees.push(best.0);
            }
        }
    });
    assert_eq!(checked, steps / 40);
    let mean = feat_nees.iter().sum::<f64>() / feat_nees.len() as f64;
    eprintln!("final feature NEES {feat_nees:.2?}, mean {mean:.2}");
    // Loose: a long EKF-SLAM run drifts towards over-confidence (Bailey et al. 2006).
    assert!(mean < chi2_quantile(0.999, 2), "mean feature NEES {mean}");
}
