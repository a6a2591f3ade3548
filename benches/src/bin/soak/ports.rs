//! The soak's iceoryx2 ports: the input streams it publishes and the corrected stream it
//! reads back.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use gazecal_clients::clock::monotonic_ns;
use gazecal_clients::outlet::{Flow, Outlet};
use gazecal_clients::transport::{self, IpcNode};
use gazecal_ipc_types::{
    qos, CorrectedGaze, GazeFrame, Id, ServiceNames, SpeechEvent, StreamCode, TargetKind, TargetOp,
    TargetUpdate, Watermark,
};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::check::Checker;
use crate::world::{World, TARGETS};

/// The soak's ports on the service's streams.
pub struct Ports {
    /// Gaze frames of every present user.
    pub gaze: Outlet<GazeFrame>,
    targets: Outlet<TargetUpdate>,
    speech: Outlet<SpeechEvent>,
    clock: Outlet<Watermark>,
    corrected: Subscriber<ipc::Service, CorrectedGaze, ()>,
}

impl Ports {
    /// Opens every port and waits (up to 30 s) until the service is connected both ways.
    pub fn open(node: &IpcNode, names: &ServiceNames) -> Result<Ports> {
        let gaze = Outlet::open(node, names.gaze(), &qos::GAZE, Flow::Lossy)?;
        let targets = Outlet::open(node, names.targets(), &qos::TARGETS, Flow::Lossy)?;
        let speech = Outlet::open(node, names.speech(), &qos::SPEECH, Flow::Lossy)?;
        let clock = Outlet::open(node, names.clock(), &qos::CLOCK, Flow::Lossy)?;
        let connect = Duration::from_secs(30);
        for ok in [
            gaze.wait_for_subscribers(node, 1, connect)?,
            targets.wait_for_subscribers(node, 1, connect)?,
            speech.wait_for_subscribers(node, 1, connect)?,
            clock.wait_for_subscribers(node, 1, connect)?,
        ] {
            if !ok {
                bail!("the service did not subscribe to the input streams within {connect:?}");
            }
        }
        let corrected_service =
            transport::pub_sub::<CorrectedGaze>(node, names.corrected(), &qos::CORRECTED)?;
        let corrected = corrected_service
            .subscriber_builder()
            .buffer_size(qos::CORRECTED.subscriber_buffer)
            .create()
            .context("cannot subscribe to the corrected stream")?;
        let started = Instant::now();
        while corrected_service.dynamic_config().number_of_publishers() < 1 {
            if started.elapsed() > connect {
                bail!("the service's corrected-gaze publisher did not appear within {connect:?}");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        corrected
            .update_connections()
            .context("cannot connect to the corrected publisher")?;
        Ok(Ports {
            gaze,
            targets,
            speech,
            clock,
            corrected,
        })
    }

    /// Every target's position at session time `t`.
    pub fn send_targets(&mut self, node: &IpcNode, t: f64) -> Result<()> {
        for (id, pos) in TARGETS {
            let update = TargetUpdate {
                t,
                id: Id::new(id).context("target id")?,
                kind: TargetKind::Person.code(),
                op: TargetOp::Update.code(),
                pos,
            };
            self.targets.send(node, || update)?;
        }
        Ok(())
    }

    /// `person` starts or stops speaking at `t`.
    pub fn send_speech(&mut self, node: &IpcNode, t: f64, person: usize, speaking: bool) -> Result<()> {
        let event = SpeechEvent {
            t,
            id: Id::new(TARGETS[person].0).context("speaker id")?,
            speaking: u8::from(speaking),
            reserved: [0; 7],
        };
        self.speech.send(node, || event)?;
        Ok(())
    }

    /// Watermarks: each of `streams` is complete up to `t`.
    pub fn send_marks(&mut self, node: &IpcNode, t: f64, streams: &[StreamCode]) -> Result<()> {
        for stream in streams {
            let mark = Watermark {
                t,
                source_timestamp_ns: monotonic_ns(),
                stream: stream.code(),
                reserved: 0,
            };
            self.clock.send(node, || mark)?;
        }
        Ok(())
    }

    /// Reads every corrected frame waiting into `checker`; returns how many.
    pub fn drain(&mut self, world: &World, checker: &mut Checker) -> Result<u64> {
        let mut n = 0;
        while let Some(sample) = self.corrected.receive().context("corrected receive")? {
            checker.corrected(world, &sample);
            n += 1;
        }
        Ok(n)
    }
}
