//! `gazecal`: the command line of the gazecal project.

mod bar;
mod convert;
mod demo;
mod eval;
mod priors;
mod simulate;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Online, session-free calibration of remote gaze estimators from
/// conversation and manipulation attention priors.
#[derive(Debug, Parser)]
#[command(name = "gazecal", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Calibrate simulated users with every model and print what it gains.
    ///
    /// Generates a four-person-meeting user (three targets spread around
    /// them) and a dyad user (a single target), with a known estimator error
    /// and weak labels that are right only part of the time, then calibrates
    /// each offline and online with every model and the automatic choice,
    /// and prints the angular error and VFOA accuracy against the truth.
    Demo(demo::DemoArgs),
    /// Score calibration on session recordings (spec/eval-json-v1.md).
    ///
    /// Rows: the uncalibrated baseline, then every model fitted on the
    /// annotated targets (oracle) and on the weak labels of the attention
    /// priors (prior). A table by default; `--json` prints one JSON document
    /// on stdout. Reads .jsonl / .jsonl.gz session recordings and idiap-txt
    /// (.txt) files.
    Eval(eval::EvalArgs),
    /// Write a simulated session recording (gzip when FILE ends in .gz).
    Simulate(simulate::SimulateArgs),
    /// Convert idiap-txt files (one subject each) into one session recording.
    Convert(convert::ConvertArgs),
    /// Labelling statistics of the priors (paper Fig. 7–8): precision of the
    /// weak labels against the annotation and the share of frames kept,
    /// with and without the physical and gaze-cue constraints.
    Priors(priors::PriorsArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let outcome = match Cli::parse().command {
        Command::Demo(args) => demo::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Convert(args) => convert::run(&args),
        Command::Priors(args) => priors::run(&args),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the context chain joined by ": ".
            eprintln!("gazecal: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
