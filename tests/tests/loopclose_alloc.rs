//! Zero allocation in `set_reference` and `match_points` after `LoopMatcher::new`
//! (counting allocator).

mod loopclose_common;

use fsg_core::matching::correlative::{LoopMatcher, LoopMatcherConfig};
use fsg_sim::Scenario;
use loopclose_common::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::FRAC_PI_2;

#[global_allocator]
static GLOBAL: fsg_tests::CountingAllocator = fsg_tests::CountingAllocator;

#[test]
fn set_reference_and_match_allocate_nothing_after_construction() {
    let world = Scenario::preset("office-loops").unwrap().world;
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let (b_ref, r) = local_map(
        &world,
        &run(9.6, 2.0, 9.6, 6.0, FRAC_PI_2, 8, 0.04),
        0.01,
        0.003,
        &mut rng,
    );
    let (b_q, q) = local_map(
        &world,
        &run(9.9, 3.0, 9.9, 5.5, FRAC_PI_2, 4, 0.04),
        0.01,
        0.003,
        &mut rng,
    );
    let (b_w, w) = local_map(
        &world,
        &run(1.25, 3.0, 1.25, 7.0, FRAC_PI_2, 8, 0.04),
        0.0,
        0.0,
        &mut rng,
    );
    let truth = b_ref.between(&b_q);
    let (b_wq, wq) = local_map(
        &world,
        &run(1.1, 3.5, 1.1, 6.0, FRAC_PI_2, 4, 0.04),
        0.0,
        0.0,
        &mut rng,
    );
    let guesses: Vec<_> = (0..3)
        .map(|_| perturb(&truth, 1.2, 0.25, &mut rng))
        .collect();
    let mut m = LoopMatcher::new(LoopMatcherConfig::default()).unwrap();
    // Counted from the very first call: rasterisation, models, search, refinement, errors.
    let before = fsg_tests::allocations();
    let mut scores = 0.0;
    for g in &guesses {
        m.set_reference(&r).unwrap();
        scores += m.match_points(&q, g).unwrap().score;
        m.set_reference(&w).unwrap();
        scores += m.match_points(&wq, &b_w.between(&b_wq)).unwrap().score;
        assert!(m.match_points(&q[..5], g).is_err());
    }
    let n = fsg_tests::allocations() - before;
    assert_eq!(n, 0, "{n} allocations in 6 set_reference + 9 match_points");
    assert!(scores > 3.0, "{scores}");
}
