//! The consumer library over real shared memory: `LocalCorrector` with parameters published by
//! the test and frames from the estimator process, and `CorrectedStream` fed by a stand-in for
//! the service, under each wake policy (printing the wake-up latency it saw).

use crate::common;

use std::time::{Duration, Instant};

use common::*;
use gazecal_clients::clock::monotonic_ns;
use gazecal_clients::consumer::{CorrectedStream, LocalCorrector, Wake};
use gazecal_clients::transport;
use gazecal_ipc_types::*;
use gazecal_recording::Record;

const ESTIMATOR: &str = env!("CARGO_BIN_EXE_gazecal-estimator");

const POLICIES: [(&str, Wake); 3] = [
    ("blocking", Wake::Blocking),
    ("spinning", Wake::Spinning),
    (
        "hybrid",
        Wake::Hybrid {
            spin: Duration::from_micros(100),
        },
    ),
];

fn params(user: &str, generation: u64, scale: f64) -> ModelParams {
    let mut p = ModelParams::identity(Id::new(user).unwrap());
    p.model = ModelCode::LinHeadGazeReg.code();
    p.sample_count = 40 + generation as u32;
    p.generation = generation;
    p.t_fit = generation as f64;
    p.set_rows([[scale, 0.02, 0.1, 0.0, 0.01], [0.01, scale, 0.0, 0.2, -0.02]]);
    p
}

/// A restarted service (here a second publisher after the first is gone) counts a user's
/// generations from 1 again: the consumer takes its parameters over the first run's higher
/// generation.
#[test]
fn local_corrector_takes_a_restarted_services_parameters() {
    use iceoryx2::port::update_connections::UpdateConnections;
    let prefix = unique_prefix("restart");
    {
        let node = transport::node("test-params-restart").unwrap();
        let names = ServiceNames::new(&prefix).unwrap();
        let service = transport::pub_sub::<ModelParams>(&node, names.params(), &qos::PARAMS).unwrap();
        let mut corrector = LocalCorrector::open(&prefix, Wake::Blocking).unwrap();
        let p1 = Id::new("p1").unwrap();
        let wait_for = |corrector: &mut LocalCorrector, generation: u64| {
            let started = std::time::Instant::now();
            while corrector.params(&p1).map(|p| p.generation) != Some(generation) {
                assert!(
                    started.elapsed() < Duration::from_secs(5),
                    "generation {generation}: {:?}",
                    corrector.params(&p1)
                );
                corrector.refresh_params().unwrap();
                std::thread::sleep(Duration::from_millis(10));
            }
        };
        {
            let first_run = service.publisher_builder().create().unwrap();
            first_run.update_connections().unwrap();
            first_run.send_copy(params("p1", 7, 1.05)).unwrap();
            wait_for(&mut corrector, 7);
        }
        let second_run = service.publisher_builder().create().unwrap();
        second_run.update_connections().unwrap();
        second_run.send_copy(params("p1", 1, 0.95)).unwrap();
        wait_for(&mut corrector, 1);
        assert_eq!(corrector.params(&p1), Some(&params("p1", 1, 0.95)));
    }
    assert_no_services(&prefix);
}

fn local_corrector_applies_published_params(tag: &str, wake: Wake) {
    let prefix = unique_prefix(tag);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl");
    let records = session(&[]);
    write_recording(&path, &records);
    let frames: Vec<&Record> = records
        .iter()
        .filter(|r| matches!(r, Record::Gaze { .. }))
        .collect();
    let p1 = params("p1", 2, 1.05);
    {
        // the test stands in for the service: params with history, published before the
        // consumer exists (older generation last, which the consumer must not take)
        let node = transport::node("test-params").unwrap();
        let names = ServiceNames::new(&prefix).unwrap();
        let service = transport::pub_sub::<ModelParams>(&node, names.params(), &qos::PARAMS).unwrap();
        let publisher = service.publisher_builder().create().unwrap();
        publisher.send_copy(p1).unwrap();
        publisher.send_copy(params("p1", 1, 0.9)).unwrap();

        let mut corrector = LocalCorrector::open(&prefix, wake).unwrap();
        use iceoryx2::port::update_connections::UpdateConnections;
        publisher.update_connections().unwrap(); // delivers the history to the late subscriber

        let child = spawn(
            ESTIMATOR,
            &path,
            &prefix,
            &["--speed", "0", "--wait-subscribers", "1"],
        );
        let mut got = Vec::new();
        while got.len() < frames.len() {
            match corrector.next(Duration::from_secs(5)).unwrap() {
                Some(c) => got.push(c),
                None => break,
            }
        }
        finish(child, Duration::from_secs(30));
        assert_eq!(got.len(), frames.len());
        assert_eq!(corrector.params(&p1.user), Some(&p1), "highest generation kept");
        assert_eq!(corrector.invalid(), 0);
        for (c, r) in got.iter().zip(&frames) {
            let Record::Gaze {
                t,
                user,
                gaze,
                head,
                blink,
                ..
            } = r
            else {
                unreachable!()
            };
            c.validate().unwrap();
            assert_eq!(
                (c.t, c.user.as_str().unwrap(), c.raw_gaze),
                (*t, user.as_str(), *gaze)
            );
            assert_eq!(c.flags & CORRECTED_FLAG_BLINK != 0, *blink);
            if user == "p1" {
                // independent arithmetic, not ModelParams::apply
                let r = p1.rows();
                let want = [
                    r[0][0] * gaze[0] + r[0][1] * gaze[1] + r[0][2] * head[0] + r[0][3] * head[1] + r[0][4],
                    r[1][0] * gaze[0] + r[1][1] * gaze[1] + r[1][2] * head[0] + r[1][3] * head[1] + r[1][4],
                ];
                for k in 0..2 {
                    assert!(
                        (c.corrected[k] - want[k]).abs() < 1e-12,
                        "{:?} vs {want:?}",
                        c.corrected
                    );
                }
                assert!(c.is_calibrated());
                assert_eq!(
                    (c.params_generation, c.model, c.sample_count),
                    (2, p1.model, p1.sample_count)
                );
            } else {
                assert_eq!(c.corrected, *gaze, "no params: identity");
                assert!(!c.is_calibrated());
                assert_eq!(c.params_generation, 0);
            }
            assert!(c.receive_ns >= c.source_timestamp_ns && c.publish_ns >= c.receive_ns);
        }
        // nothing more: a short timeout returns None
        assert!(corrector.next(Duration::from_millis(20)).unwrap().is_none());
    }
    assert_no_services(&prefix);
}

#[test]
fn local_corrector_blocking() {
    local_corrector_applies_published_params("local-blocking", Wake::Blocking);
}

#[test]
fn local_corrector_spinning() {
    local_corrector_applies_published_params("local-spinning", Wake::Spinning);
}

#[test]
fn local_corrector_hybrid() {
    local_corrector_applies_published_params(
        "local-hybrid",
        Wake::Hybrid {
            spin: Duration::from_micros(200),
        },
    );
}

/// A stand-in for the service on its own thread (own node): publishes `n` CorrectedGaze every
/// `gap`, each followed by a notify on the `corrected` event service.
fn fake_service(prefix: String, n: u64, gap: Duration) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        let node = transport::node("test-fake-service").unwrap();
        let names = ServiceNames::new(&prefix).unwrap();
        let service = transport::pub_sub::<CorrectedGaze>(&node, names.corrected(), &qos::CORRECTED).unwrap();
        let publisher = service.publisher_builder().create().unwrap();
        let notifier = transport::event(&node, names.corrected())
            .unwrap()
            .notifier_builder()
            .create()
            .unwrap();
        let start = Instant::now();
        while service.dynamic_config().number_of_subscribers() == 0 {
            assert!(start.elapsed() < Duration::from_secs(5), "no consumer");
            std::thread::sleep(Duration::from_millis(1));
        }
        use iceoryx2::prelude::PortFactory;
        for sequence in 1..=n {
            std::thread::sleep(gap);
            let now = monotonic_ns();
            let sample = CorrectedGaze {
                t: sequence as f64 / 30.0,
                source_timestamp_ns: now,
                sequence,
                user: Id::new("p1").unwrap(),
                raw_gaze: [0.1, 0.0],
                corrected: [0.12, 0.01],
                vfoa_kind: VfoaKind::Aversion.code(),
                receive_ns: now,
                publish_ns: monotonic_ns(),
                ..CorrectedGaze::ZEROED
            };
            publisher.send_copy(sample).unwrap();
            notifier.notify().unwrap();
        }
        // keep the publisher until the consumer has read everything
        std::thread::sleep(Duration::from_millis(300));
    })
}

#[test]
fn corrected_stream_receives_every_sample_under_each_wake_policy() {
    for (name, wake) in POLICIES {
        let prefix = unique_prefix(&format!("corrected-{name}"));
        {
            let mut stream = CorrectedStream::open(&prefix, wake).unwrap();
            let n = 200;
            let service = fake_service(prefix.clone(), n, Duration::from_millis(2));
            let mut latency = Vec::new();
            for sequence in 1..=n {
                let c = stream
                    .next(Duration::from_secs(5))
                    .unwrap()
                    .unwrap_or_else(|| panic!("{name}: sample {sequence} missing"));
                latency.push(monotonic_ns() - c.publish_ns);
                assert_eq!(c.sequence, sequence, "{name}: order");
                assert_eq!(c.vfoa_kind(), Ok(VfoaKind::Aversion));
            }
            let start = Instant::now();
            assert!(stream.next(Duration::from_millis(50)).unwrap().is_none());
            let waited = start.elapsed();
            assert!(
                waited >= Duration::from_millis(45) && waited < Duration::from_millis(500),
                "{name}: timeout took {waited:?}"
            );
            service.join().unwrap();
            latency.sort_unstable();
            let us = |q: f64| latency[((latency.len() - 1) as f64 * q) as usize] as f64 / 1e3;
            eprintln!(
                "{name:>8}: publish → next() p50 {:.1} µs, p90 {:.1} µs, max {:.1} µs (2 ms gaps)",
                us(0.5),
                us(0.9),
                us(1.0)
            );
        }
        assert_no_services(&prefix);
    }
}
