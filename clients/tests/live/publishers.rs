//! The publisher processes over real shared memory: every sample arrives, in order, with the
//! recording's values; pacing; invalid records; a killed publisher; the replay API.

use crate::common;

use std::time::{Duration, Instant};

use common::*;
use gazecal_clients::clock::monotonic_ns;
use gazecal_clients::replay::{locate_binaries, spawn_publishers, ReplayOptions};
use gazecal_clients::transport;
use gazecal_ipc_types::*;
use gazecal_recording::{ActionKind, Record, TargetKind as RecordTargetKind};

const ESTIMATOR: &str = env!("CARGO_BIN_EXE_gazecal-estimator");
const SCENE: &str = env!("CARGO_BIN_EXE_gazecal-scene");
const CONTEXT: &str = env!("CARGO_BIN_EXE_gazecal-context");
const LONG: Duration = Duration::from_secs(30);

fn check_gaze(records: &[Record], got: &[(GazeFrame, Instant)], start_ns: u64) {
    let want: Vec<&Record> = records
        .iter()
        .filter(|r| matches!(r, Record::Gaze { .. }))
        .collect();
    assert_eq!(got.len(), want.len(), "gaze frames");
    let mut last_ts = start_ns;
    for (i, (r, (f, _))) in want.iter().zip(got).enumerate() {
        let Record::Gaze {
            t,
            user,
            eye,
            head_rot,
            gaze,
            head,
            blink,
        } = r
        else {
            unreachable!()
        };
        f.validate().unwrap();
        assert_eq!(f.sequence, i as u64 + 1, "sequence");
        assert_eq!((f.t, f.user.as_str().unwrap()), (*t, user.as_str()), "frame {i}");
        assert_eq!(
            (f.eye, f.head_rot, f.gaze, f.head),
            (*eye, *head_rot, *gaze, *head)
        );
        assert_eq!(f.is_blink(), *blink);
        assert!(f.source_timestamp_ns >= last_ts, "timestamps increase");
        last_ts = f.source_timestamp_ns;
    }
    assert!(last_ts <= monotonic_ns());
}

fn check_targets(records: &[Record], got: &[(TargetUpdate, Instant)]) {
    let want: Vec<&Record> = records
        .iter()
        .filter(|r| matches!(r, Record::Target { .. } | Record::TargetGone { .. }))
        .collect();
    assert_eq!(got.len(), want.len(), "target updates");
    for (r, (u, _)) in want.iter().zip(got) {
        u.validate().unwrap();
        match r {
            Record::Target { t, id, kind, pos } => {
                assert_eq!((u.t, u.id.as_str().unwrap(), u.pos), (*t, id.as_str(), *pos));
                assert_eq!(u.op(), Ok(TargetOp::Update));
                let k = match kind {
                    RecordTargetKind::Person => TargetKind::Person,
                    RecordTargetKind::Object => TargetKind::Object,
                };
                assert_eq!(u.kind(), Ok(Some(k)));
            }
            Record::TargetGone { t, id } => {
                assert_eq!((u.t, u.id.as_str().unwrap()), (*t, id.as_str()));
                assert_eq!(u.op(), Ok(TargetOp::Remove));
            }
            _ => unreachable!(),
        }
    }
}

/// t, user, object, action, pos.
type ActionRow<'a> = (f64, &'a str, &'a str, Action, Option<[f64; 3]>);

fn check_context(records: &[Record], speech: &[(SpeechEvent, Instant)], actions: &[(ActionEvent, Instant)]) {
    let want: Vec<(f64, &str, bool)> = records
        .iter()
        .filter_map(|r| match r {
            Record::Speech { t, id, speaking } => Some((*t, id.as_str(), *speaking)),
            _ => None,
        })
        .collect();
    let got: Vec<(f64, &str, bool)> = speech
        .iter()
        .map(|(s, _)| {
            s.validate().unwrap();
            (s.t, s.id.as_str().unwrap(), s.speaking == 1)
        })
        .collect();
    assert_eq!(got, want, "speech events");
    let want: Vec<ActionRow> = records
        .iter()
        .filter_map(|r| match r {
            Record::Action {
                t,
                user,
                object,
                action,
                pos,
            } => {
                let a = match action {
                    ActionKind::Grasp => Action::Grasp,
                    ActionKind::Release => Action::Release,
                };
                Some((*t, user.as_str(), object.as_str(), a, *pos))
            }
            _ => None,
        })
        .collect();
    let got: Vec<ActionRow> = actions
        .iter()
        .map(|(a, _)| {
            a.validate().unwrap();
            (
                a.t,
                a.user.as_str().unwrap(),
                a.object.as_str().unwrap(),
                a.action().unwrap(),
                a.pos(),
            )
        })
        .collect();
    assert_eq!(got, want, "action events");
}

fn count(records: &[Record], f: impl Fn(&Record) -> bool) -> usize {
    records.iter().filter(|r| f(r)).count()
}

#[test]
fn every_sample_arrives_in_order_as_fast_as_possible_even_behind_a_slow_reader() {
    let prefix = unique_prefix("afap");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl.gz");
    let records = session(&[]);
    write_recording(&path, &records);
    let n_gaze = count(&records, |r| matches!(r, Record::Gaze { .. }));
    assert!(n_gaze > qos::GAZE.subscriber_buffer, "must exceed one buffer");
    {
        let node = transport::node("test-afap").unwrap();
        let names = ServiceNames::new(&prefix).unwrap();
        let gaze = subscriber::<GazeFrame>(&node, names.gaze(), &qos::GAZE);
        let targets = subscriber::<TargetUpdate>(&node, names.targets(), &qos::TARGETS);
        let speech = subscriber::<SpeechEvent>(&node, names.speech(), &qos::SPEECH);
        let actions = subscriber::<ActionEvent>(&node, names.actions(), &qos::ACTIONS);
        let start_ns = monotonic_ns();
        let args = [
            "--speed",
            "0",
            "--wait-subscribers",
            "1",
            "--end-linger-ms",
            "300",
        ];
        let children = [ESTIMATOR, SCENE, CONTEXT].map(|exe| spawn(exe, &path, &prefix, &args));
        // read nothing for a while: the estimator must wait for room, not overwrite
        std::thread::sleep(Duration::from_millis(500));
        let got_gaze = drain(&gaze, Duration::from_secs(5), |n| n == n_gaze);
        let got_targets = drain(&targets, Duration::from_secs(2), |_| false);
        let got_speech = drain(&speech, Duration::from_millis(200), |_| false);
        let got_actions = drain(&actions, Duration::from_millis(200), |_| false);
        for child in children {
            let log = finish(child, LONG);
            assert!(log.contains("replay done"), "{log}");
        }
        check_gaze(&records, &got_gaze, start_ns);
        check_targets(&records, &got_targets);
        check_context(&records, &got_speech, &got_actions);
    }
    assert_no_services(&prefix);
}

#[test]
fn paced_speed_4_takes_a_quarter_of_the_session_and_follows_the_shared_start() {
    let prefix = unique_prefix("paced");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl");
    let records = session(&[]);
    write_recording(&path, &records);
    let duration = records.last().unwrap().t() - records[0].t();
    {
        let node = transport::node("test-paced").unwrap();
        let names = ServiceNames::new(&prefix).unwrap();
        let gaze = subscriber::<GazeFrame>(&node, names.gaze(), &qos::GAZE);
        let targets = subscriber::<TargetUpdate>(&node, names.targets(), &qos::TARGETS);
        let start_ns = monotonic_ns() + 400_000_000;
        let start = start_ns.to_string();
        let args = ["--speed", "4", "--wait-subscribers", "1", "--start-at-ns", &start];
        let estimator = spawn(ESTIMATOR, &path, &prefix, &args);
        let scene = spawn(SCENE, &path, &prefix, &args);
        let n_gaze = count(&records, |r| matches!(r, Record::Gaze { .. }));
        let got = drain(&gaze, Duration::from_secs(3), |n| n == n_gaze);
        let got_targets = drain(&targets, Duration::from_millis(500), |_| false);
        finish(estimator, LONG);
        finish(scene, LONG);
        check_gaze(&records, &got, start_ns);
        check_targets(&records, &got_targets);
        let wall = got.last().unwrap().1 - got[0].1;
        let expected = Duration::from_secs_f64(duration / 4.0);
        assert!(
            wall > expected.mul_f64(0.8) && wall < expected.mul_f64(1.5) + Duration::from_millis(200),
            "wall {wall:?} for a session of {duration} s at speed 4"
        );
        let mut late = Vec::new();
        for (f, _) in &got {
            let due = start_ns + (f.t / 4.0 * 1e9) as u64;
            assert!(
                f.source_timestamp_ns + 1_000_000 >= due,
                "frame at t={} sent early",
                f.t
            );
            late.push(f.source_timestamp_ns - due.min(f.source_timestamp_ns));
        }
        late.sort_unstable();
        eprintln!(
            "paced send lateness vs due time: p50 {} µs, max {} µs",
            late[late.len() / 2] / 1000,
            late[late.len() - 1] / 1000
        );
        assert!(
            late[late.len() / 2] < 20_000_000,
            "median lateness {} ns",
            late[late.len() / 2]
        );
    }
    assert_no_services(&prefix);
}

#[test]
fn invalid_records_are_reported_with_their_line_and_skipped_or_refused_with_strict() {
    let prefix = unique_prefix("invalid");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl");
    let bad_gaze = Record::Gaze {
        t: 1.001,
        user: "p1".into(),
        eye: [0.0, 1.2, 0.0],
        head_rot: [1.0, 0.0, 0.0, 0.0],
        gaze: [4.0, 0.0], // yaw outside [−π, π]: the recording accepts it, the payload does not
        head: [0.0, 0.0],
        blink: false,
    };
    let bad_speech = Record::Speech {
        t: 2.001,
        id: "a-person-id-that-is-longer-than-32-bytes".into(),
        speaking: true,
    };
    let records = session(&[bad_gaze.clone(), bad_speech.clone()]);
    write_recording(&path, &records);
    let line_of = |r: &Record| records.iter().position(|x| x == r).unwrap() + 2;
    let good: Vec<Record> = records
        .iter()
        .filter(|r| **r != bad_gaze && **r != bad_speech)
        .cloned()
        .collect();
    {
        let node = transport::node("test-invalid").unwrap();
        let names = ServiceNames::new(&prefix).unwrap();
        let gaze = subscriber::<GazeFrame>(&node, names.gaze(), &qos::GAZE);
        let speech = subscriber::<SpeechEvent>(&node, names.speech(), &qos::SPEECH);
        let actions = subscriber::<ActionEvent>(&node, names.actions(), &qos::ACTIONS);
        let args = ["--speed", "0", "--wait-subscribers", "1"];
        let estimator = spawn(ESTIMATOR, &path, &prefix, &args);
        let context = spawn(CONTEXT, &path, &prefix, &args);
        let n_gaze = count(&good, |r| matches!(r, Record::Gaze { .. }));
        let got_gaze = drain(&gaze, Duration::from_secs(5), |n| n == n_gaze);
        let got_speech = drain(&speech, Duration::from_millis(300), |_| false);
        let got_actions = drain(&actions, Duration::from_millis(100), |_| false);
        let log = finish(estimator, LONG);
        assert!(
            log.contains(&format!(
                "session.jsonl:{}: gaze record skipped",
                line_of(&bad_gaze)
            )),
            "{log}"
        );
        assert!(log.contains("gaze[0]: 4 is outside"), "{log}");
        let log = finish(context, LONG);
        assert!(
            log.contains(&format!(
                "session.jsonl:{}: speech record skipped",
                line_of(&bad_speech)
            )),
            "{log}"
        );
        check_gaze(&good, &got_gaze, 0);
        check_context(&good, &got_speech, &got_actions);

        let strict = spawn(ESTIMATOR, &path, &prefix, &["--speed", "0", "--strict"]);
        let out = strict.wait_with_output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&format!("session.jsonl:{}", line_of(&bad_gaze))),
            "{err}"
        );
    }
    assert_no_services(&prefix);
}

#[test]
fn a_killed_publisher_leaves_the_subscriber_working_and_a_restart_is_received() {
    let prefix = unique_prefix("kill");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl");
    let records = session(&[]);
    write_recording(&path, &records);
    {
        let node = transport::node("test-kill").unwrap();
        let names = ServiceNames::new(&prefix).unwrap();
        let gaze = subscriber::<GazeFrame>(&node, names.gaze(), &qos::GAZE);
        let mut child = spawn(
            ESTIMATOR,
            &path,
            &prefix,
            &["--speed", "1", "--wait-subscribers", "1"],
        );
        let first = drain(&gaze, Duration::from_secs(5), |n| n == 10);
        assert_eq!(first.len(), 10);
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let start = Instant::now();
        while start.elapsed() < Duration::from_millis(300) {
            assert!(gaze.receive().is_ok(), "receive after the publisher was killed");
            std::thread::sleep(Duration::from_millis(1));
        }
        // a restarted publisher (its node creation cleans up the dead one) reaches us again
        let restart = spawn(
            ESTIMATOR,
            &path,
            &prefix,
            &["--speed", "0", "--wait-subscribers", "1"],
        );
        let n_gaze = count(&records, |r| matches!(r, Record::Gaze { .. }));
        let again = drain(&gaze, Duration::from_secs(5), |n| n == n_gaze);
        finish(restart, LONG);
        check_gaze(&records, &again, 0);
    }
    assert_no_services(&prefix);
}

#[test]
fn replay_api_starts_all_three_and_waits_for_them() {
    let prefix = unique_prefix("replay");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl.gz");
    let records = session(&[]);
    write_recording(&path, &records);
    {
        let node = transport::node("test-replay").unwrap();
        let names = ServiceNames::new(&prefix).unwrap();
        let gaze = subscriber::<GazeFrame>(&node, names.gaze(), &qos::GAZE);
        let targets = subscriber::<TargetUpdate>(&node, names.targets(), &qos::TARGETS);
        let speech = subscriber::<SpeechEvent>(&node, names.speech(), &qos::SPEECH);
        let actions = subscriber::<ActionEvent>(&node, names.actions(), &qos::ACTIONS);
        let publishers = spawn_publishers(&path, 0.0, &prefix, &ReplayOptions::default()).unwrap();
        assert_eq!(publishers.pids().len(), 3);
        let n_gaze = count(&records, |r| matches!(r, Record::Gaze { .. }));
        let got_gaze = drain(&gaze, Duration::from_secs(5), |n| n == n_gaze);
        let got_targets = drain(&targets, Duration::from_secs(1), |_| false);
        let got_speech = drain(&speech, Duration::from_millis(200), |_| false);
        let got_actions = drain(&actions, Duration::from_millis(200), |_| false);
        publishers.wait().unwrap();
        check_gaze(&records, &got_gaze, 0);
        check_targets(&records, &got_targets);
        check_context(&records, &got_speech, &got_actions);

        // a failing process is reported by name
        let missing = dir.path().join("missing.jsonl");
        std::fs::write(&missing, "not json\n").unwrap();
        let failing = spawn_publishers(&missing, 1.0, &prefix, &ReplayOptions::default()).unwrap();
        let err = failing.wait().unwrap_err().to_string();
        assert!(err.contains("failed: exit code"), "{err}");
    }
    assert_no_services(&prefix);

    let empty = tempfile::tempdir().unwrap();
    let err = locate_binaries(Some(empty.path())).unwrap_err().to_string();
    assert!(
        err.contains("gazecal-estimator") && err.contains("not found"),
        "{err}"
    );
}

#[test]
fn the_context_publisher_repeats_who_speaks_while_they_speak() {
    let prefix = unique_prefix("repeat");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl");
    let records = session(&[]);
    write_recording(&path, &records);
    const INTERVAL_S: f64 = 0.3;
    {
        let node = transport::node("test-repeat").unwrap();
        let names = ServiceNames::new(&prefix).unwrap();
        let speech = subscriber::<SpeechEvent>(&node, names.speech(), &qos::SPEECH);
        let actions = subscriber::<ActionEvent>(&node, names.actions(), &qos::ACTIONS);
        let args = [
            "--speed",
            "1",
            "--wait-subscribers",
            "1",
            "--repeat-speakers-ms",
            "300",
        ];
        let context = spawn(CONTEXT, &path, &prefix, &args);
        // Read while it runs (an exited publisher's unread samples vanish),
        // until 1.5 s without a sample (speech is never silent longer than
        // 1 s; its last event is 2 s before the end of the session).
        let (mut got_speech, mut got_actions) = (Vec::new(), Vec::new());
        let mut last = Instant::now();
        while last.elapsed() < Duration::from_millis(1500) {
            let mut any = false;
            while let Some(s) = speech.receive().unwrap() {
                got_speech.push((*s, Instant::now()));
                any = true;
            }
            while let Some(a) = actions.receive().unwrap() {
                got_actions.push((*a, Instant::now()));
                any = true;
            }
            if any {
                last = Instant::now();
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let log = finish(context, LONG);

        // Without the repeats, the recording's own events, exactly.
        let mut own = Vec::new();
        let mut repeats = Vec::new();
        for (event, at) in &got_speech {
            if event.speaking == SpeechEvent::STILL_SPEAKING {
                repeats.push((event.t, *at));
            } else {
                own.push((*event, *at));
            }
        }
        check_context(&records, &own, &got_actions);
        assert!(
            got_speech.windows(2).all(|w| w[0].0.t <= w[1].0.t),
            "the stream stays in time order"
        );

        // Within each turn (speed 1: session time is wall time), no gap
        // between the start, the repeats and the stop arriving longer than
        // the interval plus 0.1 s of slack; the repeats are stamped within
        // the turn.
        for (start, stop) in [(20, 60), (90, 120)].map(|(a, b)| (a as f64 * DT, b as f64 * DT)) {
            let arrival = |t: f64, speaking: u8| {
                own.iter()
                    .find(|(e, _)| e.t == t && e.speaking == speaking)
                    .map(|(_, at)| *at)
                    .unwrap()
            };
            let inside: Vec<_> = repeats.iter().filter(|(t, _)| *t > start && *t <= stop).collect();
            let mut times = vec![arrival(start, 1)];
            times.extend(inside.iter().map(|(_, at)| *at));
            times.push(arrival(stop, 0));
            let longest = times.windows(2).map(|w| w[1] - w[0]).max().unwrap();
            assert!(
                longest <= Duration::from_secs_f64(INTERVAL_S + 0.1),
                "turn {start:.2}–{stop:.2} s: repeats stamped {:?}, a gap of {longest:?}",
                inside.iter().map(|(t, _)| t).collect::<Vec<_>>()
            );
        }
        let turns = [(20.0 * DT, 60.0 * DT), (90.0 * DT, 120.0 * DT)];
        assert!(
            repeats
                .iter()
                .all(|(t, _)| turns.iter().any(|(start, stop)| t > start && t <= stop)),
            "repeats only while someone speaks: {repeats:?}"
        );
        let plain = strip_ansi(&log);
        assert!(
            plain.contains(&format!("repeated_speakers={}", repeats.len())),
            "{plain}"
        );
    }
    assert_no_services(&prefix);
}

/// `text` without its terminal colour codes (`ESC [ … m`).
fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            chars.by_ref().find(|c| *c == 'm');
        } else {
            out.push(c);
        }
    }
    out
}
