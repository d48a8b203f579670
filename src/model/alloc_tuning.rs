//! glibc malloc hands every allocation above 128 KiB to mmap and gives it
//! back on free, so candle's per-op temporaries (im2col matrices of a few
//! MiB) cost fresh page faults on every forward pass (about 3,500 per
//! window; see ../shared/PERFORMANCE-NOTES.md). Raising the thresholds keeps
//! them in the heap for reuse. glibc caps the mmap threshold at 32 MiB on
//! 64-bit (a larger value is refused and nothing changes), so training
//! batches' larger temporaries still go to mmap.

/// Call once, early, before the heavy work starts.
pub fn keep_large_allocations() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; it is called before
    // other threads allocate.
    unsafe {
        // glibc's HEAP_MAX_SIZE / 2 on 64-bit: the largest value it accepts.
        const MMAP_MAX: i32 = 32 << 20;
        const TRIM: i32 = 256 << 20;
        let ok_mmap = libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_MAX);
        let ok_trim = libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM);
        debug_assert!(ok_mmap == 1 && ok_trim == 1, "mallopt refused");
    }
}
