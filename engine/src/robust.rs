//! Robust estimation (Sec. 4.6, Algorithm 1): LMedS over random minimal
//! subsets with a weighted median, then a regularised least-squares fit on
//! the best half.

use crate::lstsq::{Design, NormalEquations, WIDTH};
use crate::median::weighted_median;
use crate::model::{ModelKind, Params};
use crate::sample::SampleSet;
use crate::vfoa::TargetId;
use crate::weights::target_weights;
use rand::Rng;
use std::f64::consts::PI;

/// The authors' ridge precision, 10⁴ with angles in degrees, expressed for
/// angles in radians (λ scales with the square of the angle unit): ≈ 3.05.
pub const DEFAULT_LAMBDA: f64 = 1e4 * (PI / 180.0) * (PI / 180.0);

/// The paper's number of LMedS iterations.
pub const DEFAULT_ITERATIONS: u32 = 500;

/// Largest subset a proposal may be fitted on.
pub const MAX_SUBSET: usize = 16;

/// Residuals scanned between two checks of the early-rejection bound.
const CHUNK: usize = 64;

/// Which residual the LMedS median is taken of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResidualNorm {
    /// The paper's Eq. 14: one median of `‖r‖² = r_yaw² + r_pitch²`; one
    /// inlier set for both axes.
    Joint,
    /// The authors' code: yaw and pitch each run their own LMedS on `r²` of
    /// that axis, with their own inlier sets.
    PerAxis,
}

/// How a robust fit is carried out.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustConfig {
    /// Random subsets tried (per axis for [`ResidualNorm::PerAxis`]).
    pub iterations: u32,
    /// Joint (Eq. 14) or per-axis median.
    pub residual: ResidualNorm,
    /// Ridge precision λ of the "Reg" models on every `a`, `b` coefficient
    /// (angles in radians); the offset `c` is never penalised.
    pub lambda: f64,
    /// Also regularise the proposals fitted on minimal subsets (by default
    /// they are exact fits, as in classical LMedS).
    pub regularise_proposals: bool,
    /// Samples per proposal; `None` is the model's minimal subset. The
    /// authors' code uses 6 for the head-aware models.
    pub subset_size: Option<usize>,
}

impl Default for RobustConfig {
    fn default() -> Self {
        RobustConfig {
            iterations: DEFAULT_ITERATIONS,
            residual: ResidualNorm::Joint,
            lambda: DEFAULT_LAMBDA,
            regularise_proposals: false,
            subset_size: None,
        }
    }
}

/// A successful robust fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The model fitted.
    pub model: ModelKind,
    /// Its parameters.
    pub params: Params,
    /// Samples in the set.
    pub n_samples: usize,
    /// Samples kept by the LMedS filter and used by the final fit, per axis
    /// (the same number twice for the joint residual).
    pub n_inliers: [usize; 2],
    /// The best proposal's weighted median of squared residuals, per axis
    /// (the same number twice for the joint residual), in rad².
    pub median_sq_residual: [f64; 2],
    /// Proposals skipped because their subset was degenerate.
    pub degenerate_subsets: u32,
}

/// Why a set could not be fitted. The caller keeps whatever parameters it
/// had; nothing is ever returned half-fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FitError {
    /// Fewer samples than a proposal needs.
    #[error("not enough data for {model}: {have} samples, {need} needed")]
    NotEnoughData {
        /// The model asked for.
        model: ModelKind,
        /// Samples available.
        have: usize,
        /// Samples needed.
        need: usize,
    },
    /// The samples do not vary enough to determine the model (every subset,
    /// or the final inlier set, was singular).
    #[error("calibration samples are too degenerate for {model} ({degenerate_subsets} of {iterations} subsets singular)")]
    Degenerate {
        /// The model asked for.
        model: ModelKind,
        /// Singular subsets met.
        degenerate_subsets: u32,
        /// Subsets tried.
        iterations: u32,
    },
    /// The configuration is unusable (e.g. a subset smaller than the model's
    /// minimal one, zero iterations, a negative λ).
    #[error("invalid robust-fit configuration: {0}")]
    InvalidConfig(&'static str),
}

/// Reusable buffers of a robust fit, so that repeated fits (online refits,
/// evaluation sweeps) allocate only when the set grows.
#[derive(Debug, Clone, Default)]
pub struct FitScratch {
    weights: Vec<f64>,
    pairs: Vec<(f64, f64)>,
    inliers: [Vec<bool>; 2],
    labels: Vec<TargetId>,
}

impl FitScratch {
    /// Empty buffers.
    pub fn new() -> Self {
        Self::default()
    }

    /// After a successful [`fit_robust`]: which samples the LMedS filter kept
    /// for `axis` (0 = yaw, 1 = pitch; identical for the joint residual).
    pub fn inliers(&self, axis: usize) -> &[bool] {
        &self.inliers[axis.min(1)]
    }

    /// The per-target weights (Eq. 18) of the last fitted set.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }
}

/// Which residual a scan computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Which {
    Joint,
    Yaw,
    Pitch,
}

/// Fits `model` to `set` robustly: LMedS with the per-target weighted median,
/// filter to the best half, regularised least squares on what is kept.
///
/// Deterministic for a given state of `rng`. Never loops without bound and
/// never returns non-finite parameters.
pub fn fit_robust<R: Rng + ?Sized>(
    set: &SampleSet,
    model: ModelKind,
    config: &RobustConfig,
    rng: &mut R,
    scratch: &mut FitScratch,
) -> Result<Fit, FitError> {
    let subset = check_config(model, config)?;
    let n = set.len();
    if n < subset {
        return Err(FitError::NotEnoughData {
            model,
            have: n,
            need: subset,
        });
    }
    target_weights(set.labels(), &mut scratch.weights, &mut scratch.labels);
    scratch.pairs.resize(n, (0.0, 0.0));
    let total: f64 = scratch.weights.iter().sum();
    let design = Design::new(model, config.lambda);
    let proposal_design = if config.regularise_proposals {
        design
    } else {
        design.unregularised()
    };
    let degenerate_error = |degenerate_subsets| FitError::Degenerate {
        model,
        degenerate_subsets,
        iterations: config.iterations,
    };

    let passes: &[Which] = match config.residual {
        ResidualNorm::Joint => &[Which::Joint],
        ResidualNorm::PerAxis => &[Which::Yaw, Which::Pitch],
    };
    let mut best_rows = [[0.0; WIDTH]; 2];
    let mut medians = [f64::INFINITY; 2];
    let mut degenerate = 0;
    for &which in passes {
        let (rows, median, skipped) = search(
            set,
            &proposal_design,
            which,
            subset,
            config.iterations,
            total,
            rng,
            scratch,
        );
        degenerate += skipped;
        let rows = rows.ok_or(degenerate_error(degenerate))?;
        match which {
            Which::Joint => {
                best_rows = rows;
                medians = [median; 2];
            }
            Which::Yaw => {
                best_rows[0] = rows[0];
                medians[0] = median;
            }
            Which::Pitch => {
                best_rows[1] = rows[1];
                medians[1] = median;
            }
        }
    }

    // Filter: keep what the best proposal explains at least as well as its median.
    let mut normal = [NormalEquations::new(), NormalEquations::new()];
    for axis in 0..2 {
        scratch.inliers[axis].clear();
        scratch.inliers[axis].resize(n, false);
    }
    for i in 0..n {
        let r = residual(set, i, &best_rows);
        let keep = match config.residual {
            ResidualNorm::Joint => {
                let k = r[0] * r[0] + r[1] * r[1] <= medians[0];
                [k, k]
            }
            ResidualNorm::PerAxis => [r[0] * r[0] <= medians[0], r[1] * r[1] <= medians[1]],
        };
        let (x, y) = regression_row(set, i, &design);
        for axis in 0..2 {
            scratch.inliers[axis][i] = keep[axis];
            if keep[axis] {
                normal[axis].add(x, y);
            }
        }
    }
    let yaw = normal[0].solve_axis(&design, 0);
    let pitch = normal[1].solve_axis(&design, 1);
    let (Some(yaw), Some(pitch)) = (yaw, pitch) else {
        return Err(degenerate_error(degenerate));
    };
    let params = Params::from_rows(design.full_rows([yaw, pitch]));
    Ok(Fit {
        model,
        params,
        n_samples: n,
        n_inliers: [normal[0].count(), normal[1].count()],
        median_sq_residual: medians,
        degenerate_subsets: degenerate,
    })
}

/// Plain (regularised) least squares of `model` on every sample of `set`,
/// without any outlier filtering: the final step of the method on its own,
/// for comparisons and for sets known to be clean.
pub fn fit_least_squares(set: &SampleSet, model: ModelKind, lambda: f64) -> Result<Params, FitError> {
    let design = Design::new(model, lambda);
    let mut normal = NormalEquations::new();
    for i in 0..set.len() {
        let (x, y) = regression_row(set, i, &design);
        normal.add(x, y);
    }
    if set.len() < model.minimal_subset() {
        return Err(FitError::NotEnoughData {
            model,
            have: set.len(),
            need: model.minimal_subset(),
        });
    }
    let rows = normal.solve(&design).ok_or(FitError::Degenerate {
        model,
        degenerate_subsets: 0,
        iterations: 0,
    })?;
    Ok(Params::from_rows(design.full_rows(rows)))
}

fn check_config(model: ModelKind, config: &RobustConfig) -> Result<usize, FitError> {
    if config.iterations == 0 {
        return Err(FitError::InvalidConfig("iterations must be at least 1"));
    }
    if !(config.lambda >= 0.0 && config.lambda.is_finite()) {
        return Err(FitError::InvalidConfig("lambda must be finite and non-negative"));
    }
    let subset = config.subset_size.unwrap_or(model.minimal_subset());
    if subset < model.minimal_subset() {
        return Err(FitError::InvalidConfig(
            "subset_size is smaller than the model's minimal subset",
        ));
    }
    if subset > MAX_SUBSET {
        return Err(FitError::InvalidConfig("subset_size is larger than 16"));
    }
    Ok(subset)
}

/// Regressors and responses of sample `i` under `design`.
#[inline]
fn regression_row(set: &SampleSet, i: usize, design: &Design) -> ([f64; WIDTH], [f64; 2]) {
    let x = [
        set.gaze_yaw[i],
        set.gaze_pitch[i],
        set.head_yaw[i],
        set.head_pitch[i],
        1.0,
    ];
    let y = [
        design.response(set.target_yaw[i], set.gaze_yaw[i]),
        design.response(set.target_pitch[i], set.gaze_pitch[i]),
    ];
    (x, y)
}

/// `ĝ − H(g, h)` of sample `i` under full parameter rows.
#[inline]
fn residual(set: &SampleSet, i: usize, rows: &[[f64; WIDTH]; 2]) -> [f64; 2] {
    let x = [
        set.gaze_yaw[i],
        set.gaze_pitch[i],
        set.head_yaw[i],
        set.head_pitch[i],
    ];
    let predict = |r: &[f64; WIDTH]| r[0] * x[0] + r[1] * x[1] + r[2] * x[2] + r[3] * x[3] + r[4];
    [
        set.target_yaw[i] - predict(&rows[0]),
        set.target_pitch[i] - predict(&rows[1]),
    ]
}

/// The LMedS search for one residual kind: returns the best proposal's full
/// rows (`None` if every subset was degenerate), its weighted median and the
/// number of degenerate subsets.
#[allow(clippy::too_many_arguments)]
fn search<R: Rng + ?Sized>(
    set: &SampleSet,
    design: &Design,
    which: Which,
    subset: usize,
    iterations: u32,
    total: f64,
    rng: &mut R,
    scratch: &mut FitScratch,
) -> (Option<[[f64; WIDTH]; 2]>, f64, u32) {
    let n = set.len();
    let mut best: Option<[[f64; WIDTH]; 2]> = None;
    let mut best_median = f64::INFINITY;
    let mut degenerate = 0;
    let mut chosen = [0usize; MAX_SUBSET];
    for _ in 0..iterations {
        draw_distinct(rng, n, &mut chosen[..subset]);
        let mut normal = NormalEquations::new();
        for &i in &chosen[..subset] {
            let (x, y) = regression_row(set, i, design);
            normal.add(x, y);
        }
        let solved = match which {
            Which::Joint => normal.solve(design),
            Which::Yaw => normal.solve_axis(design, 0).map(|r| [r, [0.0; WIDTH]]),
            Which::Pitch => normal.solve_axis(design, 1).map(|r| [[0.0; WIDTH], r]),
        };
        let Some(rows) = solved else {
            degenerate += 1;
            continue;
        };
        let rows = design.full_rows(rows);
        let complete = match which {
            Which::Joint => scan::<0>(
                set,
                &rows,
                &scratch.weights,
                &mut scratch.pairs,
                best_median,
                total,
            ),
            Which::Yaw => scan::<1>(
                set,
                &rows,
                &scratch.weights,
                &mut scratch.pairs,
                best_median,
                total,
            ),
            Which::Pitch => scan::<2>(
                set,
                &rows,
                &scratch.weights,
                &mut scratch.pairs,
                best_median,
                total,
            ),
        };
        if !complete {
            continue;
        }
        let median = weighted_median(&mut scratch.pairs, total);
        if median < best_median {
            best_median = median;
            best = Some(rows);
        }
    }
    (best, best_median, degenerate)
}

/// Draws `out.len()` distinct indices below `n` (`n ≥ out.len()`).
fn draw_distinct<R: Rng + ?Sized>(rng: &mut R, n: usize, out: &mut [usize]) {
    if out.len() == n {
        // Every sample is in every subset; no draw can differ.
        for (k, slot) in out.iter_mut().enumerate() {
            *slot = k;
        }
        return;
    }
    for j in 0..out.len() {
        loop {
            let candidate = rng.random_range(0..n);
            if !out[..j].contains(&candidate) {
                out[j] = candidate;
                break;
            }
        }
    }
}

/// Computes every sample's squared residual (joint, yaw or pitch as `MODE`
/// 0, 1, 2) into `pairs` with its weight. Stops early, returning `false`,
/// once the residuals above `bound` carry more than half the weight: the
/// proposal's weighted median is then certainly worse than `bound`.
#[inline(never)]
fn scan<const MODE: u8>(
    set: &SampleSet,
    rows: &[[f64; WIDTH]; 2],
    weights: &[f64],
    pairs: &mut [(f64, f64)],
    bound: f64,
    total: f64,
) -> bool {
    let n = set.len();
    let half = 0.5 * total;
    let [ry, rp] = rows;
    let columns = (
        &set.gaze_yaw[..n],
        &set.gaze_pitch[..n],
        &set.head_yaw[..n],
        &set.head_pitch[..n],
        &set.target_yaw[..n],
        &set.target_pitch[..n],
    );
    let weights = &weights[..n];
    let pairs = &mut pairs[..n];
    let mut above = 0.0;
    let mut start = 0;
    while start < n {
        let end = (start + CHUNK).min(n);
        for i in start..end {
            let (gy, gp, hy, hp) = (columns.0[i], columns.1[i], columns.2[i], columns.3[i]);
            let r = match MODE {
                0 => {
                    let dy = columns.4[i] - (ry[0] * gy + ry[1] * gp + ry[2] * hy + ry[3] * hp + ry[4]);
                    let dp = columns.5[i] - (rp[0] * gy + rp[1] * gp + rp[2] * hy + rp[3] * hp + rp[4]);
                    dy * dy + dp * dp
                }
                1 => {
                    let dy = columns.4[i] - (ry[0] * gy + ry[1] * gp + ry[2] * hy + ry[3] * hp + ry[4]);
                    dy * dy
                }
                _ => {
                    let dp = columns.5[i] - (rp[0] * gy + rp[1] * gp + rp[2] * hy + rp[3] * hp + rp[4]);
                    dp * dp
                }
            };
            let w = weights[i];
            pairs[i] = (r, w);
            above += if r > bound { w } else { 0.0 };
        }
        if above > half {
            return false;
        }
        start = end;
    }
    true
}
