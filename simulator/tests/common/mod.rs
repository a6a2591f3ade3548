//! Shared helpers of the simulator's tests: run a scenario into memory and
//! measure the statistics the paper reports, independently of the engine.
#![allow(dead_code)]

use std::collections::HashMap;
use std::convert::Infallible;

use gazecal_recording::{Record, TruthVfoa};
use gazecal_simulator::{simulate_observed, Scenario, SimSummary, TrueAction};

/// A simulated session held in memory.
pub struct Run {
    pub records: Vec<Record>,
    pub summary: SimSummary,
    pub actions: Vec<TrueAction>,
}

pub fn run(scenario: Scenario, seed: u64, duration: Option<f64>) -> Run {
    let mut records = Vec::new();
    let mut actions = Vec::new();
    let summary = simulate_observed(
        scenario,
        seed,
        duration,
        &mut |r| {
            records.push(r);
            Ok::<(), Infallible>(())
        },
        &mut |a: &TrueAction| actions.push(a.clone()),
    )
    .unwrap();
    Run {
        records,
        summary,
        actions,
    }
}

fn v(a: [f64; 2]) -> [f64; 3] {
    let (y, p) = (a[0], a[1]);
    [p.cos() * y.sin(), p.sin(), p.cos() * y.cos()]
}

/// Angle between two (yaw, pitch) directions, degrees.
pub fn angle_deg(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (x, y) = (v(a), v(b));
    let d = (x[0] * y[0] + x[1] * y[1] + x[2] * y[2]).clamp(-1.0, 1.0);
    d.acos().to_degrees()
}

/// Per-frame pairs (gaze record fields, truth) in order.
pub struct Frame<'a> {
    pub t: f64,
    pub user: &'a str,
    pub gaze: [f64; 2],
    pub blink: bool,
    pub vfoa: &'a TruthVfoa,
    pub truth_gaze: Option<[f64; 2]>,
}

pub fn frames(records: &[Record]) -> Vec<Frame<'_>> {
    let mut out = Vec::new();
    let mut last: HashMap<&str, ([f64; 2], bool)> = HashMap::new();
    for r in records {
        match r {
            Record::Gaze {
                user, gaze, blink, ..
            } => {
                last.insert(user.as_str(), (*gaze, *blink));
            }
            Record::Truth { t, user, vfoa, gaze } => {
                let (g, b) = last[user.as_str()];
                out.push(Frame {
                    t: *t,
                    user,
                    gaze: g,
                    blink: b,
                    vfoa,
                    truth_gaze: *gaze,
                });
            }
            _ => {}
        }
    }
    out
}

/// Uncalibrated angErr (paper's definition): per user, mean angle between
/// the estimate and the ground-truth gaze over non-blink frames annotated
/// with a target; then the mean over users.
pub fn ang_err(records: &[Record]) -> f64 {
    let mut per: HashMap<&str, (f64, u64)> = HashMap::new();
    for f in frames(records) {
        if let (TruthVfoa::Target(_), false, Some(tg)) = (f.vfoa, f.blink, f.truth_gaze) {
            let e = per.entry(f.user).or_default();
            e.0 += angle_deg(f.gaze, tg);
            e.1 += 1;
        }
    }
    per.values().map(|(s, n)| s / *n as f64).sum::<f64>() / per.len() as f64
}

/// Share of annotated frames (target or aversion) annotated `aversion`.
pub fn aversion_share(records: &[Record]) -> f64 {
    let (mut a, mut n) = (0u64, 0u64);
    for f in frames(records) {
        match f.vfoa {
            TruthVfoa::Aversion => {
                a += 1;
                n += 1
            }
            TruthVfoa::Target(_) => n += 1,
            TruthVfoa::Unannotated => {}
        }
    }
    a as f64 / n as f64
}

/// Conversation prior precision: over annotated frames of users while the
/// VAD reports exactly one speaker who is not the user, the share looking
/// at that speaker. Also returns the number of such frames.
pub fn listener_at_speaker(records: &[Record]) -> (f64, u64) {
    let mut speaking: HashMap<&str, bool> = HashMap::new();
    let (mut hit, mut n) = (0u64, 0u64);
    for r in records {
        match r {
            Record::Speech { id, speaking: s, .. } => {
                speaking.insert(id.as_str(), *s);
            }
            Record::Truth { user, vfoa, .. } => {
                let on: Vec<&str> = speaking.iter().filter(|(_, s)| **s).map(|(id, _)| *id).collect();
                if on.len() == 1 && on[0] != user.as_str() {
                    match vfoa {
                        TruthVfoa::Target(j) => {
                            n += 1;
                            if j == on[0] {
                                hit += 1;
                            }
                        }
                        TruthVfoa::Aversion => n += 1,
                        TruthVfoa::Unannotated => {}
                    }
                }
            }
            _ => {}
        }
    }
    (hit as f64 / n.max(1) as f64, n)
}

/// Manipulation prior precision: over annotated frames in
/// `[t0 − 1.0, t0 − 0.6]` before each true grasp/release, the share whose
/// annotated VFOA is the origin (grasp) / destination (release) target.
pub fn window_share(run: &Run) -> (f64, u64) {
    let fr = frames(&run.records);
    let (mut hit, mut n) = (0u64, 0u64);
    for a in &run.actions {
        for f in fr
            .iter()
            .filter(|f| f.user == a.user && f.t >= a.t - 1.0 && f.t <= a.t - 0.6)
        {
            match f.vfoa {
                TruthVfoa::Target(j) => {
                    n += 1;
                    if *j == a.looked_target {
                        hit += 1;
                    }
                }
                TruthVfoa::Aversion => n += 1,
                TruthVfoa::Unannotated => {}
            }
        }
    }
    (hit as f64 / n.max(1) as f64, n)
}
