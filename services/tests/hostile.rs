//! Hostile input through the real service process over real shared memory.
//!
//! 1. While the three publisher processes replay a simulated meeting into the
//!    service (ordered serving), this test process publishes every kind of
//!    bad sample on every input stream — non-finite and out-of-range numbers,
//!    unnormalised quaternions, malformed ids, unknown codes, times far in
//!    the past or future, duplicated frames, a user beyond capacity. Every
//!    refusal reason's counter (control op `Stats`) must equal the number
//!    sent, the honest replay must be refused nothing, and the served
//!    corrections must still equal `gazecal eval --mode online` on the
//!    recording frame for frame — so no bad sample reached the calibration.
//! 2. One user's source floods at 10× its rate while another sends at its
//!    normal 30 Hz (two child processes): every frame of the normal users is
//!    served, its latency is not hurt beyond a stated bound, and the flood is
//!    throttled to the configured rate.
//! 3. The same with a source sending flat out (as fast as one process can,
//!    about a million frames a second here: tens of thousands of times its
//!    rate) that connects before the normal users' publisher — iceoryx2
//!    serves a port's publishers in connection order, so this is the order
//!    in which a flood could starve the others if it outran the service.

mod common;

use common::{simulate, unique_prefix, Input, ServiceProcess};
use gazecal_clients::consumer::{CorrectedStream, Wake};
use gazecal_clients::control::ControlClient;
use gazecal_clients::replay::{spawn_publishers, ReplayOptions};
use gazecal_clients::transport;
use gazecal_engine::geometry::angular_distance;
use gazecal_engine::prior::LabelConfig;
use gazecal_engine::{angles, ModelChoice};
use gazecal_eval::data::collect_recording;
use gazecal_eval::online::run_online;
use gazecal_eval::protocol::{task_seed, Method, Mode, Row};
use gazecal_eval::EvalConfig;
use gazecal_ipc_types::{
    monotonic_ns, qos, ActionEvent, ControlOp, ControlRequest, CorrectedGaze, GazeFrame, Id, RejectReason,
    ServiceNames, SpeechEvent, Status, StreamCode, TargetUpdate, Watermark, REJECT_SLOTS,
};
use gazecal_simulator::Scenario;
use std::collections::{HashMap, HashSet};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const S: u64 = 1_000_000_000;

/// Bad samples sent, per the reason they must be refused for.
#[derive(Debug, Default)]
struct Tally([u64; REJECT_SLOTS]);

impl Tally {
    fn add(&mut self, reason: RejectReason) {
        self.0[reason.index()] += 1;
    }
}

fn id_bytes(bytes: &[u8]) -> Id {
    let mut raw = [0u8; 32];
    raw[..bytes.len()].copy_from_slice(bytes);
    Id::from_bytes(raw)
}

/// Every bad gaze frame of one wave, with its reason: variants of `fresh`
/// (a user's latest frame) and `stale` (one of theirs 1 s older). Each
/// breaks exactly one rule, the first the service checks.
fn bad_frames(fresh: GazeFrame, stale: GazeFrame, now: u64) -> Vec<(GazeFrame, RejectReason)> {
    use RejectReason::*;
    let f = fresh;
    let name = f.user.as_str().unwrap().as_bytes().to_vec();
    let with = |suffix: &[u8]| {
        let mut b = name.clone();
        b.extend_from_slice(suffix);
        id_bytes(&b)
    };
    let mut after_padding = [0u8; 32];
    after_padding[..name.len()].copy_from_slice(&name);
    after_padding[31] = b'x';
    vec![
        (
            GazeFrame {
                gaze: [f64::NAN, 0.0],
                ..f
            },
            NonFinite,
        ),
        (
            GazeFrame {
                eye: [0.0, f64::INFINITY, 0.0],
                ..f
            },
            NonFinite,
        ),
        (
            GazeFrame {
                head_rot: [1.0, f64::NAN, 0.0, 0.0],
                ..f
            },
            NonFinite,
        ),
        (GazeFrame { t: f64::NAN, ..f }, NonFinite),
        (
            GazeFrame {
                gaze: [4.0, 0.0],
                ..f
            },
            OutOfRange,
        ),
        (
            GazeFrame {
                head: [0.0, 2.0],
                ..f
            },
            OutOfRange,
        ),
        (
            GazeFrame {
                eye: [2000.0, 0.0, 0.0],
                ..f
            },
            OutOfRange,
        ),
        (GazeFrame { t: -1.0, ..f }, OutOfRange),
        (
            GazeFrame {
                head_rot: [0.5, 0.0, 0.0, 0.0],
                ..f
            },
            BadQuaternion,
        ),
        // norm 1.0198: just outside 1 ± 0.01
        (
            GazeFrame {
                head_rot: [1.0, 0.2, 0.0, 0.0],
                ..f
            },
            BadQuaternion,
        ),
        (
            GazeFrame {
                head_rot: [0.0; 4],
                ..f
            },
            BadQuaternion,
        ),
        (
            GazeFrame {
                user: id_bytes(&[0xff, 0xfe, b'x']),
                ..f
            },
            BadId,
        ),
        (GazeFrame { user: Id::EMPTY, ..f }, BadId),
        (
            GazeFrame {
                user: with(b"\n"),
                ..f
            },
            BadId,
        ),
        (
            GazeFrame {
                user: with(b"\x1b[2J"),
                ..f
            },
            BadId,
        ),
        (
            GazeFrame {
                user: Id::from_bytes(after_padding),
                ..f
            },
            BadId,
        ),
        (GazeFrame { flags: 1 << 5, ..f }, Malformed),
        (GazeFrame { reserved: 7, ..f }, Malformed),
        // 10 s behind the user's stream (the bound is 5 s in this test)
        (
            GazeFrame {
                t: f.t - 10.0,
                sequence: f.sequence + 1_000_000,
                ..f
            },
            TooOld,
        ),
        (
            GazeFrame {
                source_timestamp_ns: now - 60 * S,
                ..f
            },
            TooOld,
        ),
        (GazeFrame { t: f.t + 1000.0, ..f }, TooFarFuture),
        (GazeFrame { t: 1e12, ..f }, TooFarFuture),
        (
            GazeFrame {
                source_timestamp_ns: now + 60 * S,
                ..f
            },
            TooFarFuture,
        ),
        // Exact copies: whichever copy the service reads first is the one
        // served, the other is the duplicate — the same bytes either way.
        (f, Duplicate),
        (stale, Duplicate),
        // valid, but every slot is taken
        (
            GazeFrame {
                user: Id::new("intruder").unwrap(),
                sequence: 1,
                source_timestamp_ns: now,
                ..f
            },
            OverCapacity,
        ),
    ]
}

/// One wave of bad samples on every stream, built around `fresh` and `stale`.
struct Hostile {
    gaze: Input<GazeFrame>,
    targets: Input<TargetUpdate>,
    speech: Input<SpeechEvent>,
    actions: Input<ActionEvent>,
    clock: Input<Watermark>,
}

impl Hostile {
    fn wave(&self, fresh: GazeFrame, stale: GazeFrame, tally: &mut Tally) {
        use RejectReason::*;
        let now = monotonic_ns();
        assert!(
            now > 120 * S,
            "the machine's monotonic clock is too young for this test"
        );
        for (frame, reason) in bad_frames(fresh, stale, now) {
            self.gaze.send(frame);
            tally.add(reason);
        }
        let t = fresh.t;
        let target = TargetUpdate {
            t,
            id: Id::new("hostile-cup").unwrap(),
            kind: 2,
            op: 1,
            pos: [0.3, 0.8, 0.1],
        };
        for (u, reason) in [
            (
                TargetUpdate {
                    pos: [f64::NAN, 0.0, 0.0],
                    ..target
                },
                NonFinite,
            ),
            (
                TargetUpdate {
                    pos: [5000.0, 0.0, 0.0],
                    ..target
                },
                OutOfRange,
            ),
            (TargetUpdate { kind: 9, ..target }, Malformed),
            (TargetUpdate { op: 0, ..target }, Malformed),
            (
                TargetUpdate {
                    id: id_bytes(&[b'c', 0xc3]),
                    ..target
                },
                BadId,
            ),
            (
                TargetUpdate {
                    t: t + 1000.0,
                    ..target
                },
                TooFarFuture,
            ),
        ] {
            self.targets.send(u);
            tally.add(reason);
        }
        let speech = SpeechEvent {
            t,
            id: fresh.user,
            speaking: 1,
            reserved: [0; 7],
        };
        for (e, reason) in [
            (
                SpeechEvent {
                    speaking: 3,
                    ..speech
                },
                Malformed,
            ),
            (
                SpeechEvent {
                    reserved: [1, 0, 0, 0, 0, 0, 0],
                    ..speech
                },
                Malformed,
            ),
            (
                SpeechEvent {
                    t: f64::NAN,
                    ..speech
                },
                NonFinite,
            ),
            (SpeechEvent { t: -2.0, ..speech }, OutOfRange),
            (
                SpeechEvent {
                    t: t + 1000.0,
                    ..speech
                },
                TooFarFuture,
            ),
            (
                SpeechEvent {
                    id: id_bytes(b"\x1b[31mred"),
                    ..speech
                },
                BadId,
            ),
        ] {
            self.speech.send(e);
            tally.add(reason);
        }
        let action = ActionEvent {
            t,
            user: fresh.user,
            object: Id::new("hostile-cup").unwrap(),
            action: 1,
            has_pos: 1,
            pos: [0.0, 0.8, 0.0],
        };
        for (a, reason) in [
            (ActionEvent { action: 9, ..action }, Malformed),
            (ActionEvent { has_pos: 3, ..action }, Malformed),
            (
                ActionEvent {
                    pos: [f64::INFINITY, 0.0, 0.0],
                    ..action
                },
                NonFinite,
            ),
            (
                ActionEvent {
                    object: Id::EMPTY,
                    ..action
                },
                BadId,
            ),
            (
                ActionEvent {
                    t: t + 1000.0,
                    ..action
                },
                TooFarFuture,
            ),
        ] {
            self.actions.send(a);
            tally.add(reason);
        }
        let mark = Watermark {
            t,
            source_timestamp_ns: now,
            stream: StreamCode::Gaze.code(),
            reserved: 0,
        };
        for (m, reason) in [
            // would release every queued record at once in ordered serving
            (
                Watermark {
                    t: t + 1000.0,
                    ..mark
                },
                TooFarFuture,
            ),
            (
                Watermark {
                    t: 1e9,
                    stream: StreamCode::Speech.code(),
                    ..mark
                },
                TooFarFuture,
            ),
            (
                Watermark {
                    source_timestamp_ns: now + 60 * S,
                    ..mark
                },
                TooFarFuture,
            ),
            (
                Watermark {
                    source_timestamp_ns: now - 60 * S,
                    ..mark
                },
                TooOld,
            ),
            (Watermark { t: t - 10.0, ..mark }, TooOld),
            (Watermark { stream: 0, ..mark }, Malformed),
            (Watermark { stream: 9, ..mark }, Malformed),
            (Watermark { reserved: 1, ..mark }, Malformed),
            (Watermark { t: f64::NAN, ..mark }, NonFinite),
        ] {
            self.clock.send(m);
            tally.add(reason);
        }
    }
}

/// The reference: `gazecal eval --mode online` on the recording, per
/// (user, t bits): the corrected gaze (None before the first fit) and the raw gaze.
fn eval_online(
    recording: &std::path::Path,
) -> HashMap<(String, u64), (Option<gazecal_engine::Angles>, gazecal_engine::Angles)> {
    let config = EvalConfig {
        mode: Mode::Online,
        ..EvalConfig::default()
    };
    let users = collect_recording(recording, 30.0, LabelConfig::default(), 0).unwrap();
    let mut expected = HashMap::new();
    for user in &users {
        let row = Row {
            method: Method::Prior,
            model: Some(ModelChoice::Auto),
        };
        let seed = task_seed(config.seed, 0, user.user_index, &row);
        let frames = &user.frames;
        run_online(
            &user.weak,
            ModelChoice::Auto,
            frames,
            &config,
            seed,
            |i, corrected| {
                expected.insert(
                    (user.name.clone(), frames.t[i].to_bits()),
                    (corrected, frames.gaze[i]),
                );
            },
        );
    }
    expected
}

#[test]
fn every_bad_sample_is_counted_by_reason_and_none_reaches_the_calibration() {
    let _one_at_a_time = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "meeting.jsonl", Scenario::Meeting4, 5, 40.0);
    let config = dir.path().join("service.toml");
    // Four users fill the service; a frame 5 s behind its stream is too old.
    std::fs::write(&config, "capacity = 4\n[input]\nmax_past_s = 5.0\n").unwrap();
    let prefix = unique_prefix("hostile");
    let names = ServiceNames::new(&prefix).unwrap();
    let service = ServiceProcess::start(&prefix, &["--ordered"], Some(&config));

    let node = transport::node("hostile-test").unwrap();
    let hostile = Hostile {
        gaze: Input::open(&node, names.gaze(), &qos::GAZE),
        targets: Input::open(&node, names.targets(), &qos::TARGETS),
        speech: Input::open(&node, names.speech(), &qos::SPEECH),
        actions: Input::open(&node, names.actions(), &qos::ACTIONS),
        clock: Input::open(&node, names.clock(), &qos::CLOCK),
    };
    // This process also reads the honest gaze frames, to copy and twist them.
    let spy = transport::pub_sub::<GazeFrame>(&node, names.gaze(), &qos::GAZE)
        .unwrap()
        .subscriber_builder()
        .buffer_size(qos::GAZE.subscriber_buffer)
        .create()
        .unwrap();
    let mut stream = CorrectedStream::open(&prefix, Wake::Blocking).unwrap();
    let mut control = ControlClient::open(&prefix).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let mut publishers = Some(spawn_publishers(&recording, 4.0, &prefix, &ReplayOptions::default()).unwrap());

    let own = hostile.gaze.publisher.id();
    let mut tally = Tally::default();
    // Per user: their honest frames so far.
    let mut history: HashMap<String, Vec<GazeFrame>> = HashMap::new();
    let wave_times = [12.0, 20.0, 28.0];
    let mut waves = 0;
    let mut live = Vec::new();
    let mut quiet_since = Instant::now();
    let started = Instant::now();
    loop {
        while let Some(sample) = spy.receive().unwrap() {
            if sample.header().publisher_id() == own {
                continue; // our own bad frames
            }
            let f = *sample;
            history.entry(f.user.to_string()).or_default().push(f);
        }
        if waves < wave_times.len() && history.len() == 4 {
            // the latest frame of all, and one of the same user's 1 s before
            let fresh = history
                .values()
                .filter_map(|h| h.last().copied())
                .max_by(|a, b| a.t.total_cmp(&b.t))
                .unwrap();
            if fresh.t >= wave_times[waves] {
                let own = &history[&fresh.user.to_string()];
                let stale = *own.iter().rev().find(|f| f.t <= fresh.t - 1.0).unwrap();
                hostile.wave(fresh, stale, &mut tally);
                waves += 1;
            }
        }
        match stream.next(Duration::from_millis(5)).unwrap() {
            Some(sample) => {
                live.push(sample);
                quiet_since = Instant::now();
            }
            None => {
                if publishers.is_none() && quiet_since.elapsed() > Duration::from_secs(2) {
                    break;
                }
            }
        }
        if let Some(p) = publishers.as_mut() {
            if p.try_finished().unwrap() {
                publishers = None;
            }
        }
        assert!(
            started.elapsed() < Duration::from_secs(90),
            "replay did not finish"
        );
    }
    assert_eq!(waves, wave_times.len(), "every hostile wave was sent");

    // Every refusal counted under its reason, exactly; the honest replay
    // refused nothing.
    let stats = control.stats(Duration::from_secs(5)).unwrap();
    assert_eq!(stats.status(), Ok(Status::Ok));
    let sent: u64 = tally.0.iter().sum();
    for reason in RejectReason::ALL {
        assert_eq!(
            stats.rejected(*reason),
            tally.0[reason.index()],
            "{} refused (of {sent} bad samples; counters {:?})",
            reason.name(),
            stats.rejects
        );
    }
    assert!(stats.received > sent + live.len() as u64);
    // Neither the intruder nor any malformed id became a user.
    let listed = control
        .ask(ControlRequest::new(ControlOp::ListUsers), Duration::from_secs(5))
        .unwrap();
    assert_eq!(listed.total, 4);
    let intruder = control
        .ask(
            ControlRequest {
                user: Id::new("intruder").unwrap(),
                ..ControlRequest::new(ControlOp::GetUser)
            },
            Duration::from_secs(5),
        )
        .unwrap();
    assert_eq!(intruder.status(), Ok(Status::UnknownUser));
    assert!(service.stop().success(), "the service is alive and exits cleanly");

    // The served corrections equal eval's on the honest recording alone:
    // every frame once, none extra, the same calibration throughout.
    let expected = eval_online(&recording);
    let served: HashSet<(String, u64)> = live.iter().map(|s| (s.user.to_string(), s.t.to_bits())).collect();
    assert_eq!(served.len(), live.len(), "no frame was served twice");
    let missing = expected.keys().filter(|k| !served.contains(*k)).count();
    assert_eq!(missing, 0, "{missing} honest frames never served");
    assert_eq!(live.len(), expected.len(), "no bad frame was served");
    let mut calibrated = 0;
    for sample in &live {
        let key = (sample.user.to_string(), sample.t.to_bits());
        let (corrected, raw) = expected[&key];
        let got = angles(sample.corrected[0], sample.corrected[1]);
        // the payload carries yaw wrapped and pitch clamped into range
        let want = gazecal_service::calib::wrap(corrected.unwrap_or(raw));
        let diff = angular_distance(angles(want[0], want[1]), got);
        assert!(
            diff < 1e-9 && sample.is_calibrated() == corrected.is_some(),
            "{key:?}: served {got:?} (calibrated {}), eval {corrected:?}",
            sample.is_calibrated()
        );
        calibrated += usize::from(corrected.is_some());
    }
    assert!(
        calibrated > live.len() / 2,
        "the calibration ran ({calibrated} of {})",
        live.len()
    );
}

// ---------------------------------------------------------------------------------------------
// flood

/// Environment variable that turns [`publisher_child`] into a publisher:
/// `prefix users rate_hz epoch_ns start_s seconds on_s off_s` (`users`
/// comma-separated; `off_s` 0 for a steady source; `rate_hz` 0 for flat
/// out).
const CHILD: &str = "GAZECAL_HOSTILE_CHILD";

/// A publisher process (this test binary re-executed): sends a frame of
/// each of `users` (back to back, as one camera's estimator does) at
/// `rate_hz` from session time `start_s` for `seconds`, session time being
/// seconds of `CLOCK_MONOTONIC` since `epoch_ns`, as a live estimator
/// would — in cycles of `on_s` sending and `off_s` silent. With `rate_hz`
/// 0 it sends as fast as it can, each frame stamped with the session time
/// it is sent at. Prints `SENT <n>` (frames per user) at the end.
#[test]
#[ignore = "a child process of the flood test; does nothing unless started by it"]
fn publisher_child() {
    let Ok(spec) = std::env::var(CHILD) else {
        return;
    };
    let parts: Vec<&str> = spec.split(' ').collect();
    let [prefix, users, rate, epoch, start, seconds, on, off] = parts[..] else {
        panic!("bad {CHILD}: {spec}");
    };
    let epoch: u64 = epoch.parse().unwrap();
    let [rate, start, seconds, on, off] = [rate, start, seconds, on, off].map(|x| x.parse::<f64>().unwrap());
    let names = ServiceNames::new(prefix).unwrap();
    let node = transport::node(&format!("hostile-child-{}", std::process::id())).unwrap();
    let gaze: Input<GazeFrame> = Input::open(&node, names.gaze(), &qos::GAZE);
    let ids: Vec<Id> = users.split(',').map(|u| Id::new(u).unwrap()).collect();
    let session_now = || monotonic_ns().saturating_sub(epoch) as f64 / 1e9;
    let mut sent = 0;
    for k in 0.. {
        let t = if rate > 0.0 {
            if k >= (seconds * rate).round() as u64 {
                break;
            }
            start + k as f64 / rate
        } else {
            let now = session_now();
            if now >= start + seconds {
                break;
            }
            if now < start {
                std::thread::sleep(Duration::from_secs_f64(start - now));
                continue;
            }
            now
        };
        if off > 0.0 && (t - start) % (on + off) >= on {
            if rate == 0.0 {
                // Silent until the next "on" phase.
                let next = start + ((t - start) / (on + off)).floor() * (on + off) + on + off;
                std::thread::sleep(Duration::from_secs_f64((next - session_now()).max(0.0)));
            }
            continue;
        }
        sent += 1;
        let due = epoch + (t * 1e9) as u64;
        let now = monotonic_ns();
        if due > now {
            std::thread::sleep(Duration::from_nanos(due - now));
        }
        for (i, &user) in ids.iter().enumerate() {
            let sequence = k * ids.len() as u64 + i as u64 + 1;
            gaze.publisher
                .send_copy(GazeFrame {
                    source_timestamp_ns: monotonic_ns(),
                    ..common::still_frame(user, t, sequence)
                })
                .unwrap();
        }
        gaze.notifier.notify().unwrap();
    }
    println!("SENT {sent}");
}

#[allow(clippy::too_many_arguments)]
fn spawn_child(
    prefix: &str,
    users: &str,
    rate: f64,
    epoch: u64,
    start: f64,
    seconds: f64,
    (on, off): (f64, f64),
) -> std::process::Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "publisher_child",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(
            CHILD,
            format!("{prefix} {users} {rate} {epoch} {start} {seconds} {on} {off}"),
        )
        .stdout(Stdio::piped())
        .spawn()
        .unwrap()
}

fn sent_by(child: std::process::Child) -> u64 {
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "publisher child failed");
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .find_map(|l| Some(l.split_once("SENT ")?.1))
        .unwrap_or_else(|| panic!("no SENT line in {text}"))
        .trim()
        .parse()
        .unwrap()
}

fn percentile(sorted: &[u64], q: f64) -> u64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Four users at the normal 30 Hz throughout; one user flooding in cycles
/// of 1 s on, 1 s off, so that the normal users' latency with and without
/// the flood is measured alternately under the same machine load.
const CALM: &str = "calm1,calm2,calm3,calm4";
const CALM_HZ: f64 = 30.0;
const FLOOD_FROM: f64 = 1.5;
const CYCLES: f64 = 4.0;
/// Bounds on the normal users' latency beside the flood, relative to their
/// latency without it, in the same run: p50 at most 2× (+ 0.2 ms), p95 at
/// most 3× (+ 1 ms). The additions, and p95 rather than p99, absorb the
/// noise of two virtual cores shared with other work: a stall of a few
/// milliseconds delays the four frames of an instant together and decides
/// p99 of ~430 frames (p99 is printed, not asserted).
const P50_RATIO: f64 = 2.0;
const P95_RATIO: f64 = 3.0;
/// Beside a flat-out flood: p50 at most 5× (+ 1 ms) of the same run's
/// latency without it, p99 at most 25 ms (the normal users' publisher
/// buffers 256 frames, ≈ 2 s of theirs: starving it would lose frames).
const FLAT_OUT_P50_RATIO: f64 = 5.0;
const FLAT_OUT_P99_NS: u64 = 25_000_000;

/// The flood tests measure latency, and a flat-out flood takes a whole
/// core: the tests of this file run one at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// How the flooding source sends.
#[derive(Clone, Copy, PartialEq)]
enum Flood {
    /// At a steady rate, Hz.
    At(f64),
    /// As fast as it can, connected before the normal users' publisher.
    FlatOut,
}

#[test]
fn a_user_flooding_at_ten_times_its_rate_is_throttled_without_hurting_the_others() {
    flood_run(Flood::At(300.0));
}

#[test]
fn a_flat_out_flood_connected_first_does_not_starve_the_others() {
    flood_run(Flood::FlatOut);
}

fn flood_run(kind: Flood) {
    let _one_at_a_time = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let prefix = unique_prefix("flood");
    // Default configuration: 90 frames per session second and user, bursts of 30.
    let service = ServiceProcess::start(&prefix, &[], None);
    let mut stream = CorrectedStream::open(&prefix, Wake::Blocking).unwrap();
    let mut control = ControlClient::open(&prefix).unwrap();
    let epoch = monotonic_ns() + S;
    let end_t = FLOOD_FROM + 2.0 * CYCLES + 0.5;
    let spawn_calm = || spawn_child(&prefix, CALM, CALM_HZ, epoch, 0.5, end_t - 0.5, (1.0, 0.0));
    let spawn_flood = |rate| {
        spawn_child(
            &prefix,
            "flood",
            rate,
            epoch,
            FLOOD_FROM,
            2.0 * CYCLES,
            (1.0, 1.0),
        )
    };
    let (calm, flood) = match kind {
        Flood::At(rate) => (spawn_calm(), spawn_flood(rate)),
        Flood::FlatOut => {
            let flood = spawn_flood(0.0);
            // The flood's publisher connects first (the calm one starts
            // sending 0.5 s into the session, 1 s from now).
            std::thread::sleep(Duration::from_millis(400));
            (spawn_calm(), flood)
        }
    };

    let mut got: Vec<(CorrectedGaze, u64)> = Vec::new();
    let started = Instant::now();
    let end = Duration::from_secs_f64(1.0 + end_t + 0.5);
    while started.elapsed() < end {
        if let Some(sample) = stream.next(Duration::from_millis(20)).unwrap() {
            got.push((sample, monotonic_ns()));
        }
    }
    let (calm_sent, flood_sent) = (sent_by(calm), sent_by(flood));
    while let Some(sample) = stream.next(Duration::from_millis(200)).unwrap() {
        got.push((sample, monotonic_ns()));
    }
    let stats = control.stats(Duration::from_secs(5)).unwrap();
    assert!(service.stop().success());

    let calm: Vec<_> = got
        .iter()
        .filter(|(s, _)| s.user.to_string().starts_with("calm"))
        .collect();
    let flood: Vec<_> = got.iter().filter(|(s, _)| s.user == "flood").collect();
    let sequences: HashSet<u64> = calm.iter().map(|(s, _)| s.sequence).collect();
    assert_eq!(
        calm.len() as u64,
        4 * calm_sent,
        "every frame of the normal users is served"
    );
    assert_eq!(sequences.len(), calm.len(), "each once");

    let throttled = stats.rejected(RejectReason::Throttled);
    assert!(throttled > 0, "the flood is throttled");
    let handled = flood.len() as u64 + throttled;
    match kind {
        Flood::At(_) => assert_eq!(handled, flood_sent, "every flood frame is served or throttled"),
        // Flat out, the flood's own subscriber queue overflows: its oldest
        // frames are dropped there (safe overflow), never another
        // publisher's. How many depends on how much CPU the service gets.
        Flood::FlatOut => assert!(
            handled <= flood_sent,
            "{handled} of {flood_sent} flood frames handled"
        ),
    }
    let others: u64 = stats.rejects.iter().sum::<u64>() - throttled;
    assert_eq!(others, 0, "nothing else refused: {:?}", stats.rejects);
    // per cycle: 30 at once (the bucket refills during the silence), then
    // 90 per second of session time
    let period = match kind {
        Flood::At(rate) => 1.0 / rate,
        Flood::FlatOut => 0.0,
    };
    let allowed = CYCLES * (30.0 + 90.0 * (1.0 - period));
    assert!(
        (flood.len() as f64) <= allowed + 2.0 && (flood.len() as f64) >= allowed - 10.0,
        "{} flood frames served, {allowed} allowed",
        flood.len()
    );

    // The normal users' end-to-end latency (their publish → this consumer),
    // in the flood's on and off seconds (50 ms margins around each switch).
    let mut on = Vec::new();
    let mut off = Vec::new();
    for (s, at) in &calm {
        let phase = (s.t - FLOOD_FROM).rem_euclid(2.0);
        if s.t < FLOOD_FROM || s.t >= FLOOD_FROM + 2.0 * CYCLES || (phase % 1.0 - 0.5).abs() > 0.45 {
            continue;
        }
        let latency = at.saturating_sub(s.source_timestamp_ns);
        if phase < 1.0 {
            on.push(latency);
        } else {
            off.push(latency);
        }
    }
    on.sort_unstable();
    off.sort_unstable();
    assert!(off.len() > 300 && on.len() > 300);
    let q = |v: &[u64]| [0.5, 0.95, 0.99].map(|p| percentile(v, p));
    let ([a50, a95, a99], [b50, b95, b99]) = (q(&off), q(&on));
    let us = |ns: u64| ns as f64 / 1e3;
    let flood_rate = match kind {
        Flood::At(rate) => format!("{rate} Hz"),
        Flood::FlatOut => format!(
            "flat out, {:.0} frames/s, {:.0} % read by the service",
            flood_sent as f64 / CYCLES,
            100.0 * handled as f64 / flood_sent as f64
        ),
    };
    println!(
        "normal users' latency: flood off p50 {:.1} µs p95 {:.1} µs p99 {:.1} µs ({} frames); \
         flood on ({flood_rate}) p50 {:.1} µs p95 {:.1} µs p99 {:.1} µs ({} frames); flood: {} sent, {} \
         served, {throttled} throttled",
        us(a50),
        us(a95),
        us(a99),
        off.len(),
        us(b50),
        us(b95),
        us(b99),
        on.len(),
        flood_sent,
        flood.len()
    );
    match kind {
        Flood::At(_) => {
            assert!(
                b50 as f64 <= P50_RATIO * a50 as f64 + 200_000.0,
                "p50 {b50} ns with the flood vs {a50} ns without"
            );
            assert!(
                b95 as f64 <= P95_RATIO * a95 as f64 + 1_000_000.0,
                "p95 {b95} ns with the flood vs {a95} ns without"
            );
        }
        // A flat-out flood takes one of the machine's two cores, so the
        // others' latency rises (measured: p50 1.9–2.8×, p95 up to 3.5 ms);
        // what must hold is that they are not starved: served, in
        // milliseconds, not after their publisher's queue overflowed.
        Flood::FlatOut => {
            assert!(
                b50 as f64 <= FLAT_OUT_P50_RATIO * a50 as f64 + 1_000_000.0,
                "p50 {b50} ns with the flood vs {a50} ns without"
            );
            assert!(b99 <= FLAT_OUT_P99_NS, "p99 {b99} ns with the flood");
        }
    }
}
