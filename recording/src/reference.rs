//! The reference parse of a record line, through a `serde_json::Value`
//! tree — how the reader parsed records before [`crate::line`] — kept for
//! the test that both accept and refuse the same lines with the same errors.

use serde_json::Value;

use crate::error::Problem;
use crate::line::{syntax_failure, LineFailure};
use crate::parse::{as_str, json_type, optional, required, string, wrong, Object};
use crate::record::{ActionKind, Record, TargetKind, TruthVfoa};
use crate::validate::Failure;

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

fn number(obj: &Object, field: &str) -> Result<f64, Failure> {
    as_f64(field, required(obj, field)?)
}

fn array<const N: usize>(obj: &Object, field: &str) -> Result<[f64; N], Failure> {
    as_array(field, required(obj, field)?)
}

fn boolean(field: &str, value: &Value) -> Result<bool, Failure> {
    value.as_bool().ok_or_else(|| wrong(field, "a boolean", value))
}

fn bad_value(field: &str, value: &str, expected: &'static str) -> Failure {
    let problem = Problem::BadValue {
        value: value.to_string(),
        expected,
    };
    (field.to_string(), problem)
}

/// Parses a record of a known type; `Ok(None)` for an unknown type.
fn record(kind: &str, obj: &Object) -> Result<Option<Record>, Failure> {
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

/// Parses one record line as the reader did before [`crate::line`].
pub(crate) fn record_line(text: &str) -> Result<Option<Record>, LineFailure> {
    let value: Value = serde_json::from_str(text).map_err(|e| syntax_failure(text, &e))?;
    let Value::Object(obj) = value else {
        return Err((None, Problem::NotAnObject));
    };
    let kind = match obj.get("type") {
        None => return Err((Some("type".into()), Problem::Missing)),
        Some(Value::String(kind)) => kind.clone(),
        Some(other) => {
            let found = json_type(other);
            let problem = Problem::WrongType {
                expected: "a string",
                found,
            };
            return Err((Some("type".into()), problem));
        }
    };
    if kind == "header" {
        return Err((Some("type".into()), Problem::HeaderRepeated));
    }
    record(&kind, &obj).map_err(|(field, problem)| (Some(field), problem))
}

/// The typed parse and the reference parse agree on every line: the same
/// record, or the same field and message.
#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Valid records of every type, as (key, JSON value text) fields.
    const BASES: [&[(&str, &str)]; 8] = [
        &[
            ("type", r#""target""#),
            ("t", "12.033"),
            ("id", r#""p2""#),
            ("kind", r#""person""#),
            ("pos", "[0.81,1.12,2.05]"),
        ],
        &[("type", r#""target_gone""#), ("t", "12"), ("id", r#""p2""#)],
        &[
            ("type", r#""gaze""#),
            ("t", "12.033"),
            ("user", r#""p1""#),
            ("eye", "[0.02,1.15,0.0]"),
            ("head_rot", "[0.98,0.0,0.17,0.0]"),
            ("gaze", "[0.21,-0.05]"),
            ("head", "[0.35,0.10]"),
        ],
        &[
            ("type", r#""speech""#),
            ("t", "12.040"),
            ("id", r#""p2""#),
            ("speaking", "true"),
        ],
        &[
            ("type", r#""action""#),
            ("t", "40.512"),
            ("user", r#""p1""#),
            ("object", r#""cup3""#),
            ("action", r#""grasp""#),
            ("pos", "[0.40,0.75,0.62]"),
        ],
        &[
            ("type", r#""truth""#),
            ("t", "12.033"),
            ("user", r#""p1""#),
            ("vfoa", r#""p2""#),
            ("gaze", "[0.1,0.2]"),
        ],
        &[("type", r#""imu""#), ("t", "1"), ("acc", "[1,2,3]")],
        &[
            ("type", r#""header""#),
            ("format", r#""gaze-session""#),
            ("version", "1"),
        ],
    ];

    const KEYS: [&str; 22] = [
        "type",
        "t",
        "id",
        "kind",
        "pos",
        "user",
        "eye",
        "head_rot",
        "gaze",
        "head",
        "blink",
        "speaking",
        "object",
        "action",
        "vfoa",
        "x",
        "confidence",
        r"\u0074",
        r"\u0070os",
        "",
        "Type",
        "head_rot ",
    ];

    const VALUES: [&str; 52] = [
        "null",
        "true",
        "false",
        "0",
        "-0",
        "1",
        "-3",
        "1.5",
        "1e3",
        "1e999",
        "-1e999",
        "18446744073709551616",
        "-9223372036854775809",
        "0.1e-400",
        r#""x""#,
        r#""""#,
        r#""p2""#,
        r#""p1""#,
        r#""person""#,
        r#""object""#,
        r#""grasp""#,
        r#""release""#,
        r#""aversion""#,
        r#""target""#,
        r#""gaze""#,
        r#""truth""#,
        r#""header""#,
        r#""\u0070\u0032""#,
        r#""\ud800""#,
        r#""bad \q escape""#,
        "\"\u{e9}t\u{e9}\"",
        "[]",
        "[1]",
        "[1,2]",
        "[1,2,3]",
        "[1.0,0,0,0]",
        "[1,2,3,4,5]",
        r#"[1,"x",3]"#,
        r#"["a",null]"#,
        "[[1],2,3]",
        r#"[1,{"a":1},3]"#,
        "{}",
        r#"{"a":[1,2],"b":{"c":null}}"#,
        "NaN",
        "[0.5,NaN]",
        "tru",
        r#""unterminated"#,
        "[1,2,",
        "[1 2]",
        "01",
        "[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]",
        "[1e999]",
    ];

    /// Bytes inserted by the character-level mutations.
    const CHARS: &[u8] = b",:{}[]\" x1\\n-.e";

    /// Whole lines that are no object, or barely one.
    const LINES: [&str; 12] = [
        "[1,2]",
        "\"text\"",
        "12",
        "null",
        "true",
        "{}",
        "{\"type\":\"gaze\"} x",
        "{\"type\":\"gaze\",}",
        "{1:2}",
        "{\"type\" \"gaze\"}",
        "[1,{\"a\":}]",
        " {\"type\":\"imu\"} ",
    ];

    fn render(fields: &[(String, String)]) -> String {
        let body: Vec<String> = fields.iter().map(|(k, v)| format!("\"{k}\":{v}")).collect();
        format!("{{{}}}", body.join(","))
    }

    /// Builds a line from a base record, field edits and one optional
    /// byte-level edit.
    fn line(base: usize, edits: &[(u8, usize, usize)], bytes: Option<(u8, usize, usize)>) -> String {
        let mut fields: Vec<(String, String)> = BASES[base % BASES.len()]
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        for &(op, key, value) in edits {
            let (pick, key) = (value, KEYS[key % KEYS.len()].to_string());
            let value = VALUES[value % VALUES.len()].to_string();
            match op % 5 {
                0 => match fields.iter_mut().find(|(k, _)| *k == key) {
                    Some(field) => field.1 = value,
                    None => fields.push((key, value)),
                },
                1 => fields.retain(|(k, _)| *k != key),
                2 => fields.push((key, value)),
                3 if !fields.is_empty() => {
                    let moved = fields.remove(pick % fields.len());
                    fields.push(moved);
                }
                _ => fields.insert(0, (key, value)),
            }
        }
        let mut text = render(&fields);
        if let Some((op, at, c)) = bytes {
            let mut at = at % (text.len() + 1);
            while !text.is_char_boundary(at) {
                at -= 1;
            }
            match op % 4 {
                0 => text.truncate(at),
                1 if at < text.len() => {
                    text.remove(at);
                }
                2 => text.insert(at, CHARS[c % CHARS.len()] as char),
                _ => text = LINES[c % LINES.len()].to_string(),
            }
        }
        text
    }

    type Outcome = Result<Option<String>, (Option<String>, String)>;

    fn outcome(result: Result<Option<Record>, LineFailure>) -> Outcome {
        result
            .map(|r| r.map(|r| format!("{r:?}")))
            .map_err(|(field, problem)| (field, problem.to_string()))
    }

    fn both(text: &str) -> (Outcome, Outcome) {
        (
            outcome(crate::line::record_line(text)),
            outcome(record_line(text)),
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 20_000, ..ProptestConfig::default() })]

        #[test]
        fn typed_parse_equals_the_value_parse(
            base in 0..BASES.len(),
            edits in proptest::collection::vec((0..5u8, 0..KEYS.len(), 0..VALUES.len()), 0..5),
            bytes in proptest::option::weighted(0.3, (0..4u8, 0..400usize, 0..16usize)),
        ) {
            let text = line(base, &edits, bytes);
            let (typed, reference) = both(&text);
            prop_assert_eq!(typed, reference, "line {}", text);
            prop_assert_ne!(crate::line::fast_path_agrees(&text), Some(false), "fast path on {}", text);
        }
    }

    /// The name of a problem's variant, e.g. `WrongType`.
    fn variant(problem: &Problem) -> String {
        let debug = format!("{problem:?}");
        debug.split(['(', ' ', '{']).next().unwrap_or("").to_string()
    }

    #[test]
    fn the_generator_reaches_records_and_every_kind_of_line_error() {
        let mut kinds = std::collections::BTreeSet::new();
        let (mut records, mut fast) = (0, 0);
        let mut check = |text: String| {
            let (typed, reference) = both(&text);
            assert_eq!(typed, reference, "line {text}");
            if let Some(agrees) = crate::line::fast_path_agrees(&text) {
                assert!(agrees, "fast path on {text}");
                fast += 1;
            }
            match crate::line::record_line(&text) {
                Ok(Some(_)) => records += 1,
                Ok(None) => {}
                Err((_, problem)) => {
                    kinds.insert(variant(&problem));
                }
            }
        };
        for base in 0..BASES.len() {
            for key in 0..KEYS.len() {
                for value in 0..VALUES.len() {
                    for op in 0..5u8 {
                        check(line(base, &[(op, key, value)], None));
                    }
                }
            }
            for at in 0..200 {
                for op in 0..4u8 {
                    check(line(base, &[], Some((op, at, at))));
                }
            }
        }
        assert!(records > 1000, "{records} valid records");
        assert!(fast > 10_000, "{fast} lines through the fast path");
        for kind in [
            "Syntax",
            "NotAnObject",
            "Missing",
            "WrongType",
            "WrongLength",
            "BadValue",
            "HeaderRepeated",
        ] {
            assert!(kinds.contains(kind), "no {kind} error among {kinds:?}");
        }
    }
}
