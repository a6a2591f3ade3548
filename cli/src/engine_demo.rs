//! `gazecal demo --engine`: the engine in process on simulated users with known estimator error.

use anyhow::Context;
use gazecal_engine::metrics::{Annotation, UserScore};
use gazecal_engine::offline::calibrate_offline;
use gazecal_engine::synth::{scene, scene_samples, SceneFrame, SceneSpec};
use gazecal_engine::vfoa::DEFAULT_VFOA_THRESHOLD;
use gazecal_engine::{
    angles, seeded_rng, AutoConfig, ModelChoice, ModelKind, OnlineCalibrator, OnlineConfig, Params,
    RobustConfig, TargetId, TargetView, Vfoa,
};
use nalgebra::{Matrix2, Vector2};
use std::time::Instant;

/// Options of `gazecal demo --engine`.
#[derive(Debug)]
pub struct EngineArgs {
    /// Seed of the simulation and of the fits; same seed, same output.
    pub seed: u64,
    /// Minutes of 30 Hz frames simulated per user.
    pub minutes: f64,
}

struct User {
    name: &'static str,
    frames: Vec<SceneFrame>,
    targets: usize,
}

fn users(args: &EngineArgs) -> Vec<User> {
    let d = |x: f64| x.to_radians();
    let frames = (args.minutes.max(0.1) * 60.0 * 30.0) as usize;
    let error = Params {
        a: Matrix2::new(0.8, 0.05, 0.0, 1.15),
        b: Matrix2::new(0.15, 0.0, 0.0, 0.1),
        c: Vector2::new(d(5.0), d(-4.0)),
    };
    let meeting = SceneSpec {
        targets: vec![
            angles(d(-45.0), d(-5.0)),
            angles(d(0.0), d(-8.0)),
            angles(d(40.0), d(-3.0)),
        ],
        frames,
        params: error,
        aversion: 0.2,
        head_follow: 0.5,
        noise: d(2.0),
        label_precision: 0.7,
        labelled: 0.4,
    };
    let dyad = SceneSpec {
        targets: vec![angles(d(5.0), d(-2.0))],
        aversion: 0.45,
        ..meeting.clone()
    };
    let mut rng = seeded_rng(args.seed);
    vec![
        User {
            name: "meeting",
            frames: scene(&meeting, &mut rng),
            targets: 3,
        },
        User {
            name: "dyad",
            frames: scene(&dyad, &mut rng),
            targets: 1,
        },
    ]
}

fn score(user: &User, correct: impl Fn(usize, &SceneFrame) -> Option<gazecal_engine::Angles>) -> (f64, f64) {
    let mut score = UserScore::new();
    for (k, f) in user.frames.iter().enumerate() {
        let targets: Vec<TargetView> = (0..user.targets)
            .map(|j| TargetView {
                id: TargetId(j as u32),
                direction: f.target_dirs[j],
            })
            .collect();
        let annotation = Annotation {
            vfoa: Some(
                f.target
                    .map_or(Vfoa::Aversion, |j| Vfoa::Target(TargetId(j as u32))),
            ),
            gaze: None,
        };
        let gaze = correct(k, f).unwrap_or(f.gaze);
        score.add(gaze, false, &annotation, &targets, DEFAULT_VFOA_THRESHOLD);
    }
    let s = score.scores();
    (s.ang_err_deg.unwrap_or(f64::NAN), s.vfoa_acc.unwrap_or(f64::NAN))
}

/// Runs the demo and prints its table.
pub fn run(args: &EngineArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let robust = RobustConfig::default();
    let auto = AutoConfig::default();
    let choices: Vec<ModelChoice> = ModelKind::ALL
        .into_iter()
        .map(ModelChoice::Fixed)
        .chain([ModelChoice::Auto])
        .collect();
    println!(
        "{:<10} {:<8} {:<24} {:>9} {:>9}",
        "user", "mode", "model", "angErr°", "vfoaAcc"
    );
    for user in users(args) {
        let (err, acc) = score(&user, |_, _| None);
        println!(
            "{:<10} {:<8} {:<24} {:>9.2} {:>9.3}",
            user.name, "-", "baseline", err, acc
        );
        let set = scene_samples(&user.frames);
        for choice in &choices {
            let calibration = calibrate_offline(&set, *choice, &robust, &auto, &mut seeded_rng(args.seed))
                .with_context(|| format!("offline calibration of {}", user.name))?;
            let (err, acc) = score(&user, |_, f| Some(calibration.fit.params.apply(f.gaze, f.head)));
            let name = match choice {
                ModelChoice::Fixed(m) => m.name().to_string(),
                ModelChoice::Auto => format!("auto→{}", calibration.fit.model),
            };
            println!(
                "{:<10} {:<8} {:<24} {:>9.2} {:>9.3}",
                user.name, "offline", name, err, acc
            );
        }
        // Online: correct each frame with what was fitted before it, then learn from it.
        let mut online = OnlineCalibrator::new(OnlineConfig::default(), seeded_rng(args.seed));
        let mut corrected = Vec::with_capacity(user.frames.len());
        for (k, f) in user.frames.iter().enumerate() {
            let now = k as f64 / 30.0;
            let _ = online.refit_if_due(now);
            corrected.push(online.correct(f.gaze, f.head));
            if let Some(j) = f.label {
                let _ = online.add_sample(gazecal_engine::Sample {
                    gaze: f.gaze,
                    head: f.head,
                    target: f.target_dirs[j],
                    label: TargetId(j as u32),
                });
            }
        }
        let (err, acc) = score(&user, |k, _| corrected[k]);
        let model = online
            .current()
            .map_or("none".to_string(), |f| format!("auto→{}", f.model));
        println!(
            "{:<10} {:<8} {:<24} {:>9.2} {:>9.3}",
            user.name, "online", model, err, acc
        );
    }
    eprintln!("done in {:.2} s", started.elapsed().as_secs_f64());
    Ok(())
}
