//! Weak labels (method.md §3) on hand-made timelines: the conversation prior
//! (Eq. 7), the manipulation prior (Eq. 8) with its late events and frame
//! history, pooling, the physical and gaze-cue constraints, blinks and the
//! oracle labels. Every expected label set is written out by hand.

use gazecal_engine::constraint::{Constraints, PhysicalConstraint};
use gazecal_engine::geometry::{direction, target_direction};
use gazecal_engine::prior::{
    conversation_label, oracle_label, LabelConfig, Labelled, SpeakingState, UserFrame, WeakLabeller,
};
use gazecal_engine::{angles, Angles, TargetId, TargetView};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use std::collections::BTreeSet;

const FPS: f64 = 30.0;
const USER: TargetId = TargetId(0);
const A: TargetId = TargetId(1);
const B: TargetId = TargetId(2);
/// Speaks, but is not one of the user's targets.
const C: TargetId = TargetId(3);

fn deg(x: f64) -> f64 {
    x.to_radians()
}

fn t_of(k: usize) -> f64 {
    k as f64 / FPS
}

/// Frame `k`: gaze, head pose, eye and head rotation all vary with `k`, so a
/// label computed from the wrong frame shows.
fn frame(k: usize) -> UserFrame {
    let kf = k as f64;
    let head_yaw = deg(-10.0 + 0.25 * kf);
    let head_pitch = deg(4.0 - 0.1 * kf);
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), head_yaw);
    let pitch = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -head_pitch);
    UserFrame {
        t: t_of(k),
        gaze: angles(deg(0.1 * kf - 3.0), deg(2.0 - 0.05 * kf)),
        head: angles(head_yaw, head_pitch),
        eye: Point3::new(0.002 * kf, 1.2 + 0.001 * kf, -0.003 * kf),
        head_rot: yaw * pitch,
        blink: false,
    }
}

fn blinking(k: usize) -> UserFrame {
    UserFrame {
        blink: true,
        ..frame(k)
    }
}

fn targets() -> Vec<TargetView> {
    vec![
        TargetView {
            id: A,
            direction: angles(deg(-20.0), deg(2.0)),
        },
        TargetView {
            id: B,
            direction: angles(deg(15.0), deg(-5.0)),
        },
    ]
}

fn conversation_only(constraints: Constraints) -> LabelConfig {
    LabelConfig {
        conversation: true,
        manipulation: false,
        constraints,
        ..LabelConfig::default()
    }
}

fn manipulation_only() -> LabelConfig {
    LabelConfig {
        conversation: false,
        manipulation: true,
        constraints: Constraints::none(),
        ..LabelConfig::default()
    }
}

/// Frame indices and labels of a list of labelled samples.
fn frames_and_labels(labels: &[Labelled]) -> Vec<(usize, TargetId)> {
    labels
        .iter()
        .map(|l| ((l.t * FPS).round() as usize, l.sample.label))
        .collect()
}

fn range_with(r: std::ops::RangeInclusive<usize>, label: TargetId) -> Vec<(usize, TargetId)> {
    r.map(|k| (k, label)).collect()
}

#[test]
fn speaking_state_tracks_who_speaks() {
    let mut s = SpeakingState::new();
    assert!(s.speakers().is_empty());
    s.set(A, true);
    s.set(A, true);
    assert_eq!(s.speakers(), &[A]);
    s.set(B, true);
    let mut both = s.speakers().to_vec();
    both.sort();
    assert_eq!(both, vec![A, B]);
    s.set(A, false);
    s.set(C, false);
    assert_eq!(s.speakers(), &[B]);
    s.set(B, false);
    assert!(s.speakers().is_empty());
}

#[test]
fn conversation_label_needs_exactly_one_other_speaker_who_is_a_target() {
    let t = targets();
    assert_eq!(conversation_label(USER, &[], &t), None);
    assert_eq!(conversation_label(USER, &[A], &t), Some(t[0]));
    assert_eq!(conversation_label(USER, &[B], &t), Some(t[1]));
    assert_eq!(conversation_label(USER, &[A, B], &t), None, "overlap");
    assert_eq!(conversation_label(USER, &[USER], &t), None, "the user alone");
    assert_eq!(
        conversation_label(USER, &[USER, A], &t),
        None,
        "user with another"
    );
    assert_eq!(
        conversation_label(USER, &[A, USER], &t),
        None,
        "user with another"
    );
    assert_eq!(conversation_label(USER, &[C], &t), None, "not a target");
    assert_eq!(conversation_label(USER, &[A], &[]), None, "no targets");
    // The user is never their own target, even if listed.
    let with_self = [TargetView {
        id: USER,
        direction: angles(0.0, 0.0),
    }];
    assert_eq!(conversation_label(USER, &[USER], &with_self), None);
}

/// A hand-made timeline of speech events, given as (frame index, person,
/// starts speaking) and applied just before that frame.
fn run_conversation(
    events: &[(usize, TargetId, bool)],
    blinks: &[usize],
    frames: usize,
    labeller: &mut WeakLabeller,
    targets: &[TargetView],
) -> Vec<Labelled> {
    let mut state = SpeakingState::new();
    let mut out = Vec::new();
    for k in 0..frames {
        for &(at, person, on) in events {
            if at == k {
                state.set(person, on);
            }
        }
        let f = if blinks.contains(&k) {
            blinking(k)
        } else {
            frame(k)
        };
        if let Some(l) = labeller.on_frame(&f, state.speakers(), targets) {
            out.push(l);
        }
    }
    out
}

#[test]
fn conversation_timeline_labels_exactly_the_single_speaker_frames() {
    let events = [
        // A alone: frames 15..45.
        (15, A, true),
        (45, A, false),
        // A alone 60..75, A and B together 75..90, B alone 90..105.
        (60, A, true),
        (75, B, true),
        (90, A, false),
        (105, B, false),
        // The user alone: nothing.
        (120, USER, true),
        (135, USER, false),
        // User alone 150..156, user and A 156..168, A alone 168..180.
        (150, USER, true),
        (156, A, true),
        (168, USER, false),
        (180, A, false),
        // C is not a target: nothing.
        (195, C, true),
        (210, C, false),
        // B alone 225..240, blinking 230..233.
        (225, B, true),
        (240, B, false),
    ];
    let blinks = [5, 20, 21, 230, 231, 232];
    let t = targets();
    let mut labeller = WeakLabeller::new(USER, conversation_only(Constraints::default()));
    let got = run_conversation(&events, &blinks, 255, &mut labeller, &t);

    let mut want = Vec::new();
    want.extend(range_with(15..=19, A));
    want.extend(range_with(22..=44, A));
    want.extend(range_with(60..=74, A));
    want.extend(range_with(90..=104, B));
    want.extend(range_with(168..=179, A));
    want.extend(range_with(225..=229, B));
    want.extend(range_with(233..=239, B));
    assert_eq!(frames_and_labels(&got), want);

    // Each sample carries its own frame's gaze and head and the speaker's direction.
    for l in &got {
        let k = (l.t * FPS).round() as usize;
        let f = frame(k);
        assert_eq!(l.t, f.t);
        assert_eq!(l.sample.gaze, f.gaze);
        assert_eq!(l.sample.head, f.head);
        let view = t.iter().find(|v| v.id == l.sample.label).unwrap();
        assert_eq!(l.sample.target, view.direction);
    }
}

#[test]
fn conversation_prior_off_gives_nothing() {
    let config = LabelConfig {
        conversation: false,
        ..LabelConfig::default()
    };
    let mut labeller = WeakLabeller::new(USER, config);
    let got = run_conversation(&[(0, A, true)], &[], 60, &mut labeller, &targets());
    assert!(got.is_empty());
}

/// Feeds frames `0..=last` (blinking at `blinks`) to `labeller`, with nobody speaking.
fn feed(labeller: &mut WeakLabeller, last: usize, blinks: &[usize]) {
    for k in 0..=last {
        let f = if blinks.contains(&k) {
            blinking(k)
        } else {
            frame(k)
        };
        assert_eq!(labeller.on_frame(&f, &[], &targets()), None);
    }
}

fn action(labeller: &WeakLabeller, t0: f64, pos: &Point3<f64>, label: TargetId) -> Vec<Labelled> {
    let mut out = Vec::new();
    labeller.on_action(t0, pos, label, |l| out.push(l));
    out
}

/// Checks that every sample is that of its own frame, towards `pos` from that
/// frame's eye with that frame's head rotation.
fn assert_directions_from_own_frame(labels: &[Labelled], pos: &Point3<f64>) {
    for l in labels {
        let k = (l.t * FPS).round() as usize;
        let f = frame(k);
        assert_eq!(l.t, f.t, "frame {k}");
        assert_eq!(l.sample.gaze, f.gaze, "frame {k}");
        assert_eq!(l.sample.head, f.head, "frame {k}");
        let want = target_direction(&f.eye, &f.head_rot, pos).unwrap();
        assert!(
            (l.sample.target - want).abs().max() < 1e-14,
            "frame {k}: {:?} vs {:?}",
            l.sample.target,
            want
        );
        // And, independently of target_direction: rotating the label out of the
        // HCS points from the eye at the object.
        let world = f.head_rot * direction(l.sample.target);
        let towards = (pos - f.eye).normalize();
        assert!((world - towards).norm() < 1e-12, "frame {k}");
    }
}

#[test]
fn manipulation_labels_the_window_before_a_late_event() {
    let pos = Point3::new(0.3, 0.9, 0.8);
    let obj = TargetId(7);
    // Event at t0 = 2.0 (frame 60), arriving after frames up to t = 80/30.
    let mut labeller = WeakLabeller::new(USER, manipulation_only());
    feed(&mut labeller, 80, &[]);
    let got = action(&labeller, 2.0, &pos, obj);
    // [1.0, 1.4] = frames 30/30 … 42/30, both edges included.
    assert_eq!(frames_and_labels(&got), range_with(30..=42, obj));
    assert_directions_from_own_frame(&got, &pos);

    // An event time computed as a frame index: t0 = 61/30, window [31/30, 43/30].
    let got = action(&labeller, t_of(61), &pos, obj);
    assert_eq!(frames_and_labels(&got), range_with(31..=43, obj));
    assert_directions_from_own_frame(&got, &pos);

    // Half a frame later: the edges fall between frames, 31/30 … 42/30.
    let got = action(&labeller, 2.0 + 0.5 / FPS, &pos, obj);
    assert_eq!(frames_and_labels(&got), range_with(31..=42, obj));

    // Non-round event times: t0 = 2.37 → [1.37, 1.77] = frames 42 (1.4) … 53 (1.7667).
    let got = action(&labeller, 2.37, &pos, obj);
    assert_eq!(frames_and_labels(&got), range_with(42..=53, obj));
}

#[test]
fn manipulation_window_edges_are_inclusive_at_many_event_times() {
    let pos = Point3::new(-0.2, 1.0, 1.5);
    let mut labeller = WeakLabeller::new(USER, manipulation_only());
    feed(&mut labeller, 100, &[]);
    // Events exactly on frames k0 = 71 … 90 (t0 = k0/30; frames from
    // 100/30 − 2 s = 40/30 on are still kept): frames k0 − 30 … k0 − 18.
    for k0 in 71..=90 {
        let got = action(&labeller, t_of(k0), &pos, TargetId(9));
        assert_eq!(
            frames_and_labels(&got),
            range_with(k0 - 30..=k0 - 18, TargetId(9)),
            "event at frame {k0}"
        );
    }
}

#[test]
fn manipulation_only_labels_frames_still_in_the_history() {
    let pos = Point3::new(0.1, 1.0, 1.0);
    let obj = TargetId(7);
    // The event arrives promptly: frames up to t0 = 2.0 only. Everything is kept.
    let config = LabelConfig {
        event_delay: 0.21,
        ..manipulation_only()
    };
    let mut prompt = WeakLabeller::new(USER, config);
    feed(&mut prompt, 60, &[]);
    assert_eq!(
        frames_and_labels(&action(&prompt, 2.0, &pos, obj)),
        range_with(30..=42, obj)
    );

    // The event arrives after frame 75 (t = 2.5): frames older than
    // 2.5 − 1.0 − 0.21 = 1.29 s are gone, so only 39/30 … 42/30 remain.
    let mut late = WeakLabeller::new(USER, config);
    feed(&mut late, 75, &[]);
    let got = action(&late, 2.0, &pos, obj);
    assert_eq!(frames_and_labels(&got), range_with(39..=42, obj));
    assert_directions_from_own_frame(&got, &pos);

    // Much later still: nothing left of the window.
    let mut later = WeakLabeller::new(USER, config);
    feed(&mut later, 120, &[]);
    assert!(action(&later, 2.0, &pos, obj).is_empty());
}

#[test]
fn manipulation_history_capacity_bounds_what_is_kept() {
    let pos = Point3::new(0.1, 1.0, 1.0);
    let config = LabelConfig {
        history_capacity: 5,
        event_delay: 100.0,
        ..manipulation_only()
    };
    let mut labeller = WeakLabeller::new(USER, config);
    feed(&mut labeller, 42, &[]);
    // Only frames 38 … 42 are kept.
    assert_eq!(
        frames_and_labels(&action(&labeller, 2.0, &pos, TargetId(4))),
        range_with(38..=42, TargetId(4))
    );
}

#[test]
fn manipulation_events_of_two_objects_label_their_own_windows() {
    let cup = (TargetId(7), Point3::new(0.3, 0.9, 0.8));
    let box_ = (TargetId(8), Point3::new(-0.4, 0.85, 0.9));
    let mut labeller = WeakLabeller::new(USER, manipulation_only());
    feed(&mut labeller, 75, &[]);
    // Grasp of the cup at 2.0, release of the box at 2.3 ([1.3, 1.7] = frames 39 … 51).
    let grasp = action(&labeller, 2.0, &cup.1, cup.0);
    let release = action(&labeller, 2.3, &box_.1, box_.0);
    assert_eq!(frames_and_labels(&grasp), range_with(30..=42, cup.0));
    assert_eq!(frames_and_labels(&release), range_with(39..=51, box_.0));
    assert_directions_from_own_frame(&grasp, &cup.1);
    assert_directions_from_own_frame(&release, &box_.1);
    // Frames 39 … 42 are in both windows, with different directions.
    let a = grasp.iter().find(|l| (l.t * FPS).round() as usize == 40).unwrap();
    let b = release
        .iter()
        .find(|l| (l.t * FPS).round() as usize == 40)
        .unwrap();
    assert!((a.sample.target - b.sample.target).norm() > 0.1);
}

#[test]
fn manipulation_prior_off_gives_nothing() {
    let config = LabelConfig {
        manipulation: false,
        constraints: Constraints::none(),
        ..LabelConfig::default()
    };
    let mut labeller = WeakLabeller::new(USER, config);
    feed(&mut labeller, 75, &[]);
    assert!(action(&labeller, 2.0, &Point3::new(0.0, 1.0, 1.0), TargetId(7)).is_empty());
}

#[test]
fn blink_frames_are_never_labelled() {
    // Manipulation: blinks at 33 and 34 inside the window, 50 outside.
    let pos = Point3::new(0.3, 0.9, 0.8);
    let mut labeller = WeakLabeller::new(USER, manipulation_only());
    feed(&mut labeller, 70, &[33, 34, 50]);
    let got = action(&labeller, 2.0, &pos, TargetId(7));
    let want: Vec<_> = (30..=42)
        .filter(|k| *k != 33 && *k != 34)
        .map(|k| (k, TargetId(7)))
        .collect();
    assert_eq!(frames_and_labels(&got), want);

    // Conversation: a speaker throughout, every frame blinking.
    let mut labeller = WeakLabeller::new(USER, conversation_only(Constraints::none()));
    let t = targets();
    for k in 0..60 {
        assert_eq!(labeller.on_frame(&blinking(k), &[A], &t), None);
    }
}

#[test]
fn conversation_and_manipulation_labels_pool() {
    // Both priors on (the default), no constraint in the way: A speaks the
    // whole time and the user grasps an object at t0 = 2.0.
    let config = LabelConfig {
        constraints: Constraints::none(),
        ..LabelConfig::default()
    };
    let mut labeller = WeakLabeller::new(USER, config);
    let t = targets();
    let mut conversation = BTreeSet::new();
    for k in 0..=70 {
        if let Some(l) = labeller.on_frame(&frame(k), &[A], &t) {
            assert_eq!(l.sample.label, A);
            assert_eq!(l.sample.target, t[0].direction);
            conversation.insert((l.t * FPS).round() as usize);
        }
    }
    assert_eq!(conversation, (0..=70).collect::<BTreeSet<_>>());
    let pos = Point3::new(0.3, 0.9, 0.8);
    let manipulation = action(&labeller, 2.0, &pos, TargetId(7));
    assert_eq!(frames_and_labels(&manipulation), range_with(30..=42, TargetId(7)));
    // Frame 35 yields both labels.
    assert!(conversation.contains(&35));
    assert!(manipulation.iter().any(|l| (l.t * FPS).round() as usize == 35));
}

#[test]
fn physical_constraint_drops_conversation_labels_outside_the_bounds() {
    let d = deg;
    let views = |yaw: f64, pitch: f64| {
        [TargetView {
            id: A,
            direction: angles(d(yaw), d(pitch)),
        }]
    };
    // The default: ±30° on both axes.
    let mut labeller = WeakLabeller::new(USER, conversation_only(Constraints::default()));
    let cases = [
        ((29.0, 0.0), true),
        ((31.0, 0.0), false),
        ((-29.9, 29.9), true),
        ((-30.1, 0.0), false),
        ((0.0, -30.5), false),
        ((0.0, 30.5), false),
        ((25.0, -25.0), true),
    ];
    for (k, ((yaw, pitch), kept)) in cases.into_iter().enumerate() {
        let got = labeller.on_frame(&frame(k), &[A], &views(yaw, pitch));
        assert_eq!(got.is_some(), kept, "target at ({yaw}°, {pitch}°)");
    }
    // Asymmetric: looking down to −40° is fine, up only to 15°; yaw −10° … 35°.
    let asymmetric = Constraints {
        physical: Some(PhysicalConstraint {
            yaw_min: d(-10.0),
            yaw_max: d(35.0),
            pitch_min: d(-40.0),
            pitch_max: d(15.0),
        }),
        gaze_cue: None,
    };
    let mut labeller = WeakLabeller::new(USER, conversation_only(asymmetric));
    let cases = [
        ((0.0, -35.0), true),
        ((0.0, -41.0), false),
        ((0.0, 14.0), true),
        ((0.0, 20.0), false),
        ((33.0, 0.0), true),
        ((36.0, 0.0), false),
        ((-9.0, 0.0), true),
        ((-12.0, 0.0), false),
    ];
    for (k, ((yaw, pitch), kept)) in cases.into_iter().enumerate() {
        let got = labeller.on_frame(&frame(k), &[A], &views(yaw, pitch));
        assert_eq!(got.is_some(), kept, "asymmetric, target at ({yaw}°, {pitch}°)");
    }
}

#[test]
fn physical_constraint_applies_to_each_manipulation_frame_in_its_own_hcs() {
    // The head turns right by 1° per frame (HCS yaw of a fixed world direction
    // grows by 1° per frame); the object is at world yaw 20.5°, eye height, so
    // frame k sees it at yaw 20.5° + (k − 30)°: within 30° up to k = 39.
    let eye = Point3::new(0.0, 1.2, 0.0);
    let pos = eye + direction(angles(deg(20.5), 0.0)) * 1.0;
    let rot = |k: usize| UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -deg(k as f64 - 30.0));
    let config = LabelConfig {
        constraints: Constraints::default(),
        ..manipulation_only()
    };
    let mut labeller = WeakLabeller::new(USER, config);
    for k in 0..=70 {
        let f = UserFrame {
            eye,
            head_rot: rot(k),
            ..frame(k)
        };
        labeller.on_frame(&f, &[], &[]);
    }
    let got = action(&labeller, 2.0, &pos, TargetId(7));
    assert_eq!(frames_and_labels(&got), range_with(30..=39, TargetId(7)));
    for l in &got {
        let k = (l.t * FPS).round() as usize;
        let want_yaw = deg(20.5 + k as f64 - 30.0);
        assert!((l.sample.target.x - want_yaw).abs() < 1e-12, "frame {k}");
        assert!(l.sample.target.y.abs() < 1e-12, "frame {k}");
    }
}

#[test]
fn gaze_cue_constraint_drops_labels_far_from_the_gaze() {
    let cue = Constraints {
        physical: None,
        gaze_cue: Some(deg(20.0)),
    };
    let mut labeller = WeakLabeller::new(USER, conversation_only(cue));
    let at_origin = [TargetView {
        id: A,
        direction: angles(0.0, 0.0),
    }];
    let with_gaze = |k: usize, gaze: Angles| UserFrame { gaze, ..frame(k) };
    // The distance is angular, not per axis: (14°, 14°) is 19.7° away, (15°, 15°) 21.1°.
    let cases = [
        ((15.0, 0.0), true),
        ((25.0, 0.0), false),
        ((0.0, -19.0), true),
        ((0.0, 21.0), false),
        ((14.0, 14.0), true),
        ((15.0, 15.0), false),
    ];
    for (k, ((yaw, pitch), kept)) in cases.into_iter().enumerate() {
        let f = with_gaze(k, angles(deg(yaw), deg(pitch)));
        let got = labeller.on_frame(&f, &[A], &at_origin);
        assert_eq!(got.is_some(), kept, "gaze at ({yaw}°, {pitch}°)");
    }

    // The same on a manipulation label: the object's direction is compared with
    // the frame's own uncalibrated gaze.
    let config = LabelConfig {
        constraints: cue,
        ..manipulation_only()
    };
    let eye = Point3::new(0.0, 1.2, 0.0);
    let pos = eye + Vector3::new(0.0, 0.0, 1.0);
    let mut labeller = WeakLabeller::new(USER, config);
    for k in 0..=70 {
        // Frame k's gaze is at yaw (k − 19.5)°.
        let f = UserFrame {
            eye,
            head_rot: UnitQuaternion::identity(),
            gaze: angles(deg(k as f64 - 19.5), 0.0),
            ..frame(k)
        };
        labeller.on_frame(&f, &[], &[]);
    }
    // The object is straight ahead: within 20° of the gaze for k ≤ 39.
    let got = action(&labeller, 2.0, &pos, TargetId(7));
    assert_eq!(frames_and_labels(&got), range_with(30..=39, TargetId(7)));
}

#[test]
fn oracle_labels_ignore_blinks_and_unknown_targets() {
    let t = targets();
    let f = frame(10);
    let s = oracle_label(&f, Some(B), &t).expect("B is a target");
    assert_eq!(s.label, B);
    assert_eq!(s.target, t[1].direction);
    assert_eq!(s.gaze, f.gaze);
    assert_eq!(s.head, f.head);
    assert_eq!(oracle_label(&blinking(10), Some(B), &t), None, "blink");
    assert_eq!(oracle_label(&f, Some(C), &t), None, "not a current target");
    assert_eq!(oracle_label(&f, None, &t), None, "aversion / unannotated");
    assert_eq!(oracle_label(&f, Some(A), &[]), None, "no targets");
}
