"""`primctl record` (commands/bus.py, live/recorder.py) ended by a signal, as the README's `record ... &` is:
a real process on UDP multicast inside a private network namespace, its MCAP file read back with the mcap
library."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

import primctl_msgs

from conftest import run_primctl
from primctl.live.netns import TEST_URL, in_namespace

HELPER = Path(__file__).parent / "helpers" / "record_signal.py"


def record_until_signal(output, signal_name, count, *hole):
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    result = subprocess.run(in_namespace([sys.executable, HELPER, output, signal_name, count, *hole]),
                            capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def summary_counts(path):
    """Messages per topic, from the summary section (which an MCAP cut short has not)."""
    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None, f"{path} has no summary section"
    topics = {channel.id: channel.topic for channel in summary.channels.values()}
    counts = {topics[i]: n for i, n in summary.statistics.channel_message_counts.items()}
    assert sum(counts.values()) == summary.statistics.message_count
    return counts


@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
def test_record_ends_on_a_signal_with_every_message_in_a_complete_mcap(tmp_path, signal_name):
    output = tmp_path / "take.mcap"
    run = record_until_signal(output, signal_name, 200)
    assert run["exit"] == 0, run["stderr"]
    assert "Traceback" not in run["stderr"] and "Error" not in run["stderr"], run["stderr"]
    assert f"wrote {output}: 400 messages on 2 channels" in run["stderr"], run["stderr"]
    # ... and what a reader of the file counts (`mcap info`, the summary's statistics), the body's URDF with them:
    # the line gave the LCM messages alone, fewer than any MCAP tool finds in the file.
    assert "; 401 messages on 3 topics in the file" in run["stderr"], run["stderr"]
    # Each channel once, raw LCM (commands get no Foxglove channel), and the body's URDF; every message read back.
    assert summary_counts(output) == {"PRIMCTL_COMMAND": 200, "SOMEONE_ELSES": 200, "/robot_description": 1}
    with open(output, "rb") as handle:
        sessions = [primctl_msgs.command_t.decode(message.data).session
                    for _, channel, message in make_reader(handle).iter_messages(topics=["PRIMCTL_COMMAND"])]
    assert sessions == list(range(1, 201))
    assert [p.name for p in tmp_path.iterdir()] == ["take.mcap"]  # no temporary file left


def test_record_says_which_segment_events_were_lost_on_the_bus(tmp_path):
    # The engine numbers a session's segments without holes; a recording missing some (lost on the bus before
    # they reached it) said nothing of it.
    output = tmp_path / "holes.mcap"
    run = record_until_signal(output, "SIGINT", 50, 17)
    assert run["exit"] == 0, run["stderr"]
    assert (f"warning: 1 segment event was lost on the bus before it was recorded (the engine numbers them "
            f"without holes): session {2 ** 62 + 1} segment 17") in run["stderr"], run["stderr"]
    assert summary_counts(output)["PRIMCTL_SEGMENT"] == 49


@pytest.mark.parametrize("signal_name", ["SIGINT", "SIGTERM"])
def test_record_on_an_idle_bus_writes_a_valid_mcap_without_messages(tmp_path, signal_name):
    output = tmp_path / "idle.mcap"
    run = record_until_signal(output, signal_name, 0)
    assert run["exit"] == 0, run["stderr"]
    assert f"wrote {output}: 0 messages on 0 channels; 1 message on 1 topic in the file" in run["stderr"], run["stderr"]
    assert summary_counts(output) == {"/robot_description": 1}  # (the body the file's transforms would be of)


def _joint_log(path, channels, session=0):
    """An LCM log of the bundled 13_30's joint frames, each frame on every one of `channels` (as a session of
    that prefix recorded with lcm-logger or primctl record carries them), sent by `session` (0: no session)."""
    import lcm
    import numpy as np

    from primctl import data
    from primctl.live.replay import joint_message
    from primctl.sources import MarkerOptions, Recording

    recording = Recording(data.recording("13_30"), MarkerOptions())
    frames = recording.motion.frames * np.pi / 180
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for i in range(len(frames)):
        utime = int(i * 1e6 / recording.frame_rate)
        for channel in channels:
            log.write_event(utime, channel, joint_message(i, utime, recording.channel_names, frames[i], session))
    log.close()
    return len(frames)


def test_a_bus_recording_of_another_prefix_is_read_for_its_input_frames(tmp_path):
    # A log recorded from a session of prefix LAB_ (docs/live.md: sessions with different prefixes share a bus)
    # was looked for PRIMCTL_ frames only ("no PRIMCTL_MARKERS or PRIMCTL_JOINTS_IN messages to replay"), and one
    # of PRIMCTL_ frames replayed into `start --prefix LAB_` went out on PRIMCTL_JOINTS_IN, which that engine does
    # not listen to: "2465 frames sent, 0 processed", nothing learned, exit status 0.
    import lcm

    from primctl.live.replay import replay_log
    from primctl.mocap import MocapFormatError
    from primctl.sources.logs import LogSource

    lab = tmp_path / "lab.lcmlog"
    frames = _joint_log(lab, ["LAB_JOINTS_IN"])
    for prefix in ("PRIMCTL_", "LAB_"):
        source = LogSource(lab, prefix=prefix)
        assert (source.channel, source.input, source.frames) == ("LAB_JOINTS_IN", "JOINTS_IN", frames)
    two = tmp_path / "two.lcmlog"
    _joint_log(two, ["LAB_JOINTS_IN", "PRIMCTL_JOINTS_IN"])
    assert LogSource(two).channel == "PRIMCTL_JOINTS_IN" and LogSource(two, prefix="LAB_").channel == "LAB_JOINTS_IN"
    with pytest.raises(MocapFormatError, match="two.lcmlog: input frames on LAB_JOINTS_IN, PRIMCTL_JOINTS_IN and none "
                                               r"on OTHER_MARKERS or OTHER_JOINTS_IN: give the prefix .*\(--prefix\)"):
        LogSource(two, prefix="OTHER_")
    # Replayed, the frames go out under the session's prefix.
    bus = lcm.LCM("memq://")
    received = []
    bus.subscribe("OTHER_JOINTS_IN", lambda channel, data: received.append(data))
    sent = replay_log(bus, lab, speed=0, channels={"LAB_JOINTS_IN"}, renamed={"LAB_JOINTS_IN": "OTHER_JOINTS_IN"})
    while bus.handle_timeout(0) > 0:
        pass
    assert sent == frames == len(received)


def test_start_learns_a_recording_of_another_prefix(tmp_path):
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    from primctl.live.netns import TEST_URL

    log = tmp_path / "primctl.lcmlog"
    frames = _joint_log(log, ["PRIMCTL_JOINTS_IN"])
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", log, "--prefix", "LAB_", "--speed", "0",
               "--url", TEST_URL, "--no-view", "--quiet", "--kb", tmp_path / "lab.sqlite"]
    result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert (f"{log}'s frames were recorded on PRIMCTL_JOINTS_IN: replayed on LAB_JOINTS_IN, this session's"
            in result.stderr + result.stdout)
    assert f"{frames} frames sent, {frames} processed" in result.stdout, result.stdout


def test_replay_sends_a_recordings_input_frames_under_the_prefix_it_is_given(tmp_path):
    # `replay lab.lcmlog --prefix OTHER_` published the log as recorded, on LAB_JOINTS_IN: --prefix was ignored
    # without a word and an engine listening under OTHER_ got nothing.
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    from conftest import listen_and_replay

    from primctl import data
    from primctl.live.netns import TEST_URL

    log = tmp_path / "lab.lcmlog"
    frames = _joint_log(log, ["LAB_JOINTS_IN"])
    result = listen_and_replay(tmp_path, ["--prefix", "OTHER_", "--joints-like", data.recording("13_30"), "--url",
                                          TEST_URL, "--no-view"],
                               [log, "--prefix", "OTHER_", "--speed", "0", "--url", TEST_URL])
    assert "listener exit 0" in result.stdout, result.stdout + result.stderr
    assert "frames were recorded on LAB_JOINTS_IN: published on OTHER_JOINTS_IN" in result.stderr, result.stderr
    assert f"{frames} processed" in result.stdout, result.stdout


def test_replay_says_when_a_recordings_frames_are_a_sessions_that_a_listening_engine_ignores(tmp_path):
    # A bus recording of `primctl start --source FILE` replayed into `start --source lcm`: every frame was
    # counted as another session's ("0 processed (... 2465 of other sessions ...)"), and replay said nothing.
    session_log, bridge_log = tmp_path / "session.lcmlog", tmp_path / "bridge.lcmlog"
    frames = _joint_log(session_log, ["PRIMCTL_JOINTS_IN"], session=4242)
    _joint_log(bridge_log, ["PRIMCTL_JOINTS_IN"])
    result = run_primctl("replay", session_log, "--url", "memq://", "--speed", "0", check=False)
    assert result.returncode == 0, result.stderr
    assert (f"warning: {session_log}: its {frames} PRIMCTL_JOINTS_IN frames were sent by session 4242: they go out "
            f"as recorded, and an engine listening (start --source lcm) learns from none of them") in result.stderr
    assert f"primctl start --source {session_log}" in result.stderr, result.stderr
    result = run_primctl("replay", bridge_log, "--url", "memq://", "--speed", "0", check=False)
    assert result.returncode == 0 and "warning" not in result.stderr, result.stderr


def test_the_capture_rate_of_whole_microsecond_stamps_is_the_stream_rate():
    # A bus recording stamps frames in whole microseconds (8333 and 8334 us apart at 120 Hz): its median step
    # gave 120.0048 Hz, and a knowledge base learned from it kept 30.0012 Hz as its processing rate.
    from primctl.sources.logs import capture_rate

    for rate in (120.0, 100.0, 240.0):
        stamps = [int(i * 1e6 / rate) / 1e6 for i in range(2000)]
        assert abs(capture_rate(stamps) - rate) < 1e-3 * rate / 120.0, rate
        gapped = stamps[:500] + stamps[900:]  # frames lost on the way: not a step of the stream
        assert abs(capture_rate(gapped) - rate) < 1e-3 * rate / 120.0, rate
    assert capture_rate([0.5]) == 120.0  # one frame: no step, the default


def test_a_recording_of_two_sessions_streams_replays_the_first_ones_frames_only(tmp_path):
    # A recording of a bus where two sessions replayed a file each (PRIMCTL_JOINTS_IN carrying both, interleaved)
    # was replayed by start --source as one stream: frames of 86_01 and 86_09 in turn, half of them dropped as
    # late (4577 "out of order"), the rest learned as one motion of two.
    import lcm
    import numpy as np

    from primctl import data
    from primctl.live.replay import joint_message, replay_log
    from primctl.sources import MarkerOptions, Recording
    from primctl.sources.logs import LogSource

    first, second = (Recording(data.recording(name), MarkerOptions()) for name in ("13_30", "86_09"))
    path = tmp_path / "two.lcmlog"
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for i in range(len(first.motion.frames)):
        utime = int(i * 1e6 / 120)
        for session, take in ((5, first), (2 ** 62 + 1, second)):
            log.write_event(utime, "PRIMCTL_JOINTS_IN", joint_message(i, utime, take.channel_names,
                                                                      take.motion.frames[i] * np.pi / 180, session))
    log.close()
    frames = len(first.motion.frames)
    source = LogSource(path)
    assert (source.session, source.other_sessions, source.frames) == (5, [(2 ** 62 + 1, frames)], frames)
    assert source.frame_rate == pytest.approx(120.0, rel=1e-4)

    class Capture:
        def __init__(self):
            self.sent = []

        def publish(self, channel, payload):
            self.sent.append(primctl_msgs.joint_frame_t.decode(payload))
    bus = Capture()
    assert replay_log(bus, path, 0, channels={source.channel}, session=9, recorded_session=source.session) == frames
    assert [m.frame for m in bus.sent] == list(range(frames)) and {m.session for m in bus.sent} == {9}
    assert np.allclose(bus.sent[100].positions, first.motion.frames[100] * np.pi / 180)
    # start says which frames it leaves out (before it finds that memq:// is no bus for it).
    result = subprocess.run([sys.executable, "-m", "primctl.cli", "start", "--source", str(path), "--url", "memq://",
                             "--no-view"], capture_output=True, text=True, timeout=120)
    assert (f"primctl: warning: {path}: its PRIMCTL_JOINTS_IN frames are of 2 sessions (streams sent at once): those "
            f"of the first, session 5 ({frames} frames), are replayed, not those of session {2 ** 62 + 1} "
            f"({frames})") in result.stderr, result.stderr
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return  # (the rest needs a private network namespace)
    result = subprocess.run(in_namespace([sys.executable, "-m", "primctl.cli", "start", "--source", path, "--url",
                                          TEST_URL, "--no-view", "--speed", "0"]),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"frames {frames}, dropped 0, foreign 0, rejected 0, out of order 0," in result.stdout, result.stdout
