//! A counting global allocator: the allocations and the peak of live
//! heap bytes made by the **calling thread** while it runs a closure (thread-local counters, so
//! the test harness's other threads do not disturb a count). One place for the tests that prove
//! the per-cycle path allocation-free and the fuzz properties' bounded memory.
//!
//! A test binary installs it once:
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: test_support::CountingAllocator = test_support::CountingAllocator;
//!
//! let ((), n) = test_support::allocations_in(|| { /* the code under test */ });
//! assert_eq!(n, 0);
//! ```
//!
//! Without it installed the counts stay zero: [`installed`] tells, and tests should assert it so
//! that a missing `#[global_allocator]` cannot make them pass.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static LIVE: Cell<isize> = const { Cell::new(0) };
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

/// Forwards every call to the system allocator and counts, per thread, allocations (alloc,
/// alloc_zeroed, realloc) and live bytes.
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAllocator;

fn note(delta: isize, counts: bool) {
    // try_with: the allocator may run during thread teardown, after the counters are gone.
    if counts {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
    }
    let _ = LIVE.try_with(|l| {
        let now = l.get() + delta;
        l.set(now);
        let _ = PEAK.try_with(|p| p.set(p.get().max(now)));
    });
}

// SAFETY: forwards every call to the system allocator unchanged; only counts in thread-locals
// with const initialisers (no allocation, no destructor).
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size() as isize, true);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size() as isize, true);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size as isize - layout.size() as isize, true);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note(-(layout.size() as isize), false);
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations (alloc, alloc_zeroed, realloc) made by this thread while running `f`.
pub fn allocations_in<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = ALLOCATIONS.with(Cell::get);
    let r = f();
    (r, ALLOCATIONS.with(Cell::get) - before)
}

/// Allocations this thread has made so far (since it started). For code that cannot be wrapped
/// in [`allocations_in`], e.g. a loop that runs until told to stop: read it from a callback the
/// loop calls on its own thread, once after warm-up and once at the end.
pub fn thread_allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// The peak of live heap bytes this thread reached while running `f`, above what was live
/// when it started.
pub fn peak_bytes_in<R>(f: impl FnOnce() -> R) -> (R, isize) {
    let start = LIVE.with(Cell::get);
    PEAK.with(|p| p.set(start));
    let r = f();
    (r, PEAK.with(Cell::get) - start)
}

/// Whether a [`CountingAllocator`] is this binary's global allocator (it counts a probe).
pub fn installed() -> bool {
    let ((), n) = allocations_in(|| {
        std::hint::black_box(Box::new(0u64));
    });
    n > 0
}
