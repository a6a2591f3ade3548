"""Python client of the gazecal service over iceoryx2 0.10.0 shared memory.

Publishes ``GazeFrame``s to ``<prefix>/v1/gaze`` and reads ``CorrectedGaze`` from
``<prefix>/v1/corrected``. The payloads are ``ctypes.Structure``s matching
``ipc_types/src/layout.md`` byte for byte; their ``type_name()`` is the Rust ``#[type_name]``
so that iceoryx2 accepts them. The QoS numbers mirror ``ipc_types/src/names.rs`` (``qos``):
iceoryx2 treats requested values as minimums, so they must be the same as the service's.

Needs ``pip install iceoryx2==0.10.0`` (the exact version of the Rust side).
"""

from __future__ import annotations

import ctypes
import time
import unicodedata
from dataclasses import dataclass
from typing import Iterator, Optional

import iceoryx2 as iox2

__all__ = [
    "ID_LEN",
    "Id",
    "GazeFrame",
    "CorrectedGaze",
    "PubSubQos",
    "GAZE_QOS",
    "CORRECTED_QOS",
    "MAX_NODES",
    "VFOA_UNKNOWN",
    "VFOA_TARGET",
    "VFOA_AVERSION",
    "VFOA_KINDS",
    "FLAG_CALIBRATED",
    "FLAG_BLINK",
    "service_names",
    "create_node",
    "GazePublisher",
    "CorrectedSubscriber",
    "make_frame",
]

PROTOCOL_VERSION = "v1"
ID_LEN = 32

# CorrectedGaze.vfoa_kind codes.
VFOA_UNKNOWN = 0
VFOA_TARGET = 1
VFOA_AVERSION = 2
VFOA_KINDS = (VFOA_UNKNOWN, VFOA_TARGET, VFOA_AVERSION)

# CorrectedGaze.flags bits.
FLAG_CALIBRATED = 1 << 0
FLAG_BLINK = 1 << 1
# GazeFrame.flags bits.
FRAME_FLAG_BLINK = 1 << 0


class Id:
    """Helpers for gazecal ids: up to 32 bytes of UTF-8 without control characters, NUL-padded
    (``ctypes.c_char * 32``)."""

    ctype = ctypes.c_char * ID_LEN

    @staticmethod
    def encode(s: str) -> bytes:
        """The bytes of id ``s``; refuses an empty id, more than 32 bytes, NUL bytes and any
        other control character (Unicode category Cc), as the service does."""
        b = s.encode("utf-8")
        if not b:
            raise ValueError("id is empty")
        if len(b) > ID_LEN:
            raise ValueError(f"id {s!r} is {len(b)} bytes; at most {ID_LEN} fit")
        if b"\0" in b:
            raise ValueError(f"id {s!r} contains a NUL byte")
        if any(unicodedata.category(c) == "Cc" for c in s):
            raise ValueError(f"id {s!r} contains a control character")
        return b

    @staticmethod
    def decode(raw: bytes) -> str:
        """The string of a ``c_char * 32`` field value ("" for the empty id)."""
        return bytes(raw).split(b"\0", 1)[0].decode("utf-8")


class GazeFrame(ctypes.Structure):
    """``gazecal::GazeFrameV1``, 152 bytes."""

    _fields_ = [
        ("t", ctypes.c_double),  # session time, s
        ("source_timestamp_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC ns
        ("sequence", ctypes.c_uint64),
        ("user", Id.ctype),
        ("eye", ctypes.c_double * 3),  # world frame, m
        ("head_rot", ctypes.c_double * 4),  # unit quaternion w, x, y, z (HCS -> world)
        ("gaze", ctypes.c_double * 2),  # yaw, pitch, HCS, rad, uncalibrated
        ("head", ctypes.c_double * 2),  # yaw, pitch relative to the sensor, rad
        ("flags", ctypes.c_uint32),  # bit 0: blink
        ("reserved", ctypes.c_uint32),  # zero
    ]

    @staticmethod
    def type_name() -> str:
        return "gazecal::GazeFrameV1"

    @property
    def user_id(self) -> str:
        return Id.decode(self.user)


class CorrectedGaze(ctypes.Structure):
    """``gazecal::CorrectedGazeV1``, 160 bytes."""

    _fields_ = [
        ("t", ctypes.c_double),
        ("source_timestamp_ns", ctypes.c_uint64),
        ("sequence", ctypes.c_uint64),
        ("user", Id.ctype),
        ("raw_gaze", ctypes.c_double * 2),
        ("corrected", ctypes.c_double * 2),
        ("vfoa_target", Id.ctype),
        ("vfoa_kind", ctypes.c_uint32),  # 0 unknown, 1 target, 2 aversion
        ("model", ctypes.c_uint32),
        ("sample_count", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),  # bit 0 calibrated, bit 1 blink
        ("receive_ns", ctypes.c_uint64),
        ("publish_ns", ctypes.c_uint64),
        ("params_generation", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "gazecal::CorrectedGazeV1"

    @property
    def user_id(self) -> str:
        return Id.decode(self.user)

    @property
    def vfoa_target_id(self) -> str:
        return Id.decode(self.vfoa_target)

    @property
    def calibrated(self) -> bool:
        return bool(self.flags & FLAG_CALIBRATED)


assert ctypes.sizeof(GazeFrame) == 152 and ctypes.alignment(GazeFrame) == 8
assert ctypes.sizeof(CorrectedGaze) == 160 and ctypes.alignment(CorrectedGaze) == 8


@dataclass(frozen=True)
class PubSubQos:
    """One publish-subscribe service's QoS, as ``gazecal_ipc_types::qos::PubSub``."""

    max_publishers: int
    max_subscribers: int
    max_nodes: int
    subscriber_buffer: int
    history: int
    safe_overflow: bool

    def apply(self, builder):
        return (
            builder.max_publishers(self.max_publishers)
            .max_subscribers(self.max_subscribers)
            .max_nodes(self.max_nodes)
            .subscriber_max_buffer_size(self.subscriber_buffer)
            .history_size(self.history)
            .enable_safe_overflow(self.safe_overflow)
        )


# Keep in sync with ipc_types/src/names.rs (qos::MAX_NODES, qos::GAZE, qos::CORRECTED).
MAX_NODES = 32
GAZE_QOS = PubSubQos(8, 8, MAX_NODES, 256, 0, True)
CORRECTED_QOS = PubSubQos(2, 16, MAX_NODES, 256, 0, True)


def service_names(prefix: str) -> dict:
    """The service names under ``prefix``: ``{"gaze": "<prefix>/v1/gaze", ...}``."""
    if not prefix or prefix.startswith("/") or prefix.endswith("/") or "//" in prefix:
        raise ValueError(f"invalid service prefix {prefix!r}")
    streams = ("gaze", "targets", "speech", "actions", "corrected", "params", "control", "clock")
    return {s: f"{prefix}/{PROTOCOL_VERSION}/{s}" for s in streams}


def create_node(name: str = "gazecal-python"):
    """An iceoryx2 IPC node (creating one also cleans up dead nodes' resources)."""
    return iox2.NodeBuilder.new().name(iox2.NodeName.new(name)).create(iox2.ServiceType.Ipc)


def _pub_sub(node, name: str, payload, qos: PubSubQos):
    builder = node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(payload)
    return qos.apply(builder).open_or_create()


def _event(node, name: str):
    # Same numbers as gazecal_ipc_types::qos::event_service.
    return (
        node.service_builder(iox2.ServiceName.new(name))
        .event()
        .max_notifiers(MAX_NODES)
        .max_listeners(MAX_NODES)
        .max_nodes(MAX_NODES)
        .open_or_create()
    )


def make_frame(
    user: str,
    t: float,
    sequence: int,
    gaze=(0.0, 0.0),
    head=(0.0, 0.0),
    eye=(0.0, 1.2, 0.0),
    head_rot=(1.0, 0.0, 0.0, 0.0),
    blink: bool = False,
    source_timestamp_ns: Optional[int] = None,
) -> GazeFrame:
    """A ``GazeFrame``; ``source_timestamp_ns`` defaults to ``time.monotonic_ns()`` at send."""
    return GazeFrame(
        t=t,
        source_timestamp_ns=0 if source_timestamp_ns is None else source_timestamp_ns,
        sequence=sequence,
        user=Id.encode(user),
        eye=tuple(eye),
        head_rot=tuple(head_rot),
        gaze=tuple(gaze),
        head=tuple(head),
        flags=FRAME_FLAG_BLINK if blink else 0,
        reserved=0,
    )


class GazePublisher:
    """Publishes ``GazeFrame``s to ``<prefix>/v1/gaze`` and wakes the service after each send."""

    def __init__(self, node, prefix: str):
        name = service_names(prefix)["gaze"]
        self.service = _pub_sub(node, name, GazeFrame, GAZE_QOS)
        self.publisher = self.service.publisher_builder().create()
        self.notifier = _event(node, name).notifier_builder().create()

    def subscribers(self) -> int:
        """Subscribers of the gaze service (the calibration service is one)."""
        return self.service.dynamic_config.number_of_subscribers

    def publish(self, frame: GazeFrame, stamp: bool = True, notify: bool = True) -> None:
        """Sends ``frame``; with ``stamp``, sets ``source_timestamp_ns`` to ``time.monotonic_ns()``
        first (when it is 0). With ``notify``, wakes listeners of the gaze event service."""
        if stamp and frame.source_timestamp_ns == 0:
            frame.source_timestamp_ns = time.monotonic_ns()
        self.publisher.send_copy(frame)
        if notify:
            self.notifier.notify()

    def notify(self) -> None:
        """Wakes the service once (after a batch sent with ``notify=False``)."""
        self.notifier.notify()

    def update_connections(self) -> None:
        self.publisher.update_connections()

    def close(self) -> None:
        self.notifier.delete()
        self.publisher.delete()


class CorrectedSubscriber:
    """Reads ``CorrectedGaze`` from ``<prefix>/v1/corrected``."""

    def __init__(self, node, prefix: str):
        name = service_names(prefix)["corrected"]
        self.service = _pub_sub(node, name, CorrectedGaze, CORRECTED_QOS)
        self.subscriber = (
            self.service.subscriber_builder().buffer_size(CORRECTED_QOS.subscriber_buffer).create()
        )

    def publishers(self) -> int:
        """Publishers of corrected gaze (the calibration service is one)."""
        return self.service.dynamic_config.number_of_publishers

    def receive(self) -> Optional[CorrectedGaze]:
        """The next corrected frame (a copy, the shared-memory sample is released), or None."""
        sample = self.subscriber.receive()
        if sample is None:
            return None
        value = CorrectedGaze.from_buffer_copy(sample.payload().contents)
        sample.delete()
        return value

    def drain(self) -> Iterator[CorrectedGaze]:
        """Every corrected frame available now."""
        while True:
            value = self.receive()
            if value is None:
                return
            yield value

    def close(self) -> None:
        self.subscriber.delete()
