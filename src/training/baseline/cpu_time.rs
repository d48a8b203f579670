//! Process CPU time (user + system, all threads), to charge each scorer for
//! the CPU it burns rather than the wall time a shared machine gives it.

use anyhow::{bail, Result};

/// CPU seconds this process has used so far.
pub fn process_cpu_seconds() -> Result<f64> {
    // SAFETY: getrusage only writes the struct we hand it.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        bail!(
            "getrusage(RUSAGE_SELF) failed: {}",
            std::io::Error::last_os_error()
        );
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    Ok(secs(u.ru_utime) + secs(u.ru_stime))
}

/// Run `f` and return its result with the process CPU seconds it took.
pub fn measure<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let before = process_cpu_seconds()?;
    let out = f()?;
    Ok((out, process_cpu_seconds()? - before))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn busy_work_costs_cpu_time() {
        let (sum, cpu) = measure(|| {
            let mut s = 0u64;
            let t = std::time::Instant::now();
            while t.elapsed().as_millis() < 50 {
                s = s.wrapping_add(std::hint::black_box(s) ^ 7);
            }
            Ok(s)
        })
        .unwrap();
        std::hint::black_box(sum);
        assert!(cpu > 0.02, "{cpu} s");
    }
}
