//! `gazecal eval` (the library behind it) on short simulated sessions: the
//! baselines lie in the simulator's documented ranges and calibration helps
//! where the paper says it does, offline, online and across sessions.

use gazecal_engine::metrics::{Annotation, UserScore};
use gazecal_eval::data::collect_recording;
use gazecal_eval::protocol::parse_choice;
use gazecal_eval::report::RowReport;
use gazecal_eval::score::ScoringTable;
use gazecal_eval::{evaluate, EvalConfig, Mode, NoProgress};
use gazecal_recording::RecordingWriter;
use gazecal_simulator::{header, simulate, Scenario};
use std::path::{Path, PathBuf};

fn simulated(dir: &Path, scenario: Scenario, seed: u64, duration: f64) -> PathBuf {
    let path = dir.join(format!("{}-{seed}.jsonl", scenario.name()));
    let mut w = RecordingWriter::create(&path).unwrap();
    w.write_header(&header(scenario, seed, Some(duration))).unwrap();
    simulate(scenario, seed, Some(duration), &mut |r| w.write(&r)).unwrap();
    w.finish().unwrap();
    path
}

fn config(models: &str) -> EvalConfig {
    EvalConfig {
        models: models.split(',').map(|m| parse_choice(m).unwrap()).collect(),
        ..EvalConfig::default()
    }
}

fn row<'a>(rows: &'a [RowReport], method: &str, model: Option<&str>) -> &'a RowReport {
    rows.iter()
        .find(|r| r.method == method && r.model == model)
        .unwrap_or_else(|| panic!("no row {method} {model:?}"))
}

fn err(r: &RowReport) -> f64 {
    r.ang_err_deg.unwrap()
}

fn acc(r: &RowReport) -> f64 {
    r.vfoa_acc.unwrap()
}

#[test]
fn meeting_offline_calibration_beats_the_baseline() {
    let dir = tempfile::tempdir().unwrap();
    let path = simulated(dir.path(), Scenario::Meeting4, 1, 120.0);
    let eval = evaluate(&[path], &config("cst,lin_head_gaze_reg,auto"), &NoProgress).unwrap();
    let rows = &eval.report.rows;
    let names: Vec<_> = rows.iter().map(|r| (r.method, r.model)).collect();
    assert_eq!(
        names,
        [
            ("baseline", None),
            ("oracle", Some("cst")),
            ("oracle", Some("lin_head_gaze_reg")),
            ("oracle", Some("auto")),
            ("prior", Some("cst")),
            ("prior", Some("lin_head_gaze_reg")),
            ("prior", Some("auto")),
        ]
    );
    let base = row(rows, "baseline", None);
    // Simulator README: meeting baselines 12–17° (means over seeds, 10 min);
    // one seed and 2 minutes spread a little more.
    assert!((11.0..18.0).contains(&err(base)), "baseline {}", err(base));
    assert!(rows.iter().all(|r| r.per_user.len() == 4));
    let cst = row(rows, "prior", Some("cst"));
    let lhg = row(rows, "prior", Some("lin_head_gaze_reg"));
    assert!(err(cst) < err(base) - 2.0, "cst {} vs {}", err(cst), err(base));
    assert!(err(lhg) < err(cst), "head-aware {} vs cst {}", err(lhg), err(cst));
    assert!(acc(lhg) > acc(base) + 0.2);
    let oracle = row(rows, "oracle", Some("lin_head_gaze_reg"));
    assert!(
        err(oracle) <= err(lhg) + 1.0,
        "oracle {} vs prior {}",
        err(oracle),
        err(lhg)
    );
    for u in &lhg.per_user {
        assert!(u.n_calib > 100 && u.n_scored > 1000, "{u:?}");
    }
}

#[test]
fn dyad_constant_offset_improves_vfoa() {
    let dir = tempfile::tempdir().unwrap();
    let path = simulated(dir.path(), Scenario::DyadInterview, 1, 120.0);
    let eval = evaluate(&[path], &config("cst,auto"), &NoProgress).unwrap();
    let rows = &eval.report.rows;
    let base = row(rows, "baseline", None);
    // Simulator README: dyads 7–11°.
    assert!((6.0..12.0).contains(&err(base)), "baseline {}", err(base));
    let cst = row(rows, "prior", Some("cst"));
    assert!(acc(cst) > acc(base), "vfoaAcc {} vs {}", acc(cst), acc(base));
    assert!(err(cst) < err(base));
    // One target: auto must settle on the offset.
    let auto = row(rows, "prior", Some("auto"));
    assert!(
        auto.per_user.iter().all(|u| u.fitted_model == Some("cst")),
        "{auto:?}"
    );
}

#[test]
fn same_seed_same_report() {
    let dir = tempfile::tempdir().unwrap();
    let path = simulated(dir.path(), Scenario::DyadDesk, 4, 60.0);
    let run = |seed| {
        let config = EvalConfig {
            seed,
            ..config("cst,lin_gaze_reg,auto")
        };
        let mut report = evaluate(std::slice::from_ref(&path), &config, &NoProgress)
            .unwrap()
            .report;
        report.elapsed_s = 0.0;
        report.timings.clear();
        report.to_json()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8), "the seed reaches the fits");
}

#[test]
fn online_calibration_improves_on_the_meeting() {
    let dir = tempfile::tempdir().unwrap();
    let path = simulated(dir.path(), Scenario::Meeting4, 2, 120.0);
    let config = EvalConfig {
        mode: Mode::Online,
        ..config("cst,lin_head_gaze_reg")
    };
    let eval = evaluate(&[path], &config, &NoProgress).unwrap();
    assert_eq!(eval.report.mode, "online");
    assert_eq!(eval.report.nmax, Some(1000));
    let rows = &eval.report.rows;
    let base = row(rows, "baseline", None);
    for (model, gain) in [("cst", 1.0), ("lin_head_gaze_reg", 2.0)] {
        let prior = row(rows, "prior", Some(model));
        assert!(
            err(prior) < err(base) - gain,
            "{model}: {} vs {}",
            err(prior),
            err(base)
        );
        assert!(prior.per_user.iter().all(|u| u.n_calib >= config.nmin));
    }
}

#[test]
fn cross_session_calibration_on_manipulation() {
    let dir = tempfile::tempdir().unwrap();
    let om = simulated(dir.path(), Scenario::ManipOm, 3, 120.0);
    let mt = simulated(dir.path(), Scenario::ManipMt, 3, 90.0);
    let config = EvalConfig {
        calibrate_on: Some(om.clone()),
        ..config("cst")
    };
    let eval = evaluate(std::slice::from_ref(&mt), &config, &NoProgress).unwrap();
    let report = &eval.report;
    assert_eq!(report.recordings, [mt.display().to_string()]);
    assert_eq!(
        report.calibrate_on.as_deref(),
        Some(om.display().to_string().as_str())
    );
    let rows = &report.rows;
    let base = row(rows, "baseline", None);
    // Simulator README: manipulation baselines 14–21° over seeds, 12–26° per seed.
    assert!((10.0..30.0).contains(&err(base)), "baseline {}", err(base));
    for method in ["oracle", "prior"] {
        let r = row(rows, method, Some("cst"));
        assert_eq!(r.per_user.len(), 1);
        assert_eq!(r.per_user[0].user, "p1");
        assert_eq!(r.per_user[0].recording, mt.display().to_string());
        assert!(r.per_user[0].n_calib > 50, "fitted on the OM session");
        assert!(err(r) < err(base) - 3.0, "{method}: {} vs {}", err(r), err(base));
    }
    // Online cross-session is refused with a clear message.
    let online = EvalConfig {
        mode: Mode::Online,
        ..config
    };
    assert!(evaluate(&[mt], &online, &NoProgress).is_err());
}

#[test]
fn fast_scoring_agrees_with_the_engine() {
    let dir = tempfile::tempdir().unwrap();
    let path = simulated(dir.path(), Scenario::Meeting4, 5, 30.0);
    let users = collect_recording(&path, 30.0, Default::default(), 0).unwrap();
    let threshold = 10f64.to_radians();
    for user in &users {
        let f = &user.frames;
        let shift = |i: usize| f.gaze[i] + gazecal_engine::angles(0.03, -0.02);
        let fast = ScoringTable::new(f, threshold).score_all(shift);
        let mut engine = UserScore::new();
        for i in 0..f.len() {
            let annotation: Annotation = f.annotation(i);
            engine.add(shift(i), f.blink[i], &annotation, f.views(i), threshold);
        }
        let slow = engine.scores();
        assert_eq!(fast.n_scored, slow.n_scored);
        let close = |a: Option<f64>, b: Option<f64>| (a.unwrap() - b.unwrap()).abs() < 1e-9;
        assert!(close(fast.ang_err_deg, slow.ang_err_deg));
        assert!(close(fast.ang_err_all_deg, slow.ang_err_all_deg));
        assert!(close(fast.vfoa_acc, slow.vfoa_acc));
    }
}
