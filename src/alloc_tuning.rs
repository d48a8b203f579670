//! glibc malloc hands every allocation above 128 KiB to mmap and gives it
//! back on free, so candle's per-op temporaries (im2col matrices of several
//! MiB) cost fresh page faults on every forward and backward pass. Raising
//! the thresholds keeps them in the heap for reuse. Measured on training:
//! see the README's training section.

/// Call once, early, before the heavy work starts.
pub fn keep_large_allocations() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; it is called before
    // other threads allocate.
    unsafe {
        const BYTES: i32 = 256 << 20;
        libc::mallopt(libc::M_MMAP_THRESHOLD, BYTES);
        libc::mallopt(libc::M_TRIM_THRESHOLD, BYTES);
    }
}
