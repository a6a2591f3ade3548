//! Versioned service names and the quality-of-service numbers every process must agree on.

use iceoryx2::constants::MAX_SERVICE_NAME_LENGTH;

/// The protocol version segment of every service name. It changes together with the `V1`
/// suffix of the payload type names whenever a layout changes.
pub const PROTOCOL_VERSION: &str = "v1";

/// The default deployment prefix.
pub const DEFAULT_PREFIX: &str = "gazecal";

const LONGEST_SUFFIX: &str = "/v1/corrected";

/// Why a deployment prefix is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PrefixError {
    /// The prefix is empty.
    #[error("service prefix is empty")]
    Empty,
    /// A character outside `[A-Za-z0-9_-/]`.
    #[error("service prefix {prefix:?}: character {ch:?} at byte {at} is not one of [A-Za-z0-9_-/]")]
    BadChar {
        /// The prefix.
        prefix: String,
        /// The character.
        ch: char,
        /// Its byte offset.
        at: usize,
    },
    /// A leading or trailing `/`, or an empty segment (`//`).
    #[error("service prefix {prefix:?} has an empty path segment (leading, trailing or double '/')")]
    EmptySegment {
        /// The prefix.
        prefix: String,
    },
    /// The prefix is so long that a full service name would exceed iceoryx2's limit.
    #[error("service prefix is {len} bytes; at most {max} fit")]
    TooLong {
        /// Its length.
        len: usize,
        /// The longest allowed prefix.
        max: usize,
    },
}

/// The names of gazecal's iceoryx2 services under one deployment prefix:
/// `<prefix>/v1/{gaze,targets,speech,actions,corrected,params,control}`.
///
/// Give each deployment (and each test) its own prefix so that they never meet in shared
/// memory. Event services used for blocking wake-ups may reuse these names: iceoryx2 tells
/// services apart by name *and* messaging pattern.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    prefix: String,
    gaze: String,
    targets: String,
    speech: String,
    actions: String,
    corrected: String,
    params: String,
    control: String,
    clock: String,
}

impl ServiceNames {
    /// The names under `prefix`: non-empty, only `[A-Za-z0-9_-/]`, no empty `/` segments, short
    /// enough for iceoryx2's 255-byte service names.
    pub fn new(prefix: &str) -> Result<ServiceNames, PrefixError> {
        if prefix.is_empty() {
            return Err(PrefixError::Empty);
        }
        if let Some((at, ch)) = prefix
            .char_indices()
            .find(|&(_, c)| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '/')))
        {
            return Err(PrefixError::BadChar {
                prefix: prefix.to_owned(),
                ch,
                at,
            });
        }
        if prefix.split('/').any(str::is_empty) {
            return Err(PrefixError::EmptySegment {
                prefix: prefix.to_owned(),
            });
        }
        let max = MAX_SERVICE_NAME_LENGTH - LONGEST_SUFFIX.len();
        if prefix.len() > max {
            return Err(PrefixError::TooLong {
                len: prefix.len(),
                max,
            });
        }
        let name = |stream: &str| format!("{prefix}/{PROTOCOL_VERSION}/{stream}");
        Ok(ServiceNames {
            prefix: prefix.to_owned(),
            gaze: name("gaze"),
            targets: name("targets"),
            speech: name("speech"),
            actions: name("actions"),
            corrected: name("corrected"),
            params: name("params"),
            control: name("control"),
            clock: name("clock"),
        })
    }

    /// The deployment prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }
    /// `GazeFrame` publish-subscribe, QoS [`qos::GAZE`].
    pub fn gaze(&self) -> &str {
        &self.gaze
    }
    /// `TargetUpdate` publish-subscribe, QoS [`qos::TARGETS`].
    pub fn targets(&self) -> &str {
        &self.targets
    }
    /// `SpeechEvent` publish-subscribe, QoS [`qos::SPEECH`].
    pub fn speech(&self) -> &str {
        &self.speech
    }
    /// `ActionEvent` publish-subscribe, QoS [`qos::ACTIONS`].
    pub fn actions(&self) -> &str {
        &self.actions
    }
    /// `CorrectedGaze` publish-subscribe, QoS [`qos::CORRECTED`].
    pub fn corrected(&self) -> &str {
        &self.corrected
    }
    /// `ModelParams` publish-subscribe with history, QoS [`qos::PARAMS`].
    pub fn params(&self) -> &str {
        &self.params
    }
    /// `ControlRequest` → `ControlResponse` request-response, QoS [`qos::CONTROL`].
    pub fn control(&self) -> &str {
        &self.control
    }

    /// `Watermark` publish-subscribe, QoS [`qos::CLOCK`].
    pub fn clock(&self) -> &str {
        &self.clock
    }

    /// The five input streams a calibration service reads (gaze, targets,
    /// speech, actions, clock), each with an event service of the same name
    /// that wakes it.
    pub fn inputs(&self) -> [&str; 5] {
        [
            self.gaze(),
            self.targets(),
            self.speech(),
            self.actions(),
            self.clock(),
        ]
    }

    /// Every name, as `(stream, name)`.
    pub fn all(&self) -> [(&'static str, &str); 8] {
        [
            ("gaze", self.gaze()),
            ("targets", self.targets()),
            ("speech", self.speech()),
            ("actions", self.actions()),
            ("corrected", self.corrected()),
            ("params", self.params()),
            ("control", self.control()),
            ("clock", self.clock()),
        ]
    }
}

/// Quality-of-service numbers. iceoryx2 fixes them when the first process *creates* a service;
/// a later `open_or_create` treats the requested values as minimums and fails when the
/// existing service offers less. So every process must use these same constants (which is why
/// they live here), and the defaults are too small for gazecal: at most 2 publishers, 8
/// subscribers, 20 nodes, a subscriber buffer of 2 samples and no history.
pub mod qos {
    use core::fmt::Debug;
    use iceoryx2::prelude::{IceoryxSend, ZeroCopySend};
    use iceoryx2::service::builder::{event, publish_subscribe, request_response};
    use iceoryx2::service::Service;
    /// Settings of one publish-subscribe service.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct PubSub {
        /// `max_publishers`.
        pub max_publishers: usize,
        /// `max_subscribers`.
        pub max_subscribers: usize,
        /// `max_nodes`: processes that may open the service.
        pub max_nodes: usize,
        /// `subscriber_max_buffer_size` (and the buffer subscribers ask for).
        pub subscriber_buffer: usize,
        /// `history_size`: samples a late subscriber receives on connecting.
        pub history: usize,
        /// `enable_safe_overflow`: a full subscriber buffer drops its oldest sample instead of
        /// blocking or failing the publisher.
        pub safe_overflow: bool,
    }

    impl PubSub {
        /// Sets every number of `self` on a publish-subscribe service builder:
        /// `node.service_builder(&name)`, `.publish_subscribe::<T>()`, then this, then
        /// `.open_or_create()`.
        pub fn apply<P, H, S>(
            &self,
            builder: publish_subscribe::Builder<P, H, S>,
        ) -> publish_subscribe::Builder<P, H, S>
        where
            P: Debug + IceoryxSend + ?Sized,
            H: Debug + ZeroCopySend,
            S: Service,
        {
            builder
                .max_publishers(self.max_publishers)
                .max_subscribers(self.max_subscribers)
                .max_nodes(self.max_nodes)
                .subscriber_max_buffer_size(self.subscriber_buffer)
                .history_size(self.history)
                .enable_safe_overflow(self.safe_overflow)
        }
    }

    /// Settings of the request-response control service.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct RequestResponse {
        /// `max_servers`.
        pub max_servers: usize,
        /// `max_clients`.
        pub max_clients: usize,
        /// `max_nodes`.
        pub max_nodes: usize,
        /// `max_active_requests_per_client`.
        pub max_active_requests_per_client: usize,
        /// `max_response_buffer_size`: responses buffered per request.
        pub max_response_buffer: usize,
    }

    impl RequestResponse {
        /// Sets every number of `self` on a request-response service builder.
        pub fn apply<Req, ReqH, Resp, RespH, S>(
            &self,
            builder: request_response::Builder<Req, ReqH, Resp, RespH, S>,
        ) -> request_response::Builder<Req, ReqH, Resp, RespH, S>
        where
            Req: Debug + IceoryxSend + ?Sized,
            ReqH: Debug + ZeroCopySend,
            Resp: Debug + IceoryxSend + ?Sized,
            RespH: Debug + ZeroCopySend,
            S: Service,
        {
            builder
                .max_servers(self.max_servers)
                .max_clients(self.max_clients)
                .max_nodes(self.max_nodes)
                .max_active_requests_per_client(self.max_active_requests_per_client)
                .max_response_buffer_size(self.max_response_buffer)
        }
    }

    /// Sets the QoS of the wake-up event services (one per stream, same name): as many
    /// notifiers, listeners and nodes as processes may open a stream ([`MAX_NODES`]). Every
    /// process must use it: whoever creates an event service fixes its limits, and iceoryx2's
    /// defaults are too small for a deployment (a later open then fails).
    pub fn event_service<S: Service>(builder: event::Builder<S>) -> event::Builder<S> {
        builder
            .max_notifiers(MAX_NODES)
            .max_listeners(MAX_NODES)
            .max_nodes(MAX_NODES)
    }

    /// Processes that may open one service: a few sensors (estimators, scene monitor, context
    /// detectors), the calibration service, consumers and tools (recorder, monitor, CLI), with
    /// room for a restart overlapping a dying instance until it is cleaned up. Default 20.
    pub const MAX_NODES: usize = 32;

    /// Users one deployment serves at most; sizes the parameter history.
    pub const MAX_USERS: usize = 64;

    /// Gaze frames: up to 8 estimator processes (one per sensor); the service plus recorder
    /// and monitoring tools subscribe. 256 frames ≈ 1 s of 8 users at 30 Hz: a subscriber that
    /// is further behind loses the oldest frames, never blocks a sensor. No history: stale
    /// gaze is of no use.
    pub const GAZE: PubSub = PubSub {
        max_publishers: 8,
        max_subscribers: 8,
        max_nodes: MAX_NODES,
        subscriber_buffer: 256,
        history: 0,
        safe_overflow: true,
    };

    /// Target updates: one scene monitor per camera, a dozen targets at 30 Hz ≈ 360/s; 512
    /// buffered ≈ 1.4 s. No history (the next update follows within a frame).
    pub const TARGETS: PubSub = PubSub {
        max_publishers: 4,
        max_subscribers: 8,
        max_nodes: MAX_NODES,
        subscriber_buffer: 512,
        history: 0,
        safe_overflow: true,
    };

    /// Speech events: rare (a few per second per person) but each one matters, so a generous
    /// buffer of 64. Several voice-activity detectors may publish.
    pub const SPEECH: PubSub = PubSub {
        max_publishers: 4,
        max_subscribers: 8,
        max_nodes: MAX_NODES,
        subscriber_buffer: 64,
        history: 0,
        safe_overflow: true,
    };

    /// Action events: rare, each one matters; as [`SPEECH`].
    pub const ACTIONS: PubSub = SPEECH;

    /// Watermarks of the sparse streams: one per frame instant per publisher at most; the
    /// service reads them as fast as frames, so a buffer like [`GAZE`]'s.
    pub const CLOCK: PubSub = PubSub {
        max_publishers: 8,
        max_subscribers: 8,
        max_nodes: MAX_NODES,
        subscriber_buffer: 256,
        history: 0,
        safe_overflow: true,
    };

    /// Corrected gaze: one service publishes (2 allow a restart overlap), many consumers.
    /// 256 buffered as for [`GAZE`]. No history.
    pub const CORRECTED: PubSub = PubSub {
        max_publishers: 2,
        max_subscribers: 16,
        max_nodes: MAX_NODES,
        subscriber_buffer: 256,
        history: 0,
        safe_overflow: true,
    };

    /// Model parameters: history of [`MAX_USERS`] samples so that a consumer that connects
    /// late receives recent parameters at once. History is delivered when the publisher next
    /// sends or calls `update_connections()`, and holds the last N samples of *all* users, so
    /// the service should call `update_connections()` in its loop and republish every user's
    /// latest parameters periodically (e.g. once a second) so each user is in the history.
    /// The subscriber buffer must be ≥ the history request.
    pub const PARAMS: PubSub = PubSub {
        max_publishers: 2,
        max_subscribers: 16,
        max_nodes: MAX_NODES,
        subscriber_buffer: MAX_USERS,
        history: MAX_USERS,
        safe_overflow: true,
    };

    const _: () = assert!(PARAMS.history >= MAX_USERS && PARAMS.history <= PARAMS.subscriber_buffer);

    /// Control: one server (2 for a restart overlap), a handful of clients (CLI, dashboards),
    /// one response per request (list pages are separate requests).
    pub const CONTROL: RequestResponse = RequestResponse {
        max_servers: 2,
        max_clients: 8,
        max_nodes: MAX_NODES,
        max_active_requests_per_client: 4,
        max_response_buffer: 4,
    };
}
