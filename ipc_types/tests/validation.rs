//! Ids, validation of every payload field, service names.

use gazecal_ipc_types::*;
use std::f64::consts::{FRAC_PI_2, PI};

fn id(s: &str) -> Id {
    Id::new(s).unwrap()
}

/// Asserts that `p` is refused naming `field`, and returns the message.
fn refused<T: Payload>(p: T, field: &str) -> String {
    let e = p
        .validate()
        .expect_err(&format!("{p:?} must be refused ({field})"));
    assert_eq!(e.field().map(|f| f.to_string()).as_deref(), Some(field), "{e}");
    e.to_string()
}

// ----------------------------------------------------------------------------------------------
// Id

#[test]
fn id_round_trips() {
    for s in ["p1", "cup3", "ü-ß-é", &"x".repeat(32), "a b"] {
        let i = Id::new(s).unwrap();
        assert_eq!(i.as_str(), Ok(s));
        assert_eq!(i.check(), Ok(s));
        assert_eq!(i.len(), s.len());
        assert_eq!(i, s);
        assert_eq!(i.to_string(), s);
        assert_eq!(Id::from_bytes(*i.as_bytes()), i);
        assert!(i.as_bytes()[s.len()..].iter().all(|&b| b == 0));
    }
    assert_eq!(Id::EMPTY.as_str(), Ok(""));
    assert!(Id::EMPTY.is_empty());
    assert_eq!(Id::EMPTY.check(), Err(IdError::Empty));
    assert_eq!(Id::default(), Id::EMPTY);
}

#[test]
fn id_refusals() {
    assert_eq!(Id::new(""), Err(IdError::Empty));
    assert_eq!(Id::new(&"x".repeat(33)), Err(IdError::TooLong { len: 33 }));
    // 31 ASCII + a 2-byte character = 33 bytes
    assert_eq!(
        Id::new(&format!("{}é", "x".repeat(31))),
        Err(IdError::TooLong { len: 33 })
    );
    assert_eq!(Id::new("a\0b"), Err(IdError::InteriorNul { at: 1 }));
    assert_eq!(Id::new("ab\0"), Err(IdError::InteriorNul { at: 2 }));

    let mut raw = [0u8; 32];
    raw[..2].copy_from_slice(b"p1");
    raw[5] = b'x';
    assert_eq!(Id::from_bytes(raw).as_str(), Err(IdError::InteriorNul { at: 2 }));
    let mut raw = [0u8; 32];
    raw[..3].copy_from_slice(&[b'a', 0xff, b'b']);
    assert_eq!(
        Id::from_bytes(raw).as_str(),
        Err(IdError::InvalidUtf8 { valid_up_to: 1 })
    );
    let mut raw = [0u8; 32];
    raw[1] = b'x';
    assert_eq!(Id::from_bytes(raw).as_str(), Err(IdError::InteriorNul { at: 0 }));

    // Control characters: C0 (newline, escape), DEL and C1 (U+0085, two bytes in UTF-8).
    assert_eq!(Id::new("a\nb"), Err(IdError::Control { at: 1 }));
    assert_eq!(Id::new("\u{1b}[2J"), Err(IdError::Control { at: 0 }));
    assert_eq!(Id::new("ab\u{7f}"), Err(IdError::Control { at: 2 }));
    assert_eq!(Id::new("é\u{85}"), Err(IdError::Control { at: 2 }));
    let mut raw = [0u8; 32];
    raw[..4].copy_from_slice(b"p1\r\n");
    assert_eq!(Id::from_bytes(raw).check(), Err(IdError::Control { at: 2 }));
    // shown escaped, so a log line cannot be forged
    assert_eq!(Id::from_bytes(raw).to_string(), "p1\\r\\n");
}

// ----------------------------------------------------------------------------------------------
// GazeFrame

fn frame() -> GazeFrame {
    GazeFrame {
        t: 12.033,
        source_timestamp_ns: 123,
        sequence: 9,
        user: id("p1"),
        eye: [0.02, 1.15, 0.0],
        head_rot: [0.98, 0.0, 0.17, 0.0],
        gaze: [0.21, -0.05],
        head: [0.35, 0.10],
        flags: 0,
        reserved: 0,
    }
}

#[test]
fn gaze_frame_accepts_good_values() {
    frame().validate().unwrap();
    let edge = GazeFrame {
        t: 0.0,
        eye: [1e3, -1e3, 0.0],
        head_rot: [1.009, 0.0, 0.0, 0.0],
        gaze: [PI, -FRAC_PI_2],
        head: [-PI, FRAC_PI_2],
        flags: GAZE_FLAG_BLINK,
        ..frame()
    };
    edge.validate().unwrap();
    assert!(edge.is_blink());
    assert!(!frame().is_blink());
}

#[test]
fn gaze_frame_refuses_each_bad_field() {
    let f = frame();
    assert_eq!(
        refused(
            GazeFrame {
                gaze: [7.2, 0.0],
                ..f
            },
            "gaze[0]"
        ),
        "gaze[0]: 7.2 is outside [−π, π]"
    );
    assert_eq!(
        refused(
            GazeFrame {
                gaze: [0.0, 1.6],
                ..f
            },
            "gaze[1]"
        ),
        "gaze[1]: 1.6 is outside [−π/2, π/2]"
    );
    assert_eq!(
        refused(
            GazeFrame {
                gaze: [f64::NAN, 0.0],
                ..f
            },
            "gaze[0]"
        ),
        "gaze[0]: NaN is not finite"
    );
    refused(
        GazeFrame {
            head: [-3.2, 0.0],
            ..f
        },
        "head[0]",
    );
    refused(
        GazeFrame {
            head: [0.0, -1.58],
            ..f
        },
        "head[1]",
    );
    refused(
        GazeFrame {
            head: [0.0, f64::INFINITY],
            ..f
        },
        "head[1]",
    );
    assert_eq!(
        refused(GazeFrame { t: -0.5, ..f }, "t"),
        "t: -0.5 is outside [0, ∞)"
    );
    refused(GazeFrame { t: f64::NAN, ..f }, "t");
    refused(
        GazeFrame {
            t: f64::INFINITY,
            ..f
        },
        "t",
    );
    assert_eq!(
        refused(GazeFrame { user: Id::EMPTY, ..f }, "user"),
        "user: id is empty"
    );
    let mut bad = [0u8; 32];
    bad[0] = 0xc3;
    refused(
        GazeFrame {
            user: Id::from_bytes(bad),
            ..f
        },
        "user",
    );
    assert_eq!(
        refused(
            GazeFrame {
                eye: [0.0, 1.0e3 + 1.0, 0.0],
                ..f
            },
            "eye[1]"
        ),
        "eye[1]: 1001 is outside [−1000, 1000]"
    );
    refused(
        GazeFrame {
            eye: [0.0, 0.0, f64::NEG_INFINITY],
            ..f
        },
        "eye[2]",
    );
    let msg = refused(
        GazeFrame {
            head_rot: [1.02, 0.0, 0.0, 0.0],
            ..f
        },
        "head_rot",
    );
    assert!(msg.contains("norm 1.02"), "{msg}");
    refused(
        GazeFrame {
            head_rot: [0.0; 4],
            ..f
        },
        "head_rot",
    );
    refused(
        GazeFrame {
            head_rot: [1.0, f64::NAN, 0.0, 0.0],
            ..f
        },
        "head_rot[1]",
    );
    assert_eq!(
        refused(GazeFrame { flags: 0b110, ..f }, "flags"),
        "flags: reserved bits 0x6 must be zero"
    );
    refused(GazeFrame { reserved: 1, ..f }, "reserved");
    let mut bad = [0u8; 32];
    bad[..3].copy_from_slice(b"p\x1b1");
    assert_eq!(
        refused(
            GazeFrame {
                user: Id::from_bytes(bad),
                ..f
            },
            "user"
        ),
        "user: id has a control character at byte 1"
    );
}

#[test]
fn each_refusal_has_its_reason() {
    let f = frame();
    let reason = |e: PayloadError| e.reason();
    let of = |g: GazeFrame| reason(g.validate().unwrap_err());
    assert_eq!(of(GazeFrame { t: f64::NAN, ..f }), RejectReason::NonFinite);
    assert_eq!(
        of(GazeFrame {
            eye: [f64::INFINITY, 0.0, 0.0],
            ..f
        }),
        RejectReason::NonFinite
    );
    // a NaN in a quaternion is non-finite before it is a bad norm
    assert_eq!(
        of(GazeFrame {
            head_rot: [f64::NAN, 0.0, 0.0, 0.0],
            ..f
        }),
        RejectReason::NonFinite
    );
    assert_eq!(of(GazeFrame { t: -1.0, ..f }), RejectReason::OutOfRange);
    assert_eq!(
        of(GazeFrame {
            gaze: [7.0, 0.0],
            ..f
        }),
        RejectReason::OutOfRange
    );
    assert_eq!(
        of(GazeFrame {
            head_rot: [2.0, 0.0, 0.0, 0.0],
            ..f
        }),
        RejectReason::BadQuaternion
    );
    // just outside and just inside the stated tolerance
    assert_eq!(
        of(GazeFrame {
            head_rot: [1.0 + 1.01 * QUATERNION_NORM_TOLERANCE, 0.0, 0.0, 0.0],
            ..f
        }),
        RejectReason::BadQuaternion
    );
    GazeFrame {
        head_rot: [0.0, 1.0 - 0.99 * QUATERNION_NORM_TOLERANCE, 0.0, 0.0],
        ..f
    }
    .validate()
    .unwrap();
    assert_eq!(of(GazeFrame { user: Id::EMPTY, ..f }), RejectReason::BadId);
    assert_eq!(of(GazeFrame { flags: 4, ..f }), RejectReason::Malformed);
    assert_eq!(of(GazeFrame { reserved: 1, ..f }), RejectReason::Malformed);
    let w = Watermark {
        t: 1.0,
        source_timestamp_ns: 0,
        stream: 9,
        reserved: 0,
    };
    assert_eq!(reason(w.validate().unwrap_err()), RejectReason::Malformed);
    assert_eq!(
        reason(GazeFrame::from_bytes(&[0u8; 3]).unwrap_err()),
        RejectReason::Malformed
    );

    // codes are the indices of ControlResponse::rejects: 0, 1, 2, … with distinct names
    for (i, r) in RejectReason::ALL.iter().enumerate() {
        assert_eq!(r.code() as usize, i);
        assert_eq!(r.index(), i);
        assert_eq!(RejectReason::from_code(i as u32), Some(*r));
    }
    let names: std::collections::HashSet<_> = RejectReason::ALL.iter().map(|r| r.name()).collect();
    assert_eq!(names.len(), RejectReason::ALL.len());
    assert!(RejectReason::ALL.len() <= REJECT_SLOTS);
    assert_eq!(RejectReason::Throttled.name(), "throttled");

    // The same for the counters of `ControlOp::Counters`.
    for (i, c) in Counter::ALL.iter().enumerate() {
        assert_eq!((c.code() as usize, c.index()), (i, i));
        assert_eq!(Counter::from_code(i as u32), Some(*c));
    }
    let names: std::collections::HashSet<_> = Counter::ALL.iter().map(|c| c.name()).collect();
    assert_eq!(names.len(), Counter::ALL.len());
    assert!(Counter::ALL.len() <= REJECT_SLOTS);
    let mut r = ControlResponse::reply(&ControlRequest::new(ControlOp::Counters), Status::Ok);
    r.rejects[Counter::Refits.index()] = 7;
    r.validate().unwrap();
    assert_eq!(r.counter(Counter::Refits), 7);
}

// ----------------------------------------------------------------------------------------------
// TargetUpdate, SpeechEvent, ActionEvent

fn target() -> TargetUpdate {
    TargetUpdate {
        t: 1.0,
        id: id("p2"),
        kind: TargetKind::Person.code(),
        op: TargetOp::Update.code(),
        pos: [0.81, 1.12, 2.05],
    }
}

#[test]
fn target_update() {
    let g = target();
    g.validate().unwrap();
    assert_eq!(g.op(), Ok(TargetOp::Update));
    assert_eq!(g.kind(), Ok(Some(TargetKind::Person)));
    let gone = TargetUpdate {
        kind: 0,
        op: TargetOp::Remove.code(),
        pos: [0.0; 3],
        ..g
    };
    gone.validate().unwrap();
    TargetUpdate {
        kind: TargetKind::Object.code(),
        ..gone
    }
    .validate()
    .unwrap();

    refused(TargetUpdate { t: -1.0, ..g }, "t");
    refused(TargetUpdate { id: Id::EMPTY, ..g }, "id");
    // Found by the payload_validation fuzz target: a target named "aversion" passed validation
    // but cannot be recorded (the recording format reserves the name for looking at nothing).
    for op in [g, gone] {
        let msg = refused(
            TargetUpdate {
                id: id("aversion"),
                ..op
            },
            "id",
        );
        assert_eq!(msg, "id: the id \"aversion\" is reserved");
    }
    TargetUpdate {
        id: id("aversion2"),
        ..g
    }
    .validate()
    .unwrap();
    assert_eq!(refused(TargetUpdate { op: 3, ..g }, "op"), "op: unknown code 3");
    refused(TargetUpdate { op: 0, ..g }, "op");
    refused(TargetUpdate { kind: 0, ..g }, "kind");
    refused(TargetUpdate { kind: 9, ..g }, "kind");
    refused(TargetUpdate { kind: 9, ..gone }, "kind");
    refused(
        TargetUpdate {
            pos: [0.0, 0.0, 2e3],
            ..g
        },
        "pos[2]",
    );
    refused(
        TargetUpdate {
            pos: [f64::NAN, 0.0, 0.0],
            ..gone
        },
        "pos[0]",
    );
}

#[test]
fn speech_event() {
    let s = SpeechEvent {
        t: 12.04,
        id: id("p2"),
        speaking: 1,
        reserved: [0; 7],
    };
    s.validate().unwrap();
    SpeechEvent { speaking: 0, ..s }.validate().unwrap();
    SpeechEvent {
        speaking: SpeechEvent::STILL_SPEAKING,
        ..s
    }
    .validate()
    .unwrap();
    refused(SpeechEvent { t: f64::NAN, ..s }, "t");
    refused(SpeechEvent { id: Id::EMPTY, ..s }, "id");
    assert_eq!(
        refused(SpeechEvent { speaking: 3, ..s }, "speaking"),
        "speaking: unknown code 3"
    );
    let mut r = [0; 7];
    r[6] = 1;
    refused(SpeechEvent { reserved: r, ..s }, "reserved");
}

#[test]
fn action_event() {
    let a = ActionEvent {
        t: 40.512,
        user: id("p1"),
        object: id("cup3"),
        action: Action::Grasp.code(),
        has_pos: 1,
        pos: [0.4, 0.75, 0.62],
    };
    a.validate().unwrap();
    assert_eq!(a.action(), Ok(Action::Grasp));
    assert_eq!(a.pos(), Some([0.4, 0.75, 0.62]));
    let no_pos = ActionEvent {
        action: Action::Release.code(),
        has_pos: 0,
        pos: [0.0; 3],
        ..a
    };
    no_pos.validate().unwrap();
    assert_eq!(no_pos.pos(), None);
    refused(ActionEvent { t: -0.0 - 1e-9, ..a }, "t");
    refused(ActionEvent { user: Id::EMPTY, ..a }, "user");
    refused(
        ActionEvent {
            object: Id::EMPTY,
            ..a
        },
        "object",
    );
    refused(ActionEvent { action: 0, ..a }, "action");
    refused(ActionEvent { has_pos: 2, ..a }, "has_pos");
    refused(
        ActionEvent {
            pos: [0.0, -1e4, 0.0],
            ..a
        },
        "pos[1]",
    );
}

// ----------------------------------------------------------------------------------------------
// CorrectedGaze, ModelParams

fn corrected() -> CorrectedGaze {
    CorrectedGaze {
        t: 1.0,
        source_timestamp_ns: 5,
        sequence: 1,
        user: id("p1"),
        raw_gaze: [0.2, -0.1],
        corrected: [0.25, -0.05],
        vfoa_target: id("p2"),
        vfoa_kind: VfoaKind::Target.code(),
        model: ModelCode::LinGazeReg.code(),
        sample_count: 120,
        flags: CORRECTED_FLAG_CALIBRATED,
        receive_ns: 6,
        publish_ns: 7,
        params_generation: 3,
    }
}

#[test]
fn corrected_gaze() {
    let c = corrected();
    c.validate().unwrap();
    assert!(c.is_calibrated());
    assert_eq!(c.model(), Ok(ModelCode::LinGazeReg));
    CorrectedGaze {
        vfoa_kind: VfoaKind::Aversion.code(),
        vfoa_target: Id::EMPTY,
        model: 0,
        flags: CORRECTED_FLAG_BLINK,
        ..c
    }
    .validate()
    .unwrap();
    refused(
        CorrectedGaze {
            corrected: [3.5, 0.0],
            ..c
        },
        "corrected[0]",
    );
    refused(
        CorrectedGaze {
            raw_gaze: [0.0, -2.0],
            ..c
        },
        "raw_gaze[1]",
    );
    refused(
        CorrectedGaze {
            vfoa_target: Id::EMPTY,
            ..c
        },
        "vfoa_target",
    );
    let msg = refused(
        CorrectedGaze {
            vfoa_kind: VfoaKind::Aversion.code(),
            ..c
        },
        "vfoa_target",
    );
    assert!(msg.contains("\"p2\""), "{msg}");
    refused(CorrectedGaze { vfoa_kind: 3, ..c }, "vfoa_kind");
    refused(CorrectedGaze { model: 6, ..c }, "model");
    refused(CorrectedGaze { flags: 4, ..c }, "flags");
    refused(CorrectedGaze { user: Id::EMPTY, ..c }, "user");
    refused(CorrectedGaze { t: f64::NAN, ..c }, "t");
}

#[test]
fn model_params_apply_and_validate() {
    let mut p = ModelParams::identity(id("p1"));
    p.validate().unwrap();
    assert_eq!(p.model(), Ok(ModelCode::None));
    assert_eq!(p.apply([0.3, -0.2], [0.5, 0.1]), [0.3, -0.2]);
    p.set_rows([[1.1, 0.0, 0.2, 0.0, 0.05], [0.0, 0.9, 0.0, 0.1, -0.02]]);
    p.model = ModelCode::LinHeadGaze.code();
    assert_eq!(
        p.rows(),
        [[1.1, 0.0, 0.2, 0.0, 0.05], [0.0, 0.9, 0.0, 0.1, -0.02]]
    );
    let [y, q] = p.apply([0.3, -0.2], [0.5, 0.1]);
    assert!((y - (1.1 * 0.3 + 0.2 * 0.5 + 0.05)).abs() < 1e-15);
    assert!((q - (0.9 * -0.2 + 0.1 * 0.1 - 0.02)).abs() < 1e-15);
    p.validate().unwrap();
    let mut bad = p;
    bad.params[7] = f64::NAN;
    assert_eq!(refused(bad, "params[7]"), "params[7]: NaN is not finite");
    // Finite but huge: a correction with it could overflow to infinity.
    bad.params[7] = 1e300;
    refused(bad, "params[7]");
    bad.params[7] = -PARAM_BOUND;
    bad.validate().unwrap();
    bad.params[7] = PARAM_BOUND * (1.0 + 1e-12);
    refused(bad, "params[7]");
    refused(ModelParams { model: 6, ..p }, "model");
    refused(ModelParams { user: Id::EMPTY, ..p }, "user");
    refused(ModelParams { t_fit: -1.0, ..p }, "t_fit");
    for m in ModelCode::ALL {
        assert_eq!(ModelCode::from_name(m.name()), Some(*m));
        assert_eq!(ModelCode::from_code(m.code()), Some(*m));
    }
    assert_eq!(ModelCode::LinHeadGazeReg.code(), 5);
    assert_eq!(ModelCode::Cst.name(), "cst");
}

// ----------------------------------------------------------------------------------------------
// control

#[test]
fn control_request() {
    ControlRequest::new(ControlOp::ListUsers).validate().unwrap();
    let get = ControlRequest {
        user: id("p1"),
        ..ControlRequest::new(ControlOp::GetUser)
    };
    get.validate().unwrap();
    ControlRequest {
        model: ModelCode::Cst.code(),
        ..ControlRequest {
            op: ControlOp::ForceModel.code(),
            ..get
        }
    }
    .validate()
    .unwrap();
    ControlRequest {
        refit_every_samples: 30,
        refit_every_seconds: 1.0,
        ..ControlRequest::new(ControlOp::SetRefitPolicy)
    }
    .validate()
    .unwrap();

    ControlRequest::new(ControlOp::Stats).validate().unwrap();
    assert_eq!(ControlOp::Stats.code(), 7);
    refused(ControlRequest { op: 0, ..get }, "op");
    // Clear settings: one user, or every user.
    assert_eq!(ControlOp::ClearSettings.code(), 8);
    ControlRequest {
        op: ControlOp::ClearSettings.code(),
        ..get
    }
    .validate()
    .unwrap();
    ControlRequest::new(ControlOp::ClearSettings).validate().unwrap();
    refused(
        ControlRequest {
            model: 1,
            op: ControlOp::ClearSettings.code(),
            ..get
        },
        "model",
    );
    // Counters: no user.
    assert_eq!(ControlOp::Counters.code(), 9);
    ControlRequest::new(ControlOp::Counters).validate().unwrap();
    refused(
        ControlRequest {
            op: ControlOp::Counters.code(),
            ..get
        },
        "user",
    );
    refused(ControlRequest { op: 10, ..get }, "op");
    refused(
        ControlRequest {
            user: id("p1"),
            ..ControlRequest::new(ControlOp::Stats)
        },
        "user",
    );
    refused(
        ControlRequest {
            model: 1,
            ..ControlRequest::new(ControlOp::Stats)
        },
        "model",
    );
    refused(ControlRequest::new(ControlOp::GetUser), "user");
    refused(ControlRequest::new(ControlOp::ResetUser), "user");
    refused(ControlRequest::new(ControlOp::ForceModel), "user");
    refused(
        ControlRequest {
            user: id("p1"),
            ..ControlRequest::new(ControlOp::ListUsers)
        },
        "user",
    );
    refused(ControlRequest { model: 1, ..get }, "model");
    refused(
        ControlRequest {
            model: 9,
            op: ControlOp::ForceModel.code(),
            ..get
        },
        "model",
    );
    refused(
        ControlRequest {
            refit_every_seconds: -1.0,
            ..ControlRequest::new(ControlOp::SetRefitPolicy)
        },
        "refit_every_seconds",
    );
    refused(
        ControlRequest {
            refit_every_seconds: f64::NAN,
            ..ControlRequest::new(ControlOp::SetRefitPolicy)
        },
        "refit_every_seconds",
    );
}

#[test]
fn control_response() {
    let req = ControlRequest {
        request_id: 42,
        ..ControlRequest::new(ControlOp::ListUsers)
    };
    let mut r = ControlResponse::reply(&req, Status::Ok);
    assert_eq!(r.request_id, 42);
    for i in 0..USER_PAGE_LEN {
        assert!(r.push_user(id(&format!("u{i}")), ModelCode::Cst, i as u32));
    }
    assert!(!r.push_user(id("u16"), ModelCode::Cst, 0));
    r.total = 20;
    r.next_offset = 16;
    r.validate().unwrap();
    assert_eq!(r.entries().count(), 16);
    assert_eq!(r.entries().nth(3).unwrap(), (id("u3"), 1, 3));

    r.set_message("ok: 16 of 20 users");
    assert_eq!(r.message(), Ok("ok: 16 of 20 users"));
    // cut at a character boundary
    r.set_message(&"é".repeat(100));
    assert_eq!(r.message_len, 128);
    assert_eq!(r.message().unwrap(), "é".repeat(64));
    r.set_message(&format!("x{}", "é".repeat(100)));
    assert_eq!(r.message_len, 127);
    r.validate().unwrap();
    // Formatted in pieces: what follows a piece that was cut is left out
    // (no "b" after the "é" that did not fit), and a shorter text clears
    // the rest.
    let filler = "a".repeat(127);
    r.write_message(format_args!("{filler}{}{}", "é", "b"));
    assert_eq!(r.message(), Ok(filler.as_str()));
    r.write_message(format_args!("user {:?}: {}", "p1", 3));
    assert_eq!(r.message(), Ok("user \"p1\": 3"));
    assert!(r.message.iter().skip(r.message_len as usize).all(|&b| b == 0));

    refused(ControlResponse { status: 5, ..r }, "status");
    refused(ControlResponse { op: 0, ..r }, "op");
    assert_eq!(
        refused(ControlResponse { count: 17, ..r }, "count"),
        "count: 17 exceeds the maximum 16"
    );
    refused(
        ControlResponse {
            message_len: 129,
            ..r
        },
        "message_len",
    );
    let mut m = r;
    m.message[0] = 0xff;
    refused(m, "message");
    let mut u = r;
    u.users[5] = Id::EMPTY;
    refused(u, "users[5]");
    let mut u = r;
    u.models[2] = 77;
    refused(u, "models[2]");
    let mut u = r;
    u.count = 4;
    refused(u, "users[4]"); // entries past count must be empty
    let mut p = ControlResponse::reply(&req, Status::Ok);
    p.params = ModelParams::identity(Id::EMPTY);
    refused(p, "params.user");
    p.params.user = id("p1");
    p.params.params[0] = f64::NAN;
    refused(p, "params.params[0]");

    let stats = ControlRequest::new(ControlOp::Stats);
    let mut s = ControlResponse::reply(&stats, Status::Ok);
    s.received = 100;
    s.rejects[RejectReason::Duplicate.index()] = 3;
    s.rejects[REJECT_SLOTS - 1] = 5; // a reason of a later version: carried, not refused
    s.validate().unwrap();
    assert_eq!(s.rejected(RejectReason::Duplicate), 3);
    assert_eq!(s.rejected(RejectReason::TooOld), 0);
}

// ----------------------------------------------------------------------------------------------
// service names

#[test]
fn service_names() {
    let n = ServiceNames::new("gazecal").unwrap();
    assert_eq!(n.gaze(), "gazecal/v1/gaze");
    assert_eq!(n.targets(), "gazecal/v1/targets");
    assert_eq!(n.speech(), "gazecal/v1/speech");
    assert_eq!(n.actions(), "gazecal/v1/actions");
    assert_eq!(n.corrected(), "gazecal/v1/corrected");
    assert_eq!(n.params(), "gazecal/v1/params");
    assert_eq!(n.control(), "gazecal/v1/control");
    assert_eq!(n.prefix(), "gazecal");
    for (_, name) in n.all() {
        iceoryx2::prelude::ServiceName::new(name).unwrap();
    }
    let n = ServiceNames::new("site-A/room_2").unwrap();
    assert_eq!(n.params(), "site-A/room_2/v1/params");

    assert_eq!(ServiceNames::new(""), Err(PrefixError::Empty));
    for bad in ["gaze cal", "gazecal.", "a:b", "ü"] {
        assert!(
            matches!(ServiceNames::new(bad), Err(PrefixError::BadChar { .. })),
            "{bad}"
        );
    }
    for bad in ["/gazecal", "gazecal/", "a//b"] {
        assert!(
            matches!(ServiceNames::new(bad), Err(PrefixError::EmptySegment { .. })),
            "{bad}"
        );
    }
    let long = "x".repeat(255 - "/v1/corrected".len());
    let n = ServiceNames::new(&long).unwrap();
    iceoryx2::prelude::ServiceName::new(n.corrected()).unwrap();
    assert!(matches!(
        ServiceNames::new(&format!("{long}x")),
        Err(PrefixError::TooLong { .. })
    ));
}

#[test]
fn qos_is_consistent() {
    for q in [
        qos::GAZE,
        qos::TARGETS,
        qos::SPEECH,
        qos::ACTIONS,
        qos::CORRECTED,
        qos::PARAMS,
    ] {
        assert!(q.history <= q.subscriber_buffer, "{q:?}");
        assert!(q.max_nodes >= q.max_publishers.max(q.max_subscribers), "{q:?}");
    }
}

#[test]
fn watermark() {
    let w = Watermark {
        t: 3.5,
        source_timestamp_ns: 7,
        stream: StreamCode::Speech.code(),
        reserved: 0,
    };
    w.validate().unwrap();
    assert_eq!(w.stream(), Ok(StreamCode::Speech));
    refused(Watermark { t: f64::NAN, ..w }, "t");
    refused(Watermark { t: -1.0, ..w }, "t");
    assert_eq!(
        refused(Watermark { stream: 9, ..w }, "stream"),
        "stream: unknown code 9"
    );
    refused(Watermark { reserved: 1, ..w }, "reserved");
}
