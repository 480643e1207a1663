//! Keeping freed tensor buffers in the process instead of handing them back to the kernel.
//!
//! Every operation of a forward pass on burn-flex allocates its output afresh, up to 75 MB at
//! 512×512. glibc serves blocks above 32 MiB (and, after a free, trims its heap) with pages
//! the kernel maps and zeroes again on first touch: measured on Θ and Φ at 512², 700 000 page
//! faults and 15–20 % of a pass. With `mmap` off and trimming at 2 GiB, freed buffers are
//! reused by the next pass: the faults drop to a few per pass and the peak resident size stays
//! the same (it was lower in the measurement). Elsewhere than glibc this does nothing.

use std::sync::Once;

static TUNED: Once = Once::new();

/// Sets glibc's `M_MMAP_MAX` to 0 and `M_TRIM_THRESHOLD` to 2 GiB, once per process.
/// Called by the CPU kernels on their first use; callers may run it earlier.
pub fn retain_freed_memory() {
    TUNED.call_once(|| {
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: `mallopt` only changes allocator parameters; it is thread-safe and valid at
        // any time (blocks already allocated keep working as before).
        unsafe {
            libc::mallopt(libc::M_MMAP_MAX, 0);
            libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        }
    });
}
