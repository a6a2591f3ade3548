//! `gazecal watch`: a live per-user table of a running service's corrected gaze, with the
//! service's input counters (samples received, refused per reason) from its control API.

use crate::live::{next_or_stop, now_ns, Board, Next, Redraw, Truth, WakeArg};
use anyhow::Context;
use gazecal_clients::consumer::CorrectedStream;
use gazecal_clients::control::ControlClient;
use gazecal_ipc_types::{ControlOp, ControlRequest, ControlResponse, RejectReason};
use std::path::PathBuf;
use std::time::{Duration, Instant};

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

/// How often the input counters are asked for.
const STATS_EVERY: Duration = Duration::from_secs(1);

/// Shows the table until Ctrl-C, then prints the summary.
pub fn run(args: &WatchArgs) -> anyhow::Result<()> {
    let stop = crate::live::stop_flag()?;
    let truth = args.truth.as_deref().map(Truth::load).transpose()?;
    let mut stream = CorrectedStream::open(&args.prefix, args.wake.wake())
        .with_context(|| format!("cannot subscribe to the corrected gaze of {:?}", args.prefix))?;
    let mut control = ControlClient::open(&args.prefix)
        .with_context(|| format!("cannot open the control service of {:?}", args.prefix))?;
    let mut board = Board::new(truth);
    let mut redraw = Redraw::new(Duration::from_secs(2));
    let mut stats: Option<ControlResponse> = None;
    let mut asked: Option<Instant> = None;
    let head = format!("gazecal watch — prefix {} (Ctrl-C to stop)", args.prefix);
    loop {
        match next_or_stop(&mut stream, &stop, Duration::from_millis(50))? {
            Next::Sample(sample) => board.add(&sample, now_ns()),
            Next::Idle => {}
            Next::Stop => break,
        }
        // Never waits for the service: one request in flight, polled here.
        if let Some(response) = control.poll()? {
            stats = Some(response);
        }
        if asked.is_none_or(|at| at.elapsed() >= STATS_EVERY) {
            control.send(ControlRequest::new(ControlOp::Stats))?;
            asked = Some(Instant::now());
        }
        let title = format!("{head}\n{}", input_line(stats.as_ref()));
        redraw.tick(&title, &board);
    }
    println!("\n{}", board.summary());
    println!("{}", input_line(stats.as_ref()));
    Ok(())
}

/// One line about the service's input: samples received and refused per reason (only the
/// reasons that occurred), from a `Stats` response.
pub fn input_line(stats: Option<&ControlResponse>) -> String {
    let Some(s) = stats else {
        return "input: no counters from the service yet".to_owned();
    };
    format!("input: {} samples received, {}", s.received, refusals(s))
}

/// `none refused`, or `N refused: reason count, …` (the reasons with a count) of a `Stats` or
/// `GetUser` answer.
pub fn refusals(s: &ControlResponse) -> String {
    let refused: Vec<String> = RejectReason::ALL
        .iter()
        .filter(|r| s.rejected(**r) > 0)
        .map(|r| format!("{} {}", r.name(), s.rejected(*r)))
        .collect();
    let total: u64 = RejectReason::ALL.iter().map(|r| s.rejected(*r)).sum();
    if refused.is_empty() {
        "none refused".to_owned()
    } else {
        format!("{total} refused: {}", refused.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazecal_ipc_types::Status;

    #[test]
    fn the_input_line_names_each_reason_with_its_count() {
        assert_eq!(input_line(None), "input: no counters from the service yet");
        let mut s = ControlResponse::reply(&ControlRequest::new(ControlOp::Stats), Status::Ok);
        s.received = 1200;
        assert_eq!(input_line(Some(&s)), "input: 1200 samples received, none refused");
        s.rejects[RejectReason::Duplicate.index()] = 3;
        s.rejects[RejectReason::NonFinite.index()] = 2;
        s.rejects[RejectReason::Throttled.index()] = 210;
        assert_eq!(
            input_line(Some(&s)),
            "input: 1200 samples received, 215 refused: non_finite 2, duplicate 3, throttled 210"
        );
    }
}
