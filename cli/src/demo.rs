//! `gazecal demo`: the live system on a simulated meeting — the service, the three publishers
//! and a consumer as real processes over iceoryx2 shared memory — or, with `--engine`, the
//! engine alone in process.

use crate::live::{self, now_ns, Board, Next, Redraw, ServiceChild, Truth, WakeArg};
use anyhow::{ensure, Context};
use gazecal_clients::consumer::CorrectedStream;
use gazecal_clients::replay::{spawn_publishers, ReplayOptions};
use gazecal_recording::RecordingWriter;
use gazecal_simulator::{header, simulate, Scenario};
use std::time::{Duration, Instant};

/// Options of `gazecal demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Instead of the live demo: calibrate two simulated users in process with every model,
    /// offline and online, and print the angular error and VFOA accuracy of each.
    #[arg(long)]
    engine: bool,
    /// Seed of the simulation; same seed, same session.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Seconds of meeting simulated (live demo).
    #[arg(long, default_value_t = 50.0, value_name = "S")]
    seconds: f64,
    /// Replay speed of the live demo: 1 = real time, 2 = twice as fast, 0 = as fast as the
    /// service reads.
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    speed: f64,
    /// How the demo's consumer waits for the next corrected frame.
    #[arg(long, value_enum, default_value_t = WakeArg::Blocking)]
    wake: WakeArg,
    /// With --engine: minutes of 30 Hz frames simulated per user.
    #[arg(long, default_value_t = 5.0, value_name = "M")]
    minutes: f64,
}

/// Runs the demo.
pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    if args.engine {
        return crate::engine_demo::run(&crate::engine_demo::EngineArgs {
            seed: args.seed,
            minutes: args.minutes,
        });
    }
    ensure!(
        args.seconds.is_finite() && args.seconds >= 2.0,
        "--seconds must be at least 2"
    );
    ensure!(
        args.speed.is_finite() && args.speed >= 0.0,
        "--speed must be a finite number ≥ 0"
    );
    let stop = live::stop_flag()?;
    live::cleanup_dead_nodes()?;

    // 1. The session: a four-person meeting, simulated to a temporary file.
    let dir = tempfile::Builder::new()
        .prefix("gazecal-demo-")
        .tempdir()
        .context("cannot create a temporary directory")?;
    let path = dir.path().join("meeting4.jsonl");
    let mut writer =
        RecordingWriter::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
    writer.write_header(&header(Scenario::Meeting4, args.seed, Some(args.seconds)))?;
    let sim = simulate(Scenario::Meeting4, args.seed, Some(args.seconds), &mut |r| {
        writer.write(&r)
    })
    .context("simulating the meeting")?;
    writer.finish().context("writing the simulated meeting")?;
    let truth = Truth::load(&path)?;
    println!(
        "gazecal demo: {} seed {} — {:.0} s, users {}, {} gaze frames; replay at speed {}",
        sim.scenario,
        args.seed,
        sim.duration_s,
        sim.users.join(", "),
        sim.gaze_frames,
        args.speed
    );

    // 2. The service and the publishers, as `gazecal serve` / `gazecal publish` children.
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_micros());
    let prefix = format!("gazecal-demo-{}-{nanos}", std::process::id());
    tracing::info!(%prefix, recording = %path.display(), "starting the service");
    // A store of its own, so that every demo starts from cold users.
    let store = dir.path().join("calibrations.sqlite");
    let store = store.to_str().context("temporary directory path is not UTF-8")?;
    let mut service = ServiceChild::start(&prefix, &["--log", "warn", "--store", store], &stop)?;
    let mut stream = CorrectedStream::open(&prefix, args.wake.wake())?;
    let mut launcher = live::launcher()?;
    launcher.args = ["--log", "warn", "publish"].map(String::from).to_vec();
    let options = ReplayOptions {
        launcher: Some(launcher),
        ..ReplayOptions::default()
    };
    let mut publishers = Some(spawn_publishers(&path, args.speed, &prefix, &options)?);

    // 3. Consume the corrected stream and show the table until the replay is over.
    let mut board = Board::new(Some(truth));
    let mut redraw = Redraw::new(Duration::from_secs(10));
    let started = Instant::now();
    let budget = Duration::from_secs_f64(if args.speed > 0.0 {
        args.seconds / args.speed + 60.0
    } else {
        args.seconds + 60.0
    });
    let (mut session_t, mut quiet_since, mut interrupted) = (0.0f64, Instant::now(), false);
    let mut failure = None;
    loop {
        match live::next_or_stop(&mut stream, &stop, Duration::from_millis(50)) {
            Ok(Next::Sample(sample)) => {
                board.add(&sample, now_ns());
                session_t = session_t.max(sample.t);
                quiet_since = Instant::now();
            }
            Ok(Next::Idle) => {}
            Ok(Next::Stop) => {
                interrupted = true;
                break;
            }
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
        if let Err(e) = service.check_running() {
            failure = Some(e);
            break;
        }
        if let Some(p) = publishers.as_mut() {
            match p.try_finished() {
                Ok(true) => publishers = None,
                Ok(false) => {}
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            }
        }
        let title = format!(
            "gazecal demo — meeting4, session t = {session_t:.1} of {:.0} s (Ctrl-C to stop)",
            sim.duration_s
        );
        redraw.tick(&title, &board);
        // Done: the publishers exited and the service has been quiet for a second.
        if publishers.is_none() && quiet_since.elapsed() > Duration::from_secs(1) {
            break;
        }
        if started.elapsed() > budget {
            failure = Some(anyhow::anyhow!("the replay did not finish within {budget:?}"));
            break;
        }
    }
    drop(publishers);
    let clean = service.stop()?;
    drop(stream);
    println!("\nFinal table:\n{}", board.table());
    println!("{}", board.summary());
    if !clean {
        tracing::warn!("the service did not exit cleanly");
    }
    drop(dir);
    if let Some(e) = failure {
        return Err(e.context("the live demo failed"));
    }
    if interrupted {
        println!("(interrupted)");
    }
    Ok(())
}
