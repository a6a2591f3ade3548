//! The report of an evaluation, serialised exactly as `eval-json-v1.md`
//! specifies (field names, order and types).

use gazecal_engine::metrics::Scores;
use serde::Serialize;

/// The value of the report's `format` field.
pub const FORMAT: &str = "gazecal-eval";

/// The version of the report format.
pub const VERSION: u32 = 1;

/// One user's entry in a row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UserReport {
    /// The user's id.
    pub user: String,
    /// The recording the user was scored on.
    pub recording: String,
    /// `angErr`, degrees (`null`: no frame annotated with a target).
    pub ang_err_deg: Option<f64>,
    /// `angErrAll`, degrees (`null`: no frame with `truth.gaze`).
    pub ang_err_all_deg: Option<f64>,
    /// `vfoaAcc` (`null`: no annotated frame).
    pub vfoa_acc: Option<f64>,
    /// Annotated frames scored for VFOA.
    pub n_scored: u64,
    /// Calibration samples of the fit used (online: at the end).
    pub n_calib: usize,
    /// The model fitted (the choice of `auto`); `null` when uncalibrated.
    /// An addition to the spec, which readers may ignore.
    pub fitted_model: Option<&'static str>,
}

/// One row: a method and a model, averaged over users.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowReport {
    /// `baseline`, `oracle` or `prior`.
    pub method: &'static str,
    /// The model's snake_case name, `null` for the baseline.
    pub model: Option<&'static str>,
    /// Mean over users of `angErr`.
    pub ang_err_deg: Option<f64>,
    /// Mean over users of `angErrAll`.
    pub ang_err_all_deg: Option<f64>,
    /// Mean over users of `vfoaAcc`.
    pub vfoa_acc: Option<f64>,
    /// Every user.
    pub per_user: Vec<UserReport>,
}

impl RowReport {
    /// A row from its users' scores (averaged as the engine does).
    pub fn new(method: &'static str, model: Option<&'static str>, per_user: Vec<UserReport>) -> Self {
        let scores: Vec<Scores> = per_user
            .iter()
            .map(|u| Scores {
                ang_err_deg: u.ang_err_deg,
                ang_err_all_deg: u.ang_err_all_deg,
                vfoa_acc: u.vfoa_acc,
                n_scored: u.n_scored,
            })
            .collect();
        let mean = gazecal_engine::metrics::average_over_users(&scores);
        RowReport {
            method,
            model,
            ang_err_deg: mean.ang_err_deg,
            ang_err_all_deg: mean.ang_err_all_deg,
            vfoa_acc: mean.vfoa_acc,
            per_user,
        }
    }
}

/// The whole `gazecal eval --json` document.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Always [`FORMAT`].
    pub format: &'static str,
    /// Always [`VERSION`].
    pub version: u32,
    /// The scored recordings, as given.
    pub recordings: Vec<String>,
    /// `offline` or `online`.
    pub mode: &'static str,
    /// `N_min`.
    pub nmin: usize,
    /// `N_max`; `null` when unbounded and in offline mode.
    pub nmax: Option<usize>,
    /// The VFOA threshold, degrees.
    pub vfoa_threshold_deg: f64,
    /// The seed.
    pub seed: u64,
    /// Cross-session: the recording the fits were made on (an addition to
    /// the spec; absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibrate_on: Option<String>,
    /// Rows: baseline, oracle × models, prior × models.
    pub rows: Vec<RowReport>,
    /// Wall time of the evaluation, seconds.
    pub elapsed_s: f64,
    /// Things worth telling a person (written to stderr, not in the JSON).
    #[serde(skip)]
    pub warnings: Vec<String>,
    /// Wall time (seconds since the start) at the end of each phase (not in
    /// the JSON).
    #[serde(skip)]
    pub timings: Vec<(&'static str, f64)>,
}

impl EvalReport {
    /// The JSON document, pretty-printed.
    pub fn to_json(&self) -> String {
        // Serialising plain structs of strings and numbers cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }
}
