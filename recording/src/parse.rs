//! Turning one parsed JSON line into a typed [`Header`] or [`Record`], with a
//! field-precise [`Failure`] for every missing field, wrong JSON type or wrong
//! array length. Unknown fields are ignored. `null` counts as absent for the
//! optional fields (`blink`, `pos`, `truth.vfoa`, `truth.gaze`, header text).

use serde_json::{Map, Value};

use crate::error::Problem;
use crate::record::{ActionKind, Header, Record, TargetKind, TruthVfoa};
use crate::validate::Failure;

type Object = Map<String, Value>;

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

fn wrong(field: &str, expected: &'static str, found: &Value) -> Failure {
    let found = json_type(found);
    (field.to_string(), Problem::WrongType { expected, found })
}

fn required<'a>(obj: &'a Object, field: &str) -> Result<&'a Value, Failure> {
    obj.get(field)
        .ok_or_else(|| (field.to_string(), Problem::Missing))
}

/// An optional field: absent and `null` are `None`.
fn optional<'a>(obj: &'a Object, field: &str) -> Option<&'a Value> {
    obj.get(field).filter(|v| !v.is_null())
}

fn as_str<'a>(field: &str, value: &'a Value) -> Result<&'a str, Failure> {
    value.as_str().ok_or_else(|| wrong(field, "a string", value))
}

fn as_f64(field: &str, value: &Value) -> Result<f64, Failure> {
    let number = value.as_f64().ok_or_else(|| wrong(field, "a number", value))?;
    if number.is_finite() {
        Ok(number)
    } else {
        Err((field.to_string(), Problem::NonFinite(number)))
    }
}

fn as_array<const N: usize>(field: &str, value: &Value) -> Result<[f64; N], Failure> {
    let items = value
        .as_array()
        .ok_or_else(|| wrong(field, "an array of numbers", value))?;
    if items.len() != N {
        let problem = Problem::WrongLength {
            expected: N,
            found: items.len(),
        };
        return Err((field.to_string(), problem));
    }
    let mut out = [0.0; N];
    for (i, (slot, item)) in out.iter_mut().zip(items).enumerate() {
        // The indexed field name is only built when there is an error to report.
        *slot = match item.as_f64() {
            Some(number) if number.is_finite() => number,
            _ => as_f64(&format!("{field}[{i}]"), item)?,
        };
    }
    Ok(out)
}

fn string(obj: &Object, field: &str) -> Result<String, Failure> {
    as_str(field, required(obj, field)?).map(str::to_string)
}

fn number(obj: &Object, field: &str) -> Result<f64, Failure> {
    as_f64(field, required(obj, field)?)
}

fn array<const N: usize>(obj: &Object, field: &str) -> Result<[f64; N], Failure> {
    as_array(field, required(obj, field)?)
}

fn boolean(field: &str, value: &Value) -> Result<bool, Failure> {
    value.as_bool().ok_or_else(|| wrong(field, "a boolean", value))
}

fn optional_string(obj: &Object, field: &str) -> Result<Option<String>, Failure> {
    optional(obj, field)
        .map(|v| as_str(field, v).map(str::to_string))
        .transpose()
}

fn bad_value(field: &str, value: &str, expected: &'static str) -> Failure {
    let problem = Problem::BadValue {
        value: value.to_string(),
        expected,
    };
    (field.to_string(), problem)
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

/// Parses a record of a known type; `Ok(None)` for an unknown type.
pub(crate) fn record(kind: &str, obj: &Object) -> Result<Option<Record>, Failure> {
    let record = match kind {
        "target" => {
            let kind_value = string(obj, "kind")?;
            let kind = match kind_value.as_str() {
                "person" => TargetKind::Person,
                "object" => TargetKind::Object,
                other => return Err(bad_value("kind", other, "\"person\" or \"object\"")),
            };
            Record::Target {
                t: number(obj, "t")?,
                id: string(obj, "id")?,
                kind,
                pos: array(obj, "pos")?,
            }
        }
        "target_gone" => Record::TargetGone {
            t: number(obj, "t")?,
            id: string(obj, "id")?,
        },
        "gaze" => Record::Gaze {
            t: number(obj, "t")?,
            user: string(obj, "user")?,
            eye: array(obj, "eye")?,
            head_rot: array(obj, "head_rot")?,
            gaze: array(obj, "gaze")?,
            head: array(obj, "head")?,
            blink: optional(obj, "blink")
                .map(|v| boolean("blink", v))
                .transpose()?
                .unwrap_or(false),
        },
        "speech" => Record::Speech {
            t: number(obj, "t")?,
            id: string(obj, "id")?,
            speaking: boolean("speaking", required(obj, "speaking")?)?,
        },
        "action" => {
            let t = number(obj, "t")?;
            let user = string(obj, "user")?;
            let object = string(obj, "object")?;
            let action_value = string(obj, "action")?;
            let action = match action_value.as_str() {
                "grasp" => ActionKind::Grasp,
                "release" => ActionKind::Release,
                other => return Err(bad_value("action", other, "\"grasp\" or \"release\"")),
            };
            let pos = optional(obj, "pos").map(|v| as_array("pos", v)).transpose()?;
            Record::Action {
                t,
                user,
                object,
                action,
                pos,
            }
        }
        "truth" => {
            let t = number(obj, "t")?;
            let user = string(obj, "user")?;
            let vfoa = match optional(obj, "vfoa") {
                None => TruthVfoa::Unannotated,
                Some(v) => match as_str("vfoa", v)? {
                    "aversion" => TruthVfoa::Aversion,
                    id => TruthVfoa::Target(id.to_string()),
                },
            };
            let gaze = optional(obj, "gaze").map(|v| as_array("gaze", v)).transpose()?;
            Record::Truth { t, user, vfoa, gaze }
        }
        _ => return Ok(None),
    };
    Ok(Some(record))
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
