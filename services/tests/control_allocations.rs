//! The IPC thread answers control requests between frames, on the hot
//! thread: answering one allocates nothing — listing users page by page
//! (sorted), describing one, the counters, the writes it forwards, a copy
//! of a reset it answers from memory, and the refusals (an invalid request,
//! an unknown user, a full calibration queue), messages included.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use gazecal_ipc_types::{monotonic_ns, ControlOp, ControlRequest, ControlResponse, Id, ModelCode, Status};
use gazecal_service::hot::{away_answer, Answer, HotState, Installed, KnownParams};
use gazecal_service::messages::Outbound;
use gazecal_service::ServiceConfig;

/// Counts the allocations (and reallocations) of the thread that set
/// [`COUNTING`].
struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn note() {
    // `try_with`: the thread-locals may be gone while a thread exits.
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// How many allocations `f` makes on this thread.
fn allocations(f: impl FnOnce()) -> u64 {
    ALLOCATIONS.with(|n| n.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn answering_control_requests_allocates_nothing() {
    let config = ServiceConfig::default();
    // Room for the joins and frames below, then full for the last writes.
    let users = 40u64;
    let (mut to_calib, _from_hot) = rtrb::RingBuffer::new(2 * users as usize + 4);
    let mut state = HotState::new(&config, KnownParams::new(), &mut to_calib);
    // Joined in an order other than the list's.
    for k in (0..users).rev() {
        let user = Id::new(&format!("u{k:02}")).unwrap();
        state.frame(common::still_frame(user, 0.0, 1), monotonic_ns(), 0.0);
    }
    let p1 = Id::new("u07").unwrap();
    let named = |op| ControlRequest {
        user: p1,
        ..ControlRequest::new(op)
    };
    let page = |offset| ControlRequest {
        offset,
        ..ControlRequest::new(ControlOp::ListUsers)
    };
    let forced = ControlRequest {
        model: ModelCode::Cst.code(),
        ..named(ControlOp::ForceModel)
    };
    let away = ControlRequest {
        user: Id::new("zz").unwrap(),
        ..forced
    };
    let requests = [
        page(0),
        page(16),
        page(32),
        named(ControlOp::GetUser),
        ControlRequest::new(ControlOp::Stats),
        // Invalid: GetUser names nobody; unknown: nobody is "zz".
        ControlRequest::new(ControlOp::GetUser),
        ControlRequest {
            user: Id::new("zz").unwrap(),
            ..ControlRequest::new(ControlOp::GetUser)
        },
        // A reset, and a copy of it (same id): answered from memory.
        ControlRequest {
            request_id: 11,
            ..named(ControlOp::ResetUser)
        },
        ControlRequest {
            request_id: 11,
            ..named(ControlOp::ResetUser)
        },
        forced,
        named(ControlOp::ClearSettings),
        // A setting for a user not served: waits for the calibration thread.
        away,
        // The queue is full from here on: Busy, with its message.
        named(ControlOp::SetRefitPolicy),
        ControlRequest {
            request_id: 12,
            ..named(ControlOp::DeleteUser)
        },
        ControlRequest::new(ControlOp::Counters),
    ];
    let mut answers = Vec::with_capacity(requests.len() + 1);
    let mut installed = None;
    let n = allocations(|| {
        for request in &requests {
            answers.push(state.answer(request, true));
        }
        // The calibration thread's answer to the request that waited.
        installed = Some(state.install(Outbound::Answered {
            request: away,
            status: Status::UnknownUser,
        }));
        // And the response made of it.
        answers.push(Answer::Now(away_answer(&away, Status::UnknownUser)));
    });
    assert_eq!(n, 0, "allocations while answering");
    assert!(matches!(answers[11], Answer::Later), "{:?}", answers[11]);
    match installed {
        Some(Installed::Answered { request, status }) => {
            assert_eq!(request, away);
            assert_eq!(status, Status::UnknownUser);
            let response = away_answer(&request, status);
            assert_eq!(response.status().unwrap(), Status::UnknownUser);
            assert!(response.message().unwrap().contains("neither served nor kept"));
        }
        _ => panic!("the waiting request's answer is to be sent"),
    }
    let answers: Vec<ControlResponse> = answers.into_iter().filter_map(Answer::now).collect();

    // The answers are the real ones.
    let listed: Vec<String> = answers[..3]
        .iter()
        .flat_map(|r| r.entries().map(|(id, _, _)| id.as_str().unwrap().to_owned()))
        .collect();
    let expected: Vec<String> = (0..users).map(|k| format!("u{k:02}")).collect();
    assert_eq!(listed, expected, "every user once, sorted, over three pages");
    assert_eq!(
        [
            answers[0].next_offset,
            answers[1].next_offset,
            answers[2].next_offset
        ],
        [16, 32, 0]
    );
    let statuses: Vec<Status> = answers.iter().map(|r| r.status().unwrap()).collect();
    use Status::*;
    assert_eq!(
        statuses,
        [
            Ok,
            Ok,
            Ok,
            Ok,
            Ok,
            InvalidRequest,
            UnknownUser,
            Ok,
            Ok,
            Ok,
            Ok,
            Busy,
            Busy,
            Ok,
            UnknownUser
        ]
    );
    assert!(
        answers[5].message().unwrap().contains("user"),
        "{:?}",
        answers[5].message()
    );
    assert_eq!(answers[8], answers[7], "the copy gets the first answer");
    assert!(answers[11].message().unwrap().contains("retry"));
}
