//! Turning the header line, parsed into a JSON object, into a typed
//! [`Header`] (its unknown fields kept), with a field-precise [`Failure`] for
//! a missing field or a wrong JSON type; `null` counts as absent for the
//! optional header text. Also the field guess for syntax errors. (Record
//! lines are parsed without a JSON tree, in [`crate::line`].)

use serde_json::{Map, Value};

use crate::error::Problem;
use crate::record::Header;
use crate::validate::Failure;

pub(crate) type Object = Map<String, Value>;

/// The JSON type name of a value, for messages.
pub(crate) fn json_type(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

pub(crate) fn wrong(field: &str, expected: &'static str, found: &Value) -> Failure {
    let found = json_type(found);
    (field.to_string(), Problem::WrongType { expected, found })
}

pub(crate) fn required<'a>(obj: &'a Object, field: &str) -> Result<&'a Value, Failure> {
    obj.get(field)
        .ok_or_else(|| (field.to_string(), Problem::Missing))
}

/// An optional field: absent and `null` are `None`.
pub(crate) fn optional<'a>(obj: &'a Object, field: &str) -> Option<&'a Value> {
    obj.get(field).filter(|v| !v.is_null())
}

pub(crate) fn as_str<'a>(field: &str, value: &'a Value) -> Result<&'a str, Failure> {
    value.as_str().ok_or_else(|| wrong(field, "a string", value))
}

pub(crate) fn string(obj: &Object, field: &str) -> Result<String, Failure> {
    as_str(field, required(obj, field)?).map(str::to_string)
}

fn optional_string(obj: &Object, field: &str) -> Result<Option<String>, Failure> {
    optional(obj, field)
        .map(|v| as_str(field, v).map(str::to_string))
        .transpose()
}

/// Parses and checks the header object (line 1).
pub(crate) fn header(obj: &Object) -> Result<Header, Failure> {
    let format = string(obj, "format")?;
    if format != crate::FORMAT {
        return Err(("format".into(), Problem::WrongFormat(format)));
    }
    let version = required(obj, "version")?;
    match version.as_f64() {
        Some(v) if v == crate::VERSION as f64 => {}
        Some(_) => return Err(("version".into(), Problem::UnsupportedVersion(version.to_string()))),
        None => return Err(wrong("version", "a number", version)),
    }
    let mut extra = obj.clone();
    for key in ["type", "format", "version", "name", "clock", "notes"] {
        extra.remove(key);
    }
    Ok(Header {
        name: optional_string(obj, "name")?,
        clock: optional_string(obj, "clock")?,
        notes: optional_string(obj, "notes")?,
        extra,
    })
}

/// Best guess of the field a JSON syntax error falls in: the last object key
/// that starts before byte `column` (1-based) of `line`.
pub(crate) fn field_at(line: &str, column: usize) -> Option<String> {
    let mut end = column.min(line.len());
    while !line.is_char_boundary(end) {
        end -= 1;
    }
    let prefix = &line[..end];
    let mut last_key = None;
    let mut pending: Option<String> = None;
    let mut chars = prefix.chars();
    while let Some(c) = chars.next() {
        match c {
            '"' => {
                let mut text = String::new();
                let mut closed = false;
                while let Some(c) = chars.next() {
                    match c {
                        '\\' => {
                            chars.next();
                        }
                        '"' => {
                            closed = true;
                            break;
                        }
                        c => text.push(c),
                    }
                }
                pending = closed.then_some(text);
            }
            ':' => {
                if let Some(key) = pending.take() {
                    last_key = Some(key);
                }
            }
            c if c.is_whitespace() => {}
            _ => pending = None,
        }
    }
    last_key
}
