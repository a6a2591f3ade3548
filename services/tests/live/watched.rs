//! Frames nobody subscribes to the corrected stream for: the IPC thread
//! skips their correction and VFOA (consumers that correct locally need
//! only the parameters) and still forwards them for calibration unchanged;
//! and a consumer that subscribes is served every frame published after it
//! did, however often consumers come and go.

use crate::common;

use common::{unique_prefix, Input, ServiceProcess};
use gazecal_clients::control::ControlClient;
use gazecal_clients::transport;
use gazecal_ipc_types::{monotonic_ns, qos, CorrectedGaze, GazeFrame, Id, ServiceNames};
use gazecal_service::hot::{HotState, KnownParams};
use gazecal_service::messages::Inbound;
use gazecal_service::ServiceConfig;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// What `frames` make the IPC thread forward to the calibration thread
/// and serve, with the corrected stream watched or not.
fn run(watched: bool, frames: &[GazeFrame]) -> (Vec<String>, usize, u64) {
    let config = ServiceConfig::default();
    let (mut to_calib, mut from_hot) = rtrb::RingBuffer::new(1024);
    let mut state = HotState::new(&config, KnownParams::new(), &mut to_calib);
    state.set_watched(watched);
    let served = frames
        .iter()
        .filter(|&&f| state.frame(f, monotonic_ns(), 0.0).is_some())
        .count();
    let unwatched = state.stats().unwatched;
    drop(state);
    let mut forwarded = Vec::new();
    while let Ok(message) = from_hot.pop() {
        forwarded.push(match message {
            Inbound::Frame { frame, slot, .. } => format!("{frame:?} in {slot:?}"),
            other => format!("{other:?}"),
        });
    }
    (forwarded, served, unwatched)
}

#[test]
fn unwatched_frames_are_not_served_but_forwarded_as_watched_ones() {
    let frames: Vec<GazeFrame> = (0..20u64)
        .map(|k| {
            let user = Id::new(["a", "b"][k as usize % 2]).unwrap();
            common::still_frame(user, k as f64 / 30.0, k)
        })
        .collect();
    let (watched, served, unwatched) = run(true, &frames);
    assert_eq!((served, unwatched), (20, 0));
    let (not_watched, served, unwatched) = run(false, &frames);
    assert_eq!((served, unwatched), (0, 20));
    assert_eq!(watched.len(), 22, "two joins and every frame: {watched:?}");
    assert_eq!(not_watched, watched, "the calibration sees the same input");
}

/// Waits for the corrected sample of frame `sequence`, sent after
/// `subscriber` subscribed (which it did after frame `subscribed_at`), and
/// checks that nothing it read before was sent earlier than that.
fn served(subscriber: &Subscriber<ipc::Service, CorrectedGaze, ()>, sequence: u64, subscribed_at: u64) {
    let (_, before) = common::corrected_of(subscriber, sequence);
    assert!(
        before.iter().all(|&s| s > subscribed_at),
        "frames {before:?} were sent before this consumer subscribed (after frame {subscribed_at})"
    );
}

#[test]
fn a_consumer_is_served_every_frame_sent_after_it_subscribed() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("service.log");
    let prefix = unique_prefix("watched");
    let names = ServiceNames::new(&prefix).unwrap();
    let service = ServiceProcess::start_logging_to(&prefix, &[], None, &log);
    let node = transport::node("watched-test").unwrap();
    let gaze = Input::<GazeFrame>::open(&node, names.gaze(), &qos::GAZE);
    let user = Id::new("p1").unwrap();
    let mut sequence = 0;
    let send = |sequence: &mut u64| {
        *sequence += 1;
        gaze.send(common::still_frame(user, *sequence as f64 / 30.0, *sequence));
        *sequence
    };
    // Every frame sent so far has been received: the service's count of
    // inbound samples (which counts each control request too) says so.
    // The first answer, before any frame, is the count's base: it covers
    // the copies the client sent while the service connected to it. A copy
    // sent again later (the service silent for `RESEND_AFTER`) can only end
    // a wait early, so that a frame is served and the count of unwatched
    // frames below falls short: a failure, never a false pass.
    let mut control = ControlClient::open(&prefix).unwrap();
    let base = control.stats(Duration::from_secs(5)).unwrap().received;
    let mut requests = 0;
    let mut wait_until_received = |frames: u64| {
        let started = Instant::now();
        loop {
            requests += 1;
            let stats = control.stats(Duration::from_secs(5)).unwrap();
            if stats.received - base >= frames + requests {
                return;
            }
            assert!(
                started.elapsed() < Duration::from_secs(10),
                "the service received {} samples since the first request, not the {frames} frames \
                 sent and {requests} requests",
                stats.received - base
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    let rounds = 40;
    let unwatched_sent = rounds * 5;
    for round in 0..rounds {
        // Unwatched: nobody subscribes. The service has received these
        // frames before anyone subscribes.
        for _ in 0..5 {
            send(&mut sequence);
        }
        wait_until_received(sequence);
        // Pauses of every length up to 50 ms, so that whenever the service
        // looks at the subscriber count, some look falls in a pause.
        std::thread::sleep(Duration::from_millis(3 + (round * 17) % 47));
        let subscribed_at = sequence;
        let subscriber = common::corrected_subscriber(&node, &names);
        // Sent at once after subscribing, with no pause for the service to
        // notice: served all the same.
        let first = send(&mut sequence);
        let second = send(&mut sequence);
        served(&subscriber, first, subscribed_at);
        served(&subscriber, second, subscribed_at);
        drop(subscriber);
    }
    assert!(service.stop().success());

    // The frames sent while nobody subscribed were not corrected. The
    // subscriber count drops when the port is dropped, so all of them were.
    let text = std::fs::read_to_string(&log).unwrap();
    let line = text
        .lines()
        .find(|l| l.contains("service stopped"))
        .unwrap_or_else(|| panic!("no final statistics in the service log:\n{text}"));
    let count = line
        .split("unwatched: ")
        .nth(1)
        .and_then(|rest| rest.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse::<u64>().ok())
        .unwrap_or_else(|| panic!("no unwatched count in {line}"));
    assert_eq!(count, unwatched_sent, "{line}");
}
