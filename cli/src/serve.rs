//! `gazecal serve`: the calibration service in the foreground.

use anyhow::Context;
use gazecal_service::Serving;
use std::path::PathBuf;

/// Options of `gazecal serve`.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Configuration file (TOML; `gazecal config default` prints one with every field).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Service-name prefix: the services are `<P>/v1/gaze`, `<P>/v1/corrected`, … (overrides
    /// the file's `prefix`; default `gazecal`).
    #[arg(long, value_name = "P")]
    pub prefix: Option<String>,
    /// Correct each frame after the streams were aligned, exactly like `gazecal eval --mode
    /// online` (overrides the file's `serving`); default: on arrival with the latest model.
    #[arg(long)]
    pub ordered: bool,
    /// Calibration store: the SQLite file where every user's calibration is kept across
    /// restarts (overrides the file's `[store] path`; default
    /// `$XDG_STATE_HOME/gazecal/<prefix>.sqlite`). `gazecal users` reads and edits it.
    #[arg(long, value_name = "FILE", conflicts_with = "no_store")]
    pub store: Option<PathBuf>,
    /// Keep nothing across restarts: every user starts cold each time.
    #[arg(long)]
    pub no_store: bool,
}

/// Runs the service until Ctrl-C or SIGTERM.
pub fn run(args: &ServeArgs) -> anyhow::Result<()> {
    let mut config = crate::config::service_config(args.config.as_deref(), args.prefix.as_deref())?;
    if args.ordered {
        config.serving = Serving::Ordered;
    }
    if let Some(path) = &args.store {
        config.store.path = path.clone();
    }
    if args.no_store {
        config.store.enabled = false;
    }
    gazecal_ipc_types::ServiceNames::new(&config.prefix)
        .with_context(|| format!("prefix {:?}", config.prefix))?;
    let stop = crate::live::stop_flag()?;
    tracing::info!(prefix = %config.prefix, serving = ?config.serving, wake = ?config.wake, "service starts");
    gazecal_service::run(config, stop)
}
