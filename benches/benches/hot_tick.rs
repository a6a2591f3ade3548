//! One 30 Hz tick of the service's IPC thread at 64 users, in-process and
//! without its ports: 64 target updates and 64 gaze frames through
//! `gazecal_service::hot::HotState` — validation, the input guard, the
//! registry, the correction, the VFOA among 64 targets and the forwarding to
//! the calibration thread (its ring drained after each tick). This is the
//! work the latency bench's relay floor does not do, which every frame of a
//! tick pays at 64 users (`benches/README.md`, "Why path 1 pays for the whole
//! tick"). Half the users are calibrated, as in the latency bench's rows.
//! Sixteen four-person meetings 20 m apart along x; each person is a target
//! and looks at the next person of their meeting. Two scenes:
//! `64_users`, each meeting's table 1 cm higher than the one before, and
//! `64_users_collinear`, every table at the same height, so that half the
//! viewers (those looking along x) see the same seats of every later
//! meeting exactly behind the person they look at: exact ties, which the
//! VFOA settles by exact distances (the costly case; the `latency` bench's
//! moving heads should make it rare; not counted). And `64_users_cold`:
//! the first scene with a buffer twice the L2 size written over before
//! every tick (untimed; meant to empty L1 and L2, not verified with cache
//! counters, which the VM of the figures does not expose; L3 is not
//! emptied) and the forwarding ring of the service's size, so that each
//! tick writes to ring memory untouched for ≈ 500 ticks — the live
//! service sleeps 33 ms between ticks while other processes run, and its
//! IPC thread spends ≈ 85 µs a tick more than the relay floor, about four
//! times the warm figure (`benches/README.md`).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use gazecal_engine::geometry::{head_rotation, target_direction};
use gazecal_ipc_types::{
    monotonic_ns, GazeFrame, Id, ModelCode, ModelParams, Payload, TargetKind, TargetOp, TargetUpdate,
};
use gazecal_service::hot::{HotState, KnownParams};
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_service::ServiceConfig;
use nalgebra::Point3;
use std::hint::black_box;

const MEETINGS: usize = 16;
const USERS: usize = 4 * MEETINGS;
const HEAD: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

fn id(k: usize) -> Id {
    Id::new(&format!("m{}-p{}", k / 4, k % 4)).unwrap_or(Id::EMPTY)
}

/// Person `k`'s head, 1.2 m up plus `lift` per meeting, at a corner of
/// their meeting's 1.5 × 1.6 m table.
fn head(k: usize, lift: f64) -> [f64; 3] {
    let (dx, dz) = [(0.0, 0.0), (1.5, 0.0), (0.0, 1.6), (1.5, 1.6)][k % 4];
    let meeting = (k / 4) as f64;
    [20.0 * meeting + dx, 1.2 + lift * meeting, dz]
}

fn update(k: usize, t: f64, lift: f64) -> TargetUpdate {
    let mut u = TargetUpdate::ZEROED;
    u.t = t;
    u.id = id(k);
    u.kind = TargetKind::Person.code();
    u.op = TargetOp::Update.code();
    u.pos = head(k, lift);
    u
}

/// Person `k`'s frame at `t`, looking at the next person of the meeting.
fn frame(k: usize, t: f64, sequence: u64, lift: f64) -> GazeFrame {
    let other = k / 4 * 4 + (k + 1) % 4;
    let rotation = head_rotation(HEAD).ok();
    let gaze = rotation
        .and_then(|r| target_direction(&Point3::from(head(k, lift)), &r, &Point3::from(head(other, lift))))
        .map_or([0.0, 0.0], |g| [g.x + 0.02, g.y - 0.01]);
    GazeFrame {
        t,
        source_timestamp_ns: 0,
        sequence,
        user: id(k),
        eye: head(k, lift),
        head_rot: HEAD,
        gaze,
        head: [0.0, 0.0],
        flags: 0,
        reserved: 0,
    }
}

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
    /// Whatever the previous tick left (criterion's loop), with a ring of
    /// 256 messages.
    Warm,
    /// A buffer of twice the L2 size written over before each tick (to
    /// empty L1 and L2), and a ring of the service's size.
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
    let config = ServiceConfig {
        capacity: USERS,
        ..ServiceConfig::default()
    };
    let ring = match caches {
        Caches::Warm => 4 * USERS,
        Caches::Cold => gazecal_service::RING,
    };
    let (mut to_calib, mut from_hot) = rtrb::RingBuffer::<Inbound>::new(ring);
    let mut state = HotState::new(&config, KnownParams::new(), &mut to_calib);
    // Built once: a tick only sets times and sequence numbers.
    let updates: Vec<TargetUpdate> = (0..USERS).map(|k| update(k, 0.0, lift)).collect();
    let frames: Vec<GazeFrame> = (0..USERS).map(|k| frame(k, 0.0, 0, lift)).collect();
    let mut sequence = 0u64;
    let mut n_tick = 0u64;
    let started = std::time::Instant::now();
    let mut run_tick = |state: &mut HotState<'_>, from_hot: &mut rtrb::Consumer<Inbound>| {
        n_tick += 1;
        let t = n_tick as f64 / 30.0;
        let now_ns = monotonic_ns();
        for u in &updates {
            state.context(TargetUpdate { t, ..*u }, now_ns);
        }
        let now = started.elapsed().as_secs_f64();
        let mut published = 0;
        for f in &frames {
            sequence += 1;
            let f = GazeFrame { t, sequence, ..*f };
            if let Some(out) = state.frame(f, monotonic_ns(), now) {
                black_box(out);
                published += 1;
            }
        }
        let mut joined = Vec::new();
        while let Ok(message) = from_hot.pop() {
            if let Inbound::Joined { slot, user } = message {
                joined.push((slot, user));
            }
        }
        (published, joined)
    };
    // The first tick admits everyone; every other user gets a fitted model.
    let (published, joined) = run_tick(&mut state, &mut from_hot);
    assert_eq!((published, joined.len()), (USERS, USERS), "every frame is served");
    for (slot, user) in joined.into_iter().step_by(2) {
        let mut params = ModelParams::identity(user);
        params.model = ModelCode::LinGaze.code();
        params.sample_count = 500;
        params.generation = 1;
        params.set_rows([[0.95, 0.0, 0.0, 0.0, 0.03], [0.0, 0.9, 0.0, 0.0, -0.02]]);
        let _ = state.install(Outbound::Params { slot, params });
    }
    let (published, _) = run_tick(&mut state, &mut from_hot);
    assert_eq!(published, USERS, "every frame of the second tick is served");
    assert_eq!(state.stats().ring_full, 0);

    match caches {
        Caches::Warm => group.bench_function(name, |b| b.iter(|| run_tick(&mut state, &mut from_hot))),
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
                    |()| run_tick(&mut state, &mut from_hot),
                    BatchSize::PerIteration,
                )
            })
        }
    };
    assert_eq!(
        state.stats().rejects.counts().iter().sum::<u64>(),
        0,
        "no frame or update was refused"
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = tick
}
criterion_main!(benches);
