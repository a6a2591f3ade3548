//! Synthetic calibration data generated from known parameters, so that
//! tests, benchmarks and the demo can compare what the method recovers with
//! the truth. Deterministic given the random generator's state.

use crate::geometry::{angles, Angles};
use crate::model::Params;
use crate::sample::{Sample, SampleSet};
use crate::vfoa::TargetId;
use nalgebra::Matrix2;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// A regression-style set: gaze and head pose drawn uniformly, target
/// direction `ĝ = A g + B h + c + noise` for inliers, a uniformly random
/// direction for the gross outliers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegressionSpec {
    /// Number of samples.
    pub n: usize,
    /// The true parameters.
    pub params: Params,
    /// Share of gross outliers (0–1).
    pub outlier_fraction: f64,
    /// Standard deviation of the inlier noise per axis (radians).
    pub noise: f64,
    /// Gaze drawn in `[−spread, spread]` on both axes (radians).
    pub gaze_spread: f64,
    /// Head pose drawn in `[−spread, spread]` on both axes (radians).
    pub head_spread: f64,
    /// Outlier targets drawn in `[−spread, spread]` on both axes (radians).
    pub outlier_spread: f64,
    /// Labels are drawn uniformly among this many targets.
    pub labels: u32,
}

impl RegressionSpec {
    /// `n` samples of realistic size: gaze within ±30°, head within ±25°,
    /// 0.5° noise, 40% gross outliers within ±35°, four labels.
    pub fn new(n: usize, params: Params) -> Self {
        RegressionSpec {
            n,
            params,
            outlier_fraction: 0.4,
            noise: 0.5f64.to_radians(),
            gaze_spread: 30f64.to_radians(),
            head_spread: 25f64.to_radians(),
            outlier_spread: 35f64.to_radians(),
            labels: 4,
        }
    }
}

/// Parameters typical of a remote estimator's systematic error: gains a few
/// percent off, cross-talk, a head-pose-dependent term and an offset.
pub fn typical_params() -> Params {
    Params {
        a: Matrix2::new(0.85, 0.05, -0.04, 1.1),
        b: Matrix2::new(0.12, -0.03, 0.02, 0.08),
        c: nalgebra::Vector2::new(4f64.to_radians(), -3f64.to_radians()),
    }
}

/// Draws a [`RegressionSpec`] set; the returned flags mark the outliers.
pub fn regression_set<R: Rng + ?Sized>(spec: &RegressionSpec, rng: &mut R) -> (SampleSet, Vec<bool>) {
    let mut set = SampleSet::with_capacity(spec.n);
    let mut outlier = Vec::with_capacity(spec.n);
    let noise = Normal::new(0.0, spec.noise.max(0.0)).unwrap_or_else(|_| unreachable_normal());
    let uniform = |rng: &mut R, s: f64| if s > 0.0 { rng.random_range(-s..=s) } else { 0.0 };
    for _ in 0..spec.n {
        let gaze = angles(uniform(rng, spec.gaze_spread), uniform(rng, spec.gaze_spread));
        let head = angles(uniform(rng, spec.head_spread), uniform(rng, spec.head_spread));
        let is_outlier = rng.random_bool(spec.outlier_fraction.clamp(0.0, 1.0));
        let target = if is_outlier {
            angles(
                uniform(rng, spec.outlier_spread),
                uniform(rng, spec.outlier_spread),
            )
        } else {
            spec.params.apply(gaze, head) + angles(noise.sample(rng), noise.sample(rng))
        };
        let label = TargetId(rng.random_range(0..spec.labels.max(1)));
        let _ = set.push(Sample {
            gaze,
            head,
            target,
            label,
        });
        outlier.push(is_outlier);
    }
    (set, outlier)
}

fn unreachable_normal() -> Normal<f64> {
    // σ = 0 is always a valid normal distribution.
    Normal::new(0.0, 0.0).unwrap_or_else(|_| unreachable_normal())
}

/// A scene-style user: targets at fixed directions in front of the user,
/// true gaze at one of them (or averted), head turned part of the way
/// towards it, and an estimator whose error follows `params` (the estimate
/// `g` satisfies `A g + B h + c = true gaze + noise`). Weak labels point at
/// the right target with probability `label_precision`, at another one
/// otherwise.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSpec {
    /// Target directions relative to the user's resting head (radians).
    pub targets: Vec<Angles>,
    /// Frames to generate.
    pub frames: usize,
    /// The estimator's error model (what calibration should undo).
    pub params: Params,
    /// Share of frames looking away from every target.
    pub aversion: f64,
    /// Share of the gaze direction the head follows (head–eye coordination).
    pub head_follow: f64,
    /// Estimator noise per axis (radians).
    pub noise: f64,
    /// Probability that a frame's weak label is its true target.
    pub label_precision: f64,
    /// Share of frames that carry a weak label at all.
    pub labelled: f64,
}

/// One generated frame: the estimator's output, the truth, the label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneFrame {
    /// Uncalibrated gaze.
    pub gaze: Angles,
    /// Head pose.
    pub head: Angles,
    /// True gaze direction in the HCS.
    pub truth: Angles,
    /// Index of the true target (`None`: aversion).
    pub target: Option<usize>,
    /// The weak label (target index), if the frame carries one.
    pub label: Option<usize>,
    /// Directions of every target in this frame's HCS.
    pub target_dirs: [Angles; 8],
}

/// Generates the frames of a [`SceneSpec`] (at most 8 targets are used).
pub fn scene<R: Rng + ?Sized>(spec: &SceneSpec, rng: &mut R) -> Vec<SceneFrame> {
    let count = spec.targets.len().min(8);
    let noise = Normal::new(0.0, spec.noise.max(0.0)).unwrap_or_else(|_| unreachable_normal());
    let fixation = Normal::new(0.0, 1f64.to_radians()).unwrap_or_else(|_| unreachable_normal());
    let inverse_a = spec.params.a.try_inverse().unwrap_or_else(Matrix2::identity);
    let mut frames = Vec::with_capacity(spec.frames);
    let mut current: Option<usize> = None;
    let mut aversion_dir = angles(0.0, 0.0);
    for k in 0..spec.frames {
        // Fixations last ~1 s at 30 Hz: switch with probability 1/30.
        if k == 0 || rng.random_bool(1.0 / 30.0) {
            current = if count == 0 || rng.random_bool(spec.aversion.clamp(0.0, 1.0)) {
                aversion_dir = angles(rng.random_range(-0.6..0.6), rng.random_range(-0.4..0.2));
                None
            } else {
                Some(rng.random_range(0..count))
            };
        }
        let world_truth = match current {
            Some(j) => spec.targets[j],
            None => aversion_dir,
        } + angles(fixation.sample(rng), fixation.sample(rng));
        let head = world_truth * spec.head_follow + angles(noise.sample(rng), noise.sample(rng)) * 2.0;
        // In the HCS every direction is relative to the head.
        let truth = world_truth - head;
        let mut target_dirs = [angles(0.0, 0.0); 8];
        for (slot, dir) in target_dirs.iter_mut().zip(&spec.targets[..count]) {
            *slot = dir - head;
        }
        let gaze = inverse_a * (truth - spec.params.b * head - spec.params.c)
            + angles(noise.sample(rng), noise.sample(rng));
        let label = if count > 0 && rng.random_bool(spec.labelled.clamp(0.0, 1.0)) {
            if current.is_some() && rng.random_bool(spec.label_precision.clamp(0.0, 1.0)) {
                current
            } else {
                Some(rng.random_range(0..count))
            }
        } else {
            None
        };
        frames.push(SceneFrame {
            gaze,
            head,
            truth,
            target: current,
            label,
            target_dirs,
        });
    }
    frames
}

/// The weak-label calibration set of generated frames.
pub fn scene_samples(frames: &[SceneFrame]) -> SampleSet {
    frames
        .iter()
        .filter_map(|f| {
            let j = f.label?;
            Some(Sample {
                gaze: f.gaze,
                head: f.head,
                target: f.target_dirs[j],
                label: TargetId(j as u32),
            })
        })
        .collect()
}
