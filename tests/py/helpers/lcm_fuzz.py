"""Seeded fuzzing of the live engine over LCM, run inside a private network namespace (test_fuzz_engine.py runs
a short one; benchmarks/fuzz_engine.py a long one):

  lcm_fuzz.py engine --cases N --seed S --input joints|markers

starts the real primd, sends it N mutated packets of every message type on the channels it listens to (its
input channel and COMMAND), in batches it is given time to take (so that what it counts can be compared with
what was sent), then a real stream, and prints one JSON line: packets sent per type and mutation, the
engine's counters, whether it stayed up, how much it learned from the real stream afterwards."""

from __future__ import annotations

import argparse
import json
import math
import random
import struct
import sys
import time

import numpy as np

import primctl_msgs
from primctl.live import names as bus_names
from primctl.live.names import DEFAULT_PREFIX as PREFIX
from primctl.live.netns import TEST_URL as URL

from faults import Listener, input_outcomes

SMALL_INT32 = range(0, 4097)  # the sizes of strings and arrays in these messages: where lengths are read
EXTREME_INT32 = (0, -1, 1, 0x7FFFFFFF, -0x80000000, 50_000_000, 4097, 1025, 257)
EXTREME_INT64 = (0, -1, 2 ** 63 - 1, -2 ** 63, 2 ** 62, 1)
EXTREME_DOUBLES = (math.nan, math.inf, -math.inf, 1e308, -1e300, 1e5, 5e-324)
EXTREME_FLOATS = (math.nan, math.inf, -math.inf, 3e38, -1e30, 1e5)

MUTATIONS = ("bit_flip", "truncate", "extend", "length_field", "double_field", "float_field", "int64_field",
             "chunk_duplicate", "chunk_delete", "random_bytes", "fingerprint")


def _length_offsets(data: bytes) -> list[int]:
    """Offsets (after the fingerprint) of big-endian int32 values that look like the sizes of strings and arrays."""
    return [i for i in range(8, len(data) - 3) if struct.unpack_from(">i", data, i)[0] in SMALL_INT32
            and struct.unpack_from(">i", data, i)[0] > 0]


def mutate(data: bytes, rng: random.Random, kind: str) -> bytes:
    """One mutation of an encoded LCM message (`kind` is one of MUTATIONS)."""
    out = bytearray(data)
    if kind == "bit_flip":
        for _ in range(rng.randint(1, 4)):
            i = rng.randrange(len(out))
            out[i] ^= 1 << rng.randrange(8)
    elif kind == "truncate":
        del out[rng.randrange(len(out)):]
    elif kind == "extend":
        out += bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 64)))
    elif kind == "length_field":
        offsets = _length_offsets(data)
        if offsets:
            struct.pack_into(">i", out, rng.choice(offsets), rng.choice(EXTREME_INT32))
    elif kind in ("double_field", "int64_field"):
        if len(out) >= 16:
            i = rng.randrange(8, len(out) - 7)
            if kind == "double_field":
                struct.pack_into(">d", out, i, rng.choice(EXTREME_DOUBLES))
            else:
                struct.pack_into(">q", out, i, rng.choice(EXTREME_INT64))
    elif kind == "float_field":
        if len(out) >= 12:
            struct.pack_into(">f", out, rng.randrange(8, len(out) - 3), rng.choice(EXTREME_FLOATS))
    elif kind == "chunk_duplicate":
        a = rng.randrange(len(out))
        b = min(len(out), a + rng.randint(1, 32))
        out[a:a] = out[a:b]
    elif kind == "chunk_delete":
        a = rng.randrange(8, max(9, len(out)))
        del out[a:a + rng.randint(1, 16)]
    elif kind == "random_bytes":
        out = bytearray(rng.getrandbits(8) for _ in range(rng.randint(0, 400)))
    elif kind == "fingerprint":
        out[rng.randrange(min(8, len(out)))] ^= 0xFF
    return bytes(out)


def templates(input_kind: str, width: int, marker_names, marker_positions, session: int = 0) -> dict[str, bytes]:
    """A valid message of every type (the input frames laid out as the engine expects them)."""
    from primctl.live.replay import command_message, joint_message, marker_message

    out = {}
    if input_kind == "joints":
        out["joint_frame_t"] = joint_message(5, 5000, [f"j{k}" for k in range(width)], np.linspace(-1, 1, width),
                                             session)
    else:
        out["joint_frame_t"] = joint_message(5, 5000, ["a", "b", "c"], [0.1, 0.2, 0.3], session)
    out["marker_frame_t"] = marker_message(5, 5000, marker_names, marker_positions, session)
    out["command_t"] = command_message(bus_names.RESEND, "1", session)
    status = primctl_msgs.engine_status_t()
    status.session, status.state, status.last_error = session, "running", "x"
    out["engine_status_t"] = status.encode()
    primitive = primctl_msgs.primitive_event_t()
    primitive.session, primitive.kind, primitive.num_members, primitive.members = session, 1, 3, [1, 2, 3]
    out["primitive_event_t"] = primitive.encode()
    segment = primctl_msgs.segment_event_t()
    segment.session = session
    out["segment_event_t"] = segment.encode()
    state = primctl_msgs.state_t()
    state.session, state.sequence, state.size, state.data = session, 1, 16, bytes(range(16))
    out["state_t"] = state.encode()
    transition = primctl_msgs.transition_event_t()
    transition.session = session
    out["transition_event_t"] = transition.encode()
    return out


class EngineUnderTest:
    """The real primd on the namespace's bus, and what it publishes."""

    def __init__(self, input_kind: str):
        import lcm

        from primctl import data
        from primctl.config import Config
        from primctl.live.engine_config import engine_config_text
        from primctl.live.engine_process import EngineProcess
        from primctl.sources import MarkerOptions, Recording
        from primctl.live.controller import engine_settings

        options = MarkerOptions(virtual=input_kind == "markers", noise_mm=1.0, seed=1)
        self.config = Config()
        self.recording = Recording(data.recording("13_30"), options, body=options.body() if options.virtual else None)
        settings, kind, body = engine_settings(self.recording, self.config)
        self.kind, self.body, self.settings = kind, body, settings
        self.channel = PREFIX + (bus_names.MARKERS if kind == "markers" else bus_names.JOINTS_IN)
        self.bus = lcm.LCM(URL)
        self.listener = Listener(self.bus)  # the engine's status messages
        self.process = EngineProcess(engine_config_text(settings, kind, URL, body=body), kept_lines=200)
        time.sleep(0.5)

    def template_messages(self) -> dict[str, bytes]:
        width = self.settings.segmentation.input_width
        if self.kind == "markers":
            names = self.body.marker_names
            positions = self.recording.markers[100]
        else:
            names, positions = ["m0", "m1"], np.zeros((2, 3))
        return templates(self.kind, width, names, positions)

    @property
    def statuses(self):
        return self.listener.statuses

    def drain(self) -> None:
        """Waits until the engine has taken everything sent (its input counters settle)."""
        if self.process.alive():
            self.listener.settle(input_outcomes, timeout=10)

    def stop(self) -> int:
        from primctl.live.replay import command_message

        self.bus.publish(PREFIX + bus_names.COMMAND, command_message(bus_names.SHUTDOWN))
        code = self.process.stop(timeout=30)
        self.listener.stop()
        return code


def fuzz_engine(cases: int, seed: int, input_kind: str, batch: int = 20) -> dict:
    rng = random.Random(seed)
    engine = EngineUnderTest(input_kind)
    try:
        return _fuzz(engine, rng, cases, seed, input_kind, batch)
    finally:
        if engine.process.alive():
            engine.process.process.kill()
            engine.process.stop()


def _fuzz(engine, rng, cases, seed, input_kind, batch):
    from primctl.live.replay import replay

    messages = engine.template_messages()
    sent = {name: {} for name in messages}
    on_input = 0
    started = time.perf_counter()
    alive_throughout = True
    pending = 0
    for i in range(cases):
        for name, valid in messages.items():
            mutation = rng.choice(MUTATIONS)
            payload = mutate(valid, rng, mutation)
            # Commands go where commands are read; everything else onto the input channel (a damaged frame, or
            # a message of another type where frames are expected).
            engine.bus.publish(PREFIX + bus_names.COMMAND if name == "command_t" else engine.channel, payload)
            if name != "command_t":
                on_input += 1
            sent[name][mutation] = sent[name].get(mutation, 0) + 1
            pending += 1
        if pending >= batch:
            engine.drain()
            pending = 0
            if not engine.process.alive():
                alive_throughout = False
                break
    engine.drain()
    fuzz_seconds = time.perf_counter() - started
    after_fuzz = engine.statuses[-1] if engine.statuses else None
    alive_after_fuzz = engine.process.alive()
    # Then a real stream: the engine still learns.
    streamed = replay(engine.bus, engine.recording, speed=0, angle_scale=engine.config.input.angle_scale, limit=1500)
    engine.drain()
    final = engine.statuses[-1] if engine.statuses else None
    code = engine.stop()
    stderr = engine.process.stderr_text()
    fields = ("frames", "dropped_messages", "foreign_messages", "rejected_frames", "out_of_order", "missing_frames",
              "stream_restarts", "handler_errors", "segments")
    return {"input": input_kind, "seed": seed, "cases_per_type": cases, "sent": sent, "on_input": on_input,
            "alive_throughout": alive_throughout and alive_after_fuzz, "exit": code,
            "fuzz_seconds": fuzz_seconds, "packets_per_second": (cases * len(messages)) / max(fuzz_seconds, 1e-9),
            "after_fuzz": {f: getattr(after_fuzz, f) for f in fields} if after_fuzz else None,
            "final": {f: getattr(final, f) for f in fields} if final else None,
            "accounted_after_fuzz": input_outcomes(after_fuzz) if after_fuzz else None,
            "streamed": streamed, "last_error": final.last_error if final else None,
            "stderr_tail": stderr[-1500:]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=["engine"])
    parser.add_argument("--cases", type=int, default=300, help="mutated packets per message type")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--input", choices=["joints", "markers"], default="joints")
    args = parser.parse_args(argv)
    print(json.dumps(fuzz_engine(args.cases, args.seed, args.input)))


if __name__ == "__main__":
    sys.exit(main())
