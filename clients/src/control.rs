//! A client of the service's control API (iceoryx2 request-response):
//! one request, one response, with a deadline.

use crate::transport::{self, IpcNode};
use anyhow::{bail, Context, Result};
use gazecal_ipc_types::{qos, ControlRequest, ControlResponse, ServiceNames};
use iceoryx2::port::client::Client;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// A connection to a running service's control API.
pub struct ControlClient {
    client: Client<ipc::Service, ControlRequest, (), ControlResponse, ()>,
    _node: IpcNode,
}

impl std::fmt::Debug for ControlClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControlClient").finish_non_exhaustive()
    }
}

impl ControlClient {
    /// Connects to the control API of the service with `prefix`, or
    /// `None` when no such service is running. Creating the node first
    /// removes what crashed processes left, so a service killed earlier is
    /// not mistaken for a running one.
    pub fn connect(prefix: &str) -> Result<Option<ControlClient>> {
        let names = ServiceNames::new(prefix).with_context(|| format!("prefix {prefix:?}"))?;
        let node = transport::node("gazecal-control-client")?;
        if !transport::exists(names.control(), MessagingPattern::RequestResponse)? {
            return Ok(None);
        }
        let name: ServiceName = names
            .control()
            .try_into()
            .with_context(|| format!("invalid service name {:?}", names.control()))?;
        let service = qos::CONTROL
            .apply(
                node.service_builder(&name)
                    .request_response::<ControlRequest, ControlResponse>(),
            )
            .open()
            .with_context(|| format!("cannot open the control service {:?}", names.control()))?;
        let client = service
            .client_builder()
            .create()
            .context("cannot create a control client")?;
        Ok(Some(ControlClient { client, _node: node }))
    }

    /// Sends `request` and waits up to `timeout` for the response.
    pub fn ask(&self, request: ControlRequest, timeout: Duration) -> Result<ControlResponse> {
        let pending = self
            .client
            .send_copy(request)
            .context("cannot send the control request")?;
        let started = Instant::now();
        loop {
            if let Some(response) = pending.receive().context("cannot receive the control response")? {
                return Ok(*response);
            }
            if started.elapsed() > timeout {
                bail!(
                    "the service did not answer within {:.1} s (is it running but stalled?)",
                    timeout.as_secs_f64()
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}
