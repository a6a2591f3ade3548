//! `soak`: the real `gazecal-service` process under a rolling population of users for a long
//! run, with its memory sampled every second, to show whether memory stays bounded when
//! 1 000 users join, leave, expire, are parked in the store and come back. See
//! `benches/README.md` ("Soak").
//!
//! ```text
//! cargo build --release -p gazecal-service
//! cd benches && cargo run --release --bin soak -- [--minutes N | --quick] [--json]
//! ```
//!
//! The service is started as a child process (the binary next to this one in
//! `target/release`) with capacity 64, a short idle timeout and a store in a temporary
//! directory. This process publishes over iceoryx2, on a session clock `t = tick / 30`:
//! four person targets at fixed positions (re-sent twice a second), speech events rotating
//! the single speaker every 1.5 s, watermarks of every stream, and 30 Hz gaze frames of the
//! users present. Each user looks at the current speaker (15% of half-second glances go to
//! another person) with a known per-user bias of 3–8° yaw and 2–5° pitch plus 0.6° noise, so
//! the conversation prior labels their frames and the calibrations refit. The corrected
//! stream is read back and checked against the known true gaze direction of every frame.

mod check;
mod ports;
mod process;
mod report;
mod world;

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;
use gazecal_clients::clock::monotonic_ns;
use gazecal_clients::control::ControlClient;
use gazecal_clients::transport::{self, IpcNode};
use gazecal_engine::seeded_rng;
use gazecal_ipc_types::{
    qos, ControlOp, ControlRequest, GazeFrame, Id, ServiceNames, StreamCode, GAZE_FLAG_BLINK,
};
use iceoryx2::prelude::MessagingPattern;
use serde::Serialize;

use check::Checker;
use ports::Ports;
use process::{read_cpu_s, read_memory, service_binary, store_bytes, ServiceGuard};
use report::{build_report, log_tail, machine, mib, parse_log, print_report, Report, RunStats, Sample};
use world::{
    gaussian, profile, speaker_table, user_name, Population, World, FPS, NOISE_DEG, TARGET_EVERY, TURN_TICKS,
};

/// Seconds between samples of the service's memory.
const SAMPLE_EVERY_S: u64 = 1;

/// The command line.
#[derive(Debug, Clone, Serialize)]
pub struct Options {
    /// Length of the publishing part.
    pub minutes: f64,
    /// `--quick`: one minute, 200 users.
    pub quick: bool,
    /// One JSON document on stdout.
    pub json: bool,
    /// Distinct user ids.
    pub users: usize,
    /// Users present at once.
    pub present: usize,
    /// The service's `idle_timeout_s`.
    pub idle_timeout_s: f64,
    /// Seed of the population, the profiles and the noise.
    pub seed: u64,
    /// The service's `online.nmax` (most samples a calibration keeps), when not its default.
    pub nmax: Option<usize>,
    /// Where to keep the service's log (it is removed with the temporary directory).
    pub log: Option<std::path::PathBuf>,
}

/// A long run of the real calibration service (store on) with users joining, leaving and
/// coming back, sampling its resident memory every second; it checks that memory stays bounded,
/// every user is calibrated, every return resumes its stored calibration from its first frame,
/// nothing is refused and nothing is served after everyone left, and exits non-zero when a check
/// fails. Needs target/release/gazecal-service (`cargo build --release -p gazecal-service`).
/// Figures: benches/README.md ("Soak").
#[derive(Debug, Parser)]
#[command(name = "soak")]
struct Cli {
    /// Run length in minutes [default: 10, with --quick 1].
    #[arg(long, value_name = "N")]
    minutes: Option<f64>,
    /// One minute with 200 distinct users.
    #[arg(long)]
    quick: bool,
    /// One JSON document on stdout (the table and summary go to stderr).
    #[arg(long)]
    json: bool,
    /// Distinct user ids over the run [default: 1000, with --quick 200].
    #[arg(long, value_name = "N")]
    users: Option<usize>,
    /// Users present at once (the service's capacity is 64).
    #[arg(long, value_name = "N", default_value_t = 40)]
    present: usize,
    /// The service's idle_timeout_s: seconds without a frame before a user is expired.
    #[arg(long = "idle-timeout", value_name = "S", default_value_t = 2.0)]
    idle_timeout_s: f64,
    /// Seed of the population, the profiles and the gaze noise.
    #[arg(long, value_name = "N", default_value_t = 1)]
    seed: u64,
    /// The service's online.nmax [default: the service's, 1000]; a small one fills every
    /// calibration set in one visit.
    #[arg(long, value_name = "N")]
    nmax: Option<usize>,
    /// Keep a copy of the service's log here (info level; SOAK_SERVICE_LOG sets the filter).
    #[arg(long, value_name = "FILE")]
    log: Option<std::path::PathBuf>,
}

fn parse_options() -> Result<Options> {
    let cli = Cli::parse();
    let o = Options {
        minutes: cli.minutes.unwrap_or(if cli.quick { 1.0 } else { 10.0 }),
        quick: cli.quick,
        json: cli.json,
        users: cli.users.unwrap_or(if cli.quick { 200 } else { 1000 }),
        present: cli.present,
        idle_timeout_s: cli.idle_timeout_s,
        seed: cli.seed,
        log: cli.log,
        nmax: cli.nmax,
    };
    if !(o.minutes.is_finite() && o.minutes > 0.0 && o.minutes <= 24.0 * 60.0) {
        bail!("--minutes must be in (0, 1440]");
    }
    if o.users == 0 || o.users > 99_999 {
        bail!("--users must be in 1..=99999");
    }
    if o.nmax.is_some_and(|n| !(10..=100_000).contains(&n)) {
        bail!("--nmax must be in 10..=100000");
    }
    if o.present == 0 || o.present > qos::MAX_USERS {
        bail!("--present must be in 1..={}", qos::MAX_USERS);
    }
    if !(o.idle_timeout_s.is_finite() && o.idle_timeout_s > 0.0 && o.idle_timeout_s <= 60.0) {
        bail!("--idle-timeout must be in (0, 60]");
    }
    Ok(o)
}

fn main() -> Result<()> {
    let options = parse_options()?;
    let binary = service_binary()?;
    let dir = tempfile::Builder::new()
        .prefix("gazecal-soak-")
        .tempdir()
        .context("cannot create a temporary directory")?;
    let log_path = dir.path().join("service.log");
    let result = run(&options, &binary, dir.path(), &log_path);
    if let Some(keep) = &options.log {
        if let Err(e) = std::fs::copy(&log_path, keep) {
            eprintln!("cannot copy the service's log to {}: {e}", keep.display());
        }
    }
    if let Err(e) = &result {
        eprintln!(
            "soak failed: {e:#}\nlast lines of the service's log:\n{}",
            log_tail(&log_path, 20)
        );
    }
    let report = result?;
    dir.close().context("cannot remove the temporary directory")?;
    print_report(&report, options.json)?;
    let failed: Vec<&str> = report
        .verdicts
        .iter()
        .filter(|(_, ok)| !ok)
        .map(|(name, _)| name.as_str())
        .collect();
    if !failed.is_empty() {
        bail!("checks failed: {}", failed.join("; "));
    }
    Ok(())
}

fn run(options: &Options, binary: &Path, dir: &Path, log_path: &Path) -> Result<Report> {
    let machine = machine();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let prefix = format!("gazecal-bench/soak-{}-{nanos}", std::process::id());
    let names = ServiceNames::new(&prefix).context("service prefix")?;
    let store = dir.join("store.sqlite");
    let config = dir.join("service.toml");
    let mut toml = format!(
        "prefix = {prefix:?}\ncapacity = 64\nidle_timeout_s = {}\n\n[store]\nenabled = true\npath = {:?}\n",
        options.idle_timeout_s,
        store.display().to_string()
    );
    if let Some(nmax) = options.nmax {
        toml.push_str(&format!("\n[online]\nnmax = {nmax}\nmodel = \"auto\"\n"));
    }
    std::fs::write(&config, toml).context("cannot write the service configuration")?;

    let mut service = ServiceGuard::start(binary, &prefix, &config, log_path)?;
    let started = Instant::now();
    while !transport::exists(names.control(), MessagingPattern::RequestResponse)? {
        service.check_alive()?;
        if started.elapsed() > Duration::from_secs(30) {
            bail!("the service did not come up within 30 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let (samples, checker, stats) = {
        let node = transport::node(&format!("gazecal-soak-{}", std::process::id()))?;
        let mut ports = Ports::open(&node, &names)?;
        let mut control = ControlClient::connect(&prefix)?.context("the service's control API is gone")?;
        let out = publish(options, &node, &mut ports, &mut control, &mut service, &store)?;
        drop(ports);
        out
    };
    let status = service.stop(Duration::from_secs(60))?;
    let service_log = parse_log(log_path)?;
    let leftovers = transport::services_with_prefix(&prefix)?;
    if !leftovers.is_empty() {
        bail!("shared-memory services left under {prefix}: {leftovers:?}");
    }
    Ok(build_report(
        options,
        machine,
        samples,
        checker,
        stats,
        status,
        service_log,
    ))
}

fn served(control: &mut ControlClient) -> Option<u32> {
    control
        .ask(ControlRequest::new(ControlOp::ListUsers), Duration::from_secs(2))
        .ok()
        .map(|r| r.total)
}

#[allow(clippy::too_many_lines)]
fn publish(
    options: &Options,
    node: &IpcNode,
    ports: &mut Ports,
    control: &mut ControlClient,
    service: &mut ServiceGuard,
    store: &Path,
) -> Result<(Vec<Sample>, Checker, RunStats)> {
    let pid = service.pid;
    let total_ticks = (options.minutes * 60.0 * FPS).round() as u64;
    let world = World {
        seed: options.seed,
        speakers: speaker_table(options.seed, (total_ticks / TURN_TICKS) as usize + 2),
    };
    let mut rng = seeded_rng(options.seed);
    let mut population = Population::new(
        options.users,
        options.present,
        total_ticks,
        options.idle_timeout_s,
    );
    let mut checker = Checker::new(options.users);
    let mut samples = Vec::new();
    let mut joined = Vec::new();
    let mut sequence = 0u64;
    let (mut ticks_late, mut max_late_ms) = (0u64, 0.0f64);
    let cpu0 = read_cpu_s(pid)?;
    let mut received = 0u64;
    // Let the service's corrected publisher connect to our subscriber (it re-checks
    // connections every 100 ms).
    std::thread::sleep(Duration::from_millis(300));
    let start = Instant::now();
    let progress_every = (total_ticks / 20).max(1);
    for tick in 0..total_ticks {
        let due = Duration::from_secs_f64(tick as f64 / FPS);
        let now = start.elapsed();
        if due > now {
            std::thread::sleep(due - now);
        } else {
            let late = (now - due).as_secs_f64() * 1e3;
            if late > 1e3 / FPS {
                ticks_late += 1;
            }
            max_late_ms = max_late_ms.max(late);
        }
        let t = tick as f64 / FPS;
        population.step(tick, &mut rng, &mut joined);
        for &(user, _) in &joined {
            checker.visit_started(user, tick);
        }
        if tick % TARGET_EVERY == 0 {
            ports.send_targets(node, t)?;
        }
        if tick % TURN_TICKS == 0 {
            if tick > 0 {
                ports.send_speech(node, t, world.speaker(tick - 1), false)?;
            }
            ports.send_speech(node, t, world.speaker(tick), true)?;
        }
        ports.send_marks(
            node,
            t,
            &[StreamCode::Speech, StreamCode::Actions, StreamCode::Targets],
        )?;
        for visit in &population.present {
            let user = visit.user;
            let p = profile(options.seed, user);
            let truth = world
                .true_gaze(user, tick)
                .context("a target coincides with an eye")?;
            let noise = NOISE_DEG.to_radians();
            let gaze = [
                truth.x + p.bias[0] + noise * gaussian(&mut rng),
                truth.y + p.bias[1] + noise * gaussian(&mut rng),
            ];
            let head = [
                p.head[0] + 0.02 * (t * 0.7 + user as f64).sin(),
                p.head[1] + 0.02 * (t * 0.5 + user as f64).cos(),
            ];
            sequence += 1;
            let mut frame = GazeFrame {
                t,
                source_timestamp_ns: 0,
                sequence,
                user: Id::new(&user_name(user)).context("user id")?,
                eye: p.eye,
                head_rot: [1.0, 0.0, 0.0, 0.0],
                gaze,
                head,
                flags: if world.is_blink(user, tick) {
                    GAZE_FLAG_BLINK
                } else {
                    0
                },
                reserved: 0,
            };
            ports.gaze.send(node, || {
                frame.source_timestamp_ns = monotonic_ns();
                frame
            })?;
        }
        ports.send_marks(node, t, &[StreamCode::Gaze])?;
        received += ports.drain(&world, &mut checker)?;

        if tick % (SAMPLE_EVERY_S * FPS as u64) == 0 {
            service.check_alive()?;
            let second = checker.take_second();
            samples.push(Sample {
                t_s: t,
                users_seen: population.next_new,
                present: population.present.len(),
                served: served(control),
                memory: read_memory(pid)?,
                store_bytes: store_bytes(store),
                frames_sent: sequence,
                corrected_received: received,
                calibrated_share: second.0,
                mean_set_size: second.1,
                service_cpu_s: read_cpu_s(pid)? - cpu0,
            });
        }
        if tick % progress_every == 0 && tick > 0 {
            let last = samples.last();
            eprintln!(
                "soak: {:5.0} s  users seen {:5}  present {:3}  RSS {:7.1} MiB  calibrated frames {:5.1}%",
                t,
                population.next_new,
                population.present.len(),
                last.map_or(0.0, |s| mib(s.memory.rss_kib)),
                100.0 * checker.checks.calibrated_frames as f64
                    / checker.checks.corrected_frames.max(1) as f64
            );
        }
    }
    let run_s = start.elapsed().as_secs_f64();
    let end_t = total_ticks as f64 / FPS;
    // Nobody sends any more: wait until everyone has expired and been parked.
    let drain_until = Instant::now() + Duration::from_secs_f64(options.idle_timeout_s + 2.0);
    while Instant::now() < drain_until {
        received += ports.drain(&world, &mut checker)?;
        std::thread::sleep(Duration::from_millis(20));
    }
    service.check_alive()?;
    let served_after = served(control);
    let refused = control
        .stats(Duration::from_secs(2))
        .ok()
        .map(|r| r.rejects.iter().sum());
    let second = checker.take_second();
    let after_all_left = Sample {
        t_s: end_t + options.idle_timeout_s + 2.0,
        users_seen: population.next_new,
        present: 0,
        served: served_after,
        memory: read_memory(pid)?,
        store_bytes: store_bytes(store),
        frames_sent: sequence,
        corrected_received: received,
        calibrated_share: second.0,
        mean_set_size: second.1,
        service_cpu_s: read_cpu_s(pid)? - cpu0,
    };
    checker.finish();
    let stats = RunStats {
        visits: population.visits,
        returns: population.returns,
        users_seen: population.next_new,
        frames_sent: sequence,
        ticks_late,
        max_late_ms,
        run_s,
        after_all_left: Some(after_all_left),
        served_after_all_left: served_after,
        refused,
    };
    Ok((samples, checker, stats))
}
