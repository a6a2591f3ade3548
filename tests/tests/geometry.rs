//! Geometry (method.md §1): `V` and `V⁻¹` are inverse on the valid range, the
//! angular distance is a metric equal to the clamped arccos of the dot
//! product, target directions rotate into the head frame, and head-rotation
//! quaternions must be normalised.

use gazecal_engine::geometry::{
    angles_of, angular_distance, direction, head_rotation, target_direction, QuaternionError,
};
use gazecal_engine::{angles, Angles};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_2, PI};

const POLE_MARGIN: f64 = 1e-6;

fn valid_angles() -> impl Strategy<Value = Angles> {
    (
        (-PI + 1e-12)..(PI - 1e-12),
        (-FRAC_PI_2 + POLE_MARGIN)..(FRAC_PI_2 - POLE_MARGIN),
    )
        .prop_map(|(y, p)| angles(y, p))
}

fn deg(x: f64) -> f64 {
    x.to_radians()
}

fn assert_angles_near(got: Angles, want: Angles, tol: f64, what: &str) {
    assert!(
        (got - want).abs().max() < tol,
        "{what}: got ({:.9}°, {:.9}°), want ({:.9}°, {:.9}°)",
        got.x.to_degrees(),
        got.y.to_degrees(),
        want.x.to_degrees(),
        want.y.to_degrees()
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn angles_of_inverts_direction(a in valid_angles()) {
        let v = direction(a);
        prop_assert!((v.norm() - 1.0).abs() < 1e-14, "V is not unit: {}", v.norm());
        let back = angles_of(&v).expect("a unit vector has a direction");
        prop_assert!((back.x - a.x).abs() < 1e-12, "yaw {} -> {}", a.x, back.x);
        prop_assert!((back.y - a.y).abs() < 1e-12, "pitch {} -> {}", a.y, back.y);
    }

    #[test]
    fn angles_of_ignores_the_length(a in valid_angles(), scale in 1e-3f64..1e3) {
        let back = angles_of(&(direction(a) * scale)).unwrap();
        prop_assert!((back - a).abs().max() < 1e-12);
    }

    #[test]
    fn angular_distance_is_symmetric_and_bounded(a in valid_angles(), b in valid_angles()) {
        let ab = angular_distance(a, b);
        let ba = angular_distance(b, a);
        prop_assert!(ab.is_finite());
        prop_assert!((0.0..=PI).contains(&ab), "d = {ab}");
        prop_assert!((ab - ba).abs() < 1e-15, "{ab} vs {ba}");
        prop_assert!(angular_distance(a, a) < 1e-15);
    }

    #[test]
    fn angular_distance_is_the_clamped_arccos(a in valid_angles(), b in valid_angles()) {
        let dot = direction(a).dot(&direction(b)).clamp(-1.0, 1.0);
        let reference = dot.acos();
        // arccos loses precision near 0 and π; compare away from them.
        prop_assume!(reference > 1e-3 && reference < PI - 1e-3);
        let d = angular_distance(a, b);
        prop_assert!((d - reference).abs() < 1e-9, "{d} vs arccos {reference}");
    }

    #[test]
    fn angular_distance_satisfies_the_triangle_inequality(
        a in valid_angles(),
        b in valid_angles(),
        c in valid_angles(),
    ) {
        let ac = angular_distance(a, c);
        let via_b = angular_distance(a, b) + angular_distance(b, c);
        prop_assert!(ac <= via_b + 1e-12, "d(a,c) = {ac} > d(a,b) + d(b,c) = {via_b}");
    }

    #[test]
    fn pure_yaw_rotation_shifts_yaw(head_yaw in -1.2f64..1.2, target in valid_angles()) {
        // Rotating the head by ψ about the vertical axis shifts every HCS yaw by −ψ
        // (modulo 2π) and leaves the pitch unchanged.
        let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), head_yaw);
        let eye = Point3::new(0.2, 1.1, -0.3);
        let pos = eye + direction(target) * 2.5;
        let got = target_direction(&eye, &rot, &pos).unwrap();
        let wrap = |x: f64| (x + PI).rem_euclid(2.0 * PI) - PI;
        prop_assert!(wrap(got.x - (target.x - head_yaw)).abs() < 1e-9, "{got:?}");
        prop_assert!((got.y - target.y).abs() < 1e-9);
    }
}

#[test]
fn poles_and_zero_have_the_expected_directions() {
    assert_eq!(angles_of(&Vector3::zeros()), None);
    assert_eq!(angles_of(&Vector3::new(f64::NAN, 0.0, 1.0)), None);
    assert_eq!(angles_of(&Vector3::new(0.0, f64::INFINITY, 1.0)), None);
    let up = angles_of(&Vector3::new(0.0, 3.0, 0.0)).unwrap();
    assert!((up.y - FRAC_PI_2).abs() < 1e-15);
    let down = angles_of(&Vector3::new(0.0, -0.5, 0.0)).unwrap();
    assert!((down.y + FRAC_PI_2).abs() < 1e-15);
    let left = angles_of(&Vector3::new(1.0, 0.0, 0.0)).unwrap();
    assert_angles_near(left, angles(FRAC_PI_2, 0.0), 1e-15, "+x is yaw +90°");
}

#[test]
fn known_angular_distances() {
    assert!((angular_distance(angles(0.0, 0.0), angles(deg(90.0), 0.0)) - FRAC_PI_2).abs() < 1e-15);
    assert!((angular_distance(angles(deg(10.0), 0.0), angles(deg(-20.0), 0.0)) - deg(30.0)).abs() < 1e-14);
    assert!((angular_distance(angles(0.3, deg(10.0)), angles(0.3, deg(-15.0))) - deg(25.0)).abs() < 1e-14);
    // Same pitch at the pole: yaw no longer matters.
    let near_pole = FRAC_PI_2 - 1e-9;
    assert!(angular_distance(angles(0.0, near_pole), angles(2.0, near_pole)) < 2e-9);
    assert!((angular_distance(angles(0.0, 0.0), angles(PI - 1e-12, 0.0)) - (PI - 1e-12)).abs() < 1e-12);
}

#[test]
fn head_yawed_left_sees_straight_ahead_on_its_right() {
    // Yaw is positive towards +x, the user's left: turning the head 30° left is a
    // rotation of +30° about +y (it takes +z to (sin 30°, 0, cos 30°)).
    let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), deg(30.0));
    assert!((rot * Vector3::z() - direction(angles(deg(30.0), 0.0))).norm() < 1e-15);
    let eye = Point3::new(0.1, 1.2, 0.0);
    let ahead = Point3::new(0.1, 1.2, 3.0);
    let d = target_direction(&eye, &rot, &ahead).unwrap();
    assert_angles_near(d, angles(deg(-30.0), 0.0), 1e-12, "ahead, head 30° left");
    // A target 10° to the world's left appears 20° to the right.
    let left10 = eye + direction(angles(deg(10.0), 0.0)) * 2.0;
    let d = target_direction(&eye, &rot, &left10).unwrap();
    assert_angles_near(d, angles(deg(-20.0), 0.0), 1e-12, "10° left, head 30° left");
    // The same head seen with the identity rotation: directions are world directions.
    let id = UnitQuaternion::identity();
    let d = target_direction(&eye, &id, &left10).unwrap();
    assert_angles_near(d, angles(deg(10.0), 0.0), 1e-12, "identity rotation");
    assert_eq!(target_direction(&eye, &rot, &eye), None);
}

#[test]
fn head_pitched_up_sees_straight_ahead_below() {
    // Pitching the head up by 20° takes +z to (0, sin 20°, cos 20°): a rotation of
    // −20° about +x.
    let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -deg(20.0));
    assert!((rot * Vector3::z() - direction(angles(0.0, deg(20.0)))).norm() < 1e-15);
    let eye = Point3::new(0.0, 1.2, 0.0);
    let ahead = Point3::new(0.0, 1.2, 2.0);
    let d = target_direction(&eye, &rot, &ahead).unwrap();
    assert_angles_near(d, angles(0.0, deg(-20.0)), 1e-12, "ahead, head 20° up");
    // A target 35° up in the world appears 15° up.
    let up35 = eye + direction(angles(0.0, deg(35.0))) * 1.5;
    let d = target_direction(&eye, &rot, &up35).unwrap();
    assert_angles_near(d, angles(0.0, deg(15.0)), 1e-12, "35° up, head 20° up");
}

#[test]
fn head_yawed_then_pitched_matches_the_composed_rotation() {
    // Head turned 25° left then pitched 10° down (in its own frame): the head's
    // forward axis points at V(25°, −10°) in the world, so that world direction
    // is straight ahead in the HCS.
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), deg(25.0));
    let pitch = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), deg(10.0));
    let rot = yaw * pitch;
    let eye = Point3::new(-0.4, 1.0, 0.5);
    let forward = eye + direction(angles(deg(25.0), deg(-10.0))) * 2.0;
    let d = target_direction(&eye, &rot, &forward).unwrap();
    assert_angles_near(d, angles(0.0, 0.0), 1e-12, "head forward");
    // And a world point is found back by rotating its HCS direction out again.
    let pos = Point3::new(1.0, 0.3, 2.0);
    let d = target_direction(&eye, &rot, &pos).unwrap();
    let back = eye + rot * direction(d) * (pos - eye).norm();
    assert!((back - pos).norm() < 1e-12, "{back:?} vs {pos:?}");
}

#[test]
fn head_rotation_checks_the_norm() {
    for norm in [1.02, 0.98, 1.0101, 1.2, 0.0] {
        let got = head_rotation([norm, 0.0, 0.0, 0.0]);
        assert!(
            matches!(got, Err(QuaternionError::NotNormalised { .. })),
            "norm {norm}: {got:?}"
        );
    }
    // Norm 1.02 spread over all components.
    let s = 1.02 / 2.0;
    assert!(matches!(
        head_rotation([s, s, s, s]),
        Err(QuaternionError::NotNormalised { norm, .. }) if (norm - 1.02).abs() < 1e-12
    ));
    for norm in [1.005, 0.995, 1.0, 1.0099] {
        let q = head_rotation([norm, 0.0, 0.0, 0.0]).unwrap_or_else(|e| panic!("norm {norm}: {e}"));
        assert!((q.angle()).abs() < 1e-15);
    }
    // An accepted, slightly unnormalised rotation is renormalised: 30° about +y.
    let half = deg(15.0);
    let q = head_rotation([1.005 * half.cos(), 0.0, 1.005 * half.sin(), 0.0]).unwrap();
    assert!((q.quaternion().norm() - 1.0).abs() < 1e-15);
    assert!((q * Vector3::z() - direction(angles(deg(30.0), 0.0))).norm() < 1e-12);
    assert_eq!(
        head_rotation([1.0, f64::NAN, 0.0, 0.0]),
        Err(QuaternionError::NonFinite)
    );
    assert_eq!(
        head_rotation([1.0, 0.0, f64::INFINITY, 0.0]),
        Err(QuaternionError::NonFinite)
    );
}
