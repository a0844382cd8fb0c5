//! A counting global allocator for the allocation tests. Not part of `support` (which every test
//! crate takes): a crate that wants it declares `#[path = "support/counting.rs"] mod counting;`,
//! which makes it that crate's `#[global_allocator]`.
//!
//! Every allocation, zeroed allocation and reallocation is counted twice: for the whole process
//! ([`in_process`], for a crate holding one test whose work is spread over a pool) and for the
//! calling thread ([`on_this_thread`], for a crate whose tests run on several threads at once).
//! Deallocations are not counted.

// A crate counts one way or the other; the other function is dead there.
#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static IN_PROCESS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static ON_THIS_THREAD: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    IN_PROCESS.fetch_add(1, Ordering::Relaxed);
    // `try_with`: a thread being torn down has no counter left, and may still allocate.
    let _ = ON_THIS_THREAD.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every call is forwarded unchanged to the system allocator; the counters are an atomic
// and a thread-local cell that do not allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded unchanged; `ptr` came from this allocator, i.e. from System.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged; `ptr` came from this allocator, i.e. from System.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// What `f` returns, and how many allocations the whole process made while it ran.
pub fn in_process<R>(f: impl FnOnce() -> R) -> (usize, R) {
    let before = IN_PROCESS.load(Ordering::SeqCst);
    let out = f();
    (IN_PROCESS.load(Ordering::SeqCst) - before, out)
}

/// What `f` returns, and how many allocations the calling thread made while it ran.
pub fn on_this_thread<R>(f: impl FnOnce() -> R) -> (usize, R) {
    let before = ON_THIS_THREAD.with(|c| c.get());
    let out = f();
    (ON_THIS_THREAD.with(|c| c.get()) - before, out)
}
