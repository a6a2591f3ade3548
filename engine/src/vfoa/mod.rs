//! Visual focus of attention (Eq. 5–6): the target nearest to the gaze, or
//! aversion when none is near enough.

use crate::geometry::{angular_distance, target_direction, Angles};
use nalgebra::{Point3, UnitQuaternion};

mod nearest;

pub use nearest::{TargetPositions, VfoaThreshold};

/// Identifies a potential visual target (a person or an object) inside the
/// engine. The edges map their string ids to these small integers once, so
/// that labels and calibration samples stay `Copy` and compact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct TargetId(pub u32);

/// A target as seen by one user at one frame: its id and its direction `ĝ_j`
/// in that user's HCS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetView {
    /// Which target.
    pub id: TargetId,
    /// Its direction in the user's HCS.
    pub direction: Angles,
}

/// What a user looks at: a target, or nothing known (aversion).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Vfoa {
    /// Looking at this target.
    Target(TargetId),
    /// Looking at no known target.
    Aversion,
}

/// The paper's VFOA threshold τ: 10°, the angle of a 35 cm object at 2 m.
pub const DEFAULT_VFOA_THRESHOLD: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// `f_t`: the target whose direction is nearest to `gaze` if that angle is
/// below `threshold` (radians), else [`Vfoa::Aversion`].
///
/// Ties go to the first target in `targets`, so the result is deterministic.
/// A threshold of 90° or more never predicts aversion for targets in front.
pub fn estimate_vfoa(gaze: Angles, targets: &[TargetView], threshold: f64) -> Vfoa {
    let mut best = Vfoa::Aversion;
    let mut best_distance = threshold;
    for target in targets {
        let d = angular_distance(gaze, target.direction);
        if d < best_distance {
            best_distance = d;
            best = Vfoa::Target(target.id);
        }
    }
    best
}

/// [`TargetPositions::nearest`]'s definition, written out: every target's
/// [`target_direction`] collected into `views` (a scratch buffer, cleared
/// first), then [`estimate_vfoa`]. The reference the fast path is tested and
/// benchmarked against; it converts every target to angles, so it is not for
/// the hot path.
pub fn nearest_target_by_definition(
    gaze: Angles,
    eye: &Point3<f64>,
    head_rot: &UnitQuaternion<f64>,
    positions: &[Point3<f64>],
    skip: impl Fn(usize) -> bool,
    threshold: f64,
    views: &mut Vec<TargetView>,
) -> Option<usize> {
    views.clear();
    for (k, pos) in positions.iter().enumerate() {
        if skip(k) {
            continue;
        }
        if let Some(direction) = target_direction(eye, head_rot, pos) {
            views.push(TargetView {
                id: TargetId(k as u32),
                direction,
            });
        }
    }
    match estimate_vfoa(gaze, views, threshold) {
        Vfoa::Target(TargetId(k)) => Some(k as usize),
        Vfoa::Aversion => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::angles;

    fn deg(x: f64) -> f64 {
        x.to_radians()
    }

    #[test]
    fn nearest_target_within_threshold_wins() {
        let targets = [
            TargetView {
                id: TargetId(1),
                direction: angles(deg(-20.0), 0.0),
            },
            TargetView {
                id: TargetId(2),
                direction: angles(deg(15.0), 0.0),
            },
        ];
        let t = DEFAULT_VFOA_THRESHOLD;
        assert_eq!(
            estimate_vfoa(angles(deg(12.0), 0.0), &targets, t),
            Vfoa::Target(TargetId(2))
        );
        assert_eq!(
            estimate_vfoa(angles(deg(-11.0), 0.0), &targets, t),
            Vfoa::Target(TargetId(1))
        );
        assert_eq!(estimate_vfoa(angles(0.0, 0.0), &targets, t), Vfoa::Aversion);
        assert_eq!(
            estimate_vfoa(angles(0.0, 0.0), &targets, deg(90.0)),
            Vfoa::Target(TargetId(2))
        );
        assert_eq!(estimate_vfoa(angles(0.0, 0.0), &[], deg(90.0)), Vfoa::Aversion);
    }
}
