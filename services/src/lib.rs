//! # gazecal-service
//!
//! The live calibration service: separate processes publish gaze frames,
//! target positions, speech and manipulation events over iceoryx2 shared
//! memory; this service keeps an online calibration per person and serves,
//! for every input frame, the corrected gaze, its VFOA, the model in use,
//! the sample count and whether the user is calibrated yet (while a
//! process subscribes to that stream), plus each user's parameters for
//! consumers that correct locally.
//!
//! Two threads:
//! - the **IPC thread** ([`hot`]) owns every port and is the hot path: it
//!   corrects each frame on arrival with the latest parameters (in
//!   immediate serving, while a consumer subscribes) and never waits for
//!   anything but input;
//! - the **calibration thread** ([`calib`]) aligns the streams by time
//!   ([`align`]), runs the same session adapter as `gazecal eval`, the weak
//!   labellers and one online calibrator per user, refits on schedule and
//!   sends new parameters back.
//!
//! They talk only through two wait-free SPSC rings ([`messages`]); neither
//! can block the other.

#![deny(missing_docs)]

pub mod align;
pub mod calib;
pub mod config;
pub mod convert;
pub mod counters;
pub mod doorbell;
pub mod guard;
pub mod hot;
pub mod messages;
pub mod persist;
pub mod priority;
pub mod registry;
pub mod scene;
pub mod store;

pub use config::{ServiceConfig, Serving, StoreConfig, WakePolicy, DEFAULT_TOML};
pub use priority::BackgroundPriority;

use anyhow::Context;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Capacity of each ring between the two threads (public so that the
/// `hot_tick` and `tick_after_sleep` benches forward into a ring of the
/// service's size).
pub const RING: usize = 1 << 16;
/// The calibration thread's name (what `/proc/<pid>/task/*/comm` shows),
/// by which the latency bench tells its CPU apart.
pub const CALIB_THREAD: &str = "gazecal-calib";
/// How often a calibration thread without input looks at the clock
/// (`tick`: expiry, store flushes).
const TICK_EVERY: Duration = Duration::from_millis(20);

/// Messages the calibration thread handles in a row before it copies its
/// counters again (it does at the end of each round too).
const COUNTERS_EVERY: u32 = 64;

/// Runs the service until `stop` is set; returns once both threads ended.
pub fn run(config: ServiceConfig, stop: Arc<AtomicBool>) -> anyhow::Result<()> {
    let persist = if config.store.enabled {
        let path = config.store.resolve(&config.prefix);
        let group = Some(config.store.group.as_str()).filter(|g| !g.is_empty());
        let persist = persist::Persistence::open(
            &path,
            config.store.file_mode,
            group,
            config.store.flush_interval_s,
            config.background_priority,
        )
        .context("cannot open the calibration store (set [store] enabled = false to run without)")?;
        tracing::info!(store = %path.display(), "calibrations are kept in the store");
        Some(persist)
    } else {
        tracing::warn!("no calibration store: a restart starts every user cold");
        None
    };
    let known = match &persist {
        Some(persist) => known_params(persist)?,
        None => hot::KnownParams::new(),
    };
    let (mut to_calib, mut inbound) = rtrb::RingBuffer::new(RING);
    let (mut outbound, mut from_calib) = rtrb::RingBuffer::new(RING);
    page_in(&mut to_calib);
    page_in(&mut outbound);
    let calib_config = config.clone();
    let calib_stop = Arc::clone(&stop);
    let bell = Arc::new(doorbell::Doorbell::default());
    let calib_bell = Arc::clone(&bell);
    let counters = Arc::new(counters::SharedCounters::default());
    let calib_counters = Arc::clone(&counters);
    let calib = std::thread::Builder::new()
        .name(CALIB_THREAD.into())
        .spawn(move || {
            calib_config.background_priority.apply_or_warn();
            let mut state = calib::Calibration::with_store(calib_config, persist);
            let started = Instant::now();
            let dropped = std::cell::Cell::new(0u64);
            let mut send = |message| {
                if outbound.push(message).is_err() {
                    dropped.set(dropped.get() + 1);
                }
            };
            loop {
                let now = started.elapsed().as_secs_f64();
                let mut any = false;
                let mut handled = 0u32;
                while let Ok(message) = inbound.pop() {
                    state.handle(message, now, &mut send);
                    any = true;
                    handled += 1;
                    // A long backlog does not hide the counters meanwhile.
                    if handled.is_multiple_of(COUNTERS_EVERY) {
                        calib_counters.record_calibration(
                            &state.stats(),
                            state.store_counts(),
                            dropped.get(),
                        );
                    }
                }
                state.tick(now, &mut send);
                calib_counters.record_calibration(&state.stats(), state.store_counts(), dropped.get());
                if calib_stop.load(Ordering::Relaxed) && inbound.is_empty() {
                    state.flush(&mut send);
                    state.close_store();
                    break;
                }
                if !any {
                    // The IPC thread rings after pushing; the timeout is for
                    // `tick` (expiry, store flushes) only.
                    calib_bell.sleep(TICK_EVERY, || !inbound.is_empty());
                }
            }
            let stats = state.stats();
            tracing::info!(?stats, dropped = dropped.get(), "calibration thread done");
        })
        .context("cannot start the calibration thread")?;
    let result = hot::run(
        &config,
        &stop,
        &mut to_calib,
        &mut from_calib,
        hot::CalibLink {
            thread: calib.thread(),
            bell: &bell,
            counters,
        },
        known,
    );
    stop.store(true, Ordering::Relaxed);
    calib.thread().unpark();
    let joined = calib.join();
    let stats = result?;
    tracing::info!(?stats, "service stopped");
    if joined.is_err() {
        anyhow::bail!("the calibration thread panicked");
    }
    Ok(())
}

/// Writes zeros over every free slot of a ring without committing them,
/// so that its memory is paged in at start (public for the benches, which
/// mirror the service). Untouched, each of its pages would be faulted in by
/// the first message written to it — kernel work (a page allocated and
/// zeroed) on the hot path, a few times a tick for the first ≈ 17 s at 64
/// users and for minutes at fewer (the `tick_after_sleep` bench's first
/// version measured its cost: `benches/README.md`). Without `mlock` the
/// kernel may still reclaim the pages under memory pressure; this removes
/// the first touch.
pub fn page_in<T>(producer: &mut rtrb::Producer<T>) {
    let Ok(mut chunk) = producer.write_chunk_uninit(producer.slots()) else {
        return;
    };
    let (first, second) = chunk.as_mut_slices();
    for slot in first.iter_mut().chain(second.iter_mut()) {
        *slot = std::mem::MaybeUninit::zeroed();
    }
    // Dropped without commit: the consumer sees nothing.
}

/// Every stored user's model, for the IPC thread (see [`hot::KnownParams`]).
fn known_params(persist: &persist::Persistence) -> anyhow::Result<hot::KnownParams> {
    let fits = persist.fits().context("cannot read the stored models")?;
    let mut known = hot::KnownParams::with_capacity(fits.len() * 2);
    for (name, fit, generation, samples) in fits {
        let Ok(id) = gazecal_ipc_types::Id::new(&name) else {
            tracing::warn!(user = name, "stored user id is not a valid IPC id; skipped");
            continue;
        };
        let mut params = gazecal_ipc_types::ModelParams::identity(id);
        params.set_rows(fit.rows);
        params.model = calib::model_code(fit.model).code();
        params.sample_count = samples.min(u64::from(u32::MAX)) as u32;
        params.generation = generation;
        if params.validate().is_ok() {
            known.insert(*id.as_bytes(), params);
        }
    }
    tracing::info!(users = known.len(), "stored models loaded");
    Ok(known)
}
