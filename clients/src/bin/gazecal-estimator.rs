//! `gazecal-estimator`: Replays the `gaze` records of a session recording as GazeFrames on PREFIX/v1/gaze, as a live remote gaze estimator would publish them.

use clap::Parser;
use gazecal_clients::publisher::{init_tracing, run, PublisherArgs, Role};

/// Replays the `gaze` records of a session recording as GazeFrames on PREFIX/v1/gaze, as a live remote gaze estimator would publish them.
///
/// Records of other types are skipped. Each sample is validated before it is sent; a refused
/// record is reported with its file line and skipped (or, with --strict, ends the process).
/// After every send the process notifies the event service of the same name, so blocking
/// subscribers wake up. Logs go to stderr (RUST_LOG filters them, default info).
#[derive(Debug, Parser)]
#[command(name = "gazecal-estimator", version)]
struct Cli {
    #[command(flatten)]
    args: PublisherArgs,
}

fn main() -> anyhow::Result<()> {
    init_tracing();
    let cli = Cli::parse();
    run(Role::Estimator, &cli.args)?;
    Ok(())
}
