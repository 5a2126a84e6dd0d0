"""The live engine on a robot (cpp/primd/engine_node.cpp with primctl/engine/robot_tracker.hpp; python/primctl/
live/controller.py, replay.py; view/live.py): primd started for real in a private network namespace with
`--robot`, retargeting every frame in the engine and learning in the robot's joint space, its knowledge base a
robot knowledge base like `learn --robot`'s; `replay --robot` for a listening engine; the live view's robot."""

import io
import json
import shlex
import os
import shutil
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from conftest import listen_and_replay, run_primctl, start_with_a_page
from primctl import data
from primctl.live.netns import TEST_URL, in_namespace

ROBOT = "g1"  # the lightest of the four: the engine's tests run it at several hundred frames a second
TAKE = "13_30"


def _needs_namespace():
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")


def _segments(kb_path):
    from primctl.kb.store import open_knowledge_base

    kb = open_knowledge_base(kb_path)
    try:
        return [(r["start"], r["end"]) for r in kb.segment_rows()], kb.meta("channels"), kb.meta("robot")
    finally:
        kb.close()


@pytest.fixture(scope="module")
def offline_kb(tmp_path_factory):
    """`learn --robot` of the take: what the live engine must match."""
    kb = tmp_path_factory.mktemp("offline") / "offline.sqlite"
    run_primctl("learn", data.recording(TAKE), "--robot", ROBOT, "--kb", kb)
    return kb


def _check_robot_kb(kb, offline_kb, tmp_path):
    from primctl.kb.generation import robot_of
    from primctl.kinematics.robots import load_robot
    from primctl.pipeline.retarget import learned_channels

    g1 = load_robot(ROBOT)
    live, channels, robot = _segments(kb)
    offline, offline_channels, _ = _segments(offline_kb)
    assert robot == {"name": g1.name, "spec": ROBOT} and robot_of(kb).joint_names == g1.joint_names
    assert channels == offline_channels == learned_channels(g1)
    # The engine retargets each frame with the same core Retargeter and settings as `learn --robot`: the same
    # robot trajectory, so the same segments.
    assert live == offline, (live, offline)
    # Its primitives generate the robot's trajectories, by URDF joint, within position and velocity limits.
    out = tmp_path / "p.json"
    run_primctl("generate", "--kb", kb, "--primitive", 1, "-o", out)
    document = json.loads(out.read_text())
    q = np.asarray(document["joints"])
    assert document["joint_names"] == g1.joint_names and len(q) > 10 and np.ptp(q, axis=0).max() > 0.05
    assert np.all(q >= g1.lower_limits - 1e-6) and np.all(q <= g1.upper_limits + 1e-6)
    steps = np.abs(np.diff(q, axis=0))
    assert np.all(steps <= g1.velocity_limits / document["frame_rate"] * (1 + 1e-4) + 2e-6)


def test_start_on_a_robot_retargets_in_the_engine_and_learns_what_learn_robot_learns(offline_kb, tmp_path):
    _needs_namespace()
    kb = tmp_path / "live.sqlite"
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", data.recording(TAKE), "--robot", ROBOT,
               "--speed", "4", "--url", TEST_URL, "--kb", kb, "--no-view"]
    result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    out = result.stdout
    assert f"retargeted to {ROBOT} in the engine" in out and f"[engine] on {ROBOT} " in out
    assert f"on robot {ROBOT}" in out  # primd's own closing line
    summary = [line for line in out.splitlines() if line.startswith("session:")][0]
    assert "2465 frames sent, 2465 processed (0 lost" in summary and "engine exit 0" in summary
    _check_robot_kb(kb, offline_kb, tmp_path)


def test_replay_on_a_robot_feeds_a_listening_engine_the_human_body(offline_kb, tmp_path):
    _needs_namespace()
    take = data.recording(TAKE)
    result = listen_and_replay(tmp_path, ["--robot", ROBOT, "--joints-like", take, "--url", f"'{TEST_URL}'", "--kb",
                                          "live.sqlite", "--no-view"],
                               [take, "--robot", ROBOT, "--url", f"'{TEST_URL}'", "--speed", 4])
    assert result.returncode == 0, result.stdout + result.stderr
    assert "the human body's configurations" in result.stderr and "listener exit 0" in result.stdout
    summary = [line for line in result.stdout.splitlines() if line.startswith("session:")][0]
    assert "2465 processed (0 lost" in summary, result.stdout
    _check_robot_kb(tmp_path / "live.sqlite", offline_kb, tmp_path)


def test_start_on_a_robot_from_a_recording_of_a_robot_session_learns_what_learn_robot_learns(offline_kb, tmp_path):
    # A session on a robot records its input as the human body's configurations (by URDF joint, with the base
    # pose). `start --source that.lcmlog --robot g1` refused it as "a recording's channels, not the human body's
    # pose", and the bus recording of a file's own channels must still be refused, before any engine starts.
    _needs_namespace()
    import lcm

    from primctl.live.replay import replay
    from primctl.pipeline.retarget import human_motion
    from primctl.sources import open_source

    class ToLog:  # a bus that writes what is published into an LCM log, stamped as if sent at 120 Hz
        def __init__(self, path):
            self.log, self.sent = lcm.EventLog(str(path), "w", overwrite=True), 0

        def publish(self, channel, data):
            self.log.write_event(int(1e6 + self.sent * 1e6 / 120), channel, data)
            self.sent += 1

    recording = open_source(data.recording(TAKE))
    session_log, own_channels = ToLog(tmp_path / "session.lcmlog"), ToLog(tmp_path / "channels.lcmlog")
    replay(session_log, recording, speed=1e9, human=human_motion(recording))
    replay(own_channels, recording, speed=1e9, angle_scale=np.pi / 180)
    session_log.log.close(), own_channels.log.close()

    kb = tmp_path / "replayed.sqlite"
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", tmp_path / "session.lcmlog", "--robot",
               ROBOT, "--speed", "4", "--url", TEST_URL, "--kb", kb, "--no-view"]
    result = subprocess.run(in_namespace([str(c) for c in command]), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = [line for line in result.stdout.splitlines() if line.startswith("session:")][0]
    assert "2465 frames sent, 2465 processed (0 lost" in summary, result.stdout
    _check_robot_kb(kb, offline_kb, tmp_path)

    command[command.index("--source") + 1] = tmp_path / "channels.lcmlog"
    refused = subprocess.run(in_namespace([str(c) for c in command]), capture_output=True, text=True, timeout=300)
    assert refused.returncode == 3, refused.stdout + refused.stderr
    assert "channels.lcmlog" in refused.stderr and "the human body's configurations" in refused.stderr


def test_an_engine_on_a_robot_refuses_a_joint_frame_without_the_base_pose_and_goes_on(tmp_path):
    _needs_namespace()
    # A source's own joint channels (replay without --robot) are not the human body's pose: each frame is
    # rejected, counted, and said.
    take = data.recording(TAKE)
    result = listen_and_replay(tmp_path, ["--robot", ROBOT, "--joints-like", take, "--url", f"'{TEST_URL}'",
                                          "--no-view"], [take, "--url", f"'{TEST_URL}'", "--speed", 0])
    assert result.returncode == 0, result.stdout + result.stderr
    summary = [line for line in result.stdout.splitlines() if line.startswith("session:")][0]
    assert "0 processed" in summary and "2465 rejected" in summary, result.stdout
    assert "human body model has" in result.stdout  # the anomaly names the layout it expected


def test_start_on_a_robot_from_markers_solves_ik_then_retargets_in_the_engine(tmp_path):
    _needs_namespace()
    kb = tmp_path / "markers.sqlite"
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", data.recording(TAKE), "--virtual-markers",
               "--robot", ROBOT, "--speed", "4", "--url", TEST_URL, "--kb", kb, "--no-view", "--quiet"]
    result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    segments, channels, robot = _segments(kb)
    from primctl.kinematics.robots import load_robot
    from primctl.pipeline.retarget import learned_channels

    assert robot["spec"] == ROBOT and channels == learned_channels(load_robot(ROBOT))
    assert len(segments) > 5 and segments[0][0] == 0 and segments[-1][1] == 2465


def test_live_view_draws_the_robot_and_serves_its_link_frames(offline_kb):
    from PIL import Image

    import primctl_msgs
    from primctl import _core
    from primctl.kb.store import open_knowledge_base
    from primctl.kinematics.retargeting import quaternions
    from primctl.kinematics.robots import load_robot
    from primctl.pipeline.retarget import retarget_recording
    from primctl.config import Config
    from primctl.sources import MarkerOptions, Recording
    from primctl.kinematics.body import default_body
    from primctl.view.live import LiveView

    g1 = load_robot(ROBOT)
    motion = retarget_recording(Recording(data.recording(TAKE), MarkerOptions()), g1, Config())
    t = 400
    m = primctl_msgs.joint_frame_t()
    m.frame, m.num_joints, m.names = t, len(g1.joint_names), g1.joint_names
    m.positions, m.base_valid = list(motion.joints[t]), True
    m.base_position = list(motion.base_positions[t])
    m.base_orientation = list(quaternions(motion.base_rotations[t:t + 1])[0])
    view = LiveView(default_body(), port=0, robot=g1)
    try:
        with pytest.raises(urllib.error.HTTPError, match="404"):
            urllib.request.urlopen(view.url + "robot.json", timeout=5)
        view.joint_frame(m.encode())
        pose = json.loads(urllib.request.urlopen(view.url + "robot.json", timeout=60).read())  # drawn when asked
        expected, _ = _core.forward_kinematics(g1.model, motion.base_positions[t:t + 1],
                                               motion.base_rotations[t:t + 1], motion.joints[t:t + 1])
        assert pose["robot"] == g1.name and pose["frame"] == t and pose["links"] == list(g1.model.link_names)
        assert np.allclose(pose["positions"], expected[0, :, :3, 3], atol=1e-4)
        assert np.allclose(pose["rotations"], expected[0, :, :3, :3], atol=1e-4)
        assert pose["parents"][0] == -1 and all(0 <= p < k for k, p in enumerate(pose["parents"]) if k)
        # The feet of the retargeted pose stand on the floor (z up).
        sole = g1.lowest_sole(expected)[0]
        assert abs(sole) < 0.02
        picture = np.asarray(Image.open(io.BytesIO(urllib.request.urlopen(view.url + "skeleton.jpg").read())))
        assert picture.shape == (360, 480, 3)
        assert (picture.std(axis=2) > 3).sum() > 2000 or (np.abs(np.diff(picture.astype(int), axis=0)).sum() > 1e5)
        # A primitive of the robot knowledge base plays back on the robot.
        kb = open_knowledge_base(offline_kb)
        restored, channels, rate = kb.restore(), kb.meta("channels"), float(kb.meta("processing_rate"))
        kb.close()
        view.configure(channels, rate)
        view.start_from(restored)
        gif = Image.open(io.BytesIO(urllib.request.urlopen(view.url + "primitive/1.gif", timeout=120).read()))
        assert gif.format == "GIF" and gif.n_frames > 10
    finally:
        view.close()


def test_replay_robot_refuses_a_bus_recording_before_opening_the_bus(tmp_path):
    log = tmp_path / "session.mcap"
    log.write_bytes(b"\x89MCAP0\r\n")  # named as a bus recording: refused by its name, before it is read
    result = run_primctl("replay", log, "--robot", ROBOT, check=False)
    assert result.returncode == 2 and "is a recording of the bus, replayed as it was recorded" in result.stderr


def test_start_on_a_robot_shows_the_live_view_the_robot_poses_it_publishes(tmp_path):
    _needs_namespace()
    # A page open on the live view (it draws only while one is open).
    result = start_with_a_page(tmp_path, ["--source", data.recording(TAKE), "--robot", ROBOT, "--speed", "2", "--url",
                                          TEST_URL, "--quiet"])
    assert result.returncode == 0, result.stdout + result.stderr
    drew = [line for line in result.stdout.splitlines() if line.startswith("live view: drew")]
    assert drew, result.stdout
    # The poses the engine published on ROBOT reached the view (which drops what it has no time to draw; the
    # controller's listener may miss a few on a busy machine), and it drew some on the robot's meshes for the page.
    drawn, received = (int(v) for v in drew[0].split("drew ")[1].split(" poses")[0].split(" of "))
    assert received >= 0.95 * 2465 and drawn >= 1, drew[0]
