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

/// `gazecal serve --prefix prefix` with `args` (and `--no-store` unless they name a store),
/// once its last service (the params event) exists.
fn serve(prefix: &str, args: &[&str]) -> Guard {
    let store = if args.contains(&"--store") {
        &[][..]
    } else {
        &["--no-store"][..]
    };
    let mut service = Guard(
        Command::new(BIN)
            .args(["--log", "warn", "serve", "--prefix", prefix])
            .args(store)
            .args(args)
            .spawn()
            .unwrap(),
    );
    let params = gazecal_ipc_types::ServiceNames::new(prefix)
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
    service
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
    let mut service = serve(&prefix, &[]);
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

/// `gazecal users --store STORE --prefix PREFIX ARGS…`: status, stdout, stderr.
fn users(store: &Path, prefix: &str, args: &[&str]) -> (std::process::ExitStatus, String, String) {
    let store = store.to_str().unwrap();
    let mut all = vec!["users", "--prefix", prefix, "--store", store];
    all.extend_from_slice(args);
    gazecal(&all)
}

/// `gazecal --log warn ARGS…`: exit status, stdout, stderr.
fn gazecal(args: &[&str]) -> (std::process::ExitStatus, String, String) {
    let out = Command::new(BIN)
        .args(["--log", "warn"])
        .args(args)
        .output()
        .unwrap();
    let text = |b: Vec<u8>| String::from_utf8(b).unwrap();
    (out.status, text(out.stdout), text(out.stderr))
}

/// `gazecal users … ARGS` that must succeed, its stdout parsed as JSON.
fn users_json(store: &Path, prefix: &str, args: &[&str]) -> serde_json::Value {
    let (status, stdout, stderr) = users(store, prefix, args);
    assert!(status.success(), "users {args:?}: {stderr}");
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("users {args:?}: {e}: {stdout}"))
}

/// `gazecal users` on what a session stored: `list` (also while the
/// service runs) and `export` read it; `force`, `refit-policy` and
/// `clear-settings` change a stored user's settings in the file while no
/// service runs, and through the service while one does (the user not
/// served: it changes their stored calibration); `delete` forgets a user;
/// a user not stored is refused and nothing changes.
#[test]
fn users_reads_and_changes_the_store_with_or_without_a_service() {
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
            "20",
            "-o",
        ])
        .arg(&recording)
        .status()
        .unwrap();
    assert!(status.success());
    let store = dir.path().join("store.sqlite");
    let prefix = unique_prefix("users");
    let mut service = serve(&prefix, &["--store", store.to_str().unwrap()]);
    let status = Command::new(BIN)
        .args(["--log", "warn", "replay"])
        .arg(&recording)
        .args(["--speed", "0", "--prefix", &prefix])
        .status()
        .unwrap();
    assert!(status.success());
    // Every user with samples is written at the service's next flush.
    let ids = |list: &serde_json::Value| -> Vec<String> {
        let users = list["users"].as_array().unwrap();
        users
            .iter()
            .map(|u| u["id"].as_str().unwrap().to_owned())
            .collect()
    };
    let started = Instant::now();
    while ids(&users_json(&store, &prefix, &["list", "--json"])) != ["p1", "p2", "p3", "p4"] {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the session was not stored"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(service.interrupt_and_wait().success());
    let export = |id: &str| users_json(&store, &prefix, &["export", id]);
    let before = export("p1");
    assert!(before["settings"].is_null(), "{}", before["settings"]);

    // No service: the file itself.
    let (status, stdout, stderr) = users(&store, &prefix, &["force", "p1", "lin_gaze"]);
    assert!(status.success(), "{stderr}");
    assert!(stdout.contains("no service was running"), "{stdout}");
    let (status, _, stderr) = users(
        &store,
        &prefix,
        &[
            "refit-policy",
            "p2",
            "--every-samples",
            "5",
            "--every-seconds",
            "0",
        ],
    );
    assert!(status.success(), "{stderr}");
    let p1 = export("p1");
    assert_eq!(
        p1["settings"],
        serde_json::json!({"model": {"fixed": "lin_gaze"}, "refit": null})
    );
    assert_eq!(
        (&p1["samples"], &p1["fit"], &p1["generation"]),
        (&before["samples"], &before["fit"], &before["generation"]),
        "only the settings changed"
    );
    assert_eq!(
        export("p2")["settings"],
        serde_json::json!({"model": null, "refit": {"every_samples": 5, "every_seconds": null}})
    );
    let (status, _, stderr) = users(&store, &prefix, &["force", "nobody", "cst"]);
    assert!(!status.success());
    assert!(stderr.contains("no user \"nobody\""), "{stderr}");
    assert_eq!(export("p1"), p1, "a refused change changes nothing");

    // A service runs (and serves nobody): through it.
    let mut service = serve(&prefix, &["--store", store.to_str().unwrap()]);
    let (status, stdout, stderr) = users(&store, &prefix, &["clear-settings", "p1"]);
    assert!(status.success(), "{stderr}");
    assert!(stdout.contains("through the running service"), "{stdout}");
    let (status, stdout, stderr) = users(&store, &prefix, &["force", "p3", "cst"]);
    assert!(status.success(), "{stderr}");
    assert!(stdout.contains("through the running service"), "{stdout}");
    let (status, _, stderr) = users(&store, &prefix, &["force", "nobody", "cst"]);
    assert!(!status.success());
    assert!(
        stderr.contains("neither serves nor keeps a user \"nobody\""),
        "{stderr}"
    );
    let (status, _, stderr) = users(&store, &prefix, &["delete", "p4"]);
    assert!(status.success(), "{stderr}");
    assert!(service.interrupt_and_wait().success());

    assert!(export("p1")["settings"].is_null(), "cleared");
    assert_eq!(
        export("p3")["settings"]["model"],
        serde_json::json!({"fixed": "cst"})
    );
    assert_eq!(export("p2")["settings"]["refit"]["every_samples"], 5, "untouched");
    assert_eq!(
        ids(&users_json(&store, &prefix, &["list", "--json"])),
        ["p1", "p2", "p3"]
    );
}

/// `gazecal control …` against `prefix`: exit status, stdout, stderr.
fn control(prefix: &str, args: &[&str]) -> (std::process::ExitStatus, String, String) {
    let mut all = vec!["control", "--prefix", prefix];
    all.extend_from_slice(args);
    gazecal(&all)
}

/// `gazecal control … --json` that must succeed, parsed.
fn control_json(prefix: &str, args: &[&str]) -> serde_json::Value {
    let mut args = args.to_vec();
    args.push("--json");
    let (status, stdout, stderr) = control(prefix, &args);
    assert!(status.success(), "control {args:?}: {stderr}");
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("control {args:?}: {e}: {stdout}"))
}

#[test]
fn control_reads_and_changes_a_running_service() {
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
            "60",
            "-o",
        ])
        .arg(&recording)
        .status()
        .unwrap();
    assert!(status.success());
    let frames = gaze_frames(&recording) as u64;

    let prefix = unique_prefix("control");
    // Users stay served through the waits below (30 s by default).
    let config = dir.path().join("gazecal.toml");
    std::fs::write(&config, "idle_timeout_s = 600.0\n").unwrap();
    let config = config.to_str().unwrap();
    let mut service = serve(&prefix, &["--config", config]);
    let mut replay = Guard(
        Command::new(BIN)
            .args(["--log", "warn", "replay"])
            .arg(&recording)
            .args(["--speed", "10", "--prefix", &prefix])
            .spawn()
            .unwrap(),
    );
    // As soon as p1 is served, its model is fixed: every fit of p1 uses it
    // (the calibration thread does the request once p1's first frame has
    // passed its alignment). On this recording the automatic choice takes
    // cst; `services/tests/live/control_before_first_frame.rs` shows that only
    // the force explains another model.
    let started = Instant::now();
    loop {
        let list = control_json(&prefix, &["list"]);
        if list["users"].as_array().unwrap().iter().any(|u| u["id"] == "p1") {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "p1 never joined: {list}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let (status, stdout, stderr) = control(&prefix, &["force", "p1", "lin_gaze"]);
    assert!(status.success(), "{stderr}");
    assert!(stdout.contains("\"p1\": model fixed to lin_gaze"), "{stdout}");
    assert!(replay.0.wait().unwrap().success(), "gazecal replay exits 0");
    // The calibration thread runs at SCHED_IDLE: on a busy machine it may
    // still be working through the replay's frames (in order), so what it
    // publishes is waited for, never assumed done.
    let settled = |what: &str, done: &dyn Fn(&serde_json::Value) -> bool| -> serde_json::Value {
        let started = Instant::now();
        loop {
            let p1 = control_json(&prefix, &["get", "p1"]);
            if done(&p1) {
                return p1;
            }
            assert!(started.elapsed() < Duration::from_secs(60), "{what}: {p1}");
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    // A fit on frames sent before the force may still be automatic; every
    // later one uses the forced model.
    let p1 = settled("p1 was never fitted with the forced model", &|p| {
        p["model"] == "lin_gaze"
    });
    assert!(p1["sample_count"].as_u64().unwrap() > 0, "{p1}");
    assert!(p1["generation"].as_u64().unwrap() >= 1, "{p1}");
    // Every frame of p1 was sent (no --skip-late-ms) and admitted.
    let p1_frames = RecordingReader::open(&recording)
        .unwrap()
        .filter(|r| matches!(r, Ok(Record::Gaze { user, .. }) if user == "p1"))
        .count();
    let p1 = settled("p1's frames are all counted", &|p| {
        p["frames_admitted"] == p1_frames as u64
    });
    let refused = p1["refused"].as_object().unwrap();
    assert!(
        refused.contains_key("duplicate") && refused.values().all(|n| n == 0),
        "{p1}"
    );
    let t_fit = p1["t_fit"].as_f64().unwrap();
    assert!(t_fit > 0.0 && t_fit <= 60.0, "fitted within the session: {p1}");
    let rows = p1["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    // lin_gaze: no head terms.
    for row in rows {
        let row: Vec<f64> = row
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(row.len(), 5);
        assert_eq!((row[2], row[3]), (0.0, 0.0), "{p1}");
    }
    let list = control_json(&prefix, &["list"]);
    let users = list["users"].as_array().unwrap();
    let ids: Vec<&str> = users.iter().map(|u| u["id"].as_str().unwrap()).collect();
    assert_eq!(ids, ["p1", "p2", "p3", "p4"], "{list}");
    assert_eq!(users[0]["model"], "lin_gaze", "{list}");

    let stats = control_json(&prefix, &["stats"]);
    assert!(stats["received"].as_u64().unwrap() >= frames, "{stats}");
    assert_eq!(stats["users"], 4);
    let refused = stats["refused"].as_object().unwrap();
    assert!(
        refused.contains_key("too_old") && refused.values().all(|n| n == 0),
        "{stats}"
    );
    // The work counters: nobody subscribes to the corrected stream here, so
    // every frame was served uncorrected; p1's fits are among the refits;
    // nothing was dropped and no store was used.
    // The calibration thread's counters are copied as it works through its
    // backlog (at SCHED_IDLE): waited for, as its parameters are above.
    let started = Instant::now();
    let stats = loop {
        let stats = control_json(&prefix, &["stats"]);
        if stats["counters"]["refits"].as_u64() >= p1["generation"].as_u64() {
            break stats;
        }
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "fewer refits than p1's generation: {stats} {p1}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let counters = stats["counters"].as_object().unwrap();
    let count = |name: &str| {
        counters[name]
            .as_u64()
            .unwrap_or_else(|| panic!("{name}: {stats}"))
    };
    assert_eq!(counters.len(), gazecal_ipc_types::Counter::ALL.len(), "{stats}");
    assert_eq!(count("published") + count("unwatched"), frames, "{stats}");
    for name in [
        "to_calibration_dropped",
        "from_calibration_dropped",
        "alignment_full",
        "out_of_order",
        "store_commits",
        "store_failures",
    ] {
        assert_eq!(count(name), 0, "{name}: {stats}");
    }

    let (status, stdout, stderr) = control(&prefix, &["reset", "p1"]);
    assert!(status.success(), "{stderr}");
    assert!(stdout.starts_with("reset \"p1\""), "{stdout}");
    // After its queued frames, the calibration thread resets p1 and hands
    // the identity back (p1 had a fit: this state comes only from the reset).
    let p1 = settled("p1 was never reset", &|p| p["model"].is_null());
    assert_eq!(p1["sample_count"], 0, "{p1}");
    assert_eq!(p1["t_fit"], 0.0, "{p1}");
    assert_eq!(
        p1["rows"],
        serde_json::json!([[1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.0]])
    );

    // The force is undone (its effect: `services/tests/live/settings_persist.rs`).
    let (status, stdout, stderr) = control(&prefix, &["clear-settings", "p1"]);
    assert!(status.success(), "{stderr}");
    assert!(
        stdout.starts_with("\"p1\": model choice and refit policy follow the configuration"),
        "{stdout}"
    );

    // A reset needs a served user; a setting also reaches one kept in the
    // store (`services/tests/live/settings_away.rs`), and nobody is kept.
    for (args, says) in [
        (["reset", "nobody"], "serves no user \"nobody\""),
        (
            ["clear-settings", "nobody"],
            "neither serves nor keeps a user \"nobody\"",
        ),
    ] {
        let (status, _, stderr) = control(&prefix, &args);
        assert!(!status.success());
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
    let (status, _, stderr) = control(&prefix, &["clear-settings"]);
    assert_eq!(status.code(), Some(2), "an id or --all is required: {stderr}");
    let (status, _, stderr) = control(&prefix, &["force", "p2", "bogus"]);
    assert_eq!(status.code(), Some(2), "a usage error: {stderr}");
    assert!(stderr.contains("lin_head_gaze_reg, or auto"), "{stderr}");

    assert!(service.interrupt_and_wait().success(), "serve exits 0 on SIGINT");
    let (status, _, stderr) = control(&prefix, &["list"]);
    assert!(!status.success());
    assert!(stderr.contains("no service is running"), "{stderr}");
}

#[path = "../../clients/tests/common/control_server.rs"]
mod control_server;

/// A stand-in control server on `prefix` that answers the first `busy` requests `Busy` and
/// the rest `Ok`, until `stop`; the requests it got.
fn busy_server(
    prefix: &str,
    busy: usize,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<Vec<gazecal_ipc_types::ControlRequest>> {
    use gazecal_ipc_types::Status;
    control_server::stand_in(prefix, stop, move |n| {
        Some(if n <= busy { Status::Busy } else { Status::Ok })
    })
}

#[test]
fn control_asks_a_busy_service_again_within_its_timeout() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    // Busy twice, then done: the write succeeds after three requests.
    let prefix = unique_prefix("control-busy");
    let stop = Arc::new(AtomicBool::new(false));
    let server = busy_server(&prefix, 2, stop.clone());
    let (status, stdout, stderr) = control(&prefix, &["reset", "p1"]);
    stop.store(true, Ordering::Relaxed);
    assert!(status.success(), "{stderr}");
    assert!(stdout.starts_with("reset \"p1\""), "{stdout}");
    // Two busy answers, then done; each busy answer asked anew (a fresh
    // request id). A loaded machine may add copies of a request (the same
    // id) when an answer is slow.
    let seen = server.join().unwrap();
    let ids: std::collections::BTreeSet<u64> = seen.iter().map(|r| r.request_id).collect();
    assert!(seen.len() >= 3 && ids.len() >= 2, "{seen:?}");

    // Busy for good: it gives up at the timeout and says nothing changed.
    let prefix = unique_prefix("control-busy-for-good");
    let stop = Arc::new(AtomicBool::new(false));
    let server = busy_server(&prefix, usize::MAX, stop.clone());
    let (status, _, stderr) = control(&prefix, &["--timeout", "0.5", "reset", "p1"]);
    stop.store(true, Ordering::Relaxed);
    assert!(!status.success());
    assert!(
        stderr.contains("stayed busy") && stderr.contains("nothing changed"),
        "{stderr}"
    );
    assert!(server.join().unwrap().len() >= 2, "asked again before giving up");
}
