//! Labelling statistics of the attention priors (the paper's Fig. 7–8):
//! for the conversation prior, the manipulation prior and both pooled, with
//! no constraint, the physical constraint swept over θ, or the gaze-cue
//! constraint, the precision of the weak labels against the annotation and
//! the share of frames they keep.
//!
//! - `precision`: among labels whose frame is annotated (targets and
//!   aversion), the share whose annotation is the label's target — the
//!   labelled id, or the current target the label's direction points at
//!   (within [`POINTS_AT`]): a release is labelled with the object's id but
//!   the direction of where it is put, which is annotated as the
//!   destination (a free spot, say);
//! - `kept`: labels per usable (non-blink) frame (a frame in the windows of
//!   two events counts twice);
//! - `kept_of_prior`: the share of the unconstrained prior's labels the
//!   constraint keeps.

use crate::data::{collect_recording, UserData};
use crate::error::EvalError;
use crate::session::LabelSource;
use crate::source::display_name;
use gazecal_engine::constraint::{Constraints, PhysicalConstraint};
use gazecal_engine::geometry::angular_distance;
use gazecal_engine::prior::LabelConfig;
use gazecal_engine::Vfoa;
use rayon::prelude::*;
use serde::Serialize;
use std::path::PathBuf;

/// A label points at a target whose direction is this close (radians, 3°).
pub const POINTS_AT: f64 = 3.0 * std::f64::consts::PI / 180.0;

/// True when `label`'s frame is annotated with the target the label means.
fn agrees(user: &UserData, label: &crate::data::LabelEntry, annotation: Vfoa) -> bool {
    let Vfoa::Target(truth) = annotation else {
        return false;
    };
    if truth == label.sample.label {
        return true;
    }
    let views = user.frames.views(label.frame as usize);
    let nearest = views.iter().min_by(|a, b| {
        let da = angular_distance(a.direction, label.sample.target);
        let db = angular_distance(b.direction, label.sample.target);
        da.total_cmp(&db)
    });
    nearest.is_some_and(|v| v.id == truth && angular_distance(v.direction, label.sample.target) <= POINTS_AT)
}

/// Which labels a row counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PriorSet {
    /// Eq. 7 only.
    Conversation,
    /// Eq. 8 only.
    Manipulation,
    /// Both pooled.
    Both,
}

impl PriorSet {
    fn name(self) -> &'static str {
        match self {
            PriorSet::Conversation => "conversation",
            PriorSet::Manipulation => "manipulation",
            PriorSet::Both => "both",
        }
    }

    fn admits(self, source: Option<LabelSource>) -> bool {
        matches!(
            (self, source),
            (PriorSet::Both, Some(_))
                | (PriorSet::Conversation, Some(LabelSource::Conversation))
                | (PriorSet::Manipulation, Some(LabelSource::Manipulation))
        )
    }
}

/// A constraint of a row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Constraint {
    /// The raw task prior.
    None,
    /// Eq. 9 with θ (degrees) on both axes.
    Physical(f64),
    /// Gaze-cue constraint with θ_g (degrees).
    GazeCue(f64),
}

impl Constraint {
    fn name(self) -> &'static str {
        match self {
            Constraint::None => "none",
            Constraint::Physical(_) => "physical",
            Constraint::GazeCue(_) => "gaze_cue",
        }
    }

    fn theta(self) -> Option<f64> {
        match self {
            Constraint::None => None,
            Constraint::Physical(t) | Constraint::GazeCue(t) => Some(t),
        }
    }

    fn engine(self) -> Constraints {
        match self {
            Constraint::None => Constraints::none(),
            Constraint::Physical(t) => Constraints {
                physical: Some(PhysicalConstraint::symmetric(t.to_radians(), t.to_radians())),
                gaze_cue: None,
            },
            Constraint::GazeCue(t) => Constraints {
                physical: None,
                gaze_cue: Some(t.to_radians()),
            },
        }
    }
}

/// One row of the statistics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PriorRow {
    /// `conversation`, `manipulation` or `both`.
    pub prior: &'static str,
    /// `none`, `physical` or `gaze_cue`.
    pub constraint: &'static str,
    /// The constraint's θ in degrees (`null` for none).
    pub theta_deg: Option<f64>,
    /// Labels produced.
    pub labels: u64,
    /// Labels whose frame is annotated.
    pub annotated: u64,
    /// Annotated labels that agree with the annotation.
    pub correct: u64,
    /// `correct / annotated` (`null` when nothing is annotated).
    pub precision: Option<f64>,
    /// Labels per usable frame.
    pub kept: f64,
    /// Share of the unconstrained prior's labels kept (`null` if none).
    pub kept_of_prior: Option<f64>,
}

/// The whole `gazecal priors` document.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PriorReport {
    /// Always `gazecal-priors`.
    pub format: &'static str,
    /// Always 1.
    pub version: u32,
    /// The recordings, as given.
    pub recordings: Vec<String>,
    /// Users pooled.
    pub users: usize,
    /// Usable (non-blink) frames, all users.
    pub frames: u64,
    /// Annotated usable frames.
    pub annotated_frames: u64,
    /// The rows.
    pub rows: Vec<PriorRow>,
}

/// The rows computed by default: each prior (and both) raw, under the
/// physical constraint at 10°…60°, and under the gaze-cue constraint at
/// 10°, 15°, 20°, 30°.
pub fn default_variants() -> Vec<(PriorSet, Constraint)> {
    let mut out = Vec::new();
    for prior in [PriorSet::Conversation, PriorSet::Manipulation, PriorSet::Both] {
        out.push((prior, Constraint::None));
        out.extend([10.0, 20.0, 30.0, 40.0, 50.0, 60.0].map(|t| (prior, Constraint::Physical(t))));
        out.extend([10.0, 15.0, 20.0, 30.0].map(|t| (prior, Constraint::GazeCue(t))));
    }
    out
}

fn row(users: &[UserData], frames: u64, prior: PriorSet, constraint: Constraint) -> PriorRow {
    let constraints = constraint.engine();
    let (mut labels, mut annotated, mut correct, mut raw) = (0u64, 0u64, 0u64, 0u64);
    for user in users {
        for label in user.weak.iter().filter(|l| prior.admits(l.source)) {
            raw += 1;
            if !constraints.admits(&label.sample) {
                continue;
            }
            labels += 1;
            if let Some(vfoa) = user.frames.vfoa[label.frame as usize] {
                annotated += 1;
                correct += u64::from(agrees(user, label, vfoa));
            }
        }
    }
    let ratio = |a: u64, b: u64| (b > 0).then(|| a as f64 / b as f64);
    PriorRow {
        prior: prior.name(),
        constraint: constraint.name(),
        theta_deg: constraint.theta(),
        labels,
        annotated,
        correct,
        precision: ratio(correct, annotated),
        kept: ratio(labels, frames).unwrap_or(0.0),
        kept_of_prior: ratio(labels, raw),
    }
}

/// Reads every recording once (in parallel) and computes `variants`.
pub fn prior_statistics(
    paths: &[PathBuf],
    fps: f64,
    variants: &[(PriorSet, Constraint)],
) -> Result<PriorReport, EvalError> {
    if paths.is_empty() {
        return Err(EvalError::NoRecordings);
    }
    let config = LabelConfig {
        conversation: true,
        manipulation: true,
        constraints: Constraints::none(),
        ..LabelConfig::default()
    };
    let collected: Vec<Result<Vec<UserData>, EvalError>> = paths
        .par_iter()
        .enumerate()
        .map(|(k, p)| collect_recording(p, fps, config, k))
        .collect();
    let mut users = Vec::new();
    for r in collected {
        users.extend(r?);
    }
    let count = |annotated_only: bool| -> u64 {
        let frames = users
            .iter()
            .flat_map(|u| u.frames.blink.iter().zip(&u.frames.vfoa));
        frames
            .filter(|(blink, vfoa)| !**blink && (!annotated_only || vfoa.is_some()))
            .count() as u64
    };
    let (frames, annotated_frames) = (count(false), count(true));
    let rows = variants
        .iter()
        .map(|(p, c)| row(&users, frames, *p, *c))
        .collect();
    Ok(PriorReport {
        format: "gazecal-priors",
        version: 1,
        recordings: paths.iter().map(|p| display_name(p)).collect(),
        users: users.len(),
        frames,
        annotated_frames,
        rows,
    })
}

/// The statistics as a table.
pub fn render(report: &PriorReport) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} users, {} usable frames ({} annotated) in {}",
        report.users,
        report.frames,
        report.annotated_frames,
        report.recordings.join(", ")
    );
    let _ = writeln!(
        out,
        "{:<13} {:<9} {:>6} {:>9} {:>10} {:>7} {:>14}",
        "prior", "constr.", "θ°", "labels", "precision", "kept", "kept of prior"
    );
    for r in &report.rows {
        let opt = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), |v| format!("{v:.3}"));
        let _ = writeln!(
            out,
            "{:<13} {:<9} {:>6} {:>9} {:>10} {:>7.3} {:>14}",
            r.prior,
            r.constraint,
            r.theta_deg.map_or_else(|| "–".to_owned(), |t| format!("{t:.0}")),
            r.labels,
            opt(r.precision),
            r.kept,
            opt(r.kept_of_prior)
        );
    }
    out
}
