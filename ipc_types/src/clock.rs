//! The clock of the wire: every timestamp in a payload (`source_timestamp_ns`,
//! `receive_ns`, `publish_ns`) is CLOCK_MONOTONIC in nanoseconds, shared by
//! all processes of one Linux machine (it does not count suspend time), so
//! that latency can be measured across processes.

/// Nanoseconds of CLOCK_MONOTONIC (0, meaning "unknown", if the clock
/// cannot be read, which Linux never does for this clock).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; clock_gettime writes one.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}
