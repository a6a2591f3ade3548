//! The remote appearance-based gaze estimator's error, per person.
//!
//! `gaze_est = bias + drift(t) + lighting(t) + S(k ⊙ e) + head_error(h) + noise`,
//! with `e` the true eye-in-head gaze (HCS yaw, pitch), `k < 1` gains with a
//! soft saturation `S` (large eye-in-head angles are under-estimated), `h`
//! the head pose relative to the sensor, heavy-tailed (Student-t) noise whose
//! scale grows with `|h|`, and bursts of gross outliers.
//!
//! Magnitudes start from the literature of remote appearance-based
//! estimators used cross-dataset at 1–2 m: cross-dataset errors of ≈8–12°
//! for MPIIGaze-style CNNs (Zhang et al., "MPIIGaze", TPAMI 2019, cross-
//! dataset evaluation), ≈11–13° for unconstrained 3-D gaze at a distance
//! (Kellnhofer et al., "Gaze360", ICCV 2019), of which a per-person bias of
//! a few degrees is a large part (the visual/optical axis offset "angle
//! kappa" alone is ≈4–5° with ≈1–2° inter-person sd; person-specific
//! few-shot calibration roughly halves errors, Park et al. "FAZE", ICCV
//! 2019). The per-setup scales in [`setup`] were then set once, only to
//! bring the uncalibrated error near the paper's baselines (Table 1: 9.19°
//! UBImpressed, 14.52° KTH-Idiap; Table 2: 18.82° MT, 16.27° ET), never
//! by looking at a calibration result.

use crate::geometry::deg;
use crate::random::{chance, exponential, gauss, normal, student_t, uniform, Ou, SimRng};
use crate::scenario::Scenario;

/// Error magnitudes of one sensor setup (angles in degrees here, for
/// readability; converted when used).
#[derive(Debug, Clone, Copy)]
pub struct EstimatorSetup {
    /// Sd of the per-person constant bias, yaw and pitch, degrees.
    pub bias_sd_deg: [f64; 2],
    /// Range of the per-person gain on eye-in-head yaw (uniform).
    pub gain_yaw: (f64, f64),
    /// Range of the per-person gain on eye-in-head pitch (uniform).
    pub gain_pitch: (f64, f64),
    /// Eye-in-head angle at which the soft saturation halves the remaining
    /// slope (the `A` of `A·tanh(x/A)`), degrees.
    pub saturation_deg: f64,
    /// Sd of the per-person linear head-pose coupling (error per unit of
    /// head pose relative to the sensor), unitless, per axis pair.
    pub head_coupling_sd: f64,
    /// Sd of the per-person quadratic head-pose term, degrees of error at a
    /// head pose of 45° relative to the sensor.
    pub head_quadratic_sd_deg: f64,
    /// Scale of the per-frame Student-t noise at frontal head pose, degrees.
    pub noise_scale_deg: f64,
    /// Head pose (relative to the sensor) at which the noise scale doubles,
    /// degrees.
    pub noise_growth_deg: f64,
    /// Share of frames that are gross outliers (eye-crop / landmark failures).
    pub outlier_share: f64,
    /// Stationary sd of the slow drift per axis, degrees.
    pub drift_sd_deg: f64,
    /// Correlation time of the drift, seconds.
    pub drift_tau_s: f64,
    /// Mean time between lighting changes, seconds.
    pub lighting_interval_s: f64,
    /// Sd of the offset a lighting change introduces per axis, degrees.
    pub lighting_sd_deg: f64,
}

/// Degrees of freedom of the heavy-tailed per-frame noise: 3 (Student-t;
/// appearance-based errors have heavier tails than a Gaussian).
pub const NOISE_DOF: f64 = 3.0;
/// Mean length of an outlier burst, frames (a failed eye crop persists a
/// few frames at 30 Hz; assumption).
pub const OUTLIER_BURST_FRAMES: f64 = 4.0;
/// Sd of the per-person head-pose tracker bias, degrees (depth-based head
/// trackers such as HeadFusion are accurate to a few degrees; assumption
/// 2°).
pub const HEAD_BIAS_SD_DEG: f64 = 2.0;
/// Sd of the per-frame head-pose tracker noise, degrees (assumption 1°).
pub const HEAD_NOISE_SD_DEG: f64 = 1.0;
/// Apparent downward gaze of a closing eyelid on blink frames, degrees
/// (range, uniform).
pub const BLINK_PITCH_DROP_DEG: (f64, f64) = (8.0, 25.0);

/// Common part of every setup: drift, lighting, gains, tails.
const BASE: EstimatorSetup = EstimatorSetup {
    bias_sd_deg: [4.0, 3.0],
    gain_yaw: (0.7, 0.95),
    gain_pitch: (0.6, 0.9),
    saturation_deg: 40.0,
    head_coupling_sd: 0.06,
    head_quadratic_sd_deg: 2.0,
    noise_scale_deg: 2.0,
    noise_growth_deg: 45.0,
    outlier_share: 0.02,
    drift_sd_deg: 1.5,
    drift_tau_s: 120.0,
    lighting_interval_s: 150.0,
    lighting_sd_deg: 1.5,
};

/// The error magnitudes of a scenario's sensor setup.
///
/// * Dyads (UBImpressed: Kinect 2 HD on the table, side view ≈45°, ≈1 m):
///   the base magnitudes.
/// * Meeting (KTH-Idiap: VGA Kinect, low view from the table, large head
///   turns towards neighbours): lower resolution, larger bias and noise.
/// * Manipulation (ManiGaze: Kinect 2 on the robot, unusual view, people
///   looking down at the table from 1.4 m): the largest bias and noise.
pub fn setup(scenario: Scenario) -> EstimatorSetup {
    match scenario {
        Scenario::DyadInterview | Scenario::DyadDesk => BASE,
        Scenario::Meeting4 => EstimatorSetup {
            bias_sd_deg: [6.5, 5.0],
            noise_scale_deg: 3.0,
            outlier_share: 0.03,
            ..BASE
        },
        Scenario::ManipMt | Scenario::ManipEt | Scenario::ManipOm => EstimatorSetup {
            bias_sd_deg: [9.0, 9.0],
            gain_pitch: (0.5, 0.85),
            noise_scale_deg: 3.5,
            outlier_share: 0.03,
            ..BASE
        },
    }
}

/// One person's estimator, with its drawn per-person parameters.
#[derive(Debug, Clone)]
pub struct Estimator {
    setup: EstimatorSetup,
    bias: [f64; 2],
    gain: [f64; 2],
    coupling: [[f64; 2]; 2],
    quadratic: [f64; 2],
    head_bias: [f64; 2],
    drift: [Ou; 2],
    lighting: [f64; 2],
    next_lighting: f64,
    outlier_left: u32,
    outlier_value: [f64; 2],
}

fn sat(x: f64, a: f64) -> f64 {
    a * (x / a).tanh()
}

impl Estimator {
    /// Draws a person's estimator for `setup`.
    pub fn new(rng: &mut SimRng, setup: EstimatorSetup) -> Self {
        let s = setup;
        let c = s.head_coupling_sd;
        let q = deg(s.head_quadratic_sd_deg) / (deg(45.0) * deg(45.0));
        Estimator {
            setup,
            bias: [
                normal(rng, 0.0, deg(s.bias_sd_deg[0])),
                normal(rng, 0.0, deg(s.bias_sd_deg[1])),
            ],
            gain: [
                uniform(rng, s.gain_yaw.0, s.gain_yaw.1),
                uniform(rng, s.gain_pitch.0, s.gain_pitch.1),
            ],
            coupling: [
                [normal(rng, 0.0, c), normal(rng, 0.0, c * 0.5)],
                [normal(rng, 0.0, c * 0.5), normal(rng, 0.0, c)],
            ],
            quadratic: [normal(rng, 0.0, q), normal(rng, 0.0, q)],
            head_bias: [
                normal(rng, 0.0, deg(HEAD_BIAS_SD_DEG)),
                normal(rng, 0.0, deg(HEAD_BIAS_SD_DEG)),
            ],
            drift: [
                Ou::new(rng, deg(s.drift_sd_deg), s.drift_tau_s),
                Ou::new(rng, deg(s.drift_sd_deg), s.drift_tau_s),
            ],
            lighting: [0.0, 0.0],
            next_lighting: exponential(rng, s.lighting_interval_s),
            outlier_left: 0,
            outlier_value: [0.0, 0.0],
        }
    }

    /// One frame: from the true eye-in-head gaze `eye_in_head` and the true
    /// head pose relative to the sensor `head`, the estimated gaze and head
    /// pose `[yaw, pitch]` in radians.
    pub fn frame(
        &mut self,
        rng: &mut SimRng,
        t: f64,
        dt: f64,
        eye_in_head: (f64, f64),
        head: (f64, f64),
        blink: bool,
    ) -> ([f64; 2], [f64; 2]) {
        let s = self.setup;
        if t >= self.next_lighting {
            self.lighting = [
                normal(rng, 0.0, deg(s.lighting_sd_deg)),
                normal(rng, 0.0, deg(s.lighting_sd_deg)),
            ];
            self.next_lighting = t + exponential(rng, s.lighting_interval_s);
        }
        let drift = [self.drift[0].step(rng, dt), self.drift[1].step(rng, dt)];
        let h = [head.0, head.1];
        let e = [eye_in_head.0, eye_in_head.1];
        let head_size = (h[0] * h[0] + h[1] * h[1]).sqrt();
        let scale = deg(s.noise_scale_deg) * (1.0 + head_size / deg(s.noise_growth_deg));
        let mut g = [0.0; 2];
        for (i, gi) in g.iter_mut().enumerate() {
            let head_err = self.coupling[i][0] * h[0]
                + self.coupling[i][1] * h[1]
                + self.quadratic[i] * h[i] * h[i].abs();
            *gi = self.bias[i]
                + drift[i]
                + self.lighting[i]
                + sat(self.gain[i] * e[i], deg(s.saturation_deg))
                + head_err
                + scale * student_t(rng, NOISE_DOF);
        }
        if self.outlier_left == 0 && chance(rng, s.outlier_share / OUTLIER_BURST_FRAMES) {
            self.outlier_left = 1 + exponential(rng, OUTLIER_BURST_FRAMES - 1.0).round() as u32;
            self.outlier_value = [
                uniform(rng, deg(-45.0), deg(45.0)),
                uniform(rng, deg(-40.0), deg(25.0)),
            ];
        }
        if self.outlier_left > 0 {
            self.outlier_left -= 1;
            g = [
                self.outlier_value[0] + deg(1.0) * gauss(rng),
                self.outlier_value[1] + deg(1.0) * gauss(rng),
            ];
        }
        if blink {
            g[1] -= deg(uniform(rng, BLINK_PITCH_DROP_DEG.0, BLINK_PITCH_DROP_DEG.1));
        }
        let head_est = [
            h[0] + self.head_bias[0] + normal(rng, 0.0, deg(HEAD_NOISE_SD_DEG)),
            h[1] + self.head_bias[1] + normal(rng, 0.0, deg(HEAD_NOISE_SD_DEG)),
        ];
        // An estimator reports a direction: whatever the error, yaw stays in
        // [−180°, 180°] and pitch within ±89° (heavy-tailed noise alone could
        // otherwise push an angle past the pole).
        (valid_direction(g), valid_direction(head_est))
    }
}

/// `a` with yaw wrapped into [−π, π] and pitch clamped to ±89°.
fn valid_direction(a: [f64; 2]) -> [f64; 2] {
    use std::f64::consts::{PI, TAU};
    [
        (a[0] + PI).rem_euclid(TAU) - PI,
        a[1].clamp(deg(-89.0), deg(89.0)),
    ]
}
