//! The configured `max_targets` bounds the IPC thread's scene and nothing
//! else. With room for two targets, a third is left out of the VFOA of
//! every frame the IPC thread corrects (immediate serving: a frame looking
//! straight at it is an aversion) until another target is removed, after
//! which the third is taken in and named. It still reaches the calibration
//! thread, whose scene, like `gazecal eval`'s, has no bound: ordered
//! serving, whose VFOA that thread names, names the third target from the
//! start.

use crate::common;

use common::{unique_prefix, Input, ServiceProcess};
use gazecal_clients::transport;
use gazecal_engine::geometry::{head_rotation, target_direction};
use gazecal_ipc_types::{
    qos, CorrectedGaze, GazeFrame, Id, Payload, ServiceNames, TargetKind, TargetOp, TargetUpdate, VfoaKind,
};
use nalgebra::Point3;
use std::time::Duration;

const EYE: [f64; 3] = [0.0, 1.2, 0.0];
const HEAD: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

/// Three targets 2.5 m away, 40° apart seen from the viewer's eye.
fn position(name: &str) -> [f64; 3] {
    let angle: f64 = match name {
        "a" => -40.0,
        "b" => 0.0,
        _ => 40.0,
    };
    let r = angle.to_radians();
    [2.5 * r.sin(), 1.2, 2.5 * r.cos()]
}

fn target(name: &str, t: f64, op: TargetOp) -> TargetUpdate {
    let mut u = TargetUpdate::ZEROED;
    u.t = t;
    u.id = Id::new(name).unwrap();
    u.op = op.code();
    if op == TargetOp::Update {
        u.kind = TargetKind::Object.code();
        u.pos = position(name);
    }
    u
}

/// A frame of the viewer looking exactly at `name`'s position.
fn looking_at(name: &str, t: f64, sequence: u64) -> GazeFrame {
    let rotation = head_rotation(HEAD).unwrap();
    let gaze = target_direction(&Point3::from(EYE), &rotation, &Point3::from(position(name))).unwrap();
    let mut frame = common::still_frame(Id::new("viewer").unwrap(), t, sequence);
    frame.eye = EYE;
    frame.head_rot = HEAD;
    frame.gaze = [gaze.x, gaze.y];
    frame
}

fn vfoa(c: &CorrectedGaze) -> Option<String> {
    (c.vfoa_kind == VfoaKind::Target.code()).then(|| c.vfoa_target.as_str().unwrap_or("?").to_owned())
}

#[test]
fn a_target_beyond_max_targets_is_left_out_of_the_vfoa_until_one_is_removed() {
    beyond_max_targets(false);
}

#[test]
fn ordered_serving_sees_every_target() {
    beyond_max_targets(true);
}

fn beyond_max_targets(ordered: bool) {
    let args: &[&str] = if ordered { &["--ordered"] } else { &[] };
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("service.toml");
    std::fs::write(&config, "max_targets = 2\n[wake]\npolicy = \"blocking\"\n").unwrap();
    let prefix = unique_prefix("scene-capacity");
    let names = ServiceNames::new(&prefix).unwrap();
    let service = ServiceProcess::start(&prefix, args, Some(&config));

    let node = transport::node("scene-capacity-test").unwrap();
    let subscriber = common::corrected_subscriber(&node, &names);
    let mut targets = Input::<TargetUpdate>::open(&node, names.targets(), &qos::TARGETS);
    let gaze = Input::<GazeFrame>::open(&node, names.gaze(), &qos::GAZE);
    // The service connects new consumers of corrected gaze on its housekeeping round.
    std::thread::sleep(Duration::from_millis(300));

    let mut sequence = 0;
    let mut t = 1.0;
    let mut look = |name: &str, t: &mut f64| {
        // Targets sent before a frame are drained before it.
        std::thread::sleep(Duration::from_millis(50));
        sequence += 1;
        *t += 0.1;
        gaze.send(looking_at(name, *t, sequence));
        vfoa(&common::corrected_of(&subscriber, sequence).0)
    };

    for name in ["a", "b", "c"] {
        targets.queue(target(name, t, TargetOp::Update));
    }
    targets.flush();
    assert_eq!(look("a", &mut t).as_deref(), Some("a"));
    assert_eq!(look("b", &mut t).as_deref(), Some("b"));
    if ordered {
        assert_eq!(
            look("c", &mut t).as_deref(),
            Some("c"),
            "the calibration thread's scene holds c"
        );
    } else {
        assert_eq!(
            look("c", &mut t),
            None,
            "c did not fit: looking at it is an aversion"
        );
    }

    targets.send(target("a", t, TargetOp::Remove));
    targets.send(target("c", t, TargetOp::Update));
    assert_eq!(
        look("c", &mut t).as_deref(),
        Some("c"),
        "c fits once a is removed"
    );
    assert_eq!(look("a", &mut t), None, "a is gone");
    assert_eq!(look("b", &mut t).as_deref(), Some("b"));

    assert!(service.stop().success());
}
