//! `gazecal simulate`: a simulated session recording, via gazecal_simulator.

use anyhow::Context;
use gazecal_recording::RecordingWriter;
use gazecal_simulator::{header, simulate, Scenario};
use std::path::PathBuf;

/// Options of `gazecal simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// dyad-interview, dyad-desk, meeting4, manip-mt, manip-et or manip-om.
    #[arg(long)]
    scenario: Scenario,
    /// Seed; same scenario and seed, same recording.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Session length in seconds (default: the scenario's).
    #[arg(long)]
    duration: Option<f64>,
    /// Output file; gzip-compressed when it ends in .gz.
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs `gazecal simulate`.
pub fn run(args: &SimulateArgs) -> anyhow::Result<()> {
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds"
        );
    }
    let out = args.output.display().to_string();
    let mut writer =
        RecordingWriter::create(&args.output).with_context(|| format!("{out}: cannot create"))?;
    writer
        .write_header(&header(args.scenario, args.seed, args.duration))
        .with_context(|| format!("{out}: writing the header"))?;
    let summary = simulate(args.scenario, args.seed, args.duration, &mut |r| writer.write(&r))
        .with_context(|| format!("{out}: writing a record"))?;
    writer.finish().with_context(|| format!("{out}: finishing"))?;
    eprintln!(
        "{out}: {} {:.0} s, users {}, {} records ({} gaze frames)",
        summary.scenario,
        summary.duration_s,
        summary.users.join(","),
        summary.records,
        summary.gaze_frames
    );
    Ok(())
}
