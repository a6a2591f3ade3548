//! CLOCK_MONOTONIC in nanoseconds: the clock every gazecal process stamps
//! samples with, shared across processes on Linux, so that latency can be
//! measured from the estimator's publish to the consumer's receipt.

/// Nanoseconds on CLOCK_MONOTONIC (0 if the clock cannot be read, which
/// Linux never does for this clock).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the valid pointer given.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}
