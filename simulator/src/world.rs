//! World geometry: where people sit or stand, where their sensors are, and
//! the visual targets (people's nose tips, objects, markers).
//!
//! World frame: metres, y up, floor at y = 0.

use gazecal_recording::TargetKind;
use nalgebra::Rotation3;

use crate::geometry::{deg, frame_facing, Vec3};
use crate::scenario::Scenario;

/// Eye height of a seated adult, metres (anthropometric sitting eye height
/// ≈ 1.15–1.25 m above the floor on a standard 0.45 m chair).
pub const SEATED_EYE_HEIGHT: f64 = 1.2;
/// Eye height of a standing adult, metres (adult stature ≈ 1.70 m, eyes
/// ≈ 0.1 m lower).
pub const STANDING_EYE_HEIGHT: f64 = 1.6;
/// Table / desk top height, metres (standard furniture).
pub const TABLE_HEIGHT: f64 = 0.75;
/// Nose tip in the HCS relative to the eye midpoint, metres: 2.5 cm below
/// and 2 cm in front (the paper's "nose-to-eye distance is around 3 cm",
/// Sec. 4.3).
pub const NOSE_OFFSET_HCS: [f64; 3] = [0.0, -0.025, 0.02];
/// UBImpressed interlocutor distance, metres ("sitting in front of each
/// other at a distance of two meters", paper Sec. 3.1).
pub const INTERVIEW_DISTANCE: f64 = 2.0;
/// Receptionist–client distance across the desk, metres (assumption: a
/// reception desk ≈ 0.8 m deep plus standing room).
pub const DESK_DISTANCE: f64 = 1.3;
/// UBImpressed sensor azimuth from a participant's straight-ahead
/// direction ("recording each participant from the side (around 45°)",
/// paper Sec. 3.1).
pub const DYAD_SENSOR_AZIMUTH_DEG: f64 = 45.0;
/// Horizontal distance of the UBImpressed sensors from the participant,
/// metres (assumption: on the table, about half way).
pub const DYAD_SENSOR_DISTANCE: f64 = 1.0;
/// KTH-Idiap: eye distance from the table centre, metres (assumption: a
/// 1.2 m square table, people seated 0.25 m back from its edge).
pub const MEETING_RADIUS: f64 = 0.85;
/// KTH-Idiap sensor distance in front of each participant, metres
/// ("placed on the table at around 0.8 meters in front of each
/// participant", paper Sec. 3.2).
pub const MEETING_SENSOR_DISTANCE: f64 = 0.8;
/// ManiGaze: the robot (Baxter) stands this far in front of the user,
/// metres, across the table (assumption from the paper's Fig. 4).
pub const ROBOT_DISTANCE: f64 = 1.4;
/// ManiGaze: height of the robot's head screen, metres (Baxter ≈ 1.8 m
/// tall with its screen head at ≈ 1.6 m).
pub const ROBOT_HEAD_HEIGHT: f64 = 1.6;
/// ManiGaze: height of the user-facing Kinect on the robot, metres
/// (assumption: mounted on the robot's head, above the user's eyes —
/// the paper's "very unusual point of view", Sec. 6.3.1).
pub const ROBOT_SENSOR_HEIGHT: f64 = 1.75;

/// How much a person's body sways and their head drifts when "still".
#[derive(Debug, Clone, Copy)]
pub struct Posture {
    /// Stationary sd of the eye position per axis, metres.
    pub pos_sd: f64,
    /// Correlation time of the position sway, seconds.
    pub pos_tau: f64,
    /// Stationary sd of the head yaw / pitch / roll wobble, radians.
    pub head_sd: [f64; 3],
    /// Correlation time of the head wobble, seconds.
    pub head_tau: f64,
}

/// Seated posture: ≈1.5 cm postural sway (seated centre-of-pressure sway is
/// of the order of 1–2 cm) and ≈2° head wobble (assumption).
pub const SEATED: Posture = Posture {
    pos_sd: 0.015,
    pos_tau: 4.0,
    head_sd: [0.035, 0.025, 0.02],
    head_tau: 2.0,
};

/// Standing posture: twice the sway of seated ("higher variety of ... body
/// and head movements since people are standing", paper Sec. 3.1).
pub const STANDING: Posture = Posture {
    pos_sd: 0.03,
    pos_tau: 3.0,
    head_sd: [0.05, 0.035, 0.025],
    head_tau: 2.0,
};

/// One person of the scene.
#[derive(Debug, Clone)]
pub struct Person {
    /// Id (as user and as target).
    pub id: String,
    /// Nominal eye midpoint, world.
    pub eye0: Vec3,
    /// World yaw of the body's straight-ahead direction.
    pub facing: f64,
    /// Pitch of the head at rest, radians (slightly down).
    pub rest_pitch: f64,
    /// The sensor observing this person, world position.
    pub camera: Vec3,
    /// Frame at the nominal eye facing the sensor: head pose relative to the
    /// sensor is the head's forward direction in this frame.
    pub sensor_frame: Rotation3<f64>,
    /// Whether this person is also a visual target of the others.
    pub is_target: bool,
    /// Body sway and head wobble.
    pub posture: Posture,
}

impl Person {
    fn new(id: &str, eye0: Vec3, facing: f64, camera: Vec3, is_target: bool, posture: Posture) -> Self {
        Person {
            id: id.to_string(),
            eye0,
            facing,
            rest_pitch: deg(-5.0),
            camera,
            sensor_frame: frame_facing(&eye0, &camera),
            is_target,
            posture,
        }
    }
}

/// A visual target as the scene monitor reports it.
#[derive(Debug, Clone)]
pub struct TargetSlot {
    /// Target id.
    pub id: String,
    /// Person or object.
    pub kind: TargetKind,
    /// Reported position (nose tip for people, marker for objects).
    pub pos: Vec3,
    /// Where an observer's eyes land when looking at it (the eyes of a
    /// person, the marker of an object).
    pub look: Vec3,
    /// Whether it currently exists (spots vanish while occupied).
    pub present: bool,
    /// Reported position changed (or appeared/vanished) since last emitted.
    pub dirty: bool,
}

impl TargetSlot {
    /// A present object target at `pos`.
    pub fn object(id: &str, pos: Vec3) -> Self {
        TargetSlot {
            id: id.to_string(),
            kind: TargetKind::Object,
            pos,
            look: pos,
            present: true,
            dirty: true,
        }
    }

    /// Moves the target (and its look point) to `pos`.
    pub fn move_to(&mut self, pos: Vec3) {
        if pos != self.pos {
            self.pos = pos;
            self.look = pos;
            self.dirty = true;
        }
    }
}

fn at(x: f64, y: f64, z: f64) -> Vec3 {
    Vec3::new(x, y, z)
}

/// The people of a scenario. Conversation scenarios: every person is a
/// user and a target. Manipulation: one user (`p1`), not a target.
pub fn people(scenario: Scenario) -> Vec<Person> {
    use std::f64::consts::PI;
    let az = deg(DYAD_SENSOR_AZIMUTH_DEG);
    let d = DYAD_SENSOR_DISTANCE;
    match scenario {
        Scenario::DyadInterview | Scenario::DyadDesk => {
            let (h, dist, cam_h, posture) = if scenario == Scenario::DyadInterview {
                (SEATED_EYE_HEIGHT, INTERVIEW_DISTANCE, TABLE_HEIGHT + 0.05, SEATED)
            } else {
                (STANDING_EYE_HEIGHT, DESK_DISTANCE, 1.05, STANDING)
            };
            let d = d.min(dist * 0.6);
            let p1 = at(0.0, h, 0.0);
            let p2 = at(0.0, h + 0.03, dist);
            vec![
                Person::new(
                    "p1",
                    p1,
                    0.0,
                    at(d * az.sin(), cam_h, d * az.cos()),
                    true,
                    posture,
                ),
                Person::new(
                    "p2",
                    p2,
                    PI,
                    at(d * az.sin(), cam_h, dist - d * az.cos()),
                    true,
                    posture,
                ),
            ]
        }
        Scenario::Meeting4 => {
            let r = MEETING_RADIUS;
            let cam = r - MEETING_SENSOR_DISTANCE * 0.9;
            let h = SEATED_EYE_HEIGHT;
            let c = TABLE_HEIGHT + 0.08;
            vec![
                Person::new("p1", at(0.0, h, -r), 0.0, at(0.0, c, -cam), true, SEATED),
                Person::new("p2", at(r, h, 0.0), -PI / 2.0, at(cam, c, 0.0), true, SEATED),
                Person::new("p3", at(0.0, h, r), PI, at(0.0, c, cam), true, SEATED),
                Person::new("p4", at(-r, h, 0.0), PI / 2.0, at(-cam, c, 0.0), true, SEATED),
            ]
        }
        Scenario::ManipMt | Scenario::ManipEt | Scenario::ManipOm => {
            let mut p = Person::new(
                "p1",
                at(0.0, STANDING_EYE_HEIGHT - 0.05, 0.0),
                0.0,
                at(0.0, ROBOT_SENSOR_HEIGHT, ROBOT_DISTANCE - 0.1),
                false,
                STANDING,
            );
            p.rest_pitch = deg(-15.0);
            vec![p]
        }
    }
}

/// The robot's head (a person-like target that gives instructions).
pub fn robot_head() -> TargetSlot {
    TargetSlot {
        id: "robot".to_string(),
        kind: TargetKind::Person,
        pos: at(0.0, ROBOT_HEAD_HEIGHT, ROBOT_DISTANCE),
        look: at(0.0, ROBOT_HEAD_HEIGHT, ROBOT_DISTANCE),
        present: true,
        dirty: true,
    }
}
