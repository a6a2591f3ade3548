//! `gazecal watch`: a live per-user table of a running service's corrected gaze.

use crate::live::{next_or_stop, now_ns, Board, Next, Redraw, Truth, WakeArg};
use anyhow::Context;
use gazecal_clients::consumer::CorrectedStream;
use std::path::PathBuf;
use std::time::Duration;

/// Options of `gazecal watch`.
#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    /// Service-name prefix of the service to watch.
    #[arg(long, default_value = gazecal_ipc_types::DEFAULT_PREFIX, value_name = "P")]
    pub prefix: String,
    /// How this process waits for the next sample.
    #[arg(long, value_enum, default_value_t = WakeArg::Blocking)]
    pub wake: WakeArg,
    /// The recording being replayed: adds the error against its truth (matched by user and t).
    #[arg(long, value_name = "RECORDING")]
    pub truth: Option<PathBuf>,
}

/// Shows the table until Ctrl-C, then prints the summary.
pub fn run(args: &WatchArgs) -> anyhow::Result<()> {
    let stop = crate::live::stop_flag()?;
    let truth = args.truth.as_deref().map(Truth::load).transpose()?;
    let mut stream = CorrectedStream::open(&args.prefix, args.wake.wake())
        .with_context(|| format!("cannot subscribe to the corrected gaze of {:?}", args.prefix))?;
    let mut board = Board::new(truth);
    let mut redraw = Redraw::new(Duration::from_secs(2));
    let title = format!("gazecal watch — prefix {} (Ctrl-C to stop)", args.prefix);
    loop {
        match next_or_stop(&mut stream, &stop, Duration::from_millis(50))? {
            Next::Sample(sample) => board.add(&sample, now_ns()),
            Next::Idle => {}
            Next::Stop => break,
        }
        redraw.tick(&title, &board);
    }
    println!("\n{}", board.summary());
    Ok(())
}
