//! A counting global allocator (STYLE "Fixed sizes, no allocation"): every allocation and
//! reallocation is counted twice, on the thread that makes it and for the whole process.
//!
//! A test binary installs it with
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: visforce_test_support::alloc::Counting = visforce_test_support::alloc::Counting;
//! ```
//!
//! and reads [`on_this_thread`] where the harness and the binary's other tests, on their own
//! threads, must not disturb the count, or [`in_process`] where the code under test allocates
//! on threads of its own (a binary with one test, so that nothing else allocates meanwhile).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator, counting.
pub struct Counting;

static IN_PROCESS: AtomicUsize = AtomicUsize::new(0);

// A `const`-initialised `Cell<usize>` has no destructor: its thread-local slot is never lazily
// registered and touching it never allocates.
thread_local! {
    static ON_THIS_THREAD: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    IN_PROCESS.fetch_add(1, Ordering::Relaxed);
    // `try_with`: during thread teardown the slot may be gone; the count then does not matter.
    let _ = ON_THIS_THREAD.try_with(|c| c.set(c.get() + 1));
}

/// The allocations and reallocations made so far on the calling thread.
pub fn on_this_thread() -> usize {
    ON_THIS_THREAD.with(Cell::get)
}

/// The allocations and reallocations made so far on every thread of the process.
pub fn in_process() -> usize {
    IN_PROCESS.load(Ordering::SeqCst)
}

// SAFETY: forwards every call unchanged to the system allocator, which upholds the
// `GlobalAlloc` contract; the counters (a relaxed atomic and a thread-local `Cell`) have no
// effect on the memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same layout, the caller's obligations passed through.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: as for `alloc`; `ptr` and `layout` are the caller's, passed through.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}
