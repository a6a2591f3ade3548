//! A control request sent before the service is up is answered once it is: `gazecal users`
//! run by a launcher script right after `gazecal serve`, or a watcher started first. The
//! request goes out while no server exists (it reaches nobody), and the client library sends
//! it again until a server has it — even a `ResetUser`, which is never sent twice to a server.

use crate::common;

use std::time::Duration;

use common::{unique_prefix, ServiceProcess};
use gazecal_clients::control::ControlClient;
use gazecal_ipc_types::{ControlOp, ControlRequest, ControlResponse, Id, Status};

/// Asks `request` of `prefix`'s service on a thread of its own (iceoryx2 ports stay on the
/// thread that made them).
fn ask_on_a_thread(prefix: &str, request: ControlRequest) -> std::thread::JoinHandle<ControlResponse> {
    let prefix = prefix.to_owned();
    std::thread::spawn(move || {
        let mut client = ControlClient::open(&prefix).unwrap();
        client.ask(request, Duration::from_secs(30)).unwrap()
    })
}

#[test]
fn requests_sent_before_the_service_started_are_answered() {
    let prefix = unique_prefix("control-at-start");
    let reset = ControlRequest {
        user: Id::new("nobody").unwrap(),
        ..ControlRequest::new(ControlOp::ResetUser)
    };
    let stats = ask_on_a_thread(&prefix, ControlRequest::new(ControlOp::Stats));
    let reset = ask_on_a_thread(&prefix, reset);
    // Both clients' first copies go out to no server: there is none for a while.
    std::thread::sleep(Duration::from_millis(300));
    let service = ServiceProcess::start(&prefix, &[], None);

    let stats = stats.join().unwrap();
    assert_eq!(ControlOp::from_code(stats.op).unwrap(), ControlOp::Stats);
    assert_eq!(stats.status(), Ok(Status::Ok));
    // The real service's answer: it has never seen this user.
    let reset = reset.join().unwrap();
    assert_eq!(ControlOp::from_code(reset.op).unwrap(), ControlOp::ResetUser);
    assert_eq!(reset.status(), Ok(Status::UnknownUser));
    assert!(service.stop().success());
}
