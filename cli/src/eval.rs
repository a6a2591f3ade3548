//! `gazecal eval`: options → [`EvalConfig`], then the report on stdout.

use crate::bar::Bar;
use anyhow::Context;
use gazecal_engine::constraint::PhysicalConstraint;
use gazecal_engine::{ModelChoice, RefitPolicy, ResidualNorm};
use gazecal_eval::protocol::{all_choices, parse_choice};
use gazecal_eval::{evaluate, EvalConfig, Mode};
use std::io::Write;
use std::path::PathBuf;

/// `--residual`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Residual {
    /// One median of the joint ‖r‖² (the paper's Eq. 14).
    Joint,
    /// Yaw and pitch each with their own LMedS (the authors' code).
    PerAxis,
}

/// Options of `gazecal eval` (spec/eval-json-v1.md, plus extras).
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Session recordings (.jsonl, .jsonl.gz) or idiap-txt files (.txt);
    /// several are pooled, every user of every recording counting once.
    #[arg(required = true)]
    recordings: Vec<PathBuf>,
    /// offline (one fit on the whole session) or online.
    #[arg(long, default_value = "offline")]
    mode: Mode,
    /// Online: samples before the first correction.
    #[arg(long, default_value_t = 10)]
    nmin: usize,
    /// Online: sample-set capacity, a number or `inf`.
    #[arg(long, default_value = "1000", value_parser = parse_nmax)]
    nmax: Nmax,
    /// Comma list of cst, lin_gaze, lin_gaze_reg, lin_head_gaze,
    /// lin_head_gaze_reg, auto; default all of them.
    #[arg(long, value_delimiter = ',', value_parser = parse_choice)]
    models: Option<Vec<ModelChoice>>,
    /// Cross-session: fit on this recording, score on the others (users
    /// matched by id; offline only).
    #[arg(long, value_name = "RECORDING")]
    calibrate_on: Option<PathBuf>,
    /// VFOA threshold τ in degrees.
    #[arg(long, default_value_t = 10.0, value_name = "DEG")]
    vfoa_threshold: f64,
    /// Seed of every random choice; same seed, same input → same output.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print exactly one JSON document on stdout.
    #[arg(long)]
    json: bool,
    /// Also list every user of every row in the table.
    #[arg(long)]
    per_user: bool,
    /// LMedS residual: joint (Eq. 14) or per-axis.
    #[arg(long, value_enum, default_value = "joint")]
    residual: Residual,
    /// Ridge precision λ of the Reg models (angles in radians; default ≈ 3.05).
    #[arg(long)]
    lambda: Option<f64>,
    /// LMedS iterations (default 500).
    #[arg(long)]
    iterations: Option<u32>,
    /// Online: refit after this many new samples (with either refit option
    /// given, the policy is exactly what they say; default: the engine's,
    /// every 30 samples or 1 s).
    #[arg(long, value_name = "N")]
    refit_every_samples: Option<u32>,
    /// Online: refit when this many seconds of session time have passed.
    #[arg(long, value_name = "SECS")]
    refit_every_seconds: Option<f64>,
    /// Online: make every refit a full LMedS search, as in the paper (by
    /// default a refit starts from the previous fit and tries fewer random
    /// proposals while that fit still explains the set; see the engine's
    /// `online` module).
    #[arg(long)]
    cold_refits: bool,
    /// Gaze-cue constraint: keep weak labels within DEG of the raw gaze.
    #[arg(long, value_name = "DEG")]
    gaze_cue: Option<f64>,
    /// Physical constraint bound in degrees on both axes, or `off` (default 30).
    #[arg(long, value_name = "DEG|off")]
    physical: Option<String>,
    /// Which task priors make the weak labels: both pooled (default), or only
    /// the conversation or only the manipulation prior (the paper's OM prior).
    #[arg(long, value_enum, default_value_t = PriorChoice::Both)]
    prior: PriorChoice,
    /// Frame rate of idiap-txt inputs.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Write SVG figures (error over time, calibration residuals) per user here.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Print the wall time of each phase on stderr.
    #[arg(long)]
    timings: bool,
}

/// A parsed `--nmax`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Nmax(Option<usize>);

fn parse_nmax(s: &str) -> Result<Nmax, String> {
    match s {
        "inf" | "∞" | "none" => Ok(Nmax(None)),
        n => n
            .parse::<usize>()
            .ok()
            .filter(|n| *n > 0)
            .map(|n| Nmax(Some(n)))
            .ok_or_else(|| format!("`{n}` is not a positive integer or inf")),
    }
}

fn degrees(name: &str, value: f64) -> anyhow::Result<f64> {
    anyhow::ensure!(
        value.is_finite() && value > 0.0,
        "{name} must be a positive number of degrees"
    );
    Ok(value.to_radians())
}

/// The evaluation configuration the options describe.
pub fn config(args: &EvalArgs) -> anyhow::Result<EvalConfig> {
    let mut config = EvalConfig {
        mode: args.mode,
        models: args.models.clone().unwrap_or_else(all_choices),
        vfoa_threshold_deg: args.vfoa_threshold,
        seed: args.seed,
        nmin: args.nmin,
        nmax: args.nmax.0,
        fps: args.fps,
        calibrate_on: args.calibrate_on.clone(),
        ..EvalConfig::default()
    };
    config.robust.residual = match args.residual {
        Residual::Joint => ResidualNorm::Joint,
        Residual::PerAxis => ResidualNorm::PerAxis,
    };
    if let Some(lambda) = args.lambda {
        anyhow::ensure!(
            lambda.is_finite() && lambda >= 0.0,
            "--lambda must be non-negative"
        );
        config.robust.lambda = lambda;
    }
    if let Some(iterations) = args.iterations {
        anyhow::ensure!(iterations > 0, "--iterations must be at least 1");
        config.robust.iterations = iterations;
    }
    config.warm.enabled = !args.cold_refits;
    if args.refit_every_samples.is_some() || args.refit_every_seconds.is_some() {
        if let Some(s) = args.refit_every_seconds {
            anyhow::ensure!(
                s.is_finite() && s >= 0.0,
                "--refit-every-seconds must be non-negative"
            );
        }
        config.refit = RefitPolicy {
            every_samples: args.refit_every_samples,
            every_seconds: args.refit_every_seconds,
        };
    }
    (config.labels.conversation, config.labels.manipulation) = match args.prior {
        PriorChoice::Both => (true, true),
        PriorChoice::Conversation => (true, false),
        PriorChoice::Manipulation => (false, true),
    };
    if let Some(cue) = args.gaze_cue {
        config.labels.constraints.gaze_cue = Some(degrees("--gaze-cue", cue)?);
    }
    if let Some(physical) = &args.physical {
        config.labels.constraints.physical = match physical.as_str() {
            "off" | "none" => None,
            deg => {
                let value: f64 = deg
                    .parse()
                    .with_context(|| format!("--physical: `{deg}` is neither a number of degrees nor off"))?;
                let bound = degrees("--physical", value)?;
                Some(PhysicalConstraint::symmetric(bound, bound))
            }
        };
    }
    Ok(config)
}

/// The task priors of `--prior`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum PriorChoice {
    /// Conversation and manipulation labels pooled.
    Both,
    /// Only the conversation prior (Eq. 7).
    Conversation,
    /// Only the manipulation prior (Eq. 8).
    Manipulation,
}

/// Runs `gazecal eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let config = config(args)?;
    let bar = Bar::new(!args.quiet);
    let evaluation = evaluate(&args.recordings, &config, &bar)?;
    for warning in &evaluation.report.warnings {
        eprintln!("gazecal: warning: {warning}");
    }
    if args.timings {
        for (phase, t) in &evaluation.report.timings {
            eprintln!("gazecal: {phase} done at {t:.3} s");
        }
    }
    if let Some(dir) = &args.plot {
        let written = gazecal_eval::plot::write_plots(dir, &evaluation, &config)?;
        eprintln!("{} figures written to {}", written, dir.display());
    }
    let text = if args.json {
        let mut json = evaluation.report.to_json();
        json.push('\n');
        json
    } else {
        gazecal_eval::table::render(&evaluation.report, args.per_user)
    };
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(text.as_bytes()).context("writing to stdout")?;
    stdout.flush().context("writing to stdout")?;
    Ok(())
}
