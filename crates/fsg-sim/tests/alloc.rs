//! `next_frame` allocates nothing after the first frame (counting global allocator).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::Ordering;

use fsg_sim::{Frame, Scenario, Simulator};

struct Counting;
/// Allocations of this thread only: the test harness allocates in its own threads meanwhile.
struct ThreadCount;

thread_local! {
    static THREAD_ALLOCS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

impl ThreadCount {
    fn fetch_add(&self, n: usize, _: Ordering) {
        THREAD_ALLOCS.with(|c| c.set(c.get() + n));
    }
    fn load(&self, _: Ordering) -> usize {
        THREAD_ALLOCS.with(std::cell::Cell::get)
    }
    fn store(&self, v: usize, _: Ordering) {
        THREAD_ALLOCS.with(|c| c.set(v));
    }
}

static ALLOCS: ThreadCount = ThreadCount;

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
