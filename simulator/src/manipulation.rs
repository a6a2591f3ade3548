//! Manipulation sessions (ManiGaze-like): the robot's instructions, the
//! table markers (MT), the moving end-effector (ET), pick-and-place of
//! objects with grasp/release detections (OM), and the user's scripted gaze.

use std::collections::VecDeque;

use gazecal_recording::{ActionKind, Record};
use rand::seq::SliceRandom;
use rand::Rng;

use crate::attention::{aversion, choose_by_share, look_at, AversionSpec, Focus};
use crate::events::EventQueue;
use crate::geometry::Vec3;
use crate::random::{chance, exponential, lognormal, normal, stream, uniform, SimRng};
use crate::scenario::Scenario;
use crate::world::{robot_head, TargetSlot, TABLE_HEIGHT};

/// Number of table markers in MT (paper Sec. 3.3: "14 markers").
pub const MARKERS: usize = 14;
/// Marker grid: 2 rows of 7, 15 cm apart, 0.45 and 0.65 m in front of the
/// user (markers "less than 20cm" apart, "gaze difference of around 8°",
/// paper Sec. 6.3.1).
pub const MARKER_SPACING_M: f64 = 0.15;
/// Robot instruction length (median s, log-sd): 1.8 s for "look at marker
/// k", 2.5 s for a pick-and-place order (assumption).
pub const INSTRUCTION: [(f64, f64); 2] = [(1.8, 0.2), (2.5, 0.2)];
/// Reaction time from the end of an instruction to the gaze shift (median
/// s, log-sd): 0.45 s (choice reaction times ≈0.3–0.6 s).
pub const REACTION: (f64, f64) = (0.45, 0.3);
/// MT: how long a marker is looked at (median s, log-sd): 3 s (ManiGaze
/// annotates ≈1 s per marker; the user holds until the next order).
pub const MARKER_HOLD: (f64, f64) = (3.0, 0.3);
/// MT: probability of first looking at a neighbouring marker (search
/// error) before the instructed one (assumption).
pub const P_WRONG_MARKER_FIRST: f64 = 0.07;
/// ET: number of end-effector stops (paper Sec. 3.3: 37 positions).
pub const EE_STOPS: usize = 37;
/// ET: end-effector speed range, m/s (uniform; Baxter's arm moves at
/// a few tenths of m/s in such demonstrations, assumption).
pub const EE_SPEED: (f64, f64) = (0.25, 0.45);
/// ET: how long the arm stops (median s, log-sd): 3 s ("regularly stops
/// its arm for a few seconds", paper Sec. 3.3).
pub const EE_STOP: (f64, f64) = (3.0, 0.25);
/// ET: latency of smooth pursuit onset after the target starts moving,
/// seconds (≈100–150 ms, Lisberger et al. 1987, Annu. Rev. Neurosci. 10).
pub const PURSUIT_ONSET_S: f64 = 0.13;
/// ET: how far the eyes trail a pursued target, seconds of its motion
/// (pursuit gain slightly below 1 leaves a lag of ≈0.1 s; assumption).
pub const PURSUIT_LAG_S: f64 = 0.1;
/// OM: objects on the table (assumption; ManiGaze OM has 11 pick-and-place
/// actions per session, paper Sec. 3.3).
pub const OBJECTS: usize = 5;
/// OM: place spots (markers) on the table, 2 rows of 5 (assumption).
pub const SPOTS: usize = 10;
/// OM: gaze arrives on the pick origin this long before the grasp,
/// seconds (mean, sd; clamped to 0.5–2.5 s). Gaze leads the hand by
/// ≈0.5–1 s and more (Johansson et al. 2001, J. Neurosci. 21; Land &
/// Hayhoe 2001, Vision Res. 41); the paper's Fig. 8 shows >90% of looks on
/// the origin in the window 1.0–0.6 s before the grasp.
pub const GRASP_LEAD: (f64, f64) = (1.3, 0.25);
/// OM: gaze leaves the picked object this long after the grasp, seconds
/// (mean, sd; clamped to −0.25..0.4: "people anticipate the next action
/// with the eye before the hand has finished", paper Sec. 5.2).
pub const GRASP_LEAVE: (f64, f64) = (0.1, 0.15);
/// OM: transport from grasp to release (median s, log-sd; at least 1.2 s):
/// the paper's Fig. 10 shows ≈2.4 s from grasp to release.
pub const TRANSPORT: (f64, f64) = (1.9, 0.25);
/// OM: gaze stays on the placed object after release (median s, log-sd).
pub const RELEASE_DWELL: (f64, f64) = (0.5, 0.4);
/// OM: probability that the user does not look at the origin/destination
/// before a grasp/release at all (method.md §9: people do not follow the
/// convention every time; assumption).
pub const P_NO_LOOK: f64 = 0.03;
/// OM: sd of the action detector's timing error, seconds ("jittered by a
/// few hundred milliseconds", method.md §9).
pub const ACTION_JITTER_S: f64 = 0.15;
/// OM: sd of the detected action position, metres (assumption).
pub const ACTION_POS_SD_M: f64 = 0.01;
/// OM: probability that the detector misses an action (assumption).
pub const P_ACTION_MISS: f64 = 0.05;
/// OM: false action detections per minute (assumption).
pub const FALSE_ACTIONS_PER_MIN: f64 = 0.5;
/// Free looking between tasks: time shares of (robot, objects/markers,
/// aversion) and their (median s, log-sd) durations (assumption).
pub const FREE_LOOK: [(f64, (f64, f64)); 3] = [(0.4, (1.0, 0.5)), (0.3, (0.5, 0.5)), (0.3, (0.8, 0.6))];
/// Aversions in manipulation: around the work area, mostly down (hands,
/// table) — assumption.
pub const MANIP_AVERSION: AversionSpec = AversionSpec {
    yaw_deg: (10.0, 50.0),
    pitch_deg: (-30.0, 15.0),
};

/// A true manipulation event, for evaluation (what the annotators of the
/// paper's OM sessions marked), reported through the observer of
/// [`simulate_observed`](crate::simulate_observed).
#[derive(Debug, Clone, PartialEq)]
pub struct TrueAction {
    /// True time of the first/last contact, seconds.
    pub t: f64,
    /// User id.
    pub user: String,
    /// Object id.
    pub object: String,
    /// Grasp or release.
    pub action: ActionKind,
    /// True position (pick origin or place destination), world.
    pub pos: [f64; 3],
    /// The target that *is* the origin (the object) or the destination
    /// (the place spot) before the event.
    pub looked_target: String,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Seg {
    Look(usize),
    Pursue(usize),
    Away,
}

#[derive(Debug, Clone, Copy)]
struct Move {
    object: usize,
    t0: f64,
    t1: f64,
    from: Vec3,
    to: Vec3,
    lift: f64,
}

/// A manipulation session in progress.
pub struct Manipulation {
    scenario: Scenario,
    user: String,
    rng: SimRng,
    gaze_rng: SimRng,
    targets: Vec<TargetSlot>,
    segments: VecDeque<(f64, Seg)>,
    focus: Option<Focus>,
    planned_until: f64,
    order: Vec<usize>,
    moves: VecDeque<Move>,
    presence: VecDeque<(f64, usize, bool)>,
    ee_index: usize,
    ee_pos: Vec3,
    object_spot: Vec<usize>,
    spot_free: Vec<bool>,
    next_false_action: f64,
    truths: Vec<TrueAction>,
}

fn spot_pos(k: usize) -> Vec3 {
    Vec3::new(
        -0.4 + 0.2 * (k % 5) as f64,
        TABLE_HEIGHT,
        0.45 + 0.25 * (k / 5) as f64,
    )
}

fn marker_pos(k: usize) -> Vec3 {
    Vec3::new(
        MARKER_SPACING_M * ((k % 7) as f64 - 3.0),
        TABLE_HEIGHT,
        0.45 + 0.2 * (k / 7) as f64,
    )
}

fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

impl Manipulation {
    /// A session of `scenario` (one of the manipulation scenarios) for user `user`.
    pub fn new(scenario: Scenario, seed: u64, user: &str) -> Self {
        let mut rng = stream(seed, 200);
        let mut targets = vec![robot_head()];
        let mut object_spot = Vec::new();
        let mut spot_free = Vec::new();
        let mut ee_index = 0;
        let mut ee_pos = Vec3::zeros();
        match scenario {
            Scenario::ManipMt => {
                for k in 0..MARKERS {
                    targets.push(TargetSlot::object(&format!("m{:02}", k + 1), marker_pos(k)));
                }
            }
            Scenario::ManipEt => {
                ee_pos = Vec3::new(0.0, 1.3, 0.9);
                ee_index = targets.len();
                targets.push(TargetSlot::object("ee", ee_pos));
            }
            _ => {
                let mut spots: Vec<usize> = (0..SPOTS).collect();
                spots.shuffle(&mut rng);
                spot_free = vec![true; SPOTS];
                for (i, &s) in spots.iter().take(OBJECTS).enumerate() {
                    targets.push(TargetSlot::object(&format!("obj{}", i + 1), spot_pos(s)));
                    object_spot.push(s);
                    spot_free[s] = false;
                }
                for (k, free) in spot_free.iter().enumerate() {
                    let mut slot = TargetSlot::object(&format!("spot{}", k + 1), spot_pos(k));
                    slot.present = *free;
                    targets.push(slot);
                }
            }
        }
        let next_false_action = exponential(&mut rng, 60.0 / FALSE_ACTIONS_PER_MIN);
        Manipulation {
            scenario,
            user: user.to_string(),
            gaze_rng: stream(seed, 210),
            rng,
            targets,
            segments: VecDeque::from([(0.0, Seg::Look(0))]),
            focus: None,
            planned_until: 0.5,
            order: Vec::new(),
            moves: VecDeque::new(),
            presence: VecDeque::new(),
            ee_index,
            ee_pos,
            object_spot,
            spot_free,
            next_false_action,
            truths: Vec::new(),
        }
    }

    /// The scene's targets at t = 0 (robot head first).
    pub fn targets(&self) -> Vec<TargetSlot> {
        self.targets.clone()
    }

    /// The main parameters, for the recording header.
    pub fn describe(&self) -> String {
        format!(
            "grasp lead {:?} s, transport {:?}, no-look p {P_NO_LOOK}, action jitter sd {ACTION_JITTER_S} s, miss p {P_ACTION_MISS}, false {FALSE_ACTIONS_PER_MIN}/min; ET speed {:?} m/s, stop {:?}, pursuit lag {PURSUIT_LAG_S} s; MT hold {:?}",
            GRASP_LEAD, TRANSPORT, EE_SPEED, EE_STOP, MARKER_HOLD
        )
    }

    fn segment(&mut self, t: f64, seg: Seg) {
        // Later plans never go back in time; drop anything planned after t.
        while self.segments.back().is_some_and(|s| s.0 > t) {
            self.segments.pop_back();
        }
        self.segments.push_back((t, seg));
    }

    fn robot_speech(&self, q: &mut EventQueue, t0: f64, t1: f64) {
        q.push(Record::Speech {
            t: t0,
            id: "robot".into(),
            speaking: true,
        });
        q.push(Record::Speech {
            t: t1,
            id: "robot".into(),
            speaking: false,
        });
    }

    /// Free looking in `[a, b)` among the robot, the given targets and aversion.
    fn free(&mut self, a: f64, b: f64, candidates: &[usize]) {
        let mut t = a;
        while t < b {
            let k = choose_by_share(&mut self.rng, &FREE_LOOK);
            let seg = match k {
                0 => Seg::Look(0),
                1 if !candidates.is_empty() => {
                    Seg::Look(candidates[self.rng.random_range(0..candidates.len())])
                }
                _ => Seg::Away,
            };
            self.segment(t, seg);
            let (m, s) = FREE_LOOK[k].1;
            t += lognormal(&mut self.rng, m, s);
        }
    }

    /// Plans tasks until `horizon`, queueing speech and action records and
    /// collecting the true actions.
    pub fn plan(&mut self, q: &mut EventQueue, horizon: f64) {
        while self.planned_until < horizon {
            let c = self.planned_until;
            match self.scenario {
                Scenario::ManipMt => self.plan_marker(q, c),
                Scenario::ManipEt => self.plan_effector(q, c),
                _ => self.plan_pick_place(q, c),
            }
        }
        while self.scenario == Scenario::ManipOm && self.next_false_action < self.planned_until {
            let t = self.next_false_action;
            let o = self.rng.random_range(0..OBJECTS);
            let action = if chance(&mut self.rng, 0.5) {
                ActionKind::Grasp
            } else {
                ActionKind::Release
            };
            let p = spot_pos(self.object_spot[o]);
            q.push(Record::Action {
                t,
                user: self.user.clone(),
                object: self.targets[1 + o].id.clone(),
                action,
                pos: Some([p.x, p.y, p.z]),
            });
            self.next_false_action += exponential(&mut self.rng, 60.0 / FALSE_ACTIONS_PER_MIN);
        }
    }

    fn plan_marker(&mut self, q: &mut EventQueue, c: f64) {
        if self.order.is_empty() {
            self.order = (1..=MARKERS).collect();
            self.order.shuffle(&mut self.rng);
        }
        let m = self.order.pop().unwrap_or(1);
        let instr = lognormal(&mut self.rng, INSTRUCTION[0].0, INSTRUCTION[0].1);
        self.robot_speech(q, c, c + instr);
        match crate::random::pick(&mut self.rng, &[0.25, 0.55, 0.2]) {
            0 => {}
            1 => self.segment(c, Seg::Look(0)),
            _ => self.segment(c, Seg::Away),
        }
        let mut t = c + instr + lognormal(&mut self.rng, REACTION.0, REACTION.1);
        if chance(&mut self.rng, P_WRONG_MARKER_FIRST) {
            let k = m - 1;
            let neighbour = if k % 7 == 6 || (!k.is_multiple_of(7) && chance(&mut self.rng, 0.5)) {
                k
            } else {
                k + 2
            };
            self.segment(t, Seg::Look(neighbour));
            t += lognormal(&mut self.rng, 0.4, 0.3);
        }
        self.segment(t, Seg::Look(m));
        let end = t + lognormal(&mut self.rng, MARKER_HOLD.0, MARKER_HOLD.1);
        let next = end + uniform(&mut self.rng, 0.3, 1.0);
        let after = if chance(&mut self.rng, 0.5) {
            Seg::Look(0)
        } else {
            Seg::Away
        };
        self.segment(end, after);
        self.planned_until = next;
    }

    fn plan_effector(&mut self, q: &mut EventQueue, c: f64) {
        if c < 1.0 {
            self.robot_speech(q, c, c + 2.0);
            self.segment(c, Seg::Look(0));
            self.segment(c + 2.5, Seg::Look(self.ee_index));
            self.planned_until = c + 3.0;
            return;
        }
        let from = self.moves.back().map_or(self.ee_pos, |m| m.to);
        let mut to = from;
        for _ in 0..20 {
            to = Vec3::new(
                uniform(&mut self.rng, -0.7, 0.7),
                uniform(&mut self.rng, 0.9, 1.8),
                uniform(&mut self.rng, 0.6, 1.1),
            );
            if (to - from).norm() > 0.3 {
                break;
            }
        }
        let speed = uniform(&mut self.rng, EE_SPEED.0, EE_SPEED.1);
        // Min-jerk peak speed is 1.875 × mean speed.
        let t1 = c + (to - from).norm() / speed;
        self.moves.push_back(Move {
            object: self.ee_index,
            t0: c,
            t1,
            from,
            to,
            lift: 0.0,
        });
        self.segment(c + PURSUIT_ONSET_S, Seg::Pursue(self.ee_index));
        let stop = lognormal(&mut self.rng, EE_STOP.0, EE_STOP.1);
        self.segment(t1 + PURSUIT_LAG_S, Seg::Look(self.ee_index));
        if stop > 1.5 && chance(&mut self.rng, 0.2) {
            let g = t1 + uniform(&mut self.rng, 0.5, stop - 1.0);
            let seg = if chance(&mut self.rng, 0.7) {
                Seg::Look(0)
            } else {
                Seg::Away
            };
            self.segment(g, seg);
            let back = g + lognormal(&mut self.rng, 0.6, 0.3);
            self.segment(back, Seg::Look(self.ee_index));
        }
        self.planned_until = t1 + stop;
    }

    fn plan_pick_place(&mut self, q: &mut EventQueue, c: f64) {
        let rng = &mut self.rng;
        let o = rng.random_range(0..OBJECTS);
        let free: Vec<usize> = (0..SPOTS).filter(|&k| self.spot_free[k]).collect();
        let dest = free[rng.random_range(0..free.len())];
        let origin = self.object_spot[o];
        let obj_index = 1 + o;
        let spot_index = 1 + OBJECTS + dest;
        let origin_index = 1 + OBJECTS + origin;
        let instr = lognormal(rng, INSTRUCTION[1].0, INSTRUCTION[1].1);
        let objects: Vec<usize> = (1..=OBJECTS).collect();
        self.robot_speech(q, c, c + instr);
        let seg = if chance(&mut self.rng, 0.7) {
            Seg::Look(0)
        } else {
            Seg::Away
        };
        self.segment(c, seg);
        let mut t = c + instr + lognormal(&mut self.rng, REACTION.0, REACTION.1);
        for _ in 0..self.rng.random_range(0..3) {
            let other = objects[self.rng.random_range(0..OBJECTS)];
            self.segment(t, Seg::Look(other));
            t += lognormal(&mut self.rng, 0.35, 0.3);
        }
        let no_look_pick = chance(&mut self.rng, P_NO_LOOK);
        self.segment(
            t,
            if no_look_pick {
                Seg::Away
            } else {
                Seg::Look(obj_index)
            },
        );
        let t_g = t + normal(&mut self.rng, GRASP_LEAD.0, GRASP_LEAD.1).clamp(0.5, 2.5);
        let leave = normal(&mut self.rng, GRASP_LEAVE.0, GRASP_LEAVE.1).clamp(-0.25, 0.4);
        let t_r = t_g + lognormal(&mut self.rng, TRANSPORT.0, TRANSPORT.1).max(1.2);
        let no_look_place = chance(&mut self.rng, P_NO_LOOK);
        self.segment(
            t_g + leave,
            if no_look_place {
                Seg::Away
            } else {
                Seg::Look(spot_index)
            },
        );
        self.segment(t_r, Seg::Look(obj_index));
        let dwell = t_r + lognormal(&mut self.rng, RELEASE_DWELL.0, RELEASE_DWELL.1);
        let next = dwell + uniform(&mut self.rng, 1.0, 3.0);
        self.free(dwell, next, &objects);

        let (from, to) = (spot_pos(origin), spot_pos(dest));
        self.moves.push_back(Move {
            object: obj_index,
            t0: t_g,
            t1: t_r,
            from,
            to,
            lift: 0.12,
        });
        self.presence.push_back((t_g, origin_index, true));
        self.presence.push_back((t_r, spot_index, false));
        self.spot_free[origin] = true;
        self.spot_free[dest] = false;
        self.object_spot[o] = dest;
        let object = self.targets[obj_index].id.clone();
        for (tt, kind, pos, looked) in [
            (t_g, ActionKind::Grasp, from, object.clone()),
            (t_r, ActionKind::Release, to, self.targets[spot_index].id.clone()),
        ] {
            self.truths.push(TrueAction {
                t: tt,
                user: self.user.clone(),
                object: object.clone(),
                action: kind,
                pos: [pos.x, pos.y, pos.z],
                looked_target: looked,
            });
            if !chance(&mut self.rng, P_ACTION_MISS) {
                let r = &mut self.rng;
                q.push(Record::Action {
                    t: (tt + normal(r, 0.0, ACTION_JITTER_S)).max(0.0),
                    user: self.user.clone(),
                    object: object.clone(),
                    action: kind,
                    pos: Some([
                        pos.x + normal(r, 0.0, ACTION_POS_SD_M),
                        pos.y + normal(r, 0.0, ACTION_POS_SD_M),
                        pos.z + normal(r, 0.0, ACTION_POS_SD_M),
                    ]),
                });
            }
        }
        self.planned_until = next;
    }

    /// True actions planned since the last call.
    pub fn take_truths(&mut self) -> Vec<TrueAction> {
        std::mem::take(&mut self.truths)
    }

    fn move_pos(m: &Move, t: f64) -> Vec3 {
        let s = min_jerk((t - m.t0) / (m.t1 - m.t0).max(1e-6));
        let lin = m.from + (m.to - m.from) * s;
        lin + Vec3::new(0.0, m.lift * (std::f64::consts::PI * s).sin(), 0.0)
    }

    /// Moves objects and the end-effector, and makes spots appear or
    /// vanish, for time `t`.
    pub fn step(&mut self, t: f64, targets: &mut [TargetSlot]) {
        while self.presence.front().is_some_and(|p| p.0 <= t) {
            if let Some((_, i, present)) = self.presence.pop_front() {
                targets[i].present = present;
                targets[i].dirty = true;
            }
        }
        while let Some(m) = self.moves.front().copied() {
            if t < m.t0 {
                break;
            }
            let p = Manipulation::move_pos(&m, t.min(m.t1));
            targets[m.object].move_to(p);
            if m.object == self.ee_index && self.scenario == Scenario::ManipEt {
                self.ee_pos = p;
            }
            if t >= m.t1 && self.moves.len() > 1 {
                self.moves.pop_front();
            } else {
                break;
            }
        }
    }

    /// Where the eyes point when pursuing: the end-effector as it was
    /// [`PURSUIT_LAG_S`] ago.
    pub fn pursuit_point(&self, t: f64, fallback: Vec3) -> Vec3 {
        let tl = t - PURSUIT_LAG_S;
        match self.moves.iter().find(|m| m.t0 <= tl && tl <= m.t1) {
            Some(m) => Manipulation::move_pos(m, tl),
            None => fallback,
        }
    }

    /// The user's focus at `t` (non-decreasing `t`).
    pub fn focus(&mut self, t: f64, eye: &Vec3, targets: &[TargetSlot]) -> Focus {
        let mut changed = self.focus.is_none();
        while self.segments.len() > 1 && self.segments[1].0 <= t {
            self.segments.pop_front();
            changed = true;
        }
        if changed {
            let seg = self.segments.front().map_or(Seg::Away, |s| s.1);
            let work = (Vec3::new(0.0, TABLE_HEIGHT, 0.6) - eye).normalize();
            self.focus = Some(match seg {
                Seg::Look(i) => look_at(&mut self.gaze_rng, i, i == 0),
                Seg::Pursue(i) => Focus::Pursuit { index: i },
                Seg::Away => aversion(&mut self.gaze_rng, &MANIP_AVERSION, eye, &work, targets, None),
            });
        }
        self.focus.clone().unwrap_or(Focus::Aversion { dir: Vec3::z() })
    }
}
