//! Wake-up policies: how a consumer waits for its next sample.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use iceoryx2::port::listener::Listener;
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
        listener
            .timed_wait(|_| {}, left)
            .context("waiting for a wake-up notification failed")?;
        if let Some(x) = poll()? {
            return Ok(Some(x));
        }
    }
}
