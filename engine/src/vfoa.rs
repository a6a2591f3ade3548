//! Visual focus of attention (Eq. 5–6): the target nearest to the gaze, or
//! aversion when none is near enough.

use crate::geometry::{angular_distance, direction, target_direction, Angles};
use nalgebra::{Point3, UnitQuaternion};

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

/// Margin, in signed squared cosine (`c·|c|`), within which a target stays
/// a candidate after the fast screen of [`nearest_target`]. Since
/// `d(c·|c|)/dc = 2|c| ≤ 2`, a target screened out has a cosine at least
/// half this below the best one; rounding moves the screened values and the
/// exact distances by ~10⁻¹⁵, a million times less.
const SCREEN_MARGIN: f64 = 1e-9;

/// Screened values [`nearest_target`] keeps between its two passes; beyond
/// that many targets they are computed again.
const SCREEN_KEPT: usize = 64;

/// The VFOA of `gaze` among targets given by world position, for a user
/// whose eye is at `eye` with head rotation `head_rot`: the index in
/// `positions` of the target [`estimate_vfoa`] would return on their
/// [`target_direction`]s (targets where `skip(index)` holds, e.g. the user
/// themselves, and targets without a direction left out), `None` for
/// aversion.
///
/// Why not just that: the hot path gives every frame its VFOA among up to
/// 64 targets, and converting each target to angles and back costs three
/// `atan2`, four `sin_cos` and a `hypot` per target (≈ 10 µs a frame at 64
/// targets). Here every target is first screened by the cosine `c` between
/// the gaze, turned into the world frame once, and the vector `v` from the
/// eye to the target — as its signed square `c·|c| = (g·v)·|g·v| / |v|²`,
/// which orders targets as the cosine does without a square root (a dot
/// product, a squared norm and a division per target); only targets within
/// [`SCREEN_MARGIN`] of the best — the winner and any near-tie, usually one
/// target — get the exact distance.
/// Since `c·|c|` is monotone in the cosine, the cosine in the angle, and
/// rounding moves either by ~10⁻¹⁵, a screened-out target is always
/// farther than the best one, so the result, ties included, is exactly
/// [`estimate_vfoa`]'s.
pub fn nearest_target(
    gaze: Angles,
    eye: &Point3<f64>,
    head_rot: &UnitQuaternion<f64>,
    positions: &[Point3<f64>],
    skip: impl Fn(usize) -> bool,
    threshold: f64,
) -> Option<usize> {
    // The gaze turned into the world frame once, instead of every target
    // into the HCS: a rotation keeps dot products and norms.
    let g = head_rot * direction(gaze);
    // The signed squared cosine of each target, NaN where it cannot be
    // screened (a zero or non-finite vector): such a target is always
    // checked exactly.
    let cosine = |pos: &Point3<f64>| {
        let v = pos - eye;
        let dot = g.dot(&v);
        let c = dot * dot.abs() / v.norm_squared();
        if c.is_finite() {
            c
        } else {
            f64::NAN
        }
    };
    // The first targets' values are kept for the second pass (on the
    // stack: this runs for every frame of the hot path).
    let mut kept = [f64::NAN; SCREEN_KEPT];
    let mut best_cosine = f64::NEG_INFINITY;
    for (k, pos) in positions.iter().enumerate() {
        if !skip(k) {
            let c = cosine(pos);
            if let Some(slot) = kept.get_mut(k) {
                *slot = c;
            }
            best_cosine = best_cosine.max(c);
        }
    }
    let floor = best_cosine - SCREEN_MARGIN;
    let mut best = None;
    let mut best_distance = threshold;
    for (k, pos) in positions.iter().enumerate() {
        if skip(k) {
            continue;
        }
        let c = kept.get(k).copied().unwrap_or_else(|| cosine(pos));
        if c < floor {
            continue;
        }
        let Some(target) = target_direction(eye, head_rot, pos) else {
            continue;
        };
        let d = angular_distance(gaze, target);
        if d < best_distance {
            best_distance = d;
            best = Some(k);
        }
    }
    best
}

/// [`nearest_target`]'s definition, written out: every target's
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
    use proptest::prelude::*;

    fn point() -> impl Strategy<Value = Point3<f64>> {
        (-4.0..4.0f64, -1.0..2.5f64, -4.0..4.0f64).prop_map(|(x, y, z)| Point3::new(x, y, z))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// Random scenes of up to 80 targets (more than the kept cosines),
        /// some duplicated (exact ties), one at the eye (no direction), gaze
        /// aimed at or near a target.
        #[test]
        fn the_screened_vfoa_is_exactly_the_definition(
            eye in point(),
            axis in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
            angle in -1.5..1.5f64,
            mut positions in proptest::collection::vec(point(), 0..80),
            duplicates in proptest::collection::vec((0..64usize, 0..64usize), 0..4),
            aim in 0..64usize,
            offset in (-0.3..0.3f64, -0.3..0.3f64),
            threshold in 0.01..1.2f64,
            skip in 0..64usize,
            eye_target in proptest::bool::ANY,
        ) {
            let rot = UnitQuaternion::from_scaled_axis(
                nalgebra::Vector3::new(axis.0, axis.1, axis.2).normalize() * angle,
            );
            if positions.is_empty() {
                positions.push(Point3::new(0.0, 0.0, 2.0));
            }
            let n = positions.len();
            for (a, b) in duplicates {
                positions[b % n] = positions[a % n];
            }
            if eye_target {
                positions[skip % n] = eye;
            }
            // Gaze at one target's direction, moved by `offset`.
            let aimed = positions[aim % n];
            let gaze = target_direction(&eye, &rot, &aimed).unwrap_or(angles(0.0, 0.0))
                + angles(offset.0, offset.1);
            let skipped = (skip + 1) % n;
            let fast = nearest_target(gaze, &eye, &rot, &positions, |k| k == skipped, threshold);
            let slow = nearest_target_by_definition(gaze, &eye, &rot, &positions, |k| k == skipped, threshold, &mut Vec::new());
            prop_assert_eq!(fast, slow);
        }
    }

    #[test]
    fn the_screened_vfoa_breaks_exact_ties_by_order_and_keeps_the_threshold() {
        let eye = Point3::origin();
        let rot = UnitQuaternion::identity();
        let ahead = Point3::new(0.0, 0.0, 2.0);
        let left = Point3::new(2.0, 0.0, 2.0);
        let positions = [left, ahead, ahead, left];
        let at_ahead = angles(0.0, 0.0);
        let nearest = |gaze, skip: &dyn Fn(usize) -> bool, threshold| {
            nearest_target(gaze, &eye, &rot, &positions, skip, threshold)
        };
        assert_eq!(nearest(at_ahead, &|_| false, DEFAULT_VFOA_THRESHOLD), Some(1));
        assert_eq!(nearest(at_ahead, &|k| k == 1, DEFAULT_VFOA_THRESHOLD), Some(2));
        // 45° to the left is `left`; 20° is farther than 10° from both.
        let between = angles(20f64.to_radians(), 0.0);
        assert_eq!(nearest(between, &|_| false, DEFAULT_VFOA_THRESHOLD), None);
        assert_eq!(nearest(between, &|_| false, 0.5), Some(1));
        assert_eq!(nearest_target(at_ahead, &eye, &rot, &[eye], |_| false, 3.0), None);
    }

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
