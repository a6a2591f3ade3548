//! One 30 Hz tick of the service's IPC thread at 64 users, in-process and
//! without its ports: 64 target updates and 64 gaze frames through
//! `gazecal_service::hot::HotState` — validation, the input guard, the
//! registry, the correction, the VFOA among 64 targets and the forwarding to
//! the calibration thread — then the drain of its queue, timed with the tick
//! (as before the tick moved to `benches/tick.rs`). This is the work the
//! latency bench's relay floor does not do, which every frame of a tick pays
//! at 64 users (`benches/README.md`, "Why path 1 pays for the whole tick").
//! Half the users are calibrated, as in the latency bench's rows. Two scenes:
//! `64_users`, each meeting's table 1 cm higher than the one before, and
//! `64_users_collinear`, every table at the same height, so that half the
//! viewers (those looking along x) see the same seats of every later
//! meeting exactly behind the person they look at: exact ties, which the
//! VFOA settles by exact distances (the costly case; the `latency` bench's
//! moving heads should make it rare; not counted). And `64_users_cold`:
//! the first scene with a buffer twice the L2 size written over before
//! every tick (untimed; meant to empty L1 and L2, not verified with cache
//! counters, which the VM of the figures does not expose; L3 is not
//! emptied) and a calibration queue of the service's size, paged in as the
//! service's. The scene and the tick are in `benches/tick.rs`;
//! `tick_after_sleep` times the same tick after the 33 ms sleep of a live
//! 30 Hz service.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use gazecal_benches::tick::{self, Ticks, USERS};
use gazecal_service::hot::{HotState, KnownParams};
use std::hint::black_box;

fn tick(c: &mut Criterion) {
    let mut group = c.benchmark_group("hot_tick");
    tick_in(&mut group, "64_users", 0.01, Caches::Warm);
    tick_in(&mut group, "64_users_collinear", 0.0, Caches::Warm);
    tick_in(&mut group, "64_users_cold", 0.01, Caches::Cold);
    group.finish();
}

/// What the caches hold when a tick starts.
#[derive(Clone, Copy)]
enum Caches {
    /// Whatever the previous tick left (criterion's loop), with a queue of
    /// 256 messages.
    Warm,
    /// A buffer of twice the L2 size written over before each tick (to
    /// empty L1 and L2), and a queue of the service's size.
    Cold,
}

/// Bytes written over between cold ticks: twice the 2 MiB L2 of the
/// machines the figures come from.
const EVICT_BYTES: usize = 4 << 20;

/// Benchmarks a tick as `name` in the scene whose tables rise by `lift`
/// metres per meeting.
fn tick_in(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    lift: f64,
    caches: Caches,
) {
    let queue = match caches {
        Caches::Warm => 4 * USERS,
        Caches::Cold => gazecal_service::RING,
    };
    let config = tick::config();
    let (mut to_calib, from_hot) = rtrb::RingBuffer::new(queue);
    // As the service does (a first touch of the queue's pages is a fault).
    gazecal_service::page_in(&mut to_calib);
    let mut state = HotState::new(&config, KnownParams::new(), &mut to_calib);
    let mut ticks = Ticks::new(lift, from_hot);
    if let Err(e) = ticks.prepare(&mut state) {
        panic!("{name}: {e}");
    }
    match caches {
        // A tick and the calibration thread's drain of what it forwarded.
        Caches::Warm => group.bench_function(name, |b| b.iter(|| (ticks.run(&mut state), ticks.drain()))),
        Caches::Cold => {
            let mut evict = vec![0u64; EVICT_BYTES / 8];
            let mut round = 0u64;
            group.bench_function(name, |b| {
                b.iter_batched(
                    || {
                        round += 1;
                        evict.iter_mut().for_each(|w| *w = w.wrapping_add(round));
                        black_box(&evict);
                    },
                    |()| (ticks.run(&mut state), ticks.drain()),
                    BatchSize::PerIteration,
                )
            })
        }
    };
    if let Err(e) = tick::check(&state) {
        panic!("{name}: {e}");
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = tick
}
criterion_main!(benches);
