//! A client of the service's control API (`<prefix>/v1/control`, [`ControlRequest`] →
//! [`ControlResponse`]): ask and wait, or send and poll (for a display loop that must not
//! stall), e.g. for the input counters of [`ControlOp::Stats`].

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use gazecal_ipc_types::{qos, ControlOp, ControlRequest, ControlResponse, ServiceNames, Status};
use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client;
use iceoryx2::prelude::*;

use crate::transport::{self, IpcNode};

type Pending = PendingResponse<ipc::Service, ControlRequest, (), ControlResponse, ()>;

/// How long [`ControlClient::ask`] waits for an answer before it sends a copy of the request
/// (the same `request_id`): long enough for a busy service to answer (the service answers between rounds
/// of frames, within milliseconds; a setting for a user it does not serve waits for its
/// calibration thread, which may take longer during a refit: the copy then takes the first's
/// place and gets the answer), short against the seconds a caller waits.
pub const RESEND_AFTER: Duration = Duration::from_millis(200);

/// A request id no other client of the deployment is likely to use: random (the standard
/// library's per-process hash keys, drawn from the OS), never 0.
fn random_id() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut hasher = std::collections::hash_map::RandomState::new().build_hasher();
    hasher.write_u32(std::process::id());
    hasher.finish().max(1)
}

/// A control client of one deployment (see the module doc). At most one request is in flight.
pub struct ControlClient {
    // Ports must not outlive the node: declared first, dropped first.
    pending: Option<Pending>,
    client: Client<ipc::Service, ControlRequest, (), ControlResponse, ()>,
    /// The `request_id` of the last request sent (random at start, so that
    /// clients of one deployment do not share ids: the service recognises a
    /// resent copy of a reset or delete by its id).
    last_id: u64,
    _node: IpcNode,
}

impl core::fmt::Debug for ControlClient {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ControlClient")
            .field("pending", &self.pending.is_some())
            .field("last_id", &self.last_id)
            .finish()
    }
}

impl ControlClient {
    /// Opens (or creates) the control service of `prefix` with the shared QoS.
    pub fn open(prefix: &str) -> Result<ControlClient> {
        let names = ServiceNames::new(prefix).with_context(|| format!("prefix {prefix:?}"))?;
        let node = transport::node(&format!("gazecal-control-{}", std::process::id()))?;
        let name: ServiceName = names
            .control()
            .try_into()
            .with_context(|| format!("invalid service name {}", names.control()))?;
        let service = qos::CONTROL
            .apply(
                node.service_builder(&name)
                    .request_response::<ControlRequest, ControlResponse>(),
            )
            .open_or_create()
            .with_context(|| format!("cannot open the control service {}", names.control()))?;
        let client = service
            .client_builder()
            .create()
            .context("cannot create the control client")?;
        Ok(ControlClient {
            pending: None,
            client,
            last_id: random_id(),
            _node: node,
        })
    }

    /// Connects to the control API of a running service with `prefix`, or `None` when no
    /// such service exists. Creating the node first removes what crashed processes left, so a
    /// service killed earlier is not mistaken for a running one (nor is a control service
    /// created here, which [`open`](Self::open) would do).
    pub fn connect(prefix: &str) -> Result<Option<ControlClient>> {
        let names = ServiceNames::new(prefix).with_context(|| format!("prefix {prefix:?}"))?;
        // Creating a node removes dead nodes' resources (iceoryx2's default), so the existence
        // check below does not see a control service of a crashed service.
        let node = transport::node(&format!("gazecal-control-probe-{}", std::process::id()))?;
        if !transport::exists(names.control(), MessagingPattern::RequestResponse)? {
            return Ok(None);
        }
        drop(node);
        Self::open(prefix).map(Some)
    }

    /// Sends `request` (with a fresh `request_id`), replacing any request still unanswered.
    pub fn send(&mut self, request: ControlRequest) -> Result<()> {
        // Never 0: the service remembers no answer to id 0.
        self.last_id = self.last_id.wrapping_add(1).max(1);
        self.send_again(request)
    }

    /// Sends `request` with the `request_id` of the last request sent (a copy of it),
    /// replacing any request still unanswered.
    fn send_again(&mut self, mut request: ControlRequest) -> Result<()> {
        request.request_id = self.last_id;
        self.pending = None;
        let pending = self
            .client
            .send_copy(request)
            .context("cannot send the control request")?;
        self.pending = Some(pending);
        Ok(())
    }

    /// The answer to the request in flight, if it has arrived (validated, and checked to answer
    /// that request); `None` while waiting or when nothing is in flight.
    pub fn poll(&mut self) -> Result<Option<ControlResponse>> {
        let Some(pending) = &self.pending else {
            return Ok(None);
        };
        let Some(sample) = pending.receive().context("cannot receive the control response")? else {
            return Ok(None);
        };
        let response = *sample;
        drop(sample);
        self.pending = None;
        response.validate().context("invalid control response")?;
        if response.request_id != self.last_id {
            bail!(
                "control response {} answers another request than {}",
                response.request_id,
                self.last_id
            );
        }
        Ok(Some(response))
    }

    /// True while a request waits for its answer.
    pub fn is_waiting(&self) -> bool {
        self.pending.is_some()
    }

    /// Sends `request` and waits up to `timeout` for its answer, sending a copy (the same
    /// `request_id`) every [`RESEND_AFTER`] of silence: a copy may reach no server (a
    /// service still starting, or restarting, has its control service before its server
    /// port), and iceoryx2 0.10's server skips, without an answer, a request from a client
    /// whose response connection it has not made yet. Sending again is safe: an op that
    /// [is idempotent](ControlOp::is_idempotent) done twice is done once, and the service
    /// answers a copy of a `ResetUser` or `DeleteUser` it has done with its first answer,
    /// without doing it again. A request of an unknown op is sent again only while no server
    /// has it.
    pub fn ask(&mut self, request: ControlRequest, timeout: Duration) -> Result<ControlResponse> {
        // An unknown op is sent as it is (the service answers it with an error), and again
        // only while no server has it.
        let op = request.op().ok();
        let started = Instant::now();
        self.send(request)?;
        let mut sent_at = started;
        let mut reached = self.reached_a_server();
        loop {
            if let Some(response) = self.poll()? {
                return Ok(response);
            }
            if started.elapsed() > timeout {
                self.pending = None;
                if reached {
                    bail!(
                        "the service received the control request {} but did not answer \
                         within {timeout:?}{}",
                        op.map_or_else(|| format!("op {}", request.op), |op| format!("{op:?}")),
                        match op {
                            Some(op) if !op.is_idempotent() => " (it may have been done, once)",
                            _ => "",
                        }
                    );
                }
                bail!("no control server answered within {timeout:?} (is the service running?)");
            }
            // Once a copy reached a server, an unknown op is not sent again.
            let safe = !reached || op.is_some();
            if safe && sent_at.elapsed() >= RESEND_AFTER {
                self.send_again(request)?;
                sent_at = Instant::now();
                reached |= self.reached_a_server();
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// [`ask`](Self::ask), asked again (every 50 ms) while the service answers
    /// [`Status::Busy`] — which changed nothing, so any op may be asked again — until
    /// `timeout` in all; the last answer, `Busy` if the service stayed busy.
    pub fn ask_while_busy(&mut self, request: ControlRequest, timeout: Duration) -> Result<ControlResponse> {
        let started = Instant::now();
        let pause = Duration::from_millis(50);
        loop {
            let response = self.ask(request, timeout.saturating_sub(started.elapsed()))?;
            if response.status() != Ok(Status::Busy) || started.elapsed() + pause >= timeout {
                return Ok(response);
            }
            std::thread::sleep(pause);
        }
    }

    /// True when the request in flight was delivered to at least one server.
    fn reached_a_server(&self) -> bool {
        self.pending
            .as_ref()
            .is_some_and(|pending| pending.number_of_server_connections() > 0)
    }

    /// The service's input counters ([`ControlOp::Stats`]): `received`, `rejects` per reason.
    pub fn stats(&mut self, timeout: Duration) -> Result<ControlResponse> {
        self.ask(ControlRequest::new(ControlOp::Stats), timeout)
    }
}
