//! The hot path's own code allocates nothing: the service's IPC thread, fed
//! a simulated four-person meeting over real iceoryx2 shared memory,
//! correcting every frame and taking new parameters from the calibration
//! thread as it refits, makes no heap allocation of its own once every user
//! has joined — per frame, per context sample or per parameter handover.
//!
//! iceoryx2 0.10 itself does allocate on that thread, and this test shows
//! where: every loan of a sample to publish (`Publisher::loan_uninit`, also
//! inside `send_copy`) boxes a small shared state (48 bytes), and every
//! `WaitSet` wait that sees events collects the fired descriptors and
//! attachments into fresh `Vec`s. So the test does not demand zero
//! allocations; it samples the allocations made while serving (about one
//! in 32, at positions no periodic pattern can dodge), resolves each
//! sample's backtrace, and fails on any allocation that was not made inside
//! an iceoryx2 call — one of ours per frame would be about half of all
//! allocations and could not escape a few hundred samples.
//!
//! The same holds, and is checked the same way, for the consumer library on
//! both serving paths: `LocalCorrector` correcting raw frames with
//! parameters that change as it reads, and `CorrectedStream`.
//!
//! The counting allocator counts only on threads that set a thread-local
//! flag: the thread that runs `gazecal_service::run` (so the calibration
//! thread, which allocates when a user's sample set grows, is not counted),
//! and the consumer's calls in the second test.

use std::alloc::{GlobalAlloc, Layout, System};
use std::backtrace::Backtrace;
use std::cell::Cell;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use gazecal_clients::consumer::{correct, CorrectedStream, LocalCorrector, Wake};
use gazecal_clients::convert::{to_payload, Outgoing};
use gazecal_clients::transport;
use gazecal_ipc_types::{qos, GazeFrame, Id, ModelCode, ModelParams, ServiceNames, StreamCode, Watermark};
use gazecal_recording::Record;
use gazecal_service::{BackgroundPriority, ServiceConfig, WakePolicy};
use gazecal_simulator::Scenario;

mod common;

use common::Input;

/// Counts the allocations (and reallocations) made on a thread whose
/// [`COUNTED`] flag is set while [`WINDOW`] is open, and keeps the
/// backtraces of a pseudo-random sample of them.
struct Counting;

thread_local! {
    /// Whether this thread's allocations are counted.
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

/// Whether the measured window is open.
static WINDOW: AtomicBool = AtomicBool::new(false);
/// Counted allocations in the window.
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
/// Backtraces of the sampled allocations (unresolved until printed).
static SAMPLES: Mutex<Vec<Backtrace>> = Mutex::new(Vec::new());
/// One allocation in `SAMPLE_ONE_IN` is sampled, by a hash of its number.
const SAMPLE_ONE_IN: u64 = 32;
/// At most this many backtraces are kept.
const MAX_SAMPLES: usize = 400;

fn note() {
    if !WINDOW.load(Ordering::Relaxed) || !COUNTED.try_with(Cell::get).unwrap_or(false) {
        return;
    }
    let n = ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    if !n
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .rotate_left(29)
        .is_multiple_of(SAMPLE_ONE_IN)
    {
        return;
    }
    // What capturing allocates is neither counted nor sampled.
    COUNTED.set(false);
    let backtrace = Backtrace::force_capture();
    if let Ok(mut samples) = SAMPLES.lock() {
        if samples.len() < MAX_SAMPLES {
            samples.push(backtrace);
        }
    }
    COUNTED.set(true);
}

/// The tests of this file share the counters: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

/// Opens the measured window with fresh counters.
fn open_window() {
    ALLOCATIONS.store(0, Ordering::Relaxed);
    if let Ok(mut samples) = SAMPLES.lock() {
        samples.clear();
    }
    WINDOW.store(true, Ordering::Relaxed);
}

/// Closes the window: the allocations counted in it and the sampled backtraces.
fn close_window() -> (u64, Vec<Backtrace>) {
    WINDOW.store(false, Ordering::Relaxed);
    let samples = std::mem::take(&mut *SAMPLES.lock().unwrap());
    (ALLOCATIONS.load(Ordering::Relaxed), samples)
}

/// Fails unless enough allocations were sampled to catch one of ours per
/// sample served (when there were any) and every sampled one was made
/// inside an iceoryx2 call.
fn assert_only_iceoryx2_allocates(what: &str, served: u64, allocations: u64, samples: &[Backtrace]) {
    println!(
        "{what}: {served} samples served in the window, {allocations} allocations, {} sampled",
        samples.len()
    );
    // If iceoryx2 ever stops allocating, there is nothing to sample, and
    // nothing of ours either.
    let expected = allocations / SAMPLE_ONE_IN;
    assert!(
        samples.len() as u64 >= (expected / 2).min(MAX_SAMPLES as u64 / 2),
        "{what}: {} samples of {allocations} allocations",
        samples.len()
    );
    for backtrace in samples {
        let resolved = backtrace.to_string();
        assert!(
            inside_iceoryx2(&resolved),
            "{what}: allocated outside iceoryx2 while serving:\n{resolved}"
        );
    }
}

/// Whether a resolved backtrace shows an allocation made inside an
/// iceoryx2 call: walking out from the allocator, the first frame of a
/// named crate is iceoryx2's (any of its crates), not gazecal's.
fn inside_iceoryx2(backtrace: &str) -> bool {
    for line in backtrace.lines() {
        let Some((index, symbol)) = line.trim_start().split_once(": ") else {
            continue;
        };
        if index.parse::<u32>().is_err() {
            continue;
        }
        let symbol = symbol.trim_start_matches('<');
        if symbol.starts_with("iceoryx2") {
            return true;
        }
        if symbol.starts_with("gazecal") {
            return false;
        }
    }
    false
}

// SAFETY: every call is forwarded to `System` unchanged; counting touches
// only atomics and a const-initialised thread-local without a destructor.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// The simulated meeting's payloads, in session-time order.
fn meeting(seconds: f64, seed: u64) -> Vec<Outgoing> {
    let mut out = Vec::new();
    gazecal_simulator::simulate(Scenario::Meeting4, seed, Some(seconds), &mut |record: Record| {
        if let Some(payload) = to_payload(&record)? {
            if payload.validate().is_ok() {
                out.push(payload);
            }
        }
        Ok(())
    })
    .unwrap_or_else(|e: anyhow::Error| panic!("simulating the meeting: {e:#}"));
    out
}

#[test]
fn the_ipc_thread_allocates_nothing_per_frame_context_sample_or_parameter_handover() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    const SECONDS: f64 = 90.0;
    /// Session seconds before counting starts: every user has joined and
    /// the first refits have been handed over.
    const WARM_UP_S: f64 = 30.0;
    let prefix = common::unique_prefix("alloc");
    let names = ServiceNames::new(&prefix).unwrap();
    let mut config = ServiceConfig {
        prefix: prefix.clone(),
        wake: WakePolicy::Blocking,
        // Refits must run while the test keeps both cores busy (at the
        // default `idle` they would only run on a core nobody else wants).
        background_priority: BackgroundPriority::Normal,
        ..ServiceConfig::default()
    };
    config.store.enabled = false;
    // Nobody leaves by idling while the test waits on its own side.
    config.idle_timeout_s = 3600.0;
    // Subscribed before the service starts, so that its corrected-gaze
    // publisher is connected to this consumer from its first sample.
    let mut consumer = CorrectedStream::open(&prefix, Wake::Blocking).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let service = {
        let stop = Arc::clone(&stop);
        std::thread::Builder::new()
            .name("service-ipc".into())
            .spawn(move || {
                COUNTED.set(true);
                gazecal_service::run(config, stop)
            })
            .unwrap()
    };

    let payloads = meeting(SECONDS, 11);
    let node = transport::node(&format!("alloc-test-{}", std::process::id())).unwrap();
    let mut gaze = Input::open(&node, names.gaze(), &qos::GAZE);
    let mut targets = Input::open(&node, names.targets(), &qos::TARGETS);
    let mut speech = Input::open(&node, names.speech(), &qos::SPEECH);
    let mut actions = Input::open(&node, names.actions(), &qos::ACTIONS);
    let mut clock = Input::open(&node, names.clock(), &qos::CLOCK);
    let mut sequence = 0u64;
    let mut frames_counted = 0u64;
    // Every user's parameter generation when the window opened.
    let mut counted_from: Option<HashMap<String, u64>> = None;
    let mut generation: HashMap<String, u64> = HashMap::new();
    let mut i = 0;
    while i < payloads.len() {
        // One instant: every payload at the time of the next one, then the
        // watermarks saying every stream is complete up to it.
        let t = payloads[i].t();
        let mut frames = 0;
        while i < payloads.len() && payloads[i].t() == t {
            match payloads[i] {
                Outgoing::Gaze(frame) => {
                    sequence += 1;
                    gaze.queue(GazeFrame {
                        sequence,
                        source_timestamp_ns: gazecal_ipc_types::monotonic_ns(),
                        ..frame
                    });
                    frames += 1;
                }
                Outgoing::Target(p) => targets.queue(p),
                Outgoing::Speech(p) => speech.queue(p),
                Outgoing::Action(p) => actions.queue(p),
            }
            i += 1;
        }
        for stream in [
            StreamCode::Gaze,
            StreamCode::Targets,
            StreamCode::Speech,
            StreamCode::Actions,
        ] {
            clock.queue(Watermark {
                t,
                source_timestamp_ns: gazecal_ipc_types::monotonic_ns(),
                stream: stream.code(),
                reserved: 0,
            });
        }
        if counted_from.is_none() && t >= WARM_UP_S {
            counted_from = Some(generation.clone());
            open_window();
        }
        // Context before frames, as the publishers' processes would.
        targets.flush();
        speech.flush();
        actions.flush();
        clock.flush();
        gaze.flush();
        // Every frame of the instant is served before the next is sent.
        let mut served = 0;
        while served < frames {
            let sample = consumer
                .next(Duration::from_secs(5))
                .unwrap()
                .unwrap_or_else(|| panic!("no corrected sample within 5 s at t = {t}"));
            served += 1;
            generation.insert(sample.user.as_str().unwrap().to_owned(), sample.params_generation);
            if counted_from.is_some() {
                frames_counted += 1;
            }
        }
    }
    let (allocations, samples) = close_window();
    stop.store(true, Ordering::Relaxed);
    service.join().unwrap().unwrap();
    let generation_before = counted_from.expect("the session is longer than the warm-up");

    // The window covered real work: frames served and refits handed over.
    assert!(
        frames_counted > 4_000,
        "only {frames_counted} frames in the window"
    );
    let refitted = generation
        .iter()
        .filter(|(user, g)| **g > generation_before.get(*user).copied().unwrap_or(0))
        .count();
    assert!(
        refitted >= 2,
        "parameters of only {refitted} users changed in the window: {generation_before:?} → {generation:?}"
    );
    assert_only_iceoryx2_allocates("the service's IPC thread", frames_counted, allocations, &samples);
}

/// Both serving paths on the consumer's side: a [`LocalCorrector`] (path 2)
/// correcting raw frames with parameters that change every few frames, and
/// a [`CorrectedStream`] (path 1) reading corrected samples. Only the
/// consumer's calls are counted (the test publishes on the same thread,
/// uncounted), after every user's first parameters arrived.
#[test]
fn the_consumer_library_allocates_nothing_per_sample_on_either_path() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    const FRAMES: u64 = 20_000;
    const WARM_UP: u64 = 400;
    /// A user's parameters change every this many of their frames.
    const REFIT_EVERY: u64 = 8;
    let prefix = common::unique_prefix("alloc-consumer");
    let names = ServiceNames::new(&prefix).unwrap();
    let users: Vec<Id> = (1..=4).map(|k| Id::new(&format!("p{k}")).unwrap()).collect();
    let mut local = LocalCorrector::open(&prefix, Wake::Blocking).unwrap();
    let mut stream = CorrectedStream::open(&prefix, Wake::Blocking).unwrap();
    let node = transport::node(&format!("alloc-consumer-{}", std::process::id())).unwrap();
    let gaze = Input::open(&node, names.gaze(), &qos::GAZE);
    let params = Input::open(&node, names.params(), &qos::PARAMS);
    let corrected = Input::open(&node, names.corrected(), &qos::CORRECTED);

    let mut latest: HashMap<Id, ModelParams> = HashMap::new();
    let mut served = 0u64;
    let mut updates_seen = 0u64;
    for k in 0..FRAMES {
        let user = users[(k % 4) as usize];
        let own = k / 4;
        if own % REFIT_EVERY == 0 {
            let generation = own / REFIT_EVERY + 1;
            let mut p = ModelParams::identity(user);
            p.model = ModelCode::LinGaze.code();
            p.sample_count = 100;
            p.generation = generation;
            p.params[4] = 0.01 * (generation % 7) as f64;
            p.params[9] = -0.005 * (generation % 5) as f64;
            params.send(p);
            latest.insert(user, p);
        }
        let frame = GazeFrame {
            sequence: k + 1,
            source_timestamp_ns: gazecal_ipc_types::monotonic_ns(),
            ..common::still_frame(user, k as f64 / 120.0, k + 1)
        };
        gaze.send(frame);
        let expected = latest[&user];
        corrected.send(correct(&frame, Some(&expected), 0));
        if k == WARM_UP {
            open_window();
        }
        COUNTED.set(true);
        let from_local = local.next(Duration::from_secs(5));
        let from_stream = stream.next(Duration::from_secs(5));
        COUNTED.set(false);
        let from_local = from_local
            .unwrap()
            .expect("a corrected frame within 5 s (path 2)");
        let from_stream = from_stream
            .unwrap()
            .expect("a corrected sample within 5 s (path 1)");
        // Path 2 used the parameters sent just before the frame.
        assert_eq!(from_local.sequence, k + 1);
        assert_eq!(from_local.params_generation, expected.generation, "frame {k}");
        assert_eq!(
            from_local.corrected,
            expected.apply(frame.gaze, frame.head),
            "frame {k}"
        );
        assert_eq!(from_stream.sequence, k + 1);
        if k >= WARM_UP {
            served += 2;
            updates_seen += u64::from(own % REFIT_EVERY == 0);
        }
    }
    let (allocations, samples) = close_window();
    assert!(
        updates_seen > 1_000,
        "only {updates_seen} parameter updates in the window"
    );
    assert_only_iceoryx2_allocates("the consumer library", served, allocations, &samples);
}
