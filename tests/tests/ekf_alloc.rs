//! Zero allocation per predict + update of the EKF after construction (counting allocator).

mod ekf_world;

use ekf_world::*;
use fsg_core::ekf::{EkfConfig, EkfSlam, FeatureValidation};
use fsg_core::Segment;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[global_allocator]
static GLOBAL: fsg_tests::CountingAllocator = fsg_tests::CountingAllocator;

#[test]
fn predict_and_update_allocate_nothing_after_construction() {
    const PER_LOOP: usize = 60;
    let walls = room();
    // The last configuration prunes sooner than the default (map hygiene at 2 misses).
    for (validation, extras) in [
        (FeatureValidation::Off, false),
        (
            FeatureValidation::Tentative {
                confirm_after: 2,
                max_age: 3,
            },
            false,
        ),
        (FeatureValidation::Off, true),
    ] {
        let mut config = EkfConfig {
            capacity: 64,
            validation,
            ..EkfConfig::default()
        };
        if extras {
            config.prune_missed_after = 2;
        }
        let mut f = EkfSlam::new(config).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut obs: Vec<Segment> = Vec::with_capacity(64);
        let (mut matched, mut added) = (0, 0);
        // Counted from the very first step: augmentation, JCBB, update, pruning included.
        let before = fsg_tests::allocations();
        for k in 0..2 * PER_LOOP {
            let x = true_pose(k, PER_LOOP);
            if k > 0 {
                let u = true_pose(k - 1, PER_LOOP).between(&x);
                let q = odometry_covariance(&u);
                f.predict(&noisy_odometry(&u, &q, &mut rng), &q).unwrap();
            }
            observe(&walls, &x, &mut rng, &mut obs);
            let r = f.update(&obs).unwrap();
            matched += r.matched;
            added += r.added;
        }
        let n = fsg_tests::allocations() - before;
        assert_eq!(n, 0, "{n} allocations in 120 EKF steps ({validation:?})");
        assert!(matched > 400 && added >= 9, "{matched} {added}");
    }
}
