//! The simulated room (four people, who speaks, where each user looks, their estimator's
//! bias) and the rolling population of users.

use std::collections::VecDeque;

use gazecal_engine::geometry::angles_of;
use gazecal_engine::{Angles, EngineRng};
use gazecal_ipc_types::Id;
use nalgebra::Vector3;
use rand::Rng;

/// Frames per second of every user's gaze, and ticks of the session clock per second.
pub const FPS: f64 = 30.0;
/// The person targets: id and world position (metres; users sit near the origin looking
/// along +z, so every target is within the 30° physical constraint of the labels).
pub const TARGETS: [(&str, [f64; 3]); 4] = [
    ("p0", [-0.75, 1.0, 2.0]),
    ("p1", [-0.25, 1.5, 2.2]),
    ("p2", [0.3, 1.1, 2.0]),
    ("p3", [0.8, 1.6, 2.1]),
];
/// Ticks between two re-sends of the target positions.
pub const TARGET_EVERY: u64 = 15;
/// Ticks of one speaking turn (1.5 s).
pub const TURN_TICKS: u64 = 45;
/// Ticks of one glance decision (0.5 s).
pub const GLANCE_TICKS: u64 = 15;
/// Percentage of glances at someone other than the speaker.
pub const GLANCE_PERCENT: u64 = 15;
/// Percentage of blink frames.
pub const BLINK_PERCENT: u64 = 2;
/// Gaze noise per axis, degrees (standard deviation).
pub const NOISE_DEG: f64 = 0.6;
/// Shortest and longest visit, seconds.
pub const VISIT_S: (f64, f64) = (3.0, 8.0);

/// splitmix64 of two words: deterministic per-user and per-tick choices that the checker can
/// recompute from a corrected frame alone.
pub fn mix(a: u64, b: u64) -> u64 {
    let mut z = a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_add(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A hash as a number in [0, 1).
pub fn unit(h: u64) -> f64 {
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// What is fixed about a user: where their eye is, their estimator's bias, their head pose.
#[derive(Debug, Clone, Copy)]
pub struct Profile {
    /// Eye position, world frame, metres.
    pub eye: [f64; 3],
    /// Added to the true gaze `[yaw, pitch]`, radians: what calibration must learn.
    pub bias: [f64; 2],
    /// Head pose relative to the sensor `[yaw, pitch]`, radians (before a slow sway).
    pub head: [f64; 2],
}

/// User `user`'s profile, from the seed alone.
pub fn profile(seed: u64, user: usize) -> Profile {
    let h = |k: u64| unit(mix(mix(seed, user as u64), k));
    let sign = |k: u64| if h(k) < 0.5 { -1.0 } else { 1.0 };
    Profile {
        eye: [-0.2 + 0.4 * h(1), 1.1 + 0.2 * h(2), -0.1 + 0.2 * h(3)],
        bias: [
            sign(4) * (3.0 + 5.0 * h(5)).to_radians(),
            sign(6) * (2.0 + 3.0 * h(7)).to_radians(),
        ],
        head: [-0.2 + 0.4 * h(8), -0.1 + 0.2 * h(9)],
    }
}

/// The IPC id of user `user`.
pub fn user_name(user: usize) -> String {
    format!("s{user:05}")
}

/// The user of an IPC id made by [`user_name`].
pub fn user_of(id: &Id) -> Option<usize> {
    id.as_str().ok()?.strip_prefix('s')?.parse().ok()
}

/// Who speaks in each turn: never the same person twice in a row.
pub fn speaker_table(seed: u64, turns: usize) -> Vec<usize> {
    let mut table = Vec::with_capacity(turns);
    let mut current = (mix(seed, 77) % TARGETS.len() as u64) as usize;
    for turn in 0..turns {
        table.push(current);
        let step = 1 + (mix(seed ^ 0x5EED, turn as u64) % (TARGETS.len() as u64 - 1)) as usize;
        current = (current + step) % TARGETS.len();
    }
    table
}

/// The room over the run: everything the gaze of a frame depends on, except its noise.
pub struct World {
    /// Seed of the profiles and glances.
    pub seed: u64,
    /// The speaker of each turn ([`speaker_table`]).
    pub speakers: Vec<usize>,
}

impl World {
    /// Who speaks on `tick`.
    pub fn speaker(&self, tick: u64) -> usize {
        let turn = (tick / TURN_TICKS) as usize;
        self.speakers[turn.min(self.speakers.len() - 1)]
    }

    /// The target `user` looks at on `tick`: the speaker, or during a glance someone else.
    pub fn looked_at(&self, user: usize, tick: u64) -> usize {
        let speaker = self.speaker(tick);
        let h = mix(mix(self.seed, user as u64 + 1_000_000), tick / GLANCE_TICKS);
        if h % 100 < GLANCE_PERCENT {
            (speaker + 1 + ((h >> 8) % (TARGETS.len() as u64 - 1)) as usize) % TARGETS.len()
        } else {
            speaker
        }
    }

    /// True when `user` blinks on `tick` (the frame gives no label).
    pub fn is_blink(&self, user: usize, tick: u64) -> bool {
        mix(mix(self.seed, user as u64 + 2_000_000), tick) % 100 < BLINK_PERCENT
    }

    /// The true gaze direction of `user` on `tick` (head rotation is the identity, so the
    /// head coordinate system is the world's).
    pub fn true_gaze(&self, user: usize, tick: u64) -> Option<Angles> {
        let p = profile(self.seed, user);
        let target = TARGETS[self.looked_at(user, tick)].1;
        angles_of(&Vector3::new(
            target[0] - p.eye[0],
            target[1] - p.eye[1],
            target[2] - p.eye[2],
        ))
    }
}

/// A standard normal draw (Box–Muller).
pub fn gaussian(rng: &mut EngineRng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// One stay of a user.
#[derive(Debug, Clone, Copy)]
pub struct Visit {
    /// Who.
    pub user: usize,
    /// The tick they stop sending on.
    end_tick: u64,
}

/// Who is present when: visits of 3–8 s, new users arriving evenly over the first
/// [`NEW_USERS_UNTIL`] of the run (the rest of the arrivals, and all after that, are returns
/// of users seen before), never more users holding a service slot than [`SLOT_BUDGET`].
pub struct Population {
    /// The visits under way.
    pub present: Vec<Visit>,
    /// Users who left and the tick they left on, oldest first: they hold their service slot
    /// until expired, and may come back once parked.
    cooling: VecDeque<(usize, u64)>,
    /// Seen before, absent, may come back.
    available: Vec<usize>,
    /// Users seen so far (ids `0..next_new`).
    pub next_new: usize,
    users: usize,
    target: usize,
    /// Ticks a leaver keeps its slot (idle timeout plus the service's 100 ms housekeeping).
    hold_ticks: u64,
    /// Ticks before a leaver may come back (expired and parked by then).
    cool_ticks: u64,
    total_ticks: u64,
    /// Visits started so far.
    pub visits: u64,
    /// … of which returns.
    pub returns: u64,
}

/// Share of the run over which new users arrive; the rest only has returns, so that growth
/// driven by new users and growth with none can be told apart.
pub const NEW_USERS_UNTIL: f64 = 0.75;
/// Most users that may hold a service slot at once (present, or left and not yet expired):
/// the service's capacity of 64 less a margin, so that no frame is refused.
pub const SLOT_BUDGET: usize = 60;

impl Population {
    /// `target` users at once out of `users`, over `total_ticks`, with the service's idle
    /// timeout `idle_timeout_s`.
    pub fn new(users: usize, target: usize, total_ticks: u64, idle_timeout_s: f64) -> Population {
        Population {
            present: Vec::new(),
            cooling: VecDeque::new(),
            available: Vec::new(),
            next_new: 0,
            users,
            target,
            hold_ticks: ((idle_timeout_s + 0.3) * FPS).ceil() as u64,
            cool_ticks: ((idle_timeout_s + 1.5) * FPS).ceil() as u64,
            total_ticks,
            visits: 0,
            returns: 0,
        }
    }

    /// Leaves, returns and arrivals of `tick`; `joined` gets every visit that starts now
    /// and whether it is a return.
    pub fn step(&mut self, tick: u64, rng: &mut EngineRng, joined: &mut Vec<(usize, bool)>) {
        joined.clear();
        let mut i = 0;
        while i < self.present.len() {
            if self.present[i].end_tick <= tick {
                let v = self.present.swap_remove(i);
                self.cooling.push_back((v.user, tick));
            } else {
                i += 1;
            }
        }
        while self
            .cooling
            .front()
            .is_some_and(|&(_, left)| left + self.cool_ticks <= tick)
        {
            if let Some((user, _)) = self.cooling.pop_front() {
                self.available.push(user);
            }
        }
        let holding = self
            .cooling
            .iter()
            .filter(|&&(_, left)| left + self.hold_ticks > tick)
            .count();
        let new_until = (self.total_ticks as f64 * NEW_USERS_UNTIL).max(1.0) as u64;
        let quota = (self.users as u64 * (tick + 1)).div_ceil(new_until) as usize;
        while self.present.len() < self.target && self.present.len() + holding < SLOT_BUDGET {
            let new = self.next_new < self.users && (self.next_new < quota || self.available.is_empty());
            let (user, is_return) = if new {
                self.next_new += 1;
                (self.next_new - 1, false)
            } else if !self.available.is_empty() {
                let k = rng.random_range(0..self.available.len());
                (self.available.swap_remove(k), true)
            } else {
                break;
            };
            // The first crowd leaves at staggered times.
            let shortest = if tick == 0 { 0.5 } else { VISIT_S.0 };
            let seconds = rng.random_range(shortest..VISIT_S.1);
            self.present.push(Visit {
                user,
                end_tick: tick + (seconds * FPS) as u64,
            });
            self.visits += 1;
            self.returns += u64::from(is_return);
            joined.push((user, is_return));
        }
    }
}
