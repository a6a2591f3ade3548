//! Weak VFOA labels from the interaction context (Sec. 4.4): the
//! conversation prior (Eq. 7), the manipulation prior (Eq. 8), the oracle
//! labels of the supervised mode, and the per-user labeller that combines
//! them with the constraints.

use crate::constraint::Constraints;
use crate::geometry::{target_direction, Angles};
use crate::sample::Sample;
use crate::vfoa::{TargetId, TargetView};
use nalgebra::{Point3, UnitQuaternion};
use std::collections::VecDeque;

/// One frame of one user, with what is needed to compute target directions
/// later (the manipulation prior labels frames after the fact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UserFrame {
    /// Session time, seconds.
    pub t: f64,
    /// `g`: uncalibrated gaze in the HCS.
    pub gaze: Angles,
    /// `h`: head pose relative to the sensor.
    pub head: Angles,
    /// Eye position in the world frame (origin of the HCS).
    pub eye: Point3<f64>,
    /// HCS → world rotation.
    pub head_rot: UnitQuaternion<f64>,
    /// The estimator flagged this frame's gaze as unusable.
    pub blink: bool,
}

/// Who is speaking right now, as reported by voice-activity detection.
///
/// Tiny and allocation-free after warm-up: a meeting has a handful of
/// people.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SpeakingState {
    speaking: Vec<TargetId>,
}

impl SpeakingState {
    /// Nobody speaks.
    pub fn new() -> Self {
        Self::default()
    }

    /// Applies a change of speaking status of `person`.
    pub fn set(&mut self, person: TargetId, speaking: bool) {
        let position = self.speaking.iter().position(|p| *p == person);
        match (speaking, position) {
            (true, None) => self.speaking.push(person),
            (false, Some(i)) => {
                self.speaking.swap_remove(i);
            }
            _ => {}
        }
    }

    /// The people currently speaking, in no particular order.
    pub fn speakers(&self) -> &[TargetId] {
        &self.speaking
    }
}

/// Eq. 7: when exactly one person speaks, that person is not `user`, and is a
/// current target of `user`, the user is presumed to look at them.
pub fn conversation_label(
    user: TargetId,
    speakers: &[TargetId],
    targets: &[TargetView],
) -> Option<TargetView> {
    match speakers {
        [speaker] if *speaker != user => targets.iter().find(|t| t.id == *speaker).copied(),
        _ => None,
    }
}

/// The supervised mode's label: the annotated target, if the annotation is a
/// current target and the frame is not a blink. Evaluation only.
pub fn oracle_label(frame: &UserFrame, truth: Option<TargetId>, targets: &[TargetView]) -> Option<Sample> {
    let truth = truth?;
    if frame.blink {
        return None;
    }
    let target = targets.iter().find(|t| t.id == truth)?;
    Some(Sample {
        gaze: frame.gaze,
        head: frame.head,
        target: target.direction,
        label: truth,
    })
}

/// Eq. 8's window: frames with `t ∈ [t0 − before_start, t0 − before_end]`
/// are presumed to look where the hand acts at `t0`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManipulationWindow {
    /// Seconds before the event where the window opens (paper: 1.0).
    pub before_start: f64,
    /// Seconds before the event where it closes (paper: 0.6).
    pub before_end: f64,
}

impl Default for ManipulationWindow {
    fn default() -> Self {
        ManipulationWindow {
            before_start: 1.0,
            before_end: 0.6,
        }
    }
}

/// Frames closer than this to a window edge count as inside it, so that
/// frame times computed as `index / fps` are not lost to rounding.
const WINDOW_EDGE_TOLERANCE: f64 = 1e-6;

impl ManipulationWindow {
    /// True when a frame at `t` lies in the window of an event at `t0`.
    #[inline]
    pub fn contains(&self, t: f64, t0: f64) -> bool {
        t >= t0 - self.before_start - WINDOW_EDGE_TOLERANCE
            && t <= t0 - self.before_end + WINDOW_EDGE_TOLERANCE
    }
}

/// How weak labels are produced for one user.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabelConfig {
    /// Use the conversation prior.
    pub conversation: bool,
    /// Use the manipulation prior.
    pub manipulation: bool,
    /// The manipulation window.
    pub window: ManipulationWindow,
    /// Constraints every label must satisfy.
    pub constraints: Constraints,
    /// How long (seconds) frames are kept for labelling by events that arrive
    /// late, beyond the window itself.
    pub event_delay: f64,
    /// Most frames kept per user for the manipulation prior; when full, the
    /// oldest is dropped. Bounds memory whatever the frame rate.
    pub history_capacity: usize,
}

impl Default for LabelConfig {
    /// Both task priors pooled, the physical constraint at 30°.
    fn default() -> Self {
        LabelConfig {
            conversation: true,
            manipulation: true,
            window: ManipulationWindow::default(),
            constraints: Constraints::default(),
            event_delay: 1.0,
            history_capacity: 256,
        }
    }
}

/// A weak label produced by the [`WeakLabeller`]: the sample and the time of
/// the frame it comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Labelled {
    /// Time of the labelled frame.
    pub t: f64,
    /// The calibration sample.
    pub sample: Sample,
}

/// The per-user weak labeller: feeds frames and context events in time
/// order, gets calibration samples out. Blink frames never produce a sample,
/// and every sample satisfies the configured constraints.
#[derive(Debug, Clone)]
pub struct WeakLabeller {
    user: TargetId,
    config: LabelConfig,
    history: VecDeque<UserFrame>,
}

impl WeakLabeller {
    /// A labeller for `user`; its history is allocated once, here.
    pub fn new(user: TargetId, config: LabelConfig) -> Self {
        let capacity = if config.manipulation {
            config.history_capacity
        } else {
            0
        };
        WeakLabeller {
            user,
            config,
            history: VecDeque::with_capacity(capacity),
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &LabelConfig {
        &self.config
    }

    /// A new frame of this user. Returns the conversation-prior sample of
    /// this frame, if any, and remembers the frame for events that will
    /// arrive later.
    pub fn on_frame(
        &mut self,
        frame: &UserFrame,
        speakers: &[TargetId],
        targets: &[TargetView],
    ) -> Option<Labelled> {
        if self.config.manipulation && self.config.history_capacity > 0 {
            let keep_after = frame.t - self.config.window.before_start - self.config.event_delay;
            while self.history.front().is_some_and(|f| f.t < keep_after) {
                self.history.pop_front();
            }
            if self.history.len() == self.config.history_capacity {
                self.history.pop_front();
            }
            self.history.push_back(*frame);
        }
        if !self.config.conversation || frame.blink {
            return None;
        }
        let target = conversation_label(self.user, speakers, targets)?;
        let sample = Sample {
            gaze: frame.gaze,
            head: frame.head,
            target: target.direction,
            label: target.id,
        };
        self.admit(frame.t, sample)
    }

    /// A grasp or release by this user at `t0`, at world position `pos`, of
    /// the object `label`: emits one sample per remembered frame in the
    /// window before it, each with the object's direction from that frame's
    /// own eye position and head rotation.
    pub fn on_action(&self, t0: f64, pos: &Point3<f64>, label: TargetId, mut emit: impl FnMut(Labelled)) {
        if !self.config.manipulation {
            return;
        }
        for frame in &self.history {
            if frame.blink || !self.config.window.contains(frame.t, t0) {
                continue;
            }
            let Some(direction) = target_direction(&frame.eye, &frame.head_rot, pos) else {
                continue;
            };
            let sample = Sample {
                gaze: frame.gaze,
                head: frame.head,
                target: direction,
                label,
            };
            if let Some(labelled) = self.admit(frame.t, sample) {
                emit(labelled);
            }
        }
    }

    fn admit(&self, t: f64, sample: Sample) -> Option<Labelled> {
        (sample.is_finite() && self.config.constraints.admits(&sample)).then_some(Labelled { t, sample })
    }
}
