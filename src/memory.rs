//! Giving freed heap memory back to the system. A report or a figure of a long run reads
//! its whole result (≈ 0.5 GB for the largest run allowed) and frees it at the end, but
//! glibc keeps freed memory in its arenas: measured at `91c5203`, the service stayed at
//! 426–475 MiB resident after a report of a 10⁶-row run, against 58 MiB before. So when
//! the last render slot is given back, the freed memory is returned
//! ([`crate::api::RenderSlot`]).

/// Returns the heap's free memory to the system (glibc's `malloc_trim(0)`: every arena's
/// free pages, not only the top of the main heap). A no-op elsewhere (musl, other
/// systems), whose allocators return large blocks on their own.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(
    unsafe_code,
    reason = "a C call; malloc_trim takes no pointer and locks each arena itself"
)]
pub fn return_freed() {
    // SAFETY: malloc_trim(3) only walks glibc's own arenas, each under its own lock, so it
    // is safe from any thread at any time; it reads no memory of ours.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// Returns the heap's free memory to the system: nothing to do on this target.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
pub fn return_freed() {}
