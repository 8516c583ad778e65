//! glibc's allocator, tuned for the run's allocation pattern (docs/benchmarks.md, thirtieth
//! session).
//!
//! Every sweep allocates and frees buffers of one to a few megabytes (points, voxel keys, sort
//! buffers, feature lists) on several threads. glibc's defaults serve such a buffer from a fresh
//! `mmap` until a free raises the (dynamic) threshold, and hand freed memory at the top of a
//! thread's heap back to the kernel soon after: the next sweep touches the same amount of
//! memory again as new pages, each one a page fault, and on a virtual machine a dear one. Fixing
//! the mmap threshold at 32 MiB (the dynamic threshold's own ceiling) and trimming only above
//! 256 MiB of free heap keeps those buffers' pages mapped from sweep to sweep: on the simulator's
//! office and hall bags the minor page faults fall by four fifths and by half, the system time
//! by a third and a fifth, the wall time by 6 % and 2 %, for 30-70 MB more peak RSS (alternating
//! pairs; the 2.24 GB bag peaks at 567 MB). Allocations above 32 MiB (the rendered map, its
//! writers) still get their own mappings and go back to the kernel when freed, and what a heap
//! keeps is bounded by the sweep's own buffers: the peak still follows the map, not the length
//! of the recording.
//!
//! A `GLIBC_TUNABLES` that sets any `glibc.malloc.` tunable wins: then nothing is changed.

/// The threshold above which an allocation gets its own mapping (bytes).
const MMAP_THRESHOLD_BYTES: i32 = 32 << 20;
/// Free memory at the top of a heap beyond which it is returned to the kernel (bytes).
const TRIM_THRESHOLD_BYTES: i32 = 256 << 20;

/// Applies the tuning, unless the environment tunes malloc itself; says at debug level what it
/// did. Call first thing in `main`, before any thread is started.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
pub fn tune() {
    let user_tuned = std::env::var("GLIBC_TUNABLES").is_ok_and(|t| t.contains("glibc.malloc."));
    if user_tuned {
        tracing::debug!("malloc: GLIBC_TUNABLES sets malloc tunables; glibc's settings kept");
        return;
    }
    let ok = set(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
        && set(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES);
    tracing::debug!(
        "malloc: mmap threshold {MMAP_THRESHOLD_BYTES} B, trim threshold \
         {TRIM_THRESHOLD_BYTES} B ({})",
        if ok { "set" } else { "refused by glibc" }
    );
}

/// On other platforms (musl, macOS, Windows) the system allocator is left as it is.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn tune() {}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn set(param: libc::c_int, value: libc::c_int) -> bool {
    // SAFETY: `mallopt` takes two integers and only changes the allocator's parameters (it
    // returns 0 for a parameter or value it refuses); it is called from `main` before any other
    // thread exists, as glibc advises.
    unsafe { libc::mallopt(param, value) == 1 }
}
