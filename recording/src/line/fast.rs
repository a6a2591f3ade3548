//! The fast path of [`super::record_line`]: a hand-written scanner for the
//! lines writers produce — one flat JSON object whose values are numbers,
//! strings without escapes, `true`, `false`, `null` or arrays of numbers —
//! that fills the same [`Fields`] serde_json would, about three times as
//! fast (most of a line is floats, and serde_json's exact float parsing is
//! the slow part).
//!
//! It never decides that a line is wrong: on anything beyond that grammar
//! (an escape, a control character, a nested object, an array element that
//! is not a number, a number with more than 19 digits after its leading
//! zeros (which might overflow serde_json's `u64`) or whose exponent has
//! more than four digits, a number out of `f64` range, any syntax
//! error) it gives up, and the caller parses the line again through
//! serde_json, which produces the record or the error exactly as before.
//!
//! Numbers come out bit-identical to serde_json's (with `float_roundtrip`):
//! * an integer literal is what serde_json makes of it — `u64` or `i64`
//!   converted with `as f64` (both correctly rounded), `-0` as `-0.0`;
//! * any other number is the correctly rounded value of its decimal text,
//!   which both serde_json (`float_roundtrip`) and the standard library's
//!   `str::parse::<f64>` compute. The standard parser (Eisel–Lemire with an
//!   exact fallback) is used rather than a crate: it is exact, maintained
//!   with the compiler, and fast on the ≤ 19-digit numbers writers emit.
//!
//! The unit tests below compare both ways on generated numbers and lines.

use std::borrow::Cow;

use super::{Fields, Key, Numbers, Val, MAX_ARRAY};

/// Parses `text` into `fields` if it is a flat object in the fast grammar;
/// `None` (with `fields` possibly half filled) otherwise.
pub(super) fn object<'a>(text: &'a str, fields: &mut Fields<'a>) -> Option<()> {
    let mut cursor = Cursor {
        text,
        bytes: text.as_bytes(),
        pos: 0,
    };
    cursor.space();
    cursor.eat(b'{')?;
    cursor.space();
    if cursor.eat(b'}').is_none() {
        loop {
            cursor.space();
            let key = cursor.string()?;
            cursor.space();
            cursor.eat(b':')?;
            cursor.space();
            let value = cursor.value()?;
            if let Some(key) = Key::from_name(key) {
                fields.slots[key as usize] = Some(value);
            }
            cursor.space();
            match cursor.next()? {
                b',' => {}
                b'}' => break,
                _ => return None,
            }
        }
    }
    cursor.space();
    (cursor.pos == cursor.bytes.len()).then_some(())
}

/// A position in a line.
struct Cursor<'a> {
    text: &'a str,
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    /// Skips JSON whitespace.
    #[inline]
    fn space(&mut self) {
        while let Some(b' ' | b'\n' | b'\t' | b'\r') = self.bytes.get(self.pos) {
            self.pos += 1;
        }
    }

    #[inline]
    fn peek(&self) -> Option<u8> {
        self.bytes.get(self.pos).copied()
    }

    #[inline]
    fn next(&mut self) -> Option<u8> {
        let b = self.peek()?;
        self.pos += 1;
        Some(b)
    }

    #[inline]
    fn eat(&mut self, expected: u8) -> Option<()> {
        (self.peek()? == expected).then(|| self.pos += 1)
    }

    /// A string without escapes or control characters, borrowed.
    #[inline]
    fn string(&mut self) -> Option<&'a str> {
        self.eat(b'"')?;
        let start = self.pos;
        // Eight bytes at a time while no quote, backslash or control
        // character is among them (keys and ids are short, so usually the
        // first word holds the closing quote).
        while let Some(word) = self.bytes.get(self.pos..self.pos + 8) {
            let mut eight = [0u8; 8];
            eight.copy_from_slice(word);
            let plain = plain_bytes(u64::from_le_bytes(eight));
            self.pos += plain;
            if plain < 8 {
                break;
            }
        }
        loop {
            match *self.bytes.get(self.pos)? {
                b'"' => break,
                b'\\' | 0..=0x1f => return None,
                _ => self.pos += 1,
            }
        }
        // Both ends are at ASCII quotes, hence at character boundaries.
        let s = self.text.get(start..self.pos)?;
        self.pos += 1;
        Some(s)
    }

    /// One value of the fast grammar.
    #[inline]
    fn value(&mut self) -> Option<Val<'a>> {
        match self.peek()? {
            b'"' => Some(Val::Str(Cow::Borrowed(self.string()?))),
            b'[' => Some(Val::Array(self.array()?)),
            b't' => self.literal(b"true", Val::Bool(true)),
            b'f' => self.literal(b"false", Val::Bool(false)),
            b'n' => self.literal(b"null", Val::Null),
            _ => Some(Val::Number(self.number()?)),
        }
    }

    fn literal(&mut self, word: &[u8], value: Val<'a>) -> Option<Val<'a>> {
        let end = self.pos + word.len();
        (self.bytes.get(self.pos..end)? == word).then(|| {
            self.pos = end;
            value
        })
    }

    /// An array of numbers.
    fn array(&mut self) -> Option<Numbers> {
        self.eat(b'[')?;
        let mut numbers = Numbers {
            values: [0.0; MAX_ARRAY],
            len: 0,
            first_other: None,
        };
        self.space();
        if self.eat(b']').is_some() {
            return Some(numbers);
        }
        loop {
            self.space();
            let v = self.number()?;
            if let Some(slot) = numbers.values.get_mut(numbers.len) {
                *slot = v;
            }
            numbers.len += 1;
            self.space();
            match self.next()? {
                b',' => {}
                b']' => return Some(numbers),
                _ => return None,
            }
        }
    }

    /// A JSON number, as serde_json would make it an `f64`.
    #[inline]
    fn number(&mut self) -> Option<f64> {
        let start = self.pos;
        let negative = self.eat(b'-').is_some();
        let int_start = self.pos;
        match self.next()? {
            b'0' => {
                if matches!(self.peek(), Some(b'0'..=b'9')) {
                    return None; // a leading zero: serde_json's error
                }
            }
            b'1'..=b'9' => self.skip_digits(),
            _ => return None,
        }
        let int_end = self.pos;
        let mut integer = true;
        if self.eat(b'.').is_some() {
            integer = false;
            let before = self.pos;
            self.skip_digits();
            if self.pos == before {
                return None;
            }
        }
        let digits_end = self.pos;
        if let Some(b'e' | b'E') = self.peek() {
            integer = false;
            self.pos += 1;
            if let Some(b'+' | b'-') = self.peek() {
                self.pos += 1;
            }
            let before = self.pos;
            self.skip_digits();
            let digits = self.pos - before;
            if digits == 0 || digits > 4 {
                return None;
            }
        }
        // serde_json gathers the digits (point left out) into a u64 and
        // takes another path once they overflow it: leave those to it. At
        // most 19 digits after the leading zeros cannot overflow.
        // The integer part has no leading zero but a lone one, so only a
        // fraction after "0." can have leading zeros to discount.
        let point = usize::from(digits_end > int_end);
        let mut significant = digits_end - int_start - point;
        if significant > 19 && self.bytes[int_start] == b'0' {
            let zeros = self.bytes[int_start..digits_end]
                .iter()
                .take_while(|b| matches!(b, b'0' | b'.'))
                .filter(|b| **b == b'0')
                .count();
            significant -= zeros;
        }
        if significant > 19 {
            return None;
        }
        let value = if integer {
            // serde_json: a u64, or a negative i64, or (for -0 and below
            // i64::MIN) the negated u64 as a float.
            let mut significand: u64 = 0;
            for &c in &self.bytes[int_start..int_end] {
                significand = significand * 10 + u64::from(c - b'0');
            }
            if !negative {
                significand as f64
            } else {
                let neg = (significand as i64).wrapping_neg();
                if neg >= 0 {
                    -(significand as f64)
                } else {
                    neg as f64
                }
            }
        } else {
            self.text.get(start..self.pos)?.parse::<f64>().ok()?
        };
        value.is_finite().then_some(value)
    }

    /// Skips decimal digits.
    #[inline]
    fn skip_digits(&mut self) {
        while let Some(b'0'..=b'9') = self.peek() {
            self.pos += 1;
        }
    }
}

/// How many of the eight bytes of `word` (little-endian: the first byte is
/// the lowest) come before the first quote, backslash or control character
/// (below 0x20). Each test marks the high bit of a byte that matches
/// exactly; a borrow out of a matching byte can only mark the bytes after
/// it, which do not count.
#[inline]
fn plain_bytes(word: u64) -> usize {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGH: u64 = 0x8080_8080_8080_8080;
    let zero_byte = |v: u64| v.wrapping_sub(ONES) & !v & HIGH;
    let quote = zero_byte(word ^ (ONES * u64::from(b'"')));
    let backslash = zero_byte(word ^ (ONES * u64::from(b'\\')));
    let control = word.wrapping_sub(ONES * 0x20) & !word & HIGH;
    ((quote | backslash | control).trailing_zeros() / 8) as usize
}

#[cfg(test)]
mod tests {
    use super::super::{serde_fields, Fields};
    use super::*;
    use proptest::prelude::*;

    /// The fast parse of a lone number (as the value of an unknown-free
    /// object's `t`), or `None` when it gives up.
    fn fast_number(text: &str) -> Option<f64> {
        let line = format!("{{\"t\":{text}}}");
        let mut fields = Fields::default();
        object(&line, &mut fields)?;
        match &fields.slots[Key::T as usize] {
            Some(Val::Number(v)) => Some(*v),
            other => panic!("{text}: {other:?}"),
        }
    }

    /// serde_json's number, the way the typed parser reads one.
    fn serde_number(text: &str) -> Option<f64> {
        let line = format!("{{\"t\":{text}}}");
        let (fields, _) = serde_fields(&line).ok()?;
        match &fields.slots[Key::T as usize] {
            Some(Val::Number(v)) => Some(*v),
            _ => None,
        }
    }

    /// Whenever the fast parse gives a number, it is serde_json's, to the bit.
    fn agree(text: &str) -> Result<(), TestCaseError> {
        if let Some(fast) = fast_number(text) {
            let serde = serde_number(text);
            prop_assert_eq!(
                Some(fast.to_bits()),
                serde.map(f64::to_bits),
                "{} → fast {:?}, serde {:?}",
                text,
                fast,
                serde
            );
        }
        Ok(())
    }

    #[test]
    fn edge_numbers_parse_as_serde_json_does_or_are_left_to_it() {
        let taken = [
            "0",
            "-0",
            "0.0",
            "-0.0",
            "1",
            "-1",
            "1e3",
            "1E3",
            "1e+3",
            "1e-3",
            "-0e5",
            "0.1e-400",
            "1e-400",
            "-1e-400",
            "2.2250738585072011e-308",
            "4.9e-324",
            "2.4703282292062328e-324",
            "1.7976931348623157e308",
            "9007199254740993",
            "-9007199254740993",
            "18446744073709551615",
            "-9223372036854775808",
            "-9223372036854775809",
            "-18446744073709551615",
            "0.30000000000000004",
            "123456789012345678.9",
            "-0.0018801014726920352",
        ];
        for text in taken {
            agree(text).unwrap();
        }
        let left = [
            "1e9999",
            "1e99999",
            "1.8e308",
            "-1.8e308",
            "18446744073709551616",
            "1.23456789012345678901",
            "01",
            "-",
            "1.",
            ".5",
            "+1",
            "1e",
            "1e+",
            "NaN",
            "inf",
            "0x10",
            "1.5.2",
            "--1",
        ];
        for text in left {
            assert_eq!(fast_number(text), None, "{text}");
        }
        // Taken at all (the point of the fast path): every number above
        // that is in range and not too long.
        for text in [
            "0",
            "-0",
            "1e-400",
            "-9223372036854775809",
            "-0.0018801014726920352",
        ] {
            assert!(fast_number(text).is_some(), "{text}");
        }
        assert_eq!(fast_number("-0").map(f64::to_bits), Some((-0.0f64).to_bits()));
        assert_eq!(fast_number("-0.0").map(f64::to_bits), Some((-0.0f64).to_bits()));
    }

    /// A number in JSON's grammar, built from parts (digits possibly many).
    fn json_number() -> impl Strategy<Value = String> {
        (
            any::<bool>(),
            "(0|[1-9][0-9]{0,21})",
            proptest::option::of("[0-9]{1,24}"),
            proptest::option::of(("[eE]", "[+-]?", "[0-9]{1,5}")),
        )
            .prop_map(|(negative, int, frac, exp)| {
                let mut s = String::new();
                if negative {
                    s.push('-');
                }
                s.push_str(&int);
                if let Some(frac) = frac {
                    s.push('.');
                    s.push_str(&frac);
                }
                if let Some((e, sign, digits)) = exp {
                    s.push_str(&e);
                    s.push_str(&sign);
                    s.push_str(&digits);
                }
                s
            })
    }

    #[test]
    fn plain_bytes_stops_at_the_first_quote_backslash_or_control_character() {
        let stops = |b: u8| b == b'"' || b == b'\\' || b < 0x20;
        for byte in 0..=255u8 {
            for at in 0..8 {
                let mut eight = *b"abcdefgh";
                eight[at] = byte;
                let expected = if stops(byte) { at } else { 8 };
                assert_eq!(
                    plain_bytes(u64::from_le_bytes(eight)),
                    expected,
                    "{byte:#x} at {at}"
                );
                // Whatever follows the first stop does not count, and any
                // byte before it that is not a stop (non-ASCII too) passes.
                for (before, after) in [(0x80u8, 0x00u8), (0xFF, 0x22), (0x20, 0x5C), (0x7F, 0x01)] {
                    let mut word = [after; 8];
                    word[..at].fill(before);
                    word[at] = if stops(byte) { byte } else { b'"' };
                    assert_eq!(
                        plain_bytes(u64::from_le_bytes(word)),
                        at,
                        "{byte:#x} at {at} after {before:#x}"
                    );
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 20_000, ..ProptestConfig::default() })]

        #[test]
        fn formatted_floats_parse_as_serde_json_does(bits in any::<u64>()) {
            let v = f64::from_bits(bits);
            prop_assume!(v.is_finite());
            let texts = [
                format!("{v}"),
                format!("{v:e}"),
                format!("{v:.3}"),
                format!("{v:.20e}"),
                serde_json::to_string(&v).unwrap_or_default(),
            ];
            for text in &texts {
                agree(text)?;
            }
            // What writers emit (serde_json, ryu) always takes the fast path.
            let written = serde_json::to_string(&v).unwrap_or_default();
            prop_assert_eq!(fast_number(&written).map(f64::to_bits), Some(bits), "{}", written);
        }

        #[test]
        fn json_numbers_parse_as_serde_json_does(text in json_number()) {
            agree(&text)?;
        }

        #[test]
        fn integers_parse_as_serde_json_does(v in any::<i64>(), u in any::<u64>()) {
            agree(&v.to_string())?;
            agree(&u.to_string())?;
            prop_assert!(fast_number(&v.to_string()).is_some());
        }
    }
}
