//! The simulator's own small geometry (independent of `gazecal-engine`):
//! the spec's direction function `V(yaw, pitch)`, its inverse, head
//! rotations and sensor frames.
//!
//! World frame: metres, y up (floor at y = 0). HCS: x = the user's left,
//! y = up, z = forward; a head rotation maps HCS vectors into the world.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// A 3-vector in metres (positions) or a unit direction.
pub type Vec3 = Vector3<f64>;

/// `V(yaw, pitch) = (cos p · sin y, sin p, cos p · cos y)`.
pub fn dir(yaw: f64, pitch: f64) -> Vec3 {
    Vec3::new(pitch.cos() * yaw.sin(), pitch.sin(), pitch.cos() * yaw.cos())
}

/// `V⁻¹`: `(yaw, pitch) = (atan2(x, z), asin(y))` of the normalised vector;
/// `(0, 0)` for a zero vector.
pub fn angles(v: &Vec3) -> (f64, f64) {
    let n = v.norm();
    if n <= f64::EPSILON {
        return (0.0, 0.0);
    }
    let u = v / n;
    (u.x.atan2(u.z), u.y.clamp(-1.0, 1.0).asin())
}

/// Angle in radians between two (not necessarily unit) vectors.
pub fn angle_between(a: &Vec3, b: &Vec3) -> f64 {
    let d = a.normalize().dot(&b.normalize());
    d.clamp(-1.0, 1.0).acos()
}

/// Wraps an angle into `(-π, π]`.
pub fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut x = a % two_pi;
    if x > std::f64::consts::PI {
        x -= two_pi;
    } else if x <= -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

/// Head rotation HCS→world for a head turned by `yaw` (about world up,
/// positive towards +x), raised by `pitch` and rolled by `roll` (about the
/// forward axis): `R = R_y(yaw) · R_x(−pitch) · R_z(roll)`, so that
/// `R · e_z = V(yaw, pitch)`.
pub fn head_rotation(yaw: f64, pitch: f64, roll: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), yaw)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), -pitch)
        * Rotation3::from_axis_angle(&Vector3::z_axis(), roll)
}

/// The rotation as a unit quaternion `[w, x, y, z]`.
pub fn quat_wxyz(r: &Rotation3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(r);
    [q.w, q.i, q.j, q.k]
}

/// A frame at `from` whose z axis points at `to`, y axis as close to world
/// up as possible and x = y × z (a right-handed HCS-like frame "facing"
/// `to`). Columns are the frame's axes in world coordinates.
pub fn frame_facing(from: &Vec3, to: &Vec3) -> Rotation3<f64> {
    let z = (to - from).normalize();
    let up = Vec3::y();
    let x = up.cross(&z);
    let x = if x.norm() < 1e-9 { Vec3::x() } else { x.normalize() };
    let y = z.cross(&x);
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))
}

/// Degrees to radians.
pub fn deg(d: f64) -> f64 {
    d.to_radians()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn v_and_inverse_round_trip() {
        let (y, p) = angles(&dir(0.4, -0.3));
        assert!((y - 0.4).abs() < 1e-12 && (p + 0.3).abs() < 1e-12);
    }

    #[test]
    fn head_rotation_maps_forward_to_v() {
        let r = head_rotation(0.7, 0.2, 0.1);
        let f = r * Vec3::z();
        assert!((f - dir(0.7, 0.2)).norm() < 1e-12);
        let q = quat_wxyz(&r);
        let n: f64 = q.iter().map(|c| c * c).sum();
        assert!((n - 1.0).abs() < 1e-12);
    }

    #[test]
    fn facing_frame_points_at_target() {
        let f = frame_facing(&Vec3::new(0.0, 1.2, 0.0), &Vec3::new(1.0, 1.2, 1.0));
        let (y, p) = angles(&(f.inverse() * Vec3::new(1.0, 0.0, 1.0)));
        assert!(y.abs() < 1e-12 && p.abs() < 1e-12);
        // x axis is the left of someone facing the target
        assert!(((f * Vec3::x()) - Vec3::new(1.0, 0.0, -1.0).normalize()).norm() < 1e-12);
    }
}
