"""Mutation fuzzing of primctl's file readers, shared by tests/py/test_fuzz_readers.py (bounded, seeded, in the
test suite) and benchmarks/fuzz_readers.py (longer runs, cases per second and outcome counts).

Each reader gets a small real input (the first frames of a bundled AMC re-serialised, the subject-86 ASF, a
small BVH and C3D written here, a settings file, both kinds of label files, an MCAP and an LCM log), and case
`k` of seed `s` is a deterministic mutation of it: byte flips, truncations, insertions, duplicated or removed
lines, numeric fields replaced by nan/inf/1e308/-1/huge/empty, or random bytes. The oracle: the reader either
returns, or raises its documented error whose message names the file (and the line, where it says one); any
other exception is a finding. Inputs stay small so that no case can take long.
"""

from __future__ import annotations

import collections
import dataclasses
import gzip
import os
import random
import re
import time
import warnings
from pathlib import Path

import numpy as np

from primctl import data
from primctl.live import names as bus_names
from primctl.live.names import DEFAULT_PREFIX as PREFIX
from primctl.mocap.errors import InputWarning
from primctl.printable import shown

CMU = data.CMU

_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
_REPLACEMENTS = [b"nan", b"NaN", b"inf", b"-inf", b"1e308", b"-1e308", b"-1", b"0", b"99999999999999999999",
                 b"9" * 60, b"", b"1e-320", b"0x10", b"1_000", b"+", b"-", b"."]
_INSERTS = [b"\x00", b"\xff\xfe", b"\x1b[2J", b"\n", b"\r\n", b" ", b"#", b":", b"[", b"]", b'"', b"=", b"begin",
            b"end", b"{", b"}", b"\t", "é".encode(), b"\xc3", b"MOTION", b"ROOT x", b"1"]


def _lines(raw: bytes) -> list[bytes]:
    return raw.split(b"\n")


def mutate(raw: bytes, rng: random.Random) -> tuple[str, bytes]:
    """One mutation of `raw`: (kind, mutated bytes)."""
    kind = rng.choice(["flip", "truncate", "insert", "duplicate line", "remove line", "number", "number",
                       "numbers", "swap lines", "random", "splice"])
    b = bytearray(raw)
    if kind == "flip":
        for _ in range(rng.randint(1, 8)):
            if b:
                at = rng.randrange(len(b))
                b[at] = b[at] ^ (1 << rng.randrange(8)) if rng.random() < 0.7 else rng.randrange(256)
    elif kind == "truncate":
        b = b[: rng.randrange(len(b) + 1)]
    elif kind == "insert":
        for _ in range(rng.randint(1, 4)):
            at = rng.randrange(len(b) + 1)
            piece = rng.choice(_INSERTS) if rng.random() < 0.7 else bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
            b[at:at] = piece
    elif kind in ("duplicate line", "remove line", "swap lines"):
        lines = _lines(bytes(b))
        for _ in range(rng.randint(1, 3)):
            if not lines:
                break
            at = rng.randrange(len(lines))
            if kind == "duplicate line":
                lines[at:at] = [lines[at]] * rng.randint(1, 3)
            elif kind == "remove line":
                del lines[at:at + rng.randint(1, 3)]
            else:
                other = rng.randrange(len(lines))
                lines[at], lines[other] = lines[other], lines[at]
        b = bytearray(b"\n".join(lines))
    elif kind in ("number", "numbers"):
        matches = list(_NUMBER.finditer(bytes(b)))
        if matches:
            chosen = [rng.choice(matches)] if kind == "number" else rng.sample(matches, min(len(matches), rng.randint(2, 20)))
            for m in sorted(chosen, key=lambda m: m.start(), reverse=True):
                b[m.start():m.end()] = rng.choice(_REPLACEMENTS)
    elif kind == "random":
        b = bytearray(rng.randrange(256) for _ in range(rng.randint(0, 512)))
    else:  # splice: a block of the file copied elsewhere
        if b:
            start = rng.randrange(len(b))
            piece = b[start:start + rng.randint(1, 200)]
            at = rng.randrange(len(b) + 1)
            b[at:at] = piece
    return kind, bytes(b)


# -- the inputs

def small_amc(frames: int = 40) -> bytes:
    """The first frames of 86_01.amc.gz, as an AMC text (header, then frames numbered from 1)."""
    text = gzip.decompress((CMU / "86_01.amc.gz").read_bytes()).decode()
    lines = text.splitlines()
    end = lines.index(str(frames + 1))
    return ("\n".join(lines[:end]) + "\n").encode()


SMALL_BVH = b"""HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 5.5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
  JOINT LeftUpLeg
  {
    OFFSET 1 -1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
  }
}
MOTION
Frames: 6
Frame Time: 0.008333
1.5 2 3 0 0 0 10 20 30 1 2 3
1.5 2 3 0 0.5 0 11 21 31 1 2 3
1.5 2 3 0 1 0 12 22 32 1 2 3
1.5 2 3 0 1.5 0 13 23 33 1 2 3
1.5 2 3 0 2 0 14 24 34 1 2 3
1.5 2 3 0 2.5 0 15 25 35 1 2 3
"""

SETTINGS = b"""[input]
processing_rate = 30.0
angle_scale = 0.017453292519943295
exclude_joints = ["root", "rfingers", "lthumb"]
exclude_channels = []
[segmentation]
window_length = 30
kept_windows = 300
switch_cost = 2.5
embedding_dimension = 2
embedding_delay = 3
kernel_width = 0.0
kernel_width_scale = 1.0
max_decision_lag = 600
invalid_frames = "skip"
[tree]
accept_factor = 0.5
tightness = 0.5
segment_states = 8
max_exemplars = 20
min_group_size = 3
variance_floor = 0.01
[learner]
max_segment_frames = 900
"""

C3D_MARKERS = [f"M{k}" for k in range(4)]


def _markers_written(write, suffix: str, seed: int, frames: int, rate: float) -> bytes:
    """The bytes `write(path, names, positions, rate)` makes of random markers (C3D_MARKERS, one sample a gap)."""
    positions = np.random.default_rng(seed).normal(size=(frames, len(C3D_MARKERS), 3))
    positions[2, 1] = np.nan
    path = Path(os.environ.get("TMPDIR", "/tmp")) / f"primctl-fuzz-{os.getpid()}{suffix}"
    write(path, C3D_MARKERS, positions, rate)
    try:
        return path.read_bytes()
    finally:
        path.unlink()


def small_c3d(frames: int = 20) -> bytes:
    from primctl.mocap.c3d_file import write_c3d

    return _markers_written(write_c3d, ".c3d", 3, frames, 120.0)


def small_trc(frames: int = 20) -> bytes:
    from trc_text import write_trc

    return _markers_written(write_trc, ".trc", 4, frames, 100.0)


def small_labels12() -> bytes:
    return b"\n".join((CMU / "13_30.labels12.txt").read_bytes().split(b"\n")[:60]) + b"\n"


def small_mcap(path) -> None:
    """An MCAP of a few primctl joint frames (LCM-encoded), as `primctl record` writes them."""
    from mcap.writer import Writer

    import primctl_msgs

    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start("lcm", "primctl")
        schema = writer.register_schema("primctl_msgs.joint_frame_t", "lcm", b"")
        channel = writer.register_channel(PREFIX + bus_names.JOINTS_IN, "lcm", schema)
        for k in range(8):
            writer.add_message(channel, log_time=int(1e9 + k * 8.3e6), data=_joint_frame(primctl_msgs, k),
                               publish_time=int(1e9 + k * 8.3e6))
        writer.finish()


def _joint_frame(primctl_msgs, k: int) -> bytes:
    msg = primctl_msgs.joint_frame_t()
    msg.utime, msg.session, msg.frame = int(1e6 + k * 8333), 1, k
    msg.names = ["lfemur.rx", "lfemur.ry", "ltibia.rx"]
    msg.num_joints = len(msg.names)
    msg.positions = [0.1 * k, 0.2, 0.3]
    msg.base_position, msg.base_orientation, msg.base_valid = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], False
    return msg.encode()


def small_lcmlog(path) -> None:
    import lcm

    import primctl_msgs

    log = lcm.EventLog(str(path), "w", overwrite=True)
    for k in range(8):
        log.write_event(int(1e6 + k * 8333), PREFIX + bus_names.JOINTS_IN, _joint_frame(primctl_msgs, k))
    log.close()


# -- the readers under test

@dataclasses.dataclass
class Target:
    name: str
    filename: str                 # the file's name (extension matters to some readers)
    seed_input: object            # bytes, or a function writing the valid input to a path
    read: object                  # path -> anything; raises `documented` on bad input
    documented: tuple             # the documented error types
    names_file: bool = True       # the message must name the file


def _read_amc(path):
    from primctl.mocap import read_amc
    return read_amc(path, find_asf=False)


def _read_asf(path):
    from primctl.mocap import read_asf
    from primctl.kinematics.asf_urdf import skeleton_to_urdf
    skeleton = read_asf(path)
    try:  # the URDF conversion walks the hierarchy (the cycle once recursed to death)
        skeleton_to_urdf(skeleton, excluded_bones=())
    except (ValueError, KeyError, IndexError):
        pass  # a skeleton the reader accepts may still miss what the URDF needs: not this reader's finding
    return skeleton


def _read_bvh(path):
    from primctl.mocap import read_bvh
    return read_bvh(path)


def _read_c3d(path):
    from primctl.mocap.c3d_file import read_c3d
    return read_c3d(path, C3D_MARKERS)


def _read_trc(path):
    from primctl.mocap.captures import read_marker_points
    from primctl.mocap.c3d_file import match_markers
    return match_markers(read_marker_points(path), C3D_MARKERS)


def _read_settings(path):
    from primctl.config import load_config
    return load_config(path)


def _read_labels(path):
    from primctl.evaluation.labels import read_ground_truth
    return read_ground_truth(path)


def _read_log(path):
    from primctl.sources import log_events
    return list(log_events(path))


def _read_log_source(path):
    from primctl.sources import LogSource
    return LogSource(path)


def targets() -> dict[str, Target]:
    from primctl.config import ConfigError
    from primctl.mocap import MocapFormatError

    mocap = (MocapFormatError,)
    amc = small_amc()
    return {
        "amc": Target("amc", "take.amc", amc, _read_amc, mocap),
        "amc.gz": Target("amc.gz", "take.amc.gz", gzip.compress(amc, mtime=0), _read_amc, mocap),
        "asf": Target("asf", "86.asf", (CMU / "86.asf").read_bytes(), _read_asf, mocap),
        "bvh": Target("bvh", "take.bvh", SMALL_BVH, _read_bvh, mocap),
        "c3d": Target("c3d", "take.c3d", small_c3d, _read_c3d, mocap),
        "trc": Target("trc", "take.trc", small_trc, _read_trc, mocap),
        "settings": Target("settings", "settings.toml", SETTINGS, _read_settings, (ConfigError,)),
        "segments labels": Target("segments labels", "86.segments.txt", (CMU / "86.segments.txt").read_bytes(),
                                  _read_labels, mocap),
        "labels12": Target("labels12", "13_30.labels12.txt", small_labels12(), _read_labels, mocap),
        "mcap": Target("mcap", "bus.mcap", small_mcap, _read_log, mocap),
        "lcmlog": Target("lcmlog", "bus.lcmlog", small_lcmlog, _read_log, mocap),
        "mcap source": Target("mcap source", "bus.mcap", small_mcap, _read_log_source, mocap),
    }


def seed_bytes(target: Target, folder: Path) -> bytes:
    if isinstance(target.seed_input, bytes):
        return target.seed_input
    path = folder / f"seed-{target.filename}"
    if callable(target.seed_input) and target.seed_input in (small_mcap, small_lcmlog):
        target.seed_input(path)
        return path.read_bytes()
    return target.seed_input()


@dataclasses.dataclass
class Outcome:
    kind: str               # "parsed", "refused" (the documented error), or "escaped"
    mutation: str
    error: str = ""         # the exception's type and message (refused, escaped)
    problem: str = ""       # what is wrong with a refusal (message not naming the file or line), or ""
    warned: bool = False    # parsed with an input warning (part of the file left out, said)


def run_case(target: Target, raw: bytes, case: int, seed: int, folder: Path) -> Outcome:
    rng = random.Random(f"{seed}/{target.name}/{case}")
    mutation, mutated = mutate(raw, rng)
    if target.name == "amc.gz" and rng.random() < 0.5:  # also damage the text inside the compression
        mutation, text = mutate(gzip.decompress(raw), rng)
        mutated = gzip.compress(text, mtime=0)
        mutation = "inner " + mutation
    path = folder / target.filename
    path.write_bytes(mutated)
    try:
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always")
            target.read(path)
    except target.documented as error:
        message = str(error)
        problem = ""
        if target.names_file and shown(str(path)) not in message:
            problem = "the message does not name the file"
        line = getattr(error, "line", None)
        if line is not None and f"{shown(str(path))}:{line}:" not in message:
            problem = f"the message does not name line {line}"
        return Outcome("refused", mutation, f"{type(error).__name__}: {message}", problem)
    except Exception as error:  # noqa: BLE001 - what the fuzzing is looking for
        return Outcome("escaped", mutation, f"{type(error).__name__}: {shown(str(error), limit=160)}")
    return Outcome("parsed", mutation, warned=any(issubclass(w.category, InputWarning) for w in said))


def run(target: Target, cases: int, seed: int, folder: Path, budget_s: float | None = None):
    """Runs cases 0..cases-1 (or until budget_s passes); returns (outcome counts, findings, cases run, seconds).
    A finding is (case, Outcome) for every escaped exception and every refusal whose message is incomplete."""
    folder.mkdir(parents=True, exist_ok=True)
    raw = seed_bytes(target, folder)
    counts = collections.Counter()
    findings = []
    started = time.perf_counter()
    done = 0
    for case in range(cases):
        if budget_s is not None and time.perf_counter() - started > budget_s:
            break
        outcome = run_case(target, raw, case, seed, folder)
        counts[outcome.kind] += 1
        counts["parsed with a warning"] += outcome.warned
        if outcome.kind == "escaped":
            counts["escaped " + outcome.error.split(":", 1)[0]] += 1
        if outcome.kind == "escaped" or outcome.problem:
            findings.append((case, outcome))
        done += 1
    return counts, findings, done, time.perf_counter() - started
