//! The frame loop: plans ahead, moves people and objects, and emits the
//! records of each 30 Hz frame in time order.

use gazecal_recording::{Header, Record, TargetKind, TruthVfoa};
use serde::Serialize;

use crate::attention::{Focus, FIXATION_JITTER_DEG};
use crate::blink::{Blinker, BLINK_RATE_PER_MIN};
use crate::conversation::Conversation;
use crate::estimator::{self, Estimator};
use crate::events::EventQueue;
use crate::geometry::{angles, deg, dir, quat_wxyz, Vec3};
use crate::head::{Head, HEAD_PITCH_SHARE, HEAD_YAW_SHARE};
use crate::manipulation::{Manipulation, TrueAction};
use crate::random::{gauss, stream, SimRng};
use crate::scenario::Scenario;
use crate::world::{self, TargetSlot, NOSE_OFFSET_HCS};

/// Gaze estimator frame rate, Hz: 30 (Kinect sensors at 30 fps in all
/// three datasets, paper Sec. 3).
pub const FPS: f64 = 30.0;
/// How far ahead turns and tasks are planned, seconds (so that delayed or
/// early detections can be emitted in time order).
pub const LOOKAHEAD_S: f64 = 8.0;

/// What a simulation produced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimSummary {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Simulated duration, seconds.
    pub duration_s: f64,
    /// User ids.
    pub users: Vec<String>,
    /// Records emitted (header excluded).
    pub records: u64,
    /// Gaze records (all users).
    pub gaze_frames: u64,
    /// Speech records.
    pub speech_records: u64,
    /// Action records (detections, including false ones).
    pub action_records: u64,
    /// True grasps and releases.
    pub true_actions: u64,
}

enum Task {
    Conversation(Box<Conversation>),
    Manipulation(Box<Manipulation>),
}

impl Task {
    fn new(scenario: Scenario, seed: u64, people: &[world::Person]) -> Task {
        if scenario.is_conversation() {
            Task::Conversation(Box::new(Conversation::new(
                scenario,
                seed,
                people.iter().map(|p| p.id.clone()).collect(),
            )))
        } else {
            Task::Manipulation(Box::new(Manipulation::new(scenario, seed, &people[0].id)))
        }
    }

    fn describe(&self) -> String {
        match self {
            Task::Conversation(c) => c.describe(),
            Task::Manipulation(m) => m.describe(),
        }
    }
}

fn duration(scenario: Scenario, duration_s: Option<f64>) -> f64 {
    match duration_s {
        Some(d) if d.is_finite() && d >= 0.0 => d,
        _ => scenario.default_duration_s(),
    }
}

/// The header of a simulated recording: name `<scenario>-seed<seed>`, notes
/// listing the main parameters.
pub fn header(scenario: Scenario, seed: u64, duration_s: Option<f64>) -> Header {
    let people = world::people(scenario);
    let task = Task::new(scenario, seed, &people);
    let e = estimator::setup(scenario);
    let mut h = Header::new(format!("{}-seed{}", scenario.name(), seed));
    h.notes = Some(format!(
        "gazecal-simulator {}: scenario {}, seed {}, {:.1} s at {} Hz, users {}; head share yaw {:?} pitch {:?}; blinks {}/min; estimator: bias sd {:?} deg, gain yaw {:?} pitch {:?}, noise t(3) scale {} deg, outliers {}, drift sd {} deg tau {} s, lighting every {} s sd {} deg; {}",
        env!("CARGO_PKG_VERSION"),
        scenario.name(),
        seed,
        duration(scenario, duration_s),
        FPS,
        people.iter().map(|p| p.id.as_str()).collect::<Vec<_>>().join(","),
        HEAD_YAW_SHARE,
        HEAD_PITCH_SHARE,
        BLINK_RATE_PER_MIN,
        e.bias_sd_deg,
        e.gain_yaw,
        e.gain_pitch,
        e.noise_scale_deg,
        e.outlier_share,
        e.drift_sd_deg,
        e.drift_tau_s,
        e.lighting_interval_s,
        e.lighting_sd_deg,
        task.describe()
    ));
    h
}

struct UserState {
    head: Head,
    blinker: Blinker,
    estimator: Estimator,
    rng: SimRng,
}

/// Runs the simulation, passing every record to `sink` in file order and
/// every true grasp/release to `observer` (before the frames it concerns).
pub fn simulate_observed<E>(
    scenario: Scenario,
    seed: u64,
    duration_s: Option<f64>,
    sink: &mut impl FnMut(Record) -> Result<(), E>,
    observer: &mut impl FnMut(&TrueAction),
) -> Result<SimSummary, E> {
    let duration = duration(scenario, duration_s);
    let people = world::people(scenario);
    let mut task = Task::new(scenario, seed, &people);
    let setup = estimator::setup(scenario);
    let mut users: Vec<UserState> = people
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut r = stream(seed, 300 + i as u64);
            UserState {
                head: Head::new(&mut r, p),
                blinker: Blinker::new(&mut r),
                estimator: Estimator::new(&mut r, setup),
                rng: stream(seed, 400 + i as u64),
            }
        })
        .collect();
    let mut targets: Vec<TargetSlot> = match &task {
        Task::Conversation(_) => people
            .iter()
            .map(|p| TargetSlot {
                id: p.id.clone(),
                kind: TargetKind::Person,
                pos: p.eye0,
                look: p.eye0,
                present: true,
                dirty: true,
            })
            .collect(),
        Task::Manipulation(m) => m.targets(),
    };
    let mut announced = vec![false; targets.len()];
    let mut q = EventQueue::default();
    let mut summary = SimSummary {
        scenario: scenario.name().to_string(),
        seed,
        duration_s: duration,
        users: people.iter().map(|p| p.id.clone()).collect(),
        records: 0,
        gaze_frames: 0,
        speech_records: 0,
        action_records: 0,
        true_actions: 0,
    };
    let mut emit = |r: Record, s: &mut SimSummary| -> Result<(), E> {
        s.records += 1;
        match r {
            Record::Gaze { .. } => s.gaze_frames += 1,
            Record::Speech { .. } => s.speech_records += 1,
            Record::Action { .. } => s.action_records += 1,
            _ => {}
        }
        sink(r)
    };
    let dt = 1.0 / FPS;
    let frames = (duration * FPS).floor() as u64;
    let mut eyes: Vec<Vec3> = people.iter().map(|p| p.eye0).collect();
    for k in 0..=frames {
        let t = k as f64 / FPS;
        match &mut task {
            Task::Conversation(c) => {
                c.plan(&mut q, t + LOOKAHEAD_S);
                c.prune(t);
            }
            Task::Manipulation(m) => {
                m.plan(&mut q, t + LOOKAHEAD_S);
                for a in m.take_truths() {
                    summary.true_actions += 1;
                    observer(&a);
                }
            }
        }
        while let Some(r) = q.pop_due(t) {
            emit(r, &mut summary)?;
        }
        q.advance_floor(t);

        // Bodies, then where everyone looks, then heads.
        for (i, p) in people.iter().enumerate() {
            let u = &mut users[i];
            eyes[i] = u.head.eye(&mut u.rng, dt, p);
        }
        if let Task::Manipulation(m) = &mut task {
            m.step(t, &mut targets);
        } else {
            for (i, e) in eyes.iter().enumerate() {
                targets[i].look = *e;
            }
        }
        let mut frame = Vec::with_capacity(people.len());
        for (i, p) in people.iter().enumerate() {
            let focus = match &mut task {
                Task::Conversation(c) => c.focus(i, t, &eyes, &targets),
                Task::Manipulation(m) => m.focus(t, &eyes[i], &targets),
            };
            let point = match &focus {
                Focus::Target { index, offset } => Some(targets[*index].look + offset),
                Focus::Pursuit { index } => Some(match &task {
                    Task::Manipulation(m) => m.pursuit_point(t, targets[*index].look),
                    Task::Conversation(_) => targets[*index].look,
                }),
                Focus::Aversion { .. } => None,
            };
            let d = match (&focus, point) {
                (_, Some(x)) => x - eyes[i],
                (Focus::Aversion { dir }, None) => *dir,
                _ => Vec3::z(),
            };
            let u = &mut users[i];
            let (y, pi) = angles(&d);
            let j = deg(FIXATION_JITTER_DEG);
            let d = dir(y + j * gauss(&mut u.rng), pi + j * gauss(&mut u.rng));
            let pose = u.head.follow(&mut u.rng, dt, p, eyes[i], &d);
            if p.is_target {
                let nose = pose.eye + pose.rot * Vec3::from(NOSE_OFFSET_HCS);
                targets[i].pos = nose;
                targets[i].dirty = true;
            }
            frame.push((focus, d, pose));
        }
        for (i, tg) in targets.iter_mut().enumerate() {
            if !tg.dirty {
                continue;
            }
            tg.dirty = false;
            if tg.present {
                announced[i] = true;
                let p = [tg.pos.x, tg.pos.y, tg.pos.z];
                emit(
                    Record::Target {
                        t,
                        id: tg.id.clone(),
                        kind: tg.kind,
                        pos: p,
                    },
                    &mut summary,
                )?;
            } else if announced[i] {
                announced[i] = false;
                emit(Record::TargetGone { t, id: tg.id.clone() }, &mut summary)?;
            }
        }
        for (i, (focus, d, pose)) in frame.into_iter().enumerate() {
            let p = &people[i];
            let u = &mut users[i];
            let blink = u.blinker.closed(&mut u.rng, t);
            let eye_in_head = angles(&(pose.rot.inverse() * d));
            let head = angles(&(p.sensor_frame.inverse() * (pose.rot * Vec3::z())));
            let (gaze, head_est) = u.estimator.frame(&mut u.rng, t, dt, eye_in_head, head, blink);
            emit(
                Record::Gaze {
                    t,
                    user: p.id.clone(),
                    eye: [pose.eye.x, pose.eye.y, pose.eye.z],
                    head_rot: quat_wxyz(&pose.rot),
                    gaze,
                    head: head_est,
                    blink,
                },
                &mut summary,
            )?;
            let (vfoa, truth_gaze) = if blink {
                (TruthVfoa::Unannotated, None)
            } else {
                let vfoa = match focus.target() {
                    Some(j) if targets[j].present && announced[j] && !(p.is_target && j == i) => {
                        TruthVfoa::Target(targets[j].id.clone())
                    }
                    _ => TruthVfoa::Aversion,
                };
                (vfoa, Some([eye_in_head.0, eye_in_head.1]))
            };
            emit(
                Record::Truth {
                    t,
                    user: p.id.clone(),
                    vfoa,
                    gaze: truth_gaze,
                },
                &mut summary,
            )?;
        }
    }
    Ok(summary)
}
