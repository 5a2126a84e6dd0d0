"""Runs inside a private network namespace: hostile input and kills against the real engine.
  faults.py fuzz          thousands of malformed, truncated, foreign and random packets, then a real stream
  faults.py kill KB       kill -9 of primd in the middle of `primctl start --kb KB`; prints what the KB holds
  faults.py lose KB       a live session that loses every third state message the first time it arrives
  faults.py continue KB   two sessions into KB; sizes of the second one's state messages and of its start state
Prints one JSON line."""

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time

import lcm

import primctl_msgs
from primctl import data
from primctl.config import Config
from primctl.learn_command import MarkerOptions, Recording
from primctl.live.replay import command_message, replay

URL = "udpm://239.255.76.67:7667?ttl=0"


def counted(status) -> int:
    """Input messages the engine did not learn from, whatever the reason."""
    return status.dropped_messages + status.rejected_frames + status.foreign_messages


def fuzz():
    from engine_roundtrip import start_engine

    config = Config()
    recording = Recording(data.recording("13_30"), MarkerOptions())
    bus = lcm.LCM(URL)
    statuses = []
    bus.subscribe("PRIMCTL_STATUS", lambda c, d: statuses.append(primctl_msgs.engine_status_t.decode(d)))
    listening = [True]
    threading.Thread(target=lambda: [bus.handle_timeout(50) for _ in iter(lambda: listening[0], False)],
                     daemon=True).start()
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
        for channel in ("PRIMCTL_JOINTS_IN", "PRIMCTL_COMMAND"):
            bus.publish(channel, payload)
            packets += 1
        if i % 10 == 9:
            # Flow control: wait until the engine has taken the batch, so the kernel's socket buffer never
            # overflows whatever else the machine is doing: ping (it answers with its status) until two answers
            # in a row show the same count (the 1 Hz status alone could come in the middle of a batch).
            previous, deadline = None, time.time() + 5
            while time.time() < deadline:
                seen = len(statuses)
                bus.publish("PRIMCTL_COMMAND", command_message("ping"))
                answer = time.time() + 0.5
                while len(statuses) == seen and time.time() < answer:
                    time.sleep(0.002)
                count = counted(statuses[-1]) if statuses else None
                if count is not None and count == previous:
                    break
                previous = count
    alive_after_fuzz = engine.poll() is None
    # Then a real stream: learning still works.
    replay(bus, recording, speed=0, angle_scale=config.input.angle_scale, limit=1200)
    time.sleep(1.5)
    bus.publish("PRIMCTL_COMMAND", command_message("shutdown"))
    code = engine.wait(timeout=30)
    time.sleep(0.3)
    listening[0] = False
    last = statuses[-1]
    print(json.dumps({"alive_after_fuzz": alive_after_fuzz, "exit": code, "packets": packets,
                      "dropped": counted(last), "frames": last.frames, "segments": last.segments}))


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
    from primctl.knowledge import open_knowledge_base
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


def continue_(kb):
    """A session continuing a knowledge base: its engine's deltas must build on the state it was started from,
    not send it all again (a large message is easily lost on a busy machine)."""
    from primctl import _core
    from primctl.knowledge import open_knowledge_base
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
    {"fuzz": lambda: fuzz(), "kill": lambda: kill(sys.argv[2]), "lose": lambda: lose(sys.argv[2]),
     "continue": lambda: continue_(sys.argv[2])}[sys.argv[1]]()
