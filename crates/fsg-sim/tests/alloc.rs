//! `next_frame` allocates nothing after the first frame (counting global allocator).

use fsg_sim::{Frame, Scenario, Simulator};

#[global_allocator]
static GLOBAL: fsg_testkit::CountingAllocator = fsg_testkit::CountingAllocator;

#[test]
fn next_frame_does_not_allocate_after_warm_up() {
    for name in fsg_sim::SCENARIOS {
        let mut sim = Simulator::new(Scenario::preset(name).unwrap(), 9);
        let mut f = Frame::default();
        assert!(sim.next_frame(&mut f));
        let before = fsg_testkit::allocations();
        let mut n = 0;
        while n < 300 && sim.next_frame(&mut f) {
            n += 1;
        }
        assert_eq!(fsg_testkit::allocations() - before, 0, "{name}");
        assert_eq!(n, 300);
    }
}
