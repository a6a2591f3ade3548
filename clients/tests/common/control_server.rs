//! A stand-in for the service's control server, for tests of control clients (the Rust
//! client here, `gazecal control` in `cli/tests/cli_live.rs`, which includes this file).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use gazecal_clients::transport;
use gazecal_ipc_types::{qos, ControlRequest, ControlResponse, ServiceNames, Status};
use iceoryx2::prelude::*;

/// A control server on `prefix` that answers the `n`-th request it receives (from 1) with
/// `respond(n)`, or drops it unanswered for `None`, until `stop`; returns the requests it
/// received.
/// Returns once the server exists (iceoryx2 ports stay on the thread that made them).
pub fn stand_in(
    prefix: &str,
    stop: Arc<AtomicBool>,
    mut respond: impl FnMut(usize) -> Option<Status> + Send + 'static,
) -> JoinHandle<Vec<ControlRequest>> {
    let names = ServiceNames::new(prefix).unwrap();
    let (ready, is_ready) = std::sync::mpsc::channel();
    let server = std::thread::spawn(move || {
        let node = transport::node("control-test-server").unwrap();
        let name: ServiceName = names.control().try_into().unwrap();
        let service = qos::CONTROL
            .apply(
                node.service_builder(&name)
                    .request_response::<ControlRequest, ControlResponse>(),
            )
            .open_or_create()
            .unwrap();
        let server = service.server_builder().create().unwrap();
        ready.send(()).unwrap();
        let mut seen = Vec::new();
        while !stop.load(Ordering::Relaxed) {
            while let Some(active) = server.receive().unwrap() {
                let request = *active;
                seen.push(request);
                if let Some(status) = respond(seen.len()) {
                    active
                        .send_copy(ControlResponse::reply(&request, status))
                        .unwrap();
                }
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        seen
    });
    is_ready.recv().unwrap();
    server
}
