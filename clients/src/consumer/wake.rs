//! Wake-up policies: how a consumer waits for its next sample.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::prelude::ipc;

/// How a consumer waits for the next sample (see the [module doc](super) for the trade-offs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Block on the stream's event service (listener with timeout).
    Blocking,
    /// Busy-poll `receive()` with `spin_loop` + `yield_now` until a sample or the timeout.
    Spinning,
    /// Busy-poll for at most `spin`, then block for the rest of the timeout.
    Hybrid {
        /// The spin bound.
        spin: Duration,
    },
}

/// Waits for `poll` to yield a sample under `wake`, for at most `timeout`: the one wake-up
/// loop of every consumer (and of the latency bench's raw relays, so that floor and paths wait
/// alike).
pub fn wait_for<X>(
    wake: Wake,
    listener: &Listener<ipc::Service>,
    timeout: Duration,
    mut poll: impl FnMut() -> Result<Option<X>>,
) -> Result<Option<X>> {
    let start = Instant::now();
    if let Some(x) = poll()? {
        return Ok(Some(x));
    }
    let spin = match wake {
        Wake::Blocking => Duration::ZERO,
        Wake::Spinning => timeout,
        Wake::Hybrid { spin } => spin.min(timeout),
    };
    while start.elapsed() < spin {
        std::hint::spin_loop();
        std::thread::yield_now();
        if let Some(x) = poll()? {
            return Ok(Some(x));
        }
    }
    loop {
        let Some(left) = timeout.checked_sub(start.elapsed()).filter(|d| !d.is_zero()) else {
            return poll();
        };
        // Wake-ups are level-triggered per listener: a notification sent after the poll above
        // is pending here, so none is lost; a stale one only costs one more poll.
        timed_wait(listener, left).context("waiting for a wake-up notification failed")?;
        if let Some(x) = poll()? {
            return Ok(Some(x));
        }
    }
}

/// [`Listener::timed_wait`] for at least one microsecond: iceoryx2 0.10 turns
/// the timeout into a socket `timeval` truncated to whole microseconds, and a
/// zero `timeval` means *no* timeout — a wait of less than 1 µs would block
/// until the next notification, forever once the publisher is gone (seen: a
/// test hung 14 minutes on a 20 ms wait that had under 1 µs left).
pub fn timed_wait(listener: &Listener<ipc::Service>, timeout: Duration) -> Result<u64, ListenerWaitError> {
    listener.timed_wait(|_| {}, timeout.max(Duration::from_micros(1)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport;
    use std::sync::mpsc;

    /// Waits of 0.5 µs, 1 µs and 20 ms on a listener nobody notifies return
    /// after their timeout (a raw iceoryx2 wait of 0.5 µs never returns).
    #[test]
    fn a_sub_microsecond_wait_times_out_instead_of_blocking_forever() {
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let name = format!("gazecal-test/wake-{}", std::process::id());
            let outcome = (|| -> Result<Vec<Duration>> {
                let node = transport::node(&format!("wake-test-{}", std::process::id()))?;
                let listener = transport::event(&node, &name)?.listener_builder().create()?;
                let mut took = Vec::new();
                for timeout in [
                    Duration::from_nanos(500),
                    Duration::from_micros(1),
                    Duration::from_millis(20),
                ] {
                    let start = Instant::now();
                    timed_wait(&listener, timeout)?;
                    took.push(start.elapsed());
                }
                Ok(took)
            })();
            let _ = tx.send(outcome.map_err(|e| e.to_string()));
        });
        let took = rx
            .recv_timeout(Duration::from_secs(10))
            .expect("a short wait blocked: the timeout was lost")
            .unwrap();
        assert!(took[2] >= Duration::from_millis(19), "{took:?}");
        assert!(took.iter().all(|t| *t < Duration::from_secs(2)), "{took:?}");
    }
}
