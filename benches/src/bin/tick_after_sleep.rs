//! `tick_after_sleep`: the IPC thread's 64-user tick (`benches/tick.rs`, the
//! `hot_tick` bench's) timed right after a sleep, as the live service runs
//! it — woken 30 times a second, after 33 ms in which its vCPU idled or ran
//! other work — for several sleep lengths and calibration-queue sizes,
//! alternating variant by variant so that every variant sees the same
//! machine. Prints each variant's median, p90, p99 and max in µs and its
//! median's ratio to the first variant's. See `benches/README.md`
//! ("tick_after_sleep").
//!
//! ```text
//! cd benches && cargo run --release --bin tick_after_sleep -- [--ticks N] [--sleeps-ms 33,1,0] [--queues 65536,256] [--reader]
//! ```

use anyhow::{bail, Context, Result};
use clap::Parser;
use gazecal_benches::tick::{self, Ticks};
use gazecal_service::hot::{HotState, KnownParams};
use hdrhistogram::Histogram;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Times the service's 64-user tick (validation, guard, registry, correction,
/// VFOA, forwarding to the calibration thread's queue; no ports) right after a
/// sleep, for each sleep length and calibration-queue size, alternating.
///
/// Criterion's `hot_tick` runs ticks back to back, with warm caches and
/// predictors. A live service sleeps about 33 ms between 30 Hz ticks, and its IPC
/// thread spends 3.5-4.3 times criterion's figure more than a relay doing nothing:
/// this shows how much of that the sleep alone explains. Each queue is paged in
/// first, as the service's are; the queue size is the other variable because every
/// forwarded message goes to the next part of the queue (in the service, with its
/// 65 536 messages, memory last written about 500 ticks before; here a run shorter
/// than 512 ticks never wraps it, so its writes land on memory last written by
/// `page_in` at start).
#[derive(Debug, Parser)]
#[command(name = "tick_after_sleep")]
struct Cli {
    /// Ticks timed per variant (each variant's first two ticks, which admit the users
    /// and install half of them a model, are not timed).
    #[arg(long, default_value_t = 300)]
    ticks: usize,
    /// Milliseconds slept before each tick, comma-separated (33: a 30 Hz service's
    /// sleep; 0: no sleep, only the other variants' ticks in between).
    #[arg(long, value_delimiter = ',', default_values_t = [33, 1, 0])]
    sleeps_ms: Vec<u64>,
    /// Calibration-queue sizes in messages, comma-separated (65536: the service's).
    #[arg(long, value_delimiter = ',', default_values_t = [gazecal_service::RING, 256])]
    queues: Vec<usize>,
    /// Tables 1 cm higher per meeting (0: the collinear scene with exact VFOA ties).
    #[arg(long, default_value_t = 0.01)]
    lift: f64,
    /// Drain each queue on a thread of its own, woken after each tick as the service's
    /// calibration thread is (otherwise the ticking thread drains it after the timing).
    #[arg(long)]
    reader: bool,
}

/// One sleep length and queue size, with its state and timings.
struct Variant {
    sleep: Duration,
    queue: usize,
    ticks: Ticks,
    histogram: Histogram<u64>,
    reader: Option<std::thread::JoinHandle<()>>,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if cli.sleeps_ms.is_empty() || cli.queues.is_empty() || cli.ticks == 0 {
        bail!("--sleeps-ms, --queues and --ticks must not be empty or zero");
    }
    // The first tick queues a join, an update and a frame per user.
    if let Some(q) = cli.queues.iter().find(|&&q| q < 3 * tick::USERS) {
        bail!(
            "--queues: {q} cannot hold the first tick's {} messages",
            3 * tick::USERS
        );
    }
    let config = tick::config();
    let stop = Arc::new(AtomicBool::new(false));
    let (mut variants, mut producers) = (Vec::new(), Vec::new());
    for &sleep_ms in &cli.sleeps_ms {
        for &queue in &cli.queues {
            let (mut to_calib, from_hot) = rtrb::RingBuffer::new(queue);
            // As the service does: a first touch of a page is a fault (≈ 5 a
            // tick), which this bench's first version timed by mistake.
            gazecal_service::page_in(&mut to_calib);
            producers.push(to_calib);
            variants.push(Variant {
                sleep: Duration::from_millis(sleep_ms),
                queue,
                ticks: Ticks::new(cli.lift, from_hot),
                histogram: Histogram::new_with_bounds(1, 1_000_000_000, 3)?,
                reader: None,
            });
        }
    }
    let mut states: Vec<HotState<'_>> = producers
        .iter_mut()
        .map(|to_calib| HotState::new(&config, KnownParams::new(), to_calib))
        .collect();
    for (state, v) in states.iter_mut().zip(&mut variants) {
        v.ticks
            .prepare(state)
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("queue {}", v.queue))?;
        if cli.reader {
            let Some(mut from_hot) = v.ticks.take_queue() else {
                bail!("the queue was already handed over");
            };
            let stop = Arc::clone(&stop);
            v.reader = Some(std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    while let Ok(message) = from_hot.pop() {
                        std::hint::black_box(message);
                    }
                    std::thread::park_timeout(Duration::from_millis(100));
                }
            }));
        }
    }
    let total = cli.ticks * variants.len();
    let started = Instant::now();
    for n in 0..cli.ticks {
        for (state, v) in states.iter_mut().zip(&mut variants) {
            std::thread::sleep(v.sleep);
            let t0 = Instant::now();
            let served = v.ticks.run(state);
            let ns = t0.elapsed().as_nanos() as u64;
            match &v.reader {
                Some(reader) => reader.thread().unpark(),
                None => drop(v.ticks.drain()),
            }
            if served != tick::USERS {
                bail!("tick {n}: {served} of {} frames served", tick::USERS);
            }
            v.histogram.record(ns.max(1))?;
        }
        if n % 30 == 29 || n + 1 == cli.ticks {
            eprint!(
                "\r{} / {total} ticks, {:.0} s",
                (n + 1) * variants.len(),
                started.elapsed().as_secs_f64()
            );
        }
    }
    eprintln!();
    stop.store(true, Ordering::Relaxed);
    for v in &mut variants {
        if let Some(reader) = v.reader.take() {
            reader.thread().unpark();
            if reader.join().is_err() {
                bail!("a reader thread panicked");
            }
        }
    }
    for (state, v) in states.iter().zip(&variants) {
        tick::check(state)
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("queue {}", v.queue))?;
    }
    let us = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1000.0;
    let base = us(&variants[0].histogram, 0.5);
    println!(
        "{:>8}  {:>8}  {:>8}  {:>8}  {:>8}  {:>8}  {:>9}",
        "sleep ms", "queue", "p50 µs", "p90 µs", "p99 µs", "max µs", "p50 ratio"
    );
    for v in &variants {
        let h = &v.histogram;
        println!(
            "{:>8}  {:>8}  {:>8.1}  {:>8.1}  {:>8.1}  {:>8.1}  {:>9.2}",
            v.sleep.as_millis(),
            v.queue,
            us(h, 0.5),
            us(h, 0.9),
            us(h, 0.99),
            h.max() as f64 / 1000.0,
            us(h, 0.5) / base
        );
    }
    Ok(())
}
