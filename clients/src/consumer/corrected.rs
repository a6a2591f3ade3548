//! The service's corrected gaze + VFOA, `<prefix>/v1/corrected`.

use std::time::Duration;

use anyhow::{Context, Result};
use gazecal_ipc_types::{qos, CorrectedGaze, ServiceNames};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use tracing::warn;

use super::wake::{wait_for, Wake};
use crate::transport::{self, IpcNode};

/// A subscriber to the service's [`CorrectedGaze`] stream with a [`Wake`] policy. Samples that
/// fail `validate()` are skipped and counted ([`CorrectedStream::invalid`]).
pub struct CorrectedStream {
    subscriber: Subscriber<ipc::Service, CorrectedGaze, ()>,
    listener: Listener<ipc::Service>,
    wake: Wake,
    invalid: u64,
    node: IpcNode,
}

impl CorrectedStream {
    /// Subscribes to `<prefix>/v1/corrected` (opening or creating it with [`qos::CORRECTED`])
    /// and listens on the event service of the same name.
    pub fn open(prefix: &str, wake: Wake) -> Result<CorrectedStream> {
        let names = ServiceNames::new(prefix).with_context(|| format!("service prefix {prefix:?}"))?;
        let node = transport::node(&format!("gazecal-corrected-{}", std::process::id()))?;
        let service = transport::pub_sub::<CorrectedGaze>(&node, names.corrected(), &qos::CORRECTED)?;
        let subscriber = service
            .subscriber_builder()
            .create()
            .with_context(|| format!("cannot subscribe to {:?}", names.corrected()))?;
        let listener = transport::event(&node, names.corrected())?
            .listener_builder()
            .create()
            .with_context(|| format!("cannot listen on event service {:?}", names.corrected()))?;
        Ok(CorrectedStream {
            subscriber,
            listener,
            wake,
            invalid: 0,
            node,
        })
    }

    /// The next valid sample, waiting under the wake policy for at most `timeout`; `Ok(None)`
    /// on timeout.
    pub fn next(&mut self, timeout: Duration) -> Result<Option<CorrectedGaze>> {
        let (subscriber, invalid) = (&self.subscriber, &mut self.invalid);
        wait_for(self.wake, &self.listener, timeout, || poll(subscriber, invalid))
    }

    /// The next valid sample if one is queued, without waiting.
    pub fn try_next(&mut self) -> Result<Option<CorrectedGaze>> {
        poll(&self.subscriber, &mut self.invalid)
    }

    /// The wake policy.
    pub fn wake(&self) -> Wake {
        self.wake
    }

    /// Changes the wake policy.
    pub fn set_wake(&mut self, wake: Wake) {
        self.wake = wake;
    }

    /// Samples skipped because they failed validation.
    pub fn invalid(&self) -> u64 {
        self.invalid
    }

    /// The node (e.g. for `node().wait(..)` in a consumer loop).
    pub fn node(&self) -> &IpcNode {
        &self.node
    }
}

fn poll(
    subscriber: &Subscriber<ipc::Service, CorrectedGaze, ()>,
    invalid: &mut u64,
) -> Result<Option<CorrectedGaze>> {
    while let Some(sample) = subscriber.receive().context("cannot receive corrected gaze")? {
        let value = *sample;
        match value.validate() {
            Ok(()) => return Ok(Some(value)),
            Err(e) => {
                *invalid += 1;
                warn!("corrected gaze sample skipped: {e}");
            }
        }
    }
    Ok(None)
}
