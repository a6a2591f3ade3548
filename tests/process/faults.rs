//! Real faults, real processes: the `gazecal` binary as service and publishers over iceoryx2
//! shared memory, a consumer in this process, and SIGKILL.
//!
//! - the service killed mid-session and restarted on the same store: every user's model is in
//!   the store within the documented loss window, serving resumes within a stated time with
//!   the resumed (not a cold) model, and the corrected gaze afterwards equals an uninterrupted
//!   run's on the same input within a tolerance: the per-frame difference at most 1° above
//!   the method's own spread (the uninterrupted run against one with another seed), and the
//!   error against the truth within 1° of the uninterrupted run's;
//! - each publisher killed mid-stream and restarted: the service and the other streams carry
//!   on, the restarted stream is served again, and no user loses their calibration.
//! - a service started (or restarted) in the middle of a turn learns who speaks from the
//!   context publisher's repeats within their interval, where without them it would label
//!   nobody until the turn ends;
//! - a consumer process frozen with SIGSTOP (subscribed, never reading): the service and a
//!   reading consumer carry on, every frame delivered (bounded buffers, oldest dropped for the
//!   frozen one).
//!
//! (Registered as a test of the `gazecal` package, which builds the binary for it; kept out of
//! `tests/tests/`, which the `gazecal-tests` package compiles without these dependencies;
//! not merged into `cli/tests/cli.rs`, as its tests kill processes and replay in real time.)

use gazecal_clients::consumer::{CorrectedStream, Wake};
use gazecal_ipc_types::{ServiceNames, CORRECTED_FLAG_CALIBRATED};
use gazecal_service::store::Store;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[path = "guard.rs"]
mod guard;
use guard::Guard;

const BIN: &str = env!("CARGO_BIN_EXE_gazecal");
/// Replay speed: a 36 s session in 18 s.
const SPEED: f64 = 2.0;
const SESSION_S: f64 = 36.0;
/// The service's default `[store] flush_interval_s`.
const FLUSH_S: f64 = 1.0;

fn unique_prefix(tag: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("gazecal-test/faults-{tag}-{}-{nanos}", std::process::id())
}

fn simulate(dir: &Path, seed: u64) -> PathBuf {
    simulate_for(dir, seed, SESSION_S)
}

/// A simulated meeting4 of `seconds`.
fn simulate_for(dir: &Path, seed: u64, seconds: f64) -> PathBuf {
    let path = dir.join(format!("meeting4-{seed}.jsonl"));
    let status = Command::new(BIN)
        .args(["--log", "warn", "simulate", "--scenario", "meeting4", "--seed"])
        .arg(seed.to_string())
        .args(["--duration", &seconds.to_string(), "-o"])
        .arg(&path)
        .status()
        .unwrap();
    assert!(status.success());
    path
}

/// `gazecal serve` on `prefix` with `store` (and the calibration seed `seed`, default 0),
/// once its last service (the params event) exists.
fn serve(prefix: &str, store: &Path, seed: Option<u64>) -> (Guard, Instant) {
    serve_with(
        prefix,
        store,
        &seed.map(|s| format!("seed = {s}\n")).unwrap_or_default(),
    )
}

/// [`serve`] with the configuration text `toml`.
fn serve_with(prefix: &str, store: &Path, toml: &str) -> (Guard, Instant) {
    let mut cmd = Command::new(BIN);
    cmd.args(["--log", "warn", "serve", "--prefix", prefix, "--store"])
        .arg(store);
    if !toml.is_empty() {
        let config = store.with_extension("toml");
        std::fs::write(&config, toml).unwrap();
        cmd.arg("--config").arg(config);
    }
    let child = cmd.spawn().unwrap();
    let mut guard = Guard(child);
    let names = ServiceNames::new(prefix).unwrap();
    let started = Instant::now();
    while !gazecal_clients::transport::exists(names.params(), iceoryx2::prelude::MessagingPattern::Event)
        .unwrap()
    {
        assert!(guard.alive(), "the service exited at start");
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the service did not come up"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    (guard, started)
}

const ROLES: [&str; 3] = ["estimator", "scene", "context"];

/// One publisher process of `role`, paced at [`SPEED`] from the shared `start_ns`; records
/// more than 100 ms late are skipped (what a restarted sensor does).
fn publish(role: &str, recording: &Path, prefix: &str, start_ns: u64) -> Guard {
    publish_at(role, recording, prefix, start_ns, SPEED)
}

/// [`publish`] at `speed`.
fn publish_at(role: &str, recording: &Path, prefix: &str, start_ns: u64, speed: f64) -> Guard {
    publish_with(role, recording, prefix, start_ns, speed, true)
}

/// [`publish_at`], skipping records more than 100 ms late only if `skip_late`.
fn publish_with(
    role: &str,
    recording: &Path,
    prefix: &str,
    start_ns: u64,
    speed: f64,
    skip_late: bool,
) -> Guard {
    let mut command = Command::new(BIN);
    command
        .args(["--log", "warn", "publish", "--role", role, "--recording"])
        .arg(recording)
        .args(["--prefix", prefix, "--speed", &speed.to_string()])
        .args(["--start-at-ns", &start_ns.to_string()]);
    if skip_late {
        command.args(["--skip-late-ms", "100"]);
    }
    Guard(command.spawn().unwrap())
}

/// The three publishers of `recording` at `speed`, due to start in 500 ms.
fn start_replay(recording: &Path, prefix: &str, speed: f64) -> (Vec<Guard>, u64) {
    start_replay_with(recording, prefix, speed, true)
}

/// [`start_replay`], skipping late records only if `skip_late` (a test that
/// counts what arrives needs every record sent, however loaded the machine).
fn start_replay_with(recording: &Path, prefix: &str, speed: f64, skip_late: bool) -> (Vec<Guard>, u64) {
    let start = gazecal_clients::clock::monotonic_ns() + 500_000_000;
    let publishers = ROLES
        .iter()
        .map(|r| publish_with(r, recording, prefix, start, speed, skip_late))
        .collect();
    (publishers, start)
}

/// Waits for every publisher to finish its replay successfully.
fn wait_all(publishers: &mut [Guard]) {
    for p in publishers {
        assert!(
            p.wait_exit(Duration::from_secs(60)).success(),
            "a publisher failed"
        );
    }
}

/// One corrected frame as this process received it.
#[derive(Debug, Clone, Copy)]
struct Got {
    t: f64,
    corrected: [f64; 2],
    calibrated: bool,
    generation: u64,
    at: Instant,
}

/// The corrected stream of a prefix, collected on a thread of its own.
struct Consumer {
    stop: Arc<AtomicBool>,
    handle: std::thread::JoinHandle<HashMap<String, Vec<Got>>>,
}

impl Consumer {
    /// Subscribes to the corrected stream of `prefix` (returns once subscribed).
    fn start(prefix: &str) -> Consumer {
        let stop = Arc::new(AtomicBool::new(false));
        let handle = consume(prefix, Arc::clone(&stop));
        Consumer { stop, handle }
    }

    /// Waits 300 ms for the last frames, then stops; every frame received, by user.
    fn finish(self) -> HashMap<String, Vec<Got>> {
        std::thread::sleep(Duration::from_millis(300));
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap()
    }
}

/// Collects the corrected stream of `prefix` on a thread until `stop`.
fn consume(prefix: &str, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<HashMap<String, Vec<Got>>> {
    let prefix = prefix.to_owned();
    let (ready, opened) = std::sync::mpsc::channel();
    let handle = std::thread::spawn(move || {
        // iceoryx2 ports are not Send: opened on the thread that reads them.
        let mut stream = CorrectedStream::open(&prefix, Wake::Blocking).unwrap();
        ready.send(()).unwrap();
        let mut got: HashMap<String, Vec<Got>> = HashMap::new();
        while !stop.load(Ordering::Relaxed) {
            if let Some(c) = stream.next(Duration::from_millis(50)).unwrap() {
                got.entry(c.user.to_string()).or_default().push(Got {
                    t: c.t,
                    corrected: c.corrected,
                    calibrated: c.flags & CORRECTED_FLAG_CALIBRATED != 0,
                    generation: c.params_generation,
                    at: Instant::now(),
                });
            }
        }
        got
    });
    opened.recv().expect("the consumer opened the corrected stream");
    handle
}

/// Angle between two gaze directions (yaw, pitch), degrees.
fn angle_deg(a: [f64; 2], b: [f64; 2]) -> f64 {
    let v = |g: [f64; 2]| [g[1].cos() * g[0].sin(), g[1].sin(), g[1].cos() * g[0].cos()];
    let (x, y) = (v(a), v(b));
    let dot: f64 = x.iter().zip(&y).map(|(p, q)| p * q).sum();
    dot.clamp(-1.0, 1.0).acos().to_degrees()
}

fn percentile(values: &mut [f64], p: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    values[((values.len() - 1) as f64 * p).round() as usize]
}

/// `b − a` in seconds, signed.
fn secs_between(a: Instant, b: Instant) -> f64 {
    match b.checked_duration_since(a) {
        Some(d) => d.as_secs_f64(),
        None => -a.duration_since(b).as_secs_f64(),
    }
}

/// The fault tests run one at a time: each starts four processes that replay in real time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn now_unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_millis() as u64
}

/// An uninterrupted run of `recording`; returns what the consumer received.
fn uninterrupted(recording: &Path, dir: &Path, seed: u64) -> HashMap<String, Vec<Got>> {
    let prefix = unique_prefix("plain");
    let (mut service, _) = serve(&prefix, &dir.join(format!("plain-{seed}.sqlite")), Some(seed));
    let consumer = Consumer::start(&prefix);
    let (mut publishers, _) = start_replay(recording, &prefix, SPEED);
    wait_all(&mut publishers);
    let got = consumer.finish();
    assert!(service.interrupt_and_wait().success());
    got
}

#[test]
fn a_killed_service_restarts_from_its_store_and_serves_as_if_uninterrupted() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), 11);
    let reference = uninterrupted(&recording, dir.path(), 0);
    assert_eq!(reference.len(), 4, "four users served");
    // The method's own spread: the same input calibrated with another seed.
    let other_seed = uninterrupted(&recording, dir.path(), 1);
    let truth = truth(&recording);

    let prefix = unique_prefix("kill");
    let store_path = dir.path().join("killed.sqlite");
    let (mut service, _) = serve(&prefix, &store_path, None);
    let consumer = Consumer::start(&prefix);
    let (mut publishers, _) = start_replay(&recording, &prefix, SPEED);

    // Kill the service at session time ≈ 20 s (10 s of wall time at speed 2).
    let kill_wall = Duration::from_millis(500) + Duration::from_secs_f64(20.0 / SPEED);
    std::thread::sleep(kill_wall);
    let kill_unix_ms = now_unix_ms();
    service.kill9();
    let killed_at = Instant::now();

    // 1. The store holds every user, written within the loss window before the kill.
    let stored: HashMap<String, (u64, Option<String>, u64)> = Store::open_read_only(&store_path)
        .unwrap()
        .list()
        .unwrap()
        .into_iter()
        .map(|u| (u.id.clone(), (u.generation, u.model, u.updated_unix_ms)))
        .collect();
    assert_eq!(stored.len(), 4, "every user is in the store: {stored:?}");
    for (user, (generation, model, updated)) in &stored {
        assert!(
            model.is_some() && *generation > 0,
            "{user} stored calibrated: {stored:?}"
        );
        let age_ms = kill_unix_ms.saturating_sub(*updated);
        assert!(
            age_ms as f64 <= (FLUSH_S + 1.0) * 1000.0,
            "{user}: last write {age_ms} ms before the kill; the window is {FLUSH_S} s (+1 s slack)"
        );
    }

    // 2. Restart on the same store while the publishers carry on.
    std::thread::sleep(Duration::from_millis(300));
    let (mut service, restarted) = serve(&prefix, &store_path, None);
    wait_all(&mut publishers);
    let got = consumer.finish();
    assert!(
        service.interrupt_and_wait().success(),
        "clean stop after the restart"
    );

    for (user, frames) in &got {
        let (stored_gen, ..) = stored[user];
        let before: Vec<&Got> = frames.iter().filter(|g| g.at < killed_at).collect();
        let after: Vec<&Got> = frames.iter().filter(|g| g.at > restarted).collect();
        // No model lost beyond the window: at speed 2 and one refit per session second,
        // a 1 s flush interval (+1 s slack) covers at most 4 refits.
        let last_gen = before.last().map_or(0, |g| g.generation);
        assert!(
            stored_gen + 4 >= last_gen,
            "{user}: stored generation {stored_gen}, served {last_gen} before the kill"
        );
        // Serving resumes within 3 s of the restart, with the resumed model.
        let first = after
            .first()
            .unwrap_or_else(|| panic!("{user}: nothing served after the restart"));
        let resumed_in = first.at.duration_since(restarted);
        assert!(
            resumed_in < Duration::from_secs(3),
            "{user}: first frame {resumed_in:?} after restart"
        );
        assert!(
            first.calibrated && first.generation >= stored_gen,
            "{user}: the first frame after the restart uses the stored model (generation {} ≥ {stored_gen}), not a cold start",
            first.generation
        );
        assert!(
            after.iter().all(|g| g.calibrated),
            "{user}: never uncalibrated after the restart"
        );
    }

    // 3. Afterwards, the corrected gaze equals the uninterrupted run's for the same frames,
    // within the method's own spread (the same run with another seed), and is as accurate.
    let t_restart = got
        .values()
        .filter_map(|f| f.iter().find(|g| g.at > restarted).map(|g| g.t))
        .fold(f64::NEG_INFINITY, f64::max);
    let (mut restart_diff, mut seed_diff, mut before_kill) = (Vec::new(), Vec::new(), Vec::new());
    let (mut err_restarted, mut err_reference, mut err_raw) = (Vec::new(), Vec::new(), Vec::new());
    for (user, frames) in &got {
        let index = |run: &HashMap<String, Vec<Got>>| -> HashMap<u64, Got> {
            run[user].iter().map(|g| (g.t.to_bits(), *g)).collect()
        };
        let (reference, other) = (index(&reference), index(&other_seed));
        for g in frames {
            let (Some(r), Some(o)) = (reference.get(&g.t.to_bits()), other.get(&g.t.to_bits())) else {
                continue;
            };
            if g.t > t_restart + 2.0 {
                restart_diff.push(angle_deg(g.corrected, r.corrected));
                seed_diff.push(angle_deg(o.corrected, r.corrected));
                if let Some((true_gaze, raw)) = truth.get(&(user.clone(), g.t.to_bits())) {
                    err_restarted.push(angle_deg(g.corrected, *true_gaze));
                    err_reference.push(angle_deg(r.corrected, *true_gaze));
                    err_raw.push(angle_deg(*raw, *true_gaze));
                }
            } else if g.at < killed_at && g.calibrated && r.calibrated {
                before_kill.push(angle_deg(g.corrected, r.corrected));
            }
        }
    }
    assert!(
        restart_diff.len() > 500,
        "{} matched frames after the restart",
        restart_diff.len()
    );
    let median = |v: &mut Vec<f64>| percentile(v, 0.5);
    let (d_restart, d_seed) = (median(&mut restart_diff), median(&mut seed_diff));
    let (e_restarted, e_reference, e_raw) = (
        median(&mut err_restarted),
        median(&mut err_reference),
        median(&mut err_raw),
    );
    eprintln!(
        "after the restart ({} frames): median difference to the uninterrupted run {d_restart:.2}°, \
         between seeds {d_seed:.2}°; median error vs truth: restarted {e_restarted:.2}°, \
         uninterrupted {e_reference:.2}°, raw {e_raw:.2}°",
        restart_diff.len()
    );
    // Same seed, same input: identical until the kill.
    assert!(
        median(&mut before_kill) < 1e-9,
        "the runs agree exactly before the kill"
    );
    assert!(
        d_restart <= d_seed + 1.0,
        "restarted vs uninterrupted {d_restart:.2}° exceeds the method's spread {d_seed:.2}° + 1°"
    );
    assert!(
        e_restarted <= e_reference + 1.0,
        "after the restart the error is {e_restarted:.2}° against {e_reference:.2}° uninterrupted"
    );
    assert!(
        e_restarted < e_raw - 1.0,
        "and clearly calibrated ({e_raw:.2}° raw)"
    );
}

/// Each gaze frame's true gaze and raw estimate by (user, t).
fn truth(recording: &Path) -> HashMap<(String, u64), ([f64; 2], [f64; 2])> {
    use gazecal_recording::{Record, RecordingReader};
    let mut raw = HashMap::new();
    let mut truth = HashMap::new();
    for record in RecordingReader::open(recording).unwrap() {
        match record.unwrap() {
            Record::Gaze { t, user, gaze, .. } => drop(raw.insert((user, t.to_bits()), gaze)),
            Record::Truth {
                t,
                user,
                gaze: Some(gaze),
                ..
            } => drop(truth.insert((user, t.to_bits()), gaze)),
            _ => {}
        }
    }
    truth
        .into_iter()
        .filter_map(|(key, g)| raw.get(&key).map(|r| (key, (g, *r))))
        .collect()
}

#[test]
fn killed_publishers_restart_and_the_service_carries_on() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), 12);
    let prefix = unique_prefix("pubkill");
    let store_path = dir.path().join("store.sqlite");
    let (mut service, _) = serve(&prefix, &store_path, None);
    let consumer = Consumer::start(&prefix);
    let (mut publishers, start) = start_replay(&recording, &prefix, SPEED);
    let t0 = Instant::now() + Duration::from_millis(500);

    // Kill and restart each publisher in turn: context at session 8 s, scene at 14 s,
    // estimator at 20 s; each restarted 1 s (wall) later with the original start instant.
    let mut gaps = Vec::new();
    for (index, session_t) in [(2usize, 8.0), (1, 14.0), (0, 20.0)] {
        let at = t0 + Duration::from_secs_f64(session_t / SPEED);
        std::thread::sleep(at.saturating_duration_since(Instant::now()));
        publishers[index].kill9();
        let killed = Instant::now();
        std::thread::sleep(Duration::from_secs(1));
        assert!(service.alive(), "the service survives a killed {}", ROLES[index]);
        publishers[index] = publish(ROLES[index], &recording, &prefix, start);
        gaps.push((ROLES[index], killed, Instant::now()));
    }
    wait_all(&mut publishers);
    let got = consumer.finish();
    assert!(service.interrupt_and_wait().success());
    assert_eq!(got.len(), 4);

    let (_, est_killed, est_restarted) = gaps[2];
    for (user, frames) in &got {
        // The estimator's restart: frames flow again within 2 s, calibrated, and the user's
        // model generation does not go back (nothing was reset).
        let before = frames.iter().rfind(|g| g.at < est_killed).unwrap();
        let after = frames
            .iter()
            .find(|g| g.at > est_restarted)
            .unwrap_or_else(|| panic!("{user}: no frame after the estimator restarted"));
        assert!(
            after.at.duration_since(est_restarted) < Duration::from_secs(2),
            "{user}"
        );
        assert!(
            after.calibrated && after.generation >= before.generation,
            "{user}"
        );
        // While the estimator was down nothing arrived; before and after, frames kept coming
        // through the other publishers' restarts (no gap over 1 s of wall time outside it).
        for w in frames.windows(2) {
            // A gap that overlaps the estimator's downtime is the downtime itself.
            let inside = w[1].at >= est_killed && w[0].at <= est_restarted + Duration::from_secs(2);
            let gap = w[1].at.duration_since(w[0].at);
            let since: Vec<String> = gaps
                .iter()
                .map(|(role, killed, _)| format!("{role} kill {:+.2}s", secs_between(*killed, w[0].at)))
                .collect();
            assert!(
                inside || gap < Duration::from_secs(1),
                "{user}: a {gap:?} gap in the stream at t = {:.2} ({})",
                w[0].t,
                since.join(", ")
            );
        }
        // The session goes on to the end.
        assert!(
            frames.last().unwrap().t > SESSION_S - 2.0,
            "{user}: served to the end"
        );
    }
    // Every user stays in the store, calibrated.
    let users = Store::open_read_only(&store_path).unwrap().list().unwrap();
    assert_eq!(users.len(), 4);
    assert!(users.iter().all(|u| u.model.is_some()));
}

#[test]
fn a_consumer_that_stops_reading_never_stalls_the_service() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), 13);
    let expected = gazecal_recording::RecordingReader::open(&recording)
        .unwrap()
        .filter(|r| matches!(r, Ok(gazecal_recording::Record::Gaze { .. })))
        .count();
    let prefix = unique_prefix("stall");
    let (mut service, _) = serve(&prefix, &dir.path().join("store.sqlite"), None);
    // A real consumer process (`gazecal watch`), frozen with SIGSTOP: it holds its
    // subscriptions (corrected gaze, parameters) and never reads again.
    let mut frozen = Guard(
        Command::new(BIN)
            .args(["--log", "warn", "watch", "--prefix", &prefix])
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_millis(500));
    assert!(frozen.alive(), "gazecal watch started");
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(frozen.0.id() as i32, libc::SIGSTOP) };

    let consumer = Consumer::start(&prefix);
    // Every record sent, late or not: the count below is exact (in CI a
    // publisher once skipped 3 frames as more than 100 ms late).
    let (mut publishers, _) = start_replay_with(&recording, &prefix, SPEED, false);
    wait_all(&mut publishers);
    let got = consumer.finish();
    assert!(service.alive(), "the service is alive");
    assert!(service.interrupt_and_wait().success(), "and stops cleanly");
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(frozen.0.id() as i32, libc::SIGCONT) };

    // The reading consumer got every frame, without a stall, although the frozen one's
    // buffers overflowed many times (a 256-frame buffer against 4 × 30 Hz × 36 s).
    let received: usize = got.values().map(Vec::len).sum();
    assert_eq!(received, expected, "every frame reached the reading consumer");
    for (user, frames) in &got {
        for w in frames.windows(2) {
            let gap = w[1].at.duration_since(w[0].at);
            assert!(
                gap < Duration::from_millis(750),
                "{user}: a {gap:?} stall at t = {:.2}",
                w[0].t
            );
        }
    }
}

#[test]
fn a_returning_user_resumes_from_the_stored_model() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let first = simulate_for(dir.path(), 14, 20.0);
    // The same people 40 s later (another meeting of the same group).
    let second = dir.path().join("later.jsonl");
    {
        use gazecal_recording::{RecordingReader, RecordingWriter};
        let reader = RecordingReader::open(&first).unwrap();
        let mut writer = RecordingWriter::create(&second).unwrap();
        writer.write_header(reader.header()).unwrap();
        for record in reader {
            let mut record = record.unwrap();
            *record.t_mut() += 40.0;
            writer.write(&record).unwrap();
        }
        writer.finish().unwrap();
    }
    let prefix = unique_prefix("return");
    let store_path = dir.path().join("store.sqlite");
    let (mut service, _) = serve_with(&prefix, &store_path, "idle_timeout_s = 1.0\n");
    let consumer = Consumer::start(&prefix);
    let replay = |recording: &Path| wait_all(&mut start_replay(recording, &prefix, 4.0).0);
    replay(&first);
    // Everyone leaves: after the idle timeout they are expired, written and freed.
    std::thread::sleep(Duration::from_millis(2500));
    let mut control = gazecal_clients::control::ControlClient::connect(&prefix)
        .unwrap()
        .unwrap();
    let served = control
        .ask(
            gazecal_ipc_types::ControlRequest::new(gazecal_ipc_types::ControlOp::ListUsers),
            Duration::from_secs(5),
        )
        .unwrap();
    assert_eq!(served.total, 0, "every user expired");
    let stored: HashMap<String, u64> = Store::open_read_only(&store_path)
        .unwrap()
        .list()
        .unwrap()
        .into_iter()
        .filter(|u| u.model.is_some())
        .map(|u| (u.id, u.generation))
        .collect();
    // (In 20 s the one who speaks most may not have enough labels yet.)
    assert!(stored.len() >= 3, "the users parked calibrated: {stored:?}");

    replay(&second);
    let got = consumer.finish();
    assert!(service.interrupt_and_wait().success());
    for (user, generation) in &stored {
        let back: Vec<&Got> = got[user].iter().filter(|g| g.t >= 40.0).collect();
        let first_back = back
            .first()
            .unwrap_or_else(|| panic!("{user} not served on return"));
        assert!(
            first_back.calibrated && first_back.generation >= *generation,
            "{user}: first frame back calibrated with the stored generation {generation} (got {}, calibrated {})",
            first_back.generation,
            first_back.calibrated
        );
        assert!(
            back.last().unwrap().generation > *generation,
            "{user} keeps learning after the return"
        );
    }
}

/// A conversation the service joins late: "anna" speaks from t = 0.2 s to the end (`seconds`),
/// "ben" and "carl" look at her with a known bias (4° yaw, −2° pitch) at 30 Hz; the three are
/// person targets, re-sent every 0.1 s.
fn long_turn(path: &Path, seconds: f64) {
    use gazecal_engine::geometry::target_direction;
    use gazecal_recording::{Header, Record, RecordingWriter, TargetKind};
    use nalgebra::{Point3, UnitQuaternion};
    let people = [
        ("anna", [0.0, 1.2, 2.0]),
        ("ben", [-0.6, 1.2, 0.0]),
        ("carl", [0.6, 1.2, 0.0]),
    ];
    let mut w = RecordingWriter::create(path).unwrap();
    w.write_header(&Header::new("long-turn")).unwrap();
    let frames = (seconds * 30.0) as usize;
    for k in 0..frames {
        let t = k as f64 / 30.0;
        if k % 3 == 0 {
            for (id, pos) in people {
                w.write(&Record::Target {
                    t,
                    id: id.into(),
                    kind: TargetKind::Person,
                    pos,
                })
                .unwrap();
            }
        }
        if k == 6 {
            w.write(&Record::Speech {
                t,
                id: "anna".into(),
                speaking: true,
            })
            .unwrap();
        }
        for (user, eye) in &people[1..] {
            let to_anna = target_direction(
                &Point3::from(*eye),
                &UnitQuaternion::identity(),
                &Point3::from(people[0].1),
            )
            .unwrap();
            let wobble = 0.02 * (k as f64 * 0.7).sin();
            w.write(&Record::Gaze {
                t,
                user: (*user).into(),
                eye: *eye,
                head_rot: [1.0, 0.0, 0.0, 0.0],
                gaze: [
                    to_anna.x + 4f64.to_radians() + wobble,
                    to_anna.y - 2f64.to_radians() - wobble,
                ],
                head: [0.0, 0.0],
                blink: false,
            })
            .unwrap();
        }
    }
    w.finish().unwrap();
}

/// Calibration samples of each listener the service serves now (control op `ListUsers`).
fn sample_counts(prefix: &str) -> HashMap<String, u32> {
    let mut control = gazecal_clients::control::ControlClient::connect(prefix)
        .unwrap()
        .expect("the service's control API");
    let r = control
        .ask(
            gazecal_ipc_types::ControlRequest::new(gazecal_ipc_types::ControlOp::ListUsers),
            Duration::from_secs(5),
        )
        .unwrap();
    (0..r.count as usize)
        .map(|i| (r.users[i].to_string(), r.sample_counts[i]))
        .collect()
}

#[test]
fn a_service_started_mid_turn_learns_who_speaks_from_the_repeats() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("long-turn.jsonl");
    const SESSION: f64 = 9.0;
    /// The service starts this long after the turn began, and is asked this long after.
    const LATE_S: f64 = 2.0;
    const ASK_AFTER_S: f64 = 3.0;
    long_turn(&recording, SESSION);
    let mut counts = Vec::new();
    for repeat_ms in ["1000", "0"] {
        let prefix = unique_prefix(&format!("midturn{repeat_ms}"));
        let start = gazecal_clients::clock::monotonic_ns() + 300_000_000;
        let mut publishers: Vec<Guard> = ROLES
            .iter()
            .map(|role| {
                let child = Command::new(BIN)
                    .args(["--log", "warn", "publish", "--role", role, "--recording"])
                    .arg(&recording)
                    .args(["--prefix", &prefix, "--speed", "1"])
                    .args(["--start-at-ns", &start.to_string()])
                    .args(["--repeat-speakers-ms", repeat_ms])
                    .spawn()
                    .unwrap();
                Guard(child)
            })
            .collect();
        // The start of the turn (t = 0.2 s) is sent before anyone listens.
        std::thread::sleep(Duration::from_secs_f64(0.3 + 0.2 + LATE_S));
        let store = dir.path().join(format!("store-{repeat_ms}.sqlite"));
        let (mut service, _) = serve(&prefix, &store, None);
        std::thread::sleep(Duration::from_secs_f64(ASK_AFTER_S));
        let now = sample_counts(&prefix);
        wait_all(&mut publishers);
        assert!(service.interrupt_and_wait().success());
        counts.push(now);
    }
    let (with, without) = (&counts[0], &counts[1]);
    println!("samples {ASK_AFTER_S} s after a start {LATE_S} s into the turn: with repeats {with:?}, without {without:?}");
    for listener in ["ben", "carl"] {
        // Calibrated (a refit on at least nmin = 10 labels) within 3 s; 41
        // labels each when measured.
        assert!(
            with.get(listener).copied().unwrap_or(0) >= 10,
            "{listener} labelled by the conversation prior with repeats: {with:?}"
        );
        assert_eq!(
            without.get(listener).copied().unwrap_or(0),
            0,
            "without repeats nobody is known to speak until the turn ends: {without:?}"
        );
    }
}
