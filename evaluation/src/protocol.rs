//! What an evaluation computes: its options, its rows (baseline, oracle ×
//! models, prior × models) and the seed of every (user, row) fit.

use gazecal_engine::prior::LabelConfig;
use gazecal_engine::{AutoConfig, ModelChoice, ModelKind, RefitPolicy, RobustConfig, WarmConfig};
use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

/// Offline (one fit on the whole session) or online (bounded set, refits as
/// the session goes on).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Collect the whole session's set, fit once, correct every frame.
    #[default]
    Offline,
    /// Correct each frame with the parameters fitted on earlier labels.
    Online,
}

impl Mode {
    /// `offline` or `online`.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Offline => "offline",
            Mode::Online => "online",
        }
    }
}

impl FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "offline" => Ok(Mode::Offline),
            "online" => Ok(Mode::Online),
            _ => Err(format!("unknown mode `{s}` (expected offline or online)")),
        }
    }
}

/// Where a row's calibration samples come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// No calibration.
    Baseline,
    /// Supervised: the annotated targets (an upper bound).
    Oracle,
    /// Unsupervised: the weak labels of the attention priors.
    Prior,
}

impl Method {
    /// `baseline`, `oracle` or `prior`.
    pub fn name(self) -> &'static str {
        match self {
            Method::Baseline => "baseline",
            Method::Oracle => "oracle",
            Method::Prior => "prior",
        }
    }
}

/// The snake_case name of a model choice (`auto` for the automatic one).
pub fn choice_name(choice: ModelChoice) -> &'static str {
    match choice {
        ModelChoice::Fixed(m) => m.name(),
        ModelChoice::Auto => "auto",
    }
}

/// Parses a model name of `--models` (`auto` included).
pub fn parse_choice(s: &str) -> Result<ModelChoice, String> {
    match s.trim() {
        "auto" => Ok(ModelChoice::Auto),
        other => other
            .parse::<ModelKind>()
            .map(ModelChoice::Fixed)
            .map_err(|e| format!("{e} or auto")),
    }
}

/// Every model and then `auto`: the default of `--models`.
pub fn all_choices() -> Vec<ModelChoice> {
    let mut all: Vec<ModelChoice> = ModelKind::ALL.into_iter().map(ModelChoice::Fixed).collect();
    all.push(ModelChoice::Auto);
    all
}

/// One row of the report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Row {
    /// Where the samples come from.
    pub method: Method,
    /// The model (`None` for the baseline).
    pub model: Option<ModelChoice>,
}

impl Row {
    /// A stable code of the row, independent of which other rows are
    /// evaluated, for seeding.
    fn code(&self) -> u64 {
        let model = match self.model {
            None => 0,
            Some(ModelChoice::Fixed(m)) => {
                1 + ModelKind::ALL.iter().position(|k| *k == m).unwrap_or(0) as u64
            }
            Some(ModelChoice::Auto) => 15,
        };
        let method = match self.method {
            Method::Baseline => 0,
            Method::Oracle => 1,
            Method::Prior => 2,
        };
        method * 16 + model
    }
}

impl fmt::Display for Row {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.model {
            None => f.write_str(self.method.name()),
            Some(m) => write!(f, "{} {}", self.method.name(), choice_name(m)),
        }
    }
}

/// The rows in report order: baseline, oracle × `models`, prior × `models`.
pub fn rows(models: &[ModelChoice]) -> Vec<Row> {
    let mut rows = vec![Row {
        method: Method::Baseline,
        model: None,
    }];
    for method in [Method::Oracle, Method::Prior] {
        rows.extend(models.iter().map(|m| Row {
            method,
            model: Some(*m),
        }));
    }
    rows
}

/// SplitMix64's finaliser: a well-mixed 64-bit hash step.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of the generator of one (user, row) fit: a hash of the
/// evaluation seed, the recording's position among the inputs, the user's
/// position in it and the row, so that results depend neither on thread
/// scheduling nor on which other rows or users are evaluated.
pub fn task_seed(seed: u64, recording_index: usize, user_index: usize, row: &Row) -> u64 {
    let mut h = mix(seed);
    for part in [recording_index as u64, user_index as u64, row.code()] {
        h = mix(h ^ part);
    }
    h
}

/// Every option of an evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalConfig {
    /// Offline or online.
    pub mode: Mode,
    /// Models evaluated (each with oracle and prior samples).
    pub models: Vec<ModelChoice>,
    /// VFOA threshold τ, degrees.
    pub vfoa_threshold_deg: f64,
    /// Seed of every random choice.
    pub seed: u64,
    /// How weak labels are made (priors, constraints).
    pub labels: LabelConfig,
    /// The robust fit.
    pub robust: RobustConfig,
    /// The automatic model choice.
    pub auto: AutoConfig,
    /// Online: samples before the first correction.
    pub nmin: usize,
    /// Online: set capacity (`None`: unbounded).
    pub nmax: Option<usize>,
    /// Online: when to refit.
    pub refit: RefitPolicy,
    /// Online: warm refits from the previous fit (the engine's default; off:
    /// every refit is a full search).
    pub warm: WarmConfig,
    /// Frame rate of idiap-txt inputs.
    pub fps: f64,
    /// Cross-session: fit on this recording, score on the inputs.
    pub calibrate_on: Option<PathBuf>,
}

impl Default for EvalConfig {
    /// The spec's defaults: offline, every model, τ = 10°, seed 0, the
    /// engine's label, fit and refit defaults, N_min 10, N_max 1000, 30 fps.
    fn default() -> Self {
        EvalConfig {
            mode: Mode::Offline,
            models: all_choices(),
            vfoa_threshold_deg: 10.0,
            seed: 0,
            labels: LabelConfig::default(),
            robust: RobustConfig::default(),
            auto: AutoConfig::default(),
            nmin: 10,
            nmax: Some(1000),
            refit: RefitPolicy::default(),
            warm: WarmConfig::default(),
            fps: 30.0,
            calibrate_on: None,
        }
    }
}
