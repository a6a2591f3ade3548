//! The live subcommands of the `gazecal` binary end to end: `config default | config check -`,
//! `gazecal demo` (short), and `gazecal replay` into a `gazecal serve` child with a consumer
//! here. Every process is the `gazecal` binary itself; prefixes are unique per test.

use gazecal_clients::consumer::{CorrectedStream, Wake};
use gazecal_recording::{Record, RecordingReader};
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_gazecal");

fn unique_prefix(tag: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("gazecal-test/cli-{tag}-{}-{nanos}", std::process::id())
}

#[path = "../../tests/process/guard.rs"]
mod guard;
use guard::Guard;

fn event_exists(name: &str) -> bool {
    use iceoryx2::prelude::*;
    let Ok(name) = ServiceName::new(name) else {
        return false;
    };
    <ipc::Service as iceoryx2::service::Service>::does_exist(
        &name,
        &Config::default(),
        MessagingPattern::Event,
    )
    .unwrap_or(false)
}

#[test]
fn config_default_round_trips_through_config_check() {
    let out = Command::new(BIN).args(["config", "default"]).output().unwrap();
    assert!(out.status.success());
    let mut check = Command::new(BIN)
        .args(["config", "check", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    check.stdin.take().unwrap().write_all(&out.stdout).unwrap();
    let checked = check.wait_with_output().unwrap();
    assert!(
        checked.status.success(),
        "{}",
        String::from_utf8_lossy(&checked.stderr)
    );
    assert!(String::from_utf8_lossy(&checked.stdout).contains("ok"));

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "capacity = 0\n").unwrap();
    let out = Command::new(BIN)
        .arg("config")
        .arg("check")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml") && err.contains("capacity"), "{err}");
}

#[test]
fn a_short_live_demo_runs_to_completion_with_a_summary() {
    let out = Command::new(BIN)
        .args(["demo", "--seconds", "8"])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "demo failed\nstdout:\n{stdout}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("calibrated error"), "{stdout}");
    assert!(stdout.contains("estimator publish → receipt here"), "{stdout}");
    for user in ["p1", "p2", "p3", "p4"] {
        assert!(stdout.contains(user), "user {user} in the table: {stdout}");
    }
}

fn gaze_frames(path: &Path) -> usize {
    RecordingReader::open(path)
        .unwrap()
        .filter(|r| matches!(r, Ok(Record::Gaze { .. })))
        .count()
}

#[test]
fn replay_into_serve_delivers_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("m.jsonl");
    let status = Command::new(BIN)
        .args([
            "--log",
            "warn",
            "simulate",
            "--scenario",
            "meeting4",
            "--duration",
            "4",
            "-o",
        ])
        .arg(&recording)
        .status()
        .unwrap();
    assert!(status.success());
    let expected = gaze_frames(&recording);
    assert!(expected > 300);

    let prefix = unique_prefix("replay");
    let mut service = Guard(
        Command::new(BIN)
            .args(["--log", "warn", "serve", "--no-store", "--prefix", &prefix])
            .spawn()
            .unwrap(),
    );
    let params = gazecal_ipc_types::ServiceNames::new(&prefix)
        .unwrap()
        .params()
        .to_owned();
    let started = Instant::now();
    while !event_exists(&params) {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "service did not come up"
        );
        assert!(service.0.try_wait().unwrap().is_none(), "service exited");
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut stream = CorrectedStream::open(
        &prefix,
        Wake::Hybrid {
            spin: Duration::from_micros(200),
        },
    )
    .unwrap();
    let mut replay = Guard(
        Command::new(BIN)
            .args(["--log", "warn", "replay"])
            .arg(&recording)
            .args(["--speed", "2", "--prefix", &prefix])
            .spawn()
            .unwrap(),
    );
    let mut received = std::collections::HashSet::new();
    let (mut done, mut quiet) = (None, Instant::now());
    let started = Instant::now();
    loop {
        if let Some(s) = stream.next(Duration::from_millis(20)).unwrap() {
            received.insert((s.user.to_string(), s.t.to_bits()));
            quiet = Instant::now();
        }
        if done.is_none() {
            done = replay.0.try_wait().unwrap();
        }
        if done.is_some() && quiet.elapsed() > Duration::from_secs(1) {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "replay did not finish"
        );
    }
    assert!(done.unwrap().success(), "gazecal replay exits 0");
    assert_eq!(
        received.len(),
        expected,
        "every gaze frame was served and received"
    );
    assert!(service.interrupt_and_wait().success(), "serve exits 0 on SIGINT");
}

#[test]
fn watch_shows_the_services_refusals_by_reason() {
    use gazecal_clients::transport;
    use gazecal_ipc_types::{qos, GazeFrame, Id, ServiceNames};
    use iceoryx2::port::update_connections::UpdateConnections;
    use iceoryx2::prelude::PortFactory;

    let prefix = unique_prefix("watch");
    let names = ServiceNames::new(&prefix).unwrap();
    let mut service = Guard(
        Command::new(BIN)
            .args(["--log", "error", "serve", "--prefix", &prefix])
            .spawn()
            .unwrap(),
    );
    let node = transport::node("cli-watch-test").unwrap();
    let gaze = transport::pub_sub::<GazeFrame>(&node, names.gaze(), &qos::GAZE).unwrap();
    let started = Instant::now();
    while gaze.dynamic_config().number_of_subscribers() < 1 || !event_exists(names.params()) {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "service did not come up"
        );
        assert!(service.0.try_wait().unwrap().is_none(), "service exited");
        std::thread::sleep(Duration::from_millis(20));
    }
    let publisher = gaze.publisher_builder().create().unwrap();
    publisher.update_connections().unwrap();
    let notifier = transport::event(&node, names.gaze())
        .unwrap()
        .notifier_builder()
        .create()
        .unwrap();
    let mut watch = Guard(
        Command::new(BIN)
            .args(["--log", "error", "watch", "--prefix", &prefix])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    );

    let good = |k: u64| GazeFrame {
        t: k as f64 / 30.0,
        source_timestamp_ns: 0,
        sequence: k + 1,
        user: Id::new("w1").unwrap(),
        eye: [0.0, 1.2, 0.0],
        head_rot: [1.0, 0.0, 0.0, 0.0],
        gaze: [0.1, -0.05],
        head: [0.0, 0.0],
        flags: 0,
        reserved: 0,
    };
    let mut bad_id = [0u8; 32];
    bad_id[..3].copy_from_slice(b"w\n2");
    for frame in [
        good(0),
        good(1),
        good(1), // a duplicate
        GazeFrame {
            gaze: [f64::NAN, 0.0],
            ..good(2)
        },
        GazeFrame {
            eye: [f64::INFINITY, 0.0, 0.0],
            ..good(2)
        },
        GazeFrame {
            user: Id::from_bytes(bad_id),
            ..good(2)
        },
        good(2),
    ] {
        publisher.send_copy(frame).unwrap();
        notifier.notify().unwrap();
    }
    // watch asks for the counters every second
    std::thread::sleep(Duration::from_millis(2500));
    assert!(watch.interrupt_and_wait().success(), "watch exits 0 on SIGINT");
    let mut out = String::new();
    use std::io::Read;
    watch.0.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    let last = out
        .lines()
        .rfind(|l| l.starts_with("input: "))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        last.ends_with(" samples received, 4 refused: non_finite 2, bad_id 1, duplicate 1"),
        "{last}"
    );
    assert!(service.interrupt_and_wait().success(), "serve exits 0 on SIGINT");
}
