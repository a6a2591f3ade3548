//! Target `payload_validation`: arbitrary bytes as one of the `repr(C)` IPC
//! payloads, exactly as the service (or a consumer) reads them out of shared
//! memory from a foreign process.
//!
//! The first byte picks the payload type; the rest, cut or zero-padded to
//! the payload's size, are its bytes. Then:
//! - [`Payload::from_bytes`] succeeds exactly on the right size, and the
//!   value's bytes are the input bytes;
//! - `validate()` never panics, and a refusal names a field of the payload;
//! - a payload that validates has every field finite and within its
//!   documented range, and the service's conversion to a session record
//!   succeeds, gives a record that a recording may hold (the recording
//!   writer accepts it) and that the session adapter and the IPC thread's
//!   scene accept.

use std::f64::consts::{FRAC_PI_2, PI};

use crate::convert::{action_record, gaze_record, speech_record, target_record};
use crate::scene::HotScene;
use gazecal_engine::geometry::head_rotation;
use gazecal_engine::prior::{LabelConfig, Labelled, UserFrame};
use gazecal_engine::vfoa::VfoaThreshold;
use gazecal_engine::{angles, Params, TargetView};
use gazecal_eval::session::{LabelSource, SessionAdapter, SessionSink};
use gazecal_ipc_types::{
    Action, ActionEvent, ControlOp, ControlRequest, ControlResponse, CorrectedGaze, GazeFrame, Id, ModelCode,
    ModelParams, Payload, PayloadError, SpeechEvent, TargetOp, TargetUpdate, VfoaKind, Watermark,
    CORRECTED_FLAG_BLINK, CORRECTED_FLAG_CALIBRATED, GAZE_FLAG_BLINK, MESSAGE_LEN, PARAM_BOUND,
    POSITION_BOUND, QUATERNION_NORM_TOLERANCE, RESERVED_TARGET_ID, USER_PAGE_LEN,
};
use gazecal_recording::{Header, Record, RecordingWriter};

/// Checks `data` as the payload type its first byte selects.
pub fn run(data: &[u8]) {
    let Some((&selector, bytes)) = data.split_first() else {
        return;
    };
    match selector % 9 {
        0 => check(bytes, gaze_frame),
        1 => check(bytes, target_update),
        2 => check(bytes, speech_event),
        3 => check(bytes, action_event),
        4 => check(bytes, watermark),
        5 => check(bytes, corrected_gaze),
        6 => check(bytes, model_params),
        7 => check(bytes, control_request),
        _ => check(bytes, control_response),
    }
}

/// The checks common to every payload type, then `valid` on a payload that
/// validates.
fn check<P: Payload>(bytes: &[u8], valid: fn(&P)) {
    let size = size_of::<P>();
    match P::from_bytes(bytes) {
        Ok(_) => assert_eq!(bytes.len(), size),
        Err(PayloadError::Size { expected, actual }) => {
            assert_eq!((expected, actual), (size, bytes.len()));
            assert_ne!(actual, size);
        }
        Err(e) => panic!("from_bytes failed with {e} on {} bytes", bytes.len()),
    }
    let mut raw = vec![0u8; size];
    let n = bytes.len().min(size);
    raw[..n].copy_from_slice(&bytes[..n]);
    let payload = match P::from_bytes(&raw) {
        Ok(payload) => payload,
        Err(e) => panic!("from_bytes refuses {size} bytes: {e}"),
    };
    assert_eq!(
        payload.as_bytes(),
        &raw[..],
        "the byte view differs from the bytes read"
    );
    match payload.validate() {
        Ok(()) => valid(&payload),
        Err(e) => {
            let message = e.to_string();
            let field = e.field().expect("only a size error names no field");
            let name = field.name.strip_prefix("params.").unwrap_or(field.name);
            let known = P::FIELDS.iter().any(|f| f.name == field.name)
                || (field.name != name && ModelParams::FIELDS.iter().any(|f| f.name == name));
            assert!(known, "refusal {message:?} names no field of {}", P::TYPE_NAME);
            assert!(
                message.starts_with(&field.to_string()),
                "{message:?} does not start with its field"
            );
        }
    }
}

fn time_ok(t: f64) -> bool {
    t.is_finite() && t >= 0.0
}

fn angles_ok(a: &[f64; 2]) -> bool {
    a[0].abs() <= PI && a[1].abs() <= FRAC_PI_2
}

fn position_ok(p: &[f64; 3]) -> bool {
    p.iter().all(|x| x.abs() <= POSITION_BOUND)
}

fn id_ok(id: &Id) -> bool {
    id.check().is_ok()
}

/// A sink that only counts what the adapter reports.
#[derive(Default)]
struct Count {
    frames: usize,
}

impl SessionSink for Count {
    fn frame(&mut self, _user: usize, frame: &UserFrame, _targets: &[TargetView]) {
        assert!(frame.t.is_finite());
        self.frames += 1;
    }

    fn label(&mut self, _user: usize, _label: &Labelled, _source: LabelSource) {}
}

/// A record of a valid inbound payload: the recording writer accepts it
/// after `context` (records that make it meaningful, e.g. its target), and
/// the session adapter accepts it.
fn accept_record(record: &Record, context: &[Record]) {
    let mut writer = RecordingWriter::new(std::io::sink());
    assert!(writer.write_header(&Header::new("fuzz")).is_ok());
    let mut adapter = SessionAdapter::new(LabelConfig::default());
    let mut sink = Count::default();
    for r in context.iter().chain([record]) {
        if let Err(e) = writer.write(r) {
            panic!("the record {r:?} of a valid payload cannot be recorded: {e}");
        }
        if let Err(e) = adapter.push(r, &mut sink) {
            panic!("the session adapter refuses {r:?} of a valid payload: {e}");
        }
    }
}

fn gaze_frame(f: &GazeFrame) {
    assert!(time_ok(f.t) && id_ok(&f.user) && position_ok(&f.eye));
    assert!(f.head_rot.iter().all(|q| q.is_finite()));
    let norm = f.head_rot.iter().map(|q| q * q).sum::<f64>().sqrt();
    assert!((norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE);
    assert!(angles_ok(&f.gaze) && angles_ok(&f.head));
    assert_eq!((f.flags & !GAZE_FLAG_BLINK, f.reserved), (0, 0));
    assert!(
        head_rotation(f.head_rot).is_ok(),
        "the engine refuses a valid head rotation"
    );
    let record = match gaze_record(f) {
        Ok(record) => record,
        Err(e) => panic!("a valid gaze frame does not convert: {e}"),
    };
    accept_record(&record, &[]);
    // The IPC thread's VFOA of this frame, with one target in view.
    let mut scene = HotScene::default();
    let target = TargetUpdate {
        t: f.t,
        id: Id::from_bytes(*b"fuzz-target\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0"),
        kind: 1,
        op: TargetOp::Update.code(),
        pos: [0.5, 1.0, 2.0],
    };
    assert!(target.validate().is_ok() && scene.apply(&target));
    let _ = scene.vfoa(
        f,
        angles(f.gaze[0], f.gaze[1]),
        &VfoaThreshold::new(10f64.to_radians()),
    );
}

fn target_update(u: &TargetUpdate) {
    assert!(time_ok(u.t) && id_ok(&u.id) && position_ok(&u.pos));
    let op = u.op().expect("a valid update has a known op");
    let record = match target_record(u) {
        Ok(record) => record,
        Err(e) => panic!("a valid target update does not convert: {e}"),
    };
    match (op, &record) {
        (TargetOp::Update, Record::Target { pos, .. }) => {
            assert!(u.kind().is_ok_and(|k| k.is_some()));
            assert_eq!(*pos, u.pos);
            accept_record(&record, &[]);
        }
        (TargetOp::Remove, Record::TargetGone { t, id }) => {
            // A removal is meaningful after the target was there.
            let before = Record::Target {
                t: *t,
                id: id.clone(),
                kind: gazecal_recording::TargetKind::Object,
                pos: [0.0; 3],
            };
            accept_record(&record, &[before]);
        }
        _ => panic!("{op:?} converted to {record:?}"),
    }
    let mut scene = HotScene::default();
    assert!(scene.apply(u));
}

fn speech_event(s: &SpeechEvent) {
    assert!(time_ok(s.t) && id_ok(&s.id) && s.speaking <= 2 && s.reserved == [0; 7]);
    match speech_record(s) {
        Ok(record) => accept_record(&record, &[]),
        Err(e) => panic!("a valid speech event does not convert: {e}"),
    }
}

fn action_event(a: &ActionEvent) {
    assert!(time_ok(a.t) && id_ok(&a.user) && id_ok(&a.object) && position_ok(&a.pos));
    assert!(a.action().is_ok() && a.has_pos <= 1);
    assert_eq!(a.pos().is_some(), a.has_pos == 1);
    let record = match action_record(a) {
        Ok(record) => record,
        Err(e) => panic!("a valid action event does not convert: {e}"),
    };
    let Record::Action {
        user, object, action, ..
    } = &record
    else {
        panic!("an action converted to {record:?}");
    };
    let expected = match a.action() {
        Ok(Action::Grasp) => gazecal_recording::ActionKind::Grasp,
        _ => gazecal_recording::ActionKind::Release,
    };
    assert_eq!(*action, expected);
    // The user has had a frame, so that the adapter labels with the action;
    // without a position the object must be a current target, which a
    // reserved id cannot be (with one it is a valid record on its own).
    if object == RESERVED_TARGET_ID && a.pos().is_none() {
        return;
    }
    let object_there = Record::Target {
        t: a.t,
        id: object.clone(),
        kind: gazecal_recording::TargetKind::Object,
        pos: [0.1, 0.2, 0.3],
    };
    let frame = Record::Gaze {
        t: a.t,
        user: user.clone(),
        eye: [0.0; 3],
        head_rot: [1.0, 0.0, 0.0, 0.0],
        gaze: [0.0; 2],
        head: [0.0; 2],
        blink: false,
    };
    if object == RESERVED_TARGET_ID {
        accept_record(&record, &[frame]);
    } else {
        accept_record(&record, &[object_there, frame]);
    }
}

fn watermark(w: &Watermark) {
    assert!(time_ok(w.t) && w.stream().is_ok() && w.reserved == 0);
}

fn corrected_gaze(c: &CorrectedGaze) {
    assert!(time_ok(c.t) && id_ok(&c.user));
    assert!(angles_ok(&c.raw_gaze) && angles_ok(&c.corrected));
    let kind = c
        .vfoa_kind()
        .expect("a valid corrected gaze has a known VFOA kind");
    assert_eq!(kind == VfoaKind::Target, !c.vfoa_target.is_empty());
    if kind == VfoaKind::Target {
        assert!(id_ok(&c.vfoa_target));
    } else {
        assert_eq!(c.vfoa_target, Id::EMPTY);
    }
    assert!(c.model().is_ok());
    assert_eq!(c.flags & !(CORRECTED_FLAG_CALIBRATED | CORRECTED_FLAG_BLINK), 0);
}

fn model_params(p: &ModelParams) {
    assert!(id_ok(&p.user) && p.model().is_ok() && time_ok(p.t_fit));
    assert!(p.params.iter().all(|x| x.abs() <= PARAM_BOUND));
    let engine = Params::from_rows(p.rows());
    assert!(engine.is_finite());
    assert_eq!(
        engine.to_rows(),
        p.rows(),
        "the engine's rows differ from the payload's"
    );
    let mut copy = ModelParams::identity(p.user);
    copy.set_rows(p.rows());
    assert_eq!(copy.params, p.params);
    // A consumer's correction and the engine's agree (up to rounding: the
    // sums are associated differently).
    let (g, h) = ([0.25, -0.125], [0.5, 0.0625]);
    let engine_out = engine.apply(angles(g[0], g[1]), angles(h[0], h[1]));
    let consumer = p.apply(g, h);
    for (axis, row) in p.rows().iter().enumerate() {
        let scale = row[0].abs() * g[0].abs()
            + row[1].abs() * g[1].abs()
            + row[2].abs() * h[0].abs()
            + row[3].abs() * h[1].abs()
            + row[4].abs();
        let (a, b) = (engine_out[axis], consumer[axis]);
        if scale.is_finite() && scale < f64::MAX / 4.0 {
            assert!(
                (a - b).abs() <= 1e-12 * scale,
                "axis {axis}: engine {a} vs consumer {b}"
            );
        }
    }
}

fn control_request(r: &ControlRequest) {
    let op = r.op().expect("a valid request has a known op");
    let model = ModelCode::from_code(r.model).expect("a valid request has a known model code");
    assert!(op == ControlOp::ForceModel || model == ModelCode::None);
    match op {
        ControlOp::ListUsers | ControlOp::Stats | ControlOp::Counters => assert!(r.user == Id::EMPTY),
        ControlOp::GetUser | ControlOp::ResetUser | ControlOp::ForceModel | ControlOp::DeleteUser => {
            assert!(id_ok(&r.user))
        }
        ControlOp::SetRefitPolicy | ControlOp::ClearSettings => {
            assert!(r.user == Id::EMPTY || id_ok(&r.user))
        }
    }
    assert!(time_ok(r.refit_every_seconds));
}

fn control_response(r: &ControlResponse) {
    assert!(ControlOp::from_code(r.op).is_some() && r.status().is_ok());
    let count = r.count as usize;
    assert!(count <= USER_PAGE_LEN && r.message_len as usize <= MESSAGE_LEN);
    assert!(r.message().is_ok());
    let entries: Vec<_> = r.entries().collect();
    assert_eq!(entries.len(), count);
    for (user, model, _) in &entries {
        assert!(id_ok(user) && ModelCode::from_code(*model).is_some());
    }
    assert!(r.users[count..].iter().all(|u| *u == Id::EMPTY));
    if r.params != ModelParams::ZEROED {
        model_params(&r.params);
    }
}
