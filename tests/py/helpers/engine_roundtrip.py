"""Runs inside a private network namespace (see test_engine.py): starts the real primd on UDP multicast,
replays a real recording into it as joint frames or virtual markers, collects what it publishes, shuts it
down, and prints a JSON summary."""

import json
import subprocess
import sys
import tempfile
import threading
import time

import lcm
import numpy as np

import primctl_msgs
from primctl import data
from primctl.config import Config
from primctl.engine_config import engine_config_text, primd_executable
from primctl.learning import learner_settings
from primctl.mocap import read_amc

URL = "udpm://239.255.76.67:7667?ttl=0"


def main():
    kind, recording, frames_to_send = sys.argv[1], sys.argv[2], int(sys.argv[3])
    motion = read_amc(data.recording(recording))
    config = Config()
    body = None
    if kind == "markers":
        from primctl.kinematics.body import default_body, motion_configurations
        from primctl.kinematics.virtual import Imperfections, virtual_markers
        from primctl.mocap import read_asf
        from primctl.segmentation import ik_channel_names, settings_for_channels
        body = default_body()
        stream = virtual_markers(body, motion_configurations(motion, body, read_asf(data.CMU / "86.asf")),
                                 motion.frame_rate, Imperfections(noise_mm=1.0, seed=1))
        segmentation = settings_for_channels(ik_channel_names(body.joint_names), motion.frame_rate, config, 1.0, "")
        settings = learner_settings(None, config, segmentation)
    else:
        settings = learner_settings(motion, config)
    with tempfile.NamedTemporaryFile("w", suffix=".conf", delete=False) as handle:
        handle.write(engine_config_text(settings, kind, URL, body=body))
        config_path = handle.name

    received = {"segment": [], "primitive": [], "transition": [], "status": [], "joints": 0}
    bus = lcm.LCM(URL)
    bus.subscribe("PRIMCTL_SEGMENT", lambda c, d: received["segment"].append(
        {"start": (m := primctl_msgs.segment_event_t.decode(d)).start_frame, "end": m.end_frame, "node": m.node}))
    bus.subscribe("PRIMCTL_PRIMITIVE", lambda c, d: received["primitive"].append(
        primctl_msgs.primitive_event_t.decode(d).kind))
    bus.subscribe("PRIMCTL_TRANSITION", lambda c, d: received["transition"].append(1))
    bus.subscribe("PRIMCTL_STATUS", lambda c, d: received["status"].append(
        {"state": (s := primctl_msgs.engine_status_t.decode(d)).state, "frames": s.frames,
         "dropped": s.dropped_messages, "segments": s.segments, "missing": s.missing_frames}))
    bus.subscribe("PRIMCTL_JOINTS", lambda c, d: received.__setitem__("joints", received["joints"] + 1))
    running = True

    def listen():
        while running:
            bus.handle_timeout(50)

    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    engine = subprocess.Popen([primd_executable(), config_path], stderr=subprocess.PIPE, text=True)
    time.sleep(0.5)
    # Junk first: the engine must drop it, count it, and keep running.
    for junk in (b"", b"\x00" * 7, b"not an lcm message at all", bytes(range(256))):
        bus.publish("PRIMCTL_JOINTS_IN" if kind == "joints" else "PRIMCTL_MARKERS", junk)
    n = min(frames_to_send, len(motion))
    for i in range(n):
        if kind == "joints":
            msg = primctl_msgs.joint_frame_t()
            msg.utime, msg.frame, msg.num_joints = int(i * 1e6 / 120), i, motion.frames.shape[1]
            msg.names = list(motion.channel_names)
            msg.positions = list(motion.frames[i])
            msg.base_valid = False
            bus.publish("PRIMCTL_JOINTS_IN", msg.encode())
        else:
            msg = primctl_msgs.marker_frame_t()
            msg.utime, msg.frame, msg.num_markers = int(i * 1e6 / 120), i, len(body.marker_names)
            msg.names = list(body.marker_names)
            p = stream.positions[i]
            msg.valid = [bool(np.isfinite(row).all()) for row in p]
            msg.positions = [[float(v) for v in np.nan_to_num(row)] for row in p]
            bus.publish("PRIMCTL_MARKERS", msg.encode())
        # Faster than real time but paced: a burst larger than the socket buffer would be lost by the kernel.
        time.sleep(0.0008 if kind == "joints" else 0.0012)
    time.sleep(1.5)
    command = primctl_msgs.command_t()
    command.command = "shutdown"
    bus.publish("PRIMCTL_COMMAND", command.encode())
    code = engine.wait(timeout=30)
    time.sleep(0.3)
    running = False
    listener.join(timeout=2)
    print(json.dumps({"exit": code, "stderr": engine.stderr.read(), "frames": n, **received}))


if __name__ == "__main__":
    main()
