//! Calibration samples and the structure-of-arrays set that holds them.

use crate::geometry::{angles, Angles};
use crate::vfoa::TargetId;

/// One weak (or oracle) label: at some frame the user's estimated gaze was
/// `gaze`, their head pose `head`, and they are presumed to look at target
/// `label` whose direction was `target`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// `g`: uncalibrated gaze in the user's HCS.
    pub gaze: Angles,
    /// `h`: head pose relative to the sensor.
    pub head: Angles,
    /// `ĝ_j`: direction of the presumed target in the user's HCS.
    pub target: Angles,
    /// `j`: which target, used for the per-target weights of Eq. 18.
    pub label: TargetId,
}

impl Sample {
    /// True when every number is finite; only such samples enter a set.
    pub fn is_finite(&self) -> bool {
        [self.gaze, self.head, self.target]
            .iter()
            .all(|a| a.x.is_finite() && a.y.is_finite())
    }
}

/// A sample that was refused because one of its numbers is not finite.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("calibration sample has a non-finite value: {0:?}")]
pub struct NonFiniteSample(pub Sample);

/// A calibration set stored column by column (structure of arrays), so that
/// the residual loops of the robust fit stream through contiguous `f64`s and
/// vectorise.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SampleSet {
    pub(crate) gaze_yaw: Vec<f64>,
    pub(crate) gaze_pitch: Vec<f64>,
    pub(crate) head_yaw: Vec<f64>,
    pub(crate) head_pitch: Vec<f64>,
    pub(crate) target_yaw: Vec<f64>,
    pub(crate) target_pitch: Vec<f64>,
    pub(crate) label: Vec<TargetId>,
}

impl SampleSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty set that can hold `capacity` samples without reallocating.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            gaze_yaw: Vec::with_capacity(capacity),
            gaze_pitch: Vec::with_capacity(capacity),
            head_yaw: Vec::with_capacity(capacity),
            head_pitch: Vec::with_capacity(capacity),
            target_yaw: Vec::with_capacity(capacity),
            target_pitch: Vec::with_capacity(capacity),
            label: Vec::with_capacity(capacity),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.label.len()
    }

    /// True when the set holds no sample.
    pub fn is_empty(&self) -> bool {
        self.label.is_empty()
    }

    /// Appends a sample; refuses (and leaves the set unchanged) a sample with
    /// a non-finite value, so no NaN can ever reach a fit.
    pub fn push(&mut self, s: Sample) -> Result<(), NonFiniteSample> {
        if !s.is_finite() {
            return Err(NonFiniteSample(s));
        }
        self.gaze_yaw.push(s.gaze.x);
        self.gaze_pitch.push(s.gaze.y);
        self.head_yaw.push(s.head.x);
        self.head_pitch.push(s.head.y);
        self.target_yaw.push(s.target.x);
        self.target_pitch.push(s.target.y);
        self.label.push(s.label);
        Ok(())
    }

    /// Overwrites sample `index` (which must exist); refuses a non-finite
    /// sample and leaves the old one in place.
    pub fn replace(&mut self, index: usize, s: Sample) -> Result<(), NonFiniteSample> {
        if !s.is_finite() {
            return Err(NonFiniteSample(s));
        }
        self.gaze_yaw[index] = s.gaze.x;
        self.gaze_pitch[index] = s.gaze.y;
        self.head_yaw[index] = s.head.x;
        self.head_pitch[index] = s.head.y;
        self.target_yaw[index] = s.target.x;
        self.target_pitch[index] = s.target.y;
        self.label[index] = s.label;
        Ok(())
    }

    /// Sample `index`, if it exists.
    pub fn get(&self, index: usize) -> Option<Sample> {
        (index < self.len()).then(|| self.at(index))
    }

    fn at(&self, index: usize) -> Sample {
        Sample {
            gaze: angles(self.gaze_yaw[index], self.gaze_pitch[index]),
            head: angles(self.head_yaw[index], self.head_pitch[index]),
            target: angles(self.target_yaw[index], self.target_pitch[index]),
            label: self.label[index],
        }
    }

    /// All samples in storage order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = Sample> + '_ {
        (0..self.len()).map(move |i| self.at(i))
    }

    /// Removes every sample, keeping the allocation.
    pub fn clear(&mut self) {
        self.gaze_yaw.clear();
        self.gaze_pitch.clear();
        self.head_yaw.clear();
        self.head_pitch.clear();
        self.target_yaw.clear();
        self.target_pitch.clear();
        self.label.clear();
    }

    /// The labels, in storage order.
    pub fn labels(&self) -> &[TargetId] {
        &self.label
    }
}

impl FromIterator<Sample> for SampleSet {
    /// Collects samples, silently dropping non-finite ones.
    fn from_iter<I: IntoIterator<Item = Sample>>(iter: I) -> Self {
        let mut set = SampleSet::new();
        for s in iter {
            let _ = set.push(s);
        }
        set
    }
}
