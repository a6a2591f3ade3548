//! Every malformed input is refused with the right line number and field.

use gazecal_recording::{ReadError, Record, RecordingReader, TruthVfoa};

const HEADER: &str = r#"{"type":"header","format":"gaze-session","version":1,"name":"m"}"#;
const TARGET: &str = r#"{"type":"target","t":1.0,"id":"p2","kind":"person","pos":[0.8,1.1,2.0]}"#;
const GAZE: &str = r#"{"type":"gaze","t":1.0,"user":"p1","eye":[0.0,1.1,0.0],"head_rot":[1.0,0.0,0.0,0.0],"gaze":[0.2,-0.05],"head":[0.3,0.1]}"#;

/// Everything a reader yields, with its line number after each item.
fn items<R: std::io::BufRead>(reader: RecordingReader<R>) -> Vec<(Result<Record, String>, u64)> {
    let mut reader = reader;
    let mut out = Vec::new();
    while let Some(item) = reader.next() {
        out.push((item.map_err(|e| e.to_string()), reader.line()));
    }
    out
}

/// Reads `lines` joined with `\n`; returns the records or the error text.
/// Reading ahead in blocks of several sizes must give exactly the same
/// records, error and line numbers as reading line by line.
fn read(text: &str) -> Result<Vec<Record>, String> {
    let open = || RecordingReader::new(text.as_bytes(), "meeting.jsonl").map_err(|e| e.to_string());
    let by_line = items(open()?);
    for block in [2, 3, 1000] {
        assert_eq!(
            items(open()?.parse_ahead(block)),
            by_line,
            "blocks of {block} lines"
        );
    }
    let expected: Result<Vec<Record>, String> = by_line.into_iter().map(|(item, _)| item).collect();
    let mut records = Vec::new();
    let pipelined = open()?.try_for_each_pipelined(|record| {
        records.push(record);
        Ok::<(), Text>(())
    });
    let pipelined = pipelined.map(|()| records).map_err(|Text(e)| e);
    assert_eq!(pipelined, expected, "pipelined");
    expected
}

/// An error as its message, for [`RecordingReader::try_for_each_pipelined`].
#[derive(Debug)]
struct Text(String);

impl From<ReadError> for Text {
    fn from(e: ReadError) -> Self {
        Text(e.to_string())
    }
}

fn lines(body: &[&str]) -> String {
    let mut text = body.join("\n");
    text.push('\n');
    text
}

/// Asserts that `body` fails at `line` blaming `field`, and returns the message.
fn fails(body: &[&str], line: u64, field: &str) -> String {
    let message = read(&lines(body)).expect_err("must be refused");
    let at = format!("meeting.jsonl:{line}: ");
    assert!(message.starts_with(&at), "expected {at:?} in {message:?}");
    assert!(
        message.contains(&format!("field `{field}`")),
        "expected field {field} in {message:?}"
    );
    message
}

#[test]
fn valid_input_reads() {
    let records = read(&lines(&[HEADER, TARGET, GAZE])).unwrap();
    assert_eq!(records.len(), 2);
}

#[test]
fn the_error_renders_as_documented() {
    let bad = GAZE.replace("[1.0,0.0,0.0,0.0]", "[1.2,0.0,0.0,0.0]");
    let mut body = vec![HEADER];
    body.extend(std::iter::repeat_n(TARGET, 15));
    body.push(&bad);
    let message = read(&lines(&body)).unwrap_err();
    let norm = 1.2f64;
    assert_eq!(
        message,
        format!("meeting.jsonl:17: field `head_rot`: quaternion norm {norm} is not within 1 ± 0.01")
    );
}

#[test]
fn truncated_last_line() {
    let truncated = &GAZE[..GAZE.find("\"head_rot\":[1.0,0").unwrap() + 17];
    let text = format!("{HEADER}\n{TARGET}\n{truncated}");
    let message = read(&text).unwrap_err();
    assert!(
        message.starts_with("meeting.jsonl:3: field `head_rot`: invalid JSON"),
        "{message}"
    );
}

#[test]
fn wrong_json_type() {
    fails(&[HEADER, &TARGET.replace("\"p2\"", "2")], 2, "id");
    fails(
        &[HEADER, TARGET, &GAZE.replace("\"t\":1.0", "\"t\":\"1.0\"")],
        3,
        "t",
    );
    let msg = fails(
        &[HEADER, &TARGET.replace("[0.8,1.1,2.0]", "[0.8,\"1.1\",2.0]")],
        2,
        "pos[1]",
    );
    assert!(msg.contains("expected a number, found a string"), "{msg}");
    fails(
        &[HEADER, r#"{"type":"speech","t":1,"id":"p2","speaking":1}"#],
        2,
        "speaking",
    );
}

#[test]
fn wrong_array_length() {
    let msg = fails(
        &[HEADER, TARGET, &GAZE.replace("[0.2,-0.05]", "[0.2]")],
        3,
        "gaze",
    );
    assert!(msg.contains("expected an array of 2 numbers, found 1"), "{msg}");
}

#[test]
fn nan_token() {
    fails(
        &[HEADER, TARGET, &GAZE.replace("[0.2,-0.05]", "[NaN,-0.05]")],
        3,
        "gaze",
    );
    fails(&[HEADER, &TARGET.replace("\"t\":1.0", "\"t\":NaN")], 2, "t");
}

#[test]
fn unsorted_t_reports_the_first_breaking_record() {
    let early = GAZE.replace("\"t\":1.0", "\"t\":0.5");
    let later = GAZE.replace("\"t\":1.0", "\"t\":0.2");
    let msg = fails(&[HEADER, TARGET, GAZE, &early, &later], 4, "t");
    assert!(msg.contains("t = 0.5 is earlier than t = 1 on line 3"), "{msg}");
}

#[test]
fn unknown_target_in_truth_vfoa() {
    let truth = r#"{"type":"truth","t":1.0,"user":"p1","vfoa":"p9"}"#;
    let msg = fails(&[HEADER, TARGET, GAZE, truth], 4, "vfoa");
    assert!(msg.contains("truth.vfoa") && msg.contains("\"p9\""), "{msg}");
    // A target that is gone is no longer current.
    let gone = r#"{"type":"target_gone","t":1.0,"id":"p2"}"#;
    let truth = r#"{"type":"truth","t":1.0,"user":"p1","vfoa":"p2"}"#;
    fails(&[HEADER, TARGET, gone, GAZE, truth], 5, "vfoa");
    // The known one is fine.
    let records = read(&lines(&[HEADER, TARGET, GAZE, truth])).unwrap();
    assert!(matches!(&records[2], Record::Truth { vfoa: TruthVfoa::Target(id), .. } if id == "p2"));
}

#[test]
fn truth_needs_its_gaze_record() {
    let truth = r#"{"type":"truth","t":1.0,"user":"p1","vfoa":"aversion"}"#;
    fails(&[HEADER, TARGET, truth], 3, "t");
    let other_user = r#"{"type":"truth","t":1.0,"user":"p3","vfoa":null}"#;
    fails(&[HEADER, TARGET, GAZE, other_user], 4, "t");
    let later = GAZE.replace("\"t\":1.0", "\"t\":2.0");
    fails(&[HEADER, TARGET, GAZE, &later, truth], 5, "t");
    // Another user's gaze in between is fine: the truth follows its gaze record.
    let p3 = GAZE.replace("\"p1\"", "\"p3\"");
    read(&lines(&[HEADER, TARGET, GAZE, &p3, truth])).unwrap();
}

#[test]
fn unknown_header_version_and_format() {
    let v2 = HEADER.replace("\"version\":1", "\"version\":2");
    let msg = fails(&[&v2, TARGET], 1, "version");
    assert!(msg.contains("unsupported version 2"), "{msg}");
    let other = HEADER.replace("gaze-session", "something-else");
    let msg = fails(&[&other], 1, "format");
    assert!(msg.contains("refusing"), "{msg}");
    fails(&[r#"{"type":"header","version":1}"#], 1, "format");
    fails(&[TARGET], 1, "type");
    let empty = read("").unwrap_err();
    assert!(empty.starts_with("meeting.jsonl:1: "), "{empty}");
}

#[test]
fn bad_quaternion() {
    let bad = GAZE.replace("[1.0,0.0,0.0,0.0]", "[0.5,0.5,0.0,0.0]");
    fails(&[HEADER, TARGET, &bad], 3, "head_rot");
    let ok = GAZE.replace("[1.0,0.0,0.0,0.0]", "[1.009,0.0,0.0,0.0]");
    read(&lines(&[HEADER, TARGET, &ok])).unwrap();
}

#[test]
fn missing_field() {
    let msg = fails(
        &[HEADER, TARGET, &GAZE.replace(",\"eye\":[0.0,1.1,0.0]", "")],
        3,
        "eye",
    );
    assert!(msg.contains("missing"), "{msg}");
    fails(&[HEADER, r#"{"t":1.0,"id":"x"}"#], 2, "type");
    fails(
        &[
            HEADER,
            r#"{"type":"target","t":1.0,"kind":"person","pos":[0,0,0]}"#,
        ],
        2,
        "id",
    );
}

#[test]
fn blank_line_and_non_objects() {
    let text = format!("{HEADER}\n{TARGET}\n\n{GAZE}\n");
    let msg = read(&text).unwrap_err();
    assert!(msg.starts_with("meeting.jsonl:3: blank line"), "{msg}");
    let msg = read(&lines(&[HEADER, "[1,2]"])).unwrap_err();
    assert!(msg.starts_with("meeting.jsonl:2: "), "{msg}");
}

#[test]
fn bad_vocabulary_and_unknown_ids() {
    fails(&[HEADER, &TARGET.replace("person", "robot")], 2, "kind");
    let action = r#"{"type":"action","t":2.0,"user":"p1","object":"cup","action":"grasp"}"#;
    fails(&[HEADER, TARGET, action], 3, "object");
    let with_pos = r#"{"type":"action","t":2.0,"user":"p1","object":"cup","action":"grasp","pos":[0,0,0]}"#;
    read(&lines(&[HEADER, TARGET, with_pos])).unwrap();
    let bad = r#"{"type":"action","t":2.0,"user":"p1","object":"cup","action":"drop","pos":[0,0,0]}"#;
    fails(&[HEADER, bad], 2, "action");
    let gone = r#"{"type":"target_gone","t":2.0,"id":"p7"}"#;
    fails(&[HEADER, TARGET, gone], 3, "id");
}

#[test]
fn unknown_types_and_fields_are_ignored() {
    let extra = GAZE.replace("\"user\"", "\"confidence\":0.9,\"nested\":{\"a\":[1]},\"user\"");
    let body = [
        &HEADER.replace("\"name\"", "\"producer\":\"sim\",\"name\""),
        r#"{"type":"future_thing","t":"whenever","payload":[1,2,3]}"#,
        TARGET,
        r#"{"type":"imu","t":0.0}"#,
        &extra,
    ];
    let text = lines(&body);
    let reader = RecordingReader::new(text.as_bytes(), "m.jsonl").unwrap();
    assert_eq!(
        reader.header().extra.get("producer").and_then(|v| v.as_str()),
        Some("sim")
    );
    let records: Vec<Record> = reader.collect::<Result<_, _>>().unwrap();
    assert_eq!(records.len(), 2);
    assert!(matches!(&records[1], Record::Gaze { gaze, .. } if gaze == &[0.2, -0.05]));
}

#[test]
fn reading_stops_after_the_first_error() {
    let bad = TARGET.replace("person", "robot");
    let text = lines(&[HEADER, &bad, TARGET]);
    let mut reader = RecordingReader::new(text.as_bytes(), "m").unwrap();
    assert!(reader.next().unwrap().is_err());
    assert!(reader.next().is_none());
}

#[test]
fn truncated_gzip_is_an_error_not_a_short_file() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.jsonl.gz");
    let mut encoder = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    let mut body = vec![HEADER.to_string()];
    for i in 0..2000 {
        body.push(TARGET.replace("\"t\":1.0", &format!("\"t\":{i}.0")));
    }
    encoder
        .write_all(lines(&body.iter().map(String::as_str).collect::<Vec<_>>()).as_bytes())
        .unwrap();
    let bytes = encoder.finish().unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 20]).unwrap();
    let result: Result<Vec<Record>, _> = RecordingReader::open(&path).unwrap().collect();
    let message = result.unwrap_err().to_string();
    assert!(message.contains("cut.jsonl.gz:"), "{message}");
    // Reading ahead yields every complete record before the read error, and
    // the same error on the same line.
    let by_line = items(RecordingReader::open(&path).unwrap());
    for block in [7, 64, 5000] {
        let ahead = items(RecordingReader::open(&path).unwrap().parse_ahead(block));
        assert_eq!(ahead, by_line, "blocks of {block} lines");
    }
    assert!(by_line.len() > 100, "{} items", by_line.len());
}

#[test]
fn field_order_duplicates_and_the_json_of_unknown_fields() {
    // `type` need not come first; a key given twice keeps its last value
    // (as a JSON object map does), whatever the first one was.
    let reordered = r#"{"t":1.0,"id":"p2","kind":"person","pos":[0.8,1.1,2.0],"type":"target"}"#;
    let twice = r#"{"type":"target","t":1.0,"id":7,"kind":"person","pos":[0.8,1.1,2.0],"id":"p3"}"#;
    let records = read(&lines(&[HEADER, reordered, twice])).unwrap();
    assert!(matches!(&records[0], Record::Target { id, .. } if id == "p2"));
    assert!(matches!(&records[1], Record::Target { id, .. } if id == "p3"));
    let msg = fails(&[HEADER, &TARGET.replace("}", r#","t":"late"}"#)], 2, "t");
    assert!(msg.contains("expected a number, found a string"), "{msg}");
    // An unknown field is ignored, but it is still JSON: a number beyond
    // f64 is refused there as anywhere else (JSON has no infinity).
    let msg = fails(
        &[HEADER, &TARGET.replace("}", r#","confidence":1e999}"#)],
        2,
        "confidence",
    );
    assert!(msg.contains("number out of range"), "{msg}");
    // A field of another record type is ignored, whatever its type.
    read(&lines(&[
        HEADER,
        &TARGET.replace("}", r#","speaking":"yes","eye":3}"#),
    ]))
    .unwrap();
    // Escaped keys and values are unescaped.
    let escaped = TARGET.replace(r#""id":"p2""#, r#""\u0069d":"p\u0032""#);
    let records = read(&lines(&[HEADER, &escaped])).unwrap();
    assert!(matches!(&records[0], Record::Target { id, .. } if id == "p2"));
    // With a wrong length and a non-number, the length is reported.
    let msg = fails(
        &[HEADER, &TARGET.replace("[0.8,1.1,2.0]", r#"["a",1.1]"#)],
        2,
        "pos",
    );
    assert!(msg.contains("expected an array of 3 numbers, found 2"), "{msg}");
}
