//! `gazecal`: the command line of the gazecal project.

mod demo;

use clap::{Parser, Subcommand};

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
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Demo(args) => demo::run(&args),
    }
}
