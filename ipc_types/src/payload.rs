//! The zero-copy payloads, their enumeration codes and their validation.

use crate::error::{Field, PayloadError};
use crate::id::Id;
use core::f64::consts::{FRAC_PI_2, PI};
use core::fmt::Debug;
use iceoryx2::prelude::ZeroCopySend;

/// Largest allowed absolute value of a position coordinate, in metres.
pub const POSITION_BOUND: f64 = 1e3;
/// The id no target may have: in a session recording (and in the evaluation's annotations)
/// `"aversion"` is the VFOA of looking at no known target, so a recording refuses a target of
/// that name, and so does [`TargetUpdate::validate`].
pub const RESERVED_TARGET_ID: &str = "aversion";
/// Largest allowed absolute value of a calibration parameter ([`ModelParams::params`]). A
/// fitted gain or offset is of order 1 (angles in radians); the bound keeps every correction
/// of an in-range gaze finite (|A g + B h + c| ≤ 4·10⁶·π + 10⁶), where merely finite
/// parameters could overflow to infinity.
pub const PARAM_BOUND: f64 = 1e6;
/// Allowed deviation of a quaternion's norm from 1.
pub const QUATERNION_NORM_TOLERANCE: f64 = 0.01;

const YAW_RANGE: &str = "[−π, π]";
const PITCH_RANGE: &str = "[−π/2, π/2]";
const TIME_RANGE: &str = "[0, ∞)";
const POSITION_RANGE: &str = "[−1000, 1000]";
const PARAM_RANGE: &str = "[−10⁶, 10⁶]";

/// One field of a payload's byte layout, as generated from the struct definition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldLayout {
    /// Field name.
    pub name: &'static str,
    /// Rust type as written in the definition (`f64`, `[f64; 3]`, `Id`, …).
    pub ty: &'static str,
    /// Byte offset from the start of the payload.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
}

mod sealed {
    pub trait Sealed {}
}

/// What every payload of this crate offers. Sealed: only the types of this crate implement it,
/// since [`Payload::as_bytes`] relies on their having no padding (checked at compile time).
pub trait Payload: sealed::Sealed + Copy + Debug + PartialEq + ZeroCopySend + 'static {
    /// The iceoryx2 type name (the `#[type_name]`), e.g. `gazecal::GazeFrameV1`. A Python or C
    /// peer must announce the same name and size.
    const TYPE_NAME: &'static str;
    /// Every field in declaration (= memory) order; consecutive, no holes.
    const FIELDS: &'static [FieldLayout];
    /// The all-zero value (a valid bit pattern for every field; not necessarily a valid payload).
    const ZEROED: Self;

    /// Checks every field; see each type's `validate`.
    fn validate(&self) -> Result<(), PayloadError>;

    /// The payload's bytes, exactly as they travel through shared memory.
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: payloads are `repr(C)` with every byte belonging to a field of an integer,
        // float or byte-array type (no padding, asserted at compile time), so all
        // `size_of::<Self>()` bytes are initialised.
        unsafe { core::slice::from_raw_parts((self as *const Self).cast::<u8>(), size_of::<Self>()) }
    }

    /// Reads a payload from exactly `size_of::<Self>()` bytes (any alignment). Every bit pattern
    /// is a value of every field type, so this cannot fail except on size; call
    /// [`Payload::validate`] afterwards.
    fn from_bytes(bytes: &[u8]) -> Result<Self, PayloadError> {
        if bytes.len() != size_of::<Self>() {
            return Err(PayloadError::Size {
                expected: size_of::<Self>(),
                actual: bytes.len(),
            });
        }
        // SAFETY: the length is checked; every field type accepts every bit pattern.
        Ok(unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<Self>()) })
    }
}

/// Declares a payload struct: `repr(C)`, `Copy`, `ZeroCopySend` with a stable type name, plus
/// its [`Payload`] impl with a generated field table and a compile-time no-padding check.
macro_rules! payload {
    (
        $(#[$meta:meta])*
        type_name = $tn:literal;
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty, )*
        }
    ) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
        #[type_name($tn)]
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $ty, )*
        }

        const _: () = assert!(
            size_of::<$name>() == 0 $(+ size_of::<$ty>())*,
            concat!(stringify!($name), " has implicit padding")
        );

        impl sealed::Sealed for $name {}

        impl Payload for $name {
            const TYPE_NAME: &'static str = $tn;
            const FIELDS: &'static [FieldLayout] = &[
                $( FieldLayout {
                    name: stringify!($field),
                    ty: stringify!($ty),
                    offset: core::mem::offset_of!($name, $field),
                    size: size_of::<$ty>(),
                }, )*
            ];
            // SAFETY: all fields are integers, floats or byte arrays; all-zero is valid.
            const ZEROED: Self = unsafe { core::mem::zeroed() };

            fn validate(&self) -> Result<(), PayloadError> {
                $name::validate(self)
            }
        }
    };
}

/// Declares a `u32`-coded enumeration with `code`, `from_code` and `ALL`.
macro_rules! codes {
    (
        $(#[$meta:meta])*
        pub enum $name:ident { $( $(#[$vmeta:meta])* $variant:ident = $code:literal, )* }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u32)]
        pub enum $name { $( $(#[$vmeta])* $variant = $code, )* }

        impl $name {
            /// Every value, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant),*];

            /// The wire code.
            pub const fn code(self) -> u32 {
                self as u32
            }

            /// The value of a wire code, if known.
            pub const fn from_code(code: u32) -> Option<$name> {
                match code {
                    $( $code => Some($name::$variant), )*
                    _ => None,
                }
            }
        }
    };
}

codes! {
    /// `TargetUpdate::kind`: what a target is.
    pub enum TargetKind {
        /// A person (e.g. their nose tip).
        Person = 1,
        /// An object (e.g. a marker on it).
        Object = 2,
    }
}

codes! {
    /// `TargetUpdate::op`: a position update or the removal of a target.
    pub enum TargetOp {
        /// The target is at `pos` from `t` on (`target` record).
        Update = 1,
        /// The target is gone (`target_gone` record).
        Remove = 2,
    }
}

codes! {
    /// `ActionEvent::action`.
    pub enum Action {
        /// The hand first touches the object.
        Grasp = 1,
        /// The hand last touches the object.
        Release = 2,
    }
}

codes! {
    /// `CorrectedGaze::vfoa_kind`: the visual focus of attention.
    pub enum VfoaKind {
        /// Not estimated (e.g. blink frame, no targets known yet).
        Unknown = 0,
        /// Looking at `vfoa_target`.
        Target = 1,
        /// Looking at no known target.
        Aversion = 2,
    }
}

codes! {
    /// A calibration model code, as used in `CorrectedGaze::model`, `ModelParams::model` and the
    /// control messages. Codes 1–5 follow the engine's `ModelKind::ALL` order.
    pub enum ModelCode {
        /// No model yet: the identity (uncalibrated gaze). In `ControlOp::ForceModel` requests:
        /// back to the automatic choice.
        None = 0,
        /// `cst`.
        Cst = 1,
        /// `lin_gaze`.
        LinGaze = 2,
        /// `lin_gaze_reg`.
        LinGazeReg = 3,
        /// `lin_head_gaze`.
        LinHeadGaze = 4,
        /// `lin_head_gaze_reg`.
        LinHeadGazeReg = 5,
    }
}

impl ModelCode {
    /// The engine's snake_case model name (`"none"` for [`ModelCode::None`]).
    pub const fn name(self) -> &'static str {
        match self {
            ModelCode::None => "none",
            ModelCode::Cst => "cst",
            ModelCode::LinGaze => "lin_gaze",
            ModelCode::LinGazeReg => "lin_gaze_reg",
            ModelCode::LinHeadGaze => "lin_head_gaze",
            ModelCode::LinHeadGazeReg => "lin_head_gaze_reg",
        }
    }

    /// The code of a model name, if known.
    pub fn from_name(name: &str) -> Option<ModelCode> {
        ModelCode::ALL.iter().copied().find(|m| m.name() == name)
    }
}

codes! {
    /// `ControlRequest::op`.
    pub enum ControlOp {
        /// One page of users (from `offset`): ids, model codes, sample counts.
        ListUsers = 1,
        /// One user: model code, sample count and current parameters, and their gaze frames
        /// admitted and refused per reason since they joined (`received`, `rejects`).
        GetUser = 2,
        /// Forget a user's samples and parameters.
        ResetUser = 3,
        /// Fix a user's model to `model` (1–5), or back to automatic choice (`model` = 0).
        ForceModel = 4,
        /// Set the refit policy of `user`, or, when `user` is empty, of every user the service
        /// serves or holds in memory (users parked in the calibration store keep theirs; users
        /// who join later start with the configuration's).
        SetRefitPolicy = 5,
        /// Forget `user` entirely: memory and the calibration store. A user
        /// still served continues uncalibrated and learns afresh.
        DeleteUser = 6,
        /// The service's input counters: samples received, and refused per [`RejectReason`]
        /// (`ControlResponse::received` and `rejects`); `user` empty.
        Stats = 7,
        /// Drop what `ForceModel` and `SetRefitPolicy` set for `user` or, when `user` is empty,
        /// for every user the service serves or holds in memory (users parked in the
        /// calibration store keep theirs): their model choice and refit policy follow the
        /// service's configuration again, in memory and in the store. Their calibration
        /// samples and model are kept.
        ClearSettings = 8,
        /// The service's work counters since it started, each [`Counter`] `i` in
        /// `ControlResponse::rejects[i]` (read with `ControlResponse::counter`): what it
        /// published, refitted, stored and dropped; `user` empty. Services built before
        /// 2026-12-14 answer it "invalid request".
        Counters = 9,
    }
}

impl ControlOp {
    /// True when doing the request twice has the effect of doing it once: the reads, and the
    /// ops that set or clear a value. `ResetUser` and `DeleteUser` are not: done again, they
    /// would erase what the user's frames taught the service in between, so the service
    /// remembers the last 64 it did (in memory, not across a restart) by `request_id` and
    /// answers a copy (same non-zero `request_id`, op and user) with its first answer instead
    /// of doing it again; a copy of a request answered other than `Ok` is done afresh. Either way
    /// a client may send a copy when no answer came (the first may have been dropped, see
    /// `gazecal_clients::control::ControlClient::ask`).
    pub const fn is_idempotent(self) -> bool {
        match self {
            ControlOp::ListUsers
            | ControlOp::GetUser
            | ControlOp::Stats
            | ControlOp::Counters
            | ControlOp::ForceModel
            | ControlOp::SetRefitPolicy
            | ControlOp::ClearSettings => true,
            ControlOp::ResetUser | ControlOp::DeleteUser => false,
        }
    }

    /// Whether the op changes a user's settings (`ForceModel`, `SetRefitPolicy`,
    /// `ClearSettings`): kept with their calibration, and done also for a user the service
    /// does not serve now, on their calibration kept in memory or in its store.
    pub const fn is_setting(self) -> bool {
        matches!(
            self,
            ControlOp::ForceModel | ControlOp::SetRefitPolicy | ControlOp::ClearSettings
        )
    }
}

codes! {
    /// Why the service refused an inbound sample; the code is the index of the sample's count in
    /// `ControlResponse::rejects`. A refused sample is counted under exactly one reason (the
    /// first check it fails) and is never stored.
    pub enum RejectReason {
        /// A NaN or infinite number.
        NonFinite = 0,
        /// A finite number outside its range: an angle, a position, a negative time.
        OutOfRange = 1,
        /// A head rotation whose norm is not within 1 ± [`QUATERNION_NORM_TOLERANCE`].
        BadQuaternion = 2,
        /// A missing or malformed id: empty, not UTF-8, a control character, bytes after the
        /// NUL padding.
        BadId = 3,
        /// An unknown enumeration code, undefined flag bits or non-zero padding.
        Malformed = 4,
        /// A time too far in the past: session time `t` behind the session's latest time, or
        /// `source_timestamp_ns` behind the service's clock, by more than the service's bound.
        TooOld = 5,
        /// A time too far ahead of the session's latest time or of the service's clock.
        TooFarFuture = 6,
        /// A gaze frame that is not newer than its user's last accepted frame: the same
        /// `sequence`, or a `t` that does not increase.
        Duplicate = 7,
        /// A frame of a new user while every slot of the service is taken.
        OverCapacity = 8,
        /// A frame beyond its user's rate limit (a flooding source).
        Throttled = 9,
    }
}

impl RejectReason {
    /// The snake_case name used in logs and tables (`non_finite`, `too_old`, …).
    pub const fn name(self) -> &'static str {
        match self {
            RejectReason::NonFinite => "non_finite",
            RejectReason::OutOfRange => "out_of_range",
            RejectReason::BadQuaternion => "bad_quaternion",
            RejectReason::BadId => "bad_id",
            RejectReason::Malformed => "malformed",
            RejectReason::TooOld => "too_old",
            RejectReason::TooFarFuture => "too_far_future",
            RejectReason::Duplicate => "duplicate",
            RejectReason::OverCapacity => "over_capacity",
            RejectReason::Throttled => "throttled",
        }
    }

    /// Index of this reason's count in `ControlResponse::rejects` (its code).
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Entries of [`ControlResponse::rejects`]: room for reasons a later version adds.
pub const REJECT_SLOTS: usize = 16;
const _: () = assert!(RejectReason::ALL.len() <= REJECT_SLOTS);

codes! {
    /// A work counter of the service, answered by [`ControlOp::Counters`]: the code is the
    /// counter's index in `ControlResponse::rejects`. Each counts since the service started.
    pub enum Counter {
        /// Corrected frames published (immediate and ordered serving).
        Published = 0,
        /// Frames of immediate serving not corrected because no process subscribed to the
        /// corrected stream.
        Unwatched = 1,
        /// Messages for the calibration thread (frames, context, joins and leaves) dropped
        /// because its queue was full (a control request finding it full is answered busy
        /// instead).
        ToCalibrationDropped = 2,
        /// Messages of the calibration thread (parameters, ordered corrections, answers)
        /// dropped because the IPC thread's queue was full.
        FromCalibrationDropped = 3,
        /// Refits that produced parameters.
        Refits = 4,
        /// Refits that failed (too little or degenerate data); the previous parameters stayed.
        FailedRefits = 5,
        /// Records dropped because their stream's alignment queue was full.
        AlignmentFull = 6,
        /// Records refused because their stream went back in time.
        OutOfOrder = 7,
        /// Records inconsistent with the session (e.g. an action on an unknown object).
        SessionErrors = 8,
        /// Users resumed from the calibration store.
        Resumed = 9,
        /// Stored calibrations that could not be read or resumed (the user started cold).
        ResumeErrors = 10,
        /// Users written to the store on leaving and freed from memory.
        Parked = 11,
        /// Control requests that waited for their user's first frame and were dropped.
        ControlsDropped = 12,
        /// Transactions the calibration store committed.
        StoreCommits = 13,
        /// Store writes (saves and deletions) that failed; each is retried.
        StoreFailures = 14,
    }
}

impl Counter {
    /// The snake_case name used in tables and JSON (`published`, `refits`, …).
    pub const fn name(self) -> &'static str {
        match self {
            Counter::Published => "published",
            Counter::Unwatched => "unwatched",
            Counter::ToCalibrationDropped => "to_calibration_dropped",
            Counter::FromCalibrationDropped => "from_calibration_dropped",
            Counter::Refits => "refits",
            Counter::FailedRefits => "failed_refits",
            Counter::AlignmentFull => "alignment_full",
            Counter::OutOfOrder => "out_of_order",
            Counter::SessionErrors => "session_errors",
            Counter::Resumed => "resumed",
            Counter::ResumeErrors => "resume_errors",
            Counter::Parked => "parked",
            Counter::ControlsDropped => "controls_dropped",
            Counter::StoreCommits => "store_commits",
            Counter::StoreFailures => "store_failures",
        }
    }

    /// Index of this counter in `ControlResponse::rejects` (its code).
    pub const fn index(self) -> usize {
        self as usize
    }
}
const _: () = assert!(Counter::ALL.len() <= REJECT_SLOTS);

codes! {
    /// `ControlResponse::status`.
    pub enum Status {
        /// Done.
        Ok = 0,
        /// The user id is not known to the service.
        UnknownUser = 1,
        /// The request failed validation (the message says why).
        InvalidRequest = 2,
        /// The service could not do it now and changed nothing; ask again. (Its calibration
        /// thread's queue was full, its store's writer was behind, or too many requests for
        /// users not served waited for their answers.)
        Busy = 3,
        /// The service failed; the message says why.
        Internal = 4,
    }
}

/// `GazeFrame::flags` bit: the frame's gaze is unusable (blink).
pub const GAZE_FLAG_BLINK: u32 = 1 << 0;
/// `CorrectedGaze::flags` bit: `corrected` comes from a fitted model (not the identity).
pub const CORRECTED_FLAG_CALIBRATED: u32 = 1 << 0;
/// `CorrectedGaze::flags` bit: the source frame was a blink (copied from [`GAZE_FLAG_BLINK`]).
pub const CORRECTED_FLAG_BLINK: u32 = 1 << 1;

/// Users per [`ControlResponse`] page.
pub const USER_PAGE_LEN: usize = 16;
/// Capacity of [`ControlResponse::message`] in bytes.
pub const MESSAGE_LEN: usize = 128;

// ---------------------------------------------------------------------------------------------
// validation helpers

fn finite(field: Field, value: f64) -> Result<f64, PayloadError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(PayloadError::NotFinite { field, value })
    }
}

fn in_range(field: Field, value: f64, lo: f64, hi: f64, range: &'static str) -> Result<(), PayloadError> {
    finite(field, value)?;
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(PayloadError::OutOfRange { field, value, range })
    }
}

fn time(name: &'static str, value: f64) -> Result<(), PayloadError> {
    in_range(Field::new(name), value, 0.0, f64::INFINITY, TIME_RANGE)
}

fn angles(name: &'static str, value: &[f64; 2]) -> Result<(), PayloadError> {
    in_range(Field::at(name, 0), value[0], -PI, PI, YAW_RANGE)?;
    in_range(Field::at(name, 1), value[1], -FRAC_PI_2, FRAC_PI_2, PITCH_RANGE)
}

fn position(name: &'static str, value: &[f64; 3]) -> Result<(), PayloadError> {
    for (i, &x) in value.iter().enumerate() {
        in_range(
            Field::at(name, i),
            x,
            -POSITION_BOUND,
            POSITION_BOUND,
            POSITION_RANGE,
        )?;
    }
    Ok(())
}

fn quaternion(name: &'static str, value: &[f64; 4]) -> Result<(), PayloadError> {
    for (i, &x) in value.iter().enumerate() {
        finite(Field::at(name, i), x)?;
    }
    let norm = value.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE {
        Ok(())
    } else {
        Err(PayloadError::QuaternionNorm {
            field: Field::new(name),
            norm,
        })
    }
}

fn required_id(field: Field, id: &Id) -> Result<(), PayloadError> {
    id.check()
        .map(|_| ())
        .map_err(|source| PayloadError::Id { field, source })
}

fn empty_id(field: Field, id: &Id) -> Result<(), PayloadError> {
    if id.as_bytes().iter().all(|&b| b == 0) {
        Ok(())
    } else {
        Err(PayloadError::UnexpectedId {
            field,
            value: id.to_string(),
        })
    }
}

fn code<T>(name: &'static str, value: u32, from_code: fn(u32) -> Option<T>) -> Result<T, PayloadError> {
    from_code(value).ok_or(PayloadError::UnknownCode {
        field: Field::new(name),
        code: value.into(),
    })
}

fn reserved(name: &'static str, value: u64) -> Result<(), PayloadError> {
    if value == 0 {
        Ok(())
    } else {
        Err(PayloadError::Reserved {
            field: Field::new(name),
            value,
        })
    }
}

fn boolean(name: &'static str, value: u32) -> Result<bool, PayloadError> {
    match value {
        0 => Ok(false),
        1 => Ok(true),
        _ => Err(PayloadError::UnknownCode {
            field: Field::new(name),
            code: value.into(),
        }),
    }
}

fn at_most(name: &'static str, value: u32, max: usize) -> Result<usize, PayloadError> {
    let v = value as usize;
    if v <= max {
        Ok(v)
    } else {
        Err(PayloadError::TooLarge {
            field: Field::new(name),
            value: value.into(),
            max: max as u64,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// inbound payloads (publishers → service)

payload! {
    /// One frame of the remote gaze estimator for one user (the recording's `gaze` record);
    /// service `<prefix>/v1/gaze`. 152 bytes.
    type_name = "gazecal::GazeFrameV1";
    pub struct GazeFrame {
        /// Session time in seconds (finite, ≥ 0).
        pub t: f64,
        /// When the source published the frame: `CLOCK_MONOTONIC` in ns (latency measurement),
        /// 0 if not known. The service refuses a non-zero stamp too far behind or ahead of its
        /// own clock (the same machine's: shared memory does not cross machines).
        pub source_timestamp_ns: u64,
        /// Frame sequence number of the source (gaps reveal loss), 0 if not numbered. The
        /// service refuses a frame with the same non-zero sequence as its user's last one.
        pub sequence: u64,
        /// User id (required; see [`Id`]).
        pub user: Id,
        /// Eye position in the world frame, metres (|x| ≤ 1000).
        pub eye: [f64; 3],
        /// Unit quaternion `[w, x, y, z]` rotating HCS into world (norm within 1 ± 0.01).
        pub head_rot: [f64; 4],
        /// Estimated gaze `[yaw, pitch]` in HCS, radians, uncalibrated.
        pub gaze: [f64; 2],
        /// Head pose `[yaw, pitch]` relative to the sensor, radians.
        pub head: [f64; 2],
        /// Bit 0: blink ([`GAZE_FLAG_BLINK`]); other bits must be zero.
        pub flags: u32,
        /// Padding; must be zero.
        pub reserved: u32,
    }
}
const _: () = assert!(size_of::<GazeFrame>() == 152);

impl GazeFrame {
    /// True when the blink flag is set.
    pub fn is_blink(&self) -> bool {
        self.flags & GAZE_FLAG_BLINK != 0
    }

    /// Checks `t` ≥ 0 and finite, a non-empty well-formed `user`, `eye` within bounds,
    /// `head_rot` a unit quaternion, `gaze` and `head` yaw in [−π, π] and pitch in [−π/2, π/2],
    /// no unknown flag bits and zero padding. Blink frames are checked like the others.
    pub fn validate(&self) -> Result<(), PayloadError> {
        time("t", self.t)?;
        required_id(Field::new("user"), &self.user)?;
        position("eye", &self.eye)?;
        quaternion("head_rot", &self.head_rot)?;
        angles("gaze", &self.gaze)?;
        angles("head", &self.head)?;
        reserved("flags", (self.flags & !GAZE_FLAG_BLINK).into())?;
        reserved("reserved", self.reserved.into())
    }
}

payload! {
    /// A target's position, or its removal (the recording's `target` and `target_gone`
    /// records); service `<prefix>/v1/targets`. 72 bytes.
    type_name = "gazecal::TargetUpdateV1";
    pub struct TargetUpdate {
        /// Session time in seconds.
        pub t: f64,
        /// Target id (required).
        pub id: Id,
        /// [`TargetKind`] code; for a removal 0 (unspecified) is also accepted.
        pub kind: u32,
        /// [`TargetOp`] code.
        pub op: u32,
        /// Position in the world frame, metres (zero for a removal).
        pub pos: [f64; 3],
    }
}
const _: () = assert!(size_of::<TargetUpdate>() == 72);

impl TargetUpdate {
    /// The operation, if its code is known.
    pub fn op(&self) -> Result<TargetOp, PayloadError> {
        code("op", self.op, TargetOp::from_code)
    }

    /// The kind, if its code is known (`None` for an unspecified kind).
    pub fn kind(&self) -> Result<Option<TargetKind>, PayloadError> {
        if self.kind == 0 {
            return Ok(None);
        }
        code("kind", self.kind, TargetKind::from_code).map(Some)
    }

    /// Checks `t`, `id` (not the reserved [`RESERVED_TARGET_ID`]), known `op`, a known `kind`
    /// (required for an update) and `pos` within bounds (also for a removal).
    pub fn validate(&self) -> Result<(), PayloadError> {
        time("t", self.t)?;
        required_id(Field::new("id"), &self.id)?;
        if self.id == RESERVED_TARGET_ID {
            return Err(PayloadError::ReservedId {
                field: Field::new("id"),
                value: RESERVED_TARGET_ID,
            });
        }
        let op = self.op()?;
        let kind = self.kind()?;
        if op == TargetOp::Update && kind.is_none() {
            return Err(PayloadError::UnknownCode {
                field: Field::new("kind"),
                code: 0,
            });
        }
        position("pos", &self.pos)
    }
}

payload! {
    /// A change of speaking status (the recording's `speech` record), or a
    /// repeat of who still speaks; service `<prefix>/v1/speech`. 48 bytes.
    type_name = "gazecal::SpeechEventV1";
    pub struct SpeechEvent {
        /// Session time in seconds.
        pub t: f64,
        /// Person id (required).
        pub id: Id,
        /// 1 = started speaking, 0 = stopped, 2 = still speaking: a repeat the
        /// context publisher sends while a person speaks, so that a service
        /// started or restarted mid-turn learns who speaks (one that knows
        /// ignores it; it is not a recording's record).
        pub speaking: u8,
        /// Padding; must be zero.
        pub reserved: [u8; 7],
    }
}
const _: () = assert!(size_of::<SpeechEvent>() == 48);

impl SpeechEvent {
    /// `speaking` of a repeat: the person still speaks.
    pub const STILL_SPEAKING: u8 = 2;

    /// Checks `t`, `id`, `speaking` ∈ {0, 1, 2} and zero padding.
    pub fn validate(&self) -> Result<(), PayloadError> {
        time("t", self.t)?;
        required_id(Field::new("id"), &self.id)?;
        if self.speaking != Self::STILL_SPEAKING {
            boolean("speaking", self.speaking.into())?;
        }
        let pad = self
            .reserved
            .iter()
            .fold(0u64, |acc, &b| (acc << 8) | u64::from(b));
        reserved("reserved", pad)
    }
}

codes! {
    /// `Watermark::stream`: which input stream a watermark speaks for.
    pub enum StreamCode {
        /// Gaze frames.
        Gaze = 1,
        /// Target updates.
        Targets = 2,
        /// Speech events.
        Speech = 3,
        /// Action events.
        Actions = 4,
    }
}

payload! {
    /// "Everything of `stream` up to session time `t` has been published": a sparse stream's
    /// progress (speech and actions are silent most of the time), so that the service can put
    /// the streams in time order without waiting out its alignment lag and without missing an
    /// event that is merely late. Service `<prefix>/v1/clock`. 24 bytes.
    type_name = "gazecal::WatermarkV1";
    pub struct Watermark {
        /// Session time in seconds up to which the stream is complete.
        pub t: f64,
        /// Publish time, CLOCK_MONOTONIC ns.
        pub source_timestamp_ns: u64,
        /// The stream ([`StreamCode`]).
        pub stream: u32,
        /// Padding; must be zero.
        pub reserved: u32,
    }
}
const _: () = assert!(size_of::<Watermark>() == 24);

impl Watermark {
    /// The stream, if its code is known.
    pub fn stream(&self) -> Result<StreamCode, PayloadError> {
        code("stream", self.stream, StreamCode::from_code)
    }

    /// Checks `t`, a known `stream` and zero padding.
    pub fn validate(&self) -> Result<(), PayloadError> {
        time("t", self.t)?;
        self.stream()?;
        reserved("reserved", self.reserved.into())
    }
}

payload! {
    /// A grasp or release (the recording's `action` record); service `<prefix>/v1/actions`.
    /// 104 bytes.
    type_name = "gazecal::ActionEventV1";
    pub struct ActionEvent {
        /// Session time in seconds.
        pub t: f64,
        /// User id (required).
        pub user: Id,
        /// Object id (required).
        pub object: Id,
        /// [`Action`] code.
        pub action: u32,
        /// 1 when `pos` is given, 0 when the object's own position is to be used.
        pub has_pos: u32,
        /// Where it happens in the world frame, metres (zero without `has_pos`).
        pub pos: [f64; 3],
    }
}
const _: () = assert!(size_of::<ActionEvent>() == 104);

impl ActionEvent {
    /// The action, if its code is known.
    pub fn action(&self) -> Result<Action, PayloadError> {
        code("action", self.action, Action::from_code)
    }

    /// `pos` when `has_pos` is 1.
    pub fn pos(&self) -> Option<[f64; 3]> {
        (self.has_pos == 1).then_some(self.pos)
    }

    /// Checks `t`, `user`, `object`, known `action`, `has_pos` ∈ {0, 1} and `pos` within bounds.
    pub fn validate(&self) -> Result<(), PayloadError> {
        time("t", self.t)?;
        required_id(Field::new("user"), &self.user)?;
        required_id(Field::new("object"), &self.object)?;
        self.action()?;
        boolean("has_pos", self.has_pos)?;
        position("pos", &self.pos)
    }
}

// ---------------------------------------------------------------------------------------------
// outbound payloads (service → consumers)

payload! {
    /// The service's output for one gaze frame; service `<prefix>/v1/corrected`. 160 bytes.
    type_name = "gazecal::CorrectedGazeV1";
    pub struct CorrectedGaze {
        /// Session time of the frame, seconds.
        pub t: f64,
        /// `GazeFrame::source_timestamp_ns`, copied.
        pub source_timestamp_ns: u64,
        /// `GazeFrame::sequence`, copied.
        pub sequence: u64,
        /// User id.
        pub user: Id,
        /// The frame's uncalibrated gaze `[yaw, pitch]`, radians.
        pub raw_gaze: [f64; 2],
        /// Corrected gaze `[yaw, pitch]`, radians (the service wraps yaw into [−π, π] and clamps
        /// pitch to [−π/2, π/2]).
        pub corrected: [f64; 2],
        /// The VFOA target when `vfoa_kind` is target, else empty.
        pub vfoa_target: Id,
        /// [`VfoaKind`] code.
        pub vfoa_kind: u32,
        /// [`ModelCode`] of the model that corrected it (0: none, identity).
        pub model: u32,
        /// Samples in the user's calibration set when the model was fitted.
        pub sample_count: u32,
        /// [`CORRECTED_FLAG_CALIBRATED`], [`CORRECTED_FLAG_BLINK`]; other bits zero.
        pub flags: u32,
        /// When the service received the frame, `CLOCK_MONOTONIC` ns.
        pub receive_ns: u64,
        /// When the service published this, `CLOCK_MONOTONIC` ns.
        pub publish_ns: u64,
        /// `ModelParams::generation` of the parameters used (0: none).
        pub params_generation: u64,
    }
}
const _: () = assert!(size_of::<CorrectedGaze>() == 160);

impl CorrectedGaze {
    /// The VFOA kind, if its code is known.
    pub fn vfoa_kind(&self) -> Result<VfoaKind, PayloadError> {
        code("vfoa_kind", self.vfoa_kind, VfoaKind::from_code)
    }

    /// The model, if its code is known.
    pub fn model(&self) -> Result<ModelCode, PayloadError> {
        code("model", self.model, ModelCode::from_code)
    }

    /// True when the calibrated flag is set.
    pub fn is_calibrated(&self) -> bool {
        self.flags & CORRECTED_FLAG_CALIBRATED != 0
    }

    /// Checks `t`, `user`, both gaze pairs in range, `vfoa_target` present exactly when
    /// `vfoa_kind` is target, known codes and no unknown flag bits.
    pub fn validate(&self) -> Result<(), PayloadError> {
        time("t", self.t)?;
        required_id(Field::new("user"), &self.user)?;
        angles("raw_gaze", &self.raw_gaze)?;
        angles("corrected", &self.corrected)?;
        match self.vfoa_kind()? {
            VfoaKind::Target => required_id(Field::new("vfoa_target"), &self.vfoa_target)?,
            VfoaKind::Aversion | VfoaKind::Unknown => empty_id(Field::new("vfoa_target"), &self.vfoa_target)?,
        }
        self.model()?;
        let known = CORRECTED_FLAG_CALIBRATED | CORRECTED_FLAG_BLINK;
        reserved("flags", (self.flags & !known).into())
    }
}

payload! {
    /// A user's current calibration parameters, `ĝ' = A g + B h + c`; service
    /// `<prefix>/v1/params` (published with history, so a late consumer gets the latest ones
    /// and can correct gaze itself without a second hop). 136 bytes.
    type_name = "gazecal::ModelParamsV1";
    pub struct ModelParams {
        /// User id.
        pub user: Id,
        /// [`ModelCode`]; 0 (none) means the identity, e.g. after a reset.
        pub model: u32,
        /// Samples in the calibration set at the fit.
        pub sample_count: u32,
        /// Rows `[a11 a12 b11 b12 c1, a21 a22 b21 b22 c2]` (engine `Params::to_rows`).
        pub params: [f64; 10],
        /// Increases by one with every new fit, reset or delete of this user; never goes back
        /// within one run of the service (a consumer keeps the highest).
        pub generation: u64,
        /// Session time of the fit, seconds (the `t` of the frame whose sample triggered it),
        /// for a fit made since the user joined; 0 for the identity and for the model the user
        /// joined with (from the store or an earlier visit, fitted on another clock) until
        /// their next fit, and after a reset.
        pub t_fit: f64,
    }
}
const _: () = assert!(size_of::<ModelParams>() == 136);

impl ModelParams {
    /// Identity parameters (`A = I`, `B = 0`, `c = 0`, model none) for `user`.
    pub fn identity(user: Id) -> ModelParams {
        ModelParams {
            user,
            params: [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            ..ModelParams::ZEROED
        }
    }

    /// The parameters as the engine's rows `[[a11 a12 b11 b12 c1], [a21 a22 b21 b22 c2]]`.
    pub fn rows(&self) -> [[f64; 5]; 2] {
        let p = &self.params;
        [[p[0], p[1], p[2], p[3], p[4]], [p[5], p[6], p[7], p[8], p[9]]]
    }

    /// Sets the parameters from the engine's rows.
    pub fn set_rows(&mut self, rows: [[f64; 5]; 2]) {
        self.params[..5].copy_from_slice(&rows[0]);
        self.params[5..].copy_from_slice(&rows[1]);
    }

    /// The corrected gaze `A g + B h + c` for raw gaze `g` and head pose `h` (`[yaw, pitch]`),
    /// what a consumer applying the correction itself computes.
    pub fn apply(&self, g: [f64; 2], h: [f64; 2]) -> [f64; 2] {
        let r = self.rows();
        let axis = |r: &[f64; 5]| r[0] * g[0] + r[1] * g[1] + r[2] * h[0] + r[3] * h[1] + r[4];
        [axis(&r[0]), axis(&r[1])]
    }

    /// The model, if its code is known.
    pub fn model(&self) -> Result<ModelCode, PayloadError> {
        code("model", self.model, ModelCode::from_code)
    }

    /// Checks `user`, a known `model`, finite `params` and `t_fit` ≥ 0.
    pub fn validate(&self) -> Result<(), PayloadError> {
        required_id(Field::new("user"), &self.user)?;
        self.model()?;
        for (i, &p) in self.params.iter().enumerate() {
            in_range(Field::at("params", i), p, -PARAM_BOUND, PARAM_BOUND, PARAM_RANGE)?;
        }
        time("t_fit", self.t_fit)
    }
}

// ---------------------------------------------------------------------------------------------
// control (request-response, service `<prefix>/v1/control`)

payload! {
    /// A control request to the service. 64 bytes.
    type_name = "gazecal::ControlRequestV1";
    pub struct ControlRequest {
        /// Chosen by the client, echoed in the response (logging, correlation).
        pub request_id: u64,
        /// [`ControlOp`] code.
        pub op: u32,
        /// [`ModelCode`] for `ForceModel` (0: back to automatic choice); else 0.
        pub model: u32,
        /// The user; required for `GetUser`, `ResetUser`, `ForceModel`, `DeleteUser`; empty =
        /// every user for `SetRefitPolicy` and `ClearSettings`; empty for `ListUsers`, `Stats`.
        pub user: Id,
        /// `ListUsers`: index of the first user of the page.
        pub offset: u32,
        /// `SetRefitPolicy`: refit after this many new samples (0: no count trigger).
        pub refit_every_samples: u32,
        /// `SetRefitPolicy`: refit after this many seconds (0: no time trigger). With both
        /// triggers 0 the service refits on every new sample.
        pub refit_every_seconds: f64,
    }
}
const _: () = assert!(size_of::<ControlRequest>() == 64);

impl ControlRequest {
    /// A request with `op` and everything else zero.
    pub fn new(op: ControlOp) -> ControlRequest {
        ControlRequest {
            op: op.code(),
            ..ControlRequest::ZEROED
        }
    }

    /// The operation, if its code is known.
    pub fn op(&self) -> Result<ControlOp, PayloadError> {
        code("op", self.op, ControlOp::from_code)
    }

    /// Checks a known `op`, the `user` rule of that op, a known `model` (non-zero only for
    /// `ForceModel`) and `refit_every_seconds` finite and ≥ 0.
    pub fn validate(&self) -> Result<(), PayloadError> {
        let op = self.op()?;
        let user = Field::new("user");
        match op {
            ControlOp::ListUsers | ControlOp::Stats | ControlOp::Counters => empty_id(user, &self.user)?,
            ControlOp::GetUser | ControlOp::ResetUser | ControlOp::ForceModel | ControlOp::DeleteUser => {
                required_id(user, &self.user)?
            }
            ControlOp::SetRefitPolicy | ControlOp::ClearSettings => {
                if !self.user.is_empty() {
                    required_id(user, &self.user)?;
                } else {
                    empty_id(user, &self.user)?;
                }
            }
        }
        let model = code("model", self.model, ModelCode::from_code)?;
        if op != ControlOp::ForceModel && model != ModelCode::None {
            return Err(PayloadError::UnknownCode {
                field: Field::new("model"),
                code: self.model.into(),
            });
        }
        in_range(
            Field::new("refit_every_seconds"),
            self.refit_every_seconds,
            0.0,
            f64::INFINITY,
            TIME_RANGE,
        )
    }
}

payload! {
    /// The service's answer to a [`ControlRequest`]. 1072 bytes.
    type_name = "gazecal::ControlResponseV1";
    pub struct ControlResponse {
        /// `ControlRequest::request_id`, echoed.
        pub request_id: u64,
        /// `ControlRequest::op`, echoed.
        pub op: u32,
        /// [`Status`] code.
        pub status: u32,
        /// Users known to the service (`ListUsers`).
        pub total: u32,
        /// Valid entries in `users`, `models`, `sample_counts` (≤ 16).
        pub count: u32,
        /// `ListUsers`: offset of the next page; 0 when this is the last page.
        pub next_offset: u32,
        /// Bytes used in `message` (≤ 128).
        pub message_len: u32,
        /// Human-readable UTF-8 detail (errors), not NUL-terminated; see `message_len`.
        pub message: [u8; 128],
        /// User ids of this page (`count` valid, the rest empty).
        pub users: [Id; 16],
        /// Their [`ModelCode`]s.
        pub models: [u32; 16],
        /// Their calibration-set sizes.
        pub sample_counts: [u32; 16],
        /// `GetUser`: the user's current parameters (else zero).
        pub params: ModelParams,
        /// `Stats`: inbound samples received on every input stream since the service started.
        /// `GetUser`: the user's gaze frames admitted since they joined (a diagnosis of one
        /// person's estimator). Else zero.
        pub received: u64,
        /// `Stats`: inbound samples refused since the start, by [`RejectReason`]: entry `i`
        /// counts code `i`; a reader ignores entries of codes it does not know. `GetUser`: the
        /// user's gaze frames refused since they joined, the same way (not those refused before
        /// they had a slot, over capacity for one). Else zero.
        pub rejects: [u64; 16],
    }
}
const _: () = assert!(size_of::<ControlResponse>() == 1072);

impl ControlResponse {
    /// A response to `request` with `status` and nothing else.
    pub fn reply(request: &ControlRequest, status: Status) -> ControlResponse {
        ControlResponse {
            request_id: request.request_id,
            op: request.op,
            status: status.code(),
            ..ControlResponse::ZEROED
        }
    }

    /// The status, if its code is known.
    pub fn status(&self) -> Result<Status, PayloadError> {
        code("status", self.status, Status::from_code)
    }

    /// `Stats`: the count of samples refused for `reason`.
    pub fn rejected(&self, reason: RejectReason) -> u64 {
        self.rejects[reason.index()]
    }

    /// `Counters`: the value of `counter`.
    pub fn counter(&self, counter: Counter) -> u64 {
        self.rejects[counter.index()]
    }

    /// Sets the message, cut at a character boundary to at most 128 bytes.
    pub fn set_message(&mut self, text: &str) {
        self.write_message(format_args!("{text}"));
    }

    /// Sets the message to formatted text, cut at a character boundary to at most 128 bytes,
    /// without allocating (the service answers on its hot thread).
    pub fn write_message(&mut self, text: core::fmt::Arguments<'_>) {
        /// Appends whole characters while they fit; nothing after the first cut.
        struct Buffer<'a> {
            bytes: &'a mut [u8; MESSAGE_LEN],
            len: usize,
            cut: bool,
        }
        impl core::fmt::Write for Buffer<'_> {
            fn write_str(&mut self, text: &str) -> core::fmt::Result {
                // A `Display` that goes on after an error must not append.
                if self.cut {
                    return Err(core::fmt::Error);
                }
                let room = MESSAGE_LEN - self.len;
                let mut end = text.len().min(room);
                while !text.is_char_boundary(end) {
                    end -= 1;
                }
                self.bytes[self.len..self.len + end].copy_from_slice(&text.as_bytes()[..end]);
                self.len += end;
                // Full: formatting stops (the rest would not fit).
                if end < text.len() {
                    self.cut = true;
                    return Err(core::fmt::Error);
                }
                Ok(())
            }
        }
        self.message = [0; MESSAGE_LEN];
        let mut buffer = Buffer {
            bytes: &mut self.message,
            len: 0,
            cut: false,
        };
        // An error only means the text was cut.
        let _ = core::fmt::Write::write_fmt(&mut buffer, text);
        self.message_len = buffer.len as u32;
    }

    /// The message text.
    pub fn message(&self) -> Result<&str, PayloadError> {
        let len = at_most("message_len", self.message_len, MESSAGE_LEN)?;
        core::str::from_utf8(&self.message[..len]).map_err(|e| PayloadError::InvalidUtf8 {
            field: Field::new("message"),
            valid_up_to: e.valid_up_to(),
        })
    }

    /// Appends a user to the page; returns false when the page is full.
    pub fn push_user(&mut self, user: Id, model: ModelCode, sample_count: u32) -> bool {
        let i = self.count as usize;
        if i >= USER_PAGE_LEN {
            return false;
        }
        self.users[i] = user;
        self.models[i] = model.code();
        self.sample_counts[i] = sample_count;
        self.count += 1;
        true
    }

    /// The valid page entries `(user, model code, sample count)`; at most 16.
    pub fn entries(&self) -> impl Iterator<Item = (Id, u32, u32)> + '_ {
        let n = (self.count as usize).min(USER_PAGE_LEN);
        (0..n).map(|i| (self.users[i], self.models[i], self.sample_counts[i]))
    }

    /// Checks known `op` and `status`, `count` ≤ 16, the message, the `count` entries (ids
    /// required, known model codes), empty unused entries and, when `params` is non-zero, the
    /// parameters.
    pub fn validate(&self) -> Result<(), PayloadError> {
        code("op", self.op, ControlOp::from_code)?;
        self.status()?;
        let n = at_most("count", self.count, USER_PAGE_LEN)?;
        self.message()?;
        for (i, user) in self.users.iter().enumerate() {
            if i < n {
                required_id(Field::at("users", i), user)?;
                if ModelCode::from_code(self.models[i]).is_none() {
                    return Err(PayloadError::UnknownCode {
                        field: Field::at("models", i),
                        code: self.models[i].into(),
                    });
                }
            } else {
                empty_id(Field::at("users", i), user)?;
            }
        }
        if self.params != ModelParams::ZEROED {
            self.params.validate().map_err(|e| {
                e.map_field(|f| match f.name {
                    "user" => Field {
                        name: "params.user",
                        ..f
                    },
                    "model" => Field {
                        name: "params.model",
                        ..f
                    },
                    "params" => Field {
                        name: "params.params",
                        ..f
                    },
                    "t_fit" => Field {
                        name: "params.t_fit",
                        ..f
                    },
                    _ => f,
                })
            })?;
        }
        Ok(())
    }
}
