//! `gazecal-scene`: Replays the `target` and `target_gone` records of a session recording as TargetUpdates on PREFIX/v1/targets, as a live scene monitor would publish them.

use clap::Parser;
use gazecal_clients::publisher::{init_tracing, run, PublisherArgs, Role};

/// Replays the `target` and `target_gone` records of a session recording as TargetUpdates on PREFIX/v1/targets, as a live scene monitor would publish them.
///
/// Records of other types are skipped. Each sample is validated before it is sent; a refused
/// record is reported with its file line and skipped (or, with --strict, ends the process).
/// After every send the process notifies the event service of the same name, so blocking
/// subscribers wake up. Logs go to stderr (RUST_LOG filters them, default info).
#[derive(Debug, Parser)]
#[command(name = "gazecal-scene", version)]
struct Cli {
    #[command(flatten)]
    args: PublisherArgs,
}

fn main() -> anyhow::Result<()> {
    init_tracing();
    let cli = Cli::parse();
    run(Role::Scene, &cli.args)?;
    Ok(())
}
