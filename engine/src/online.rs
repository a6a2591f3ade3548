//! Online calibration (Sec. 4.7): a bounded sample set where a new sample
//! replaces a uniformly random old one when full, a refit policy, and the
//! per-user calibrator that ties them to a model.
//!
//! # Warm refits
//!
//! Between two refits the set changes little (at N_max = 1000 and 30 labels
//! a second, a refit every second sees ≤ 3% of the samples replaced), so
//! running the whole LMedS search (500 random proposals) every time mostly
//! rediscovers the previous answer. A refit therefore starts from the
//! previous fit of the same model ([`WarmStart`], [`WarmConfig`]):
//!
//! 1. The previous search's winning proposal ([`Fit::proposal`]: a minimal
//!    subset fit like any other, not the final least-squares fit) is the
//!    first proposal: its weighted median of squared residuals on the new
//!    set is computed (one full scan).
//! 2. It *still explains the set* when that median is at most
//!    `1 + tolerance` (25%) times the median it had on the previous set.
//!    Then only `m` random proposals follow instead of `iterations`, where
//!    `m` is the smallest number with `(1 − q^p)^m ≤ α`: with a share `q` of
//!    inliers, `m` random subsets of `p` samples (the model's subset) contain
//!    one made of inliers only, except with probability `α`
//!    ([`proposals_for`]). The bound uses the worst case LMedS can handle,
//!    `q = ½` (its breakdown point: with fewer inliers the median itself is
//!    an outlier's residual), and `α = 10⁻³`: `m` = 10, 52, 218 for
//!    `p` = 1, 3, 5 (Cst, the gaze models, the head models). So a better
//!    model that a fresh all-inlier subset would reveal is still found with
//!    probability ≥ 0.999 at every warm refit, and the winner of a warm
//!    refit is the best of the previous winner and `m` new draws — the
//!    previous search's 500 draws are, in effect, carried over. Otherwise
//!    (the median grew: the errors drifted, a new target, a burst of bad
//!    labels) the full search runs, with the previous winner as one more
//!    candidate.
//! 3. Whatever wins is filtered and refitted by least squares as in a full
//!    search, so a warm refit computes the same kind of estimate.
//! 4. A full search runs at least every `full_every` (10) refits, and
//!    whenever the samples accepted since the last full search make up a
//!    quarter of the set or more (`max_new_share`: a growing set, or a small
//!    N_max renewed quickly), so warm refits only reuse a search made on
//!    mostly the same samples and never hold on to a stale optimum for long.
//!    The first fit, a refit after a model change, a reset or a failed fit,
//!    and the automatic model choice whenever it re-chooses, are full
//!    searches.
//!
//! The warm path draws fewer random numbers, so its results differ from a
//! full search's by the luck of the draws: on the simulated sessions the
//! online scores of both stay within the spread between two LMedS seeds
//! (`benches/README.md`). Everything stays deterministic given the
//! calibrator's generator; the live service runs this same calibrator, so
//! it computes what `gazecal eval --mode online` computes.
//! The warm memory (the fit's winning proposal, the warm refits and the
//! accepted samples since the last full search) is part of
//! [`crate::CalibratorState`], so a calibrator resumed from a store refits
//! exactly as one that never stopped.

use crate::auto::{choose_and_fit, AutoConfig, ModelSelector};
use crate::model::{ModelKind, Params};
use crate::robust::{
    fit_robust, fit_robust_warm, proposals_for, Fit, FitError, FitScratch, RobustConfig, WarmStart,
};
use crate::sample::{NonFiniteSample, Sample, SampleSet};
use rand::Rng;

/// A calibration set of bounded size. Until it holds `capacity` samples it
/// grows; then each new sample overwrites one chosen uniformly at random, so
/// an old sample survives `k` later updates with probability
/// `(1 − 1/capacity)^k`.
#[derive(Debug, Clone)]
pub struct OnlineSet {
    pub(crate) samples: SampleSet,
    pub(crate) capacity: Option<usize>,
    pub(crate) accepted: u64,
}

/// Where [`OnlineSet::push`] put a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// Appended at this index (the set was not full).
    Appended(usize),
    /// Overwrote the sample at this index.
    Replaced(usize),
}

impl OnlineSet {
    /// A set holding at most `capacity` samples (`None`: unbounded). A
    /// capacity of 0 is treated as 1.
    pub fn new(capacity: Option<usize>) -> Self {
        let capacity = capacity.map(|c| c.max(1));
        OnlineSet {
            samples: SampleSet::with_capacity(capacity.unwrap_or(1024).min(1 << 16)),
            capacity,
            accepted: 0,
        }
    }

    /// Adds a sample (refusing non-finite ones, which leave the set as it was).
    pub fn push<R: Rng + ?Sized>(&mut self, sample: Sample, rng: &mut R) -> Result<Slot, NonFiniteSample> {
        let slot = match self.capacity {
            Some(cap) if self.samples.len() >= cap => {
                let index = rng.random_range(0..self.samples.len());
                self.samples.replace(index, sample)?;
                Slot::Replaced(index)
            }
            _ => {
                self.samples.push(sample)?;
                Slot::Appended(self.samples.len() - 1)
            }
        };
        self.accepted += 1;
        Ok(slot)
    }

    /// The samples held now.
    pub fn samples(&self) -> &SampleSet {
        &self.samples
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True when no sample is held.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// The capacity (`None`: unbounded).
    pub fn capacity(&self) -> Option<usize> {
        self.capacity
    }

    /// Samples accepted since creation, including those since replaced.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// Forgets every sample.
    pub fn clear(&mut self) {
        self.samples.clear();
        self.accepted = 0;
    }
}

/// When an online calibrator refits: after every `every_samples` new samples
/// and/or every `every_seconds` of session time, whichever comes first. With
/// neither set it refits on every new sample (the authors' code).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefitPolicy {
    /// Refit after this many new samples.
    pub every_samples: Option<u32>,
    /// Refit when this many seconds have passed since the last refit and at
    /// least one sample arrived.
    pub every_seconds: Option<f64>,
}

impl Default for RefitPolicy {
    /// Once a second of session time, or every 30 new samples.
    fn default() -> Self {
        RefitPolicy {
            every_samples: Some(30),
            every_seconds: Some(1.0),
        }
    }
}

/// Tracks when the next refit is due under a [`RefitPolicy`]; time is the
/// session clock the caller passes in, never a wall clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefitSchedule {
    policy: RefitPolicy,
    pub(crate) new_samples: u32,
    pub(crate) last_refit: Option<f64>,
}

impl RefitSchedule {
    /// A schedule that has never refitted.
    pub fn new(policy: RefitPolicy) -> Self {
        RefitSchedule {
            policy,
            new_samples: 0,
            last_refit: None,
        }
    }

    /// Notes one new sample.
    pub fn on_sample(&mut self) {
        self.new_samples = self.new_samples.saturating_add(1);
    }

    /// True when a refit is due at time `now`. Time going back before the
    /// last refit (a session clock restarted, as after a service restart)
    /// makes a time-based refit due rather than postponing it.
    pub fn due(&self, now: f64) -> bool {
        if self.new_samples == 0 {
            return false;
        }
        let by_count = self
            .policy
            .every_samples
            .is_some_and(|k| self.new_samples >= k.max(1));
        let by_time = self
            .policy
            .every_seconds
            .is_some_and(|s| self.last_refit.is_none_or(|last| now - last >= s || now < last));
        let neither = self.policy.every_samples.is_none() && self.policy.every_seconds.is_none();
        by_count || by_time || neither
    }

    /// Notes that a refit happened at `now`.
    pub fn refitted(&mut self, now: f64) {
        self.new_samples = 0;
        self.last_refit = Some(now);
    }

    /// The policy followed.
    pub fn policy(&self) -> RefitPolicy {
        self.policy
    }
}

/// Which model a calibrator fits.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelChoice {
    /// Always this model.
    Fixed(ModelKind),
    /// Chosen per user from the weak labels (see [`crate::auto`]).
    #[default]
    Auto,
}

/// How online refits start from the previous fit (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WarmConfig {
    /// Start refits from the previous fit; `false`: every refit is a full
    /// search, as in the paper.
    pub enabled: bool,
    /// The previous parameters still explain the set while their median
    /// grew by at most this fraction.
    pub tolerance: f64,
    /// The share of inliers the number of warm proposals is computed for.
    pub inlier_share: f64,
    /// The probability of no all-inlier subset among the warm proposals.
    pub miss_probability: f64,
    /// A full search at least every this many refits.
    pub full_every: u32,
    /// A full search whenever the samples accepted since the last one make
    /// up at least this share of the set.
    pub max_new_share: f64,
}

impl Default for WarmConfig {
    /// On; tolerance 25%, `q = ½`, `α = 10⁻³`, a full search every 10
    /// refits or once a quarter of the set is new.
    fn default() -> Self {
        WarmConfig {
            enabled: true,
            tolerance: 0.25,
            inlier_share: 0.5,
            miss_probability: 1e-3,
            full_every: 10,
            max_new_share: 0.25,
        }
    }
}

/// Everything an online calibrator is configured with.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OnlineConfig {
    /// No correction before the set holds this many samples (paper: 10).
    pub nmin: usize,
    /// Set capacity (paper: 100, 1000 or unbounded).
    pub nmax: Option<usize>,
    /// When to refit.
    pub refit: RefitPolicy,
    /// Fixed model or automatic choice.
    pub model: ModelChoice,
    /// The robust fit.
    pub robust: RobustConfig,
    /// The automatic choice.
    pub auto: AutoConfig,
    /// Warm refits.
    pub warm: WarmConfig,
}

impl Default for OnlineConfig {
    fn default() -> Self {
        OnlineConfig {
            nmin: 10,
            nmax: Some(1000),
            refit: RefitPolicy::default(),
            model: ModelChoice::Auto,
            robust: RobustConfig::default(),
            auto: AutoConfig::default(),
            warm: WarmConfig::default(),
        }
    }
}

/// One user's online calibration: collects samples, refits on schedule and
/// corrects gaze with the latest parameters. Single-threaded and clock-free;
/// the live service runs the same steps with the refit on a worker.
#[derive(Debug, Clone)]
pub struct OnlineCalibrator<R> {
    pub(crate) config: OnlineConfig,
    pub(crate) set: OnlineSet,
    pub(crate) schedule: RefitSchedule,
    pub(crate) current: Option<Fit>,
    pub(crate) selector: ModelSelector,
    pub(crate) rng: R,
    pub(crate) scratch: FitScratch,
    /// Warm refits since the last full search.
    pub(crate) warm_refits: u32,
    /// Samples accepted into the set when the last full search ran.
    pub(crate) accepted_at_full: u64,
}

impl<R: Rng> OnlineCalibrator<R> {
    /// A calibrator with no sample yet, drawing its randomness (replacement
    /// and LMedS subsets) from `rng`.
    pub fn new(config: OnlineConfig, rng: R) -> Self {
        OnlineCalibrator {
            set: OnlineSet::new(config.nmax),
            schedule: RefitSchedule::new(config.refit),
            config,
            current: None,
            selector: ModelSelector::new(),
            rng,
            scratch: FitScratch::new(),
            warm_refits: 0,
            accepted_at_full: 0,
        }
    }

    /// Adds a weak label.
    pub fn add_sample(&mut self, sample: Sample) -> Result<Slot, NonFiniteSample> {
        let slot = self.set.push(sample, &mut self.rng)?;
        self.schedule.on_sample();
        Ok(slot)
    }

    /// Refits if the policy says so at `now` and the set holds at least
    /// `nmin` samples. On failure the previous parameters stay in use.
    /// Returns the outcome of the refit, if one was attempted.
    pub fn refit_if_due(&mut self, now: f64) -> Option<Result<Fit, FitError>> {
        if self.set.len() < self.config.nmin.max(1) || !self.schedule.due(now) {
            return None;
        }
        self.schedule.refitted(now);
        let warm = self.warm_start();
        let (set, config) = (self.set.samples(), &self.config);
        let outcome = match (config.model, &warm) {
            (ModelChoice::Fixed(model), Some(warm)) => {
                fit_robust_warm(set, model, &config.robust, warm, &mut self.rng, &mut self.scratch)
            }
            (ModelChoice::Fixed(model), None) => {
                fit_robust(set, model, &config.robust, &mut self.rng, &mut self.scratch)
            }
            (ModelChoice::Auto, _) => self.selector.fit_warm(
                set,
                &config.auto,
                &config.robust,
                warm.as_ref(),
                &mut self.rng,
                &mut self.scratch,
            ),
        };
        if let Ok(fit) = outcome {
            if fit.warm {
                self.warm_refits = self.warm_refits.saturating_add(1);
            } else {
                self.warm_refits = 0;
                self.accepted_at_full = self.set.accepted();
            }
            self.current = Some(fit);
        }
        Some(outcome)
    }

    /// The warm start of the next refit, if it may be warm (module doc).
    fn warm_start(&self) -> Option<WarmStart> {
        let warm = &self.config.warm;
        let current = self.current.as_ref()?;
        let new = self.set.accepted().saturating_sub(self.accepted_at_full) as f64;
        let due_full = self.warm_refits.saturating_add(1) >= warm.full_every.max(1)
            || new >= warm.max_new_share * self.set.len() as f64;
        if !warm.enabled || due_full {
            return None;
        }
        let subset = self
            .config
            .robust
            .subset_size
            .unwrap_or(current.model.minimal_subset());
        let proposals = proposals_for(subset, warm.inlier_share, warm.miss_probability);
        Some(WarmStart::from_fit(current, warm.tolerance, proposals))
    }

    /// The corrected gaze, or `None` while not calibrated.
    #[inline]
    pub fn correct(
        &self,
        gaze: crate::geometry::Angles,
        head: crate::geometry::Angles,
    ) -> Option<crate::geometry::Angles> {
        self.current.as_ref().map(|f| f.params.apply(gaze, head))
    }

    /// The fit in use, if any.
    pub fn current(&self) -> Option<&Fit> {
        self.current.as_ref()
    }

    /// The parameters in use, if calibrated.
    pub fn params(&self) -> Option<Params> {
        self.current.map(|f| f.params)
    }

    /// The sample set.
    pub fn set(&self) -> &OnlineSet {
        &self.set
    }

    /// The configuration.
    pub fn config(&self) -> &OnlineConfig {
        &self.config
    }

    /// Switches to another model choice; the next due refit uses it. The
    /// choice in use changes nothing (so a control request applied twice is
    /// applied once: the automatic choice keeps what it learnt).
    pub fn set_model(&mut self, model: ModelChoice) {
        if model == self.config.model {
            return;
        }
        self.config.model = model;
        self.selector.reset();
    }

    /// Switches to another refit policy, starting a fresh schedule. The
    /// policy in use changes nothing (its schedule keeps counting).
    pub fn set_refit_policy(&mut self, policy: RefitPolicy) {
        if policy == self.config.refit {
            return;
        }
        self.config.refit = policy;
        self.schedule = RefitSchedule::new(policy);
    }

    /// Forgets all samples and the fit (a user reset).
    pub fn reset(&mut self) {
        self.set.clear();
        self.current = None;
        self.selector.reset();
        self.schedule = RefitSchedule::new(self.config.refit);
        self.warm_refits = 0;
        self.accepted_at_full = 0;
    }
}

/// Fits a set once with the configured model choice, running the full
/// automatic choice for `auto` (an online user keeps a
/// [`ModelSelector`] instead, as [`OnlineCalibrator`] does).
pub fn fit_online_set<R: Rng + ?Sized>(
    set: &SampleSet,
    config: &OnlineConfig,
    rng: &mut R,
    scratch: &mut FitScratch,
) -> Result<Fit, FitError> {
    match config.model {
        ModelChoice::Fixed(model) => fit_robust(set, model, &config.robust, rng, scratch),
        ModelChoice::Auto => choose_and_fit(set, &config.auto, &config.robust, rng, scratch).map(|c| c.fit),
    }
}
