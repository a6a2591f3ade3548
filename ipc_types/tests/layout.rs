//! The byte-layout tables of the crate docs (src/layout.md) against the code.

use core::mem::offset_of;
use gazecal_ipc_types::*;

const DOC: &str = include_str!("../src/layout.md");

#[derive(Debug, PartialEq)]
struct Row {
    offset: usize,
    size: usize,
    ty: String,
    field: String,
}

#[derive(Debug)]
struct Table {
    name: String,
    type_name: String,
    size: usize,
    rows: Vec<Row>,
}

fn unquote(s: &str) -> String {
    s.trim().trim_matches('`').to_owned()
}

/// Parses every `### `Name` — `type_name`, N bytes` section with its table.
fn tables() -> Vec<Table> {
    let mut out: Vec<Table> = Vec::new();
    for line in DOC.lines() {
        if let Some(head) = line.strip_prefix("### ") {
            let (name, rest) = head.split_once(" — ").expect("heading: `Name` — `type`, N bytes");
            let (type_name, size) = rest.split_once(", ").expect("heading has a size");
            let size = size
                .strip_suffix(" bytes")
                .expect("size in bytes")
                .parse()
                .unwrap();
            out.push(Table {
                name: unquote(name),
                type_name: unquote(type_name),
                size,
                rows: Vec::new(),
            });
        } else if line.starts_with("| ") && !line.starts_with("| offset") {
            let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
            assert_eq!(cells.len(), 5, "row {line:?} has 5 cells");
            let table = out.last_mut().expect("a row belongs to a section");
            table.rows.push(Row {
                offset: cells[0].parse().unwrap(),
                size: cells[1].parse().unwrap(),
                ty: unquote(cells[2]),
                field: unquote(cells[3]),
            });
        }
    }
    out
}

fn check<T: Payload>(table: &Table, direct: &[(&str, usize)]) {
    assert_eq!(table.type_name, T::TYPE_NAME, "{}: type name", table.name);
    // SAFETY: type_name only returns a static string.
    assert_eq!(
        unsafe { <T as ZeroCopySendName>::name() },
        T::TYPE_NAME,
        "{}: #[type_name]",
        table.name
    );
    assert_eq!(table.size, size_of::<T>(), "{}: size", table.name);
    let code: Vec<Row> = T::FIELDS
        .iter()
        .map(|f| Row {
            offset: f.offset,
            size: f.size,
            ty: f.ty.replace(' ', ""),
            field: f.name.to_owned(),
        })
        .collect();
    let doc: Vec<Row> = table
        .rows
        .iter()
        .map(|r| Row {
            ty: r.ty.replace(' ', ""),
            field: r.field.clone(),
            ..*r
        })
        .collect();
    assert_eq!(doc, code, "{}: doc table vs code", table.name);
    // offset_of! written out here, independently of the generated table
    let doc_offsets: Vec<(&str, usize)> = table.rows.iter().map(|r| (r.field.as_str(), r.offset)).collect();
    assert_eq!(doc_offsets, direct, "{}: doc vs offset_of!", table.name);
    // contiguous, no holes, nothing after the last field
    let mut end = 0;
    for r in &table.rows {
        assert_eq!(r.offset, end, "{}: hole before {}", table.name, r.field);
        end = r.offset + r.size;
    }
    assert_eq!(end, size_of::<T>(), "{}: trailing padding", table.name);
    assert_eq!(align_of::<T>(), 8, "{}: alignment", table.name);
}

/// Calls the iceoryx2 type name through its trait.
trait ZeroCopySendName {
    unsafe fn name() -> &'static str;
}
impl<T: iceoryx2::prelude::ZeroCopySend> ZeroCopySendName for T {
    unsafe fn name() -> &'static str {
        unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() }
    }
}

macro_rules! offsets {
    ($t:ty: $($f:ident),* $(,)?) => {
        &[$((stringify!($f), offset_of!($t, $f))),*]
    };
}

#[test]
fn layout_doc_matches_code() {
    let tables = tables();
    let names: Vec<&str> = tables.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "GazeFrame",
            "TargetUpdate",
            "SpeechEvent",
            "Watermark",
            "ActionEvent",
            "CorrectedGaze",
            "ModelParams",
            "ControlRequest",
            "ControlResponse"
        ]
    );
    for t in &tables {
        match t.name.as_str() {
            "GazeFrame" => check::<GazeFrame>(
                t,
                offsets!(GazeFrame: t, source_timestamp_ns, sequence, user, eye, head_rot, gaze, head, flags, reserved),
            ),
            "TargetUpdate" => check::<TargetUpdate>(t, offsets!(TargetUpdate: t, id, kind, op, pos)),
            "SpeechEvent" => check::<SpeechEvent>(t, offsets!(SpeechEvent: t, id, speaking, reserved)),
            "Watermark" => {
                check::<Watermark>(t, offsets!(Watermark: t, source_timestamp_ns, stream, reserved))
            }
            "ActionEvent" => {
                check::<ActionEvent>(t, offsets!(ActionEvent: t, user, object, action, has_pos, pos))
            }
            "CorrectedGaze" => check::<CorrectedGaze>(
                t,
                offsets!(CorrectedGaze: t, source_timestamp_ns, sequence, user, raw_gaze, corrected,
                    vfoa_target, vfoa_kind, model, sample_count, flags, receive_ns, publish_ns,
                    params_generation),
            ),
            "ModelParams" => check::<ModelParams>(
                t,
                offsets!(ModelParams: user, model, sample_count, params, generation, t_fit),
            ),
            "ControlRequest" => check::<ControlRequest>(
                t,
                offsets!(ControlRequest: request_id, op, model, user, offset, refit_every_samples,
                    refit_every_seconds),
            ),
            "ControlResponse" => check::<ControlResponse>(
                t,
                offsets!(ControlResponse: request_id, op, status, total, count, next_offset, message_len,
                    message, users, models, sample_counts, params, received, rejects),
            ),
            other => panic!("unexpected section {other}"),
        }
    }
}

#[test]
fn byte_view_round_trips() {
    let mut p = ModelParams::identity(Id::new("p1").unwrap());
    p.generation = 7;
    p.t_fit = 3.5;
    let bytes = p.as_bytes();
    assert_eq!(bytes.len(), 136);
    assert_eq!(&bytes[..2], b"p1");
    assert_eq!(&bytes[120..128], &7u64.to_ne_bytes());
    assert_eq!(ModelParams::from_bytes(bytes).unwrap(), p);
    assert_eq!(
        ModelParams::from_bytes(&bytes[1..]).unwrap_err(),
        PayloadError::Size {
            expected: 136,
            actual: 135
        }
    );
}
