//! Automatic model choice: per user, from the weak labels alone, the most
//! expressive model the calibration set can support.
//!
//! The paper shows the best model depends on how varied the calibration
//! targets are: with one target (a dyad) only the constant offset is
//! identifiable — a linear model then learns to map every gaze onto that one
//! target, which lowers the error on the labels and wrecks VFOA elsewhere —
//! while targets spread around the user (a meeting, a table of objects) let
//! the head-aware model correct gains and head-pose-dependent errors.
//!
//! The rule, in order:
//! 1. fewer than `min_samples_linear` samples → `Cst`;
//! 2. fewer than two substantial targets → `Cst` (one target cannot
//!    identify a gain); a target is substantial when it labels at least
//!    `min_label_share` of the samples or at least `min_label_samples`
//!    samples (so that a table of 14 objects, each a small share, counts as
//!    14 targets);
//! 3. label directions spread less than `min_spread` (the square root of
//!    the largest eigenvalue of their Eq. 18-weighted covariance) → `Cst`;
//! 4. otherwise `Cst`, `LinGazeReg` and `LinHeadGazeReg` are each fitted on
//!    `folds − 1` folds and scored on the held-out fold by the weighted
//!    median of squared residuals (robust to the wrong labels, as LMedS
//!    is); a richer model replaces a simpler one only if it lowers the mean
//!    held-out score by at least the fraction `margin`.
//!
//! Truth is never read: everything above is computed from weak labels.

use crate::model::ModelKind;
use crate::robust::{fit_robust, fit_robust_warm, Fit, FitError, FitScratch, RobustConfig, WarmStart};
use crate::sample::SampleSet;
use crate::weights::target_weights;
use crate::{median::weighted_median, vfoa::TargetId};
use rand::Rng;

/// Knobs of the automatic model choice.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AutoConfig {
    /// Below this many samples only `Cst` is considered.
    pub min_samples_linear: usize,
    /// A target counts as distinct if it labels at least this share of the
    /// samples…
    pub min_label_share: f64,
    /// …or at least this many samples.
    pub min_label_samples: usize,
    /// Minimal spread of the label directions (radians) for a linear model.
    pub min_spread: f64,
    /// Cross-validation folds (at least 2).
    pub folds: usize,
    /// Relative held-out improvement a richer model must bring.
    pub margin: f64,
    /// Online: the choice is re-run every this many refits (and whenever the
    /// set has doubled since); the refits in between fit the chosen model
    /// only, which costs a tenth as much.
    pub rechoose_every: u32,
}

impl Default for AutoConfig {
    fn default() -> Self {
        AutoConfig {
            min_samples_linear: 30,
            min_label_share: 0.1,
            min_label_samples: 20,
            min_spread: 3f64.to_radians(),
            folds: 3,
            margin: 0.05,
            rechoose_every: 10,
        }
    }
}

/// Why the automatic choice settled on its model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChoiceReason {
    /// Too few samples for anything but an offset.
    FewSamples,
    /// Fewer than two substantial targets.
    SingleTarget,
    /// The targets are too close together to identify a gain.
    NarrowTargets,
    /// Chosen by held-out residuals.
    HeldOut,
}

/// The outcome of [`choose_and_fit`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoChoice {
    /// The fit of the chosen model on the whole set.
    pub fit: Fit,
    /// Why this model.
    pub reason: ChoiceReason,
    /// Mean held-out score of `Cst`, `LinGazeReg`, `LinHeadGazeReg` (rad²),
    /// when the held-out test ran.
    pub held_out: Option<[f64; 3]>,
    /// Distinct substantial targets found.
    pub targets: usize,
    /// Spread of the label directions (radians).
    pub spread: f64,
}

/// The candidates of the held-out comparison, simplest first.
pub const CANDIDATES: [ModelKind; 3] = [ModelKind::Cst, ModelKind::LinGazeReg, ModelKind::LinHeadGazeReg];

/// Chooses a model for `set` by the rule of this module and fits it.
///
/// Falls back to a simpler candidate if the chosen one cannot be fitted on
/// the whole set; fails only if even `Cst` cannot.
pub fn choose_and_fit<R: Rng + ?Sized>(
    set: &SampleSet,
    config: &AutoConfig,
    robust: &RobustConfig,
    rng: &mut R,
    scratch: &mut FitScratch,
) -> Result<AutoChoice, FitError> {
    let (targets, spread) = label_variety(set, config.min_label_share, config.min_label_samples);
    let (mut choice, reason, held_out) = if set.len() < config.min_samples_linear {
        (0, ChoiceReason::FewSamples, None)
    } else if targets < 2 {
        (0, ChoiceReason::SingleTarget, None)
    } else if spread < config.min_spread {
        (0, ChoiceReason::NarrowTargets, None)
    } else {
        let scores = held_out_scores(set, config.folds.max(2), robust, rng, scratch);
        let mut best = 0;
        for k in 1..CANDIDATES.len() {
            if scores[k] < scores[best] * (1.0 - config.margin) {
                best = k;
            }
        }
        (best, ChoiceReason::HeldOut, Some(scores))
    };
    loop {
        match fit_robust(set, CANDIDATES[choice], robust, rng, scratch) {
            Ok(fit) => {
                return Ok(AutoChoice {
                    fit,
                    reason,
                    held_out,
                    targets,
                    spread,
                })
            }
            Err(e) if choice == 0 => return Err(e),
            Err(_) => choice -= 1,
        }
    }
}

/// Number of targets labelling at least `min_share` of the samples or at
/// least `min_samples` samples, and the spread (radians) of the label
/// directions under the Eq. 18 weights.
pub fn label_variety(set: &SampleSet, min_share: f64, min_samples: usize) -> (usize, f64) {
    let n = set.len();
    if n == 0 {
        return (0, 0.0);
    }
    let (mut weights, mut work) = (Vec::new(), Vec::<TargetId>::new());
    target_weights(set.labels(), &mut weights, &mut work);
    let substantial = work
        .iter()
        .filter(|label| {
            let count = set.labels().iter().filter(|l| l == label).count();
            count as f64 >= min_share * n as f64 || count >= min_samples.max(1)
        })
        .count();
    let directions = || {
        weights
            .iter()
            .zip(set.target_yaw.iter().zip(&set.target_pitch))
            .map(|(w, (y, p))| (*w, *y, *p))
    };
    let (my, mp) = directions().fold((0.0, 0.0), |(my, mp), (w, y, p)| (my + w * y, mp + w * p));
    let (mut syy, mut spp, mut syp) = (0.0, 0.0, 0.0);
    for (w, y, p) in directions() {
        let (dy, dp) = (y - my, p - mp);
        syy += w * dy * dy;
        spp += w * dp * dp;
        syp += w * dy * dp;
    }
    // Largest eigenvalue of [[syy, syp], [syp, spp]].
    let half_trace = 0.5 * (syy + spp);
    let largest = half_trace + (0.25 * (syy - spp) * (syy - spp) + syp * syp).sqrt();
    (substantial, largest.max(0.0).sqrt())
}

/// Mean over folds of the held-out weighted median of squared residuals of
/// each candidate; `+∞` for a candidate that cannot be fitted on some fold.
fn held_out_scores<R: Rng + ?Sized>(
    set: &SampleSet,
    folds: usize,
    robust: &RobustConfig,
    rng: &mut R,
    scratch: &mut FitScratch,
) -> [f64; 3] {
    let mut scores = [0.0; 3];
    let (mut train, mut test) = (
        SampleSet::with_capacity(set.len()),
        SampleSet::with_capacity(set.len() / folds + 1),
    );
    let (mut weights, mut work, mut pairs) = (Vec::new(), Vec::new(), Vec::new());
    for fold in 0..folds {
        train.clear();
        test.clear();
        for (i, s) in set.iter().enumerate() {
            let part = if i % folds == fold { &mut test } else { &mut train };
            let _ = part.push(s);
        }
        target_weights(test.labels(), &mut weights, &mut work);
        let total: f64 = weights.iter().sum();
        for (k, model) in CANDIDATES.into_iter().enumerate() {
            let Ok(fit) = fit_robust(&train, model, robust, rng, scratch) else {
                scores[k] = f64::INFINITY;
                continue;
            };
            pairs.clear();
            pairs.extend(test.iter().zip(&weights).map(|(s, w)| {
                let r = s.target - fit.params.apply(s.gaze, s.head);
                (r.norm_squared(), *w)
            }));
            scores[k] += weighted_median(&mut pairs, total) / folds as f64;
        }
    }
    scores
}

/// The automatic choice across the refits of one online user: remembers the
/// chosen model and re-runs the choice only when it may have changed (see
/// [`AutoConfig::rechoose_every`]), so that frequent refits stay cheap.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelSelector {
    pub(crate) chosen: Option<(ModelKind, ChoiceReason)>,
    pub(crate) refits_since_choice: u32,
    pub(crate) size_at_choice: usize,
}

impl ModelSelector {
    /// No choice made yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The model chosen last and why, if any.
    pub fn chosen(&self) -> Option<(ModelKind, ChoiceReason)> {
        self.chosen
    }

    /// Fits `set` with the remembered model, or chooses again first when due.
    pub fn fit<R: Rng + ?Sized>(
        &mut self,
        set: &SampleSet,
        config: &AutoConfig,
        robust: &RobustConfig,
        rng: &mut R,
        scratch: &mut FitScratch,
    ) -> Result<Fit, FitError> {
        self.fit_warm(set, config, robust, None, rng, scratch)
    }

    /// [`Self::fit`], fitting the remembered model from `warm` when the
    /// choice is not due (see [`crate::online`] on warm refits); a choice,
    /// when due, is made from scratch.
    pub fn fit_warm<R: Rng + ?Sized>(
        &mut self,
        set: &SampleSet,
        config: &AutoConfig,
        robust: &RobustConfig,
        warm: Option<&WarmStart>,
        rng: &mut R,
        scratch: &mut FitScratch,
    ) -> Result<Fit, FitError> {
        let due = match self.chosen {
            None => true,
            Some((_, reason)) => {
                self.refits_since_choice + 1 >= config.rechoose_every.max(1)
                    || set.len() >= 2 * self.size_at_choice.max(1)
                    || (reason == ChoiceReason::FewSamples && set.len() >= config.min_samples_linear)
            }
        };
        if let (false, Some((model, _))) = (due, self.chosen) {
            let fitted = match warm {
                Some(warm) => fit_robust_warm(set, model, robust, warm, rng, scratch),
                None => fit_robust(set, model, robust, rng, scratch),
            };
            if let Ok(fit) = fitted {
                self.refits_since_choice += 1;
                return Ok(fit);
            }
        }
        let choice = choose_and_fit(set, config, robust, rng, scratch)?;
        self.chosen = Some((choice.fit.model, choice.reason));
        self.refits_since_choice = 0;
        self.size_at_choice = set.len();
        Ok(choice.fit)
    }

    /// Forgets the choice.
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::angles;
    use crate::model::Params;
    use crate::seeded_rng;
    use crate::synth::{scene, scene_samples, SceneSpec};

    fn spec(targets: Vec<crate::Angles>) -> SceneSpec {
        let d = |x: f64| x.to_radians();
        SceneSpec {
            targets,
            frames: 6000,
            params: Params {
                a: nalgebra::Matrix2::new(0.8, 0.0, 0.0, 1.1),
                b: nalgebra::Matrix2::new(0.15, 0.0, 0.0, 0.1),
                c: nalgebra::Vector2::new(d(4.0), d(-3.0)),
            },
            aversion: 0.2,
            head_follow: 0.5,
            noise: d(2.0),
            label_precision: 0.7,
            labelled: 0.3,
        }
    }

    #[test]
    fn selector_remembers_its_choice_and_chooses_again_when_due() {
        let d = |x: f64| x.to_radians();
        let meeting = spec(vec![
            angles(d(-40.0), 0.0),
            angles(0.0, d(-5.0)),
            angles(d(40.0), 0.0),
        ]);
        let set = scene_samples(&scene(&meeting, &mut seeded_rng(3)));
        let config = AutoConfig::default();
        let robust = RobustConfig::default();
        let (mut rng, mut scratch) = (seeded_rng(4), FitScratch::new());
        let mut selector = ModelSelector::new();
        let first = selector
            .fit(&set, &config, &robust, &mut rng, &mut scratch)
            .unwrap();
        let (model, reason) = selector.chosen().unwrap();
        assert_eq!((first.model, reason), (model, ChoiceReason::HeldOut));
        assert_ne!(
            model,
            ModelKind::Cst,
            "three spread targets support a linear model"
        );
        for _ in 1..config.rechoose_every {
            let fit = selector
                .fit(&set, &config, &robust, &mut rng, &mut scratch)
                .unwrap();
            assert_eq!(fit.model, model);
        }
        // A dyad-sized set of one target makes the next choice Cst once it is due.
        let dyad = spec(vec![angles(d(5.0), 0.0)]);
        let one_target = scene_samples(&scene(&dyad, &mut seeded_rng(5)));
        let fit = selector
            .fit(&one_target, &config, &robust, &mut rng, &mut scratch)
            .unwrap();
        assert_eq!(fit.model, ModelKind::Cst);
        assert_eq!(selector.chosen().map(|c| c.1), Some(ChoiceReason::SingleTarget));
    }
}
