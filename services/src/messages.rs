//! What the IPC thread and the calibration thread tell each other, through
//! two wait-free single-producer single-consumer rings (no lock either side
//! could hold). All `Copy`, fixed size: nothing is allocated to send one.

use crate::registry::SlotRef;
use gazecal_ipc_types::{
    ActionEvent, ControlRequest, CorrectedGaze, GazeFrame, Id, ModelParams, SpeechEvent, Status,
    TargetUpdate, Watermark,
};

/// IPC thread → calibration thread.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
pub enum Inbound {
    /// A validated gaze frame of a served user.
    Frame {
        /// The frame.
        frame: GazeFrame,
        /// Its user's slot.
        slot: SlotRef,
        /// CLOCK_MONOTONIC ns when the service received it.
        receive_ns: u64,
    },
    /// A validated target update.
    Target(TargetUpdate),
    /// A validated speech change.
    Speech(SpeechEvent),
    /// A validated grasp or release.
    Action(ActionEvent),
    /// A validated watermark: a stream is complete up to its time.
    Watermark(Watermark),
    /// A new user was given a slot.
    Joined {
        /// The slot.
        slot: SlotRef,
        /// The user.
        user: Id,
    },
    /// A user left or expired.
    Left {
        /// The slot freed.
        slot: SlotRef,
        /// The user.
        user: Id,
    },
    /// A control request that changes calibration state (reset, force
    /// model, refit policy, clear settings, delete); already answered by
    /// the IPC thread.
    Control(ControlRequest),
    /// A request that changes a user's settings (force model, refit
    /// policy, clear settings) for a user the IPC thread does not serve:
    /// done on what the service keeps of them (in memory, else their stored
    /// calibration) and answered with [`Outbound::Answered`], because only
    /// the calibration thread knows whether they are kept anywhere.
    ControlAway(ControlRequest),
}

/// Calibration thread → IPC thread.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
pub enum Outbound {
    /// New parameters of the user in `slot` (ignored if the slot changed
    /// hands since).
    Params {
        /// The slot.
        slot: SlotRef,
        /// The parameters.
        params: ModelParams,
    },
    /// The identity for a user deleted or reset while not served (parked,
    /// or stored by an earlier run), one generation above the last they were
    /// published with: a consumer correcting gaze itself from the `params`
    /// stream (it keeps each user's highest generation) stops using the
    /// deleted model. Published as it is; no slot takes it.
    Withdrawn(ModelParams),
    /// A corrected frame in ordered serving.
    Corrected(CorrectedGaze),
    /// What became of an [`Inbound::ControlAway`] request: `Ok` (done),
    /// `UnknownUser` (neither in memory nor stored), `Busy` (the store's
    /// writer is backed up: nothing changed) or `Internal` (the store could
    /// not be read).
    Answered {
        /// The request.
        request: ControlRequest,
        /// Its status.
        status: Status,
    },
}
