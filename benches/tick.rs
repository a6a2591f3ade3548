//! One 30 Hz tick of the service's IPC thread at 64 users, in-process and
//! without its ports, shared by the `hot_tick` criterion bench and the
//! `tick_after_sleep` binary: 64 target updates and 64 gaze frames through
//! `gazecal_service::hot::HotState` — validation, the input guard, the
//! registry, the correction, the VFOA among 64 targets and the forwarding to
//! the calibration thread's queue ([`Ticks::run`]), which [`Ticks::drain`]
//! empties as that thread would. This is the work the latency bench's relay
//! floor does not do.
//!
//! Sixteen four-person meetings 20 m apart along x; each person is a target
//! and looks at the next person of their meeting. Each meeting's table is
//! `lift` metres higher than the one before: with `lift` 0, half the viewers
//! (those looking along x) see the same seats of every later meeting exactly
//! behind the person they look at — exact ties, the VFOA's costly case.

use gazecal_engine::geometry::{head_rotation, target_direction};
use gazecal_ipc_types::{
    monotonic_ns, GazeFrame, Id, ModelCode, ModelParams, Payload, TargetKind, TargetOp, TargetUpdate,
};
use gazecal_service::hot::HotState;
use gazecal_service::messages::{Inbound, Outbound};
use gazecal_service::ServiceConfig;
use nalgebra::Point3;
use std::hint::black_box;

/// Meetings of the scene.
pub const MEETINGS: usize = 16;
/// Users of the scene, four per meeting.
pub const USERS: usize = 4 * MEETINGS;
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

fn update(k: usize, lift: f64) -> TargetUpdate {
    let mut u = TargetUpdate::ZEROED;
    u.id = id(k);
    u.kind = TargetKind::Person.code();
    u.op = TargetOp::Update.code();
    u.pos = head(k, lift);
    u
}

/// Person `k`'s frame, looking at the next person of the meeting.
fn frame(k: usize, lift: f64) -> GazeFrame {
    let other = k / 4 * 4 + (k + 1) % 4;
    let rotation = head_rotation(HEAD).ok();
    let gaze = rotation
        .and_then(|r| target_direction(&Point3::from(head(k, lift)), &r, &Point3::from(head(other, lift))))
        .map_or([0.0, 0.0], |g| [g.x + 0.02, g.y - 0.01]);
    GazeFrame {
        t: 0.0,
        source_timestamp_ns: 0,
        sequence: 0,
        user: id(k),
        eye: head(k, lift),
        head_rot: HEAD,
        gaze,
        head: [0.0, 0.0],
        flags: 0,
        reserved: 0,
    }
}

/// The configuration of the ticks: the service's default with room for
/// the scene's users.
pub fn config() -> ServiceConfig {
    ServiceConfig {
        capacity: USERS,
        ..ServiceConfig::default()
    }
}

/// The scene's messages and the calibration thread's end of the queue; a
/// tick only sets times and sequence numbers.
pub struct Ticks {
    updates: Vec<TargetUpdate>,
    frames: Vec<GazeFrame>,
    /// The queue's consumer end, until handed to another thread.
    from_hot: Option<rtrb::Consumer<Inbound>>,
    sequence: u64,
    n_tick: u64,
    started: std::time::Instant,
}

impl Ticks {
    /// The scene whose tables rise by `lift` metres per meeting, and the
    /// consumer end of the queue `state` forwards into.
    pub fn new(lift: f64, from_hot: rtrb::Consumer<Inbound>) -> Self {
        Ticks {
            updates: (0..USERS).map(|k| update(k, lift)).collect(),
            frames: (0..USERS).map(|k| frame(k, lift)).collect(),
            from_hot: Some(from_hot),
            sequence: 0,
            n_tick: 0,
            started: std::time::Instant::now(),
        }
    }

    /// One tick through `state`: the frames served.
    pub fn run(&mut self, state: &mut HotState<'_>) -> usize {
        self.n_tick += 1;
        let t = self.n_tick as f64 / 30.0;
        let now_ns = monotonic_ns();
        for u in &self.updates {
            state.context(TargetUpdate { t, ..*u }, now_ns);
        }
        let now = self.started.elapsed().as_secs_f64();
        let mut published = 0;
        for f in &self.frames {
            self.sequence += 1;
            let f = GazeFrame {
                t,
                sequence: self.sequence,
                ..*f
            };
            if let Some(out) = state.frame(f, monotonic_ns(), now) {
                black_box(out);
                published += 1;
            }
        }
        published
    }

    /// Empties the queue as the calibration thread would (unless its end
    /// was handed over with [`Ticks::take_queue`]): the users who joined
    /// since the last drain.
    pub fn drain(&mut self) -> Vec<(gazecal_service::registry::SlotRef, Id)> {
        let mut joined = Vec::new();
        while let Some(Ok(message)) = self.from_hot.as_mut().map(rtrb::Consumer::pop) {
            if let Inbound::Joined { slot, user } = message {
                joined.push((slot, user));
            }
        }
        joined
    }

    /// The queue's consumer end, for a thread that drains it as the
    /// calibration thread would (after [`Ticks::prepare`], which needs it).
    pub fn take_queue(&mut self) -> Option<rtrb::Consumer<Inbound>> {
        self.from_hot.take()
    }

    /// Two ticks through a fresh `state`: the first admits everyone, then
    /// every other user gets a fitted model, as in the latency bench's
    /// rows where half the users are calibrated. Fails if a frame is not
    /// served or a message is lost.
    pub fn prepare(&mut self, state: &mut HotState<'_>) -> Result<(), String> {
        let published = self.run(state);
        let joined = self.drain();
        if (published, joined.len()) != (USERS, USERS) {
            return Err(format!(
                "first tick: {published} frames served, {} joined",
                joined.len()
            ));
        }
        for (slot, user) in joined.into_iter().step_by(2) {
            let mut params = ModelParams::identity(user);
            params.model = ModelCode::LinGaze.code();
            params.sample_count = 500;
            params.generation = 1;
            params.set_rows([[0.95, 0.0, 0.0, 0.0, 0.03], [0.0, 0.9, 0.0, 0.0, -0.02]]);
            let _ = state.install(Outbound::Params { slot, params });
        }
        let published = self.run(state);
        self.drain();
        if published != USERS {
            return Err(format!("second tick: {published} frames served"));
        }
        check(state)
    }
}

/// Fails if `state` refused anything or found the calibration queue full.
pub fn check(state: &HotState<'_>) -> Result<(), String> {
    let refused: u64 = state.stats().rejects.counts().iter().sum();
    if refused != 0 || state.stats().ring_full != 0 {
        return Err(format!(
            "{refused} refused, {} lost to a full queue",
            state.stats().ring_full
        ));
    }
    Ok(())
}
