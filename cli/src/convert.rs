//! `gazecal convert`: idiap-txt files to one session recording.

use anyhow::Context;
use gazecal_recording::idiap::convert_idiap_files;
use std::path::PathBuf;

/// The input formats `convert` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum From {
    /// The published dataset's per-frame text files (spec/idiap-txt.md).
    IdiapTxt,
}

/// Options of `gazecal convert`.
#[derive(Debug, clap::Args)]
pub struct ConvertArgs {
    /// Input format.
    #[arg(long, value_enum, default_value = "idiap-txt")]
    from: From,
    /// Frame rate of the input (idiap-txt stores frame indices).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Input files (one subject each).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    /// Output session recording (.jsonl, or .jsonl.gz for gzip).
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs `gazecal convert`.
pub fn run(args: &ConvertArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.fps.is_finite() && args.fps > 0.0, "--fps must be positive");
    let From::IdiapTxt = args.from;
    let n = convert_idiap_files(&args.inputs, args.fps, &args.output).context("convert")?;
    eprintln!("{}: {n} records", args.output.display());
    Ok(())
}
