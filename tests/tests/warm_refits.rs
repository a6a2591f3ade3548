//! Warm online refits (engine/src/online.rs, "Warm refits"): a refit starts
//! from the previous fit and tries fewer random proposals while that fit
//! still explains the set. They must find what full searches find on data
//! with known parameters and 40% gross outliers, follow a change of the
//! data, run a full search at least every `full_every` refits, and stay
//! deterministic given the seed.

use gazecal_engine::robust::proposals_for;
use gazecal_engine::synth::{regression_set, typical_params, RegressionSpec};
use gazecal_engine::{
    angles, fit_robust, fit_robust_warm, seeded_rng, Angles, Fit, FitScratch, ModelChoice, ModelKind,
    OnlineCalibrator, OnlineConfig, Params, RefitPolicy, RobustConfig, Sample, SampleSet, WarmConfig,
    WarmStart,
};
use nalgebra::Matrix2;

/// The true parameters restricted to what `model` can represent.
fn truth_for(model: ModelKind) -> Params {
    let mut p = typical_params();
    if !model.uses_head() {
        p.b = Matrix2::zeros();
    }
    if !model.uses_gaze() {
        p.a = Matrix2::identity();
    }
    p
}

/// Largest error (degrees) of the corrected gaze over a grid of gaze and
/// head poses within the data's range.
fn max_error_deg(params: &Params, truth: &Params) -> f64 {
    let mut worst: f64 = 0.0;
    for gy in [-0.5, 0.0, 0.5] {
        for gp in [-0.5, 0.0, 0.5] {
            for h in [-0.4, 0.0, 0.4] {
                let (g, h) = (angles(gy, gp), angles(h, -h));
                let d = params.apply(g, h) - truth.apply(g, h);
                worst = worst.max(d.abs().max().to_degrees());
            }
        }
    }
    worst
}

/// The largest [`max_error_deg`] a good fit of `model` has on this data:
/// the ridge models are pulled towards the identity, so they are biased by
/// a few tenths of a degree at the edges of the range.
fn bound_deg(model: ModelKind) -> f64 {
    if model.regularised() {
        1.5
    } else {
        0.5
    }
}

fn samples(set: &SampleSet) -> Vec<Sample> {
    set.iter().collect()
}

fn config(model: ModelKind, nmax: usize, warm: bool) -> OnlineConfig {
    OnlineConfig {
        nmax: Some(nmax),
        refit: RefitPolicy {
            every_samples: Some(30),
            every_seconds: None,
        },
        model: ModelChoice::Fixed(model),
        warm: WarmConfig {
            enabled: warm,
            ..WarmConfig::default()
        },
        ..OnlineConfig::default()
    }
}

/// Streams `stream` into a calibrator, returning every successful refit.
fn run(config: OnlineConfig, seed: u64, stream: &[Sample]) -> Vec<Fit> {
    let mut cal = OnlineCalibrator::new(config, seeded_rng(seed));
    let mut fits = Vec::new();
    for (i, s) in stream.iter().enumerate() {
        cal.add_sample(*s).unwrap();
        if let Some(Ok(fit)) = cal.refit_if_due(i as f64 / 30.0) {
            fits.push(fit);
        }
    }
    fits
}

#[test]
fn warm_proposals_follow_the_documented_bound() {
    assert_eq!(proposals_for(1, 0.5, 1e-3), 10);
    assert_eq!(proposals_for(3, 0.5, 1e-3), 52);
    assert_eq!(proposals_for(5, 0.5, 1e-3), 218);
    for p in 1..=8 {
        for (q, alpha) in [(0.5, 1e-3), (0.7, 1e-2), (0.3, 1e-4)] {
            let m = proposals_for(p, q, alpha);
            let miss = |m: u32| (1.0 - f64::powi(q, p as i32)).powi(m as i32);
            assert!(
                miss(m) <= alpha,
                "p {p} q {q}: {m} proposals miss with {}",
                miss(m)
            );
            assert!(miss(m - 1) > alpha, "p {p} q {q}: {m} is not the smallest");
        }
    }
    assert_eq!(
        proposals_for(5, 1.0, 1e-3),
        1,
        "only inliers: one subset is enough"
    );
}

#[test]
fn a_warm_start_from_the_previous_fit_is_warm_and_as_good() {
    for model in ModelKind::ALL {
        let truth = truth_for(model);
        let mut rng = seeded_rng(11);
        let (set, _) = regression_set(&RegressionSpec::new(1000, truth), &mut rng);
        let robust = RobustConfig::default();
        let mut scratch = FitScratch::new();
        let cold = fit_robust(&set, model, &robust, &mut rng, &mut scratch).unwrap();
        assert!(!cold.warm);
        let start = WarmStart::from_fit(&cold, 0.25, 218);
        let warm = fit_robust_warm(&set, model, &robust, &start, &mut rng, &mut scratch).unwrap();
        assert!(warm.warm, "{model}: the previous fit explains its own set");
        let (e_cold, e_warm) = (
            max_error_deg(&cold.params, &truth),
            max_error_deg(&warm.params, &truth),
        );
        assert!(e_cold < bound_deg(model), "{model}: cold fit off by {e_cold}°");
        assert!(e_warm < bound_deg(model), "{model}: warm fit off by {e_warm}°");
        assert!(
            e_warm <= e_cold * 1.2 + 0.02,
            "{model}: warm {e_warm}° vs cold {e_cold}°"
        );
        assert!(
            warm.median_sq_residual[0] <= cold.median_sq_residual[0] * 1.25,
            "{model}: the warm search ends no worse than the limit"
        );

        // A start that no longer explains the set (a limit of 0) runs the
        // full search, and so does a start of another model.
        let strict = WarmStart {
            limit: [0.0; 2],
            ..start
        };
        let full = fit_robust_warm(&set, model, &robust, &strict, &mut rng, &mut scratch).unwrap();
        assert!(!full.warm, "{model}: limit 0 must force a full search");
        assert!(max_error_deg(&full.params, &truth) < bound_deg(model));
        let other = if model == ModelKind::Cst {
            ModelKind::LinGaze
        } else {
            ModelKind::Cst
        };
        let foreign = WarmStart {
            model: other,
            ..start
        };
        let ignored = fit_robust_warm(&set, model, &robust, &foreign, &mut rng, &mut scratch).unwrap();
        assert!(!ignored.warm, "{model}: a warm start of {other} is ignored");
    }
}

#[test]
fn warm_refits_match_full_searches_on_a_stationary_stream() {
    for model in [ModelKind::Cst, ModelKind::LinGazeReg, ModelKind::LinHeadGazeReg] {
        let truth = truth_for(model);
        let (set, _) = regression_set(&RegressionSpec::new(6000, truth), &mut seeded_rng(21));
        let stream = samples(&set);
        let warm = run(config(model, 1000, true), 5, &stream);
        let cold = run(config(model, 1000, false), 5, &stream);
        assert_eq!(warm.len(), cold.len());
        assert!(cold.iter().all(|f| !f.warm), "disabled means no warm refit");
        // Once the set is full (1000 samples, refit 33 on) both are as close
        // to the truth; compare the mean and the worst error.
        let errors = |fits: &[Fit]| -> Vec<f64> {
            fits[33..]
                .iter()
                .map(|f| max_error_deg(&f.params, &truth))
                .collect()
        };
        let (ew, ec) = (errors(&warm), errors(&cold));
        let mean = |e: &[f64]| e.iter().sum::<f64>() / e.len() as f64;
        let worst = |e: &[f64]| e.iter().copied().fold(0.0, f64::max);
        let bound = bound_deg(model);
        assert!(
            worst(&ew) < bound && worst(&ec) < bound,
            "{model}: {} / {}",
            worst(&ew),
            worst(&ec)
        );
        assert!(
            mean(&ew) <= mean(&ec) * 1.2 + 0.01,
            "{model}: warm mean error {:.4}° vs full searches {:.4}°",
            mean(&ew),
            mean(&ec)
        );
        // Most refits are warm.
        let steady = &warm[33..];
        let warm_count = steady.iter().filter(|f| f.warm).count();
        assert!(
            warm_count * 10 >= steady.len() * 7,
            "{model}: {warm_count} of {} refits warm",
            steady.len()
        );
    }
}

/// The longest run of warm refits.
fn longest_warm_run(fits: &[Fit]) -> usize {
    let (mut run, mut longest) = (0, 0);
    for fit in fits {
        run = if fit.warm { run + 1 } else { 0 };
        longest = longest.max(run);
    }
    longest
}

#[test]
fn full_searches_come_every_full_every_refits_and_when_a_quarter_is_new() {
    let model = ModelKind::LinGaze;
    let (set, _) = regression_set(&RegressionSpec::new(6000, truth_for(model)), &mut seeded_rng(51));
    let stream = samples(&set);
    let with = |full_every: u32, max_new_share: f64| {
        let mut config = config(model, 1000, true);
        config.warm.full_every = full_every;
        config.warm.max_new_share = max_new_share;
        run(config, 6, &stream)
    };
    // Only the refit count: at most 9 warm refits between full searches.
    assert_eq!(longest_warm_run(&with(10, f64::INFINITY)), 9);
    // Only the new share: 30 new samples per refit, a quarter of 1000 is new
    // after 9 refits, so at most 8 warm ones in a row.
    assert_eq!(longest_warm_run(&with(u32::MAX, 0.25)), 8);
    // Neither: warm for as long as the previous fit explains the set.
    assert!(longest_warm_run(&with(u32::MAX, f64::INFINITY)) > 50);
    // While the set grows, a quarter is new after every third of its size:
    // the first refits (30, 60, 90, … samples) are full searches.
    let growing = with(10, 0.25);
    assert!(growing[..4].iter().all(|f| !f.warm), "the first refits are full");
}

/// Samples whose target is the gaze plus `c`, with 0.5° noise and 20%
/// gross outliers, from a fixed generator.
fn offset_stream(c: Angles, n: usize, seed: u64) -> Vec<Sample> {
    let params = Params {
        a: Matrix2::identity(),
        b: Matrix2::zeros(),
        c,
    };
    let spec = RegressionSpec {
        outlier_fraction: 0.2,
        ..RegressionSpec::new(n, params)
    };
    samples(&regression_set(&spec, &mut seeded_rng(seed)).0)
}

#[test]
fn warm_refits_follow_a_change_of_the_data() {
    let c1 = angles(5f64.to_radians(), -3f64.to_radians());
    let c2 = angles(-4f64.to_radians(), 4f64.to_radians());
    let mut stream = offset_stream(c1, 3000, 31);
    stream.extend(offset_stream(c2, 3000, 32));
    for model in [ModelKind::Cst, ModelKind::LinHeadGazeReg] {
        let fits = run(config(model, 500, true), 9, &stream);
        // Refit k is after sample 30(k + 1) (the first at N_min = 10 samples
        // is refit 0). Before the change: c1.
        let at = |sample: usize| &fits[sample / 30 - 1];
        let offset = |f: &Fit| f.params.apply(angles(0.0, 0.0), angles(0.0, 0.0));
        assert!(
            (offset(at(2990)) - c1).abs().max().to_degrees() < 0.3,
            "{model}: c1"
        );
        // The change makes the previous parameters fail the test: a full
        // search runs within the refits right after it.
        let after: Vec<&Fit> = fits.iter().skip(3000 / 30).take(25).collect();
        assert!(
            after.iter().any(|f| !f.warm),
            "{model}: no full search after the change"
        );
        // Once c2 holds most of the set (500 samples, replaced at random:
        // after 1500 new ones ~95% are c2), the fit is c2.
        let last = at(4500);
        let error = (offset(last) - c2).abs().max().to_degrees();
        assert!(error < 0.3, "{model}: {error}° off c2 after the change");
        assert!((offset(fits.last().unwrap()) - c2).abs().max().to_degrees() < 0.3);
    }
}

#[test]
fn warm_refits_are_deterministic_given_the_seed() {
    let truth = truth_for(ModelKind::LinHeadGazeReg);
    let (set, _) = regression_set(&RegressionSpec::new(3000, truth), &mut seeded_rng(41));
    let stream = samples(&set);
    let model = ModelKind::LinHeadGazeReg;
    let a = run(config(model, 1000, true), 7, &stream);
    let b = run(config(model, 1000, true), 7, &stream);
    assert_eq!(a, b, "same seed, same refits");
    let c = run(config(model, 1000, true), 8, &stream);
    assert_ne!(a, c, "another seed draws other subsets");
    let last = c.last().unwrap();
    assert!(max_error_deg(&last.params, &truth) < bound_deg(model));
    // Automatic choice: the remembered model is refitted warm too.
    let auto = OnlineConfig {
        model: ModelChoice::Auto,
        ..config(model, 1000, true)
    };
    let (x, y) = (run(auto, 3, &stream), run(auto, 3, &stream));
    assert_eq!(x, y);
    assert!(
        x.iter().filter(|f| f.warm).count() * 2 > x.len(),
        "auto refits mostly warm"
    );
}
