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
    /// The winning LMedS proposal (per axis for the per-axis residual): the
    /// parameters whose residuals the filter used. A warm refit starts from
    /// it, so that its first proposal is of the same kind as the random ones
    /// and is compared with the very median it had (the final least-squares
    /// fit, ridge-pulled towards the identity or fitted to the best half
    /// only, would bias which samples the next filter keeps).
    pub proposal: Params,
    /// The fit started from a [`WarmStart`] whose parameters still explained
    /// the set, so only the warm start's smaller number of random proposals
    /// was tried (see [`fit_robust_warm`]); `false` for a full search.
    pub warm: bool,
}

/// A refit's starting point: the previous fit of the same model, tried as
/// the first proposal, and how many random proposals suffice while its
/// parameters still explain the set (the rule and why it is safe are in
/// [`crate::online`]'s module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarmStart {
    /// The model the parameters are of; a warm start of another model is
    /// ignored.
    pub model: ModelKind,
    /// The parameters tried first (the previous fit's [`Fit::proposal`]).
    pub params: Params,
    /// Per axis (the same twice for the joint residual): the largest weighted
    /// median of squared residuals the previous parameters may have on the
    /// new set and still count as explaining it, rad².
    pub limit: [f64; 2],
    /// Random proposals tried (per axis for the per-axis residual) when they
    /// do; never more than the configured iterations.
    pub proposals: u32,
}

impl WarmStart {
    /// Starts from `previous`'s winning proposal ([`Fit::proposal`]): it
    /// still explains a set when its median there is at most `1 + tolerance`
    /// times its median on the previous set, and then `proposals` random
    /// proposals are tried.
    pub fn from_fit(previous: &Fit, tolerance: f64, proposals: u32) -> Self {
        WarmStart {
            model: previous.model,
            params: previous.proposal,
            limit: previous
                .median_sq_residual
                .map(|m| m * (1.0 + tolerance.max(0.0))),
            proposals,
        }
    }
}

/// Random minimal subsets needed so that, with a share `inlier_share` of
/// inliers, all of some subset of `subset` samples are inliers except with
/// probability `miss_probability`: the smallest `m` with
/// `(1 − q^p)^m ≤ α`, i.e. `⌈ln α / ln(1 − q^p)⌉` (at least 1).
pub fn proposals_for(subset: usize, inlier_share: f64, miss_probability: f64) -> u32 {
    let all_inliers = inlier_share.clamp(0.0, 1.0).powi(subset.min(64) as i32);
    let alpha = miss_probability.clamp(f64::MIN_POSITIVE, 1.0);
    if all_inliers >= 1.0 {
        return 1;
    }
    let m = (alpha.ln() / (-all_inliers).ln_1p()).ceil();
    if m.is_finite() {
        m.clamp(1.0, f64::from(u32::MAX)) as u32
    } else {
        u32::MAX
    }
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
    /// Per-target weights in the set's order.
    weights: Vec<f64>,
    /// The set in a random order and in single precision, for the residual
    /// scans: a random order lets early rejection see a fair sample of the
    /// data first even when the set is in time order, and `f32` halves the
    /// memory traffic and doubles the vector width. (Proposals and the final
    /// fit are computed in `f64` from the set itself.)
    shuffled: ScanColumns,
    /// `weights` in the shuffled order, in `f64` for exact medians.
    shuffled_weights: Vec<f64>,
    order: Vec<usize>,
    /// Scratch for the filter's order statistic.
    residuals: Vec<f64>,
    /// Each sample's residual size under the best proposal, per axis.
    sizes: [Vec<f64>; 2],
    residuals32: Vec<f32>,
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
    fit(set, model, config, None, rng, scratch)
}

/// [`fit_robust`] from a warm start (an online refit): the previous
/// parameters are the first proposal; if their weighted median on `set` is
/// within the warm start's limit, only `warm.proposals` random proposals
/// follow, else the full `config.iterations`. The result is marked
/// [`Fit::warm`] accordingly. A warm start of another model than `model` is
/// ignored (a full search).
pub fn fit_robust_warm<R: Rng + ?Sized>(
    set: &SampleSet,
    model: ModelKind,
    config: &RobustConfig,
    warm: &WarmStart,
    rng: &mut R,
    scratch: &mut FitScratch,
) -> Result<Fit, FitError> {
    let warm = (warm.model == model && warm.params.is_finite()).then_some(warm);
    fit(set, model, config, warm, rng, scratch)
}

fn fit<R: Rng + ?Sized>(
    set: &SampleSet,
    model: ModelKind,
    config: &RobustConfig,
    warm: Option<&WarmStart>,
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
    shuffle_into(set, rng, scratch);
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
    let mut all_warm = warm.is_some();
    for &which in passes {
        let start = warm.map(|w| {
            let axis = usize::from(which == Which::Pitch);
            Start {
                rows: w.params.to_rows(),
                limit: w.limit[axis],
                proposals: w.proposals,
            }
        });
        let (rows, median, skipped, warmed) = search(
            set,
            &proposal_design,
            which,
            subset,
            config.iterations,
            start,
            total,
            rng,
            scratch,
        );
        all_warm &= warmed;
        degenerate += skipped;
        // A ridge model is well posed on any set: when no minimal subset is
        // regular (constant head pose, identical gaze…), search again with
        // regularised proposals rather than refusing the set.
        let (rows, median) = match rows {
            None if design.is_regularised() && !config.regularise_proposals => {
                let (rows, median, _, _) = search(
                    set,
                    &design,
                    which,
                    subset,
                    config.iterations,
                    None,
                    total,
                    rng,
                    scratch,
                );
                (rows, median)
            }
            _ => (rows, median),
        };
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

    // Filter: keep what the best proposal explains at least as well as its
    // median — and never fewer samples than a proposal has, so that a small
    // set whose best half cannot determine the model still gets a fit.
    for axis in 0..2 {
        scratch.sizes[axis].clear();
        scratch.inliers[axis].clear();
        scratch.inliers[axis].resize(n, false);
    }
    for i in 0..n {
        let size = residual_sizes(residual(set, i, &best_rows), config.residual);
        scratch.sizes[0].push(size[0]);
        scratch.sizes[1].push(size[1]);
    }
    let thresholds = filter_thresholds(&scratch.sizes, medians, subset, &mut scratch.residuals);
    // Normal equations hold both axes' responses. With the joint residual
    // both axes keep the same samples (same sizes, same threshold), so the
    // two sets of equations would be identical: build the yaw one only.
    let axes = match config.residual {
        ResidualNorm::Joint => 1,
        ResidualNorm::PerAxis => 2,
    };
    let mut normal = [NormalEquations::new(), NormalEquations::new()];
    for i in 0..n {
        let (x, y) = regression_row(set, i, &design);
        for axis in 0..2 {
            let keep = scratch.sizes[axis][i] <= thresholds[axis];
            scratch.inliers[axis][i] = keep;
            if keep && axis < axes {
                normal[axis].add(x, y);
            }
        }
    }
    if axes == 1 {
        normal[1] = normal[0];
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
        proposal: Params::from_rows(best_rows),
        warm: all_warm,
    })
}

/// Squared residual sizes used by the filter, per axis: the joint `‖r‖²`
/// twice, or each axis's own `r²`.
#[inline]
fn residual_sizes(r: [f64; 2], norm: ResidualNorm) -> [f64; 2] {
    match norm {
        ResidualNorm::Joint => [r[0] * r[0] + r[1] * r[1]; 2],
        ResidualNorm::PerAxis => [r[0] * r[0], r[1] * r[1]],
    }
}

/// Per axis, the larger of the best proposal's weighted median and the
/// `subset`-th smallest residual size (`sizes`: each sample's, per axis;
/// `work`: scratch space).
fn filter_thresholds(
    sizes: &[Vec<f64>; 2],
    medians: [f64; 2],
    subset: usize,
    work: &mut Vec<f64>,
) -> [f64; 2] {
    let mut thresholds = medians;
    for (axis, threshold) in thresholds.iter_mut().enumerate() {
        let sizes = &sizes[axis];
        let kept = sizes.iter().filter(|r| **r <= *threshold).count();
        if kept < subset && subset <= sizes.len() {
            work.clear();
            work.extend_from_slice(sizes);
            let (_, kth, _) = work.select_nth_unstable_by(subset - 1, f64::total_cmp);
            *threshold = threshold.max(*kth);
        }
    }
    thresholds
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

/// The columns a residual scan reads, in single precision.
#[derive(Debug, Clone, Default)]
struct ScanColumns {
    gaze_yaw: Vec<f32>,
    gaze_pitch: Vec<f32>,
    head_yaw: Vec<f32>,
    head_pitch: Vec<f32>,
    target_yaw: Vec<f32>,
    target_pitch: Vec<f32>,
    weight: Vec<f32>,
    /// Real samples; the columns are padded beyond to a multiple of [`LANES`].
    len: usize,
    /// Every gaze and head value is finite in single precision, so a zero
    /// coefficient's term is exactly ±0 and a scan may leave it out.
    finite: bool,
}

/// Width of the scan's lanes (eight `f32` fill one AVX register).
const LANES: usize = 8;

/// A padded column as whole lanes.
#[inline(always)]
fn lanes_of(column: &[f32]) -> &[[f32; LANES]] {
    column.as_chunks::<LANES>().0
}

/// Copies `set` into `scratch.shuffled` in a uniformly random order, with
/// its weights.
fn shuffle_into<R: Rng + ?Sized>(set: &SampleSet, rng: &mut R, scratch: &mut FitScratch) {
    let n = set.len();
    scratch.order.clear();
    scratch.order.extend(0..n);
    for i in (1..n).rev() {
        let j = rng.random_range(0..=i);
        scratch.order.swap(i, j);
    }
    let columns = &mut scratch.shuffled;
    let order = &scratch.order;
    let copy = |out: &mut Vec<f32>, from: &[f64]| {
        out.clear();
        out.extend(order.iter().map(|&i| from[i] as f32));
    };
    copy(&mut columns.gaze_yaw, &set.gaze_yaw);
    copy(&mut columns.gaze_pitch, &set.gaze_pitch);
    copy(&mut columns.head_yaw, &set.head_yaw);
    copy(&mut columns.head_pitch, &set.head_pitch);
    copy(&mut columns.target_yaw, &set.target_yaw);
    copy(&mut columns.target_pitch, &set.target_pitch);
    copy(&mut columns.weight, &scratch.weights);
    // Pad to whole lanes with weightless samples, so the scan needs no
    // remainder loop; padding never counts in a weight sum or a median.
    let padded = n.div_ceil(LANES) * LANES;
    for column in [
        &mut columns.gaze_yaw,
        &mut columns.gaze_pitch,
        &mut columns.head_yaw,
        &mut columns.head_pitch,
        &mut columns.target_yaw,
        &mut columns.target_pitch,
        &mut columns.weight,
    ] {
        column.resize(padded, 0.0);
    }
    columns.len = n;
    columns.finite = [
        &columns.gaze_yaw,
        &columns.gaze_pitch,
        &columns.head_yaw,
        &columns.head_pitch,
    ]
    .iter()
    .all(|column| column.iter().all(|v| v.is_finite()));
    scratch.shuffled_weights.clear();
    scratch
        .shuffled_weights
        .extend(order.iter().map(|&i| scratch.weights[i]));
    scratch.residuals32.resize(n.div_ceil(LANES) * LANES, 0.0);
    scratch.pairs.resize(n, (0.0, 0.0));
}

/// The first proposal of a warm search (see [`WarmStart`]), for one pass.
#[derive(Debug, Clone, Copy)]
struct Start {
    rows: [[f64; WIDTH]; 2],
    limit: f64,
    proposals: u32,
}

/// The LMedS search for one residual kind over `scratch.shuffled`: returns
/// the best proposal's full rows (`None` if every subset was degenerate), its
/// weighted median, the number of degenerate subsets, and whether a warm
/// `start` explained the set (and so only its `proposals` random proposals
/// were tried instead of `iterations`).
#[allow(clippy::too_many_arguments)]
fn search<R: Rng + ?Sized>(
    set: &SampleSet,
    design: &Design,
    which: Which,
    subset: usize,
    iterations: u32,
    start: Option<Start>,
    total: f64,
    rng: &mut R,
    scratch: &mut FitScratch,
) -> (Option<[[f64; WIDTH]; 2]>, f64, u32, bool) {
    let n = set.len();
    let mut best: Option<[[f64; WIDTH]; 2]> = None;
    let mut best_median = f64::INFINITY;
    let mut degenerate = 0;
    let mut iterations = iterations;
    let mut warmed = false;
    if let Some(start) = start {
        if let Some(median) = weighted_median_of(&start.rows, which, f64::INFINITY, n, total, scratch) {
            best = Some(start.rows);
            best_median = median;
            if median <= start.limit {
                iterations = iterations.min(start.proposals);
                warmed = true;
            }
        }
    }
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
        let Some(median) = weighted_median_of(&rows, which, best_median, n, total, scratch) else {
            continue;
        };
        if median < best_median {
            best_median = median;
            best = Some(rows);
        }
    }
    (best, best_median, degenerate, warmed)
}

/// The weighted median of the squared residuals (of kind `which`) of
/// proposal `rows` over `scratch.shuffled`, or `None` when it is certainly
/// not below `bound` (found out early, usually, by the scan).
fn weighted_median_of(
    rows: &[[f64; WIDTH]; 2],
    which: Which,
    bound: f64,
    n: usize,
    total: f64,
    scratch: &mut FitScratch,
) -> Option<f64> {
    let columns = &scratch.shuffled;
    let residuals = &mut scratch.residuals32;
    let bound = bound as f32;
    let complete = match which {
        Which::Joint => scan::<0>(columns, rows, residuals, bound, total),
        Which::Yaw => scan::<1>(columns, rows, residuals, bound, total),
        Which::Pitch => scan::<2>(columns, rows, residuals, bound, total),
    };
    if !complete {
        return None;
    }
    // Only residuals at or below the bound can be the median (it beats
    // the bound, or the proposal is not better): select among those.
    let weights = &scratch.shuffled_weights;
    let mut kept = 0;
    let mut kept_weight = 0.0;
    for (r, w) in residuals[..n].iter().zip(weights) {
        if *r <= bound {
            scratch.pairs[kept] = (f64::from(*r), *w);
            kept += 1;
            kept_weight += *w;
        }
    }
    if kept_weight < 0.5 * total {
        return None;
    }
    Some(weighted_median(&mut scratch.pairs[..kept], total))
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

/// Relative slack on the early-rejection test, covering the rounding of
/// the single-precision weight sums (at most ~n·2⁻²⁴ relative), so that a
/// proposal whose median beats the bound is never rejected.
const REJECTION_SLACK: f32 = 1e-3;

/// Which terms of a proposal a scan computes ([`Terms::of`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Terms {
    /// `A = I`, `B = 0` (every `Cst` proposal): `ĝ − (g + c)`.
    Offset,
    /// `B = 0` (the gaze-only models): `ĝ − (A g + c)`.
    Gaze,
    /// Every term.
    Full,
}

impl Terms {
    /// The fewest terms that give exactly the full residual for single-
    /// precision rows `ry`, `rp`: a term whose coefficient is zero is ±0
    /// when its column is finite, and adding ±0 (or multiplying by one)
    /// changes a sum at most in the sign of a zero, which squaring erases.
    fn of(ry: &[f32; WIDTH], rp: &[f32; WIDTH], finite: bool) -> Terms {
        let no_head = ry[2] == 0.0 && ry[3] == 0.0 && rp[2] == 0.0 && rp[3] == 0.0;
        if !(finite && no_head) {
            Terms::Full
        } else if ry[0] == 1.0 && ry[1] == 0.0 && rp[0] == 0.0 && rp[1] == 1.0 {
            Terms::Offset
        } else {
            Terms::Gaze
        }
    }
}

/// [`Terms`] as a const parameter of the scan.
const OFFSET: u8 = 0;
const GAZE: u8 = 1;
const FULL: u8 = 2;

/// Computes every sample's squared residual (joint, yaw or pitch as `MODE`
/// 0, 1, 2) into `residuals`. Stops early, returning `false`, once the
/// residuals above `bound` carry more than half the weight: the proposal's
/// weighted median is then certainly worse than `bound`.
///
/// Works block by block: a branch-free residual loop the compiler
/// vectorises, then a branch-free eight-lane sum of the weights above the
/// bound. On x86-64 machines with AVX2 the same code is compiled for 256-bit
/// vectors and chosen at run time; the arithmetic (no FMA contraction), and
/// so the result, is identical either way. Terms with a zero coefficient
/// are left out when that gives the same residuals to the bit
/// ([`Terms::of`]): a `Cst` proposal then costs less than half as much.
fn scan<const MODE: u8>(
    columns: &ScanColumns,
    rows: &[[f64; WIDTH]; 2],
    residuals: &mut [f32],
    bound: f32,
    total: f64,
) -> bool {
    let ry = rows[0].map(|v| v as f32);
    let rp = rows[1].map(|v| v as f32);
    match Terms::of(&ry, &rp, columns.finite) {
        Terms::Offset => scan_terms::<MODE, OFFSET>(columns, &ry, &rp, residuals, bound, total),
        Terms::Gaze => scan_terms::<MODE, GAZE>(columns, &ry, &rp, residuals, bound, total),
        Terms::Full => scan_terms::<MODE, FULL>(columns, &ry, &rp, residuals, bound, total),
    }
}

/// [`scan`] with the terms chosen: the AVX2 build when the CPU has it.
#[inline(always)]
fn scan_terms<const MODE: u8, const TERMS: u8>(
    columns: &ScanColumns,
    ry: &[f32; WIDTH],
    rp: &[f32; WIDTH],
    residuals: &mut [f32],
    bound: f32,
    total: f64,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2, checked just above.
        return unsafe { scan_avx2::<MODE, TERMS>(columns, ry, rp, residuals, bound, total) };
    }
    scan_portable::<MODE, TERMS>(columns, ry, rp, residuals, bound, total)
}

/// [`scan`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn scan_avx2<const MODE: u8, const TERMS: u8>(
    columns: &ScanColumns,
    ry: &[f32; WIDTH],
    rp: &[f32; WIDTH],
    residuals: &mut [f32],
    bound: f32,
    total: f64,
) -> bool {
    scan_portable::<MODE, TERMS>(columns, ry, rp, residuals, bound, total)
}

/// The body of [`scan`], inlined into each instruction-set variant.
#[inline(always)]
fn scan_portable<const MODE: u8, const TERMS: u8>(
    columns: &ScanColumns,
    ry: &[f32; WIDTH],
    rp: &[f32; WIDTH],
    residuals: &mut [f32],
    bound: f32,
    total: f64,
) -> bool {
    let half = (0.5 * total) as f32 * (1.0 + REJECTION_SLACK);
    // Every column cut to the same number of lanes, so that indexing by
    // `step` needs no bounds check.
    let steps = columns.len.div_ceil(LANES);
    let gy = &lanes_of(&columns.gaze_yaw)[..steps];
    let gp = &lanes_of(&columns.gaze_pitch)[..steps];
    let hy = &lanes_of(&columns.head_yaw)[..steps];
    let hp = &lanes_of(&columns.head_pitch)[..steps];
    let ty = &lanes_of(&columns.target_yaw)[..steps];
    let tp = &lanes_of(&columns.target_pitch)[..steps];
    let w = &lanes_of(&columns.weight)[..steps];
    let out = &mut residuals.as_chunks_mut::<LANES>().0[..steps];
    let mut above = [0.0f32; LANES];
    for step in 0..steps {
        let (gy, gp, ty, tp, w) = (&gy[step], &gp[step], &ty[step], &tp[step], &w[step]);
        let out = &mut out[step];
        for k in 0..LANES {
            let (dy, dp) = match TERMS {
                OFFSET => (ty[k] - (gy[k] + ry[4]), tp[k] - (gp[k] + rp[4])),
                GAZE => (
                    ty[k] - (ry[0] * gy[k] + ry[1] * gp[k] + ry[4]),
                    tp[k] - (rp[0] * gy[k] + rp[1] * gp[k] + rp[4]),
                ),
                _ => {
                    let (hy, hp) = (&hy[step], &hp[step]);
                    (
                        ty[k] - (ry[0] * gy[k] + ry[1] * gp[k] + ry[2] * hy[k] + ry[3] * hp[k] + ry[4]),
                        tp[k] - (rp[0] * gy[k] + rp[1] * gp[k] + rp[2] * hy[k] + rp[3] * hp[k] + rp[4]),
                    )
                }
            };
            let r = match MODE {
                0 => dy * dy + dp * dp,
                1 => dy * dy,
                _ => dp * dp,
            };
            out[k] = r;
            above[k] += weight_if_above(r, w[k], bound);
        }
        if (step + 1) % (CHUNK / LANES) == 0 && above.iter().sum::<f32>() > half {
            return false;
        }
    }
    above.iter().sum::<f32>() <= half
}

/// `w` if `r > bound`, else 0, without a branch (a mispredicted branch per
/// sample would cost more than the residual itself).
#[inline(always)]
fn weight_if_above(r: f32, w: f32, bound: f32) -> f32 {
    let mask = -i32::from(r > bound) as u32;
    f32::from_bits(w.to_bits() & mask)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Scan columns of `n` samples from `values` (cycled), with zeros and
    /// signed zeros among them, and random positive weights.
    fn columns(values: &[f32], weights: &[f32], n: usize) -> ScanColumns {
        let pick = |offset: usize| -> Vec<f32> {
            let mut column: Vec<f32> = (0..n).map(|i| values[(i * 7 + offset) % values.len()]).collect();
            column.resize(n.div_ceil(LANES) * LANES, 0.0);
            column
        };
        let mut weight: Vec<f32> = (0..n).map(|i| weights[i % weights.len()]).collect();
        weight.resize(n.div_ceil(LANES) * LANES, 0.0);
        let mut columns = ScanColumns {
            gaze_yaw: pick(0),
            gaze_pitch: pick(1),
            head_yaw: pick(2),
            head_pitch: pick(3),
            target_yaw: pick(4),
            target_pitch: pick(5),
            weight,
            len: n,
            finite: true,
        };
        columns.finite = [
            &columns.gaze_yaw,
            &columns.gaze_pitch,
            &columns.head_yaw,
            &columns.head_pitch,
        ]
        .iter()
        .all(|c| c.iter().all(|v| v.is_finite()));
        columns
    }

    /// Scans with the terms [`Terms::of`] picks and with every term; both
    /// must give the same residuals to the bit and the same verdict.
    fn same_as_full<const MODE: u8>(
        columns: &ScanColumns,
        ry: &[f32; WIDTH],
        rp: &[f32; WIDTH],
        bound: f32,
    ) -> Result<Terms, TestCaseError> {
        let padded = columns.len.div_ceil(LANES) * LANES;
        let total: f64 = columns.weight.iter().map(|w| f64::from(*w)).sum();
        let (mut full, mut chosen) = (vec![0.0f32; padded], vec![0.0f32; padded]);
        let complete_full = scan_portable::<MODE, FULL>(columns, ry, rp, &mut full, bound, total);
        let terms = Terms::of(ry, rp, columns.finite);
        let complete = match terms {
            Terms::Offset => scan_portable::<MODE, OFFSET>(columns, ry, rp, &mut chosen, bound, total),
            Terms::Gaze => scan_portable::<MODE, GAZE>(columns, ry, rp, &mut chosen, bound, total),
            Terms::Full => scan_portable::<MODE, FULL>(columns, ry, rp, &mut chosen, bound, total),
        };
        prop_assert_eq!(complete, complete_full);
        // Where the full scan stopped early, the other did too, at the
        // same block; compare what both wrote.
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(bits(&chosen), bits(&full), "{:?}", terms);
        Ok(terms)
    }

    fn value() -> impl Strategy<Value = f32> {
        prop_oneof![
            Just(0.0f32),
            Just(-0.0f32),
            -1.5f32..1.5,
            (-1.5f32..1.5).prop_map(|v| v * 1e-30),
        ]
    }

    /// Rows of a `Cst`, gaze-only or full proposal (the kind chosen by
    /// `kind`), with coefficients that may be zero or minus zero.
    fn rows(kind: u8, c: [f32; 10]) -> ([f32; WIDTH], [f32; WIDTH]) {
        match kind % 3 {
            0 => ([1.0, 0.0, 0.0, 0.0, c[4]], [0.0, 1.0, 0.0, 0.0, c[9]]),
            1 => ([c[0], c[1], 0.0, -0.0, c[4]], [c[5], c[6], -0.0, 0.0, c[9]]),
            _ => ([c[0], c[1], c[2], c[3], c[4]], [c[5], c[6], c[7], c[8], c[9]]),
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 3_000, ..ProptestConfig::default() })]

        #[test]
        fn scans_without_zero_terms_equal_the_full_scan(
            values in prop::collection::vec(value(), 1..40),
            weights in prop::collection::vec(0.001f32..1.0, 1..20),
            n in 1usize..300,
            kind in 0u8..3,
            c in prop::array::uniform10(value()),
            bound in prop_oneof![Just(f32::INFINITY), 0.0f32..2.0],
        ) {
            let columns = columns(&values, &weights, n);
            let (ry, rp) = rows(kind, c);
            let terms = same_as_full::<0>(&columns, &ry, &rp, bound)?;
            same_as_full::<1>(&columns, &ry, &rp, bound)?;
            same_as_full::<2>(&columns, &ry, &rp, bound)?;
            let expected = match kind {
                0 => Terms::Offset,
                1 => Terms::Gaze,
                _ => terms,
            };
            prop_assert_eq!(terms, expected);
        }
    }

    #[test]
    fn a_column_that_is_not_finite_keeps_every_term() {
        let mut columns = columns(&[0.5, -0.25, 0.0], &[1.0], 20);
        let (ry, rp) = rows(0, [0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, -0.2]);
        assert_eq!(Terms::of(&ry, &rp, columns.finite), Terms::Offset);
        columns.head_yaw[3] = f32::INFINITY;
        columns.finite = false;
        // 0 · ∞ is NaN: the full residual of that sample is NaN, and only
        // the full scan computes it so.
        assert_eq!(Terms::of(&ry, &rp, columns.finite), Terms::Full);
        let mut residuals = vec![0.0; 24];
        scan_portable::<0, FULL>(&columns, &ry, &rp, &mut residuals, f32::INFINITY, 20.0);
        assert!(residuals[3].is_nan());
    }
}
