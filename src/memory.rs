//! Peak heap memory of a job: an allocator wrapper that counts the bytes each thread holds.
//!
//! A job runs on one thread (the executors run jobs side by side on threads of one
//! process), so the bytes its thread allocated and has not freed are the job's, and
//! their peak over the job is its working memory, whatever else the process runs.

use std::alloc::{GlobalAlloc, Layout};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};

/// Wraps the global allocator `A` and counts every thread's live bytes (install it with
/// `#[global_allocator]`; the `dqaas` binary does).
pub struct Counting<A>(pub A);

thread_local! {
    static LIVE: Cell<i64> = const { Cell::new(0) };
    static PEAK: Cell<i64> = const { Cell::new(0) };
}

/// Set once the counting allocator has served an allocation.
static INSTALLED: AtomicBool = AtomicBool::new(false);

/// Sets `INSTALLED` once: a store on every allocation would bounce its cache line
/// between the cores of jobs running side by side.
fn mark_installed() {
    if !INSTALLED.load(Ordering::Relaxed) {
        INSTALLED.store(true, Ordering::Relaxed);
    }
}

fn add(bytes: i64) {
    // `try_with`: during thread teardown the counters may be gone; those bytes are lost
    // to the count, not to the program.
    let _ = LIVE.try_with(|live| {
        let now = live.get() + bytes;
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

// SAFETY: every call is forwarded to `A` unchanged; the counters only observe sizes.
unsafe impl<A: GlobalAlloc> GlobalAlloc for Counting<A> {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { self.0.alloc(layout) };
        if !p.is_null() {
            mark_installed();
            add(layout.size() as i64);
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { self.0.alloc_zeroed(layout) };
        if !p.is_null() {
            mark_installed();
            add(layout.size() as i64);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { self.0.dealloc(ptr, layout) };
        add(-(layout.size() as i64));
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { self.0.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            add(new_size as i64 - layout.size() as i64);
        }
        p
    }
}

/// Runs `f` and returns its result with the peak of the bytes this thread held above
/// what it held when `f` started (`None` without the counting allocator).
pub fn peak_of<T>(f: impl FnOnce() -> T) -> (T, Option<u64>) {
    let base = LIVE.with(|l| l.get());
    PEAK.with(|p| p.set(base));
    let out = f();
    let peak = PEAK.with(|p| p.get()) - base;
    let installed = INSTALLED.load(Ordering::Relaxed);
    (out, installed.then_some(peak.max(0) as u64))
}
