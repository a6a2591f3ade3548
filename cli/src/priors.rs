//! `gazecal priors`: labelling statistics of the attention priors.

use anyhow::Context;
use gazecal_eval::labelstats::{default_variants, prior_statistics, render};
use std::io::Write;
use std::path::PathBuf;

/// Options of `gazecal priors`.
#[derive(Debug, clap::Args)]
pub struct PriorsArgs {
    /// Session recordings or idiap-txt files (pooled).
    #[arg(required = true)]
    recordings: Vec<PathBuf>,
    /// Print one JSON document on stdout.
    #[arg(long)]
    json: bool,
    /// Frame rate of idiap-txt inputs.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
}

/// Runs `gazecal priors`.
pub fn run(args: &PriorsArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.fps.is_finite() && args.fps > 0.0, "--fps must be positive");
    let report = prior_statistics(&args.recordings, args.fps, &default_variants())?;
    let text = if args.json {
        let mut s = serde_json::to_string_pretty(&report).context("serialising the statistics")?;
        s.push('\n');
        s
    } else {
        render(&report)
    };
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(text.as_bytes()).context("writing to stdout")?;
    stdout.flush().context("writing to stdout")
}
