//! Validation errors that name the offending field and value.

use crate::id::IdError;
use crate::payload::RejectReason;
use core::fmt;

/// A payload field, possibly an element of an array field: `gaze[0]`, `user`, `users[3]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Field {
    /// The field's name as in the layout table.
    pub name: &'static str,
    /// The array index, for array fields.
    pub index: Option<usize>,
}

impl Field {
    /// A scalar field.
    pub const fn new(name: &'static str) -> Field {
        Field { name, index: None }
    }

    /// An element of an array field.
    pub const fn at(name: &'static str, index: usize) -> Field {
        Field {
            name,
            index: Some(index),
        }
    }
}

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.index {
            Some(i) => write!(f, "{}[{i}]", self.name),
            None => f.write_str(self.name),
        }
    }
}

/// Why a payload is refused. Every variant names the field (see [`PayloadError::field`]) and
/// the value found, e.g. `gaze[0]: 7.2 is outside [−π, π]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PayloadError {
    /// A NaN or infinite number.
    #[error("{field}: {value} is not finite")]
    NotFinite {
        /// The field.
        field: Field,
        /// The value found.
        value: f64,
    },
    /// A finite number outside its allowed range.
    #[error("{field}: {value} is outside {range}")]
    OutOfRange {
        /// The field.
        field: Field,
        /// The value found.
        value: f64,
        /// The allowed range, e.g. `[−π, π]`.
        range: &'static str,
    },
    /// A quaternion whose norm is not within 1 ± [`crate::QUATERNION_NORM_TOLERANCE`].
    #[error("{field}: quaternion norm {norm} is not within 1 ± 0.01")]
    QuaternionNorm {
        /// The field.
        field: Field,
        /// The norm found.
        norm: f64,
    },
    /// A malformed or (where required) empty id.
    #[error("{field}: {source}")]
    Id {
        /// The field.
        field: Field,
        /// What is wrong with it.
        source: IdError,
    },
    /// An enumeration code that this version does not know.
    #[error("{field}: unknown code {code}")]
    UnknownCode {
        /// The field.
        field: Field,
        /// The code found.
        code: u64,
    },
    /// Reserved (padding) bytes or undefined flag bits that are not zero.
    #[error("{field}: reserved bits {value:#x} must be zero")]
    Reserved {
        /// The field.
        field: Field,
        /// The offending bits.
        value: u64,
    },
    /// A count larger than its capacity.
    #[error("{field}: {value} exceeds the maximum {max}")]
    TooLarge {
        /// The field.
        field: Field,
        /// The value found.
        value: u64,
        /// The largest allowed value.
        max: u64,
    },
    /// A text buffer that is not UTF-8.
    #[error("{field}: not UTF-8 (valid up to byte {valid_up_to})")]
    InvalidUtf8 {
        /// The field.
        field: Field,
        /// Length of the longest valid UTF-8 prefix.
        valid_up_to: usize,
    },
    /// An id that must be empty given another field (e.g. a VFOA target with an aversion).
    #[error("{field}: must be empty here but is {value:?}")]
    UnexpectedId {
        /// The field.
        field: Field,
        /// The id found (escaped if malformed).
        value: String,
    },
    /// An id that the recording format reserves for another meaning (`aversion`, the VFOA of
    /// looking at no target), so that it cannot name a target.
    #[error("{field}: the id {value:?} is reserved")]
    ReservedId {
        /// The field.
        field: Field,
        /// The reserved id found.
        value: &'static str,
    },
    /// A byte buffer of the wrong size for the payload type ([`crate::Payload::from_bytes`]).
    #[error("payload: {actual} bytes, expected {expected}")]
    Size {
        /// The payload size.
        expected: usize,
        /// The buffer size.
        actual: usize,
    },
}

impl PayloadError {
    /// The offending field (`None` only for [`PayloadError::Size`]).
    pub fn field(&self) -> Option<Field> {
        match self {
            PayloadError::NotFinite { field, .. }
            | PayloadError::OutOfRange { field, .. }
            | PayloadError::QuaternionNorm { field, .. }
            | PayloadError::Id { field, .. }
            | PayloadError::UnknownCode { field, .. }
            | PayloadError::Reserved { field, .. }
            | PayloadError::TooLarge { field, .. }
            | PayloadError::InvalidUtf8 { field, .. }
            | PayloadError::UnexpectedId { field, .. }
            | PayloadError::ReservedId { field, .. } => Some(*field),
            PayloadError::Size { .. } => None,
        }
    }

    /// The reason a receiver counts this refusal under: [`RejectReason::NonFinite`],
    /// [`RejectReason::OutOfRange`], [`RejectReason::BadQuaternion`], [`RejectReason::BadId`]
    /// (ids, and the text of a message) or [`RejectReason::Malformed`] (codes, reserved bits,
    /// counts, sizes).
    pub fn reason(&self) -> RejectReason {
        match self {
            PayloadError::NotFinite { .. } => RejectReason::NonFinite,
            PayloadError::OutOfRange { .. } => RejectReason::OutOfRange,
            PayloadError::QuaternionNorm { .. } => RejectReason::BadQuaternion,
            PayloadError::Id { .. }
            | PayloadError::UnexpectedId { .. }
            | PayloadError::ReservedId { .. }
            | PayloadError::InvalidUtf8 { .. } => RejectReason::BadId,
            PayloadError::UnknownCode { .. }
            | PayloadError::Reserved { .. }
            | PayloadError::TooLarge { .. }
            | PayloadError::Size { .. } => RejectReason::Malformed,
        }
    }

    /// The same error with its field renamed by `f` (e.g. to prefix a nested payload's fields).
    pub fn map_field(self, f: impl FnOnce(Field) -> Field) -> Self {
        match self {
            PayloadError::NotFinite { field, value } => PayloadError::NotFinite {
                field: f(field),
                value,
            },
            PayloadError::OutOfRange { field, value, range } => PayloadError::OutOfRange {
                field: f(field),
                value,
                range,
            },
            PayloadError::QuaternionNorm { field, norm } => PayloadError::QuaternionNorm {
                field: f(field),
                norm,
            },
            PayloadError::Id { field, source } => PayloadError::Id {
                field: f(field),
                source,
            },
            PayloadError::UnknownCode { field, code } => PayloadError::UnknownCode {
                field: f(field),
                code,
            },
            PayloadError::Reserved { field, value } => PayloadError::Reserved {
                field: f(field),
                value,
            },
            PayloadError::TooLarge { field, value, max } => PayloadError::TooLarge {
                field: f(field),
                value,
                max,
            },
            PayloadError::InvalidUtf8 { field, valid_up_to } => PayloadError::InvalidUtf8 {
                field: f(field),
                valid_up_to,
            },
            PayloadError::UnexpectedId { field, value } => PayloadError::UnexpectedId {
                field: f(field),
                value,
            },
            PayloadError::ReservedId { field, value } => PayloadError::ReservedId {
                field: f(field),
                value,
            },
            size @ PayloadError::Size { .. } => size,
        }
    }
}
