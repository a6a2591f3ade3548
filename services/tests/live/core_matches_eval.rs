//! The calibration thread's state machine alone (no processes, no shared
//! memory), fed a simulated recording in file order: in ordered serving its
//! corrections equal the evaluation library's online loop frame for frame.
//! This pins the calibration logic; `live_matches_eval` adds the real
//! processes and the stream alignment.

use crate::common;

use common::simulate;
use gazecal_engine::geometry::angular_distance;
use gazecal_engine::prior::LabelConfig;
use gazecal_engine::{angles, ModelChoice};
use gazecal_eval::data::collect_recording;
use gazecal_eval::online::run_online;
use gazecal_eval::protocol::{task_seed, Method, Mode, Row};
use gazecal_eval::EvalConfig;
use gazecal_service::calib::Calibration;
use gazecal_service::messages::Outbound;
use gazecal_service::{ServiceConfig, Serving};
use gazecal_simulator::Scenario;
use std::collections::HashMap;

#[test]
fn ordered_calibration_equals_eval_online() {
    let dir = tempfile::tempdir().unwrap();
    let recording = simulate(dir.path(), "meeting.jsonl", Scenario::Meeting4, 11, 40.0);
    let config = ServiceConfig {
        serving: Serving::Ordered,
        ..ServiceConfig::default()
    };
    let mut core = Calibration::new(config);
    let mut live = Vec::new();
    let mut out = |o: Outbound| {
        if let Outbound::Corrected(c) = o {
            live.push(c);
        }
    };
    common::feed_calibration(&recording, &mut core, &mut out, true);

    let eval = EvalConfig {
        mode: Mode::Online,
        ..EvalConfig::default()
    };
    let mut expected = HashMap::new();
    for user in collect_recording(&recording, 30.0, LabelConfig::default(), 0).unwrap() {
        let row = Row {
            method: Method::Prior,
            model: Some(ModelChoice::Auto),
        };
        let seed = task_seed(eval.seed, 0, user.user_index, &row);
        let frames = &user.frames;
        run_online(&user.weak, ModelChoice::Auto, frames, &eval, seed, |i, c| {
            expected.insert(
                (user.name.clone(), frames.t[i].to_bits()),
                c.unwrap_or(frames.gaze[i]),
            );
        });
    }
    assert_eq!(live.len(), expected.len());
    let mut differ = Vec::new();
    for c in &live {
        let want = expected[&(c.user.to_string(), c.t.to_bits())];
        let d = angular_distance(want, angles(c.corrected[0], c.corrected[1]));
        if d > 1e-9 {
            differ.push((c.user.to_string(), c.t, d.to_degrees()));
        }
    }
    assert!(
        differ.is_empty(),
        "{} frames differ, first {:?}",
        differ.len(),
        &differ[..differ.len().min(5)]
    );
}
