//! Fixed-size, NUL-padded UTF-8 identifiers for users, targets and objects.

use core::fmt;
use iceoryx2::prelude::ZeroCopySend;

/// Capacity of an [`Id`] in bytes.
pub const ID_LEN: usize = 32;

/// Why a string or a raw 32-byte buffer is not a valid [`Id`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum IdError {
    /// The id is empty (all 32 bytes NUL).
    #[error("id is empty")]
    Empty,
    /// The id is longer than [`ID_LEN`] bytes.
    #[error("id is {len} bytes long, at most 32 fit")]
    TooLong {
        /// Its length in bytes.
        len: usize,
    },
    /// The id contains a NUL byte followed by a non-NUL byte (a NUL inside a string, or
    /// garbage after the padding).
    #[error("id has an interior NUL at byte {at}")]
    InteriorNul {
        /// Index of the first NUL byte.
        at: usize,
    },
    /// The bytes before the padding are not UTF-8.
    #[error("id is not UTF-8 (valid up to byte {valid_up_to})")]
    InvalidUtf8 {
        /// Length of the longest valid UTF-8 prefix.
        valid_up_to: usize,
    },
    /// The id contains a control character (e.g. a newline or an escape): refused so that an id
    /// written into a log line or a terminal table cannot forge lines or move the cursor.
    #[error("id has a control character at byte {at}")]
    Control {
        /// Byte index of the first control character.
        at: usize,
    },
}

/// An identifier (user, target or object id, e.g. `"p1"`, `"cup3"`): up to 32 bytes of UTF-8
/// without control characters, stored NUL-padded in a fixed `[u8; 32]` so that payloads stay
/// `Copy` and pointer-free.
///
/// An id of exactly 32 bytes has no terminating NUL. The all-NUL value [`Id::EMPTY`] stands for
/// "no id" in fields where an id is optional (e.g. the VFOA target of an aversion); it cannot be
/// made with [`Id::new`].
///
/// In C: `uint8_t id[32]`; in Python ctypes: `ctypes.c_char * 32` (which NUL-pads on assignment).
#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, ZeroCopySend)]
#[type_name("gazecal::IdV1")]
pub struct Id {
    bytes: [u8; ID_LEN],
}

const _: () = assert!(size_of::<Id>() == ID_LEN);
const _: () = assert!(align_of::<Id>() == 1);

impl Id {
    /// The all-NUL id: "no id".
    pub const EMPTY: Id = Id { bytes: [0; ID_LEN] };

    /// An id holding `s`; refuses an empty string, more than 32 bytes, any NUL byte and any
    /// other control character (what [`Id::check`] refuses on the receiving side).
    pub fn new(s: &str) -> Result<Id, IdError> {
        let b = s.as_bytes();
        if b.is_empty() {
            return Err(IdError::Empty);
        }
        if b.len() > ID_LEN {
            return Err(IdError::TooLong { len: b.len() });
        }
        if let Some(at) = b.iter().position(|&c| c == 0) {
            return Err(IdError::InteriorNul { at });
        }
        no_control(s)?;
        let mut bytes = [0; ID_LEN];
        bytes[..b.len()].copy_from_slice(b);
        Ok(Id { bytes })
    }

    /// Wraps raw bytes as received from another process; nothing is checked until
    /// [`Id::as_str`] or [`Id::check`].
    pub const fn from_bytes(bytes: [u8; ID_LEN]) -> Id {
        Id { bytes }
    }

    /// The raw 32 bytes.
    pub const fn as_bytes(&self) -> &[u8; ID_LEN] {
        &self.bytes
    }

    /// Length of the id in bytes (up to the first NUL).
    pub fn len(&self) -> usize {
        self.bytes.iter().position(|&c| c == 0).unwrap_or(ID_LEN)
    }

    /// True for [`Id::EMPTY`] (the first byte is NUL).
    pub fn is_empty(&self) -> bool {
        self.bytes[0] == 0
    }

    /// The id as a string: the bytes before the first NUL, which must be UTF-8 without control
    /// characters and followed by NULs only. The empty id gives `Ok("")`.
    pub fn as_str(&self) -> Result<&str, IdError> {
        let len = self.len();
        if self.bytes[len..].iter().any(|&c| c != 0) {
            return Err(IdError::InteriorNul { at: len });
        }
        let s = core::str::from_utf8(&self.bytes[..len]).map_err(|e| IdError::InvalidUtf8 {
            valid_up_to: e.valid_up_to(),
        })?;
        no_control(s)?;
        Ok(s)
    }

    /// Checks that the id is well formed and non-empty (what every required id field needs).
    pub fn check(&self) -> Result<&str, IdError> {
        match self.as_str()? {
            "" => Err(IdError::Empty),
            s => Ok(s),
        }
    }
}

/// Refuses a string with a control character (Unicode category Cc: C0, DEL, C1).
fn no_control(s: &str) -> Result<(), IdError> {
    match s.char_indices().find(|(_, c)| c.is_control()) {
        Some((at, _)) => Err(IdError::Control { at }),
        None => Ok(()),
    }
}

impl Default for Id {
    fn default() -> Self {
        Id::EMPTY
    }
}

impl TryFrom<&str> for Id {
    type Error = IdError;
    fn try_from(s: &str) -> Result<Self, Self::Error> {
        Id::new(s)
    }
}

impl fmt::Debug for Id {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.as_str() {
            Ok(s) => write!(f, "Id({s:?})"),
            Err(_) => write!(f, "Id(invalid {:?})", self.bytes),
        }
    }
}

impl fmt::Display for Id {
    /// The string, or, when the id is malformed, its bytes ASCII-escaped up to the last non-NUL
    /// byte (so that a log line shows `p1\n`, never a raw control character).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.as_str() {
            Ok(s) => f.write_str(s),
            Err(_) => {
                let end = self.bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
                write!(f, "{}", self.bytes[..end].escape_ascii())
            }
        }
    }
}

impl PartialEq<str> for Id {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == Ok(other)
    }
}

impl PartialEq<&str> for Id {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == Ok(*other)
    }
}
