"""Runs inside a private network namespace: hostile input and kills against the real engine.
  faults.py fuzz          thousands of malformed, truncated, foreign and random packets, then a real stream
  faults.py hostile       the packets and frames that crashed primd (issue 10), restarted numbering; exact counts
  faults.py orphan        primd started by a parent that is killed -9 (exit_with_parent true, then false)
  faults.py kill KB       kill -9 of primd in the middle of `primctl start --kb KB`; prints what the KB holds
  faults.py lose KB       a live session that loses every third state message the first time it arrives
  faults.py lose-segments KB   a live session that loses segment events 3, 4 and the last one
  faults.py lose-formed KB REF  a live session that loses its first two "new primitive" events, and one without
  faults.py continue KB   two sessions into KB; sizes of the second one's state messages and of its start state
Prints one JSON line."""

import json
import os
import random
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time

import lcm

import primctl_msgs
from primctl import data
from primctl.config import Config
from primctl.sources import MarkerOptions, Recording
from primctl.live import names as bus_names
from primctl.live.names import DEFAULT_PREFIX as PREFIX
from primctl.live.replay import command_message, replay

URL = "udpm://239.255.76.67:7667?ttl=0"


def counted(status) -> int:
    """Messages the engine did not learn from or obey, whatever the reason (input and command channels)."""
    return status.dropped_messages + status.rejected_frames + status.foreign_messages + status.refused_commands


def input_outcomes(status) -> int:
    """Every input message counted once, by its first outcome (engine_status_t)."""
    return (status.frames + status.dropped_messages + status.foreign_messages + status.rejected_frames
            + status.out_of_order + status.handler_errors)


class Capture:
    """A bus that keeps what is published on it (to turn a recording into packets to damage)."""

    def __init__(self):
        self.packets = []

    def publish(self, channel, data):
        self.packets.append((channel, data))


class Listener:
    """The engine's status messages, received on a thread of their own."""

    def __init__(self, bus):
        self.bus, self.statuses, self.running = bus, [], True
        bus.subscribe(PREFIX + bus_names.STATUS,
                      lambda c, d: self.statuses.append(primctl_msgs.engine_status_t.decode(d)))
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while self.running:
            self.bus.handle_timeout(50)

    def stop(self):
        time.sleep(0.3)
        self.running = False
        self.thread.join()

    def ping(self, until, timeout=5.0):
        """Asks for the status until `until(status)` holds (flow control: the engine has taken what was sent);
        returns the number of pings sent."""
        pings, deadline = 0, time.time() + timeout
        while time.time() < deadline:
            seen = len(self.statuses)
            self.bus.publish(PREFIX + bus_names.COMMAND, command_message(bus_names.PING))
            pings += 1
            answer = time.time() + 0.5
            while len(self.statuses) == seen and time.time() < answer:
                time.sleep(0.002)
            if self.statuses and until(self.statuses[-1]):
                break
        return pings

    def settle(self, value, timeout=5.0):
        """Flow control when what the engine should count is not known exactly: pings until two answers in a row
        agree on value(status) (its 1 Hz status alone could come in the middle of a batch)."""
        last = [None]

        def agrees(status):
            current, previous = value(status), last[0]
            last[0] = current
            return current == previous

        return self.ping(agrees, timeout)


def fuzz():
    from engine_roundtrip import start_engine

    config = Config()
    recording = Recording(data.recording("13_30"), MarkerOptions())
    bus = lcm.LCM(URL)
    listener = Listener(bus)
    engine, _ = start_engine(recording, config)
    rng = random.Random(1)
    good = primctl_msgs.joint_frame_t()
    good.num_joints, good.names, good.positions = 3, ["a", "b", "c"], [0.0, 1.0, 2.0]  # a foreign body
    valid = good.encode()
    packets = 0
    for i in range(3000):
        choice = i % 5
        if choice == 0:
            payload = bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 300)))
        elif choice == 1:
            payload = valid[: rng.randrange(0, len(valid))]                      # truncated
        elif choice == 2:
            payload = bytes([valid[0] ^ 0xFF]) + valid[1:]                       # wrong fingerprint
        elif choice == 3:
            payload = bytearray(valid)
            payload[rng.randrange(8, len(payload))] ^= 0xFF                       # a flipped byte
            payload = bytes(payload)
        else:
            payload = valid                                                       # well formed, wrong width
        for channel in (PREFIX + bus_names.JOINTS_IN, PREFIX + bus_names.COMMAND):
            bus.publish(channel, payload)
            packets += 1
        if i % 10 == 9:
            # Flow control: the engine has taken the batch before the next, so the kernel's socket buffer never
            # overflows whatever else the machine is doing.
            listener.settle(counted)
    alive_after_fuzz = engine.alive()
    # Then a real stream: learning still works.
    replay(bus, recording, speed=0, angle_scale=config.input.angle_scale, limit=1200)
    time.sleep(1.5)
    bus.publish(PREFIX + bus_names.COMMAND, command_message(bus_names.SHUTDOWN))
    code = engine.stop(timeout=30)
    listener.stop()
    last = listener.statuses[-1]
    print(json.dumps({"alive_after_fuzz": alive_after_fuzz, "exit": code, "packets": packets,
                      "dropped": counted(last), "frames": last.frames, "segments": last.segments}))


def hostile():
    """Issue 10's reproducers against a live engine, in batches it is given time to take (so that no packet is
    lost on the way and the counts can be checked exactly): a COMMAND whose string length is 0x80000000, a
    joint frame claiming 50,000,000 joints, a name of length 0, frames of 1e300 and inf, a frame of NaN (an
    invalid frame, learned around), a frame numbered 2^63 - 1 and a second replay whose numbering restarts at 0.
    The engine must stay up, count every input packet once and learn from both replays."""
    from engine_roundtrip import start_engine

    config = Config()
    recording = Recording(data.recording("13_30"), MarkerOptions())
    capture = Capture()
    replay(capture, recording, speed=0, angle_scale=config.input.angle_scale, limit=1200)
    real = [d for _, d in capture.packets]
    bus = lcm.LCM(URL)
    listener = Listener(bus)
    engine, _ = start_engine(recording, config)
    sent = {"input": 0, "commands": 0}

    def frame(payload, number=None, values=None):
        m = primctl_msgs.joint_frame_t.decode(payload)
        if number is not None:
            m.frame = number
        if values is not None:
            m.positions = [values] * m.num_joints
        return m.encode()

    def send(channel, payloads):
        for p in payloads:
            bus.publish(channel, p)
            sent["input" if channel == PREFIX + bus_names.JOINTS_IN else "commands"] += 1

    def settle():
        sent["commands"] += listener.ping(lambda st: input_outcomes(st) == sent["input"])

    fingerprint = primctl_msgs.command_t._get_packed_fingerprint()
    send(PREFIX + bus_names.COMMAND, [fingerprint + struct.pack(">qqI", 0, 0, 0x80000000) + b"ab",
                             command_message(bus_names.RESEND, "not a number"), command_message("no such command")])
    joint_fingerprint = primctl_msgs.joint_frame_t._get_packed_fingerprint()
    zero_name = bytearray(real[0])
    zero_name[8 + 8 + 8 + 8 + 4: 8 + 8 + 8 + 8 + 8] = struct.pack(">i", 0)  # the first name's length
    send(PREFIX + bus_names.JOINTS_IN, [joint_fingerprint + struct.pack(">qqqi", 0, 0, 0, 50_000_000) + b"\x00" * 16,
                               bytes(zero_name)])
    settle()
    send(PREFIX + bus_names.JOINTS_IN, [frame(real[i], values=1e300) for i in range(20)])
    send(PREFIX + bus_names.JOINTS_IN, [frame(real[i], values=float("inf")) for i in range(20, 25)])
    settle()
    alive_after_hostile = engine.alive()
    send(PREFIX + bus_names.JOINTS_IN, [frame(real[25], values=float("nan"))])  # the stream's first frame: invalid
    for start in range(26, len(real), 20):
        send(PREFIX + bus_names.JOINTS_IN, real[start:start + 20])
        settle()
    # The largest int64 is no frame number (a segment ends one past its last frame): refused; the one before it
    # is a new stream.
    send(PREFIX + bus_names.JOINTS_IN, [frame(real[0], number=2**63 - 1), frame(real[0], number=2**63 - 2)])
    for start in range(0, len(real), 20):  # a second replay: numbering restarts at 0
        send(PREFIX + bus_names.JOINTS_IN, real[start:start + 20])
        settle()
    time.sleep(0.5)
    bus.publish(PREFIX + bus_names.COMMAND, command_message(bus_names.SHUTDOWN))
    sent["commands"] += 1
    code = engine.stop(timeout=30)
    listener.stop()
    last = listener.statuses[-1]
    print(json.dumps({"alive_after_hostile": alive_after_hostile, "exit": code, "stderr": engine.stderr_text(),
                      "sent_input": sent["input"], "sent_commands": sent["commands"],
                      "outcomes": input_outcomes(last), "frames": last.frames, "dropped": last.dropped_messages,
                      "rejected": last.rejected_frames, "foreign": last.foreign_messages,
                      "out_of_order": last.out_of_order, "handler_errors": last.handler_errors,
                      "missing": last.missing_frames, "restarts": last.stream_restarts,
                      "invalid": last.invalid_frames, "commands": last.command_messages,
                      "refused_commands": last.refused_commands, "segments": last.segments,
                      "state": last.state}))


def orphan():
    """primd started by a parent process that is killed -9: with exit_with_parent it stops by itself (the
    controller may die without a word), without it it runs on."""
    from primctl.live.engine_config import engine_config_text, primd_executable
    from primctl.live.controller import engine_settings

    recording = Recording(data.recording("13_30"), MarkerOptions())
    settings, kind, body = engine_settings(recording, Config())
    result = {}
    for exit_with_parent in (True, False):
        with tempfile.NamedTemporaryFile("w", suffix=".conf", delete=False) as handle:
            handle.write(engine_config_text(settings, kind, URL, body=body)
                         + f"exit_with_parent = {'true' if exit_with_parent else 'false'}\n")
        # The parent starts primd from a thread that ends at once (what PR_SET_PDEATHSIG would mistake for
        # the parent's death), then waits.
        parent_code = ("import subprocess, sys, threading, time\n"
                       "t = threading.Thread(target=lambda: print(subprocess.Popen(sys.argv[1:], "
                       "stderr=subprocess.DEVNULL).pid, flush=True))\n"
                       "t.start(); t.join(); time.sleep(60)\n")
        parent = subprocess.Popen([sys.executable, "-c", parent_code, primd_executable(), handle.name],
                                  stdout=subprocess.PIPE, text=True)
        pid = int(parent.stdout.readline())
        time.sleep(1.0)
        alive_before = running(pid)
        parent.kill()
        parent.wait()
        killed = time.monotonic()
        while running(pid) and time.monotonic() - killed < 5:
            time.sleep(0.05)
        gone_after = time.monotonic() - killed if not running(pid) else None
        if running(pid):
            os.kill(pid, signal.SIGTERM)
        result["with" if exit_with_parent else "without"] = {"alive_before": alive_before, "gone_after": gone_after}
    print(json.dumps(result))


def running(pid) -> bool:
    """Whether the process runs (a zombie nobody has reaped yet has ended)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def kill(kb):
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", str(data.recording("86_09")),
               "--speed", "3", "--url", URL, "--kb", kb, "--quiet"]
    controller = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    from kb_poll import wait_for_count

    primitives = wait_for_count(kb, "SELECT COUNT(*) FROM nodes WHERE id > 0", 2, lambda: controller.poll() is None,
                                every=0.2)
    # Only this controller's engine: other tests may run engines of their own at the same time.
    engines = subprocess.run(["pgrep", "-P", str(controller.pid), "primd"], capture_output=True, text=True).stdout.split()
    for pid in engines:
        os.kill(int(pid), signal.SIGKILL)
    time.sleep(0.5)
    controller.send_signal(signal.SIGKILL)
    controller.wait()
    print(json.dumps({"committed_primitives": primitives, "killed": len(engines)}))


def lose(kb):
    """The bus loses state messages (fault injected in the controller's receiving end, the only place a test can
    choose which ones): the session must ask for them again and save everything."""
    from primctl.kb.store import open_knowledge_base
    from primctl.live import controller

    lost = []

    class LossyPersistence(controller.Persistence):
        def state(self, m):
            if m.sequence % 3 == 0 and m.sequence not in lost:
                lost.append(m.sequence)
                return None
            return super().state(m)

    controller.Persistence = LossyPersistence
    summary = controller.run_session(URL, Config(), recording=Recording(data.recording("86_09"), MarkerOptions()),
                                     speed=4, console=controller.Console(quiet=True), kb_path=kb)
    handle = open_knowledge_base(kb)
    restored = handle.restore()
    print(json.dumps({"lost": lost, "segments": summary.segments, "saved_segments": summary.saved_segments,
                      "next_segment": restored.next_segment, "nodes": len(restored.tree.nodes),
                      "rows": len(handle.segment_rows()), "exit": summary.engine_exit}))


def lose_segments(kb):
    """The bus loses segment events (dropped at the controller's receiving end): segments 3 and 4, and the last one,
    which ends with the stream (no later event shows that hole). The session must say so, and count them."""
    import io

    from primctl.kb.store import open_knowledge_base
    from primctl.live import controller

    recording = Recording(data.recording("86_09"), MarkerOptions())
    dropped = []
    receiver = controller.Session._receiver

    def lossy(self, kind, handlers):
        receive = receiver(self, kind, handlers)
        if kind is not primctl_msgs.segment_event_t:
            return receive

        def maybe(channel, payload):
            m = kind.decode(payload)
            if m.session == self.session_id and (m.segment in (3, 4) or m.end_frame >= recording.frames):
                dropped.append(m.segment)
                return
            receive(channel, payload)
        return maybe

    controller.Session._receiver = lossy
    console = io.StringIO()
    summary = controller.run_session(URL, Config(), recording=recording, speed=4, console=controller.Console(console),
                                     kb_path=kb)
    handle = open_knowledge_base(kb)
    print(json.dumps({"dropped": dropped, "lost": summary.lost_segments, "segments": summary.segments,
                      "next_segment": handle.restore().next_segment, "rows": len(handle.segment_rows()),
                      "warnings": [line for line in console.getvalue().splitlines() if line.startswith("warning")],
                      "report": controller.session_report(summary, kb), "exit": summary.engine_exit}))


def lose_formed(kb, reference):
    """The bus loses the first two "new primitive" events (dropped at the controller's receiving end); the same
    recording is learned into `reference` without loss. Prints each knowledge base's segments' groups."""
    import io

    from primctl.kb.store import open_knowledge_base
    from primctl.live import controller

    recording = Recording(data.recording("86_09"), MarkerOptions())
    dropped = []
    receiver = controller.Session._receiver

    def lossy(self, kind, handlers):
        receive = receiver(self, kind, handlers)
        if kind is not primctl_msgs.primitive_event_t or self.kb_path != kb:
            return receive

        def maybe(channel, payload):
            m = kind.decode(payload)
            if m.session == self.session_id and m.kind == kind.FORMED and len(dropped) < 2:
                dropped.append(m.node)
                return
            receive(channel, payload)
        return maybe

    controller.Session._receiver = lossy
    groups, warnings = {}, []
    for path in (kb, reference):
        console = io.StringIO()
        controller.run_session(URL, Config(), recording=recording, speed=4, console=controller.Console(console),
                               kb_path=path)
        warnings += [line for line in console.getvalue().splitlines() if line.startswith("warning")]
        handle = open_knowledge_base(path)
        groups[path] = [(r["number"], r["final_node"]) for r in handle.segment_rows()]
        handle.close()
    print(json.dumps({"dropped": dropped, "warnings": warnings, "groups": groups[kb],
                      "reference": groups[reference]}))


def continue_(kb):
    """A session continuing a knowledge base: its engine's deltas must build on the state it was started from,
    not send it all again (a large message is easily lost on a busy machine)."""
    from primctl import _core
    from primctl.kb.store import open_knowledge_base
    from primctl.live import controller

    quiet = controller.Console(quiet=True)
    controller.run_session(URL, Config(), recording=Recording(data.recording("13_30"), MarkerOptions()), speed=6,
                           console=quiet, kb_path=kb)
    handle = open_knowledge_base(kb)
    before = handle.restore()
    start = len(_core.write_snapshot(before.tree, before.graph, before.last_primitive, before.next_segment))
    handle.close()
    sizes = []

    class Measuring(controller.Persistence):
        def state(self, m):
            sizes.append((m.sequence, m.full, len(m.data)))
            return super().state(m)

    controller.Persistence = Measuring
    summary = controller.run_session(URL, Config(), recording=Recording(data.recording("86_09"), MarkerOptions()),
                                     speed=6, console=quiet, kb_path=kb)
    handle = open_knowledge_base(kb)
    after = handle.restore()
    print(json.dumps({"start_state_bytes": start, "states": sizes, "before": before.next_segment,
                      "after": after.next_segment, "segments": summary.segments, "rows": len(handle.segment_rows()),
                      "exit": summary.engine_exit}))


if __name__ == "__main__":
    {"fuzz": lambda: fuzz(), "hostile": lambda: hostile(), "orphan": lambda: orphan(), "kill": lambda: kill(sys.argv[2]), "lose": lambda: lose(sys.argv[2]),
     "lose-segments": lambda: lose_segments(sys.argv[2]),
     "lose-formed": lambda: lose_formed(sys.argv[2], sys.argv[3]),
     "continue": lambda: continue_(sys.argv[2])}[sys.argv[1]]()
