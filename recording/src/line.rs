//! Typed parsing of one record line (every line after the header) straight
//! from its text, without building a `serde_json::Value` tree: the keys the
//! record types know are read into fixed slots (strings borrowed from the
//! line when they have no escapes, arrays into a fixed-size buffer), every
//! other key is skipped, and the slots are then checked in the same order,
//! with the same messages, as the spec's rules require.
//!
//! What is accepted and refused is exactly what parsing the line into a
//! `serde_json::Value` and reading fields from it accepts and refuses:
//! * every value, including those of unknown fields, is parsed through
//!   `deserialize_any`, so a number out of `f64` range, a bad escape or a
//!   nesting deeper than serde_json's limit is the same syntax error at the
//!   same column wherever it is;
//! * the slots never fail while the line is parsed — a value of the wrong
//!   JSON type is recorded as such and reported only once the record's
//!   `type` says the field matters (so an unknown `type` ignores every
//!   field, and a field of another record type is ignored);
//! * a key given twice keeps its last value, as a JSON object map does.
//!
//! A unit test compares both ways of parsing on many generated lines.
//!
//! Most lines never reach serde_json: [`fast`] scans the flat objects
//! writers produce and hands anything else to the serde_json parse.

use std::borrow::Cow;
use std::fmt;

use serde::de::{Deserialize, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};

use crate::error::Problem;
use crate::parse::field_at;
use crate::record::{ActionKind, Record, TargetKind, TruthVfoa};
use crate::validate::Failure;

mod fast;

/// The longest array any record field has (`head_rot`).
const MAX_ARRAY: usize = 4;

/// A problem with a line before any record could be built from it: the field
/// to blame when one is known, and what is wrong.
pub(crate) type LineFailure = (Option<String>, Problem);

/// The keys the record types read; every other key is skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Key {
    Type,
    T,
    Id,
    Kind,
    Pos,
    User,
    Eye,
    HeadRot,
    Gaze,
    Head,
    Blink,
    Speaking,
    Object,
    Action,
    Vfoa,
}

/// Number of [`Key`]s.
const KEYS: usize = 15;

impl Key {
    fn from_name(name: &str) -> Option<Key> {
        Some(match name {
            "type" => Key::Type,
            "t" => Key::T,
            "id" => Key::Id,
            "kind" => Key::Kind,
            "pos" => Key::Pos,
            "user" => Key::User,
            "eye" => Key::Eye,
            "head_rot" => Key::HeadRot,
            "gaze" => Key::Gaze,
            "head" => Key::Head,
            "blink" => Key::Blink,
            "speaking" => Key::Speaking,
            "object" => Key::Object,
            "action" => Key::Action,
            "vfoa" => Key::Vfoa,
            _ => return None,
        })
    }

    /// The key's name in the file, which is also the field an error blames.
    fn name(self) -> &'static str {
        match self {
            Key::Type => "type",
            Key::T => "t",
            Key::Id => "id",
            Key::Kind => "kind",
            Key::Pos => "pos",
            Key::User => "user",
            Key::Eye => "eye",
            Key::HeadRot => "head_rot",
            Key::Gaze => "gaze",
            Key::Head => "head",
            Key::Blink => "blink",
            Key::Speaking => "speaking",
            Key::Object => "object",
            Key::Action => "action",
            Key::Vfoa => "vfoa",
        }
    }
}

/// The value of a known key: as much of it as the record types need.
#[derive(Debug, Clone, PartialEq)]
enum Val<'a> {
    Null,
    Bool(bool),
    Number(f64),
    Str(Cow<'a, str>),
    Array(Numbers),
    Object,
}

impl Val<'_> {
    /// The JSON type's name, for messages.
    fn type_name(&self) -> &'static str {
        match self {
            Val::Null => JsonType::Null,
            Val::Bool(_) => JsonType::Bool,
            Val::Number(_) => JsonType::Number,
            Val::Str(_) => JsonType::Str,
            Val::Array(_) => JsonType::Array,
            Val::Object => JsonType::Object,
        }
        .name()
    }
}

/// A JSON type, in one byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum JsonType {
    Null,
    Bool,
    Number,
    Str,
    Array,
    Object,
}

impl JsonType {
    /// The name used in messages.
    fn name(self) -> &'static str {
        match self {
            JsonType::Null => "null",
            JsonType::Bool => "a boolean",
            JsonType::Number => "a number",
            JsonType::Str => "a string",
            JsonType::Array => "an array",
            JsonType::Object => "an object",
        }
    }
}

/// An array value: its length, its first [`MAX_ARRAY`] elements when they
/// are numbers, and the first element that is not a number.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Numbers {
    values: [f64; MAX_ARRAY],
    len: usize,
    /// Index and JSON type of the first element that is not a number.
    first_other: Option<(u32, JsonType)>,
}

/// The known keys of one line, each with its last value.
#[derive(Debug, Default)]
struct Fields<'a> {
    slots: [Option<Val<'a>>; KEYS],
}

/// A value that is parsed (so that it is checked exactly like any other)
/// and dropped.
struct Skip;

impl<'de> Deserialize<'de> for Skip {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(SkipVisitor)
    }
}

struct SkipVisitor;

impl<'de> Visitor<'de> for SkipVisitor {
    type Value = Skip;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, _: bool) -> Result<Skip, E> {
        Ok(Skip)
    }
    fn visit_i64<E>(self, _: i64) -> Result<Skip, E> {
        Ok(Skip)
    }
    fn visit_u64<E>(self, _: u64) -> Result<Skip, E> {
        Ok(Skip)
    }
    fn visit_f64<E>(self, _: f64) -> Result<Skip, E> {
        Ok(Skip)
    }
    fn visit_str<E>(self, _: &str) -> Result<Skip, E> {
        Ok(Skip)
    }
    fn visit_unit<E>(self) -> Result<Skip, E> {
        Ok(Skip)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Skip, A::Error> {
        while seq.next_element::<Skip>()?.is_some() {}
        Ok(Skip)
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Skip, A::Error> {
        while map.next_key::<Skip>()?.is_some() {
            map.next_value::<Skip>()?;
        }
        Ok(Skip)
    }
}

/// One array element: a number, or the JSON type name of anything else
/// (which is parsed in full, then dropped).
enum Element {
    Number(f64),
    Other(JsonType),
}

impl<'de> Deserialize<'de> for Element {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(ElementVisitor)
    }
}

struct ElementVisitor;

impl<'de> Visitor<'de> for ElementVisitor {
    type Value = Element;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, _: bool) -> Result<Element, E> {
        Ok(Element::Other(JsonType::Bool))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Element, E> {
        Ok(Element::Number(v as f64))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Element, E> {
        Ok(Element::Number(v as f64))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Element, E> {
        Ok(Element::Number(v))
    }
    fn visit_str<E>(self, _: &str) -> Result<Element, E> {
        Ok(Element::Other(JsonType::Str))
    }
    fn visit_unit<E>(self) -> Result<Element, E> {
        Ok(Element::Other(JsonType::Null))
    }
    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<Element, A::Error> {
        SkipVisitor
            .visit_seq(seq)
            .map(|_| Element::Other(JsonType::Array))
    }
    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Element, A::Error> {
        SkipVisitor
            .visit_map(map)
            .map(|_| Element::Other(JsonType::Object))
    }
}

impl<'de> Deserialize<'de> for Val<'de> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(ValVisitor)
    }
}

struct ValVisitor;

impl<'de> Visitor<'de> for ValVisitor {
    type Value = Val<'de>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<Val<'de>, E> {
        Ok(Val::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Val<'de>, E> {
        Ok(Val::Number(v as f64))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Val<'de>, E> {
        Ok(Val::Number(v as f64))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Val<'de>, E> {
        Ok(Val::Number(v))
    }
    fn visit_borrowed_str<E>(self, v: &'de str) -> Result<Val<'de>, E> {
        Ok(Val::Str(Cow::Borrowed(v)))
    }
    fn visit_str<E>(self, v: &str) -> Result<Val<'de>, E> {
        Ok(Val::Str(Cow::Owned(v.to_owned())))
    }
    fn visit_unit<E>(self) -> Result<Val<'de>, E> {
        Ok(Val::Null)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Val<'de>, A::Error> {
        let mut numbers = Numbers {
            len: 0,
            values: [0.0; MAX_ARRAY],
            first_other: None,
        };
        while let Some(element) = seq.next_element::<Element>()? {
            match element {
                Element::Number(v) => {
                    if let Some(slot) = numbers.values.get_mut(numbers.len) {
                        *slot = v;
                    }
                }
                Element::Other(found) => {
                    let index = u32::try_from(numbers.len).unwrap_or(u32::MAX);
                    numbers.first_other.get_or_insert((index, found));
                }
            }
            numbers.len += 1;
        }
        Ok(Val::Array(numbers))
    }
    fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<Val<'de>, A::Error> {
        SkipVisitor.visit_map(map).map(|_| Val::Object)
    }
}

/// An object key: one of the known [`Key`]s, or `None`.
struct KeyName(Option<Key>);

impl<'de> Deserialize<'de> for KeyName {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_str(KeyVisitor)
    }
}

struct KeyVisitor;

impl<'de> Visitor<'de> for KeyVisitor {
    type Value = KeyName;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an object key")
    }
    fn visit_str<E>(self, v: &str) -> Result<KeyName, E> {
        Ok(KeyName(Key::from_name(v)))
    }
}

/// Parses a line into the known fields it is given (left as they are for
/// anything but an object); returns whether the line is an object. Filling
/// caller-owned slots rather than returning them saves moving them around.
struct LineSeed<'f, 'a>(&'f mut Fields<'a>);

impl<'de> DeserializeSeed<'de> for LineSeed<'_, 'de> {
    type Value = bool;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<bool, D::Error> {
        deserializer.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for LineSeed<'_, 'de> {
    type Value = bool;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a JSON object")
    }
    fn visit_bool<E>(self, _: bool) -> Result<bool, E> {
        Ok(false)
    }
    fn visit_i64<E>(self, _: i64) -> Result<bool, E> {
        Ok(false)
    }
    fn visit_u64<E>(self, _: u64) -> Result<bool, E> {
        Ok(false)
    }
    fn visit_f64<E>(self, _: f64) -> Result<bool, E> {
        Ok(false)
    }
    fn visit_str<E>(self, _: &str) -> Result<bool, E> {
        Ok(false)
    }
    fn visit_unit<E>(self) -> Result<bool, E> {
        Ok(false)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<bool, A::Error> {
        SkipVisitor.visit_seq(seq).map(|_| false)
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<bool, A::Error> {
        while let Some(KeyName(key)) = map.next_key::<KeyName>()? {
            match key {
                Some(key) => self.0.slots[key as usize] = Some(map.next_value::<Val<'de>>()?),
                None => {
                    map.next_value::<Skip>()?;
                }
            }
        }
        Ok(true)
    }
}

/// The field-precise syntax error of a line that is not valid JSON; the
/// message is serde_json's without its "at line 1" (every line is line 1).
pub(crate) fn syntax_failure(text: &str, error: &serde_json::Error) -> LineFailure {
    let column = error.column();
    let message = error.to_string();
    let message = match message.rfind(" at line ") {
        Some(cut) => &message[..cut],
        None => &message,
    };
    let truncated = if error.is_eof() { "truncated line: " } else { "" };
    let problem = Problem::Syntax(format!("{truncated}{message} at column {column}"));
    (field_at(text, column), problem)
}

/// The known fields of `text` parsed through serde_json, and whether it is
/// an object (the slow path, which also finds every syntax error).
fn serde_fields(text: &str) -> Result<(Fields<'_>, bool), LineFailure> {
    let mut deserializer = serde_json::Deserializer::from_str(text);
    let mut fields = Fields::default();
    let object = LineSeed(&mut fields)
        .deserialize(&mut deserializer)
        .and_then(|object| deserializer.end().map(|()| object))
        .map_err(|e| syntax_failure(text, &e))?;
    Ok((fields, object))
}

/// For tests: when the fast path takes `text`, it finds the very fields
/// serde_json does (numbers compared to the bit, through their `Debug`
/// text, which tells `-0.0` from `0.0`); `None` when it leaves the line to
/// serde_json.
#[cfg(test)]
pub(crate) fn fast_path_agrees(text: &str) -> Option<bool> {
    let mut fast = Fields::default();
    fast::object(text, &mut fast)?;
    let serde = serde_fields(text).map(|(fields, object)| object.then_some(fields));
    Some(matches!(serde, Ok(Some(s)) if format!("{s:?}") == format!("{fast:?}")))
}

/// Parses one record line: `Ok(None)` for a record of unknown `type` (to be
/// skipped), an error for anything the spec refuses on its own line — a
/// syntax error, a line that is not an object, a missing or mistyped field, a
/// value outside its vocabulary, or a header after line 1. The checks that
/// need other lines (order of `t`, known ids) are the validator's.
pub(crate) fn record_line(text: &str) -> Result<Option<Record>, LineFailure> {
    let mut fields = Fields::default();
    if fast::object(text, &mut fields).is_none() {
        let (parsed, object) = serde_fields(text)?;
        if !object {
            return Err((None, Problem::NotAnObject));
        }
        fields = parsed;
    }
    let kind = match fields.get(Key::Type) {
        None => return Err((Some("type".into()), Problem::Missing)),
        Some(Val::Str(kind)) => kind,
        Some(other) => {
            let problem = Problem::WrongType {
                expected: "a string",
                found: other.type_name(),
            };
            return Err((Some("type".into()), problem));
        }
    };
    if kind == "header" {
        return Err((Some("type".into()), Problem::HeaderRepeated));
    }
    fields
        .record(kind)
        .map_err(|(field, problem)| (Some(field), problem))
}

fn wrong(key: Key, expected: &'static str, found: &Val) -> Failure {
    let found = found.type_name();
    (key.name().to_string(), Problem::WrongType { expected, found })
}

fn as_f64(field: &str, value: &Val) -> Result<f64, Failure> {
    match value {
        Val::Number(v) if v.is_finite() => Ok(*v),
        Val::Number(v) => Err((field.to_string(), Problem::NonFinite(*v))),
        other => {
            let found = other.type_name();
            let problem = Problem::WrongType {
                expected: "a number",
                found,
            };
            Err((field.to_string(), problem))
        }
    }
}

fn as_str<'v>(key: Key, value: &'v Val) -> Result<&'v str, Failure> {
    match value {
        Val::Str(s) => Ok(s),
        other => Err(wrong(key, "a string", other)),
    }
}

fn as_bool(key: Key, value: &Val) -> Result<bool, Failure> {
    match value {
        Val::Bool(b) => Ok(*b),
        other => Err(wrong(key, "a boolean", other)),
    }
}

fn as_array<const N: usize>(key: Key, value: &Val) -> Result<[f64; N], Failure> {
    let Val::Array(numbers) = value else {
        return Err(wrong(key, "an array of numbers", value));
    };
    if numbers.len != N {
        let problem = Problem::WrongLength {
            expected: N,
            found: numbers.len,
        };
        return Err((key.name().to_string(), problem));
    }
    if let Some((i, found)) = numbers.first_other {
        let problem = Problem::WrongType {
            expected: "a number",
            found: found.name(),
        };
        return Err((format!("{}[{i}]", key.name()), problem));
    }
    let mut out = [0.0; N];
    for (i, (slot, v)) in out.iter_mut().zip(numbers.values).enumerate() {
        if !v.is_finite() {
            return Err((format!("{}[{i}]", key.name()), Problem::NonFinite(v)));
        }
        *slot = v;
    }
    Ok(out)
}

fn bad_value(key: Key, value: &str, expected: &'static str) -> Failure {
    let problem = Problem::BadValue {
        value: value.to_string(),
        expected,
    };
    (key.name().to_string(), problem)
}

impl<'a> Fields<'a> {
    fn get(&self, key: Key) -> Option<&Val<'a>> {
        self.slots[key as usize].as_ref()
    }

    fn required(&self, key: Key) -> Result<&Val<'a>, Failure> {
        self.get(key)
            .ok_or_else(|| (key.name().to_string(), Problem::Missing))
    }

    /// An optional field: absent and `null` are `None`.
    fn optional(&self, key: Key) -> Option<&Val<'a>> {
        self.get(key).filter(|v| !matches!(v, Val::Null))
    }

    fn string(&self, key: Key) -> Result<String, Failure> {
        as_str(key, self.required(key)?).map(str::to_string)
    }

    fn number(&self, key: Key) -> Result<f64, Failure> {
        as_f64(key.name(), self.required(key)?)
    }

    fn array<const N: usize>(&self, key: Key) -> Result<[f64; N], Failure> {
        as_array(key, self.required(key)?)
    }

    fn optional_array<const N: usize>(&self, key: Key) -> Result<Option<[f64; N]>, Failure> {
        self.optional(key).map(|v| as_array(key, v)).transpose()
    }

    /// The record of type `kind` (fields checked in the order the spec lists
    /// them); `Ok(None)` for an unknown type.
    fn record(&self, kind: &str) -> Result<Option<Record>, Failure> {
        let record = match kind {
            "target" => {
                let kind = match as_str(Key::Kind, self.required(Key::Kind)?)? {
                    "person" => TargetKind::Person,
                    "object" => TargetKind::Object,
                    other => return Err(bad_value(Key::Kind, other, "\"person\" or \"object\"")),
                };
                Record::Target {
                    t: self.number(Key::T)?,
                    id: self.string(Key::Id)?,
                    kind,
                    pos: self.array(Key::Pos)?,
                }
            }
            "target_gone" => Record::TargetGone {
                t: self.number(Key::T)?,
                id: self.string(Key::Id)?,
            },
            "gaze" => Record::Gaze {
                t: self.number(Key::T)?,
                user: self.string(Key::User)?,
                eye: self.array(Key::Eye)?,
                head_rot: self.array(Key::HeadRot)?,
                gaze: self.array(Key::Gaze)?,
                head: self.array(Key::Head)?,
                blink: self
                    .optional(Key::Blink)
                    .map(|v| as_bool(Key::Blink, v))
                    .transpose()?
                    .unwrap_or(false),
            },
            "speech" => Record::Speech {
                t: self.number(Key::T)?,
                id: self.string(Key::Id)?,
                speaking: as_bool(Key::Speaking, self.required(Key::Speaking)?)?,
            },
            "action" => {
                let t = self.number(Key::T)?;
                let user = self.string(Key::User)?;
                let object = self.string(Key::Object)?;
                let action = match as_str(Key::Action, self.required(Key::Action)?)? {
                    "grasp" => ActionKind::Grasp,
                    "release" => ActionKind::Release,
                    other => return Err(bad_value(Key::Action, other, "\"grasp\" or \"release\"")),
                };
                Record::Action {
                    t,
                    user,
                    object,
                    action,
                    pos: self.optional_array(Key::Pos)?,
                }
            }
            "truth" => {
                let t = self.number(Key::T)?;
                let user = self.string(Key::User)?;
                let vfoa = match self.optional(Key::Vfoa) {
                    None => TruthVfoa::Unannotated,
                    Some(v) => match as_str(Key::Vfoa, v)? {
                        "aversion" => TruthVfoa::Aversion,
                        id => TruthVfoa::Target(id.to_string()),
                    },
                };
                let gaze = self.optional_array(Key::Gaze)?;
                Record::Truth { t, user, vfoa, gaze }
            }
            _ => return Ok(None),
        };
        Ok(Some(record))
    }
}
