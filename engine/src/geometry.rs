//! Directions, rotations and angles between directions.
//!
//! The conventions are those of the session recording format: a direction in
//! a frame is a `(yaw, pitch)` pair whose unit vector is
//! `V(yaw, pitch) = (cos p · sin y, sin p, cos p · cos y)`, yaw positive towards
//! +x (the user's left in the HCS), pitch positive upwards.

use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector2, Vector3};

/// A direction as `[yaw, pitch]` in radians (`x` = yaw, `y` = pitch).
///
/// A plain nalgebra vector so that calibration models can be applied with
/// ordinary matrix arithmetic.
pub type Angles = Vector2<f64>;

/// Builds an [`Angles`] from yaw and pitch in radians.
#[inline]
pub fn angles(yaw: f64, pitch: f64) -> Angles {
    Vector2::new(yaw, pitch)
}

/// `V(yaw, pitch)`: the unit vector of a direction.
#[inline]
pub fn direction(a: Angles) -> Vector3<f64> {
    let (sy, cy) = a.x.sin_cos();
    let (sp, cp) = a.y.sin_cos();
    Vector3::new(cp * sy, sp, cp * cy)
}

/// `V⁻¹(v)`: the direction of a vector, which need not be normalised.
///
/// Pitch is computed as `atan2(y, √(x² + z²))`, which equals `asin(y)` for a
/// unit vector but keeps full precision near ±90° and tolerates vectors that
/// are not exactly unit length. Returns `None` for the zero vector or a
/// non-finite one, which have no direction.
#[inline]
pub fn angles_of(v: &Vector3<f64>) -> Option<Angles> {
    let horizontal = v.x.hypot(v.z);
    if !(horizontal.is_finite() && v.y.is_finite()) || (horizontal == 0.0 && v.y == 0.0) {
        return None;
    }
    Some(Vector2::new(v.x.atan2(v.z), v.y.atan2(horizontal)))
}

/// Angle in radians between two directions, `d(a, b) = ∠(V(a), V(b))`.
///
/// Uses `atan2(‖u × v‖, u · v)`, which is the clamped `arccos(u · v)` of the
/// method but accurate near 0 and π where `arccos` loses half the digits.
#[inline]
pub fn angular_distance(a: Angles, b: Angles) -> f64 {
    vector_angle(&direction(a), &direction(b))
}

/// Angle in radians between two non-zero vectors (see [`angular_distance`]).
#[inline]
pub fn vector_angle(u: &Vector3<f64>, v: &Vector3<f64>) -> f64 {
    u.cross(v).norm().atan2(u.dot(v))
}

/// Why a quaternion could not be used as a head rotation.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum QuaternionError {
    /// A component is NaN or infinite.
    #[error("quaternion has a non-finite component")]
    NonFinite,
    /// The norm is outside `1 ± tolerance`: probably not a rotation at all.
    #[error("quaternion norm {norm} is not within 1 ± {tolerance}")]
    NotNormalised {
        /// The norm found.
        norm: f64,
        /// The accepted deviation from 1.
        tolerance: f64,
    },
}

/// Accepted deviation of a head-rotation quaternion's norm from 1 (the
/// recording format's rule).
pub const QUATERNION_NORM_TOLERANCE: f64 = 0.01;

/// Turns a `[w, x, y, z]` quaternion into the HCS → world rotation, refusing
/// anything whose norm is not within `1 ± 0.01` and renormalising the rest.
pub fn head_rotation(wxyz: [f64; 4]) -> Result<UnitQuaternion<f64>, QuaternionError> {
    if wxyz.iter().any(|c| !c.is_finite()) {
        return Err(QuaternionError::NonFinite);
    }
    let q = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(QuaternionError::NotNormalised {
            norm,
            tolerance: QUATERNION_NORM_TOLERANCE,
        });
    }
    Ok(UnitQuaternion::new_normalize(q))
}

/// `ĝ_j`: the direction of a target at `pos` (world) seen from the eye at
/// `eye` (world), expressed in the user's HCS given by `head_rot`
/// (HCS → world).
///
/// Returns `None` when the target coincides with the eye, which has no
/// direction.
#[inline]
pub fn target_direction(
    eye: &Point3<f64>,
    head_rot: &UnitQuaternion<f64>,
    pos: &Point3<f64>,
) -> Option<Angles> {
    let in_hcs = head_rot.inverse_transform_vector(&(pos - eye));
    angles_of(&in_hcs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn straight_ahead_is_plus_z() {
        let v = direction(angles(0.0, 0.0));
        assert!((v - Vector3::z()).norm() < 1e-15);
        let left = direction(angles(FRAC_PI_2, 0.0));
        assert!((left - Vector3::x()).norm() < 1e-15);
        let up = direction(angles(0.0, FRAC_PI_2));
        assert!((up - Vector3::y()).norm() < 1e-15);
    }

    #[test]
    fn angular_distance_is_accurate_at_the_extremes() {
        let a = angles(0.3, -0.2);
        let tiny = angles(0.3 + 1e-9, -0.2);
        let d = angular_distance(a, tiny);
        let expected = 1e-9 * (-0.2f64).cos();
        assert!((d - expected).abs() < 1e-15, "{d} vs {expected}");
        let opposite = angles(0.3 + PI, 0.2);
        assert!((angular_distance(a, opposite) - PI).abs() < 1e-12);
    }

    #[test]
    fn target_direction_rotates_into_the_hcs() {
        // Head turned 90° to its left (about +y): world +z is on the HCS's right.
        let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2);
        let eye = Point3::new(0.0, 1.0, 0.0);
        let ahead_in_world = Point3::new(0.0, 1.0, 2.0);
        let d = target_direction(&eye, &rot, &ahead_in_world).unwrap();
        assert!((d.x + FRAC_PI_2).abs() < 1e-12 && d.y.abs() < 1e-12, "{d:?}");
        assert_eq!(target_direction(&eye, &rot, &eye), None);
    }

    #[test]
    fn quaternions_must_be_normalised() {
        assert!(head_rotation([1.0, 0.0, 0.0, 0.0]).is_ok());
        assert!(head_rotation([1.005, 0.0, 0.0, 0.0]).is_ok());
        assert!(matches!(
            head_rotation([1.2, 0.0, 0.0, 0.0]),
            Err(QuaternionError::NotNormalised { .. })
        ));
        assert_eq!(
            head_rotation([f64::NAN, 0.0, 0.0, 0.0]),
            Err(QuaternionError::NonFinite)
        );
    }
}
