//! Serving path 2: raw gaze corrected in the consumer from the published model parameters.

use foldhash::HashMap;
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::time::Duration;

use anyhow::{Context, Result};
use gazecal_ipc_types::{
    qos, CorrectedGaze, GazeFrame, Id, ModelCode, ModelParams, ServiceNames, VfoaKind, CORRECTED_FLAG_BLINK,
    CORRECTED_FLAG_CALIBRATED,
};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use tracing::warn;

use super::wake::{wait_for, Wake};
use crate::clock::monotonic_ns;
use crate::transport::{self, IpcNode};

/// Subscribes to raw `<prefix>/v1/gaze` and to `<prefix>/v1/params` (with history, so a late
/// consumer receives every user's recent parameters once the service next sends or updates its
/// connections), keeps each user's latest [`ModelParams`] (highest `generation` from the
/// service's current run; a restarted service's replace the old run's whatever their
/// generation), and turns
/// every raw frame into a [`CorrectedGaze`] computed here with [`ModelParams::apply`] — no
/// second hop through the service. Parameters are drained before each frame is corrected.
///
/// The returned sample has `corrected` = `apply(gaze, head)` with yaw wrapped into [−π, π] and
/// pitch clamped to [−π/2, π/2] (as the service does); model, sample count and generation of
/// the parameters used (identity, model none, generation 0 for a user without any);
/// `vfoa_kind` unknown (VFOA needs the scene, which only the service tracks); `receive_ns` and
/// `publish_ns` = when the frame was received and corrected here. Samples that fail
/// `validate()` are skipped and counted.
pub struct LocalCorrector {
    gaze: Subscriber<ipc::Service, GazeFrame, ()>,
    gaze_listener: Listener<ipc::Service>,
    params_subscriber: Subscriber<ipc::Service, ModelParams, ()>,
    params: ParamsTable,
    wake: Wake,
    invalid: u64,
    node: IpcNode,
}

impl LocalCorrector {
    /// Subscribes to the gaze and parameter streams under `prefix` (opening or creating them with
    /// [`qos::GAZE`] and [`qos::PARAMS`]) and listens on the `gaze` event service.
    pub fn open(prefix: &str, wake: Wake) -> Result<LocalCorrector> {
        let names = ServiceNames::new(prefix).with_context(|| format!("service prefix {prefix:?}"))?;
        let node = transport::node(&format!("gazecal-local-{}", std::process::id()))?;
        let gaze = transport::pub_sub::<GazeFrame>(&node, names.gaze(), &qos::GAZE)?
            .subscriber_builder()
            .create()
            .with_context(|| format!("cannot subscribe to {:?}", names.gaze()))?;
        let gaze_listener = transport::event(&node, names.gaze())?
            .listener_builder()
            .create()
            .with_context(|| format!("cannot listen on event service {:?}", names.gaze()))?;
        let params_subscriber = transport::pub_sub::<ModelParams>(&node, names.params(), &qos::PARAMS)?
            .subscriber_builder()
            .history_request(qos::PARAMS.history)
            .create()
            .with_context(|| format!("cannot subscribe to {:?}", names.params()))?;
        Ok(LocalCorrector {
            gaze,
            gaze_listener,
            params_subscriber,
            params: ParamsTable::default(),
            wake,
            invalid: 0,
            node,
        })
    }

    /// The next raw frame, corrected locally, waiting under the wake policy for at most
    /// `timeout`; `Ok(None)` on timeout.
    pub fn next(&mut self, timeout: Duration) -> Result<Option<CorrectedGaze>> {
        let Self {
            gaze,
            gaze_listener,
            params_subscriber,
            params,
            wake,
            invalid,
            ..
        } = self;
        wait_for(*wake, gaze_listener, timeout, || {
            poll(gaze, params_subscriber, params, invalid)
        })
    }

    /// The next queued raw frame, corrected, without waiting.
    pub fn try_next(&mut self) -> Result<Option<CorrectedGaze>> {
        poll(
            &self.gaze,
            &self.params_subscriber,
            &mut self.params,
            &mut self.invalid,
        )
    }

    /// Reads every queued parameter sample into the per-user table; returns how many were new.
    pub fn refresh_params(&mut self) -> Result<usize> {
        drain_params(&self.params_subscriber, &mut self.params, &mut self.invalid)
    }

    /// The latest parameters of `user`, if any arrived.
    pub fn params(&self, user: &Id) -> Option<&ModelParams> {
        self.params.get(user)
    }

    /// Users with parameters.
    pub fn users(&self) -> impl Iterator<Item = &Id> + '_ {
        self.params.keys()
    }

    /// Forgets every user's parameters; fresh ones arrive with the service's next
    /// publication. (A restarted service, which may count a user's generations from 1 again,
    /// needs no call: its parameters are taken whatever their generation, see
    /// [`LocalCorrector`].)
    pub fn clear_params(&mut self) {
        self.params.clear();
    }

    /// Changes the wake policy.
    pub fn set_wake(&mut self, wake: Wake) {
        self.wake = wake;
    }

    /// Samples (frames or parameters) skipped because they failed validation.
    pub fn invalid(&self) -> u64 {
        self.invalid
    }

    /// The node.
    pub fn node(&self) -> &IpcNode {
        &self.node
    }
}

fn drain_params(
    subscriber: &Subscriber<ipc::Service, ModelParams, ()>,
    table: &mut ParamsTable,
    invalid: &mut u64,
) -> Result<usize> {
    let mut fresh = 0;
    while let Some(sample) = subscriber.receive().context("cannot receive model parameters")? {
        let publisher = sample.header().publisher_id().value();
        let p = *sample;
        if let Err(e) = p.validate() {
            *invalid += 1;
            warn!("model parameters skipped: {e}");
            continue;
        }
        if table.offer(publisher, p) {
            fresh += 1;
        }
    }
    Ok(fresh)
}

/// Each user's latest parameters. Within one publisher (one run of the service) the highest
/// generation wins. A new publisher means the service restarted: its parameters for a user
/// replace the old run's whatever their generation (a restarted service counts the
/// generations of users it had not stored from 1 again), and samples of a run left behind
/// that arrive later are ignored.
#[derive(Debug, Default)]
struct ParamsTable {
    params: HashMap<Id, (u128, ModelParams)>,
    /// The newest publisher seen.
    current: Option<u128>,
    /// Publishers seen before it (the most recent few).
    retired: Vec<u128>,
}

/// Earlier publishers remembered (a service restarted this often while one consumer runs).
const RETIRED_KEPT: usize = 8;

impl ParamsTable {
    /// Takes `p` from `publisher` if it is newer than what is held for its user; true if taken.
    fn offer(&mut self, publisher: u128, p: ModelParams) -> bool {
        if self.retired.contains(&publisher) {
            return false;
        }
        match self.current {
            Some(current) if current != publisher => {
                if self.retired.len() == RETIRED_KEPT {
                    self.retired.remove(0);
                }
                self.retired.push(current);
                self.current = Some(publisher);
            }
            None => self.current = Some(publisher),
            Some(_) => {}
        }
        let newer = self
            .params
            .get(&p.user)
            .is_none_or(|(from, old)| *from != publisher || p.generation > old.generation);
        if newer {
            self.params.insert(p.user, (publisher, p));
        }
        newer
    }

    fn get(&self, user: &Id) -> Option<&ModelParams> {
        self.params.get(user).map(|(_, p)| p)
    }

    fn keys(&self) -> impl Iterator<Item = &Id> + '_ {
        self.params.keys()
    }

    fn clear(&mut self) {
        self.params.clear();
    }
}

fn poll(
    gaze: &Subscriber<ipc::Service, GazeFrame, ()>,
    params_subscriber: &Subscriber<ipc::Service, ModelParams, ()>,
    params: &mut ParamsTable,
    invalid: &mut u64,
) -> Result<Option<CorrectedGaze>> {
    while let Some(sample) = gaze.receive().context("cannot receive gaze frames")? {
        let receive_ns = monotonic_ns();
        let frame = *sample;
        drop(sample);
        if let Err(e) = frame.validate() {
            *invalid += 1;
            warn!("gaze frame skipped: {e}");
            continue;
        }
        drain_params(params_subscriber, params, invalid)?;
        return Ok(Some(correct(&frame, params.get(&frame.user), receive_ns)));
    }
    Ok(None)
}

/// The corrected gaze of `frame` under `params` (identity when `None`), stamped as received at
/// `receive_ns`; see [`LocalCorrector`] for the fields.
pub fn correct(frame: &GazeFrame, params: Option<&ModelParams>, receive_ns: u64) -> CorrectedGaze {
    let identity;
    let p = match params {
        Some(p) => p,
        None => {
            identity = ModelParams::identity(frame.user);
            &identity
        }
    };
    let [yaw, pitch] = p.apply(frame.gaze, frame.head);
    let yaw = if (-PI..=PI).contains(&yaw) {
        yaw
    } else {
        (yaw + PI).rem_euclid(TAU) - PI
    };
    let calibrated = p.model().is_ok_and(|m| m != ModelCode::None);
    let mut flags = if calibrated { CORRECTED_FLAG_CALIBRATED } else { 0 };
    if frame.is_blink() {
        flags |= CORRECTED_FLAG_BLINK;
    }
    CorrectedGaze {
        t: frame.t,
        source_timestamp_ns: frame.source_timestamp_ns,
        sequence: frame.sequence,
        user: frame.user,
        raw_gaze: frame.gaze,
        corrected: [yaw, pitch.clamp(-FRAC_PI_2, FRAC_PI_2)],
        vfoa_target: Id::EMPTY,
        vfoa_kind: VfoaKind::Unknown.code(),
        model: p.model,
        sample_count: p.sample_count,
        flags,
        receive_ns,
        publish_ns: monotonic_ns(),
        params_generation: p.generation,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gazecal_ipc_types::Payload;

    fn at(user: &str, generation: u64) -> ModelParams {
        ModelParams {
            generation,
            ..ModelParams::identity(Id::new(user).unwrap())
        }
    }

    #[test]
    fn a_run_keeps_the_highest_generation_and_a_restarted_run_replaces_it() {
        let (u1, u2) = (Id::new("u1").unwrap(), Id::new("u2").unwrap());
        let mut table = ParamsTable::default();
        assert!(table.offer(10, at("u1", 5)));
        assert!(table.offer(10, at("u2", 3)));
        assert!(!table.offer(10, at("u1", 4)), "older, same run");
        assert!(table.offer(10, at("u1", 6)));
        // The service restarted (a new publisher) and counts u1 from 1 again.
        assert!(table.offer(11, at("u1", 1)));
        assert_eq!(table.get(&u1).map(|p| p.generation), Some(1));
        assert_eq!(
            table.get(&u2).map(|p| p.generation),
            Some(3),
            "kept until the new run sends"
        );
        assert!(!table.offer(10, at("u1", 9)), "a late sample of the old run");
        assert!(!table.offer(10, at("u2", 9)));
        assert!(table.offer(11, at("u2", 1)));
        assert!(!table.offer(11, at("u1", 1)), "the same generation again");
        assert_eq!(table.get(&u1).map(|p| p.generation), Some(1));
        assert_eq!(table.keys().count(), 2);
        table.clear();
        assert!(table.get(&u1).is_none());
    }

    #[test]
    fn correct_applies_and_wraps() {
        let user = Id::new("p1").unwrap();
        let frame = GazeFrame {
            t: 1.0,
            user,
            head_rot: [1.0, 0.0, 0.0, 0.0],
            gaze: [0.2, -0.1],
            head: [0.3, 0.05],
            ..GazeFrame::ZEROED
        };
        let plain = correct(&frame, None, 5);
        assert_eq!(plain.corrected, frame.gaze);
        assert!(!plain.is_calibrated());
        plain.validate().unwrap();

        let mut p = ModelParams::identity(user);
        p.model = ModelCode::LinHeadGaze.code();
        p.generation = 3;
        p.set_rows([[1.1, 0.0, 0.2, 0.0, 0.01], [0.0, 0.9, 0.0, 0.1, -0.02]]);
        let c = correct(&frame, Some(&p), 5);
        assert_eq!(c.corrected, p.apply(frame.gaze, frame.head));
        assert!(c.is_calibrated());
        assert_eq!(c.params_generation, 3);
        c.validate().unwrap();

        p.set_rows([[1.0, 0.0, 0.0, 0.0, 2.0 * PI], [0.0, 1.0, 0.0, 0.0, 3.0]]);
        let wrapped = correct(&frame, Some(&p), 5);
        assert!(
            (wrapped.corrected[0] - 0.2).abs() < 1e-12,
            "{:?}",
            wrapped.corrected
        );
        assert_eq!(wrapped.corrected[1], FRAC_PI_2);
    }
}
