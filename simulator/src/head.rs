//! Head–eye coordination: the head turns part of the way towards where the
//! eyes look, with a lag; the eyes make up the rest.

use nalgebra::Rotation3;

use crate::geometry::{angles, deg, head_rotation, wrap, Vec3};
use crate::random::{uniform, Ou, SimRng};
use crate::world::Person;

/// Range of a person's head contribution to the yaw of gaze shifts, drawn
/// uniformly per person: 0.3–0.7. Head orientation explains ≈69% of
/// horizontal gaze direction in meetings on average (Stiefelhagen & Zhu
/// 2002, "Head orientation and gaze direction in meetings"); people range
/// from "head movers" to "non-movers" (Fuller 1992, Exp. Brain Res. 92).
pub const HEAD_YAW_SHARE: (f64, f64) = (0.3, 0.7);
/// Range of the head contribution to gaze pitch, per person: 0.15–0.45
/// (vertical shifts are made more by the eyes than horizontal ones;
/// Freedman 2008, "Coordination of the eyes and head during visual
/// orienting", Exp. Brain Res. 190, reviews the smaller vertical head
/// contribution).
pub const HEAD_PITCH_SHARE: (f64, f64) = (0.15, 0.45);
/// Time constant of the head following its goal, seconds: head movements of
/// gaze shifts last ≈0.2–0.5 s and lag the eye saccade (Freedman 2008).
pub const HEAD_TAU_S: f64 = 0.18;
/// Largest comfortable eye-in-head angle, radians (35°; the oculomotor
/// range is ≈±45–55°, people rarely exceed ±30–35° before turning the head,
/// Freedman 2008). The head goal is pushed so the eyes stay within it.
pub const EYE_COMFORT_RANGE_DEG: f64 = 35.0;

/// One person's head state and coordination parameters.
#[derive(Debug, Clone)]
pub struct Head {
    /// Head contribution to gaze yaw (per person).
    pub share_yaw: f64,
    /// Head contribution to gaze pitch (per person).
    pub share_pitch: f64,
    yaw: f64,
    pitch: f64,
    wobble: [Ou; 3],
    sway: [Ou; 3],
}

/// The head's pose at one frame.
#[derive(Debug, Clone)]
pub struct Pose {
    /// Eye midpoint (HCS origin), world.
    pub eye: Vec3,
    /// HCS → world.
    pub rot: Rotation3<f64>,
}

impl Head {
    /// A head at rest with per-person coordination drawn from `rng`.
    pub fn new(rng: &mut SimRng, person: &Person) -> Self {
        let p = person.posture;
        Head {
            share_yaw: uniform(rng, HEAD_YAW_SHARE.0, HEAD_YAW_SHARE.1),
            share_pitch: uniform(rng, HEAD_PITCH_SHARE.0, HEAD_PITCH_SHARE.1),
            yaw: 0.0,
            pitch: 0.0,
            wobble: [
                Ou::new(rng, p.head_sd[0], p.head_tau),
                Ou::new(rng, p.head_sd[1], p.head_tau),
                Ou::new(rng, p.head_sd[2], p.head_tau),
            ],
            sway: [
                Ou::new(rng, p.pos_sd, p.pos_tau),
                Ou::new(rng, p.pos_sd * 0.5, p.pos_tau),
                Ou::new(rng, p.pos_sd, p.pos_tau),
            ],
        }
    }

    /// The eye position for this frame (body sway), advanced by `dt`.
    pub fn eye(&mut self, rng: &mut SimRng, dt: f64, person: &Person) -> Vec3 {
        let [x, y, z] = &mut self.sway;
        person.eye0 + Vec3::new(x.step(rng, dt), y.step(rng, dt), z.step(rng, dt))
    }

    /// Moves the head towards its share of the world gaze direction `gaze`
    /// and returns the pose at `eye`.
    pub fn follow(&mut self, rng: &mut SimRng, dt: f64, person: &Person, eye: Vec3, gaze: &Vec3) -> Pose {
        let (gy, gp) = angles(gaze);
        let gy = wrap(gy - person.facing);
        let gp = gp - person.rest_pitch;
        let range = deg(EYE_COMFORT_RANGE_DEG);
        let goal_y = (self.share_yaw * gy).clamp(gy - range, gy + range);
        let goal_p = (self.share_pitch * gp).clamp(gp - range, gp + range);
        let a = 1.0 - (-dt / HEAD_TAU_S).exp();
        self.yaw += a * (goal_y - self.yaw);
        self.pitch += a * (goal_p - self.pitch);
        let [wy, wp, wr] = &mut self.wobble;
        let rot = head_rotation(
            person.facing + self.yaw + wy.step(rng, dt),
            person.rest_pitch + self.pitch + wp.step(rng, dt),
            wr.step(rng, dt),
        );
        Pose { eye, rot }
    }
}
