//! `next_frame` allocates nothing after the first frame (counting global allocator).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use fsg_sim::{Frame, Scenario, Simulator};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn next_frame_does_not_allocate_after_warm_up() {
    for name in fsg_sim::SCENARIOS {
        let mut sim = Simulator::new(Scenario::preset(name).unwrap(), 9);
        let mut f = Frame::default();
        assert!(sim.next_frame(&mut f));
        ALLOCS.store(0, Ordering::Relaxed);
        let mut n = 0;
        while n < 300 && sim.next_frame(&mut f) {
            n += 1;
        }
        assert_eq!(ALLOCS.load(Ordering::Relaxed), 0, "{name}");
        assert_eq!(n, 300);
    }
}
