//! Degenerate inputs (method.md §5, ARCHITECTURE invariants): sets too small,
//! identical or collinear samples and invalid configurations give a typed
//! `FitError`, never NaN parameters and never an endless loop.

use gazecal_engine::model::ModelKind;
use gazecal_engine::{
    angles, fit_robust, seeded_rng, Angles, FitError, FitScratch, ResidualNorm, RobustConfig, Sample,
    SampleSet, TargetId,
};
use proptest::prelude::*;

fn set_of(samples: impl IntoIterator<Item = Sample>) -> SampleSet {
    let set: SampleSet = samples.into_iter().collect();
    set
}

fn generic(i: usize) -> Sample {
    let x = i as f64 + 1.0;
    Sample {
        gaze: angles((x * 0.71).sin() * 0.3, (x * 1.37).cos() * 0.25),
        head: angles((x * 0.29).cos() * 0.2, (x * 0.53).sin() * 0.15),
        target: angles((x * 0.17).sin() * 0.3, (x * 0.83).cos() * 0.2),
        label: TargetId((i % 2) as u32),
    }
}

fn fit(set: &SampleSet, model: ModelKind, config: &RobustConfig) -> Result<gazecal_engine::Fit, FitError> {
    fit_robust(set, model, config, &mut seeded_rng(3), &mut FitScratch::new())
}

#[test]
fn too_small_sets_report_what_they_have_and_need() {
    let config = RobustConfig::default();
    let need = [
        (ModelKind::Cst, 1),
        (ModelKind::LinGaze, 3),
        (ModelKind::LinGazeReg, 3),
        (ModelKind::LinHeadGaze, 5),
        (ModelKind::LinHeadGazeReg, 5),
    ];
    for (model, need) in need {
        for have in 0..need {
            let set = set_of((0..have).map(generic));
            assert_eq!(
                fit(&set, model, &config),
                Err(FitError::NotEnoughData { model, have, need }),
                "{model} with {have} samples"
            );
        }
        // Exactly the minimal subset of generic samples is enough for the models
        // whose final fit is well-posed on any half of it (see the ignored test
        // `small_generic_sets_are_fitted_or_not_enough_data` for the others).
        if model == ModelKind::Cst || model.regularised() {
            let set = set_of((0..need).map(generic));
            let got =
                fit(&set, model, &config).unwrap_or_else(|e| panic!("{model} with {need} samples: {e}"));
            assert!(got.params.is_finite());
        }
    }
    // A larger subset size raises the need accordingly (the authors' 6 for head models).
    let config6 = RobustConfig {
        subset_size: Some(6),
        ..RobustConfig::default()
    };
    let set = set_of((0..5).map(generic));
    assert_eq!(
        fit(&set, ModelKind::LinHeadGaze, &config6),
        Err(FitError::NotEnoughData {
            model: ModelKind::LinHeadGaze,
            have: 5,
            need: 6
        })
    );
    assert!(fit(&set_of((0..6).map(generic)), ModelKind::LinHeadGazeReg, &config6).is_ok());
}

#[test]
fn small_generic_sets_are_fitted_or_not_enough_data() {
    // Samples in general position (no collinearity): every minimal subset is
    // regular. A set of n ≥ minimal such samples is either fitted or, if the
    // method needs more than the minimal subset (the best half must still
    // determine the model), refused as NotEnoughData — never called
    // "degenerate" when not a single subset was singular.
    let config = RobustConfig::default();
    for model in [ModelKind::LinGaze, ModelKind::LinHeadGaze] {
        let minimal = model.minimal_subset();
        for n in minimal..2 * minimal {
            let set = set_of((0..n).map(generic));
            match fit(&set, model, &config) {
                Ok(f) => assert!(f.params.is_finite()),
                Err(FitError::NotEnoughData { have, .. }) => assert_eq!(have, n),
                Err(e) => panic!("{model} with {n} generic samples: {e}"),
            }
        }
    }
}

fn identical(n: usize) -> SampleSet {
    set_of((0..n).map(|i| Sample {
        gaze: angles(0.1, -0.05),
        head: angles(0.2, 0.1),
        target: angles(0.15, 0.02),
        label: TargetId((i % 3) as u32),
    }))
}

#[test]
fn identical_samples_are_degenerate_for_unregularised_linear_models() {
    let config = RobustConfig::default();
    for model in [ModelKind::LinGaze, ModelKind::LinHeadGaze] {
        for n in [5, 6, 20] {
            assert!(
                matches!(fit(&identical(n), model, &config), Err(FitError::Degenerate { model: m, .. }) if m == model),
                "{model}, {n} identical samples"
            );
        }
    }
}

#[test]
fn identical_samples_give_the_offset_for_cst() {
    for residual in [ResidualNorm::Joint, ResidualNorm::PerAxis] {
        let config = RobustConfig {
            residual,
            ..RobustConfig::default()
        };
        let got = fit(&identical(20), ModelKind::Cst, &config).unwrap();
        let c = angles(0.15 - 0.1, 0.02 + 0.05);
        assert!(
            (got.params.c - c).abs().max() < 1e-15,
            "{residual:?}: {:?}",
            got.params.c
        );
        assert_eq!(got.params.a, nalgebra::Matrix2::identity());
        assert_eq!(got.params.b, nalgebra::Matrix2::zeros());
    }
}

#[test]
fn identical_samples_give_a_finite_fit_for_regularised_models() {
    // With λ > 0 the final fit θ = (XᵀX + Λ)⁻¹(XᵀY + Λθ₀) is well-posed whatever
    // the samples: identical samples should give A = I, B = 0 and c mapping the
    // one gaze onto the one target.
    let config = RobustConfig::default();
    for model in [ModelKind::LinGazeReg, ModelKind::LinHeadGazeReg] {
        let got = fit(&identical(20), model, &config).unwrap_or_else(|e| panic!("{model}: {e}"));
        assert!(got.params.is_finite());
        let corrected = got.params.apply(angles(0.1, -0.05), angles(0.2, 0.1));
        assert!(
            (corrected - angles(0.15, 0.02)).abs().max() < 1e-9,
            "{model}: {corrected:?}"
        );
    }
}

#[test]
fn identical_samples_fit_regularised_models_with_regularised_proposals() {
    // The workaround for the bug above: regularising the proposals too.
    let config = RobustConfig {
        regularise_proposals: true,
        ..RobustConfig::default()
    };
    for model in [ModelKind::LinGazeReg, ModelKind::LinHeadGazeReg] {
        let got = fit(&identical(20), model, &config).unwrap_or_else(|e| panic!("{model}: {e}"));
        assert!(got.params.is_finite());
        let corrected = got.params.apply(angles(0.1, -0.05), angles(0.2, 0.1));
        assert!(
            (corrected - angles(0.15, 0.02)).abs().max() < 1e-9,
            "{model}: {corrected:?}"
        );
    }
}

fn collinear(n: usize) -> SampleSet {
    // Gaze pitch = 2 · gaze yaw on every sample; targets vary freely.
    set_of((0..n).map(|i| {
        let v = i as f64 * 0.02 - 0.2;
        Sample {
            gaze: angles(v, 2.0 * v),
            head: angles(0.1 * (i as f64).sin(), 0.05 * (i as f64).cos()),
            target: angles(1.1 * v + 0.03, 0.4 * v - 0.01 + 0.01 * (i as f64 * 0.7).sin()),
            label: TargetId((i % 4) as u32),
        }
    }))
}

#[test]
fn collinear_gaze_is_degenerate_for_lin_gaze() {
    for residual in [ResidualNorm::Joint, ResidualNorm::PerAxis] {
        let config = RobustConfig {
            residual,
            ..RobustConfig::default()
        };
        for n in [3, 4, 25] {
            let got = fit(&collinear(n), ModelKind::LinGaze, &config);
            assert!(
                matches!(got, Err(FitError::Degenerate { .. })),
                "{residual:?}, {n} samples: {got:?}"
            );
        }
        // Cst has nothing to identify but an offset; it fits.
        assert!(fit(&collinear(25), ModelKind::Cst, &config)
            .unwrap()
            .params
            .is_finite());
    }
    // With regularised proposals the ridge model resolves the collinearity.
    let config = RobustConfig {
        regularise_proposals: true,
        ..RobustConfig::default()
    };
    assert!(fit(&collinear(25), ModelKind::LinGazeReg, &config)
        .unwrap()
        .params
        .is_finite());
}

#[test]
fn constant_head_pose_is_degenerate_for_lin_head_gaze_only() {
    let set = set_of((0..30).map(|i| Sample {
        head: angles(0.1, -0.05),
        ..generic(i)
    }));
    let config = RobustConfig::default();
    assert!(matches!(
        fit(&set, ModelKind::LinHeadGaze, &config),
        Err(FitError::Degenerate { .. })
    ));
    assert!(fit(&set, ModelKind::LinGaze, &config).unwrap().params.is_finite());
    assert!(fit(&set, ModelKind::Cst, &config).unwrap().params.is_finite());
}

#[test]
fn invalid_configurations_are_refused() {
    let set = set_of((0..30).map(generic));
    let bad = [
        (
            "zero iterations",
            RobustConfig {
                iterations: 0,
                ..RobustConfig::default()
            },
            ModelKind::Cst,
        ),
        (
            "subset smaller than minimal",
            RobustConfig {
                subset_size: Some(2),
                ..RobustConfig::default()
            },
            ModelKind::LinGaze,
        ),
        (
            "subset smaller than minimal (head)",
            RobustConfig {
                subset_size: Some(4),
                ..RobustConfig::default()
            },
            ModelKind::LinHeadGazeReg,
        ),
        (
            "subset of zero",
            RobustConfig {
                subset_size: Some(0),
                ..RobustConfig::default()
            },
            ModelKind::Cst,
        ),
        (
            "negative lambda",
            RobustConfig {
                lambda: -1.0,
                ..RobustConfig::default()
            },
            ModelKind::LinGazeReg,
        ),
        (
            "NaN lambda",
            RobustConfig {
                lambda: f64::NAN,
                ..RobustConfig::default()
            },
            ModelKind::LinGazeReg,
        ),
        (
            "infinite lambda",
            RobustConfig {
                lambda: f64::INFINITY,
                ..RobustConfig::default()
            },
            ModelKind::LinHeadGazeReg,
        ),
    ];
    for (what, config, model) in bad {
        let got = fit(&set, model, &config);
        assert!(matches!(got, Err(FitError::InvalidConfig(_))), "{what}: {got:?}");
        // Refused before looking at the data, even for an empty set.
        let got = fit(&SampleSet::new(), model, &config);
        assert!(
            matches!(got, Err(FitError::InvalidConfig(_))),
            "{what}, empty set: {got:?}"
        );
    }
    // Negative λ is refused for every model, even those that do not use it.
    let negative = RobustConfig {
        lambda: -0.5,
        ..RobustConfig::default()
    };
    for model in ModelKind::ALL {
        assert!(
            matches!(fit(&set, model, &negative), Err(FitError::InvalidConfig(_))),
            "{model}"
        );
    }
    // The boundary cases are valid.
    let ok = RobustConfig {
        iterations: 1,
        lambda: 0.0,
        subset_size: Some(3),
        ..RobustConfig::default()
    };
    assert!(fit(&set, ModelKind::LinGaze, &ok).is_ok());
}

/// Sets of up to 19 samples drawn from a small pool of values, so that
/// duplicates (and exact collinearity) are common.
fn small_sets() -> impl Strategy<Value = Vec<Sample>> {
    let value = prop_oneof![
        3 => prop::sample::select(vec![0.0, 0.5, -0.5, 1.0, -1.0, 0.25]),
        1 => -1.0f64..1.0,
    ];
    let angle = (value.clone(), value).prop_map(|(y, p)| angles(y, p));
    let sample =
        (angle.clone(), angle.clone(), angle, 0u32..3).prop_map(|(gaze, head, target, label)| Sample {
            gaze,
            head,
            target,
            label: TargetId(label),
        });
    let pool = prop::collection::vec(sample, 1..6);
    (pool, prop::collection::vec(any::<prop::sample::Index>(), 0..20))
        .prop_map(|(pool, picks)| picks.iter().map(|ix| pool[ix.index(pool.len())]).collect())
}

fn finite(a: Angles) -> bool {
    a.x.is_finite() && a.y.is_finite()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn never_nan_on_small_random_sets(samples in small_sets(), seed in any::<u64>()) {
        let set = set_of(samples.iter().copied());
        prop_assert_eq!(set.len(), samples.len());
        for residual in [ResidualNorm::Joint, ResidualNorm::PerAxis] {
            for regularise_proposals in [false, true] {
                let config = RobustConfig {
                    iterations: 200,
                    residual,
                    regularise_proposals,
                    ..RobustConfig::default()
                };
                for model in ModelKind::ALL {
                    let got = fit_robust(&set, model, &config, &mut seeded_rng(seed), &mut FitScratch::new());
                    match got {
                        Ok(f) => {
                            prop_assert!(f.params.is_finite(), "{} {:?}: {:?}", model, residual, f.params);
                            prop_assert_eq!(f.n_samples, set.len());
                            prop_assert!(f.n_inliers.iter().all(|&k| k >= 1 && k <= set.len()));
                            prop_assert!(f.median_sq_residual.iter().all(|m| m.is_finite() && *m >= 0.0));
                            for s in set.iter() {
                                prop_assert!(finite(f.params.apply(s.gaze, s.head)));
                            }
                        }
                        Err(FitError::NotEnoughData { have, need, .. }) => {
                            prop_assert_eq!(have, set.len());
                            prop_assert_eq!(need, model.minimal_subset());
                            prop_assert!(set.len() < need);
                        }
                        Err(FitError::Degenerate { .. }) => {
                            prop_assert!(set.len() >= model.minimal_subset());
                            prop_assert!(model != ModelKind::Cst, "Cst is never degenerate");
                        }
                        Err(e @ FitError::InvalidConfig(_)) => prop_assert!(false, "{}", e),
                    }
                }
            }
        }
    }
}

#[test]
fn degenerate_fits_return_quickly_with_many_iterations() {
    // Every subset singular, many iterations: still a bounded amount of work.
    let config = RobustConfig {
        iterations: 20_000,
        ..RobustConfig::default()
    };
    let start = std::time::Instant::now();
    for model in [ModelKind::LinGaze, ModelKind::LinHeadGaze] {
        assert!(matches!(
            fit(&identical(200), model, &config),
            Err(FitError::Degenerate {
                degenerate_subsets: 20_000,
                iterations: 20_000,
                ..
            })
        ));
    }
    // n equal to the subset size: every draw is the whole set.
    assert!(matches!(
        fit(&identical(3), ModelKind::LinGaze, &config),
        Err(FitError::Degenerate { .. })
    ));
    assert!(start.elapsed().as_secs_f64() < 10.0, "took {:?}", start.elapsed());
}
