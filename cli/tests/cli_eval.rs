//! The `gazecal` binary end to end: `eval --json` follows eval-json-v1 to
//! the letter, is deterministic, refuses bad input with one line naming
//! file, line and field; `simulate`, `convert` and `priors` work.
//!
//! These tests spawn the binary cargo built for this package's tests
//! (`CARGO_BIN_EXE_gazecal`).

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_gazecal");

fn gazecal(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("gazecal runs")
}

fn ok(args: &[&str]) -> String {
    let out = gazecal(args);
    assert!(
        out.status.success(),
        "gazecal {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8 output")
}

fn simulate(dir: &Path, scenario: &str, seed: u64, secs: u32, name: &str) -> String {
    let path = dir.join(name).display().to_string();
    let (seed, secs) = (seed.to_string(), secs.to_string());
    ok(&[
        "simulate",
        "--scenario",
        scenario,
        "--seed",
        &seed,
        "--duration",
        &secs,
        "-o",
        &path,
    ]);
    path
}

fn is_number_or_null(v: &Value) -> bool {
    v.is_number() || v.is_null()
}

/// Checks one `per_user` entry; returns its user id.
fn check_user(u: &Value) -> String {
    let u = u.as_object().expect("per_user entries are objects");
    for key in ["user", "recording"] {
        assert!(u[key].is_string(), "{key} is a string: {u:?}");
    }
    for key in ["ang_err_deg", "ang_err_all_deg", "vfoa_acc"] {
        assert!(is_number_or_null(&u[key]), "{key}: {u:?}");
    }
    for key in ["n_scored", "n_calib"] {
        assert!(u[key].is_u64(), "{key} is a non-negative integer: {u:?}");
    }
    let known = [
        "user",
        "recording",
        "ang_err_deg",
        "ang_err_all_deg",
        "vfoa_acc",
        "n_scored",
        "n_calib",
        "fitted_model",
    ];
    assert!(u.keys().all(|k| known.contains(&k.as_str())), "{:?}", u.keys());
    u["user"].as_str().unwrap_or_default().to_owned()
}

/// Checks the whole document against eval-json-v1.
fn check_document(doc: &Value, mode: &str, models: &[&str]) {
    let top = doc.as_object().expect("an object");
    let keys: Vec<&str> = top.keys().map(String::as_str).collect();
    let required = [
        "format",
        "version",
        "recordings",
        "mode",
        "nmin",
        "nmax",
        "vfoa_threshold_deg",
        "seed",
        "rows",
        "elapsed_s",
    ];
    for key in required {
        assert!(keys.contains(&key), "missing {key}");
    }
    assert!(
        keys.iter().all(|k| required.contains(k) || *k == "calibrate_on"),
        "{keys:?}"
    );
    assert_eq!(doc["format"], "gazecal-eval");
    assert_eq!(doc["version"], 1);
    assert!(doc["recordings"].as_array().unwrap().iter().all(Value::is_string));
    assert_eq!(doc["mode"], mode);
    assert!(doc["nmin"].is_u64());
    assert!(doc["nmax"].is_u64() || doc["nmax"].is_null());
    if mode == "offline" {
        assert!(doc["nmax"].is_null(), "nmax is null offline");
    }
    assert!(doc["vfoa_threshold_deg"].is_f64());
    assert!(doc["seed"].is_u64());
    assert!(doc["elapsed_s"].as_f64().unwrap() >= 0.0);
    let rows = doc["rows"].as_array().unwrap();
    let mut expected = vec![("baseline".to_owned(), Value::Null)];
    for method in ["oracle", "prior"] {
        expected.extend(models.iter().map(|m| (method.to_owned(), Value::from(*m))));
    }
    assert_eq!(rows.len(), expected.len());
    let mut users = None;
    for (row, (method, model)) in rows.iter().zip(&expected) {
        let r = row.as_object().unwrap();
        let mut keys: Vec<&str> = r.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "ang_err_all_deg",
                "ang_err_deg",
                "method",
                "model",
                "per_user",
                "vfoa_acc"
            ]
        );
        assert_eq!(&r["method"], method.as_str());
        assert_eq!(&r["model"], model);
        for key in ["ang_err_deg", "ang_err_all_deg", "vfoa_acc"] {
            assert!(is_number_or_null(&r[key]));
        }
        let ids: Vec<String> = r["per_user"].as_array().unwrap().iter().map(check_user).collect();
        assert!(!ids.is_empty());
        assert_eq!(
            users.get_or_insert_with(|| ids.clone()),
            &ids,
            "every row lists every user"
        );
    }
}

#[test]
fn eval_json_follows_the_spec() {
    let dir = tempfile::tempdir().unwrap();
    let rec = simulate(dir.path(), "dyad-interview", 3, 40, "dyad.jsonl.gz");
    let out = ok(&["eval", "--json", "--quiet", "--models", "cst,lin_gaze,auto", &rec]);
    let doc: Value = serde_json::from_str(&out).expect("stdout is exactly one JSON document");
    check_document(&doc, "offline", &["cst", "lin_gaze", "auto"]);
    assert_eq!(doc["recordings"][0], rec.as_str());
    assert_eq!(doc["rows"][0]["per_user"].as_array().unwrap().len(), 2);
    assert!(
        doc["rows"][0]["ang_err_all_deg"].is_f64(),
        "the simulator writes truth.gaze"
    );

    let out = ok(&[
        "eval", "--json", "--quiet", "--mode", "online", "--models", "cst", &rec,
    ]);
    let doc: Value = serde_json::from_str(&out).unwrap();
    check_document(&doc, "online", &["cst"]);
    assert_eq!(doc["nmax"], 1000);
    let out = ok(&[
        "eval", "--json", "--mode", "online", "--nmax", "inf", "--models", "cst", &rec,
    ]);
    assert!(serde_json::from_str::<Value>(&out).unwrap()["nmax"].is_null());

    // Default models: all five and auto; default output is a table.
    let table = ok(&["eval", "--quiet", &rec]);
    assert!(table.contains("baseline") && table.contains("lin_head_gaze_reg") && table.contains("auto"));
}

#[test]
fn same_seed_same_json() {
    let dir = tempfile::tempdir().unwrap();
    let rec = simulate(dir.path(), "meeting4", 2, 30, "m.jsonl");
    let run = |seed: &str| {
        let out = ok(&[
            "eval",
            "--json",
            "--quiet",
            "--seed",
            seed,
            "--models",
            "cst,lin_head_gaze,auto",
            &rec,
        ]);
        let mut doc: Value = serde_json::from_str(&out).unwrap();
        doc.as_object_mut().unwrap().remove("elapsed_s");
        doc
    };
    assert_eq!(run("5"), run("5"));
}

#[test]
fn prior_switch_splits_the_pooled_labels() {
    let dir = tempfile::tempdir().unwrap();
    let rec = simulate(dir.path(), "manip-om", 1, 90, "om.jsonl");
    let n_calib = |prior: &str| -> u64 {
        let out = ok(&[
            "eval", "--json", "--quiet", "--models", "cst", "--prior", prior, &rec,
        ]);
        let doc: Value = serde_json::from_str(&out).unwrap();
        let row = doc["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["method"] == "prior")
            .unwrap();
        row["per_user"][0]["n_calib"].as_u64().unwrap()
    };
    let (both, conversation, manipulation) =
        (n_calib("both"), n_calib("conversation"), n_calib("manipulation"));
    assert!(
        conversation > 0 && manipulation > 0,
        "OM has speech and grasp/release labels"
    );
    assert_eq!(
        both,
        conversation + manipulation,
        "pooling adds the two priors' labels"
    );
}

const HEADER: &str = r#"{"type":"header","format":"gaze-session","version":1}"#;
const TARGET: &str = r#"{"type":"target","t":1.0,"id":"p2","kind":"person","pos":[0.8,1.1,2.0]}"#;
const GAZE: &str = r#"{"type":"gaze","t":1.0,"user":"p1","eye":[0.0,1.1,0.0],"head_rot":[1.0,0.0,0.0,0.0],"gaze":[0.2,-0.05],"head":[0.3,0.1]}"#;

#[test]
fn malformed_input_fails_with_one_line_naming_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let truth_unknown = r#"{"type":"truth","t":1.0,"user":"p1","vfoa":"p9"}"#;
    let cases: [(String, u32, &str); 5] = [
        (
            GAZE.replace("[1.0,0.0,0.0,0.0]", "[1.2,0.0,0.0,0.0]"),
            3,
            "head_rot",
        ),
        (GAZE.replace(r#","head":[0.3,0.1]"#, ""), 3, "head"),
        (
            GAZE.replace(r#""gaze":[0.2,-0.05]"#, r#""gaze":[0.2]"#),
            3,
            "gaze",
        ),
        (GAZE.replace(r#""t":1.0"#, r#""t":0.5"#), 3, "t"),
        (format!("{GAZE}\n{truth_unknown}"), 4, "vfoa"),
    ];
    for (k, (bad, line, field)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{k}.jsonl"));
        std::fs::write(&path, format!("{HEADER}\n{TARGET}\n{bad}\n")).unwrap();
        let name = path.display().to_string();
        let out = gazecal(&["eval", "--json", &name]);
        assert!(!out.status.success(), "case {k} must fail");
        assert!(out.stdout.is_empty(), "no JSON on failure");
        let err = String::from_utf8_lossy(&out.stderr);
        let err = err.trim_end();
        assert_eq!(err.lines().count(), 1, "one line: {err:?}");
        assert!(err.contains(&format!("{name}:{line}:")), "line {line} in {err:?}");
        assert!(err.contains(&format!("`{field}`")), "field {field} in {err:?}");
    }
    let missing = dir.path().join("missing.jsonl").display().to_string();
    let out = gazecal(&["eval", &missing]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains(&missing));
}

/// A small idiap-txt file: a subject facing a speaker (`alice`, who speaks
/// in the first half) and a cup, with a grasp at frame 120.
fn idiap_file(bad_line: bool) -> String {
    let mut text = String::from("# id,frameIndex,eye,gaze,head,pose,speaking,action,vfoa,targets...\n");
    for k in 0..240u32 {
        let looks_at_alice = k < 100;
        let (gx, gy) = if looks_at_alice {
            (0.35, 0.05)
        } else {
            (0.2, -0.45)
        };
        let speaks = if k < 120 { 1 } else { 0 };
        let action = if k == 120 { "grasp:cup" } else { "none:none" };
        let vfoa = if looks_at_alice { "alice" } else { "cup" };
        let speed = if bad_line && k == 57 { "x" } else { "0.1" };
        text.push_str(&format!(
            "s1,{k},0,0,0,{gx},{gy},1,nan,nan,nan,0,{speed},0.2,0,{action},{vfoa},alice,0.5,0.0,2.0,{speaks},cup,0.3,-0.4,1.0,0\n"
        ));
    }
    text
}

#[test]
fn convert_and_read_idiap_txt() {
    let dir = tempfile::tempdir().unwrap();
    let txt = dir.path().join("s1.txt");
    std::fs::write(&txt, idiap_file(false)).unwrap();
    let txt = txt.display().to_string();
    let out = dir.path().join("s1.jsonl").display().to_string();
    ok(&["convert", "--from", "idiap-txt", "--fps", "30", &txt, "-o", &out]);
    let direct: Value =
        serde_json::from_str(&ok(&["eval", "--json", "--quiet", "--models", "cst", &txt])).unwrap();
    let converted: Value =
        serde_json::from_str(&ok(&["eval", "--json", "--quiet", "--models", "cst", &out])).unwrap();
    check_document(&direct, "offline", &["cst"]);
    assert_eq!(direct["rows"][0]["per_user"][0]["user"], "s1");
    assert_eq!(
        direct["rows"][2]["ang_err_deg"], converted["rows"][2]["ang_err_deg"],
        "reading .txt directly is converting it"
    );
    assert!(direct["rows"][2]["per_user"][0]["n_calib"].as_u64().unwrap() > 10);

    let bad = dir.path().join("bad.txt");
    std::fs::write(&bad, idiap_file(true)).unwrap();
    let bad = bad.display().to_string();
    let out = gazecal(&["eval", &bad]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("{bad}:59")),
        "line 59 (comment + frame 57): {err}"
    );
}

#[test]
fn priors_reports_precision_and_kept_share() {
    let dir = tempfile::tempdir().unwrap();
    let rec = simulate(dir.path(), "manip-om", 1, 60, "om.jsonl");
    let doc: Value = serde_json::from_str(&ok(&["priors", "--json", &rec])).unwrap();
    let rows = doc["rows"].as_array().expect("rows");
    assert!(!rows.is_empty());
    for r in rows {
        assert!(r["prior"].is_string() && r["constraint"].is_string());
        let kept = r["kept"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&kept));
        assert!(r["precision"].is_f64() || r["precision"].is_null());
    }
    let manip = rows
        .iter()
        .find(|r| r["prior"] == "manipulation" && r["constraint"] == "none")
        .unwrap();
    assert!(manip["precision"].as_f64().unwrap() > 0.7, "{manip}");
    assert!(!ok(&["priors", &rec]).is_empty());
}
