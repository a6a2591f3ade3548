//! idiap-txt: parsing generated files, and their conversion to records.

use std::f64::consts::FRAC_PI_4;
use std::path::{Path, PathBuf};

use gazecal_recording::idiap::{
    convert_idiap_files, idiap_to_records, open_idiap_records, IdiapReader, IdiapVfoa,
};
use gazecal_recording::{ActionKind, Record, RecordingReader, TargetKind, TruthVfoa};

/// One line: fixed fields, then targets as (name, [x, y, z], speaking).
#[allow(clippy::too_many_arguments)]
fn line(
    id: &str,
    frame: u32,
    eye: &str,
    gaze: &str,
    head: &str,
    pose: &str,
    speaking: &str,
    action: &str,
    vfoa: &str,
    targets: &[(&str, &str, &str)],
) -> String {
    let mut out = format!("{id},{frame},{eye},{gaze},{head},{pose},{speaking},{action},{vfoa}");
    for (name, pos, speaks) in targets {
        out.push_str(&format!(",{name},{pos},{speaks}"));
    }
    out
}

const ALICE: &str = "0.5,0.0,2.0";
const CUP: &str = "0.3,-0.4,1.0";

fn subject_file(id: &str) -> String {
    let t = |alice: &'static str, cup: &'static str| [("alice", ALICE, alice), ("cup", CUP, cup)];
    let sqrt3 = 3f64.sqrt();
    [
        "# generated for the test".to_string(),
        "id,frameIndex,eyeX,eyeY,eyeZ,gazeX,gazeY,gazeZ,headX,headY,headZ,roll,pitch,yaw,speaking,action,vfoa_GT".into(),
        line(id, 0, "0.0,0.0,0.0", "0,0,1", "nan,nan,nan", "0.1,0.2,0.3", "1", "none:none", "alice", &t("0", "0")),
        line(id, 1, "0.01,0.02,0.0", "1,0,1", "0.1,0.2,0.9", "0.0,-0.1,0.25", "0", "grasp:cup", "cup", &t("1", "0")),
        "   ".into(),
        line(id, 2, "0.0,0.0,0.0", "nan,nan,nan", "nan,nan,nan", "0.0,0.0,0.0", "0", "grasp:cup", "aversion", &t("1", "0")),
        line(id, 3, "0.0,0.0,0.0", &format!("0,1,{sqrt3}"), "nan,nan,nan", "0.0,0.0,0.0", "-1", "none:none", "blink", &t("0", "0")),
        line(id, 4, "0.0,0.0,0.0", "0,0,2", "nan,nan,nan", "0.0,0.0,0.0", "0", "release:cup", "na", &[("alice", "nan,nan,nan", "-1"), ("cup", "0.35,-0.4,1.0", "0")]),
        line(id, 5, "0.0,0.0,0.0", "-1,0,1", "nan,nan,nan", "0.0,0.0,0.0", "0", "none:none", "no_data", &t("0", "0")),
        line(id, 6, "0.0,0.0,0.0", "0,0,1", "nan,nan,nan", "0.0,0.0,0.0", "0", "none:none", "aversion", &t("0", "0")),
    ]
    .join("\n")
        + "\n"
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn parses_the_layout() {
    let text = subject_file("s1_left");
    let frames: Vec<_> = IdiapReader::new(text.as_bytes(), "s1.txt", 30.0)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(frames.len(), 7, "comment, header and blank lines skipped");
    let f0 = &frames[0];
    assert_eq!(
        (f0.line, f0.id.as_str(), f0.frame_index, f0.t),
        (3, "s1_left", 0, 0.0)
    );
    assert_eq!(f0.gaze_dir, [0.0, 0.0, 1.0]);
    assert!(f0.head_pos.iter().all(|x| x.is_nan()));
    assert_eq!(f0.head_pose, [0.1, 0.2, 0.3]);
    assert_eq!(f0.speaking, 1);
    assert_eq!(f0.action, None);
    assert_eq!(f0.vfoa_gt, IdiapVfoa::Target("alice".into()));
    assert_eq!(f0.targets.len(), 2);
    assert_eq!(f0.targets[1].name, "cup");
    assert_eq!(f0.targets[1].pos, [0.3, -0.4, 1.0]);
    let f1 = &frames[1];
    assert_eq!(f1.t, 1.0 / 30.0);
    assert_eq!(f1.eye, [0.01, 0.02, 0.0]);
    assert_eq!(f1.head_pos, [0.1, 0.2, 0.9]);
    assert_eq!(f1.action, Some((ActionKind::Grasp, "cup".into())));
    assert_eq!(f1.targets[0].speaking, 1);
    assert!(!frames[2].has_gaze() && frames[2].gaze_dir[0].is_nan());
    assert_eq!(frames[2].vfoa_gt, IdiapVfoa::Aversion);
    assert_eq!(frames[3].vfoa_gt, IdiapVfoa::Blink);
    assert_eq!(frames[3].speaking, -1);
    assert_eq!(frames[4].vfoa_gt, IdiapVfoa::Unannotated);
    assert_eq!(frames[4].action, Some((ActionKind::Release, "cup".into())));
    assert!(frames[4].targets[0].pos[0].is_nan());
    assert_eq!(frames[5].vfoa_gt, IdiapVfoa::Unannotated);
}

fn gaze_of(records: &[Record], t: f64) -> Option<(&[f64; 2], &[f64; 2], bool)> {
    records.iter().find_map(|r| match r {
        Record::Gaze {
            t: rt,
            gaze,
            head,
            blink,
            ..
        } if *rt == t => Some((gaze, head, *blink)),
        _ => None,
    })
}

#[test]
fn converts_per_the_mapping() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s1.txt", &subject_file("s1"));
    let records: Vec<Record> = open_idiap_records(&path, 30.0)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let dt = 1.0 / 30.0;

    // Frame 0: targets first, then speech, gaze and truth.
    assert_eq!(
        records[0],
        Record::Target {
            t: 0.0,
            id: "s1/alice".into(),
            kind: TargetKind::Person,
            pos: [0.5, 0.0, 2.0]
        }
    );
    assert_eq!(
        records[1],
        Record::Target {
            t: 0.0,
            id: "s1/cup".into(),
            kind: TargetKind::Object,
            pos: [0.3, -0.4, 1.0]
        }
    );
    assert_eq!(
        records[2],
        Record::Speech {
            t: 0.0,
            id: "s1".into(),
            speaking: true
        }
    );
    let Record::Gaze {
        user,
        eye,
        head_rot,
        gaze,
        head,
        blink,
        ..
    } = &records[3]
    else {
        panic!("expected gaze, got {:?}", records[3]);
    };
    assert_eq!(
        (user.as_str(), *eye, *head_rot, *blink),
        ("s1", [0.0; 3], [1.0, 0.0, 0.0, 0.0], false)
    );
    assert!(
        close(gaze[0], 0.0) && close(gaze[1], 0.0),
        "(0,0,1) is straight ahead"
    );
    assert_eq!(*head, [0.3, -0.2], "head = (yaw, -pitch)");
    assert_eq!(
        records[4],
        Record::Truth {
            t: 0.0,
            user: "s1".into(),
            vfoa: TruthVfoa::Target("s1/alice".into()),
            gaze: None
        }
    );

    // Frame 1: (1,0,1) is 45° to the left; speech changes; the grasp with the cup's position.
    let (gaze, head, _) = gaze_of(&records, dt).unwrap();
    assert!(close(gaze[0], FRAC_PI_4) && close(gaze[1], 0.0), "{gaze:?}");
    assert_eq!(*head, [0.25, 0.1]);
    let frame1: Vec<&Record> = records.iter().filter(|r| r.t() == dt).collect();
    let kinds: Vec<&str> = frame1.iter().map(|r| r.type_name()).collect();
    assert_eq!(
        kinds,
        ["target", "target", "speech", "speech", "action", "gaze", "truth"]
    );
    assert_eq!(
        *frame1[2],
        Record::Speech {
            t: dt,
            id: "s1".into(),
            speaking: false
        }
    );
    assert_eq!(
        *frame1[3],
        Record::Speech {
            t: dt,
            id: "s1/alice".into(),
            speaking: true
        }
    );
    assert_eq!(
        *frame1[4],
        Record::Action {
            t: dt,
            user: "s1".into(),
            object: "s1/cup".into(),
            action: ActionKind::Grasp,
            pos: Some([0.3, -0.4, 1.0]),
        }
    );

    // Frame 2: nan gaze → no gaze, no truth; the repeated grasp line gives no second action.
    let frame2: Vec<&str> = records
        .iter()
        .filter(|r| r.t() == 2.0 * dt)
        .map(|r| r.type_name())
        .collect();
    assert_eq!(frame2, ["target", "target"]);
    assert_eq!(records.iter().filter(|r| r.type_name() == "action").count(), 2);

    // Frame 3: blink → blink gaze, unannotated truth; (0,1,√3) is 30° up once normalised.
    let (gaze, _, blink) = gaze_of(&records, 3.0 * dt).unwrap();
    assert!(blink);
    assert!(
        close(gaze[0], 0.0) && close(gaze[1], 30f64.to_radians()),
        "{gaze:?}"
    );
    let truth3 = records
        .iter()
        .find(|r| r.type_name() == "truth" && r.t() == 3.0 * dt)
        .unwrap();
    assert!(matches!(
        truth3,
        Record::Truth {
            vfoa: TruthVfoa::Unannotated,
            ..
        }
    ));
    // Speaking -1 (unknown) counts as silent: alice stops speaking at frame 3.
    assert!(records.contains(&Record::Speech {
        t: 3.0 * dt,
        id: "s1/alice".into(),
        speaking: false
    }));

    // Frame 4: alice's position is nan → no target record for her; release keeps the cup's new position.
    let frame4: Vec<&Record> = records.iter().filter(|r| r.t() == 4.0 * dt).collect();
    assert_eq!(frame4.iter().filter(|r| r.type_name() == "target").count(), 1);
    assert!(frame4.iter().any(|r| matches!(r,
        Record::Action { action: ActionKind::Release, pos: Some(p), .. } if *p == [0.35, -0.4, 1.0])));
    assert!(frame4.iter().any(|r| matches!(
        r,
        Record::Truth {
            vfoa: TruthVfoa::Unannotated,
            ..
        }
    )));

    // Frame 5: (-1,0,1) is 45° to the right; no_data is unannotated. Frame 6: aversion.
    let (gaze, _, _) = gaze_of(&records, 5.0 * dt).unwrap();
    assert!(close(gaze[0], -FRAC_PI_4));
    assert!(matches!(
        records.last().unwrap(),
        Record::Truth {
            vfoa: TruthVfoa::Aversion,
            ..
        }
    ));
    assert_eq!(records.iter().filter(|r| r.type_name() == "gaze").count(), 6);
}

#[test]
fn streaming_kind_rule_upgrades_a_person_when_it_first_speaks() {
    let text = subject_file("s1");
    let reader = IdiapReader::new(text.as_bytes(), "s1.txt", 30.0).unwrap();
    let records: Vec<Record> = idiap_to_records(reader).collect::<Result<_, _>>().unwrap();
    let alice_kinds: Vec<TargetKind> = records
        .iter()
        .filter_map(|r| match r {
            Record::Target { id, kind, .. } if id == "s1/alice" => Some(*kind),
            _ => None,
        })
        .collect();
    assert_eq!(alice_kinds[0], TargetKind::Object);
    assert!(alice_kinds[1..].iter().all(|k| *k == TargetKind::Person));
}

#[test]
fn several_subjects_merge_into_one_valid_recording() {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "a.txt", &subject_file("s1_left"));
    let b = write(dir.path(), "b.txt", &subject_file("s1_right"));
    let out = dir.path().join("merged.jsonl.gz");
    let written = convert_idiap_files(&[&a, &b], 30.0, &out).unwrap();
    let reader = RecordingReader::open(&out).unwrap();
    assert_eq!(reader.header().name.as_deref(), Some("idiap-2-subjects"));
    let records: Vec<Record> = reader.collect::<Result<_, _>>().unwrap();
    assert_eq!(records.len() as u64, written);
    assert!(records.windows(2).all(|w| w[0].t() <= w[1].t()));
    // Subject a's records at a given t come before subject b's.
    let frame0: Vec<String> = records
        .iter()
        .filter(|r| r.t() == 0.0)
        .map(|r| match r {
            Record::Target { id, .. } | Record::Speech { id, .. } => id.clone(),
            Record::Gaze { user, .. } | Record::Truth { user, .. } => user.clone(),
            other => panic!("unexpected {other:?}"),
        })
        .collect();
    assert_eq!(
        frame0,
        [
            "s1_left/alice",
            "s1_left/cup",
            "s1_left",
            "s1_left",
            "s1_left",
            "s1_right/alice",
            "s1_right/cup",
            "s1_right",
            "s1_right",
            "s1_right"
        ]
    );
}

fn error_of(text: &str) -> String {
    let reader = IdiapReader::new(text.as_bytes(), "bad.txt", 30.0).unwrap();
    idiap_to_records(reader)
        .collect::<Result<Vec<_>, _>>()
        .unwrap_err()
        .to_string()
}

#[test]
fn malformed_lines_name_file_line_and_field() {
    let targets = [("alice", ALICE, "0")];
    let good = line(
        "s",
        0,
        "0,0,0",
        "0,0,1",
        "nan,nan,nan",
        "0,0,0",
        "0",
        "none:none",
        "alice",
        &targets,
    );
    let bad_number = line(
        "s",
        1,
        "0,0,0",
        "0,0.1x,1",
        "nan,nan,nan",
        "0,0,0",
        "0",
        "none:none",
        "alice",
        &targets,
    );
    let msg = error_of(&format!("{good}\n{bad_number}\n"));
    assert!(msg.starts_with("bad.txt:2: field `gaze_y` (column 6): "), "{msg}");

    let bad_target = line(
        "s",
        1,
        "0,0,0",
        "0,0,1",
        "nan,nan,nan",
        "0,0,0",
        "0",
        "none:none",
        "alice",
        &[("alice", "0.5,zz,2", "0")],
    );
    let msg = error_of(&format!("#c\n{good}\n{bad_target}\n"));
    assert!(
        msg.starts_with("bad.txt:3: field `target0_y` (column 19): "),
        "{msg}"
    );

    let header_late = "id,frameIndex,eyeX";
    let msg = error_of(&format!("{good}\n{header_late}\n"));
    assert!(
        msg.starts_with("bad.txt:2: field `frameIndex` (column 1): "),
        "{msg}"
    );

    let unknown = line(
        "s",
        1,
        "0,0,0",
        "0,0,1",
        "nan,nan,nan",
        "0,0,0",
        "0",
        "none:none",
        "bob",
        &targets,
    );
    let msg = error_of(&format!("{good}\n{unknown}\n"));
    assert!(
        msg.starts_with("bad.txt:2: field `vfoa_GT` (column 16): ") && msg.contains("\"bob\""),
        "{msg}"
    );

    let short = "s,1,0,0,0,0,0,1";
    let msg = error_of(&format!("{good}\n{short}\n"));
    assert!(
        msg.starts_with("bad.txt:2: ") && msg.contains("at least 17"),
        "{msg}"
    );

    let bad_speaking = line(
        "s",
        1,
        "0,0,0",
        "0,0,1",
        "nan,nan,nan",
        "0,0,0",
        "2",
        "none:none",
        "alice",
        &targets,
    );
    let msg = error_of(&format!("{good}\n{bad_speaking}\n"));
    assert!(
        msg.starts_with("bad.txt:2: field `speaking` (column 14): "),
        "{msg}"
    );

    let backwards = line(
        "s",
        0,
        "0,0,0",
        "0,0,1",
        "nan,nan,nan",
        "0,0,0",
        "0",
        "none:none",
        "alice",
        &targets,
    );
    let later = good.replacen(",0,", ",5,", 1);
    let msg = error_of(&format!("{later}\n{backwards}\n"));
    assert!(
        msg.starts_with("bad.txt:2: field `frameIndex` (column 1): "),
        "{msg}"
    );

    let other_subject = good.replacen("s,", "t,", 1).replacen(",0,", ",1,", 1);
    let msg = error_of(&format!("{good}\n{other_subject}\n"));
    assert!(msg.starts_with("bad.txt:2: field `id` (column 0): "), "{msg}");

    assert!(IdiapReader::new("".as_bytes(), "x", 0.0).is_err());
}

/// Found by the `idiap_txt` fuzz target: at a tiny (but positive, hence
/// accepted) frame rate, `frameIndex / fps` overflowed to an infinite `t`
/// and the converter emitted records that no recording may hold. Such a
/// line is now refused, naming the frame index.
#[test]
fn a_frame_time_that_overflows_is_refused() {
    let targets = [("cup", CUP, "0")];
    let frame = |index| {
        line(
            "s",
            index,
            "0,0,0",
            "0,0,1",
            "nan,nan,nan",
            "0,0,0",
            "0",
            "none:none",
            "cup",
            &targets,
        )
    };
    let text = format!("{}\n{}\n", frame(0), frame(5));
    let fps = f64::MIN_POSITIVE;
    let reader = IdiapReader::new(text.as_bytes(), "tiny.txt", fps).unwrap();
    let records: Vec<_> = idiap_to_records(reader).collect();
    let (ok, err): (Vec<_>, Vec<_>) = records.iter().partition(|r| r.is_ok());
    assert!(
        ok.iter().all(|r| r.as_ref().unwrap().t() == 0.0),
        "frame 0 is at t = 0"
    );
    assert_eq!(err.len(), 1, "{records:?}");
    let msg = err[0].as_ref().unwrap_err().to_string();
    assert!(
        msg.starts_with("tiny.txt:2: field `frameIndex` (column 1): frame index 5 at ")
            && msg.contains("not a finite time"),
        "{msg}"
    );
    // Every record before the error is valid.
    let mut writer = gazecal_recording::RecordingWriter::new(Vec::new());
    writer
        .write_header(&gazecal_recording::Header::new("tiny"))
        .unwrap();
    for record in ok {
        writer.write(record.as_ref().unwrap()).unwrap();
    }
}
