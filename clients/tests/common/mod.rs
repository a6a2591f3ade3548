//! Shared helpers of the process tests: unique prefixes, a small recording, subscribers.
#![allow(dead_code)]

pub mod control_server;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use gazecal_clients::transport::{self, IpcNode};
use gazecal_ipc_types::qos;
use gazecal_recording::{ActionKind, Header, Record, RecordingWriter, TargetKind, TruthVfoa};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A service prefix no other test (or earlier run) uses.
pub fn unique_prefix(tag: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = gazecal_clients::clock::monotonic_ns() % 1_000_000_000;
    format!("gazecal-test/clients-{tag}-{}-{n}-{nanos}", std::process::id())
}

/// Gaze frames per user in [`session`]; more than a gaze subscriber buffer (256) in total.
pub const FRAMES: usize = 180;
/// Frame period of [`session`], seconds.
pub const DT: f64 = 1.0 / 30.0;

/// A small meeting: users p1, p3 at 30 Hz for 6 s, targets p2 (person) and cup (object) moving,
/// speech turns, a grasp with a position and a release without, truth records, and the cup
/// gone at the end. `extra` records are inserted where their `t` fits.
pub fn session(extra: &[Record]) -> Vec<Record> {
    let mut records = vec![
        Record::Target {
            t: 0.0,
            id: "p2".into(),
            kind: TargetKind::Person,
            pos: [0.8, 1.1, 2.0],
        },
        Record::Target {
            t: 0.0,
            id: "cup".into(),
            kind: TargetKind::Object,
            pos: [0.4, 0.75, 0.6],
        },
    ];
    for k in 0..FRAMES {
        let t = k as f64 * DT;
        let phase = k as f64 * 0.1;
        for (u, user) in ["p1", "p3"].into_iter().enumerate() {
            let s = u as f64 * 0.05;
            records.push(Record::Gaze {
                t,
                user: user.into(),
                eye: [0.02 + s, 1.15, 0.0],
                head_rot: [1.0, 0.0, 0.0, 0.0],
                gaze: [0.3 * phase.sin() + s, 0.1 * phase.cos()],
                head: [0.2 * phase.cos(), 0.05 * phase.sin() - s],
                blink: k % 50 == 7,
            });
            if k % 3 == 0 {
                records.push(Record::Truth {
                    t,
                    user: user.into(),
                    vfoa: TruthVfoa::Target("p2".into()),
                    gaze: None,
                });
            }
        }
        if k % 10 == 5 {
            records.push(Record::Target {
                t,
                id: "p2".into(),
                kind: TargetKind::Person,
                pos: [0.8 + 0.01 * k as f64, 1.1, 2.0],
            });
        }
        match k {
            20 | 90 => records.push(Record::Speech {
                t,
                id: "p2".into(),
                speaking: true,
            }),
            60 | 120 => records.push(Record::Speech {
                t,
                id: "p2".into(),
                speaking: false,
            }),
            40 => records.push(Record::Action {
                t,
                user: "p1".into(),
                object: "cup".into(),
                action: ActionKind::Grasp,
                pos: Some([0.4, 0.75, 0.6]),
            }),
            100 => records.push(Record::Action {
                t,
                user: "p1".into(),
                object: "cup".into(),
                action: ActionKind::Release,
                pos: None,
            }),
            _ => {}
        }
    }
    records.push(Record::TargetGone {
        t: FRAMES as f64 * DT,
        id: "cup".into(),
    });
    for r in extra {
        let at = records.partition_point(|x| x.t() <= r.t());
        records.insert(at, r.clone());
    }
    records
}

/// Writes `records` as a recording at `path` (gzip when it ends with `.gz`).
pub fn write_recording(path: &Path, records: &[Record]) {
    let mut w = RecordingWriter::create(path).unwrap();
    w.write_header(&Header::new("clients-test")).unwrap();
    for r in records {
        w.write(r).unwrap();
    }
    w.finish().unwrap();
}

/// The test binary of a publisher, e.g. `env!("CARGO_BIN_EXE_gazecal-estimator")`.
pub fn spawn(exe: &str, recording: &Path, prefix: &str, args: &[&str]) -> Child {
    Command::new(exe)
        .arg("--recording")
        .arg(recording)
        .arg("--prefix")
        .arg(prefix)
        .args(args)
        .env("RUST_LOG", "info")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits for `child` (at most `timeout`) and returns its stderr; panics on failure or timeout.
pub fn finish(mut child: Child, timeout: Duration) -> String {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            use std::io::Read;
            child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
            assert!(status.success(), "publisher failed ({status}):\n{err}");
            return err;
        }
        if start.elapsed() > timeout {
            child.kill().ok();
            panic!("publisher did not finish within {timeout:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A subscriber of `T` on `name` with the shared QoS.
pub fn subscriber<T: core::fmt::Debug + Copy + ZeroCopySend + 'static>(
    node: &IpcNode,
    name: &str,
    qos: &qos::PubSub,
) -> Subscriber<ipc::Service, T, ()> {
    transport::pub_sub::<T>(node, name, qos)
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap()
}

/// Reads everything `sub` receives until `idle` passes without a sample; returns the samples
/// and the instant each arrived.
pub fn drain<T: core::fmt::Debug + Copy + ZeroCopySend>(
    sub: &Subscriber<ipc::Service, T, ()>,
    idle: Duration,
    until: impl Fn(usize) -> bool,
) -> Vec<(T, Instant)> {
    let mut out = Vec::new();
    let mut last = Instant::now();
    loop {
        match sub.receive().unwrap() {
            Some(s) => {
                out.push((*s, Instant::now()));
                last = Instant::now();
                if until(out.len()) {
                    return out;
                }
            }
            None if last.elapsed() > idle => return out,
            None => std::thread::sleep(Duration::from_micros(200)),
        }
    }
}

/// Panics if any service under `prefix` still exists (after cleaning up dead nodes).
pub fn assert_no_services(prefix: &str) {
    {
        let node = transport::node("gazecal-test-cleanup").unwrap();
        node.try_cleanup_dead_nodes();
    }
    let left = transport::services_with_prefix(prefix).unwrap();
    assert!(left.is_empty(), "services left behind: {left:?}");
}
