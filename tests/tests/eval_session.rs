//! The session → engine adapter (`gazecal_eval::session`) on hand-made
//! records: target views, labels and their timing, truth pairing, blinks.

use gazecal_engine::metrics::Annotation;
use gazecal_engine::prior::{LabelConfig, Labelled, UserFrame};
use gazecal_engine::{TargetView, Vfoa};
use gazecal_eval::session::{LabelSource, SessionAdapter, SessionSink};
use gazecal_recording::{ActionKind, Record, TargetKind, TruthVfoa};

#[derive(Default)]
struct Log {
    events: Vec<String>,
    views: Vec<Vec<TargetView>>,
}

impl SessionSink for Log {
    fn user_added(&mut self, user: usize, _id: gazecal_engine::TargetId, name: &str) {
        self.events.push(format!("user {user} {name}"));
    }
    fn frame(&mut self, user: usize, frame: &UserFrame, targets: &[TargetView]) {
        self.events
            .push(format!("frame {user} {:.2} blink={}", frame.t, frame.blink));
        self.views.push(targets.to_vec());
    }
    fn label(&mut self, user: usize, label: &Labelled, source: LabelSource) {
        self.events.push(format!(
            "label {user} {:.2} {source:?} {}",
            label.t, label.sample.label.0
        ));
    }
    fn truth(&mut self, user: usize, annotation: &Annotation) {
        self.events
            .push(format!("truth {user} {:?}", annotation.vfoa.is_some()));
    }
}

fn target(t: f64, id: &str, kind: TargetKind, pos: [f64; 3]) -> Record {
    Record::Target {
        t,
        id: id.into(),
        kind,
        pos,
    }
}

fn gaze(t: f64, user: &str, blink: bool) -> Record {
    Record::Gaze {
        t,
        user: user.into(),
        eye: [0.0, 1.2, 0.0],
        head_rot: [1.0, 0.0, 0.0, 0.0],
        gaze: [0.0, 0.0],
        head: [0.0, 0.0],
        blink,
    }
}

fn run(records: &[Record]) -> (SessionAdapter, Log) {
    let mut adapter = SessionAdapter::new(LabelConfig::default());
    let mut log = Log::default();
    for r in records {
        adapter.push(r, &mut log).unwrap();
    }
    (adapter, log)
}

#[test]
fn views_exclude_the_user_and_follow_the_head() {
    let records = [
        target(0.0, "p1", TargetKind::Person, [0.0, 1.2, 0.0]),
        target(0.0, "p2", TargetKind::Person, [1.0, 1.2, 1.0]),
        target(0.0, "cup", TargetKind::Object, [0.0, 0.7, 1.0]),
        gaze(0.0, "p1", false),
    ];
    let (adapter, log) = run(&records);
    assert_eq!(log.views.len(), 1);
    let views = &log.views[0];
    assert_eq!(views.len(), 2, "p1 is not its own target");
    let p2 = adapter.interner().get("p2").unwrap();
    let cup = adapter.interner().get("cup").unwrap();
    let v2 = views.iter().find(|v| v.id == p2).unwrap();
    assert!(
        (v2.direction.x - std::f64::consts::FRAC_PI_4).abs() < 1e-12,
        "p2 is 45° to the left"
    );
    let vc = views.iter().find(|v| v.id == cup).unwrap();
    assert!((vc.direction.y + 0.5f64.atan()).abs() < 1e-12, "the cup is below");
}

#[test]
fn conversation_labels_follow_their_frame_and_skip_blinks() {
    let records = [
        target(0.0, "p2", TargetKind::Person, [0.3, 1.2, 2.0]),
        Record::Speech {
            t: 0.0,
            id: "p2".into(),
            speaking: true,
        },
        gaze(0.1, "p1", false),
        Record::Truth {
            t: 0.1,
            user: "p1".into(),
            vfoa: TruthVfoa::Target("p2".into()),
            gaze: None,
        },
        gaze(0.2, "p1", true),
        gaze(0.3, "p1", false),
    ];
    let (_, log) = run(&records);
    let p2 = 0; // first id interned
    assert_eq!(
        log.events,
        vec![
            "user 0 p1".to_string(),
            "frame 0 0.10 blink=false".into(),
            format!("label 0 0.10 Conversation {p2}"),
            "truth 0 true".into(),
            "frame 0 0.20 blink=true".into(),
            "frame 0 0.30 blink=false".into(),
            format!("label 0 0.30 Conversation {p2}"),
        ]
    );
}

#[test]
fn manipulation_labels_arrive_with_the_event_and_use_the_object_position() {
    let mut records = vec![target(0.0, "cup", TargetKind::Object, [0.1, 1.0, 0.8])];
    for k in 0..=30 {
        records.push(gaze(k as f64 / 30.0, "p1", k == 5));
    }
    records.push(Record::Action {
        t: 1.0,
        user: "p1".into(),
        object: "cup".into(),
        action: ActionKind::Grasp,
        pos: None,
    });
    let (_, log) = run(&records);
    let labels: Vec<&String> = log.events.iter().filter(|e| e.starts_with("label")).collect();
    // Frames at t ∈ [0.0, 0.4] (13 of them), less the blink at frame 5.
    assert_eq!(labels.len(), 12, "{labels:?}");
    assert!(labels.iter().all(|l| l.contains("Manipulation")));
    let last_frame = log.events.iter().rposition(|e| e.starts_with("frame")).unwrap();
    let first_label = log.events.iter().position(|e| e.starts_with("label")).unwrap();
    assert!(
        first_label > last_frame,
        "labels come after the frames they label"
    );
}

#[test]
fn a_truth_record_must_follow_its_gaze_frame() {
    let mut adapter = SessionAdapter::new(LabelConfig::default());
    let mut log = Log::default();
    adapter.push(&gaze(0.0, "p1", false), &mut log).unwrap();
    let truth = Record::Truth {
        t: 0.5,
        user: "p1".into(),
        vfoa: TruthVfoa::Aversion,
        gaze: None,
    };
    assert!(adapter.push(&truth, &mut log).is_err());
    let ok = Record::Truth {
        t: 0.0,
        user: "p1".into(),
        vfoa: TruthVfoa::Aversion,
        gaze: None,
    };
    adapter.push(&ok, &mut log).unwrap();
    assert_eq!(log.events.last().unwrap(), "truth 0 true");
    let _ = Vfoa::Aversion;
}
