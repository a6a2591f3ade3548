//! Wall time of `gazecal eval` on a 10-minute four-person meeting (4 users ×
//! 18 000 frames): every row offline, and online with N_max = 1000 and a
//! refit every second of session time; and of its reading step alone (the
//! recording reader line by line and parsing ahead on all cores, then
//! `gazecal eval`'s reading step: reader and session adapter); and online
//! again with every refit a full search (`--cold-refits`, the in-run
//! baseline of the warm refits). Prints the median wall and CPU time of a
//! few runs.
//!
//! `cargo bench -p gazecal-benches --bench eval` (`-- --quick` for one run
//! of each).

use gazecal_engine::RefitPolicy;
use gazecal_eval::data::collect_recording;
use gazecal_eval::source::PARSE_AHEAD_LINES;
use gazecal_eval::{evaluate, EvalConfig, Mode, NoProgress};
use gazecal_recording::{RecordingReader, RecordingWriter};
use gazecal_simulator::{header, simulate, Scenario};
use std::path::PathBuf;
use std::time::Instant;

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// CPU time (user + system, all threads) of this process so far, seconds.
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return f64::NAN;
    }
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

/// Times `step` `runs` times; prints the median wall time, its extremes,
/// the median CPU time (both cores: up to twice the wall time; less
/// affected by other load on the machine than the wall time) and what the
/// last run returned.
fn time_step(name: &str, runs: usize, mut step: impl FnMut() -> Result<String, String>) {
    let (mut walls, mut cpus) = (Vec::new(), Vec::new());
    let mut last = String::new();
    for _ in 0..runs {
        let (started, cpu) = (Instant::now(), cpu_seconds());
        last = match step() {
            Ok(what) => what,
            Err(e) => {
                eprintln!("{name}: {e}");
                std::process::exit(1);
            }
        };
        walls.push(started.elapsed().as_secs_f64());
        cpus.push(cpu_seconds() - cpu);
    }
    println!(
        "{name:<40} median {:>7.3} s over {runs} runs (min {:.3}, max {:.3}), cpu {:.3} s; {last}",
        median(walls.clone()),
        walls.iter().copied().fold(f64::INFINITY, f64::min),
        walls.iter().copied().fold(0.0, f64::max),
        median(cpus),
    );
}

/// Times `gazecal eval` with `config`; reports the phases of the last run.
fn time(name: &str, runs: usize, path: &PathBuf, config: &EvalConfig) {
    time_step(name, runs, || {
        let evaluation =
            evaluate(std::slice::from_ref(path), config, &NoProgress).map_err(|e| e.to_string())?;
        let phases: Vec<String> = (evaluation.report.timings.iter())
            .map(|(p, t)| format!("{p} {t:.3}"))
            .collect();
        Ok(format!("last run: {}", phases.join(", ")))
    });
}

/// Reads the recording at `path`, `ahead` lines ahead, and counts its records.
fn count_records(path: &PathBuf, ahead: usize) -> Result<String, String> {
    let reader = RecordingReader::open(path)
        .map_err(|e| e.to_string())?
        .parse_ahead(ahead);
    let mut count = 0u64;
    for record in reader {
        record.map_err(|e| e.to_string())?;
        count += 1;
    }
    Ok(format!("{count} records"))
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let dir = match tempfile::tempdir() {
        Ok(d) => d,
        Err(e) => {
            eprintln!("temporary directory: {e}");
            std::process::exit(1);
        }
    };
    let path = dir.path().join("meeting4-600s.jsonl");
    let started = Instant::now();
    let written = RecordingWriter::create(&path).and_then(|mut w| {
        w.write_header(&header(Scenario::Meeting4, 1, Some(600.0)))?;
        simulate(Scenario::Meeting4, 1, Some(600.0), &mut |r| w.write(&r))?;
        w.finish().map(|_| ())
    });
    if let Err(e) = written {
        eprintln!("simulating: {e}");
        std::process::exit(1);
    }
    println!(
        "simulated meeting4 600 s to {} in {:.2} s",
        path.display(),
        started.elapsed().as_secs_f64()
    );
    let runs = if quick { 1 } else { 5 };
    time_step("read: records, line by line", runs, || count_records(&path, 1));
    time_step("read: records, parsed ahead", runs, || {
        count_records(&path, PARSE_AHEAD_LINES)
    });
    time_step("read: records and session adapter", runs, || {
        let defaults = EvalConfig::default();
        let users = collect_recording(&path, defaults.fps, defaults.labels, 0).map_err(|e| e.to_string())?;
        let labels: usize = users.iter().map(|u| u.weak.len()).sum();
        Ok(format!("{} users, {labels} weak labels", users.len()))
    });
    let offline = EvalConfig::default();
    time("eval offline, all rows", runs, &path, &offline);
    let online = EvalConfig {
        mode: Mode::Online,
        nmax: Some(1000),
        refit: RefitPolicy {
            every_samples: None,
            every_seconds: Some(1.0),
        },
        ..EvalConfig::default()
    };
    time(
        "eval online, all rows, nmax 1000, 1 s",
        if quick { 1 } else { 3 },
        &path,
        &online,
    );
    // The in-run baseline of the warm refits: every refit a full search.
    let mut cold = online.clone();
    cold.warm.enabled = false;
    time(
        "eval online, as above, cold refits",
        if quick { 1 } else { 3 },
        &path,
        &cold,
    );
}
