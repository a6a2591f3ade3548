//! The input guard of the IPC thread: what an inbound sample must satisfy
//! beyond its own `validate()` — times within bounds of the session and of
//! the service's clock, one frame per user and instant, a rate limit per
//! user — and the count of what was refused, per reason, with warnings at a
//! bounded rate.
//!
//! The rules (defaults in [`InputConfig`]):
//! - **Source clock.** A non-zero `source_timestamp_ns` is `CLOCK_MONOTONIC`
//!   of this machine (shared memory does not cross machines), so it may lag
//!   the service's clock by at most `max_age_s` (a sample that waited that
//!   long is stale) and lead it by at most `max_ahead_s`. 0 means "unknown"
//!   and is not checked.
//! - **Session time.** Session time `t` has no fixed relation to the wall
//!   clock (a replay may run at any speed), so it is checked against the
//!   session itself: it may lag the latest `t` accepted on its own stream
//!   (gaze, targets, speech, actions) by at most `max_past_s`, and lead the
//!   latest `t` accepted on any stream by at most `max_future_s` plus the
//!   wall time since that sample (so that a live session may fall silent
//!   for as long as it likes). The first sample after a start, or after
//!   every user has left, sets the reference.
//! - **Duplicates.** A user's frames must be new: `t` strictly increasing,
//!   and a non-zero `sequence` different from the last accepted one (a
//!   source that restarts its numbering is accepted as long as its time
//!   goes on).
//! - **Rate.** Each user has a token bucket of `burst` frames refilled at
//!   `rate_hz` per second *of session time*: a live source sending more
//!   often than that is throttled, a replay at any speed is not (its session
//!   time runs as fast as its frames).
//!
//! Everything is fixed-size and `Copy`; nothing here allocates or locks. A
//! warning (at most one per reason per `log_interval_s`, with the number
//! refused since the last one) goes to `tracing`, whose writer may allocate —
//! a bounded cost independent of the input rate.

use gazecal_ipc_types::{Id, PayloadError, RejectReason, StreamCode, REJECT_SLOTS};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The bounds the IPC thread enforces on inbound samples (`[input]` in the
/// configuration file; see the module doc for the rules).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InputConfig {
    /// Seconds a sample's session time may lag the latest accepted on its
    /// stream.
    pub max_past_s: f64,
    /// Seconds a sample's session time may lead the latest accepted on any
    /// stream, beyond the wall time elapsed since.
    pub max_future_s: f64,
    /// Seconds a non-zero `source_timestamp_ns` may lag the service's clock.
    pub max_age_s: f64,
    /// Seconds a `source_timestamp_ns` may lead the service's clock.
    pub max_ahead_s: f64,
    /// Frames per second of session time a user may send in the long run;
    /// 0 disables the limit. The default, 90, is 3× a nominal 30 Hz
    /// estimator: raise it for faster ones.
    pub rate_hz: f64,
    /// Frames a user may send at once beyond the rate (the bucket's size).
    pub burst: f64,
    /// Samples read from one port before the IPC thread turns to the others
    /// (so that a flooded port cannot hold up the rest).
    pub drain_per_round: usize,
    /// Seconds between two warnings about the same reason.
    pub log_interval_s: f64,
}

impl Default for InputConfig {
    fn default() -> Self {
        InputConfig {
            max_past_s: 30.0,
            max_future_s: 30.0,
            max_age_s: 10.0,
            max_ahead_s: 1.0,
            rate_hz: 90.0,
            burst: 30.0,
            drain_per_round: 256,
            log_interval_s: 1.0,
        }
    }
}

impl InputConfig {
    /// The first field out of range, with what is wrong with it.
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        for (name, value) in [
            ("input.max_past_s", self.max_past_s),
            ("input.max_future_s", self.max_future_s),
            ("input.max_age_s", self.max_age_s),
            ("input.max_ahead_s", self.max_ahead_s),
            ("input.rate_hz", self.rate_hz),
            ("input.log_interval_s", self.log_interval_s),
        ] {
            if !non_negative(value) {
                return Err((name, "must be a finite number ≥ 0"));
            }
        }
        if !(self.burst.is_finite() && self.burst >= 1.0) {
            return Err(("input.burst", "must be at least 1"));
        }
        if self.drain_per_round == 0 {
            return Err(("input.drain_per_round", "must be at least 1"));
        }
        Ok(())
    }
}

/// The input ports, as warnings name them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Gaze frames.
    Gaze = 0,
    /// Target updates.
    Targets = 1,
    /// Speech events.
    Speech = 2,
    /// Grasps and releases.
    Actions = 3,
    /// Watermarks.
    Clock = 4,
    /// Control requests.
    Control = 5,
}

impl Stream {
    /// The name used in warnings.
    pub const fn name(self) -> &'static str {
        match self {
            Stream::Gaze => "gaze",
            Stream::Targets => "targets",
            Stream::Speech => "speech",
            Stream::Actions => "actions",
            Stream::Clock => "clock",
            Stream::Control => "control",
        }
    }
}

/// Why the guard refused a sample that passed `validate()`: the reason and
/// the numbers behind it (for the warning).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refusal {
    /// The reason it is counted under.
    pub reason: RejectReason,
    /// The field at fault.
    pub field: &'static str,
    /// Its value (seconds, or a sequence number).
    pub value: f64,
    /// The bound it broke (same unit).
    pub bound: f64,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Refusal {
            field, value, bound, ..
        } = *self;
        match self.reason {
            RejectReason::TooOld => write!(f, "{field}: {value} is older than the bound {bound}"),
            RejectReason::TooFarFuture => write!(f, "{field}: {value} is beyond the bound {bound}"),
            RejectReason::Duplicate => {
                write!(f, "{field}: {value} is not newer than the user's last {bound}")
            }
            RejectReason::Throttled => write!(f, "{field}: over the rate limit of {bound} frames/s"),
            other => write!(f, "{field}: {value} ({})", other.name()),
        }
    }
}

const NS: f64 = 1e9;

/// Checks a non-zero `source_timestamp_ns` against the service's clock
/// `now_ns` (module doc, "source clock").
pub fn check_source_clock(stamp_ns: u64, now_ns: u64, config: &InputConfig) -> Result<(), Refusal> {
    if stamp_ns == 0 {
        return Ok(());
    }
    let field = "source_timestamp_ns";
    let (stamp, now) = (stamp_ns as f64 / NS, now_ns as f64 / NS);
    if stamp > now + config.max_ahead_s {
        return Err(Refusal {
            reason: RejectReason::TooFarFuture,
            field,
            value: stamp,
            bound: now + config.max_ahead_s,
        });
    }
    if stamp < now - config.max_age_s {
        return Err(Refusal {
            reason: RejectReason::TooOld,
            field,
            value: stamp,
            bound: now - config.max_age_s,
        });
    }
    Ok(())
}

/// The session's clock as the accepted samples tell it: the latest session
/// time of each data stream, and of all of them with the wall time it was
/// seen at (module doc, "session time").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionClock {
    /// Latest accepted `t` per data stream (index: [`StreamCode`] − 1); NaN
    /// before the first.
    latest: [f64; 4],
    /// Latest accepted `t` of any stream; NaN before the first.
    max: f64,
    /// `CLOCK_MONOTONIC` ns when `max` was accepted.
    max_at_ns: u64,
}

impl Default for SessionClock {
    fn default() -> Self {
        SessionClock {
            latest: [f64::NAN; 4],
            max: f64::NAN,
            max_at_ns: 0,
        }
    }
}

impl SessionClock {
    /// Checks session time `t` of a sample of data stream `stream` (a
    /// watermark is checked as the stream it speaks for) received at
    /// `now_ns`.
    pub fn check(
        &self,
        stream: StreamCode,
        t: f64,
        now_ns: u64,
        config: &InputConfig,
    ) -> Result<(), Refusal> {
        let own = self.latest[Self::index(stream)];
        if t < own - config.max_past_s {
            return Err(Refusal {
                reason: RejectReason::TooOld,
                field: "t",
                value: t,
                bound: own - config.max_past_s,
            });
        }
        let silent = now_ns.saturating_sub(self.max_at_ns) as f64 / NS;
        let bound = self.max + config.max_future_s + silent;
        if t > bound {
            return Err(Refusal {
                reason: RejectReason::TooFarFuture,
                field: "t",
                value: t,
                bound,
            });
        }
        Ok(())
    }

    /// Records an accepted sample (the first sample of a stream, and of the
    /// session, sets the reference).
    pub fn advance(&mut self, stream: StreamCode, t: f64, now_ns: u64) {
        let own = &mut self.latest[Self::index(stream)];
        if own.is_nan() || t > *own {
            *own = t;
        }
        if self.max.is_nan() || t > self.max {
            self.max = t;
            self.max_at_ns = now_ns;
        }
    }

    /// Forgets the session (after every user has left): the next sample
    /// sets the reference again.
    pub fn reset(&mut self) {
        *self = SessionClock::default();
    }

    fn index(stream: StreamCode) -> usize {
        match stream {
            StreamCode::Gaze => 0,
            StreamCode::Targets => 1,
            StreamCode::Speech => 2,
            StreamCode::Actions => 3,
        }
    }
}

/// What the guard keeps per user slot: the last accepted frame's time and
/// sequence, and the rate limiter's bucket. Reset when the slot changes
/// hands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UserGate {
    /// Session time of the last accepted frame; NaN before the first.
    last_t: f64,
    /// Its sequence (0: not numbered).
    last_sequence: u64,
    /// Frames the user may still send at once, as of `last_t`.
    tokens: f64,
}

impl Default for UserGate {
    fn default() -> Self {
        UserGate {
            last_t: f64::NAN,
            last_sequence: 0,
            tokens: 0.0,
        }
    }
}

impl UserGate {
    /// Checks a frame (`t`, `sequence`) of this user: a duplicate first, then
    /// the rate limit. Changes nothing; call [`UserGate::admit`] once the
    /// frame is accepted.
    pub fn check(&self, t: f64, sequence: u64, config: &InputConfig) -> Result<(), Refusal> {
        if self.last_t.is_nan() {
            return Ok(());
        }
        if t <= self.last_t {
            return Err(Refusal {
                reason: RejectReason::Duplicate,
                field: "t",
                value: t,
                bound: self.last_t,
            });
        }
        if sequence != 0 && sequence == self.last_sequence {
            return Err(Refusal {
                reason: RejectReason::Duplicate,
                field: "sequence",
                value: sequence as f64,
                bound: self.last_sequence as f64,
            });
        }
        if config.rate_hz > 0.0 && self.tokens_at(t, config) < 1.0 {
            return Err(Refusal {
                reason: RejectReason::Throttled,
                field: "t",
                value: t,
                bound: config.rate_hz,
            });
        }
        Ok(())
    }

    /// Records an accepted frame: it becomes the last one and takes a token.
    pub fn admit(&mut self, t: f64, sequence: u64, config: &InputConfig) {
        self.tokens = if self.last_t.is_nan() {
            config.burst - 1.0
        } else {
            self.tokens_at(t, config) - 1.0
        };
        self.last_t = t;
        self.last_sequence = sequence;
    }

    /// The bucket at session time `t` (≥ `last_t`): refilled at the rate,
    /// capped at the burst.
    fn tokens_at(&self, t: f64, config: &InputConfig) -> f64 {
        (self.tokens + (t - self.last_t) * config.rate_hz).min(config.burst)
    }
}

/// Per reason: refusals so far, and what the rate-limited warning needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rejects {
    counts: [u64; REJECT_SLOTS],
    warnings: [WarnEvery; REJECT_SLOTS],
}

/// At most one warning per interval about one kind of event, carrying the
/// number of such events since the previous warning: so a flood of them
/// costs a counter, not a log line each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WarnEvery {
    interval_ns: u64,
    since_warning: u64,
    warned_at_ns: Option<u64>,
}

impl WarnEvery {
    /// Nothing noted yet; warnings at most every `interval_s`.
    pub fn new(interval_s: f64) -> Self {
        WarnEvery {
            interval_ns: (interval_s * NS) as u64,
            since_warning: 0,
            warned_at_ns: None,
        }
    }

    /// Notes one event at `now_ns`. When a warning is due (the first event,
    /// or the interval has passed since the last warning) returns the
    /// number of events since that warning, this one included; the caller
    /// then warns.
    pub fn note(&mut self, now_ns: u64) -> Option<u64> {
        self.since_warning += 1;
        let due = match self.warned_at_ns {
            None => true,
            Some(at) => now_ns.saturating_sub(at) >= self.interval_ns,
        };
        if !due {
            return None;
        }
        self.warned_at_ns = Some(now_ns);
        Some(std::mem::take(&mut self.since_warning))
    }
}

impl Rejects {
    /// No refusal yet; warnings at most every `log_interval_s` per reason.
    pub fn new(log_interval_s: f64) -> Self {
        Rejects {
            counts: [0; REJECT_SLOTS],
            warnings: [WarnEvery::new(log_interval_s); REJECT_SLOTS],
        }
    }

    /// Refusals per reason code (index = [`RejectReason::index`]).
    pub fn counts(&self) -> &[u64; REJECT_SLOTS] {
        &self.counts
    }

    /// Refusals for `reason`.
    pub fn count(&self, reason: RejectReason) -> u64 {
        self.counts[reason.index()]
    }

    /// Counts a refusal at `now_ns`; warns (naming the stream, the sample's
    /// user or target id if it has one, and `detail`: field, value, bound)
    /// unless a warning about the same reason was given less than the
    /// interval ago. Returns whether it warned.
    pub fn refuse(
        &mut self,
        reason: RejectReason,
        stream: Stream,
        id: Option<&Id>,
        detail: &dyn fmt::Display,
        now_ns: u64,
    ) -> bool {
        let i = reason.index();
        self.counts[i] += 1;
        let Some(refused) = self.warnings[i].note(now_ns) else {
            return false;
        };
        match id {
            Some(id) => tracing::warn!(
                reason = reason.name(),
                stream = stream.name(),
                %id,
                refused,
                total = self.counts[i],
                "refused: {detail}"
            ),
            None => tracing::warn!(
                reason = reason.name(),
                stream = stream.name(),
                refused,
                total = self.counts[i],
                "refused: {detail}"
            ),
        }
        true
    }

    /// Counts a sample that failed `validate()`, under the error's reason.
    pub fn invalid(&mut self, error: &PayloadError, stream: Stream, id: Option<&Id>, now_ns: u64) -> bool {
        self.refuse(error.reason(), stream, id, error, now_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    fn config() -> InputConfig {
        InputConfig::default()
    }

    fn reason(r: Result<(), Refusal>) -> Option<RejectReason> {
        r.err().map(|e| e.reason)
    }

    #[test]
    fn source_clock_bounds() {
        let c = config(); // 10 s old, 1 s ahead
        let now = 100 * S;
        assert_eq!(reason(check_source_clock(0, now, &c)), None, "0 = unknown");
        assert_eq!(reason(check_source_clock(now, now, &c)), None);
        assert_eq!(reason(check_source_clock(now - 9 * S, now, &c)), None);
        assert_eq!(
            reason(check_source_clock(now - 11 * S, now, &c)),
            Some(RejectReason::TooOld)
        );
        assert_eq!(reason(check_source_clock(now + S / 2, now, &c)), None);
        assert_eq!(
            reason(check_source_clock(now + 2 * S, now, &c)),
            Some(RejectReason::TooFarFuture)
        );
        assert_eq!(
            reason(check_source_clock(u64::MAX, now, &c)),
            Some(RejectReason::TooFarFuture)
        );
    }

    #[test]
    fn session_clock_bounds() {
        const G: StreamCode = StreamCode::Gaze;
        const T: StreamCode = StreamCode::Targets;
        let c = config(); // 30 s past, 30 s future
        let mut clock = SessionClock::default();
        // nothing known yet: anything goes
        assert_eq!(reason(clock.check(G, 1e9, 0, &c)), None);
        clock.advance(G, 100.0, 10 * S);
        clock.advance(T, 40.0, 10 * S);
        assert_eq!(reason(clock.check(G, 71.0, 10 * S, &c)), None);
        assert_eq!(
            reason(clock.check(G, 69.0, 10 * S, &c)),
            Some(RejectReason::TooOld)
        );
        // the past bound is the stream's own: targets may be far behind gaze
        assert_eq!(reason(clock.check(T, 20.0, 10 * S, &c)), None);
        assert_eq!(
            reason(clock.check(T, 9.0, 10 * S, &c)),
            Some(RejectReason::TooOld)
        );
        // the future bound is the session's: 100 + 30 s, plus the wall time since
        assert_eq!(reason(clock.check(StreamCode::Speech, 129.0, 10 * S, &c)), None);
        assert_eq!(
            reason(clock.check(StreamCode::Speech, 131.0, 10 * S, &c)),
            Some(RejectReason::TooFarFuture)
        );
        assert_eq!(reason(clock.check(StreamCode::Speech, 131.0, 12 * S, &c)), None);
        assert_eq!(
            reason(clock.check(G, 1e9, 12 * S, &c)),
            Some(RejectReason::TooFarFuture)
        );
        // an older sample does not move the clock back
        clock.advance(G, 90.0, 11 * S);
        assert_eq!(
            reason(clock.check(G, 69.0, 11 * S, &c)),
            Some(RejectReason::TooOld)
        );
        clock.reset();
        assert_eq!(reason(clock.check(G, 0.0, 20 * S, &c)), None);
    }

    #[test]
    fn duplicates_are_refused() {
        let c = config();
        let mut gate = UserGate::default();
        assert_eq!(reason(gate.check(1.0, 5, &c)), None);
        gate.admit(1.0, 5, &c);
        assert_eq!(reason(gate.check(1.0, 6, &c)), Some(RejectReason::Duplicate));
        assert_eq!(reason(gate.check(0.9, 6, &c)), Some(RejectReason::Duplicate));
        assert_eq!(reason(gate.check(1.1, 5, &c)), Some(RejectReason::Duplicate));
        // unnumbered frames and a restarted numbering are judged by time
        assert_eq!(reason(gate.check(1.1, 0, &c)), None);
        assert_eq!(reason(gate.check(1.1, 1, &c)), None);
        gate.admit(1.1, 0, &c);
        assert_eq!(reason(gate.check(1.2, 0, &c)), None);
    }

    #[test]
    fn the_rate_limit_lets_the_rate_through_and_throttles_the_rest() {
        let c = InputConfig {
            rate_hz: 90.0,
            burst: 30.0,
            ..config()
        };
        // 30 Hz for 100 s: nothing throttled
        let mut gate = UserGate::default();
        for k in 0..3000 {
            let t = k as f64 / 30.0;
            assert_eq!(reason(gate.check(t, k + 1, &c)), None, "frame {k}");
            gate.admit(t, k + 1, &c);
        }
        // 300 Hz (10×) for 10 s: the burst, then 90 per second
        let mut gate = UserGate::default();
        let (mut accepted, mut throttled) = (0u32, 0u32);
        for k in 0..3000u64 {
            let t = k as f64 / 300.0;
            match reason(gate.check(t, k + 1, &c)) {
                None => {
                    gate.admit(t, k + 1, &c);
                    accepted += 1;
                }
                Some(RejectReason::Throttled) => throttled += 1,
                other => panic!("{other:?}"),
            }
        }
        // 30 at once + 90/s × 10 s (the last frame is at t = 9.997)
        let expected = 30.0 + 90.0 * 2999.0 / 300.0;
        assert!(
            (f64::from(accepted) - expected).abs() <= 2.0,
            "{accepted} accepted, {expected} expected"
        );
        assert_eq!(accepted + throttled, 3000);
        // rate 0: no limit
        let off = InputConfig { rate_hz: 0.0, ..c };
        let mut gate = UserGate::default();
        for k in 0..1000u64 {
            let t = k as f64 * 1e-6;
            assert_eq!(reason(gate.check(t, k + 1, &off)), None);
            gate.admit(t, k + 1, &off);
        }
    }

    #[test]
    fn a_warning_is_due_once_per_interval_and_carries_the_count_since_the_last() {
        let mut w = WarnEvery::new(1.0);
        assert_eq!(w.note(5 * S), Some(1), "the first event warns");
        for k in 1..100 {
            assert_eq!(w.note(5 * S + k), None);
        }
        assert_eq!(w.note(6 * S - 1), None, "not yet an interval");
        assert_eq!(
            w.note(6 * S),
            Some(101),
            "the 100 since the warning, and this one"
        );
        assert_eq!(w.note(6 * S + 1), None);
    }

    #[test]
    fn counts_and_rate_limited_warnings() {
        let mut r = Rejects::new(1.0);
        let id = Id::new("p1").unwrap();
        let detail = "x";
        assert!(r.refuse(RejectReason::Duplicate, Stream::Gaze, Some(&id), &detail, 5 * S));
        for k in 1..100 {
            assert!(!r.refuse(
                RejectReason::Duplicate,
                Stream::Gaze,
                Some(&id),
                &detail,
                5 * S + k
            ));
        }
        // another reason has its own budget
        assert!(r.refuse(RejectReason::BadId, Stream::Targets, None, &detail, 5 * S + 1));
        assert!(r.refuse(RejectReason::Duplicate, Stream::Gaze, None, &detail, 6 * S));
        assert_eq!(r.warnings[RejectReason::Duplicate.index()].since_warning, 0);
        assert_eq!(r.count(RejectReason::Duplicate), 101);
        assert_eq!(r.count(RejectReason::BadId), 1);
        assert_eq!(r.counts().iter().sum::<u64>(), 102);
        let e = <gazecal_ipc_types::GazeFrame as gazecal_ipc_types::Payload>::ZEROED
            .validate()
            .unwrap_err();
        r.invalid(&e, Stream::Gaze, None, 7 * S);
        assert_eq!(r.count(RejectReason::BadId), 2, "{e}");
    }

    proptest::proptest! {
        /// Any bytes a foreign process can write: validation and the guard
        /// never panic, and whatever they accept is finite and in bounds.
        #[test]
        fn any_frame_bytes_are_refused_or_admitted_without_panic(
            bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 152),
            now in proptest::prelude::any::<u64>(),
            latest in proptest::prelude::any::<f64>(),
        ) {
            use gazecal_ipc_types::{GazeFrame, Payload};
            let c = config();
            let frame = GazeFrame::from_bytes(&bytes).unwrap();
            let mut clock = SessionClock::default();
            clock.advance(StreamCode::Gaze, latest, now / 2);
            let mut gate = UserGate::default();
            let admitted = frame.validate().is_ok()
                && check_source_clock(frame.source_timestamp_ns, now, &c).is_ok()
                && clock.check(StreamCode::Gaze, frame.t, now, &c).is_ok()
                && gate.check(frame.t, frame.sequence, &c).is_ok();
            if admitted {
                proptest::prop_assert!(frame.t.is_finite() && frame.t >= 0.0);
                gate.admit(frame.t, frame.sequence, &c);
                clock.advance(StreamCode::Gaze, frame.t, now);
                // the same frame again is always a duplicate
                proptest::prop_assert_eq!(
                    gate.check(frame.t, frame.sequence, &c).map_err(|r| r.reason),
                    Err(RejectReason::Duplicate)
                );
            }
        }

        /// Whatever the times, a user's accepted frames have strictly
        /// increasing `t`, and never more than burst + rate × span of them.
        #[test]
        fn the_gate_admits_increasing_times_within_the_rate(
            times in proptest::collection::vec(0.0f64..100.0, 1..400),
        ) {
            let c = config();
            let mut gate = UserGate::default();
            let mut admitted: Vec<f64> = Vec::new();
            for (k, &t) in times.iter().enumerate() {
                if gate.check(t, k as u64 + 1, &c).is_ok() {
                    gate.admit(t, k as u64 + 1, &c);
                    admitted.push(t);
                }
            }
            proptest::prop_assert!(admitted.windows(2).all(|w| w[0] < w[1]));
            let span = admitted.last().unwrap() - admitted[0];
            proptest::prop_assert!(admitted.len() as f64 <= c.burst + c.rate_hz * span + 1e-9);
        }
    }

    #[test]
    fn config_check_names_the_field() {
        assert_eq!(config().check(), Ok(()));
        let bad = InputConfig {
            max_future_s: f64::NAN,
            ..config()
        };
        assert_eq!(bad.check().unwrap_err().0, "input.max_future_s");
        let bad = InputConfig {
            burst: 0.5,
            ..config()
        };
        assert_eq!(bad.check().unwrap_err().0, "input.burst");
        let bad = InputConfig {
            drain_per_round: 0,
            ..config()
        };
        assert_eq!(bad.check().unwrap_err().0, "input.drain_per_round");
    }
}
