//! What a person looks at: the focus of one fixation episode, fixation
//! durations, aversion directions and time-share based choices. The
//! scenario modules decide *when* and *what*; this module holds the shared
//! vocabulary.

use crate::geometry::{angle_between, angles, deg, dir, Vec3};
use crate::random::{gauss, lognormal_mean, pick, uniform, SimRng};
use crate::world::TargetSlot;

/// Median duration of a look at a person's face, seconds: 2.0, log-sd 0.8
/// (mean ≈2.75 s; average gaze lengths in dyadic conversation are ≈3 s,
/// Argyle & Cook 1976, "Gaze and Mutual Gaze", and Kendon 1967).
pub const FACE_LOOK: (f64, f64) = (2.0, 0.8);
/// Median duration of a glance at a person who is not the focus of the
/// conversation, seconds: 1.0, log-sd 0.6 (assumption: shorter
/// monitoring glances).
pub const GLANCE_LOOK: (f64, f64) = (1.0, 0.6);
/// Median duration of an aversion episode, seconds: 1.0, log-sd 0.7 (gaze
/// aversions in conversation last ≈1–2 s; assumption within that range).
pub const AVERSION_LOOK: (f64, f64) = (1.0, 0.7);
/// Sd of where on the face the eyes land, metres per axis around the eye
/// midpoint (people look at eyes and mouth; the paper estimates the
/// resulting target error at ≈1–2°, Sec. 6.1.1).
pub const FACE_SPREAD_M: f64 = 0.02;
/// Sd of where on an object the eyes land, metres per axis.
pub const OBJECT_SPREAD_M: f64 = 0.01;
/// Sd of fixational eye movements (drift, tremor, microsaccades), radians:
/// 0.2° (fixational movements span ≈0.1–0.5°; Martinez-Conde et al. 2004,
/// Nat. Rev. Neurosci. 5).
pub const FIXATION_JITTER_DEG: f64 = 0.2;
/// An aversion direction is redrawn if it falls within this angle of a
/// target, degrees (so that annotated aversions are looks at no target).
pub const AVERSION_CLEARANCE_DEG: f64 = 8.0;

/// The focus of one fixation episode.
#[derive(Debug, Clone, PartialEq)]
pub enum Focus {
    /// Looking at target `index` (into the scene's target list), landing at
    /// its look point plus `offset` (world, metres).
    Target {
        /// Index of the target.
        index: usize,
        /// Where on the target, metres from its look point.
        offset: Vec3,
    },
    /// Smoothly pursuing target `index` (the eyes lag it).
    Pursuit {
        /// Index of the target.
        index: usize,
    },
    /// Looking at no target, in this world direction.
    Aversion {
        /// Unit direction, world.
        dir: Vec3,
    },
}

impl Focus {
    /// The index of the looked-at target, if any.
    pub fn target(&self) -> Option<usize> {
        match self {
            Focus::Target { index, .. } | Focus::Pursuit { index } => Some(*index),
            Focus::Aversion { .. } => None,
        }
    }
}

/// A look at target `index` landing at a random point of a person's face
/// (`face`) or an object.
pub fn look_at(rng: &mut SimRng, index: usize, face: bool) -> Focus {
    let s = if face { FACE_SPREAD_M } else { OBJECT_SPREAD_M };
    Focus::Target {
        index,
        offset: Vec3::new(s * gauss(rng), s * gauss(rng), s * gauss(rng)),
    }
}

/// How aversions are drawn relative to a reference direction (the main
/// conversation partner, the work area...).
#[derive(Debug, Clone, Copy)]
pub struct AversionSpec {
    /// Range of the absolute yaw offset from the reference, degrees.
    pub yaw_deg: (f64, f64),
    /// Range of the pitch offset from the reference, degrees (down is
    /// negative).
    pub pitch_deg: (f64, f64),
}

/// Draws an aversion direction around `reference` (world unit vector) seen
/// from `eye`, at least [`AVERSION_CLEARANCE_DEG`] from every present
/// target except `exclude` (the person's own target). Gives up after a few
/// tries and keeps the last draw.
pub fn aversion(
    rng: &mut SimRng,
    spec: &AversionSpec,
    eye: &Vec3,
    reference: &Vec3,
    targets: &[TargetSlot],
    exclude: Option<usize>,
) -> Focus {
    let (ry, rp) = angles(reference);
    let mut d = *reference;
    for _ in 0..12 {
        let sign = if uniform(rng, 0.0, 1.0) < 0.5 { -1.0 } else { 1.0 };
        let y = ry + sign * deg(uniform(rng, spec.yaw_deg.0, spec.yaw_deg.1));
        let p = (rp + deg(uniform(rng, spec.pitch_deg.0, spec.pitch_deg.1))).clamp(deg(-70.0), deg(60.0));
        d = dir(y, p);
        let clear = targets.iter().enumerate().all(|(i, tg)| {
            Some(i) == exclude
                || !tg.present
                || angle_between(&(tg.look - eye), &d) > deg(AVERSION_CLEARANCE_DEG)
        });
        if clear {
            break;
        }
    }
    Focus::Aversion { dir: d }
}

/// Chooses among options given the share of *time* each should get and the
/// (median, log-sd) of its episode duration: the choice probability of an
/// option is proportional to its share divided by its mean duration, so
/// that in the long run time shares match.
pub fn choose_by_share(rng: &mut SimRng, options: &[(f64, (f64, f64))]) -> usize {
    let w: Vec<f64> = options
        .iter()
        .map(|(share, (median, sd))| share / lognormal_mean(*median, *sd))
        .collect();
    pick(rng, &w)
}
