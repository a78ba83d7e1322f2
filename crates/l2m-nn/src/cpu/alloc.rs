//! Keeping freed tensor memory in the process instead of returning it to the
//! kernel on every free.
//!
//! A training step allocates and frees hundreds of activation and gradient
//! buffers of 0.1-30 MB. With glibc's default settings, blocks above the
//! (dynamic) mmap threshold are `mmap`ed and `munmap`ed one by one, and the
//! top of the heap is trimmed as soon as 128 KiB are free, so the next step
//! page-faults its buffers in again (every fault also zeroes a 4 KiB page).
//! `train_step -- 0.25 --reps 5` went from 216 to 165 ms per step on the
//! project's 2-core machine with the settings below (peak RSS unchanged,
//! 151 MiB): a training step's allocation pattern repeats exactly, so the
//! freed blocks are reused by the next step.
//!
//! [`retain_freed_memory`] sets glibc's `M_MMAP_THRESHOLD` to its maximum,
//! 32 MiB (buffers below it come from the heap and are reused), and
//! `M_TRIM_THRESHOLD` to about 2 GiB (the heap is not shrunk after each
//! step), and `M_ARENA_MAX` to 1: a step runs on whichever rayon worker
//! picks it up, and with one arena per thread every arena kept a whole
//! step's freed buffers (peak RSS at w = 0.25 went from 152 to 276 MiB when
//! steps moved onto the pool's workers; 151 MiB with one arena). The arena
//! limit only binds threads that have not allocated yet, so binaries call
//! [`retain_freed_memory`] first thing in `main`, before rayon's pool
//! starts (the `l2m` CLI and the benchmarks do). It is process-wide, applied once by [`super::CpuBackend::new`];
//! `L2M_KEEP_MALLOC_DEFAULTS=1` in the environment leaves glibc's defaults
//! (and its `MALLOC_*_` variables) alone. On other C libraries it does nothing.

use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};

static ONCE: Once = Once::new();
static APPLIED: AtomicBool = AtomicBool::new(false);

/// Bytes at or above which glibc `mmap`s a block instead of taking it from
/// the heap: glibc's maximum for this setting on 64-bit targets (32 MiB).
pub const MMAP_THRESHOLD: i32 = 32 << 20;
/// Free bytes at the top of the heap before glibc gives them back (about 2 GiB).
pub const TRIM_THRESHOLD: i32 = i32::MAX;
/// malloc arenas: one, shared by every thread, so freed blocks are reused
/// whichever thread frees and allocates them.
pub const ARENA_MAX: i32 = 1;

/// Applies the settings once per process. Returns whether they are in
/// effect (false on non-glibc targets, when disabled through
/// `L2M_KEEP_MALLOC_DEFAULTS=1`, or when glibc refused them).
pub fn retain_freed_memory() -> bool {
    ONCE.call_once(|| {
        let disabled = std::env::var_os("L2M_KEEP_MALLOC_DEFAULTS").is_some_and(|v| v != "0");
        APPLIED.store(!disabled && apply(), Ordering::SeqCst);
    });
    APPLIED.load(Ordering::SeqCst)
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn apply() -> bool {
    #[allow(unsafe_code)]
    // SAFETY: `mallopt` only changes allocator tunables under glibc's own
    // lock and takes plain integers; it returns 1 on success, 0 on error.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
            && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
            && libc::mallopt(libc::M_ARENA_MAX, ARENA_MAX) == 1
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn apply() -> bool {
    false
}

#[cfg(test)]
mod tests {
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_accepts_the_settings() {
        if std::env::var_os("L2M_KEEP_MALLOC_DEFAULTS").is_none() {
            assert!(super::retain_freed_memory());
        }
    }
}
