//! Constraints that weak labels must also satisfy: the physical constraint
//! (Eq. 9) and the gaze-cue constraint (Sec. 6.2.5).

use crate::geometry::{angular_distance, Angles};
use crate::sample::Sample;

/// Eq. 9: a person rarely looks at something far from where the head points,
/// so a label whose target direction (in the HCS, where the head direction is
/// zero) lies outside these bounds is dropped. Bounds are in radians and may
/// be asymmetric (people look down more easily than up).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicalConstraint {
    /// Most negative accepted target yaw (towards the user's right).
    pub yaw_min: f64,
    /// Most positive accepted target yaw (towards the user's left).
    pub yaw_max: f64,
    /// Most negative accepted target pitch (downwards).
    pub pitch_min: f64,
    /// Most positive accepted target pitch (upwards).
    pub pitch_max: f64,
}

impl PhysicalConstraint {
    /// `|ĝ_yaw| ≤ yaw` and `|ĝ_pitch| ≤ pitch` (radians).
    pub fn symmetric(yaw: f64, pitch: f64) -> Self {
        PhysicalConstraint {
            yaw_min: -yaw,
            yaw_max: yaw,
            pitch_min: -pitch,
            pitch_max: pitch,
        }
    }

    /// True when the target direction is inside the bounds.
    #[inline]
    pub fn admits(&self, target: Angles) -> bool {
        (self.yaw_min..=self.yaw_max).contains(&target.x)
            && (self.pitch_min..=self.pitch_max).contains(&target.y)
    }
}

impl Default for PhysicalConstraint {
    /// The paper's 30° on both axes.
    fn default() -> Self {
        let thirty = 30f64.to_radians();
        PhysicalConstraint::symmetric(thirty, thirty)
    }
}

/// The constraints in use, applied to every weak label.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Constraints {
    /// The physical constraint, if used (the paper always uses it).
    pub physical: Option<PhysicalConstraint>,
    /// Gaze-cue constraint: keep a label only if the uncalibrated gaze is
    /// within this angle (radians) of it. Off by default.
    pub gaze_cue: Option<f64>,
}

impl Default for Constraints {
    fn default() -> Self {
        Constraints {
            physical: Some(PhysicalConstraint::default()),
            gaze_cue: None,
        }
    }
}

impl Constraints {
    /// No constraint at all (the raw task prior).
    pub fn none() -> Self {
        Constraints {
            physical: None,
            gaze_cue: None,
        }
    }

    /// True when `sample` satisfies every constraint in use.
    #[inline]
    pub fn admits(&self, sample: &Sample) -> bool {
        self.physical.is_none_or(|p| p.admits(sample.target))
            && self
                .gaze_cue
                .is_none_or(|max| angular_distance(sample.gaze, sample.target) <= max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::angles;
    use crate::vfoa::TargetId;

    fn sample(gaze: Angles, target: Angles) -> Sample {
        Sample {
            gaze,
            head: angles(0.0, 0.0),
            target,
            label: TargetId(0),
        }
    }

    #[test]
    fn physical_bounds_are_per_axis_and_may_be_asymmetric() {
        let d = |x: f64| x.to_radians();
        let c = PhysicalConstraint {
            yaw_min: d(-30.0),
            yaw_max: d(30.0),
            pitch_min: d(-40.0),
            pitch_max: d(15.0),
        };
        assert!(c.admits(angles(d(29.9), d(-39.9))));
        assert!(!c.admits(angles(d(30.1), 0.0)));
        assert!(!c.admits(angles(0.0, d(15.1))));
        assert!(c.admits(angles(0.0, d(-20.0))));
        assert!(!PhysicalConstraint::default().admits(angles(0.0, d(-31.0))));
    }

    #[test]
    fn gaze_cue_keeps_only_nearby_labels() {
        let d = |x: f64| x.to_radians();
        let c = Constraints {
            physical: None,
            gaze_cue: Some(d(20.0)),
        };
        assert!(c.admits(&sample(angles(d(10.0), 0.0), angles(d(25.0), 0.0))));
        assert!(!c.admits(&sample(angles(d(-10.0), 0.0), angles(d(25.0), 0.0))));
        assert!(Constraints::none().admits(&sample(angles(3.0, 1.0), angles(-3.0, -1.0))));
    }
}
