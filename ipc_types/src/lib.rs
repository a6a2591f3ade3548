//! Zero-copy payloads, validation and versioned service names for gazecal's processes.
//!
//! gazecal's live system is several processes talking over iceoryx2 shared memory: gaze
//! estimators publish [`GazeFrame`]s, a scene monitor [`TargetUpdate`]s, context detectors
//! [`SpeechEvent`]s and [`ActionEvent`]s; the calibration service subscribes to all of them and
//! publishes [`CorrectedGaze`] (corrected gaze + VFOA per frame, while anyone subscribes) and [`ModelParams`] (each user's
//! current parameters, so a consumer can correct gaze itself without a second hop), and answers
//! [`ControlRequest`]s with [`ControlResponse`]s. This crate is the contract between them and
//! nothing else: no conversions to engine or recording types (those live with the service), only
//! `iceoryx2` and `thiserror` as dependencies.
//!
//! - Every payload is `#[repr(C)]`, `Copy`, fixed-size and pointer-free, derives iceoryx2's
//!   `ZeroCopySend` with a stable type name `gazecal::<Name>V1`, has no implicit padding
//!   (explicit `reserved` fields; checked at compile time) and implements [`Payload`]
//!   (`validate`, byte view, field table).
//! - Enumerations travel as `u32` codes ([`TargetKind`], [`TargetOp`], [`Action`],
//!   [`VfoaKind`], [`ModelCode`], [`ControlOp`], [`Status`], [`RejectReason`]) so that any bit pattern a foreign
//!   process writes is a value; `validate` refuses unknown codes.
//! - Ids are [`Id`]: 32 bytes of NUL-padded UTF-8 without control characters.
//! - Service names come from [`ServiceNames`] (`<prefix>/v1/<stream>`) and every process uses the
//!   same QoS numbers from [`qos`].
//!
//! Validation is the receiver's job: a subscriber calls `validate()` on every sample from
//! another process before using it. Errors name the field and the value:
//!
//! ```
//! use gazecal_ipc_types::{GazeFrame, Id, Payload};
//!
//! let frame = GazeFrame {
//!     user: Id::new("p1").unwrap(),
//!     head_rot: [1.0, 0.0, 0.0, 0.0],
//!     gaze: [7.2, 0.0],
//!     ..GazeFrame::ZEROED
//! };
//! assert_eq!(frame.validate().unwrap_err().to_string(), "gaze[0]: 7.2 is outside [−π, π]");
//! ```
//!
//! # How a publisher process uses these types
//!
//! A gaze estimator creates one node, opens (or creates) the gaze service with the shared QoS,
//! and sends one sample per frame: loan shared memory, write the payload, send.
//!
//! ```no_run
//! use gazecal_ipc_types::{qos, GazeFrame, Id, Payload, ServiceNames, GAZE_FLAG_BLINK};
//! use iceoryx2::prelude::*;
//!
//! fn main() -> Result<(), Box<dyn core::error::Error>> {
//!     let names = ServiceNames::new("gazecal")?;
//!     // An explicit config skips the config-file lookup and its "No config file was loaded"
//!     // warning; use `Config::from_file` to deploy a tuned one.
//!     let node = NodeBuilder::new()
//!         .name(&"gaze-estimator-cam0".try_into()?)
//!         .config(&Config::default())
//!         .create::<ipc::Service>()?;
//!     let service = qos::GAZE
//!         .apply(node.service_builder(&names.gaze().try_into()?).publish_subscribe::<GazeFrame>())
//!         .open_or_create()?;
//!     let publisher = service.publisher_builder().create()?;
//!
//!     let user = Id::new("p1")?;
//!     let mut sequence = 0;
//!     while node.wait(core::time::Duration::from_millis(33)).is_ok() {
//!         sequence += 1;
//!         let frame = GazeFrame {
//!             t: sequence as f64 / 30.0,
//!             source_timestamp_ns: 0, // clock_gettime(CLOCK_MONOTONIC) in a real estimator
//!             sequence,
//!             user,
//!             eye: [0.02, 1.15, 0.0],
//!             head_rot: [1.0, 0.0, 0.0, 0.0],
//!             gaze: [0.21, -0.05],
//!             head: [0.35, 0.10],
//!             flags: if sequence % 100 == 0 { GAZE_FLAG_BLINK } else { 0 },
//!             reserved: 0,
//!         };
//!         frame.validate()?; // cheap; catches a broken estimator at the source
//!         publisher.loan_uninit()?.write_payload(frame).send()?;
//!     }
//!     Ok(())
//! }
//! ```
//!
//! A consumer that applies the correction itself subscribes to `names.params()` with
//! [`qos::PARAMS`] (history: it receives recent parameters on connecting, once the publisher
//! next sends or calls `update_connections()`), keeps the latest [`ModelParams`] per user (the
//! highest `generation`), and computes [`ModelParams::apply`] on each raw frame.
//!
//! # Python (ctypes) sketch of `GazeFrame`
//!
//! The iceoryx2 Python wheel of the same version (`pip install iceoryx2==0.10.0`) transports
//! `ctypes.Structure`s whose `type_name()` returns the Rust type name:
//!
//! ```python
//! import ctypes, time
//!
//! class GazeFrame(ctypes.Structure):
//!     _fields_ = [
//!         ("t", ctypes.c_double),
//!         ("source_timestamp_ns", ctypes.c_uint64),
//!         ("sequence", ctypes.c_uint64),
//!         ("user", ctypes.c_char * 32),       # NUL-padded UTF-8
//!         ("eye", ctypes.c_double * 3),
//!         ("head_rot", ctypes.c_double * 4),  # w, x, y, z
//!         ("gaze", ctypes.c_double * 2),      # yaw, pitch (rad, HCS)
//!         ("head", ctypes.c_double * 2),
//!         ("flags", ctypes.c_uint32),         # bit 0: blink
//!         ("reserved", ctypes.c_uint32),      # zero
//!     ]
//!
//!     @staticmethod
//!     def type_name() -> str:
//!         return "gazecal::GazeFrameV1"
//!
//! assert ctypes.sizeof(GazeFrame) == 152
//! frame = GazeFrame(t=12.033, source_timestamp_ns=time.monotonic_ns(), sequence=1,
//!                   user=b"p1", eye=(0.02, 1.15, 0.0), head_rot=(0.98, 0.0, 0.17, 0.0),
//!                   gaze=(0.21, -0.05), head=(0.35, 0.10))
//! # node.service_builder(iox2.ServiceName.new("gazecal/v1/gaze")).publish_subscribe(GazeFrame)
//! #   ... with the same QoS numbers as qos::GAZE, then loan, write `frame`, send (see the
//! #   wheel's publish_subscribe example for the exact calls).
//! ```
//!
//! In C, the same struct is the table below written with `double`, `uint64_t`, `uint32_t`,
//! `uint8_t[32]`; add `_Static_assert(sizeof(GazeFrame) == 152, "")`.
//!
//! # iceoryx2 notes for the processes
//!
//! - Pin `iceoryx2 = "=0.10.0"`: shared-memory layouts and the Python wheel must match exactly.
//! - A subscriber's `buffer_size`/`history_request` must not exceed the service's numbers (the
//!   [`qos`] constants); a subscriber that asks for history needs a buffer at least as large.
//! - A killed process leaves stale files; creating a node cleans up dead nodes
//!   (`Node::try_cleanup_dead_nodes` does it explicitly), and a test must use its own
//!   [`ServiceNames`] prefix.
#![doc = include_str!("layout.md")]
#![warn(missing_docs)]

mod error;
mod id;
mod names;
mod payload;

pub mod clock;
#[cfg(feature = "log")]
pub mod log;
pub use clock::monotonic_ns;
pub use error::{Field, PayloadError};
pub use id::{Id, IdError, ID_LEN};
pub use names::{qos, PrefixError, ServiceNames, DEFAULT_PREFIX, PROTOCOL_VERSION};
pub use payload::{
    Action, ActionEvent, ControlOp, ControlRequest, ControlResponse, CorrectedGaze, Counter, FieldLayout,
    GazeFrame, ModelCode, ModelParams, Payload, RejectReason, SpeechEvent, Status, StreamCode, TargetKind,
    TargetOp, TargetUpdate, VfoaKind, Watermark, CORRECTED_FLAG_BLINK, CORRECTED_FLAG_CALIBRATED,
    GAZE_FLAG_BLINK, MESSAGE_LEN, PARAM_BOUND, POSITION_BOUND, QUATERNION_NORM_TOLERANCE, REJECT_SLOTS,
    RESERVED_TARGET_ID, USER_PAGE_LEN,
};
