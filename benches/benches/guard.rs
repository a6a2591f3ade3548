//! The IPC thread's admission of one gaze frame, before and after the input
//! guard, in the same run: `before` is what the hot path did per frame
//! before it (validate, one registry lookup); `after` adds the guard (source
//! clock, session clock, the duplicate and rate check on the user's gate);
//! `refused_duplicate` is the path of a frame the gate refuses.
//! 64 users, frames round-robin at 30 Hz of session time.

use criterion::{criterion_group, criterion_main, Criterion};
use gazecal_ipc_types::StreamCode;
use gazecal_ipc_types::{monotonic_ns, GazeFrame, Id};
use gazecal_service::guard::{check_source_clock, InputConfig, Rejects, SessionClock, Stream, UserGate};
use gazecal_service::registry::{Lookup, Registry};
use std::hint::black_box;

const USERS: usize = 64;

fn users() -> Vec<Id> {
    (0..USERS)
        .map(|k| Id::new(&format!("m{}-p{}", k / 4, k % 4)).unwrap())
        .collect()
}

/// Frame `k` of the round-robin: user k mod 64 at session time ⌊k / 64⌋ / 30.
fn frame(ids: &[Id], k: u64, now: u64) -> GazeFrame {
    GazeFrame {
        t: (k / USERS as u64) as f64 / 30.0,
        source_timestamp_ns: now,
        sequence: k + 1,
        user: ids[(k % USERS as u64) as usize],
        eye: [0.02, 1.15, 0.0],
        head_rot: [0.98, 0.0, 0.199, 0.0],
        gaze: [0.21, -0.05],
        head: [0.35, 0.10],
        flags: 0,
        reserved: 0,
    }
}

fn admission(c: &mut Criterion) {
    let ids = users();
    let input = InputConfig::default();
    let mut group = c.benchmark_group("admit_frame");

    let mut registry = Registry::new(USERS, 30.0);
    let mut k = 0u64;
    group.bench_function("before", |b| {
        b.iter(|| {
            let now = monotonic_ns();
            let f = frame(&ids, k, now);
            k += 1;
            if f.validate().is_err() {
                return None;
            }
            match registry.lookup(f.user.as_bytes(), 1.0) {
                Lookup::Known(s) | Lookup::Joined(s) => Some(black_box(s)),
                Lookup::Refused => None,
            }
        })
    });

    let mut registry = Registry::new(USERS, 30.0);
    let mut gates = vec![UserGate::default(); USERS];
    let mut clock = SessionClock::default();
    let mut rejects = Rejects::new(1.0);
    let mut k = 0u64;
    group.bench_function("after", |b| {
        b.iter(|| {
            let now = monotonic_ns();
            let f = frame(&ids, k, now);
            k += 1;
            admit(
                &f,
                now,
                &input,
                &mut registry,
                &mut gates,
                &mut clock,
                &mut rejects,
            )
        })
    });

    // Every frame a duplicate of the user's last: refused by the gate.
    let mut registry = Registry::new(USERS, 30.0);
    let mut gates = vec![UserGate::default(); USERS];
    let mut clock = SessionClock::default();
    let mut rejects = Rejects::new(1e9);
    for k in 0..USERS as u64 {
        let now = monotonic_ns();
        admit(
            &frame(&ids, k, now),
            now,
            &input,
            &mut registry,
            &mut gates,
            &mut clock,
            &mut rejects,
        );
    }
    let mut k = 0u64;
    group.bench_function("refused_duplicate", |b| {
        b.iter(|| {
            let now = monotonic_ns();
            let f = frame(&ids, k % USERS as u64, now);
            k += 1;
            admit(
                &f,
                now,
                &input,
                &mut registry,
                &mut gates,
                &mut clock,
                &mut rejects,
            )
        })
    });
    group.finish();
    // Checked only when that bench ran (a name filter such as `-- before`
    // skips it): every frame it admitted again was refused as a duplicate.
    if k > 0 {
        assert!(rejects.count(gazecal_ipc_types::RejectReason::Duplicate) > 0);
    }
}

/// The hot path's admission of a frame, as in `services/src/hot/state.rs` (`HotState::frame`).
#[allow(clippy::too_many_arguments)]
fn admit(
    f: &GazeFrame,
    now: u64,
    input: &InputConfig,
    registry: &mut Registry,
    gates: &mut [UserGate],
    clock: &mut SessionClock,
    rejects: &mut Rejects,
) -> Option<u32> {
    if let Err(e) = f.validate() {
        rejects.invalid(&e, Stream::Gaze, Some(&f.user), now);
        return None;
    }
    let guarded = check_source_clock(f.source_timestamp_ns, now, input)
        .and_then(|()| clock.check(StreamCode::Gaze, f.t, now, input));
    if let Err(r) = guarded {
        rejects.refuse(r.reason, Stream::Gaze, Some(&f.user), &r, now);
        return None;
    }
    let slot = match registry.lookup(f.user.as_bytes(), 1.0) {
        Lookup::Known(s) => {
            if let Err(r) = gates[s.index as usize].check(f.t, f.sequence, input) {
                rejects.refuse(r.reason, Stream::Gaze, Some(&f.user), &r, now);
                return None;
            }
            s
        }
        Lookup::Joined(s) => {
            gates[s.index as usize] = UserGate::default();
            s
        }
        Lookup::Refused => return None,
    };
    gates[slot.index as usize].admit(f.t, f.sequence, input);
    clock.advance(StreamCode::Gaze, f.t, now);
    Some(black_box(slot.index))
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(4));
    targets = admission
}
criterion_main!(benches);
