"""Runs inside a private network namespace: a real `primctl start` session (controller + primd) against a
hostile or crowded bus, and deaths of either process.
  session_faults.py junk KB          junk, truncated and forged messages on every channel during a session
  session_faults.py two KB1 KB2      two sessions at once on one bus, each with its own knowledge base
  session_faults.py engine-dies      kill -9 of primd under `start --source lcm`: the controller must notice
  session_faults.py controller-dies  kill -9 of the controller: its primd must not be left running
  session_faults.py full-disk DIR    the knowledge base's disk fills up in the middle of a session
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
from primctl.knowledge import open_knowledge_base
from primctl.live.netns import TEST_URL as URL
from primctl.live.replay import command_message

CHANNELS = ("STATUS", "SEGMENT", "STATE", "PRIMITIVE", "TRANSITION", "COMMAND", "JOINTS_IN", "MARKERS", "JOINTS")


def start_command(*args):
    return [sys.executable, "-m", "primctl.cli", "start", "--url", URL, "--no-view", *map(str, args)]


def forged_messages(rng):
    """Well-formed messages of every type, of no session the test's controller runs (random ids)."""
    session = rng.getrandbits(62) | 2
    status = primctl_msgs.engine_status_t()
    status.session, status.state, status.frames = session, "finished", 10 ** 9
    segment = primctl_msgs.segment_event_t()
    segment.session, segment.segment, segment.node, segment.learned = session, 999_999, 7, True
    state = primctl_msgs.state_t()
    state.session, state.sequence, state.full = session, 1, True
    state.data = b"\x00" * 64
    state.size = len(state.data)
    primitive = primctl_msgs.primitive_event_t()
    primitive.session, primitive.kind, primitive.node = session, primitive.FORMED, 99
    return {"STATUS": status.encode(), "SEGMENT": segment.encode(), "STATE": state.encode(),
            "PRIMITIVE": primitive.encode(), "COMMAND": command_message("shutdown", session=session)}


def hostile_bus(stop, counts):
    """Publishes junk, truncations and forged messages on every channel until stop is set."""
    bus = lcm.LCM(URL)
    rng = random.Random(7)
    forged = forged_messages(rng)
    while not stop.is_set():
        for name in CHANNELS:
            channel = "PRIMCTL_" + name
            valid = forged.get(name, forged["STATUS"])
            for payload in (b"junk", valid[: rng.randrange(1, len(valid))], forged.get(name),
                            bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 200)))):
                if payload is not None:
                    bus.publish(channel, payload)
                    counts[name] = counts.get(name, 0) + 1
        time.sleep(0.02)


def kb_contents(path):
    handle = open_knowledge_base(path)
    restored = handle.restore()
    rows = handle.segment_rows()
    sessions = handle.sessions()
    handle.close()
    return {"rows": len(rows), "sources": sorted({r["source"] for r in rows}),
            "numbers_unique": len({r["number"] for r in rows}) == len(rows),
            "next_segment": restored.next_segment if restored else 0,
            "nodes": len(restored.tree.nodes) if restored else 0,
            "finished": [s["finished"] is not None for s in sessions]}


def last_json(stdout):
    lines = [line for line in stdout.splitlines() if line.startswith("session:")]
    return lines[-1] if lines else ""


def junk(kb):
    stop, counts = threading.Event(), {}
    noise = threading.Thread(target=hostile_bus, args=(stop, counts), daemon=True)
    noise.start()
    result = subprocess.run(start_command("--source", data.recording("13_30"), "--speed", "4", "--kb", kb),
                            capture_output=True, text=True, timeout=180)
    stop.set()
    noise.join()
    print(json.dumps({"exit": result.returncode, "session": last_json(result.stdout), "stderr": result.stderr[-2000:],
                      "published": counts, "kb": kb_contents(kb)}))


def two(kb1, kb2):
    runs = [subprocess.Popen(start_command("--source", data.recording(name), "--speed", "4", "--kb", kb),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for name, kb in (("13_30", kb1), ("86_09", kb2))]
    outputs = [run.communicate(timeout=240) for run in runs]
    print(json.dumps({"exits": [run.returncode for run in runs], "sessions": [last_json(o[0]) for o in outputs],
                      "stderr": [o[1][-1500:] for o in outputs], "kb": [kb_contents(kb1), kb_contents(kb2)]}))


def engine_children(pid):
    found = subprocess.run(["pgrep", "-P", str(pid), "primd"], capture_output=True, text=True).stdout.split()
    return [int(p) for p in found]


def wait_for_engine(controller, timeout=20.0):
    deadline = time.time() + timeout
    while time.time() < deadline and controller.poll() is None:
        engines = engine_children(controller.pid)
        if engines:
            return engines[0]
        time.sleep(0.05)
    return None


def engine_dies():
    controller = subprocess.Popen(start_command("--source", "lcm"), stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
    engine = wait_for_engine(controller)
    time.sleep(1.0)  # up and listening
    os.kill(engine, signal.SIGKILL)
    killed = time.monotonic()
    try:
        out, err = controller.communicate(timeout=30)
        noticed = time.monotonic() - killed
    except subprocess.TimeoutExpired:
        controller.kill()
        out, err = controller.communicate()
        noticed = None
    print(json.dumps({"exit": controller.returncode, "noticed_after_s": noticed, "stdout": out[-1500:],
                      "stderr": err[-1500:]}))


def controller_dies():
    controller = subprocess.Popen(start_command("--source", "lcm"), stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
    engine = wait_for_engine(controller)
    time.sleep(1.0)
    controller.send_signal(signal.SIGKILL)
    controller.wait()
    killed = time.monotonic()
    gone_after = None
    while time.monotonic() - killed < 10:
        try:
            os.kill(engine, 0)
        except ProcessLookupError:
            gone_after = time.monotonic() - killed
            break
        # An orphan is adopted by the namespace's init (or this process, if it is the subreaper): reap it.
        try:
            os.waitpid(engine, os.WNOHANG)
        except ChildProcessError:
            pass
        time.sleep(0.05)
    if gone_after is None:
        os.kill(engine, signal.SIGKILL)
    print(json.dumps({"engine_found": engine is not None, "engine_gone_after_s": gone_after}))


def full_disk(folder):
    """The knowledge base on a tmpfs too small for a session's segments (a private mount namespace, so the
    tmpfs is this run's alone); the session must stop saying what was saved, and the file must stay usable."""
    disk = os.path.join(folder, "disk")
    os.makedirs(disk, exist_ok=True)
    kb = os.path.join(disk, "kb.sqlite")
    script = (f"mount -t tmpfs -o size=400k primctl-full {disk} && "
              f"{' '.join(start_command('--source', data.recording('86_09'), '--speed', '6', '--kb', kb))} "
              f"> {folder}/out.txt 2> {folder}/err.txt; echo $? > {folder}/exit.txt; "
              f"{sys.executable} {__file__} inspect {kb} {folder}")
    result = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, timeout=240)
    print(result.stdout.strip().splitlines()[-1] if result.stdout.strip() else json.dumps({"error": result.stderr}))


def inspect(kb, folder):
    read = lambda name: open(os.path.join(folder, name)).read()
    try:
        contents = kb_contents(kb)
    except Exception as error:  # the test reports it: a knowledge base the full disk damaged
        contents = {"error": f"{type(error).__name__}: {error}"}
    print(json.dumps({"exit": int(read("exit.txt")), "stdout": read("out.txt")[-2000:],
                      "stderr": read("err.txt")[-2000:], "kb": contents}))


if __name__ == "__main__":
    {"junk": lambda: junk(sys.argv[2]), "two": lambda: two(sys.argv[2], sys.argv[3]),
     "engine-dies": engine_dies, "controller-dies": controller_dies,
     "full-disk": lambda: full_disk(sys.argv[2]), "inspect": lambda: inspect(sys.argv[2], sys.argv[3])}[sys.argv[1]]()
