"""Runs inside a private network namespace (see test_engine.py): starts the real primd on UDP multicast with
the settings `primctl start` would give it, replays a real recording into it as joint frames or virtual
markers, collects what it publishes, shuts it down, and prints a JSON summary."""

import json
import sys
import threading
import time

import lcm

import primctl_msgs
from primctl import data
from primctl.config import Config
from primctl.live.engine_config import engine_config_text
from primctl.live.engine_process import EngineProcess
from primctl.sources import MarkerOptions, Recording
from primctl.live import names as bus_names
from primctl.live.names import DEFAULT_PREFIX as PREFIX
from primctl.live.controller import engine_settings
from primctl.live.replay import command_message, replay

URL = "udpm://239.255.76.67:7667?ttl=0"


def start_engine(recording, config):
    """The real primd with the settings `primctl start` would give it, keeping all it writes on stderr."""
    settings, kind, body = engine_settings(recording, config)
    engine = EngineProcess(engine_config_text(settings, kind, URL, body=body), kept_lines=100000)
    time.sleep(0.5)
    return engine, kind


def main():
    kind, name, frames_to_send = sys.argv[1], sys.argv[2], int(sys.argv[3])
    config = Config()
    options = MarkerOptions(virtual=kind == "markers", noise_mm=1.0, seed=1)
    recording = Recording(data.recording(name), options, body=options.body() if options.virtual else None)
    received = {"segment": [], "primitive": [], "transition": [], "status": [], "joints": 0}
    bus = lcm.LCM(URL)
    bus.subscribe(PREFIX + bus_names.SEGMENT, lambda c, d: received["segment"].append(
        {"start": (m := primctl_msgs.segment_event_t.decode(d)).start_frame, "end": m.end_frame, "node": m.node}))
    bus.subscribe(PREFIX + bus_names.PRIMITIVE, lambda c, d: received["primitive"].append(
        primctl_msgs.primitive_event_t.decode(d).kind))
    bus.subscribe(PREFIX + bus_names.TRANSITION, lambda c, d: received["transition"].append(1))
    bus.subscribe(PREFIX + bus_names.STATUS, lambda c, d: received["status"].append(
        {"state": (s := primctl_msgs.engine_status_t.decode(d)).state, "frames": s.frames,
         "dropped": s.dropped_messages, "segments": s.segments, "missing": s.missing_frames}))
    bus.subscribe(PREFIX + bus_names.JOINTS, lambda c, d: received.__setitem__("joints", received["joints"] + 1))
    running = True

    def listen():
        while running:
            bus.handle_timeout(50)

    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    engine, kind = start_engine(recording, config)
    # Junk first: the engine must drop it, count it, and keep running.
    for junk in (b"", b"\x00" * 7, b"not an lcm message at all", bytes(range(256))):
        bus.publish(PREFIX + bus_names.JOINTS_IN if kind == "joints" else PREFIX + bus_names.MARKERS, junk)
    n = replay(bus, recording, speed=0, angle_scale=config.input.angle_scale, limit=frames_to_send)
    time.sleep(1.5)
    bus.publish(PREFIX + bus_names.COMMAND, command_message(bus_names.SHUTDOWN))
    code = engine.stop(timeout=30)
    time.sleep(0.3)
    running = False
    listener.join(timeout=2)
    print(json.dumps({"exit": code, "stderr": engine.stderr_text(), "frames": n, **received}))


if __name__ == "__main__":
    main()
