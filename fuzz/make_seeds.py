#!/usr/bin/env python3
"""Writes the hand-made seed inputs of the fuzz corpus (fuzz/corpus/<target>/seed-*).

Run from the repository root after `cargo build --release` (for the simulated
recordings it calls target/release/gazecal simulate). Deterministic: the same
files every time. Fuzzing and `cargo fuzz cmin` add further (hash-named) files.
"""

import gzip
import math
import os
import random
import struct
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORPUS = os.path.join(ROOT, "fuzz", "corpus")


def put(target, name, data):
    path = os.path.join(CORPUS, target, "seed-" + name)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(path, "wb") as f:
        f.write(data)


# --- session_recording --------------------------------------------------------------------

HEADER = '{"type":"header","format":"gaze-session","version":1,"name":"seed","clock":"s"}'
TARGET = '{"type":"target","t":1.0,"id":"p2","kind":"person","pos":[0.8,1.1,2.0]}'
GAZE = ('{"type":"gaze","t":1.0,"user":"p1","eye":[0.0,1.1,0.0],"head_rot":[1.0,0.0,0.0,0.0],'
        '"gaze":[0.2,-0.05],"head":[0.3,0.1]}')


def lines(*body):
    return "\n".join(body) + "\n"


def session_seeds():
    gazecal = os.path.join(ROOT, "target", "release", "gazecal")
    scenarios = ["dyad-interview", "dyad-desk", "meeting4", "manip-mt", "manip-et", "manip-om"]
    for scenario in scenarios:
        os.makedirs(os.path.join(CORPUS, "session_recording"), exist_ok=True)
        out = os.path.join(CORPUS, "session_recording", "sim.tmp")
        subprocess.run([gazecal, "simulate", "--scenario", scenario, "--seed", "1", "--duration", "2",
                        "-o", out], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        with open(out) as f:
            text = f.read().splitlines()[:70]
        os.remove(out)
        body = "\n".join(text) + "\n"
        put("session_recording", f"sim-{scenario}.jsonl", body)
        if scenario in ("dyad-interview", "manip-mt"):
            put("session_recording", f"sim-{scenario}.jsonl.gz", gzip.compress(body.encode(), mtime=0))

    s = "session_recording"
    put(s, "header-only.jsonl", HEADER + "\n")
    put(s, "header-extra.jsonl", '{"type":"header","format":"gaze-session","version":1.0,"x":{"a":[1,2e300,-0]},'
        '"notes":null}\n')
    put(s, "empty.jsonl", "")
    put(s, "minimal.jsonl", lines(HEADER, TARGET, GAZE))
    truth = '{"type":"truth","t":1.0,"user":"p1","vfoa":"p2","gaze":[0.1,0.0]}'
    put(s, "truth.jsonl", lines(HEADER, TARGET, GAZE, truth,
                                '{"type":"truth","t":1.0,"user":"p1","vfoa":"aversion"}',
                                '{"type":"truth","t":1.0,"user":"p1","vfoa":null}'))
    put(s, "gone.jsonl", lines(HEADER, TARGET, '{"type":"target_gone","t":1.5,"id":"p2"}',
                               '{"type":"target","t":2,"id":"p2","kind":"object","pos":[1,1,1]}'))
    put(s, "action.jsonl", lines(HEADER, '{"type":"target","t":0.0,"id":"cup","kind":"object","pos":[0.4,0.7,0.6]}',
                                 GAZE, '{"type":"action","t":1.5,"user":"p1","object":"cup","action":"grasp"}',
                                 '{"type":"action","t":2.5,"user":"p1","object":"cup","action":"release",'
                                 '"pos":[0.1,0.7,0.6]}'))
    put(s, "speech-unknown.jsonl", lines(HEADER, '{"type":"speech","t":0.5,"id":"p2","speaking":true}',
                                         '{"type":"future","t":0.1,"what":1}', TARGET,
                                         GAZE.replace('"head":[0.3,0.1]', '"head":[0.3,0.1],"blink":true,"new":1')))
    put(s, "extreme-numbers.jsonl", lines(
        HEADER,
        '{"type":"target","t":0,"id":"far","kind":"object","pos":[1e308,-1e308,1e308]}',
        '{"type":"target","t":0,"id":"near","kind":"object","pos":[5e-324,0,-0.0]}',
        '{"type":"gaze","t":1e300,"user":"p1","eye":[0,0,0],"head_rot":[1.0099,0,0,0],'
        '"gaze":[1e300,-1e300],"head":[-0.0,5e-324]}'))
    put(s, "bad-quaternion.jsonl", lines(HEADER, GAZE.replace("[1.0,0.0,0.0,0.0]", "[1.2,0.0,0.0,0.0]")))
    put(s, "nan-token.jsonl", lines(HEADER, GAZE.replace("[0.2,-0.05]", "[NaN,-0.05]")))
    put(s, "decreasing.jsonl", lines(HEADER, GAZE, GAZE.replace('"t":1.0', '"t":0.5')))
    put(s, "reserved-id.jsonl", lines(HEADER, TARGET.replace('"p2"', '"aversion"')))
    put(s, "not-utf8.jsonl", HEADER.encode() + b"\n\xff\xfe\n")
    put(s, "truncated.jsonl", HEADER + "\n" + GAZE[:60])
    put(s, "blank-line.jsonl", HEADER + "\n\n" + TARGET + "\n")


# --- idiap_txt ----------------------------------------------------------------------------

def idiap_line(sid, frame, eye, gaze, head, pose, speaking, action, vfoa, targets):
    fields = [sid, str(frame), eye, gaze, head, pose, speaking, action, vfoa]
    for name, pos, speaks in targets:
        fields += [name, pos, speaks]
    return ",".join(fields)


def fmt(v):
    return ",".join(repr(round(x, 6)) for x in v)


def idiap_session(sid, frames, rng, manipulation):
    """A plausible session: the subject looks at whoever speaks, or at the cup before a grasp."""
    alice, bob, cup = (0.5, 0.05, 2.0), (-0.6, 0.0, 1.8), (0.2, -0.5, 0.6)
    out = ["# seed generated by fuzz/make_seeds.py",
           "id,frameIndex,eyeX,eyeY,eyeZ,gazeX,gazeY,gazeZ,headX,headY,headZ,roll,pitch,yaw,speaking,"
           "action,vfoa_GT"]
    for k in range(frames):
        speaker = "alice" if (k // 10) % 2 == 0 else "bob"
        look = cup if manipulation and k % 20 > 12 else (alice if speaker == "alice" else bob)
        gaze = [c + rng.gauss(0, 0.05) for c in look]
        action = "grasp:cup" if manipulation and k % 20 == 18 else "none:none"
        vfoa = "blink" if k % 17 == 16 else ("cup" if look == cup else speaker)
        targets = [("alice", fmt(alice), "1" if speaker == "alice" else "0"),
                   ("bob", fmt(bob), "1" if speaker == "bob" else "0"),
                   ("cup", fmt(cup), "0")]
        pose = fmt([0.0, rng.gauss(0, 0.1), rng.gauss(0, 0.2)])
        out.append(idiap_line(sid, k, "0.0,0.0,0.0", fmt(gaze), "nan,nan,nan", pose, "0", action, vfoa,
                              targets))
    return "\n".join(out) + "\n"


def idiap_seeds():
    rng = random.Random(5)
    s = "idiap_txt"
    put(s, "conversation.txt", idiap_session("kth_s1", 40, rng, False))
    manip = idiap_session("mg_s2", 45, rng, True)
    put(s, "manipulation.txt", manip)
    put(s, "manipulation.txt.gz", gzip.compress(manip.encode(), mtime=0))
    t = [("alice", "0.5,0.0,2.0", "0"), ("cup", "0.3,-0.4,1.0", "0")]
    sqrt3 = repr(math.sqrt(3))
    put(s, "edge-cases.txt", "\n".join([
        "# every special value of the format",
        "id,frameIndex,eyeX,eyeY,eyeZ,gazeX,gazeY,gazeZ,headX,headY,headZ,roll,pitch,yaw,speaking,action,vfoa_GT",
        idiap_line("s", 0, "0,0,0", "0,0,1", "nan,nan,nan", "0.1,0.2,0.3", "1", "none:none", "alice",
                   [("alice", "0.5,0.0,2.0", "0"), ("cup", "0.3,-0.4,1.0", "0")]),
        idiap_line("s", 1, "0.01,0.02,0", "1,0,1", "0.1,0.2,0.9", "0,-0.1,0.25", "0", "grasp:cup", "cup",
                   [("alice", "0.5,0.0,2.0", "1"), ("cup", "0.3,-0.4,1.0", "0")]),
        "   ",
        idiap_line("s", 2, "0,0,0", "nan,nan,nan", "nan,nan,nan", "0,0,0", "0", "grasp:cup", "aversion", t),
        idiap_line("s", 3, "0,0,0", "0,1," + sqrt3, "nan,nan,nan", "0,0,0", "-1", "none:none", "blink", t),
        idiap_line("s", 4, "0,0,0", "0,0,2", "nan,nan,nan", "0,0,0", "nan", "release:cup", "na",
                   [("alice", "nan,nan,nan", "-1"), ("cup", "0.35,-0.4,1.0", "0")]),
        idiap_line("s", 5, "0,0,0", "-1,0,1", "nan,nan,nan", "0,0,0", "0", "none:none", "no_data", t) + ",",
        idiap_line("s", 5, "0,0,0", "0,0,-1", "nan,nan,nan", "0,0,0", "0", "none", "blinking", t),
        idiap_line("s", 6, "1e308,-1e308,0", "1e-300,0,0", "nan,nan,nan", "3.14,-1.5,1e300", "0", "", "", t),
        idiap_line("s", 9007199254740991, "0,0,0", "0,0,1", "nan,nan,nan", "0,0,0", "0", "none:none",
                   "aversion", []),
    ]) + "\n")
    put(s, "bad-index.txt", "s,0" + ",0" * 15 + "\ns,x" + ",0" * 15 + "\n")
    put(s, "too-few.txt", "s,0,1,2\n")
    put(s, "subject-changed.txt", idiap_line("a", 0, "0,0,0", "0,0,1", "0,0,0", "0,0,0", "0", "none:none",
                                             "na", []) + "\n" +
        idiap_line("b", 1, "0,0,0", "0,0,1", "0,0,0", "0,0,0", "0", "none:none", "na", []) + "\n")
    put(s, "unknown-action-target.txt", idiap_line("a", 0, "0,0,0", "0,0,1", "0,0,0", "0,0,0", "0",
                                                   "grasp:ghost", "ghost", []) + "\n")
    put(s, "infinite.txt", idiap_line("a", 0, "inf,0,0", "0,0,1", "0,0,0", "0,0,0", "0", "none:none", "na",
                                      []) + "\n")


# --- payload_validation -------------------------------------------------------------------

def ident(s):
    return s.encode().ljust(32, b"\0")


def payload_seeds():
    s = "payload_validation"
    q = [1.0, 0.0, 0.0, 0.0]
    gaze = struct.pack("<dQQ32s3d4d2d2dII", 12.033, 1, 2, ident("p1"), 0.02, 1.15, 0.0,
                       0.98, 0.0, 0.17, 0.0, 0.21, -0.05, 0.35, 0.10, 0, 0)
    put(s, "gaze.bin", b"\x00" + gaze)
    put(s, "gaze-edges.bin", b"\x00" + struct.pack(
        "<dQQ32s3d4d2d2dII", 0.0, 0, 0, ident("u" * 32)[:32], 1000.0, -1000.0, 0.0,
        1.0099, 0.0, 0.0, 0.0, math.pi, -math.pi / 2, -math.pi, math.pi / 2, 1, 0))
    put(s, "target.bin", b"\x01" + struct.pack("<d32sII3d", 1.0, ident("p2"), 1, 1, 0.8, 1.1, 2.0))
    put(s, "target-remove.bin", b"\x01" + struct.pack("<d32sII3d", 2.0, ident("cup3"), 0, 2, 0, 0, 0))
    put(s, "target-aversion.bin", b"\x01" + struct.pack("<d32sII3d", 1.0, ident("aversion"), 2, 1, 0, 1, 2))
    put(s, "speech.bin", b"\x02" + struct.pack("<d32sB7x", 12.04, ident("p2"), 1))
    put(s, "action.bin", b"\x03" + struct.pack("<d32s32sII3d", 40.5, ident("p1"), ident("cup3"), 1, 1,
                                                0.4, 0.75, 0.62))
    put(s, "action-nopos.bin", b"\x03" + struct.pack("<d32s32sII3d", 41.0, ident("p1"), ident("cup3"), 2, 0,
                                                      0, 0, 0))
    put(s, "watermark.bin", b"\x04" + struct.pack("<dQII", 3.5, 99, 3, 0))
    put(s, "corrected.bin", b"\x05" + struct.pack("<dQQ32s2d2d32sIIIIQQQ", 1.0, 1, 1, ident("p1"), 0.1, 0.0,
                                                   0.12, 0.01, ident("p2"), 1, 4, 50, 1, 5, 6, 2))
    params = [1.0, 0.01, 0.1, 0.0, 0.02, -0.01, 0.9, 0.0, 0.2, -0.03]
    mp = struct.pack("<32sII10dQd", ident("p1"), 5, 120, *params, 7, 33.0)
    put(s, "params.bin", b"\x06" + mp)
    put(s, "params-huge.bin", b"\x06" + struct.pack("<32sII10dQd", ident("p1"), 2, 1, *([1.7e308] * 10), 1,
                                                    0.0))
    put(s, "control-request.bin", b"\x07" + struct.pack("<QII32sIId", 9, 5, 0, b"\0" * 32, 0, 30, 1.0))
    put(s, "control-force.bin", b"\x07" + struct.pack("<QII32sIId", 10, 4, 3, ident("p1"), 0, 0, 0.0))
    msg = "ok".encode()
    users = ident("p1") + ident("p2") + b"\0" * 32 * 14
    resp = struct.pack("<QIIIIII128s", 9, 1, 1, 2, 2, 0, len(msg), msg.ljust(128, b"\0")) + users + \
        struct.pack("<16I", 5, 0, *([0] * 14)) + struct.pack("<16I", 120, 0, *([0] * 14)) + mp
    assert len(resp) == 936
    put(s, "control-response.bin", b"\x08" + resp)
    put(s, "short.bin", b"\x00\x01\x02")
    put(s, "empty.bin", b"")


if __name__ == "__main__":
    session_seeds()
    idiap_seeds()
    payload_seeds()
    print("seeds written under", CORPUS, file=sys.stderr)
