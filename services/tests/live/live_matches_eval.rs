//! The real processes over real shared memory: the calibration service in
//! ordered serving, the three publisher processes replaying a simulated
//! meeting, and a consumer. The live corrected gaze must equal
//! `gazecal eval --mode online` (the same evaluation library code, run here
//! in-process on the same recording) frame for frame, and calibration must
//! lower the error against the truth.

use crate::common;

use common::{simulate, unique_prefix, ServiceProcess};
use gazecal_clients::consumer::{CorrectedStream, Wake};
use gazecal_clients::replay::{spawn_publishers, ReplayOptions};
use gazecal_engine::geometry::angular_distance;
use gazecal_engine::prior::LabelConfig;
use gazecal_engine::{angles, ModelChoice};
use gazecal_eval::data::collect_recording;
use gazecal_eval::online::run_online;
use gazecal_eval::protocol::{task_seed, Method, Mode, Row};
use gazecal_eval::EvalConfig;
use gazecal_simulator::Scenario;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// Largest difference allowed between live and offline-computed corrected
/// angles (radians): both run the same f64 code on bit-identical inputs, so
/// only the payload's yaw wrapping could differ.
const TOLERANCE: f64 = 1e-9;

#[test]
fn ordered_serving_equals_eval_online_and_lowers_the_error() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "meeting.jsonl", Scenario::Meeting4, 11, 40.0);
    let prefix = unique_prefix("live");

    let service = ServiceProcess::start(&prefix, &["--ordered"], None);
    let mut stream = CorrectedStream::open(&prefix, Wake::Blocking).unwrap();
    let publishers = spawn_publishers(&recording, 4.0, &prefix, &ReplayOptions::default()).unwrap();

    // Collect until the publishers are done and the stream has been quiet
    // for longer than the service's alignment lag.
    let mut live = Vec::new();
    let mut quiet_since = Instant::now();
    let mut publishers = Some(publishers);
    let started = Instant::now();
    loop {
        match stream.next(Duration::from_millis(50)).unwrap() {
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
    assert!(service.stop().success(), "the service exits cleanly on SIGINT");

    // The reference: eval's own data collection and online loop.
    let config = EvalConfig {
        mode: Mode::Online,
        ..EvalConfig::default()
    };
    let users = collect_recording(&recording, 30.0, LabelConfig::default(), 0).unwrap();
    let mut expected = HashMap::new();
    let mut truth = HashMap::new();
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
                let key = (user.name.clone(), frames.t[i].to_bits());
                expected.insert(key.clone(), (corrected, frames.gaze[i]));
                if let (Some(gaze), Some(gazecal_engine::Vfoa::Target(_))) =
                    (frames.truth_gaze[i], frames.vfoa[i])
                {
                    truth.insert(key, gaze);
                }
            },
        );
    }
    let served: std::collections::HashSet<_> =
        live.iter().map(|s| (s.user.to_string(), s.t.to_bits())).collect();
    let mut missing: Vec<_> = expected
        .keys()
        .filter(|k| !served.contains(*k))
        .map(|(u, t)| (u.clone(), f64::from_bits(*t)))
        .collect();
    missing.sort_by(|a, b| a.1.total_cmp(&b.1));
    assert!(missing.is_empty(), "frames never served: {missing:?}");
    assert_eq!(live.len(), expected.len(), "every frame was served exactly once");

    let (mut calibrated, mut raw_err, mut cal_err, mut scored) = (0, 0.0, 0.0, 0);
    // Every frame is compared (the first differences are reported together,
    // which says more than the first alone) and, once calibrated, scored.
    let mut mismatches: Vec<(String, f64, bool, bool, f64)> = Vec::new();
    for sample in &live {
        let key = (sample.user.to_string(), sample.t.to_bits());
        let (corrected, raw) = expected
            .get(&key)
            .unwrap_or_else(|| panic!("unexpected frame {key:?}"));
        let want = corrected.unwrap_or(*raw);
        let got = angles(sample.corrected[0], sample.corrected[1]);
        let diff = angular_distance(want, got);
        if diff >= TOLERANCE || sample.is_calibrated() != corrected.is_some() {
            mismatches.push((
                key.0.clone(),
                sample.t,
                sample.is_calibrated(),
                corrected.is_some(),
                diff.to_degrees(),
            ));
        }
        if corrected.is_some() {
            calibrated += 1;
            if let Some(t) = truth.get(&key) {
                raw_err += angular_distance(*raw, *t);
                cal_err += angular_distance(got, *t);
                scored += 1;
            }
        }
    }
    mismatches.sort_by(|a, b| a.1.total_cmp(&b.1));
    let shown: Vec<_> = mismatches.iter().take(8).collect();
    assert!(
        mismatches.is_empty(),
        "{} of {} frames differ (user, t, live calibrated, eval calibrated, °): first {shown:?}",
        mismatches.len(),
        live.len()
    );
    assert!(
        calibrated > live.len() / 2,
        "most frames are calibrated ({calibrated} of {})",
        live.len()
    );
    assert!(scored > 100);
    let (raw_err, cal_err) = (raw_err / scored as f64, cal_err / scored as f64);
    assert!(
        cal_err < 0.9 * raw_err,
        "calibration lowers the error: {:.2}° → {:.2}°",
        raw_err.to_degrees(),
        cal_err.to_degrees()
    );
}
