//! The automatic model choice (engine/src/auto.rs) on synthetic users whose
//! estimator error is known: one target → the constant offset; targets spread
//! around the user with a head-dependent error → a gaze-linear or head-aware
//! model that beats the offset against the true gaze. Errors are measured
//! here, with `angular_distance`, on every frame where the user looks at a
//! target.

use gazecal_engine::auto::ChoiceReason;
use gazecal_engine::geometry::angular_distance;
use gazecal_engine::model::ModelKind;
use gazecal_engine::synth::{scene, scene_samples, typical_params, SceneFrame, SceneSpec};
use gazecal_engine::{
    angles, choose_and_fit, fit_robust, seeded_rng, AutoConfig, FitScratch, Params, RobustConfig,
};
use nalgebra::{Matrix2, Vector2};

fn deg(x: f64) -> f64 {
    x.to_radians()
}

/// Mean angular error (degrees) of `params` against the truth, over frames
/// whose true focus is a target.
fn error_deg(frames: &[SceneFrame], params: &Params) -> f64 {
    let (sum, count) = frames
        .iter()
        .filter(|f| f.target.is_some())
        .fold((0.0, 0usize), |(s, c), f| {
            (s + angular_distance(params.apply(f.gaze, f.head), f.truth), c + 1)
        });
    assert!(count > 100, "too few target frames: {count}");
    (sum / count as f64).to_degrees()
}

/// A dyad: one person in front, a constant-offset-plus-gain estimator error.
fn dyad_spec() -> SceneSpec {
    SceneSpec {
        targets: vec![angles(deg(3.0), deg(-2.0))],
        frames: 2400,
        params: Params {
            a: Matrix2::new(0.95, 0.0, 0.0, 1.05),
            b: Matrix2::zeros(),
            c: Vector2::new(deg(5.0), deg(-3.0)),
        },
        aversion: 0.45,
        head_follow: 0.5,
        noise: deg(0.5),
        label_precision: 0.85,
        labelled: 0.4,
    }
}

/// An estimator error with gains, cross-talk, a head-pose term and an offset.
/// With the head following half the gaze, the head term adds to the gain
/// error here (with `typical_params` they nearly cancel, leaving little for a
/// linear model to gain).
fn meeting_params() -> Params {
    let typical = typical_params();
    Params {
        a: Matrix2::new(0.88, 0.04, -0.03, 1.08),
        b: Matrix2::new(-0.12, 0.03, 0.02, 0.1),
        c: typical.c,
    }
}

/// A meeting: three people spread over ±40° of yaw (and a little pitch), an
/// estimator error with gains, cross-talk, a head-pose term and an offset.
fn meeting_spec() -> SceneSpec {
    SceneSpec {
        targets: vec![
            angles(deg(-40.0), deg(-4.0)),
            angles(deg(0.0), deg(6.0)),
            angles(deg(40.0), deg(-8.0)),
        ],
        frames: 2400,
        params: meeting_params(),
        aversion: 0.2,
        head_follow: 0.5,
        noise: deg(0.5),
        label_precision: 0.85,
        labelled: 0.4,
    }
}

struct Outcome {
    auto_model: ModelKind,
    reason: ChoiceReason,
    auto_err: f64,
    cst_err: f64,
    raw_err: f64,
}

fn run(spec: &SceneSpec, seed: u64) -> Outcome {
    let mut rng = seeded_rng(seed);
    let frames = scene(spec, &mut rng);
    let set = scene_samples(&frames);
    assert!(set.len() > 500, "set of {}", set.len());
    let robust = RobustConfig::default();
    let mut scratch = FitScratch::new();
    let auto = choose_and_fit(&set, &AutoConfig::default(), &robust, &mut rng, &mut scratch).unwrap();
    let cst = fit_robust(&set, ModelKind::Cst, &robust, &mut rng, &mut scratch).unwrap();
    assert!(auto.fit.params.is_finite() && cst.params.is_finite());
    assert_eq!(auto.fit.n_samples, set.len());
    Outcome {
        auto_model: auto.fit.model,
        reason: auto.reason,
        auto_err: error_deg(&frames, &auto.fit.params),
        cst_err: error_deg(&frames, &cst.params),
        raw_err: error_deg(&frames, &Params::identity()),
    }
}

#[test]
fn a_dyad_gets_the_constant_offset() {
    let o = run(&dyad_spec(), 1);
    assert_eq!(o.auto_model, ModelKind::Cst);
    assert_eq!(o.reason, ChoiceReason::SingleTarget);
    // And the offset does help: the raw error is dominated by the ≈5.8° offset.
    assert!(o.raw_err > 4.0, "raw {:.2}°", o.raw_err);
    assert!(
        o.cst_err < 0.5 * o.raw_err,
        "cst {:.2}° vs raw {:.2}°",
        o.cst_err,
        o.raw_err
    );
}

#[test]
fn a_dyad_has_one_target_and_skips_the_held_out_test() {
    let mut rng = seeded_rng(2);
    let frames = scene(&dyad_spec(), &mut rng);
    let set = scene_samples(&frames);
    let auto = choose_and_fit(
        &set,
        &AutoConfig::default(),
        &RobustConfig::default(),
        &mut rng,
        &mut FitScratch::new(),
    )
    .unwrap();
    assert_eq!(auto.targets, 1);
    assert_eq!(auto.held_out, None);
}

#[test]
fn a_meeting_gets_a_linear_model_that_beats_the_offset() {
    let o = run(&meeting_spec(), 3);
    assert!(
        matches!(o.auto_model, ModelKind::LinGazeReg | ModelKind::LinHeadGazeReg),
        "chose {} ({:?})",
        o.auto_model,
        o.reason
    );
    assert_eq!(o.reason, ChoiceReason::HeldOut);
    assert!(
        o.auto_err < o.cst_err,
        "{}: {:.2}° vs cst {:.2}° (raw {:.2}°)",
        o.auto_model,
        o.auto_err,
        o.cst_err,
        o.raw_err
    );
    // Clearly better: the gain and head errors are a sizeable share of the total.
    assert!(
        o.auto_err < 0.8 * o.cst_err,
        "{}: {:.2}° vs cst {:.2}°",
        o.auto_model,
        o.auto_err,
        o.cst_err
    );
    assert!(o.cst_err < o.raw_err);
}

#[test]
fn a_meeting_reports_its_variety() {
    let mut rng = seeded_rng(4);
    let frames = scene(&meeting_spec(), &mut rng);
    let set = scene_samples(&frames);
    let auto = choose_and_fit(
        &set,
        &AutoConfig::default(),
        &RobustConfig::default(),
        &mut rng,
        &mut FitScratch::new(),
    )
    .unwrap();
    assert_eq!(auto.targets, 3);
    // Targets at −40°, 0°, +40° seen with the head half-way: ≈ ±20° in the HCS,
    // a weighted standard deviation well above the 3° threshold.
    assert!(auto.spread > deg(10.0), "spread {:.1}°", auto.spread.to_degrees());
    let scores = auto.held_out.expect("held-out test ran");
    assert!(scores.iter().all(|s| s.is_finite() && *s >= 0.0));
    // The linear candidates explain held-out labels better than the offset.
    assert!(scores[1] < scores[0] && scores[2] < scores[0], "{scores:?}");
}

#[test]
fn auto_is_never_clearly_worse_than_cst() {
    for seed in 10..14 {
        // A meeting whose estimator error is a pure offset: nothing for a linear
        // model to gain, so choosing one must not cost accuracy either.
        let offset_only = SceneSpec {
            params: Params {
                c: meeting_params().c,
                ..Params::identity()
            },
            ..meeting_spec()
        };
        let kinds = [
            ("dyad", dyad_spec()),
            ("meeting", meeting_spec()),
            ("offset-only meeting", offset_only),
        ];
        for (kind, spec) in kinds {
            let spec = SceneSpec { frames: 1500, ..spec };
            let o = run(&spec, seed);
            eprintln!(
                "{kind} seed {seed}: {} {:?} auto {:.2}° cst {:.2}° raw {:.2}°",
                o.auto_model, o.reason, o.auto_err, o.cst_err, o.raw_err
            );
            assert!(
                o.auto_err <= o.cst_err + 0.3,
                "{kind}, seed {seed}: auto ({}) {:.2}° vs cst {:.2}°",
                o.auto_model,
                o.auto_err,
                o.cst_err
            );
        }
    }
}
