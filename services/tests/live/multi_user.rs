//! 64 simultaneous users through the real service process: everyone is
//! served, a 65th user is refused at capacity, users who stop sending are
//! expired and free their slots for newcomers, and the control API lists
//! and describes users.

use crate::common;

use common::{unique_prefix, ServiceProcess};
use gazecal_clients::transport;
use gazecal_ipc_types::{
    qos, ControlOp, ControlRequest, ControlResponse, CorrectedGaze, GazeFrame, Id, ServiceNames, Status,
};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::PortFactory;
use std::collections::HashSet;
use std::time::{Duration, Instant};

fn frame(user: &str, t: f64, sequence: u64) -> GazeFrame {
    common::still_frame(Id::new(user).unwrap(), t, sequence)
}

fn user(k: usize) -> String {
    format!("u{k:02}")
}

#[test]
fn sixty_four_users_capacity_joins_and_leaves() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("service.toml");
    std::fs::write(
        &config,
        "capacity = 64\nidle_timeout_s = 1.0\n[wake]\npolicy = \"blocking\"\n",
    )
    .unwrap();
    let prefix = unique_prefix("multi");
    let names = ServiceNames::new(&prefix).unwrap();
    let service = ServiceProcess::start(&prefix, &[], Some(&config));

    let node = transport::node("multi-user-test").unwrap();
    let gaze = transport::pub_sub::<GazeFrame>(&node, names.gaze(), &qos::GAZE).unwrap();
    let publisher = gaze.publisher_builder().create().unwrap();
    let notifier = transport::event(&node, names.gaze())
        .unwrap()
        .notifier_builder()
        .create()
        .unwrap();
    let corrected = transport::pub_sub::<CorrectedGaze>(&node, names.corrected(), &qos::CORRECTED).unwrap();
    let subscriber = corrected
        .subscriber_builder()
        .buffer_size(qos::CORRECTED.subscriber_buffer)
        .create()
        .unwrap();
    let control = qos::CONTROL
        .apply(
            node.service_builder(&names.control().try_into().unwrap())
                .request_response::<ControlRequest, ControlResponse>(),
        )
        .open_or_create()
        .unwrap();
    let client = control.client_builder().create().unwrap();
    // Connect both ways before the first frame: the service's gaze
    // subscriber to our publisher, and our corrected subscriber to the
    // service's publisher (which it re-checks every 100 ms).
    let started = Instant::now();
    while gaze.dynamic_config().number_of_subscribers() < 1
        || corrected.dynamic_config().number_of_publishers() < 1
    {
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "service ports did not appear"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    publisher.update_connections().unwrap();
    std::thread::sleep(Duration::from_millis(250));
    let ask = |request: ControlRequest| -> ControlResponse {
        let pending = client.send_copy(request).unwrap();
        let started = Instant::now();
        loop {
            if let Some(response) = pending.receive().unwrap() {
                return *response;
            }
            assert!(started.elapsed() < Duration::from_secs(5), "no control response");
            std::thread::sleep(Duration::from_millis(2));
        }
    };

    let mut sequence = 0;
    // One round: a frame for each of `users` at time t; returns who got a
    // corrected frame: waits (generously, the machine may be loaded) until
    // as many as can be served were, then briefly for any extra one.
    let mut round = |users: &[String], t: f64| -> HashSet<String> {
        for u in users {
            sequence += 1;
            publisher.send_copy(frame(u, t, sequence)).unwrap();
        }
        notifier.notify().unwrap();
        let mut served = HashSet::new();
        let started = Instant::now();
        let mut complete_at: Option<Instant> = None;
        while started.elapsed() < Duration::from_secs(10) {
            match subscriber.receive().unwrap() {
                Some(sample) => {
                    served.insert(sample.user.to_string());
                }
                None => {
                    if served.len() >= users.len().min(64) {
                        let at = *complete_at.get_or_insert_with(Instant::now);
                        if served.len() == users.len() || at.elapsed() > Duration::from_millis(100) {
                            break;
                        }
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        }
        served
    };

    let first: Vec<String> = (0..64).map(user).collect();
    for k in 0..5 {
        let served = round(&first, k as f64 / 30.0);
        assert_eq!(served.len(), 64, "every one of 64 users is served (round {k})");
    }
    // A 65th user is refused while all 64 slots are taken.
    let mut crowd = first.clone();
    crowd.push(user(64));
    let served = round(&crowd, 5.0 / 30.0);
    assert!(
        !served.contains(&user(64)),
        "the 65th user is refused at capacity"
    );
    assert_eq!(served.len(), 64);

    let listed = ask(ControlRequest::new(ControlOp::ListUsers));
    assert_eq!(listed.status(), Ok(Status::Ok));
    assert_eq!(listed.total, 64);
    assert_eq!(listed.count as usize, gazecal_ipc_types::USER_PAGE_LEN);
    let mut all = HashSet::new();
    let mut offset = 0;
    loop {
        let page = ask(ControlRequest {
            offset,
            ..ControlRequest::new(ControlOp::ListUsers)
        });
        all.extend(page.entries().map(|(id, _, _)| id.to_string()));
        if page.next_offset == 0 {
            break;
        }
        offset = page.next_offset;
    }
    assert_eq!(
        all,
        first.iter().cloned().collect::<HashSet<_>>(),
        "paging lists every user once"
    );
    let one = ask(ControlRequest {
        user: Id::new("u07").unwrap(),
        ..ControlRequest::new(ControlOp::GetUser)
    });
    assert_eq!(one.status(), Ok(Status::Ok));
    let unknown = ask(ControlRequest {
        user: Id::new("nobody").unwrap(),
        ..ControlRequest::new(ControlOp::GetUser)
    });
    assert_eq!(unknown.status(), Ok(Status::UnknownUser));

    // Ten users leave (stop sending); after the idle timeout their slots free up.
    let stayers: Vec<String> = (10..64).map(user).collect();
    let leave_started = Instant::now();
    let mut t = 6.0 / 30.0;
    while leave_started.elapsed() < Duration::from_millis(1800) {
        let served = round(&stayers, t);
        assert_eq!(
            served.len(),
            stayers.len(),
            "the users who stay are served throughout"
        );
        t += 1.0 / 30.0;
        std::thread::sleep(Duration::from_millis(30));
    }
    let listed = ask(ControlRequest::new(ControlOp::ListUsers));
    assert_eq!(listed.total, 54, "ten users expired");
    let mut newcomers = stayers.clone();
    newcomers.extend((64..74).map(user));
    let served = round(&newcomers, t);
    assert_eq!(served.len(), 64, "ten newcomers joined in the freed slots");
    assert!((64..74).map(user).all(|u| served.contains(&u)));
    assert!(service.stop().success());
}
