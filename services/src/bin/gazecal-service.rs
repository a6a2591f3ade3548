//! `gazecal-service`: the calibration service in the foreground (also
//! started by `gazecal serve`).

use anyhow::Context;
use clap::Parser;
use gazecal_service::ServiceConfig;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Calibrates every tracked person's gaze online over iceoryx2 shared
/// memory and serves corrected gaze, VFOA and per-user parameters until
/// interrupted (Ctrl-C or SIGTERM).
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// Configuration file (TOML; `gazecal config default` prints one).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Service-name prefix (overrides the file's `prefix`).
    #[arg(long)]
    prefix: Option<String>,
    /// Correct after alignment, exactly like `gazecal eval --mode online`
    /// (overrides the file's `serving`).
    #[arg(long)]
    ordered: bool,
    /// Calibration store file (overrides the file's `[store] path`).
    #[arg(long, value_name = "FILE", conflicts_with = "no_store")]
    store: Option<PathBuf>,
    /// Keep nothing across restarts (every user starts cold).
    #[arg(long)]
    no_store: bool,
}

fn main() -> anyhow::Result<()> {
    gazecal_ipc_types::log::init(
        tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
    );
    let args = Args::parse();
    let mut config = match &args.config {
        Some(path) => ServiceConfig::load(path)?,
        None => ServiceConfig::default(),
    };
    if let Some(prefix) = args.prefix {
        config.prefix = prefix;
    }
    if args.ordered {
        config.serving = gazecal_service::Serving::Ordered;
    }
    if let Some(path) = args.store {
        config.store.path = path;
    }
    if args.no_store {
        config.store.enabled = false;
    }
    let stop = Arc::new(AtomicBool::new(false));
    let handler_stop = Arc::clone(&stop);
    ctrlc::set_handler(move || handler_stop.store(true, Ordering::Relaxed))
        .context("cannot install the Ctrl-C handler")?;
    gazecal_service::run(config, stop)
}
