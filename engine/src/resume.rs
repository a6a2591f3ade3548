//! What an online calibrator has learned, as plain data, and resuming from
//! it: a service that stops (or crashes) and restarts, or a person who comes
//! back another day, continues from the stored model instead of starting
//! cold.
//!
//! The state holds the sample set (so learning continues where it stopped),
//! the fit in use (with its winning LMedS proposal, which the next warm
//! refit starts from), the automatic choice's memory, the warm refits' memory
//! (refits and accepted samples since the last full search) and the
//! schedule's count of samples since the last refit. It does not hold the random generator (the
//! caller owns it and stores it as it likes) nor the time of the last refit:
//! session time need not continue across a restart, so a resumed calibrator
//! refits at its first new sample.

use crate::auto::{ChoiceReason, ModelSelector};
use crate::model::ModelKind;
use crate::online::{OnlineCalibrator, OnlineConfig, OnlineSet, RefitSchedule};
use crate::robust::{Fit, FitScratch};
use crate::sample::Sample;
use rand::Rng;

/// The learned state of one [`OnlineCalibrator`] (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct CalibratorState {
    /// The sample set, in slot order.
    pub samples: Vec<Sample>,
    /// Samples accepted since the set was created, including replaced ones.
    pub accepted: u64,
    /// The fit in use, if calibrated.
    pub current: Option<Fit>,
    /// The automatic choice's model and reason, if one was made.
    pub chosen: Option<(ModelKind, ChoiceReason)>,
    /// Refits since that choice.
    pub refits_since_choice: u32,
    /// Set size when the choice was made.
    pub size_at_choice: usize,
    /// Samples added since the last refit.
    pub new_samples: u32,
    /// Session time of the last refit (a later time going backwards, as
    /// when a session clock restarts, makes a refit due).
    pub last_refit: Option<f64>,
    /// Warm refits since the last full LMedS search (the online module's
    /// warm refits: a full search is due after `full_every`).
    pub warm_refits: u32,
    /// [`Self::accepted`] when the last full search ran; 0 (as for a state
    /// stored before warm refits existed) makes the next refit a full search
    /// under the default configuration, since every sample counts as new.
    pub accepted_at_full: u64,
}

/// Why a stored state cannot be resumed; the caller starts the user cold
/// (or keeps what it had), never half-restored.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResumeError {
    /// A stored sample has a non-finite value.
    #[error("stored sample {index} has a non-finite value")]
    NonFiniteSample {
        /// Its position in the stored set.
        index: usize,
    },
    /// The stored fit has non-finite parameters (or a non-finite winning
    /// proposal).
    #[error("the stored fit has non-finite parameters")]
    NonFiniteFit,
}

impl<R: Rng> OnlineCalibrator<R> {
    /// The learned state, to store.
    pub fn state(&self) -> CalibratorState {
        CalibratorState {
            samples: self.set.samples().iter().collect(),
            accepted: self.set.accepted(),
            current: self.current,
            chosen: self.selector.chosen,
            refits_since_choice: self.selector.refits_since_choice,
            size_at_choice: self.selector.size_at_choice,
            new_samples: self.schedule.new_samples,
            last_refit: self.schedule.last_refit,
            warm_refits: self.warm_refits,
            accepted_at_full: self.accepted_at_full,
        }
    }

    /// A calibrator configured with `config` that continues from `state`,
    /// drawing further randomness from `rng`. When `config` allows fewer
    /// samples than were stored, the first `nmax` are kept (the set's
    /// order is random, so this is a uniform subset).
    pub fn resume(config: OnlineConfig, rng: R, state: &CalibratorState) -> Result<Self, ResumeError> {
        if state
            .current
            .is_some_and(|fit| !fit.params.is_finite() || !fit.proposal.is_finite())
        {
            return Err(ResumeError::NonFiniteFit);
        }
        let mut set = OnlineSet::new(config.nmax);
        let keep = config.nmax.map_or(state.samples.len(), |cap| cap.max(1));
        // Every stored sample must be finite, also those beyond the capacity.
        for (index, sample) in state.samples.iter().enumerate() {
            let refused = ResumeError::NonFiniteSample { index };
            if index < keep {
                set.samples.push(*sample).map_err(|_| refused)?;
            } else if !sample.is_finite() {
                return Err(refused);
            }
        }
        set.accepted = state.accepted.max(set.len() as u64);
        let mut schedule = RefitSchedule::new(config.refit);
        schedule.new_samples = state.new_samples;
        schedule.last_refit = state.last_refit;
        let selector = ModelSelector {
            chosen: state.chosen,
            refits_since_choice: state.refits_since_choice,
            size_at_choice: state.size_at_choice,
        };
        Ok(OnlineCalibrator {
            config,
            set,
            schedule,
            current: state.current,
            selector,
            rng,
            scratch: FitScratch::new(),
            warm_refits: state.warm_refits,
            accepted_at_full: state.accepted_at_full,
        })
    }

    /// The generator, so the caller can store its position.
    pub fn rng(&self) -> &R {
        &self.rng
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::angles;
    use crate::online::ModelChoice;
    use crate::seeded_rng;
    use crate::synth::{scene, scene_samples, SceneSpec};
    use crate::{Fit, Params};

    fn samples() -> Vec<Sample> {
        let d = |x: f64| x.to_radians();
        let spec = SceneSpec {
            targets: vec![
                angles(d(-20.0), 0.0),
                angles(d(15.0), d(5.0)),
                angles(0.0, d(-10.0)),
            ],
            frames: 800,
            params: Params {
                a: nalgebra::Matrix2::new(0.9, 0.0, 0.0, 1.1),
                b: nalgebra::Matrix2::zeros(),
                c: nalgebra::Vector2::new(d(3.0), d(-2.0)),
            },
            aversion: 0.1,
            head_follow: 0.3,
            noise: d(1.5),
            label_precision: 0.8,
            labelled: 1.0,
        };
        scene_samples(&scene(&spec, &mut seeded_rng(7))).iter().collect()
    }

    /// A resumed calibrator, given the generator at the same position,
    /// continues exactly as the one that never stopped.
    #[test]
    fn resumed_calibrator_continues_identically() {
        let config = OnlineConfig {
            nmax: Some(200),
            ..OnlineConfig::default()
        };
        let all = samples();
        let (first, rest) = all.split_at(400);
        let mut original = OnlineCalibrator::new(config, seeded_rng(1));
        for (i, s) in first.iter().enumerate() {
            original.add_sample(*s).unwrap();
            original.refit_if_due(i as f64 / 30.0);
        }
        assert!(original.current().is_some());
        let state = original.state();
        let mut resumed = OnlineCalibrator::resume(config, original.rng().clone(), &state).unwrap();
        assert_eq!(resumed.state(), state);
        for (i, s) in rest.iter().enumerate() {
            let t = (400 + i) as f64 / 30.0;
            original.add_sample(*s).unwrap();
            resumed.add_sample(*s).unwrap();
            let (a, b) = (original.refit_if_due(t), resumed.refit_if_due(t));
            assert_eq!(a, b, "refit {i} differs");
        }
        assert_eq!(original.state(), resumed.state());
    }

    /// Feeds `samples` from index `from` on, refitting when due; returns
    /// every refit's outcome.
    fn run<R: Rng>(
        calibrator: &mut OnlineCalibrator<R>,
        samples: &[Sample],
        from: usize,
    ) -> Vec<Option<Result<Fit, crate::FitError>>> {
        samples
            .iter()
            .enumerate()
            .map(|(i, s)| {
                calibrator.add_sample(*s).unwrap();
                calibrator.refit_if_due((from + i) as f64 / 30.0)
            })
            .collect()
    }

    /// With warm refits (the default), the warm-refit memory travels in the
    /// state: a resumed calibrator makes the same warm and full searches as
    /// one that never stopped, for a fixed model and the automatic choice.
    /// Without that memory (as before warm refits were stored) it does not,
    /// so the comparison can fail.
    #[test]
    fn resumed_calibrator_continues_warm_refits_identically() {
        let all = samples();
        for model in [ModelChoice::Fixed(ModelKind::LinGazeReg), ModelChoice::Auto] {
            let config = OnlineConfig {
                nmax: Some(1000),
                model,
                ..OnlineConfig::default()
            };
            assert!(config.warm.enabled, "warm refits are the default");
            let (first, rest) = all.split_at(500);
            let mut original = OnlineCalibrator::new(config, seeded_rng(3));
            let before = run(&mut original, first, 0);
            let warm_before = before.iter().flatten().flatten().filter(|f| f.warm).count();
            assert!(warm_before > 0, "{model:?}: no warm refit before the stop");
            let state = original.state();
            assert!(state.warm_refits > 0 || state.accepted_at_full > 0);
            let rng = original.rng().clone();
            let mut resumed = OnlineCalibrator::resume(config, rng.clone(), &state).unwrap();
            assert_eq!(resumed.state(), state);
            let expected = run(&mut original, rest, 500);
            let warm_after = expected.iter().flatten().flatten().filter(|f| f.warm).count();
            assert!(warm_after > 0, "{model:?}: no warm refit after the stop");
            assert_eq!(run(&mut resumed, rest, 500), expected, "{model:?}");
            assert_eq!(original.state(), resumed.state());

            // The same state without the warm memory continues differently.
            let forgetful = CalibratorState {
                warm_refits: 0,
                accepted_at_full: 0,
                ..state.clone()
            };
            let mut cold = OnlineCalibrator::resume(config, rng, &forgetful).unwrap();
            assert_ne!(run(&mut cold, rest, 500), expected, "{model:?}");
        }
    }

    #[test]
    fn refuses_non_finite_state_and_trims_to_capacity() {
        let config = OnlineConfig {
            nmax: Some(50),
            ..OnlineConfig::default()
        };
        let mut state = CalibratorState {
            samples: samples()[..120].to_vec(),
            accepted: 120,
            current: None,
            chosen: None,
            refits_since_choice: 0,
            size_at_choice: 0,
            new_samples: 3,
            last_refit: None,
            warm_refits: 0,
            accepted_at_full: 0,
        };
        let resumed = OnlineCalibrator::resume(config, seeded_rng(0), &state).unwrap();
        assert_eq!(resumed.set().len(), 50);
        assert_eq!(resumed.set().accepted(), 120);
        state.samples[7].gaze.x = f64::NAN;
        assert_eq!(
            OnlineCalibrator::resume(config, seeded_rng(0), &state).unwrap_err(),
            ResumeError::NonFiniteSample { index: 7 }
        );
    }
}
