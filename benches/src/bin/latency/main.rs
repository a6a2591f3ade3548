//! `latency`: end-to-end latency of gazecal's two serving paths, from the estimator's publish
//! (`source_timestamp_ns`, stamped right before the send) to the consumer's receipt of the
//! corrected sample, against a raw iceoryx2 relay and a Unix-datagram relay with the same hops
//! and wake policy, measured in the same run. See `benches/README.md` ("latency").
//!
//! ```text
//! cargo run --release --bin latency -- [--quick] [--json] [--paths P,..] [--wakes W,..] …  (--help lists all)
//! ```
//!
//! Every row runs its processes (estimator, service or relay, consumer) as children of this
//! binary (`latency --role <role> --spec <json>`), one row at a time, under a prefix of its own.

mod roles;
mod spec;
mod workload;

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::builder::PossibleValuesParser;
use clap::Parser;
use serde::Serialize;
use std::path::PathBuf;

use roles::{ConsumerReport, EstimatorReport};
use spec::{PathKind, Spec, WakeKind};

const WAKES: [WakeKind; 3] = [WakeKind::Blocking, WakeKind::Spinning, WakeKind::Hybrid];
/// Every path of full mode, floors first within each group, so every row's floor ran next to it.
const ALL_PATHS: [PathKind; 8] = [
    PathKind::RawRelay2hop,
    PathKind::RawRelay2hopCtx,
    PathKind::Corrected,
    PathKind::UnixSocket2hop,
    PathKind::RawRelay1hop,
    PathKind::RawRelay1hopCtx,
    PathKind::Local,
    PathKind::UnixSocket1hop,
];
/// Users of the flat-out runs (one simulated meeting).
const FLAT_USERS: usize = 4;
/// Session seconds of a paced row's warm-up (sent at `roles::WARMUP_SPEED`× real time).
const PACED_WARMUP_S: f64 = 30.0;
/// Per-user frame rate of the paced runs.
const RATE_HZ: f64 = 30.0;

/// End-to-end latency of gazecal's two serving paths — the service's corrected stream (path 1)
/// and correction inside the consumer (path 2) — from the estimator's publish to the consumer's
/// receipt, with refits running, against raw iceoryx2 relays and Unix-socket relays with the
/// same hops and wake policy, measured in the same run.
///
/// Every row starts its own processes (estimator, service or relay, consumer: this binary
/// re-executed), one row at a time, and prints p50/p99/p99.9/max in µs with its floor's p50/p99.
/// What each row measures, and the figures: benches/README.md ("latency").
#[derive(Debug, Parser)]
#[command(name = "latency")]
struct Cli {
    /// A subset of the rows with short runs: every path with every wake policy flat out (the
    /// gaze-only and socket floors with blocking wake-ups only) and 64 users paced with blocking
    /// wake-ups; under a minute.
    #[arg(long)]
    quick: bool,
    /// Print one JSON document on stdout instead of the table (no progress on stderr).
    #[arg(long)]
    json: bool,
    /// Measured seconds per paced row [default: 60, with --quick 3].
    #[arg(long, value_name = "S")]
    paced_seconds: Option<f64>,
    /// Measured frames per flat-out row [default: 100000, with --quick 20000].
    #[arg(long, value_name = "N")]
    frames: Option<u64>,
    /// Only the paced rows, all with N users.
    #[arg(long, value_name = "N")]
    paced_users: Option<usize>,
    /// Only the rows of these paths (comma-separated); a row's floor columns stay empty unless its
    /// floor is listed too.
    #[arg(long, value_name = "PATH", value_delimiter = ',', value_parser = PossibleValuesParser::new(ALL_PATHS.map(PathKind::name)))]
    paths: Option<Vec<String>>,
    /// Only the rows with these wake policies (comma-separated).
    #[arg(long, value_name = "WAKE", value_delimiter = ',', value_parser = PossibleValuesParser::new(WAKES.map(WakeKind::name)))]
    wakes: Option<Vec<String>>,
    /// The service's configuration (TOML, as for `gazecal serve --config`) instead of the
    /// default; each row still sets the prefix, the wake policy and the background priority, and
    /// the store is off.
    #[arg(long, value_name = "FILE")]
    service_config: Option<PathBuf>,
    /// Scheduling of the service's calibration and store threads: idle (SCHED_IDLE, the
    /// service's default), low (nice 19) or normal.
    #[arg(long, value_name = "CLASS", default_value = "idle", value_parser = background_priority)]
    background_priority: gazecal_service::BackgroundPriority,
    /// A child process's role (internal: the driver starts its children with it).
    #[arg(long, hide = true, requires = "spec")]
    role: Option<String>,
    /// A child process's row, as JSON (internal).
    #[arg(long, hide = true)]
    spec: Option<String>,
}

fn main() -> Result<()> {
    let mut cli = Cli::parse();
    if let Some(role) = &cli.role {
        let spec: Spec = serde_json::from_str(cli.spec.as_deref().context("--spec missing")?)
            .context("--spec: not a row specification")?;
        return roles::run(role, &spec);
    }
    if let Some(path) = &cli.service_config {
        // Refused here, not in every row's service process.
        gazecal_service::ServiceConfig::load(path)
            .with_context(|| format!("--service-config {}", path.display()))?;
        // The children may run in another directory.
        let absolute =
            std::fs::canonicalize(path).with_context(|| format!("--service-config {}", path.display()))?;
        cli.service_config = Some(absolute);
    }
    drive(&cli)
}

/// `--background-priority`: the service configuration's own names.
fn background_priority(name: &str) -> Result<gazecal_service::BackgroundPriority, String> {
    serde_json::from_value(serde_json::Value::String(name.to_owned()))
        .map_err(|_| format!("{name:?}: expected idle, low or normal"))
}

// ---------------------------------------------------------------- plan

struct Planned {
    path: PathKind,
    wake: WakeKind,
    users: usize,
    rate_hz: Option<f64>,
}

fn plan(quick: bool) -> Vec<Planned> {
    let mut rows = Vec::new();
    let row = |path, wake, users, rate_hz| Planned {
        path,
        wake,
        users,
        rate_hz,
    };
    if quick {
        for wake in WAKES {
            // The gaze-only floors only with blocking wake-ups (to stay under a minute).
            for path in [
                PathKind::RawRelay2hop,
                PathKind::RawRelay2hopCtx,
                PathKind::Corrected,
                PathKind::RawRelay1hop,
                PathKind::RawRelay1hopCtx,
                PathKind::Local,
            ] {
                if wake == WakeKind::Blocking || path.carries_context() {
                    rows.push(row(path, wake, FLAT_USERS, None));
                }
            }
        }
        rows.push(row(
            PathKind::UnixSocket2hop,
            WakeKind::Blocking,
            FLAT_USERS,
            None,
        ));
        rows.push(row(
            PathKind::UnixSocket1hop,
            WakeKind::Blocking,
            FLAT_USERS,
            None,
        ));
        for path in [
            PathKind::RawRelay2hopCtx,
            PathKind::Corrected,
            PathKind::RawRelay1hopCtx,
            PathKind::Local,
        ] {
            rows.push(row(path, WakeKind::Blocking, 64, Some(RATE_HZ)));
        }
        return rows;
    }
    for wake in WAKES {
        for path in ALL_PATHS {
            rows.push(row(path, wake, FLAT_USERS, None));
        }
    }
    for users in [1, 8, 64] {
        for wake in WAKES {
            for path in ALL_PATHS {
                rows.push(row(path, wake, users, Some(RATE_HZ)));
            }
        }
    }
    rows
}

// ---------------------------------------------------------------- output

#[derive(Debug, Clone, Serialize)]
struct Row {
    path: PathKind,
    wake: WakeKind,
    users: usize,
    rate_hz: Option<f64>,
    frames: u64,
    p50_us: f64,
    p99_us: f64,
    p99_9_us: f64,
    max_us: f64,
    /// The floor's p50 (`PathKind::floor`: for paths 1 and 2 the relay with the same input
    /// traffic), from the same run.
    raw_relay_p50_us: Option<f64>,
    raw_relay_p99_us: Option<f64>,
    /// The gaze-only relay with the same hops, from the same run.
    gaze_only_relay_p50_us: Option<f64>,
    gaze_only_relay_p99_us: Option<f64>,
    mean_us: f64,
    lost: u64,
    ack_timeouts: u64,
    calibrated_share: f64,
    max_params_generation: u64,
    service_cpu_percent: Option<f64>,
    calib_thread_cpu_percent: Option<f64>,
    /// CPU time of the middle process's threads other than the calibration thread (the
    /// service's IPC thread, and its store's writer when `--service-config` turns the store on;
    /// the relay's or the sink's), in µs per measured frame: the work a frame and its context
    /// cost there, to the nanosecond (`schedstat`), where the CPU percentages count 10 ms ticks.
    middle_cpu_us_per_frame: Option<f64>,
    seconds: f64,
    spinning: String,
}

#[derive(Debug, Serialize)]
struct Machine {
    cpus: usize,
    cpu_model: String,
    hypervisor: bool,
    kernel: String,
    load_average_start: String,
    load_average_end: String,
    load_average_1min_max: f64,
    note: &'static str,
}

#[derive(Debug, Serialize)]
struct Document {
    machine: Machine,
    mode: &'static str,
    background_priority: gazecal_service::BackgroundPriority,
    /// The `--service-config` file, if one replaced the default configuration.
    service_config: Option<PathBuf>,
    rows: Vec<Row>,
    service_cpu_percent_64_users_blocking: Option<f64>,
}

fn read(path: &str) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

fn loadavg() -> String {
    read("/proc/loadavg")
        .split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

fn load1() -> f64 {
    read("/proc/loadavg")
        .split_whitespace()
        .next()
        .and_then(|s| s.parse().ok())
        .unwrap_or(f64::NAN)
}

// ---------------------------------------------------------------- driver

fn drive(options: &Cli) -> Result<()> {
    let started = Instant::now();
    let load_start = loadavg();
    let mut load_max = load1();
    let (flat_frames, flat_warmup) = if options.quick {
        (20_000, 1_000)
    } else {
        (100_000, 2_000)
    };
    let flat_frames = options.frames.unwrap_or(flat_frames);
    let paced_seconds = options
        .paced_seconds
        .unwrap_or(if options.quick { 3.0 } else { 60.0 });
    let mut planned = plan(options.quick);
    if let Some(users) = options.paced_users {
        planned.retain(|p| p.rate_hz.is_some());
        for p in &mut planned {
            p.users = users;
        }
        planned.dedup_by(|a, b| a.path == b.path && a.wake == b.wake);
    }
    if let Some(paths) = &options.paths {
        planned.retain(|p| paths.iter().any(|n| n == p.path.name()));
    }
    if let Some(wakes) = &options.wakes {
        planned.retain(|p| wakes.iter().any(|n| n == p.wake.name()));
    }
    if planned.is_empty() {
        bail!("no row left to run after --paths / --wakes / --paced-users");
    }
    let mut rows: Vec<Row> = Vec::new();
    for (i, p) in planned.iter().enumerate() {
        let (warmup, frames) = match p.rate_hz {
            None => (flat_warmup, flat_frames),
            // warm-up: PACED_WARMUP_S of session (at WARMUP_SPEED×), then the measured seconds at 1×
            Some(r) => {
                let per_s = (p.users as f64 * r).round() as u64;
                (
                    (per_s as f64 * PACED_WARMUP_S).round() as u64,
                    (per_s as f64 * paced_seconds).round() as u64,
                )
            }
        };
        let spec = Spec {
            path: p.path,
            wake: p.wake,
            users: p.users,
            rate_hz: p.rate_hz,
            warmup,
            frames,
            prefix: format!("gazecal-bench/latency-{}-{i}", std::process::id()),
            sock_dir: std::env::temp_dir().join(format!("gazecal-latency-{}-{i}", std::process::id())),
            seed: 7 + i as u64,
            background_priority: options.background_priority,
            service_config: options.service_config.clone(),
        };
        if !options.json {
            eprint!(
                "[{:>5.1}s] {:<17} {:<9} users {:>2} {:<9} … ",
                started.elapsed().as_secs_f64(),
                spec.path.name(),
                spec.wake.name(),
                spec.users,
                p.rate_hz.map_or("flat out".to_owned(), |r| format!("{r} Hz")),
            );
        }
        let row = run_row(&spec).with_context(|| format!("row {} {}", spec.path.name(), spec.wake.name()))?;
        if !options.json {
            eprintln!("p50 {} µs", row.p50_us);
        }
        load_max = load_max.max(load1());
        rows.push(row);
    }
    // Each row's floor: the iceoryx2 relay with the same hops, wake and load, from this run —
    // when rows repeat (`--paced-users` runs each paced row three times), the one measured nearest
    // in time (the earlier on a tie): the machine's floor drifts between rows.
    let snapshot = rows.clone();
    let find = |at: usize, row: &Row, floor: PathKind| {
        snapshot
            .iter()
            .enumerate()
            .filter(|(_, f)| {
                f.path == floor && f.wake == row.wake && f.users == row.users && f.rate_hz == row.rate_hz
            })
            .min_by_key(|(j, _)| (j.abs_diff(at), *j))
            .map(|(_, f)| (f.p50_us, f.p99_us))
    };
    for (at, row) in rows.iter_mut().enumerate() {
        if let Some((p50, p99)) = find(at, row, row.path.floor()) {
            row.raw_relay_p50_us = Some(p50);
            row.raw_relay_p99_us = Some(p99);
        }
        if let Some((p50, p99)) = find(at, row, row.path.bare_floor()) {
            row.gaze_only_relay_p50_us = Some(p50);
            row.gaze_only_relay_p99_us = Some(p99);
        }
    }
    let cpu = rows
        .iter()
        .find(|r| {
            r.path == PathKind::Corrected
                && r.wake == WakeKind::Blocking
                && r.users == 64
                && r.rate_hz.is_some()
        })
        .and_then(|r| r.service_cpu_percent);
    let cpuinfo = read("/proc/cpuinfo");
    let doc = Document {
        machine: Machine {
            cpus: std::thread::available_parallelism().map_or(0, |n| n.get()),
            cpu_model: cpuinfo
                .lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map_or(String::new(), |s| s.trim().to_owned()),
            hypervisor: cpuinfo
                .lines()
                .any(|l| l.starts_with("flags") && l.contains(" hypervisor")),
            kernel: read("/proc/sys/kernel/osrelease").trim().to_owned(),
            load_average_start: load_start,
            load_average_end: loadavg(),
            load_average_1min_max: load_max,
            note: "shared virtual machine; one row at a time; other work on the machine is not controlled",
        },
        mode: if options.quick { "quick" } else { "full" },
        background_priority: options.background_priority,
        service_config: options.service_config.clone(),
        rows,
        service_cpu_percent_64_users_blocking: cpu,
    };
    if options.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print_table(&doc, started.elapsed());
    }
    Ok(())
}

fn print_table(doc: &Document, took: Duration) {
    let m = &doc.machine;
    println!(
        "machine: {} CPUs ({}), kernel {}, hypervisor {}; load average {} → {} (1-min max {:.2}); {} mode, {:.0} s",
        m.cpus,
        m.cpu_model,
        m.kernel,
        m.hypervisor,
        m.load_average_start,
        m.load_average_end,
        m.load_average_1min_max,
        doc.mode,
        took.as_secs_f64()
    );
    println!(
        "{:<17} {:<9} {:>5} {:>8} {:>7} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} {:>6} {:>6} {:>6} {:>6} {:>7}",
        "path",
        "wake",
        "users",
        "rate",
        "frames",
        "p50 µs",
        "p99 µs",
        "p99.9 µs",
        "max µs",
        "floor50",
        "floor99",
        "lost",
        "calib",
        "cpu%",
        "c-thr%",
        "µs/fr"
    );
    let opt = |x: Option<f64>| x.map_or("-".to_owned(), |v| format!("{v:.1}"));
    for r in &doc.rows {
        println!(
            "{:<17} {:<9} {:>5} {:>8} {:>7} {:>8.1} {:>8.1} {:>8.1} {:>9.1} {:>8} {:>8} {:>6} {:>6.2} {:>6} {:>6} {:>7}",
            r.path.name(),
            r.wake.name(),
            r.users,
            r.rate_hz.map_or("flat".to_owned(), |h| format!("{h} Hz")),
            r.frames,
            r.p50_us,
            r.p99_us,
            r.p99_9_us,
            r.max_us,
            opt(r.raw_relay_p50_us),
            opt(r.raw_relay_p99_us),
            r.lost,
            r.calibrated_share,
            opt(r.service_cpu_percent),
            opt(r.calib_thread_cpu_percent),
            r.middle_cpu_us_per_frame.map_or("-".to_owned(), |v| format!("{v:.2}")),
        );
    }
    println!(
        "service CPU, 64 users at 30 Hz, blocking: {} % of one core",
        opt(doc.service_cpu_percent_64_users_blocking)
    );
    println!("what spins:");
    let mut seen = Vec::new();
    for r in &doc.rows {
        let key = format!("{} {}: {}", r.path.name(), r.wake.name(), r.spinning);
        if !seen.contains(&key) {
            println!("  {key}");
            seen.push(key);
        }
    }
}

/// A child of this binary in one role, its stdout read line by line.
struct Proc {
    name: &'static str,
    child: Child,
    out: BufReader<ChildStdout>,
}

impl Proc {
    fn start(role: &'static str, spec: &Spec) -> Result<Proc> {
        let exe = std::env::current_exe().context("current_exe")?;
        let mut child = Command::new(exe)
            .args(["--role", role, "--spec", &serde_json::to_string(spec)?])
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("cannot start the {role}"))?;
        let out = BufReader::new(child.stdout.take().context("stdout")?);
        Ok(Proc {
            name: role,
            child,
            out,
        })
    }

    /// The next line starting with `tag`, with the tag removed.
    fn expect(&mut self, tag: &str) -> Result<String> {
        let mut line = String::new();
        loop {
            line.clear();
            if self.out.read_line(&mut line)? == 0 {
                bail!("the {} exited before saying {tag}", self.name);
            }
            if let Some(rest) = line.trim_end().strip_prefix(tag) {
                return Ok(rest.trim().to_owned());
            }
        }
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGINT, then SIGKILL after `grace`.
    fn stop(&mut self, grace: Duration) -> Result<()> {
        if self.child.try_wait()?.is_none() {
            // SAFETY: signals our own child.
            unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
        }
        let started = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait()? {
                if !status.success() {
                    eprintln!("warning: the {} exited with {status}", self.name);
                }
                return Ok(());
            }
            if started.elapsed() > grace {
                eprintln!("warning: the {} did not stop; killed", self.name);
                let _ = self.child.kill();
                let _ = self.child.wait();
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A process's CPU use so far, read at one moment.
#[derive(Debug, Clone, Copy)]
struct CpuSnapshot {
    /// utime + stime of all its threads, seconds (10 ms ticks).
    all_s: f64,
    /// utime + stime of its calibration thread, seconds.
    calib_s: f64,
    /// Time on CPU of its other threads, ns (the first field of each thread's `schedstat`).
    serving_ns: u64,
}

/// The CPU use of process `pid`, one pass over its threads. A thread that exited meanwhile has
/// no files any more: skipped.
fn cpu_snapshot(pid: u32) -> Option<CpuSnapshot> {
    let mut snapshot = CpuSnapshot {
        all_s: stat_seconds(&format!("/proc/{pid}/stat"))?,
        calib_s: 0.0,
        serving_ns: 0,
    };
    for task in std::fs::read_dir(format!("/proc/{pid}/task")).ok()?.flatten() {
        let dir = task.path();
        if read(&dir.join("comm").to_string_lossy()).trim() == gazecal_service::CALIB_THREAD {
            snapshot.calib_s += stat_seconds(&dir.join("stat").to_string_lossy()).unwrap_or(0.0);
            continue;
        }
        let schedstat = read(&dir.join("schedstat").to_string_lossy());
        if let Some(ns) = schedstat
            .split_whitespace()
            .next()
            .and_then(|f| f.parse::<u64>().ok())
        {
            snapshot.serving_ns += ns;
        }
    }
    Some(snapshot)
}

/// utime + stime from a `stat` file, seconds.
fn stat_seconds(path: &str) -> Option<f64> {
    let stat = read(path);
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Some((utime + stime) / ticks)
}

fn run_row(spec: &Spec) -> Result<Row> {
    if spec.path.is_unix() {
        std::fs::create_dir_all(&spec.sock_dir)?;
    }
    let result = run_processes(spec);
    if spec.path.is_unix() {
        let _ = std::fs::remove_dir_all(&spec.sock_dir);
    }
    // Every process of the row has exited; anything left under the prefix is a leak.
    if let Ok(left) = gazecal_clients::transport::services_with_prefix(&spec.prefix) {
        if !left.is_empty() {
            if let Ok(node) = gazecal_clients::transport::node("bench-latency-cleanup") {
                drop(node);
            }
            let still = gazecal_clients::transport::services_with_prefix(&spec.prefix).unwrap_or_default();
            if !still.is_empty() {
                eprintln!("warning: services left in shared memory: {still:?}");
            }
        }
    }
    result
}

/// Waits until the service has opened all its ports (the parameter event service is among the
/// last it creates).
fn wait_for_service(spec: &Spec, service: &Proc) -> Result<()> {
    let names = gazecal_ipc_types::ServiceNames::new(&spec.prefix)?;
    let started = Instant::now();
    while !gazecal_clients::transport::exists(names.params(), iceoryx2::prelude::MessagingPattern::Event)? {
        if started.elapsed() > Duration::from_secs(20) {
            bail!("the service (pid {}) did not come up", service.pid());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // and the control server after it
    std::thread::sleep(Duration::from_millis(20));
    Ok(())
}

fn run_processes(spec: &Spec) -> Result<Row> {
    // The service first: it creates its services with the shared QoS (a consumer creating
    // an event service first would give it iceoryx2's smaller defaults).
    let service = if spec.path.has_service() {
        let service = Proc::start("service", spec)?;
        wait_for_service(spec, &service)?;
        Some(service)
    } else {
        None
    };
    let mut consumer = Proc::start("consumer", spec)?;
    consumer.expect("READY")?;
    let middle = if service.is_some() {
        service
    } else if spec.path.has_relay() {
        let mut relay = Proc::start("relay", spec)?;
        relay.expect("READY")?;
        Some(relay)
    } else {
        None
    };
    let middle_pid = middle.as_ref().map(Proc::pid);
    let mut estimator = Proc::start("estimator", spec)?;
    estimator.expect("START")?;
    estimator.expect("MEASURE")?;
    let (cpu0, t0) = (middle_pid.and_then(cpu_snapshot), Instant::now());
    let end: EstimatorReport = serde_json::from_str(&estimator.expect("END")?)?;
    let (cpu1, t1) = (middle_pid.and_then(cpu_snapshot), Instant::now());
    let result: ConsumerReport = serde_json::from_str(&consumer.expect("RESULT")?)?;
    estimator.stop(Duration::from_secs(5))?;
    consumer.stop(Duration::from_secs(5))?;
    if let Some(mut m) = middle {
        m.stop(Duration::from_secs(5))?;
    }
    let percent = |a: f64, b: f64| ((b - a) / (t1 - t0).as_secs_f64() * 1000.0).round() / 10.0;
    let (service_cpu_percent, calib_cpu_percent) = match (cpu0, cpu1) {
        (Some(a), Some(b)) if spec.path.has_service() => (
            Some(percent(a.all_s, b.all_s)),
            Some(percent(a.calib_s, b.calib_s)),
        ),
        _ => (None, None),
    };
    let middle_cpu_us_per_frame = match (cpu0, cpu1) {
        (Some(a), Some(b)) if result.measured > 0 => {
            let ns = b.serving_ns.saturating_sub(a.serving_ns) as f64;
            Some((ns / result.measured as f64 / 10.0).round() / 100.0)
        }
        _ => None,
    };
    let _ = std::io::stderr().flush();
    Ok(Row {
        path: spec.path,
        wake: spec.wake,
        users: spec.users,
        rate_hz: spec.rate_hz,
        frames: result.measured,
        p50_us: result.p50_us,
        p99_us: result.p99_us,
        p99_9_us: result.p99_9_us,
        max_us: result.max_us,
        raw_relay_p50_us: None,
        raw_relay_p99_us: None,
        gaze_only_relay_p50_us: None,
        gaze_only_relay_p99_us: None,
        mean_us: result.mean_us,
        lost: result.lost,
        ack_timeouts: end.ack_timeouts,
        calibrated_share: (result.calibrated_share * 1000.0).round() / 1000.0,
        max_params_generation: result.max_params_generation,
        service_cpu_percent,
        calib_thread_cpu_percent: calib_cpu_percent,
        middle_cpu_us_per_frame,
        seconds: (end.seconds * 100.0).round() / 100.0,
        spinning: spec.spinning(),
    })
}
