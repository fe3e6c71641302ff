//! Heap allocation accounting: every process linking the stage runtime allocates through
//! [`CountingAllocator`], which counts allocations (and reallocations) and hands the work to
//! the system allocator. Stages report the count in every heartbeat; the goal is that it stops
//! growing once a stage is warmed up (no allocation in a hot loop).
//!
//! Only Rust's allocations are counted: OpenCV's C++ side allocates through its own `malloc`.
//!
//! To find what allocates, `GLIDE_ALLOC_TRACE=<n>[@<beats>]` makes a stage print the
//! backtraces of its next `n` allocations to stderr after its `beats`-th heartbeat (default
//! 50), i.e. once warmed up (see [`crate::Stage::beat`]).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static LOANS: AtomicU64 = AtomicU64::new(0);
/// Allocations whose backtrace is still to be printed.
static TRACE_LEFT: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// Set while a backtrace is taken, so its own allocations are not traced.
    static TRACING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    if TRACE_LEFT.load(Ordering::Relaxed) == 0 {
        return;
    }
    let _ = TRACING.try_with(|tracing| {
        if tracing.replace(true) {
            return;
        }
        if TRACE_LEFT
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1))
            .is_ok()
        {
            crate::say_err!(
                "allocation traced:\n{}",
                std::backtrace::Backtrace::force_capture()
            );
        }
        tracing.set(false);
    });
}

/// `GLIDE_ALLOC_TRACE` as (allocations to trace, after this many heartbeats); None when unset.
pub fn trace_request_from_env() -> Result<Option<(u64, u64)>, String> {
    let Ok(value) = std::env::var("GLIDE_ALLOC_TRACE") else {
        return Ok(None);
    };
    let (n, beats) = value.split_once('@').unwrap_or((&value, "50"));
    match (n.trim().parse(), beats.trim().parse()) {
        (Ok(n), Ok(beats)) => Ok(Some((n, beats))),
        _ => Err(format!(
            "'{value}': expected <allocations>[@<heartbeats>], e.g. 20@500"
        )),
    }
}

/// Prints the backtraces of the next `n` allocations to stderr (a developer's tool).
pub fn trace_next(n: u64) {
    TRACE_LEFT.store(n, Ordering::Relaxed);
}

/// The system allocator, counting.
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to `System`, which upholds `GlobalAlloc`'s
// contract; the counter has no effect on the memory handed out.
unsafe impl GlobalAlloc for CountingAllocator {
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

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: `ptr` came from `System` with this layout.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Samples loaned from iceoryx2 so far ([`crate::stage::publish`] and the frame loans count
/// them). iceoryx2 0.10 allocates once per loan (`ChunkMutSharedState::new`,
/// eclipse-iceoryx/iceoryx2#101; `tests/iceoryx2_allocations.rs` checks it), so
/// `allocations() - loans()` is what the process's own code allocated.
pub fn loans() -> u64 {
    LOANS.load(Ordering::Relaxed)
}

/// Counts one iceoryx2 loan.
pub fn note_loan() {
    LOANS.fetch_add(1, Ordering::Relaxed);
}

/// Heap allocations (and reallocations) by this process so far.
pub fn allocations() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allocations_are_counted() {
        let before = allocations();
        let v: Vec<u64> = Vec::with_capacity(100);
        std::hint::black_box(&v);
        assert!(allocations() > before);
    }
}
