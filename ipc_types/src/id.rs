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
        // Every id the service receives is checked, several per frame: the
        // common case (printable ASCII) is told apart in one pass over the
        // bytes, the rest takes the general path.
        if let Some(len) = printable_ascii_len(&self.bytes) {
            if let Ok(s) = core::str::from_utf8(&self.bytes[..len]) {
                return Ok(s);
            }
        }
        self.as_str_checked_by_char()
    }

    /// [`Id::as_str`] without its ASCII shortcut: every byte checked as
    /// UTF-8, every character for control characters.
    fn as_str_checked_by_char(&self) -> Result<&str, IdError> {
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

/// The length of `bytes` if they are printable ASCII (0x20–0x7E) followed
/// by NULs only — a well-formed id without control characters — else
/// `None` (which says nothing: the general check decides). Eight bytes at a
/// time: for each byte, whether it is non-zero and whether it is printable,
/// as its word's bit 7 (no carry crosses a byte: every sum stays below 0x100).
fn printable_ascii_len(bytes: &[u8; ID_LEN]) -> Option<usize> {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    const HIGH: u64 = 0x8080_8080_8080_8080;
    const ONES: u64 = 0x0101_0101_0101_0101;
    let mut len = 0;
    // Whether a NUL was seen (every later byte must be one).
    let mut ended = false;
    for chunk in bytes.chunks_exact(8) {
        let mut word = [0u8; 8];
        word.copy_from_slice(chunk);
        let w = u64::from_le_bytes(word);
        let low = w & LOW7;
        let nonzero = ((low + LOW7) | w) & HIGH;
        // At least 0x20 (0x20 + 0x60 reaches bit 7), not 0x7f (0x7f + 1
        // does), below 0x80 (bit 7 clear).
        let printable = (low + 0x60 * ONES) & !(low + ONES) & !w & HIGH;
        if nonzero != printable {
            return None;
        }
        if ended {
            if nonzero != 0 {
                return None;
            }
            continue;
        }
        // 0xff in each non-zero byte: they must be the word's first bytes.
        let full = (nonzero >> 7) * 0xff;
        if full & full.wrapping_add(1) != 0 {
            return None;
        }
        let n = full.trailing_ones() as usize / 8;
        len += n;
        ended = n < 8;
    }
    Some(len)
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Bytes an id is made of, and some it must not contain: printable
    /// ASCII, NUL, controls (C0, DEL), and parts of multi-byte UTF-8 (é,
    /// a C1 control, a stray continuation byte).
    fn byte() -> impl Strategy<Value = u8> {
        prop_oneof![
            4 => 0x20..0x7fu8,
            2 => Just(0u8),
            1 => prop_oneof![Just(b'\n'), Just(0x1f), Just(0x7f)],
            1 => prop_oneof![Just(0xc3), Just(0xa9), Just(0xc2), Just(0x85), Just(0x80), Just(0xff)],
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(5000))]

        /// The ASCII shortcut never changes the answer, error included.
        #[test]
        fn as_str_is_the_check_by_character(head in proptest::collection::vec(byte(), 0..=ID_LEN)) {
            // NUL-padded, as `Id::new` writes them; NULs within `head` test
            // bytes after a NUL.
            let mut bytes = [0u8; ID_LEN];
            bytes[..head.len()].copy_from_slice(&head);
            let id = Id::from_bytes(bytes);
            prop_assert_eq!(id.as_str(), id.as_str_checked_by_char());
        }
    }

    #[test]
    fn the_ascii_shortcut_takes_printable_ids_only() {
        let mut bytes = [0u8; ID_LEN];
        assert_eq!(printable_ascii_len(&bytes), Some(0));
        bytes[..3].copy_from_slice(b"p-1");
        assert_eq!(printable_ascii_len(&bytes), Some(3));
        bytes.fill(b'~');
        assert_eq!(printable_ascii_len(&bytes), Some(ID_LEN));
        bytes[5] = 0;
        assert_eq!(printable_ascii_len(&bytes), None, "a byte after a NUL");
        bytes[5] = 0x7f;
        assert_eq!(printable_ascii_len(&bytes), None, "DEL");
        bytes[5] = 0xc3;
        assert_eq!(printable_ascii_len(&bytes), None, "not ASCII");
    }
}
