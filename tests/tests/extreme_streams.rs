//! Valid but extreme input streams never produce NaN or infinity.
//!
//! Angles at the edges of their ranges (yaw ±π, pitch ±π/2, ±0, subnormal),
//! every sample on one target, coincident targets, the same sample over and
//! over, targets at 1e-300 … 1e300 m, timestamps from 0 to 1e300, bursts at
//! one instant and very long silences go through
//! - the engine's `OnlineCalibrator`, for every `ModelKind` and the automatic
//!   choice, sample by sample, and
//! - the evaluation's `SessionAdapter` with the weak labellers (both priors),
//!   feeding one calibrator per model choice and user, as `gazecal eval
//!   --mode online` and the service do.
//!
//! Every target view, label, fitted parameter and corrected gaze must be
//! finite; every refit either succeeds or fails with the `FitError` its
//! situation calls for (never `InvalidConfig`, never `Degenerate` for `Cst`
//! or a ridge model, `NotEnoughData` only below the minimal subset).

use std::f64::consts::{FRAC_PI_2, PI};

use gazecal_engine::geometry::direction;
use gazecal_engine::metrics::Annotation;
use gazecal_engine::prior::{LabelConfig, Labelled, UserFrame};
use gazecal_engine::{
    angles, seeded_rng, Angles, EngineRng, Fit, FitError, ModelChoice, ModelKind, OnlineCalibrator,
    OnlineConfig, RefitPolicy, Sample, TargetId, TargetView,
};
use gazecal_eval::session::{LabelSource, SessionAdapter, SessionSink};
use gazecal_recording::{ActionKind, Header, Record, RecordingWriter, TargetKind, TruthVfoa};
use proptest::prelude::*;

/// Every model choice a calibrator can have.
fn choices() -> Vec<ModelChoice> {
    std::iter::once(ModelChoice::Auto)
        .chain(ModelKind::ALL.map(ModelChoice::Fixed))
        .collect()
}

fn finite(a: Angles) -> bool {
    a.x.is_finite() && a.y.is_finite()
}

fn in_range(a: Angles) -> bool {
    a.x.abs() <= PI && a.y.abs() <= FRAC_PI_2
}

/// A value in `[-limit, limit]`, often exactly at an edge or a special value.
fn edge(limit: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(limit),
        Just(-limit),
        Just(0.0),
        Just(-0.0),
        Just(5e-324),
        Just(-1e-300),
        Just(limit * (1.0 - f64::EPSILON)),
        -limit..=limit,
    ]
}

/// A `[yaw, pitch]` anywhere in range, often at an edge.
fn edge_angles() -> impl Strategy<Value = Angles> {
    (edge(PI), edge(FRAC_PI_2)).prop_map(|(y, p)| angles(y, p))
}

/// A start time and the gaps between consecutive events: bursts (0),
/// frame rate, nanoseconds, long silences, from giant and tiny origins.
fn clock(n: usize) -> impl Strategy<Value = Vec<f64>> {
    let origin = prop_oneof![
        Just(0.0),
        Just(5e-324),
        Just(1.0),
        Just(1e9),
        Just(1e15),
        Just(1e300)
    ];
    let gap = prop_oneof![
        3 => Just(1.0 / 30.0),
        2 => Just(0.0),
        1 => Just(1e-9),
        1 => Just(1e6),
        1 => 0.0..2.0f64,
    ];
    (origin, prop::collection::vec(gap, n)).prop_map(|(t0, gaps)| {
        let mut t = t0;
        gaps.iter()
            .map(|g| {
                t += g;
                t
            })
            .collect()
    })
}

/// How a sample stream is degenerate, if at all.
#[derive(Debug, Clone, Copy)]
enum Shape {
    /// Samples drawn from a small pool.
    Pool,
    /// One sample, repeated.
    Repeated,
    /// Every sample labelled with the same target.
    OneTarget,
    /// Two labels that share one target direction.
    Coincident,
}

/// A stream of timed samples of one of the [`Shape`]s.
fn sample_stream() -> impl Strategy<Value = Vec<(f64, Sample)>> {
    let sample = (edge_angles(), edge_angles(), edge_angles(), 0u32..4).prop_map(|(g, h, t, l)| Sample {
        gaze: g,
        head: h,
        target: t,
        label: TargetId(l),
    });
    let shape = prop_oneof![
        Just(Shape::Pool),
        Just(Shape::Repeated),
        Just(Shape::OneTarget),
        Just(Shape::Coincident)
    ];
    (prop::collection::vec(sample, 1..8), shape, 0usize..120)
        .prop_flat_map(|(pool, shape, n)| {
            let picks = prop::collection::vec(any::<prop::sample::Index>(), n);
            (Just(pool), Just(shape), picks, clock(n))
        })
        .prop_map(|(pool, shape, picks, times)| {
            picks
                .iter()
                .zip(times)
                .enumerate()
                .map(|(k, (pick, t))| {
                    let mut s = match shape {
                        Shape::Repeated => pool[0],
                        _ => pool[pick.index(pool.len())],
                    };
                    match shape {
                        Shape::OneTarget => s.label = TargetId(0),
                        Shape::Coincident => {
                            s.target = pool[0].target;
                            s.label = TargetId((k % 2) as u32);
                        }
                        Shape::Pool | Shape::Repeated => {}
                    }
                    (t, s)
                })
                .collect()
        })
}

/// A calibrator as the tests run it: refits often, on count and on time.
fn calibrator(choice: ModelChoice, seed: u64) -> OnlineCalibrator<EngineRng> {
    let config = OnlineConfig {
        nmin: 5,
        nmax: Some(64),
        refit: RefitPolicy {
            every_samples: Some(8),
            every_seconds: Some(0.5),
        },
        model: choice,
        ..OnlineConfig::default()
    };
    OnlineCalibrator::new(config, seeded_rng(seed))
}

/// Checks one refit outcome of a calibrator fitting `choice` on `n` samples.
fn check_refit(outcome: &Result<Fit, FitError>, choice: ModelChoice, n: usize) -> Result<(), TestCaseError> {
    match outcome {
        Ok(fit) => {
            prop_assert!(
                fit.params.is_finite(),
                "{:?}: non-finite parameters {:?}",
                choice,
                fit.params
            );
            prop_assert!(fit.median_sq_residual.iter().all(|m| m.is_finite() && *m >= 0.0));
            prop_assert_eq!(fit.n_samples, n);
        }
        Err(FitError::NotEnoughData { have, need, .. }) => prop_assert!(have < need && *have == n),
        Err(FitError::Degenerate { model, .. }) => {
            prop_assert!(
                *model != ModelKind::Cst && !model.regularised(),
                "{} is well posed on any set, yet Degenerate",
                model
            );
        }
        Err(e @ FitError::InvalidConfig(_)) => prop_assert!(false, "{:?}: {}", choice, e),
    }
    Ok(())
}

/// Feeds `stream` to a fresh calibrator of every model choice.
fn run_calibrators(stream: &[(f64, Sample)], seed: u64) -> Result<(), TestCaseError> {
    for choice in choices() {
        let mut cal = calibrator(choice, seed);
        for (t, sample) in stream {
            prop_assert!(cal.add_sample(*sample).is_ok());
            if let Some(outcome) = cal.refit_if_due(*t) {
                check_refit(&outcome, choice, cal.set().len())?;
            }
            if let Some(params) = cal.params() {
                prop_assert!(params.is_finite());
                let corrected = cal.correct(sample.gaze, sample.head);
                prop_assert!(
                    corrected.is_some_and(finite),
                    "{:?}: corrected {:?}",
                    choice,
                    corrected
                );
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn online_calibrators_stay_finite_on_extreme_samples(stream in sample_stream(), seed in any::<u64>()) {
        run_calibrators(&stream, seed)?;
    }
}

// ------------------------------------------------------------------------------------------
// whole recordings through the session adapter

/// One user's calibrators, one per model choice.
struct UserCalibrators {
    calibrators: Vec<(ModelChoice, OnlineCalibrator<EngineRng>)>,
}

/// The sink: checks every view and label, calibrates, checks every fit and
/// correction. Violations are collected (a sink cannot return errors).
#[derive(Default)]
struct Checker {
    users: Vec<UserCalibrators>,
    labels: usize,
    fits: usize,
    violations: Vec<String>,
}

impl Checker {
    fn violation(&mut self, what: String) {
        if self.violations.len() < 10 {
            self.violations.push(what);
        }
    }
}

impl SessionSink for Checker {
    fn user_added(&mut self, user: usize, _id: TargetId, _name: &str) {
        let calibrators = choices()
            .into_iter()
            .map(|c| (c, calibrator(c, user as u64)))
            .collect();
        self.users.push(UserCalibrators { calibrators });
    }

    fn frame(&mut self, user: usize, frame: &UserFrame, targets: &[TargetView]) {
        for view in targets {
            if !in_range(view.direction) {
                self.violation(format!("view {view:?} at t = {}", frame.t));
            }
        }
        let mut bad = Vec::new();
        for (choice, cal) in &self.users[user].calibrators {
            if let Some(corrected) = cal.correct(frame.gaze, frame.head) {
                if !finite(corrected) {
                    bad.push(format!("{choice:?}: corrected {corrected:?} of {frame:?}"));
                }
            }
        }
        bad.into_iter().for_each(|b| self.violation(b));
    }

    fn label(&mut self, user: usize, label: &Labelled, _source: LabelSource) {
        self.labels += 1;
        if !label.sample.is_finite() || !in_range(label.sample.target) {
            self.violation(format!("label {label:?}"));
        }
        let mut bad = Vec::new();
        for (choice, cal) in &mut self.users[user].calibrators {
            if cal.add_sample(label.sample).is_err() {
                bad.push(format!("{choice:?}: refused label {label:?}"));
            }
            if let Some(outcome) = cal.refit_if_due(label.t) {
                self.fits += 1;
                if let Err(e) = check_refit(&outcome, *choice, cal.set().len()) {
                    bad.push(e.to_string());
                }
            }
        }
        bad.into_iter().for_each(|b| self.violation(b));
    }

    fn truth(&mut self, _user: usize, annotation: &Annotation) {
        if annotation.gaze.is_some_and(|g| !finite(g)) {
            self.violation(format!("truth {annotation:?}"));
        }
    }
}

/// What happens at one step of a generated session.
#[derive(Debug, Clone)]
enum Event {
    /// A gaze frame of user `user` (index), with these angles and a head
    /// rotation about the vertical axis by `turn` (quaternion norm `norm`).
    Frame {
        user: usize,
        gaze: Angles,
        head: Angles,
        turn: f64,
        norm: f64,
        blink: bool,
        truth: Option<usize>,
    },
    /// Target `target` (index) starts or stops speaking.
    Speech { target: usize, speaking: bool },
    /// User `user` grasps or releases target `target`, at a given position
    /// (distance from the eye along the target's direction) or at its own.
    Action {
        user: usize,
        target: usize,
        at: Option<f64>,
        grasp: bool,
    },
    /// Target `target` moves to distance `distance` in direction `dir`.
    Move {
        target: usize,
        dir: Angles,
        distance: f64,
    },
}

/// Target distances from 1e-300 m to 1e300 m.
fn distance() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(1e-300),
        Just(1e-9),
        Just(0.5),
        Just(2.0),
        Just(1e9),
        Just(1e300),
        1e-3..1e3f64
    ]
}

/// A direction in front of the user (mostly inside the physical constraint,
/// so that labels come), sometimes at the edges.
fn front() -> impl Strategy<Value = Angles> {
    prop_oneof![
        4 => (-0.45..0.45f64, -0.45..0.45f64).prop_map(|(y, p)| angles(y, p)),
        1 => edge_angles(),
    ]
}

fn event(users: usize, targets: usize) -> impl Strategy<Value = Event> {
    let norm = prop_oneof![Just(1.0), Just(1.0099), Just(0.9901)];
    let turn = prop_oneof![3 => Just(0.0), 1 => Just(PI), 1 => -0.3..0.3f64];
    let truth = prop::option::of(0..targets);
    prop_oneof![
        6 => (0..users, edge_angles(), edge_angles(), turn, norm, prop::bool::weighted(0.1), truth)
            .prop_map(|(user, gaze, head, turn, norm, blink, truth)| Event::Frame {
                user, gaze, head, turn, norm, blink, truth
            }),
        2 => (0..targets, any::<bool>()).prop_map(|(target, speaking)| Event::Speech { target, speaking }),
        1 => (0..users, 0..targets, prop::option::of(distance()), any::<bool>())
            .prop_map(|(user, target, at, grasp)| Event::Action { user, target, at, grasp }),
        1 => (0..targets, front(), distance())
            .prop_map(|(target, dir, distance)| Event::Move { target, dir, distance }),
    ]
}

/// A generated session: users, initial target placements, events, times.
#[derive(Debug, Clone)]
struct Session {
    eyes: Vec<[f64; 3]>,
    /// Initial direction and distance of each target from the first eye; a
    /// `None` direction puts the target exactly where target 0 is
    /// (coincident targets).
    targets: Vec<(Option<Angles>, f64)>,
    events: Vec<Event>,
    times: Vec<f64>,
}

fn session() -> impl Strategy<Value = Session> {
    let eye = prop_oneof![
        Just([0.0, 1.2, 0.0]),
        Just([1e5, -1e5, 3.0]),
        Just([0.5, 1.1, -0.2])
    ];
    (1usize..3, 1usize..4)
        .prop_flat_map(move |(users, targets)| {
            let eyes = prop::collection::vec(eye.clone(), users);
            let placements =
                prop::collection::vec((prop::option::weighted(0.8, front()), distance()), targets);
            (
                eyes,
                placements,
                prop::collection::vec(event(users, targets), 0..100),
            )
        })
        .prop_flat_map(|(eyes, targets, events)| {
            let n = events.len();
            (Just(eyes), Just(targets), Just(events), clock(n))
        })
        .prop_map(|(eyes, targets, events, times)| Session {
            eyes,
            targets,
            events,
            times,
        })
}

fn position(eye: [f64; 3], dir: Angles, distance: f64) -> [f64; 3] {
    let d = direction(dir) * distance;
    [eye[0] + d.x, eye[1] + d.y, eye[2] + d.z]
}

/// The session as records (targets `t0`…, users `u0`…; the first target is a
/// person, the others objects).
fn records(s: &Session) -> Vec<Record> {
    let t0 = s.times.first().copied().unwrap_or(0.0);
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut out = Vec::new();
    for (k, (dir, dist)) in s.targets.iter().enumerate() {
        let pos = match dir {
            Some(dir) => position(s.eyes[0], *dir, *dist),
            None => positions.first().copied().unwrap_or(s.eyes[0]),
        };
        positions.push(pos);
        out.push(target_record(t0, k, pos));
    }
    let mut last_frame: Vec<Option<f64>> = vec![None; s.eyes.len()];
    for (event, &t) in s.events.iter().zip(&s.times) {
        match event {
            Event::Frame {
                user,
                gaze,
                head,
                turn,
                norm,
                blink,
                truth,
            } => {
                let (sin, cos) = (turn / 2.0).sin_cos();
                out.push(Record::Gaze {
                    t,
                    user: format!("u{user}"),
                    eye: s.eyes[*user],
                    head_rot: [cos * norm, 0.0, sin * norm, 0.0],
                    gaze: [gaze.x, gaze.y],
                    head: [head.x, head.y],
                    blink: *blink,
                });
                last_frame[*user] = Some(t);
                out.push(Record::Truth {
                    t,
                    user: format!("u{user}"),
                    vfoa: match truth {
                        Some(k) => TruthVfoa::Target(format!("t{k}")),
                        None => TruthVfoa::Aversion,
                    },
                    gaze: truth.is_none().then_some([gaze.x, gaze.y]),
                });
            }
            Event::Speech { target, speaking } => out.push(Record::Speech {
                t,
                id: format!("t{target}"),
                speaking: *speaking,
            }),
            Event::Action {
                user,
                target,
                at,
                grasp,
            } => out.push(Record::Action {
                t,
                user: format!("u{user}"),
                object: format!("t{target}"),
                action: if *grasp {
                    ActionKind::Grasp
                } else {
                    ActionKind::Release
                },
                pos: at.map(|d| position(s.eyes[*user], angles(0.1, -0.2), d)),
            }),
            Event::Move {
                target,
                dir,
                distance,
            } => {
                let pos = position(s.eyes[0], *dir, *distance);
                positions[*target] = pos;
                out.push(target_record(t, *target, pos));
            }
        }
    }
    out
}

fn target_record(t: f64, k: usize, pos: [f64; 3]) -> Record {
    Record::Target {
        t,
        id: format!("t{k}"),
        kind: if k == 0 {
            TargetKind::Person
        } else {
            TargetKind::Object
        },
        pos,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    #[test]
    fn session_adapter_and_calibrators_stay_finite_on_extreme_sessions(s in session()) {
        let records = records(&s);
        // The generated stream is a valid recording: the writer (the
        // reader's validator) accepts every record.
        let mut writer = RecordingWriter::new(std::io::sink());
        writer.write_header(&Header::new("extreme")).expect("header");
        let mut adapter = SessionAdapter::new(LabelConfig::default());
        let mut checker = Checker::default();
        for record in &records {
            if let Err(e) = writer.write(record) {
                prop_assert!(false, "generated an invalid record {:?}: {}", record, e);
            }
            if let Err(e) = adapter.push(record, &mut checker) {
                prop_assert!(false, "the adapter refuses {:?}: {}", record, e);
            }
        }
        prop_assert!(checker.violations.is_empty(), "{}", checker.violations.join("\n"));
    }
}

/// The sessions above do reach the fits: a fixed extreme session (one
/// speaker at 1e9 m, bursts, giant timestamps) yields labels and refits,
/// so the properties are not vacuous.
#[test]
fn an_extreme_session_produces_labels_and_fits() {
    let frames = 60;
    let events: Vec<Event> = std::iter::once(Event::Speech {
        target: 0,
        speaking: true,
    })
    .chain((0..frames).map(|k| Event::Frame {
        user: 0,
        gaze: angles(
            if k % 2 == 0 { PI } else { -PI },
            FRAC_PI_2 * (k % 3) as f64 / 2.0,
        ),
        head: angles(
            ((k * 7) % 13) as f64 * 0.2 - 1.2,
            [-FRAC_PI_2, 0.3, -0.2, 0.9, 0.0][k % 5],
        ),
        turn: 0.0,
        norm: 1.0099,
        blink: false,
        truth: Some(0),
    }))
    .collect();
    let times = (0..events.len()).map(|k| 1e15 + (k / 10) as f64).collect();
    let s = Session {
        eyes: vec![[0.0, 1.2, 0.0]],
        targets: vec![(Some(angles(0.2, 0.1)), 1e9)],
        events,
        times,
    };
    let mut adapter = SessionAdapter::new(LabelConfig::default());
    let mut checker = Checker::default();
    for record in records(&s) {
        adapter.push(&record, &mut checker).expect("valid session");
    }
    assert!(checker.violations.is_empty(), "{:?}", checker.violations);
    assert_eq!(checker.labels, frames, "one conversation label per frame");
    assert!(checker.fits >= choices().len() * 2, "only {} fits", checker.fits);
    for (choice, cal) in &checker.users[0].calibrators {
        assert!(
            cal.params().is_some_and(|p| p.is_finite()),
            "{choice:?} not calibrated"
        );
    }
}
