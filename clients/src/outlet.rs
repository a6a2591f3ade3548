//! One outbound stream: an iceoryx2 publisher plus the notifier of the same-named event
//! service, with the flow control of the chosen [`Flow`].
//!
//! # Flow control (iceoryx2 0.10.0 facts relied on)
//!
//! Every gazecal stream is created with `enable_safe_overflow = true` ([`gazecal_ipc_types::qos`]):
//! a full subscriber buffer drops its oldest sample, and iceoryx2 then ignores the publisher's
//! `BackpressureStrategy` (`RetryUntilDelivered` only applies to non-overflowing services), so
//! blocking backpressure is not available with the shared QoS. Instead, [`Flow::Window`] limits
//! the publisher's *data segment* to `n` samples (`override_sample_preallocation`): a sample's
//! chunk stays in use until every subscriber has received and released it, so at most `n`
//! samples are ever queued, a subscriber whose buffer holds ≥ `n` never overflows, and
//! `loan_uninit` fails with `OutOfMemory` while all `n` are unread — the outlet then waits
//! (yield, then short sleeps) until a chunk comes back. The pace is that of the slowest
//! subscriber with a buffer ≥ `n`; a subscriber with a smaller buffer still overflows (and so
//! never holds the publisher up). A subscriber that stops reading without exiting stalls the
//! publisher; after `stall_timeout` the send fails.
//!
//! [`Flow::Lossy`] keeps iceoryx2's full preallocation: `send` never waits, as a live sensor
//! must not, and a subscriber that falls more than its buffer behind loses the oldest samples.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use core::fmt::Debug;
use gazecal_ipc_types::qos;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::LoanError;
use iceoryx2::prelude::*;
use tracing::{debug, info, warn};

use crate::transport::{self, IpcNode, PubSubService};

/// How an [`Outlet`] behaves when subscribers fall behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Never wait; a subscriber more than its buffer behind loses its oldest samples.
    Lossy,
    /// At most this many samples in flight (unread by some subscriber); `send` waits for room.
    Window(usize),
}

/// A publisher of `T` on one gazecal stream and the notifier that wakes blocking subscribers.
pub struct Outlet<T: Debug + ZeroCopySend + 'static> {
    name: String,
    service: PubSubService<T>,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    flow: Flow,
    stall_timeout: Duration,
    sent: u64,
    waits: u64,
    notify_failures: u64,
}

impl<T: Debug + Copy + ZeroCopySend + 'static> Outlet<T> {
    /// Opens (or creates) the pub/sub service `name` with `qos` and the event service of the same
    /// name, and creates a publisher with `flow` (a window is clamped to `1..=qos.subscriber_buffer`).
    pub fn open(node: &IpcNode, name: &str, qos: &qos::PubSub, flow: Flow) -> Result<Outlet<T>> {
        let service = transport::pub_sub::<T>(node, name, qos)?;
        let flow = match flow {
            Flow::Window(n) => Flow::Window(n.clamp(1, qos.subscriber_buffer.max(1))),
            Flow::Lossy => Flow::Lossy,
        };
        let builder = service.publisher_builder();
        let builder = match flow {
            // n chunks in all, and n loans allowed so that `wait_until_read` can hold them all
            Flow::Window(n) => builder
                .max_loaned_samples(n)
                .override_sample_preallocation(move |_| n),
            Flow::Lossy => builder,
        };
        let publisher = builder
            .create()
            .with_context(|| format!("cannot create a publisher on {name:?}"))?;
        let notifier = transport::event(node, name)?
            .notifier_builder()
            .create()
            .with_context(|| format!("cannot create a notifier on event service {name:?}"))?;
        Ok(Outlet {
            name: name.to_owned(),
            service,
            publisher,
            notifier,
            flow,
            stall_timeout: Duration::from_secs(10),
            sent: 0,
            waits: 0,
            notify_failures: 0,
        })
    }

    /// Sets how long a [`Flow::Window`] send may wait for a subscriber to release a sample
    /// before failing (default 10 s).
    pub fn set_stall_timeout(&mut self, timeout: Duration) {
        self.stall_timeout = timeout;
    }

    /// The service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The flow control in effect.
    pub fn flow(&self) -> Flow {
        self.flow
    }

    /// Samples sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Subscriber ports currently registered with the service (any process).
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Waits (polling every millisecond, up to `timeout`) until at least `n` subscribers are
    /// registered, then connects to them so that the next `send` reaches them. Returns false
    /// (after a warning) on timeout; fails on a termination signal.
    pub fn wait_for_subscribers(&self, node: &IpcNode, n: usize, timeout: Duration) -> Result<bool> {
        let start = Instant::now();
        while self.subscribers() < n {
            if start.elapsed() >= timeout {
                warn!(
                    service = %self.name,
                    wanted = n,
                    found = self.subscribers(),
                    "subscribers not connected after {timeout:?}; sending anyway"
                );
                return Ok(false);
            }
            node.wait(Duration::from_millis(1))
                .context("interrupted while waiting for subscribers")?;
        }
        self.publisher
            .update_connections()
            .with_context(|| format!("cannot connect to the subscribers of {:?}", self.name))?;
        debug!(service = %self.name, subscribers = self.subscribers(), "subscribers connected");
        Ok(true)
    }

    /// Sends the payload `make()` builds (called once a sample is loaned, so a timestamp taken
    /// inside is the publish time), then notifies the event service. Returns the number of
    /// subscribers reached. With [`Flow::Window`] it first waits for room (see the module doc).
    pub fn send(&mut self, node: &IpcNode, make: impl FnOnce() -> T) -> Result<usize> {
        let sample = self.loan(node)?;
        let reached = sample
            .write_payload(make())
            .send()
            .with_context(|| format!("cannot send on {:?}", self.name))?;
        self.sent += 1;
        if let Err(e) = self.notifier.notify() {
            self.notify_failures += 1;
            if self.notify_failures == 1 {
                warn!(service = %self.name, "wake-up notification failed: {e:?} (further failures counted)");
            }
        }
        Ok(reached)
    }

    fn loan(
        &mut self,
        node: &IpcNode,
    ) -> Result<iceoryx2::sample_mut_uninit::SampleMutUninit<ipc::Service, core::mem::MaybeUninit<T>, ()>>
    {
        let mut started: Option<Instant> = None;
        let mut tries = 0u32;
        loop {
            match self.publisher.loan_uninit() {
                Ok(sample) => return Ok(sample),
                Err(LoanError::OutOfMemory) if matches!(self.flow, Flow::Window(_)) => {
                    let since = *started.get_or_insert_with(|| {
                        self.waits += 1;
                        Instant::now()
                    });
                    tries += 1;
                    if tries < 64 {
                        std::thread::yield_now();
                        continue;
                    }
                    if since.elapsed() >= self.stall_timeout {
                        bail!(
                            "{:?}: no subscriber released a sample for {:?} (a subscriber stopped reading)",
                            self.name,
                            self.stall_timeout
                        );
                    }
                    if tries.is_multiple_of(10_000) {
                        // a dead subscriber holds its samples until its node is cleaned up
                        node.try_cleanup_dead_nodes();
                        self.publisher.update_connections().ok();
                    }
                    node.wait(Duration::from_micros(50))
                        .context("interrupted while waiting for subscribers to read")?;
                }
                Err(e) => return Err(e).with_context(|| format!("cannot loan a sample on {:?}", self.name)),
            }
        }
    }

    /// With [`Flow::Window`]: waits (up to `timeout`) until every subscriber has read and
    /// released every sample sent — all `n` chunks of the data segment can be loaned again —
    /// so that the process may exit without its unread samples vanishing with it (iceoryx2
    /// unmaps a publisher's data segment when it goes). Returns false on timeout. With
    /// [`Flow::Lossy`] there is nothing to check and it returns true at once.
    pub fn wait_until_read(&self, node: &IpcNode, timeout: Duration) -> Result<bool> {
        let Flow::Window(n) = self.flow else {
            return Ok(true);
        };
        let start = Instant::now();
        loop {
            let mut held = Vec::with_capacity(n);
            while held.len() < n {
                match self.publisher.loan_uninit() {
                    Ok(sample) => held.push(sample),
                    Err(LoanError::OutOfMemory | LoanError::ExceedsMaxLoans) => break,
                    Err(e) => {
                        return Err(e).with_context(|| format!("cannot loan a sample on {:?}", self.name))
                    }
                }
            }
            if held.len() == n {
                return Ok(true);
            }
            drop(held);
            if start.elapsed() >= timeout {
                return Ok(false);
            }
            node.wait(Duration::from_micros(200))
                .context("interrupted while waiting for subscribers to read")?;
        }
    }

    /// Logs what was sent and how often the window made the outlet wait.
    pub fn log_summary(&self) {
        info!(
            service = %self.name,
            sent = self.sent,
            window_waits = self.waits,
            notify_failures = self.notify_failures,
            "stream done"
        );
    }
}
