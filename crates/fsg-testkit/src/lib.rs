//! Test support shared by the crates of the workspace (a dev-dependency only): the global
//! allocator that counts allocations for the zero-allocation tests, and the lookup of the
//! reference data in `../shared/data` that tests on real logs skip without.

#![deny(missing_docs)]

use std::path::PathBuf;

/// `../shared/data/<rel>` beside the repository (or under `$FSG_SHARED/data`), when it exists.
/// Tests that need real data call this and skip, with a message saying so, on `None`.
pub fn shared_data(rel: &str) -> Option<PathBuf> {
    let base = std::env::var_os("FSG_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared"));
    let p = base.join("data").join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!(
            "SKIPPED: {} not found (the shared reference data is absent)",
            p.display()
        );
        None
    }
}

/// A global allocator that counts the allocations (and reallocations) of each thread, for the
/// zero-allocation tests. Counting per thread matters: the test harness allocates in its own
/// threads while a test runs.
///
/// ```ignore
/// #[global_allocator]
/// static GLOBAL: fsg_testkit::CountingAllocator = fsg_testkit::CountingAllocator;
/// let n = fsg_testkit::allocations();
/// ```
pub struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Allocations made so far by the calling thread (when [`CountingAllocator`] is the global one).
pub fn allocations() -> usize {
    ALLOCATIONS.with(std::cell::Cell::get)
}

fn count() {
    ALLOCATIONS.with(|n| n.set(n.get() + 1));
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        count();
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: std::alloc::Layout) -> *mut u8 {
        count();
        unsafe { std::alloc::System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}
