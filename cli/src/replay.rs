//! `gazecal replay`: the three publisher processes on one recording.

use anyhow::Context;
use gazecal_clients::replay::{spawn_publishers, ReplayOptions};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// Options of `gazecal replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// Session recording (session-recording-v1, .jsonl or .jsonl.gz).
    pub file: PathBuf,
    /// 1 = real time by the session clock, 2 = twice as fast, 0 = as fast as the slowest
    /// subscriber reads (flow-controlled, nothing dropped).
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    pub speed: f64,
    /// Service-name prefix of the service to feed.
    #[arg(long, default_value = gazecal_ipc_types::DEFAULT_PREFIX, value_name = "P")]
    pub prefix: String,
    /// Subscribers each stream waits for before its first sample (1: the service; 0: start at
    /// once).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub wait_subscribers: usize,
}

/// Runs the three `gazecal publish` processes until they finish.
pub fn run(args: &ReplayArgs) -> anyhow::Result<()> {
    let stop = crate::live::stop_flag()?;
    let options = ReplayOptions {
        wait_subscribers: args.wait_subscribers,
        launcher: Some(crate::live::launcher()?),
        ..ReplayOptions::default()
    };
    let mut publishers = spawn_publishers(&args.file, args.speed, &args.prefix, &options)
        .with_context(|| format!("cannot replay {}", args.file.display()))?;
    tracing::info!(file = %args.file.display(), speed = args.speed, prefix = %args.prefix, "replay starts");
    while !publishers.try_finished()? {
        if stop.load(Ordering::Relaxed) {
            anyhow::bail!("interrupted; publishers stopped");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    tracing::info!("replay done");
    Ok(())
}
