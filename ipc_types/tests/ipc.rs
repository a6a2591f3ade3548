//! Real iceoryx2 round trips inside one test process. Every test uses its own service prefix
//! (process id, counter, clock) so parallel tests and stale files of killed runs never meet, and
//! checks that its services are gone after dropping them.

use gazecal_ipc_types::*;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

static COUNTER: AtomicU32 = AtomicU32::new(0);

fn unique_names(tag: &str) -> ServiceNames {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    ServiceNames::new(&format!("gazecal-test/{tag}-{}-{n}-{nanos}", std::process::id())).unwrap()
}

fn config() -> Config {
    // explicit default config: no config-file lookup, no "No config file was loaded" warning
    Config::default()
}

fn new_node() -> Node<ipc::Service> {
    NodeBuilder::new()
        .config(&config())
        .create::<ipc::Service>()
        .unwrap()
}

fn exists(name: &str, pattern: MessagingPattern) -> bool {
    <ipc::Service as iceoryx2::service::Service>::does_exist(&name.try_into().unwrap(), &config(), pattern)
        .unwrap()
}

/// Polls `f` until it yields something or a second has passed.
fn poll<T>(mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(
            start.elapsed() < Duration::from_secs(1),
            "nothing received within 1 s"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn frame(sequence: u64) -> GazeFrame {
    GazeFrame {
        t: 12.033,
        source_timestamp_ns: 1_234_567_890,
        sequence,
        user: Id::new("p1").unwrap(),
        eye: [0.02, 1.15, 0.0],
        head_rot: [0.98, 0.0, 0.17, 0.0],
        gaze: [0.21, -0.05],
        head: [0.35, 0.10],
        flags: GAZE_FLAG_BLINK,
        reserved: 0,
    }
}

#[test]
fn gaze_frame_pub_sub_round_trip() {
    let names = unique_names("pubsub");
    {
        let node = new_node();
        let service = qos::GAZE
            .apply(
                node.service_builder(&names.gaze().try_into().unwrap())
                    .publish_subscribe::<GazeFrame>(),
            )
            .open_or_create()
            .unwrap();
        let subscriber = service.subscriber_builder().create().unwrap();
        let publisher = service.publisher_builder().create().unwrap();
        assert!(exists(names.gaze(), MessagingPattern::PublishSubscribe));

        let sent = frame(7);
        let delivered = publisher
            .loan_uninit()
            .unwrap()
            .write_payload(sent)
            .send()
            .unwrap();
        assert_eq!(delivered, 1);
        let sample = poll(|| subscriber.receive().unwrap());
        assert_eq!(sample.as_bytes(), sent.as_bytes());
        assert_eq!(*sample, sent);
        sample.validate().unwrap();
        drop(sample);

        // a burst larger than the default buffer of 2 arrives in order
        for s in 0..10 {
            publisher.send_copy(frame(100 + s)).unwrap();
        }
        for s in 0..10 {
            let sample = poll(|| subscriber.receive().unwrap());
            assert_eq!(sample.sequence, 100 + s);
        }
        assert!(subscriber.receive().unwrap().is_none());
    }
    assert!(
        !exists(names.gaze(), MessagingPattern::PublishSubscribe),
        "service left behind"
    );
}

#[test]
fn params_history_reaches_a_late_subscriber() {
    let names = unique_names("history");
    {
        let node = new_node();
        let service = qos::PARAMS
            .apply(
                node.service_builder(&names.params().try_into().unwrap())
                    .publish_subscribe::<ModelParams>(),
            )
            .open_or_create()
            .unwrap();
        let publisher = service.publisher_builder().create().unwrap();
        for (g, user) in ["p1", "p2", "p3"].into_iter().enumerate() {
            let mut p = ModelParams::identity(Id::new(user).unwrap());
            p.generation = g as u64 + 1;
            publisher.send_copy(p).unwrap();
        }
        // opened by a second node, as a consumer process would
        let consumer = new_node();
        let opened = qos::PARAMS
            .apply(
                consumer
                    .service_builder(&names.params().try_into().unwrap())
                    .publish_subscribe::<ModelParams>(),
            )
            .open()
            .unwrap();
        let late = opened.subscriber_builder().create().unwrap();
        assert!(
            late.receive().unwrap().is_none(),
            "history arrives only on the publisher's next update"
        );
        publisher.update_connections().unwrap();
        let users: Vec<String> = (0..3)
            .map(|_| poll(|| late.receive().unwrap()).user.to_string())
            .collect();
        assert_eq!(users, ["p1", "p2", "p3"]);
    }
    assert!(!exists(names.params(), MessagingPattern::PublishSubscribe));
}

#[test]
fn mismatched_payload_type_is_refused() {
    let names = unique_names("types");
    let node = new_node();
    let _gaze = qos::GAZE
        .apply(
            node.service_builder(&names.gaze().try_into().unwrap())
                .publish_subscribe::<GazeFrame>(),
        )
        .open_or_create()
        .unwrap();
    let wrong = qos::GAZE
        .apply(
            node.service_builder(&names.gaze().try_into().unwrap())
                .publish_subscribe::<CorrectedGaze>(),
        )
        .open_or_create();
    assert!(wrong.is_err());
    // asking for more than the service offers is refused too
    let more = node
        .service_builder(&names.gaze().try_into().unwrap())
        .publish_subscribe::<GazeFrame>()
        .max_publishers(qos::GAZE.max_publishers + 1)
        .open();
    assert!(more.is_err());
}

#[test]
fn control_request_response_round_trip() {
    let names = unique_names("control");
    {
        let node = new_node();
        let service = qos::CONTROL
            .apply(
                node.service_builder(&names.control().try_into().unwrap())
                    .request_response::<ControlRequest, ControlResponse>(),
            )
            .open_or_create()
            .unwrap();
        let server = service.server_builder().create().unwrap();
        let client = service.client_builder().create().unwrap();
        assert!(exists(names.control(), MessagingPattern::RequestResponse));

        let request = ControlRequest {
            request_id: 99,
            user: Id::new("p1").unwrap(),
            ..ControlRequest::new(ControlOp::GetUser)
        };
        let pending = client
            .loan_uninit()
            .unwrap()
            .write_payload(request)
            .send()
            .unwrap();

        let active = poll(|| server.receive().unwrap());
        assert_eq!(active.as_bytes(), request.as_bytes());
        active.validate().unwrap();
        assert_eq!(active.op(), Ok(ControlOp::GetUser));

        let mut reply = ControlResponse::reply(&active, Status::Ok);
        assert!(reply.push_user(active.user, ModelCode::LinGazeReg, 120));
        reply.total = 1;
        reply.params = ModelParams::identity(active.user);
        reply.params.model = ModelCode::LinGazeReg.code();
        reply.set_message("p1: lin_gaze_reg, 120 samples");
        active.loan_uninit().unwrap().write_payload(reply).send().unwrap();
        drop(active);

        let response = poll(|| pending.receive().unwrap());
        assert_eq!(response.as_bytes(), reply.as_bytes());
        response.validate().unwrap();
        assert_eq!(response.request_id, 99);
        assert_eq!(response.status(), Ok(Status::Ok));
        assert_eq!(response.message(), Ok("p1: lin_gaze_reg, 120 samples"));
        assert_eq!(response.entries().next().unwrap().0, "p1");
    }
    assert!(!exists(names.control(), MessagingPattern::RequestResponse));
}
