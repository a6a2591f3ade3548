#!/usr/bin/env python3
"""End-to-end check of gazecal_client against a running gazecal-service.

Publishes frames for one user under ``--prefix``, receives the corrected frames and checks
them: every frame answered once, same user / t / sequence / source timestamp / raw gaze,
``corrected == raw`` (exactly the service's angle wrapping of raw, within 1e-12 rad; a lone user without targets never gets the weak labels calibration
needs), not flagged calibrated, a valid VFOA kind. Exits 0 when all hold, 1 otherwise.
"""

import argparse
import math
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import gazecal_client as gc  # noqa: E402


def wrapped(a):
    """The service's normalisation of an angle pair: yaw wrapped into [-pi, pi] as
    ``(yaw + pi).rem_euclid(2 pi) - pi`` (which moves yaw by up to an ulp of pi), pitch clamped
    to [-pi/2, pi/2]. Uncalibrated, ``corrected`` is exactly this of the raw gaze."""
    yaw = (a[0] + math.pi) % math.tau - math.pi  # Python's % on a positive divisor = rem_euclid
    return (yaw, min(max(a[1], -math.pi / 2), math.pi / 2))


def wait_for(cond, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.01)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--prefix", required=True)
    ap.add_argument("--user", default="py-user")
    ap.add_argument("--frames", type=int, default=90)
    ap.add_argument("--rate", type=float, default=120.0, help="frames per second sent")
    ap.add_argument("--timeout", type=float, default=20.0)
    args = ap.parse_args()

    # Ids the service refuses are refused here before anything is sent.
    for bad in ("", "x" * 33, "a\0b", "p\n1", "\x1b[2J", "\u0085"):
        try:
            gc.Id.encode(bad)
        except ValueError:
            continue
        print(f"FAIL: id {bad!r} was accepted", file=sys.stderr)
        return 1

    node = gc.create_node("gazecal-python-test")
    publisher = gc.GazePublisher(node, args.prefix)
    subscriber = gc.CorrectedSubscriber(node, args.prefix)
    try:
        # Connect both ways before the first frame: the service's gaze subscriber to our
        # publisher and our subscriber to the service's corrected publisher (the service
        # re-checks its connections periodically).
        wait_for(
            lambda: publisher.subscribers() >= 1 and subscriber.publishers() >= 1,
            args.timeout,
            "the service's gaze subscriber and corrected publisher",
        )
        publisher.update_connections()
        time.sleep(0.3)

        sent = {}
        received = {}
        errors = []

        def take() -> None:
            for c in subscriber.drain():
                if c.sequence in received:
                    errors.append(f"sequence {c.sequence} answered twice")
                received[c.sequence] = c

        for k in range(args.frames):
            seq = k + 1
            t = k / 30.0
            gaze = (0.1 + 0.2 * math.sin(0.3 * k), -0.05 + 0.1 * math.cos(0.2 * k))
            frame = gc.make_frame(args.user, t, seq, gaze=gaze, head=(0.02 * math.sin(k), 0.0))
            publisher.publish(frame)  # stamps time.monotonic_ns(), notifies the service
            sent[seq] = frame
            take()
            time.sleep(1.0 / args.rate)

        deadline = time.monotonic() + args.timeout
        while len(received) < len(sent) and time.monotonic() < deadline:
            take()
            time.sleep(0.002)

        for seq, f in sent.items():
            c = received.get(seq)
            if c is None:
                errors.append(f"frame {seq} (t={f.t}) not answered")
                continue
            raw = tuple(f.gaze)
            checks = [
                (c.user_id == args.user, f"user {c.user_id!r} != {args.user!r}"),
                (c.t == f.t, f"t {c.t} != {f.t}"),
                (
                    c.source_timestamp_ns == f.source_timestamp_ns,
                    f"source_timestamp_ns {c.source_timestamp_ns} != {f.source_timestamp_ns}",
                ),
                (tuple(c.raw_gaze) == raw, f"raw_gaze {tuple(c.raw_gaze)} != {raw}"),
                (
                    tuple(c.corrected) == wrapped(raw)
                    and all(abs(x - y) <= 1e-12 for x, y in zip(c.corrected, raw)),
                    f"corrected {tuple(c.corrected)} != raw {raw} (wrapped {wrapped(raw)})",
                ),
                (not c.calibrated, f"flagged calibrated (flags {c.flags:#x})"),
                (c.vfoa_kind in gc.VFOA_KINDS, f"invalid vfoa_kind {c.vfoa_kind}"),
                (
                    c.vfoa_kind == gc.VFOA_TARGET or c.vfoa_target_id == "",
                    f"vfoa_target {c.vfoa_target_id!r} with kind {c.vfoa_kind}",
                ),
                (
                    f.source_timestamp_ns <= c.receive_ns <= c.publish_ns,
                    f"timestamps out of order: source {f.source_timestamp_ns}, "
                    f"receive {c.receive_ns}, publish {c.publish_ns}",
                ),
            ]
            errors.extend(f"frame {seq}: {msg}" for ok, msg in checks if not ok)
        extra = sorted(set(received) - set(sent))
        if extra:
            errors.append(f"answers for frames never sent: {extra[:10]}")

        latencies = sorted(
            (received[s].publish_ns - sent[s].source_timestamp_ns) / 1e3 for s in sent if s in received
        )
        if latencies:
            print(
                f"python client: {len(received)}/{len(sent)} frames answered; "
                f"source->publish p50 {latencies[len(latencies) // 2]:.1f} us, "
                f"max {latencies[-1]:.1f} us"
            )
        if errors:
            for e in errors[:50]:
                print(f"MISMATCH: {e}", file=sys.stderr)
            print(f"python client: FAILED with {len(errors)} problem(s)", file=sys.stderr)
            return 1
        print("python client: OK")
        return 0
    finally:
        subscriber.close()
        publisher.close()
        del subscriber, publisher, node


if __name__ == "__main__":
    sys.exit(main())
