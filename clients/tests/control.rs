//! `ControlClient::ask` against a stand-in control server over real shared memory: a server
//! that leaves the first request unanswered, as iceoryx2 0.10's server does with a request from
//! a client it has not connected to yet. An idempotent op is asked again and answered; a reset
//! is sent once, and the timeout says that it may have been done.

mod common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use common::unique_prefix;
use gazecal_clients::control::{ControlClient, RESEND_AFTER};
use gazecal_ipc_types::*;

/// A control server on `prefix` that drops the first request it receives without an answer
/// and answers every later one with `Status::Ok`, until `stop`; returns the ops it received.
fn forgetful_server(prefix: &str, stop: Arc<AtomicBool>) -> JoinHandle<Vec<ControlOp>> {
    common::control_server::stand_in(prefix, stop, |n| (n > 1).then_some(Status::Ok))
}

#[test]
fn an_unanswered_read_is_asked_again_and_answered() {
    let prefix = unique_prefix("control-read");
    let stop = Arc::new(AtomicBool::new(false));
    let server = forgetful_server(&prefix, stop.clone());
    let mut client = ControlClient::open(&prefix).unwrap();
    let response = client.stats(Duration::from_secs(5)).unwrap();
    assert_eq!(response.status(), Ok(Status::Ok));
    stop.store(true, Ordering::Relaxed);
    let seen = server.join().unwrap();
    // Once again at least; more only if this (loaded) machine held the
    // stand-in back for another RESEND_AFTER.
    assert!(
        seen.len() >= 2 && seen.iter().all(|&op| op == ControlOp::Stats),
        "{seen:?}"
    );
}

#[test]
fn an_unanswered_reset_is_not_sent_again() {
    let prefix = unique_prefix("control-reset");
    let stop = Arc::new(AtomicBool::new(false));
    let server = forgetful_server(&prefix, stop.clone());
    let mut client = ControlClient::open(&prefix).unwrap();
    let request = ControlRequest {
        user: Id::new("p1").unwrap(),
        ..ControlRequest::new(ControlOp::ResetUser)
    };
    let timeout = RESEND_AFTER * 4;
    let error = client.ask(request, timeout).unwrap_err().to_string();
    assert!(
        error.contains("received") && error.contains("may have been done"),
        "the error says the service got the request: {error}"
    );
    // The client still works: the next request is answered.
    let response = client.stats(Duration::from_secs(5)).unwrap();
    assert_eq!(response.status(), Ok(Status::Ok));
    stop.store(true, Ordering::Relaxed);
    let seen = server.join().unwrap();
    assert_eq!(seen[0], ControlOp::ResetUser);
    assert!(
        seen.len() >= 2 && seen[1..].iter().all(|&op| op == ControlOp::Stats),
        "the reset was sent once: {seen:?}"
    );
}
