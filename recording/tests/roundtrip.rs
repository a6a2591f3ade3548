//! Write → read round trips, plain and gzip, and the writer's refusals.

use gazecal_recording::{
    ActionKind, Header, Record, RecordingReader, RecordingWriter, TargetKind, TruthVfoa, WriteError,
};

/// Floats that are hard to print and read back exactly.
const AWKWARD: [f64; 8] = [
    0.1 + 0.2,
    1e-300,
    5e-324,
    -0.0,
    f64::MAX,
    std::f64::consts::PI,
    123_456_789.123_456_79,
    -2.2250738585072014e-308,
];

fn records() -> Vec<Record> {
    let q = [0.98f64, 0.0, 0.17, 0.0];
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    let head_rot = [q[0] / n, q[1] / n, q[2] / n, q[3] / n];
    vec![
        Record::Target {
            t: 0.0,
            id: "p2".into(),
            kind: TargetKind::Person,
            pos: [AWKWARD[0], AWKWARD[1], AWKWARD[2]],
        },
        Record::Target {
            t: 0.0,
            id: "cup3".into(),
            kind: TargetKind::Object,
            pos: [0.4, 0.75, 0.62],
        },
        Record::Gaze {
            t: 12.033,
            user: "p1".into(),
            eye: [AWKWARD[3], AWKWARD[4], AWKWARD[5]],
            head_rot,
            gaze: [AWKWARD[6], AWKWARD[7]],
            head: [0.35, 0.1],
            blink: false,
        },
        Record::Truth {
            t: 12.033,
            user: "p1".into(),
            vfoa: TruthVfoa::Target("p2".into()),
            gaze: Some([0.1 + 0.7, -1e-17]),
        },
        Record::Speech {
            t: 12.04,
            id: "p2".into(),
            speaking: true,
        },
        Record::Gaze {
            t: 12.066666666666666,
            user: "p1".into(),
            eye: [0.02, 1.15, 0.0],
            head_rot: [1.0, 0.0, 0.0, 0.0],
            gaze: [0.2, -0.05],
            head: [0.3, 0.1],
            blink: true,
        },
        Record::Truth {
            t: 12.066666666666666,
            user: "p1".into(),
            vfoa: TruthVfoa::Unannotated,
            gaze: None,
        },
        Record::Gaze {
            t: 12.1,
            user: "p1".into(),
            eye: [0.02, 1.15, 0.0],
            head_rot: [1.0, 0.0, 0.0, 0.0],
            gaze: [0.2, -0.05],
            head: [0.3, 0.1],
            blink: false,
        },
        Record::Truth {
            t: 12.1,
            user: "p1".into(),
            vfoa: TruthVfoa::Aversion,
            gaze: None,
        },
        Record::Action {
            t: 40.512,
            user: "p1".into(),
            object: "cup3".into(),
            action: ActionKind::Grasp,
            pos: Some([0.4, 0.75, 0.62]),
        },
        Record::Action {
            t: 41.0,
            user: "p1".into(),
            object: "cup3".into(),
            action: ActionKind::Release,
            pos: None,
        },
        Record::TargetGone {
            t: 50.0,
            id: "p2".into(),
        },
    ]
}

fn header() -> Header {
    let mut header = Header::new("round-trip");
    header.notes = Some("free \"text\" ✓".into());
    header.extra.insert("seed".into(), 42.into());
    header
}

fn write_file(path: &std::path::Path) {
    let mut writer = RecordingWriter::create(path).unwrap();
    writer.write_header(&header()).unwrap();
    for record in records() {
        writer.write(&record).unwrap();
    }
    writer.finish().unwrap();
}

fn assert_bit_exact(a: &[Record], b: &[Record]) {
    assert_eq!(a, b);
    // PartialEq treats -0.0 == 0.0: compare the bits through the debug form.
    for (x, y) in a.iter().zip(b) {
        assert_eq!(format!("{x:?}"), format!("{y:?}"));
    }
}

#[test]
fn plain_round_trip_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl");
    write_file(&path);
    let reader = RecordingReader::open(&path).unwrap();
    assert_eq!(reader.header(), &header());
    let back: Vec<Record> = reader.collect::<Result<_, _>>().unwrap();
    assert_bit_exact(&back, &records());
    if let Record::Gaze { eye, .. } = &back[2] {
        assert!(eye[0].is_sign_negative(), "-0.0 keeps its sign");
    }
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().count(), records().len() + 1);
    assert!(text.ends_with("}\n"));
    assert!(!text.contains('\r'));
}

#[test]
fn gzip_round_trip_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl.gz");
    write_file(&path);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..2], &[0x1f, 0x8b], "written compressed");
    let reader = RecordingReader::open(&path).unwrap();
    assert_eq!(reader.header(), &header());
    let back: Vec<Record> = reader.collect::<Result<_, _>>().unwrap();
    assert_bit_exact(&back, &records());
}

#[test]
fn gzip_detected_by_magic_bytes_whatever_the_name() {
    let dir = tempfile::tempdir().unwrap();
    let gz = dir.path().join("session.jsonl.gz");
    write_file(&gz);
    let misnamed = dir.path().join("session.jsonl");
    std::fs::rename(&gz, &misnamed).unwrap();
    let back: Vec<Record> = RecordingReader::open(&misnamed)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_bit_exact(&back, &records());
}

#[test]
fn written_lines_follow_the_spec() {
    let mut writer = RecordingWriter::new(Vec::new());
    writer.write_header(&header()).unwrap();
    for record in records() {
        writer.write(&record).unwrap();
    }
    let text = String::from_utf8(writer.finish().unwrap()).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines[0].starts_with(r#"{"type":"header","format":"gaze-session","version":1,"#));
    assert!(lines[3].starts_with(r#"{"type":"gaze","t":12.033,"user":"p1","#));
    assert!(!lines[3].contains("blink"), "blink omitted when false");
    assert!(lines[6].contains(r#""blink":true"#));
    assert!(lines[7].contains(r#""vfoa":null"#));
    assert!(!lines[7].contains(r#""gaze""#), "truth.gaze omitted when None");
    assert!(lines[9].contains(r#""vfoa":"aversion""#));
    assert!(lines[10].contains(r#""action":"grasp""#) && lines[10].contains(r#""pos""#));
    assert!(!lines[11].contains(r#""pos""#), "pos omitted when None");
    assert_eq!(lines[12], r#"{"type":"target_gone","t":50.0,"id":"p2"}"#);
}

fn gaze(t: f64) -> Record {
    Record::Gaze {
        t,
        user: "p1".into(),
        eye: [0.0, 1.2, 0.0],
        head_rot: [1.0, 0.0, 0.0, 0.0],
        gaze: [0.0, 0.0],
        head: [0.0, 0.0],
        blink: false,
    }
}

fn refused(record: Record, field: &str) {
    let mut writer = RecordingWriter::new(Vec::new());
    writer.write_header(&Header::new("x")).unwrap();
    writer.write(&gaze(1.0)).unwrap();
    let before = writer.lines_written();
    match writer.write(&record) {
        Err(e @ WriteError::Invalid { .. }) => {
            assert!(e.to_string().contains(&format!("`{field}`")), "{e}");
        }
        other => panic!("expected a refusal for {record:?}, got {other:?}"),
    }
    assert_eq!(writer.lines_written(), before);
    // The writer stays usable and wrote nothing for the refused record.
    writer.write(&gaze(2.0)).unwrap();
    let text = String::from_utf8(writer.finish().unwrap()).unwrap();
    assert_eq!(text.lines().count(), 3);
}

#[test]
fn writer_refuses_non_finite_numbers() {
    let mut g = gaze(1.5);
    if let Record::Gaze { eye, .. } = &mut g {
        eye[1] = f64::NAN;
    }
    refused(g, "eye[1]");
    refused(gaze(f64::INFINITY), "t");
    let target = Record::Target {
        t: 1.5,
        id: "a".into(),
        kind: TargetKind::Object,
        pos: [0.0, f64::NEG_INFINITY, 0.0],
    };
    refused(target, "pos[1]");
}

#[test]
fn writer_refuses_decreasing_t_and_other_breaks() {
    refused(gaze(0.5), "t");
    let mut g = gaze(1.5);
    if let Record::Gaze { head_rot, .. } = &mut g {
        *head_rot = [1.2, 0.0, 0.0, 0.0];
    }
    refused(g, "head_rot");
    let truth = Record::Truth {
        t: 1.0,
        user: "p1".into(),
        vfoa: TruthVfoa::Target("nobody".into()),
        gaze: None,
    };
    refused(truth, "vfoa");
    let truth = Record::Truth {
        t: 1.5,
        user: "p1".into(),
        vfoa: TruthVfoa::Aversion,
        gaze: None,
    };
    refused(truth, "t");
}

#[test]
fn writer_needs_the_header_first_and_once() {
    let mut writer = RecordingWriter::new(Vec::new());
    assert!(matches!(writer.write(&gaze(0.0)), Err(WriteError::NoHeader)));
    writer.write_header(&Header::default()).unwrap();
    assert!(matches!(
        writer.write_header(&Header::default()),
        Err(WriteError::HeaderTwice)
    ));
}

#[test]
fn random_floats_read_back_bit_exactly() {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut written = Vec::new();
    let mut writer = RecordingWriter::new(Vec::new());
    writer.write_header(&Header::new("floats")).unwrap();
    for i in 0..5000 {
        let mut pos = [0.0; 3];
        for p in &mut pos {
            *p = loop {
                let x = f64::from_bits(next());
                if x.is_finite() {
                    break x;
                }
            };
        }
        let record = Record::Target {
            t: i as f64 * 0.1,
            id: format!("o{i}"),
            kind: TargetKind::Object,
            pos,
        };
        writer.write(&record).unwrap();
        written.push(pos);
    }
    let bytes = writer.finish().unwrap();
    let reader = RecordingReader::new(bytes.as_slice(), "floats.jsonl").unwrap();
    let mut count = 0;
    for (record, expected) in reader.zip(&written) {
        let Record::Target { pos, .. } = record.unwrap() else {
            panic!("not a target")
        };
        for (a, b) in pos.iter().zip(expected) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        count += 1;
    }
    assert_eq!(count, written.len());
}
