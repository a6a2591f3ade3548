//! `ControlClient::ask` against a stand-in control server over real shared memory: a server
//! that leaves the first request unanswered, as iceoryx2 0.10's server does with a request from
//! a client it has not connected to yet. Every op is asked again, as a copy with the same
//! request id (which the service uses not to do a reset or delete twice), and answered.

use crate::common;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use common::unique_prefix;
use gazecal_clients::control::ControlClient;
use gazecal_ipc_types::*;

/// A control server on `prefix` that drops the first request it receives without an answer
/// and answers every later one with `Status::Ok`, until `stop`; returns the requests it
/// received.
fn forgetful_server(prefix: &str, stop: Arc<AtomicBool>) -> JoinHandle<Vec<ControlRequest>> {
    common::control_server::stand_in(prefix, stop, |n| (n > 1).then_some(Status::Ok))
}

/// Every copy of one request: the same op and `request_id` (never 0).
fn copies_of_one(seen: &[ControlRequest], op: ControlOp) {
    assert!(seen.len() >= 2, "sent again: {seen:?}");
    assert!(seen[0].request_id != 0);
    assert!(
        seen.iter()
            .all(|r| r.op() == Ok(op) && r.request_id == seen[0].request_id),
        "copies of the first request: {seen:?}"
    );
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
    // Once again at least; more only if this (loaded) machine held the
    // stand-in back for another RESEND_AFTER.
    copies_of_one(&server.join().unwrap(), ControlOp::Stats);
}

/// A reset is sent again too, as a copy with the same request id, which
/// the service recognises and does not do twice
/// (`services/tests/live/resent_requests.rs`).
#[test]
fn an_unanswered_reset_is_sent_again_as_a_copy() {
    let prefix = unique_prefix("control-reset");
    let stop = Arc::new(AtomicBool::new(false));
    let server = forgetful_server(&prefix, stop.clone());
    let mut client = ControlClient::open(&prefix).unwrap();
    let request = ControlRequest {
        user: Id::new("p1").unwrap(),
        ..ControlRequest::new(ControlOp::ResetUser)
    };
    let response = client.ask(request, Duration::from_secs(5)).unwrap();
    assert_eq!(response.status(), Ok(Status::Ok));
    // The next request has another id.
    let stats = client.stats(Duration::from_secs(5)).unwrap();
    assert_eq!(stats.status(), Ok(Status::Ok));
    stop.store(true, Ordering::Relaxed);
    let seen = server.join().unwrap();
    let resets: Vec<ControlRequest> = seen
        .iter()
        .copied()
        .filter(|r| r.op() == Ok(ControlOp::ResetUser))
        .collect();
    copies_of_one(&resets, ControlOp::ResetUser);
    assert!(
        seen.iter()
            .filter(|r| r.op() == Ok(ControlOp::Stats))
            .all(|r| r.request_id != resets[0].request_id),
        "{seen:?}"
    );
}

/// Two clients do not share request ids (the service would take one's
/// reset for a copy of the other's).
#[test]
fn clients_choose_different_request_ids() {
    let prefix = unique_prefix("control-ids");
    let stop = Arc::new(AtomicBool::new(false));
    let server = common::control_server::stand_in(&prefix, stop.clone(), |_| Some(Status::Ok));
    for _ in 0..2 {
        let mut client = ControlClient::open(&prefix).unwrap();
        client.stats(Duration::from_secs(5)).unwrap();
    }
    stop.store(true, Ordering::Relaxed);
    let seen = server.join().unwrap();
    assert!(seen.len() >= 2);
    assert_ne!(seen[0].request_id, seen.last().unwrap().request_id, "{seen:?}");
}
