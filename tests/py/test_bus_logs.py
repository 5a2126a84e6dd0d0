"""Recordings of the bus made by other tools of the LCM and Foxglove ecosystem, given to primctl: LCM logs
(lcm-logger) of another version of primctl's types or of channels that are not primctl's, MCAP files written by
other recorders (a ROS 2 bag, Foxglove's JSON topics). What primctl cannot use is said, with what the file holds."""

from __future__ import annotations

import collections
import struct
from pathlib import Path

import lcm
import pytest

import primctl_msgs
from primctl.live.replay import joint_message
from primctl.mocap import MocapFormatError
from primctl.sources.logs import LogSource

NAMES = ["root_rx", "root_ry", "lfemur_rx"]


def _old_version(data: bytes) -> bytes:
    """A joint frame as another version of joint_frame_t encodes it: another fingerprint (a field added or
    removed changes it) and the fields as they were (the base pose left out)."""
    return struct.pack(">q", 0x1234567890ABCDEF) + data[8:-(3 * 8 + 4 * 8 + 1)]


def _log(path, events):
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for utime, channel, data in events:
        log.write_event(utime, channel, data)
    log.close()


def _frames(n, old=False):
    for i in range(n):
        utime = int(i * 1e6 / 120)
        data = joint_message(i, utime, NAMES, [0.1 * i, 0.0, 0.2])
        yield utime, "PRIMCTL_JOINTS_IN", _old_version(data) if old else data


def test_a_log_of_another_version_of_the_types_is_said_to_be_one(tmp_path):
    # Every frame of a log recorded with an older joint_frame_t was refused as "no PRIMCTL_JOINTS_IN message in it
    # decodes (damaged?)": the file is whole, its messages are of another type definition.
    path = tmp_path / "old.lcmlog"
    _log(path, _frames(50, old=True))
    with pytest.raises(MocapFormatError) as error:
        LogSource(path)
    text = str(error.value)
    expected = f"{primctl_msgs.joint_frame_t._get_packed_fingerprint().hex()}"
    assert "old.lcmlog: its 50 PRIMCTL_JOINTS_IN messages are not primctl_msgs.joint_frame_t" in text, text
    assert "fingerprint 1234567890abcdef" in text and expected in text and "another version" in text, text
    assert "damaged" not in text, text


def test_a_log_of_damaged_frames_is_still_said_to_be_damaged(tmp_path):
    # The type's own fingerprint, the rest cut: damage, not another version.
    path = tmp_path / "damaged.lcmlog"
    _log(path, [(utime, channel, data[:20]) for utime, channel, data in _frames(5)])
    with pytest.raises(MocapFormatError, match=r"damaged.lcmlog: no PRIMCTL_JOINTS_IN message in it decodes "
                                               r"\(damaged\?\)"):
        LogSource(path)


def test_a_log_of_channels_that_are_not_primctls_lists_them(tmp_path):
    # A lab's log of its own channels said only "no PRIMCTL_MARKERS or PRIMCTL_JOINTS_IN messages to replay",
    # without a word of what it holds.
    path = tmp_path / "lab.lcmlog"
    _log(path, [(i, "VICON_SUBJECT", b"\x00" * 16) for i in range(3)] + [(9, "ROBOT_STATE", b"\x01" * 8)])
    with pytest.raises(MocapFormatError) as error:
        LogSource(path)
    text = str(error.value)
    assert "no PRIMCTL_MARKERS or PRIMCTL_JOINTS_IN messages to replay" in text, text
    assert "its channels: VICON_SUBJECT (3 messages), ROBOT_STATE (1 message)" in text, text


@pytest.mark.parametrize("name", ["ros2.mcap", "ros2.bag"])
def test_an_mcap_without_lcm_channels_lists_its_topics(tmp_path, name):
    # A ROS 2 bag (or any MCAP of Foxglove's schemas) was refused as if it had no frames on primctl's channels
    # only, without saying that primctl reads the LCM-encoded channels and that it has none. One named otherwise
    # is read as MCAP by its first bytes, and said as one alike (it listed "its channels: none").
    from mcap.writer import Writer

    path = tmp_path / name
    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="ros2", library="another recorder")
        schema = writer.register_schema("sensor_msgs/msg/JointState", "ros2msg", b"")
        states = writer.register_channel("/joint_states", "cdr", schema)
        tf_schema = writer.register_schema("foxglove.FrameTransforms", "protobuf", b"")
        tf = writer.register_channel("/tf", "protobuf", tf_schema)
        for i in range(4):
            writer.add_message(states, log_time=i, data=b"\x00\x01\x00\x00", publish_time=i)
        writer.add_message(tf, log_time=5, data=b"", publish_time=5)
        writer.finish()
    with pytest.raises(MocapFormatError) as error:
        LogSource(path)
    text = str(error.value)
    assert f"{name}: no LCM channel in it (primctl reads the raw LCM channels that primctl record and " \
           "lcm-logger write)" in text, text
    assert "its topics: /joint_states (cdr, sensor_msgs/msg/JointState, 4 messages), /tf (protobuf, " \
           "foxglove.FrameTransforms, 1 message)" in text, text


def test_replay_of_a_log_of_another_version_warns_that_an_engine_drops_its_frames(tmp_path):
    # `primctl replay old.lcmlog` published the 50 frames and said only "published 50 messages": every engine
    # drops them as malformed (another fingerprint), and nothing told why a listening session learned nothing.
    from conftest import run_primctl

    path = tmp_path / "old.lcmlog"
    _log(path, _frames(50, old=True))
    result = run_primctl("replay", path, "--url", "memq://", "--speed", 0)
    assert "published 50 messages" in result.stderr, result.stderr
    assert "warning: " in result.stderr and "its 50 PRIMCTL_JOINTS_IN messages are not primctl_msgs.joint_frame_t" \
        in result.stderr and "an engine drops them as malformed" in result.stderr, result.stderr
    # A log of events only (no input frames) replays as before, without a warning.
    events = tmp_path / "events.lcmlog"
    segment = primctl_msgs.segment_event_t()
    _log(events, [(1, "PRIMCTL_SEGMENT", segment.encode())])
    quiet = run_primctl("replay", events, "--url", "memq://", "--speed", 0)
    assert "published 1 messages" in quiet.stderr and "warning" not in quiet.stderr, quiet.stderr


@pytest.mark.parametrize("name", ["lcmlog-2026-12-18.00", "take.lcmlog.00", "take.0", "take.log"])
def test_lcm_loggers_own_file_names_are_read_as_bus_recordings(tmp_path, name):
    # lcm-logger names its logs lcmlog-YYYY-MM-DD.NN when given no name, FILE.00 with -i and FILE.0 with --rotate:
    # `primctl start --source` and `learn` refused them all ("primctl reads recordings by their extension ...
    # '.00' is none of them"), and `replay` the first and third.
    from conftest import run_primctl
    from primctl.sources import open_source

    path = tmp_path / name
    _log(path, _frames(240))
    source = open_source(path)
    assert isinstance(source, LogSource) and (source.channel, source.frames) == ("PRIMCTL_JOINTS_IN", 240)
    replayed = run_primctl("replay", path, "--url", "memq://", "--speed", 0)
    assert "published 240 messages" in replayed.stderr, replayed.stderr
    learned = run_primctl("learn", path, check=False)
    assert learned.returncode == 3 and "a recording of the bus: offline learning reads" in learned.stderr, \
        learned.stderr


def test_an_mcap_file_of_another_name_is_read_as_one(tmp_path):
    # An MCAP recording saved without its extension was read as an LCM log, of which it holds no event.
    import shutil

    from mcap.writer import Writer

    path = tmp_path / "take.mcap"
    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="", library="another recorder")
        channel = writer.register_channel("PRIMCTL_JOINTS_IN", "lcm", 0)
        for utime, _, data in _frames(240):
            writer.add_message(channel, log_time=utime * 1000, data=data, publish_time=utime * 1000)
        writer.finish()
    renamed = tmp_path / "take-2026-12-18"
    shutil.copy(path, renamed)
    from primctl.sources import open_source

    source = open_source(renamed)
    assert isinstance(source, LogSource) and (source.channel, source.frames) == ("PRIMCTL_JOINTS_IN", 240)


def test_a_report_of_a_log_under_lcm_loggers_name_is_read_as_a_stream(tmp_path):
    # A knowledge base that learned `start --source lcmlog-2026-12-19.00` (a lab's stream, numbered from 5000)
    # wrote a kb report that show segments and eval refused: "the first segment of .../lcmlog-2026-12-19.00
    # starts at 5000, not 0", the source being taken for a file recording by its name.
    import json

    from primctl.kb.reports import read_report_segments

    kept = tmp_path / "take.0"  # a log that is still there, of lcm-logger's --rotate name
    _log(kept, _frames(3))
    gone = "/nowhere/lcmlog-2026-12-19.00"  # lcm-logger's own name for a log no longer on this machine
    segments = []
    for source in (str(kept), gone):
        segments += [{"source": source, "start": 5000, "end": 5400, "node": 1},
                     {"source": source, "start": 5400, "end": 5900, "node": 2}]
    report = tmp_path / "r.json"
    report.write_text(json.dumps({"segments": segments}))
    runs, _ = read_report_segments(report)
    assert [(source, [s["start"] for s in spans]) for source, spans in runs] == \
        [(str(kept), [5000, 5400]), (gone, [5000, 5400])]
    amc = tmp_path / "r2.json"  # a file recording still starts at 0
    amc.write_text(json.dumps({"segments": [{"source": "walk.amc", "start": 5, "end": 9, "node": 1}]}))
    with pytest.raises(Exception, match="the first segment of walk.amc starts at 5, not 0"):
        read_report_segments(amc)


def test_an_isolated_session_says_how_to_record_its_bus_and_that_records_it(tmp_path):
    # `start --isolated` ran the session in a network namespace of its own and said nothing of it: lcm-logger
    # or primctl record on this machine's network hear nothing of it (as they must not), and there was no way to
    # record the session. It now names the namespace's process; lcm-logger entered into it records the session.
    import os
    import re
    import shutil
    import subprocess
    import sys


    from primctl import data

    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("nsenter") is None:
        pytest.skip("needs root, unshare and nsenter for a private network namespace")
    session = subprocess.Popen([sys.executable, "-m", "primctl.cli", "start", "--isolated", "--no-view", "--quiet",
                                "--source", data.recording("13_30"), "--speed", "1", "--kb", tmp_path / "kb.sqlite"],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = session.stdout.readline()
        match = re.search(r"record it: (nsenter --net=/proc/(\d+)/ns/net) lcm-logger FILE", line)
        assert match, line
        log = tmp_path / "session.lcmlog"
        logger = Path(lcm.LCM_BIN_DIR) / "lcm-logger"
        recorder = subprocess.Popen(match.group(1).split() + [str(logger), str(log)], stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
        out = line + session.stdout.read()
        assert session.wait(timeout=240) == 0, out
        recorder.send_signal(2)
        recorder.wait(timeout=30)
    finally:
        session.kill()
    channels = collections.Counter(event.channel for event in lcm.EventLog(str(log), "r"))
    assert channels["PRIMCTL_JOINTS_IN"] > 1000 and channels["PRIMCTL_SEGMENT"] >= 1, channels


def test_frames_without_capture_times_take_their_rate_from_the_log_times(tmp_path):
    # A lab bridge that leaves utime 0 (a 60 Hz stream logged by lcm-logger) was replayed as a 120 Hz stream
    # without a word: the capture times have no step, and 120 Hz was assumed, so the engine processed it at
    # half its rate.
    from primctl.mocap.errors import InputWarning

    path = tmp_path / "bridge.lcmlog"
    start = 1_700_000_000_000_000
    _log(path, [(start + int(i * 1e6 / 60), channel, joint_message(i, 0, NAMES, [0.1 * i, 0.0, 0.2]))
                for i, (_, channel, _) in enumerate(_frames(300))])
    with pytest.warns(InputWarning, match=r"bridge.lcmlog: its PRIMCTL_JOINTS_IN frames carry no capture time "
                                          r"\(utime\): their rate, 60 Hz, is the one they were logged at"):
        source = LogSource(path)
    assert source.frame_rate == pytest.approx(60.0, abs=0.01)


def test_a_foreign_type_on_the_marker_channel_does_not_hide_the_joint_frames(tmp_path):
    # Another program's messages on PRIMCTL_MARKERS, recorded first, beside primctl's joint frames: the log was
    # refused as if PRIMCTL_MARKERS were its input ("no PRIMCTL_MARKERS message in it decodes"), though every
    # PRIMCTL_JOINTS_IN frame does.
    path = tmp_path / "mixed.lcmlog"
    foreign = [(0, "PRIMCTL_MARKERS", struct.pack(">q", 0x0BADC0FFEE) + b"\x00" * 12)]
    _log(path, foreign + list(_frames(240)))
    source = LogSource(path)
    assert (source.channel, source.frames) == ("PRIMCTL_JOINTS_IN", 240)


def test_a_jump_of_the_logging_clock_is_not_waited_for_on_replay(tmp_path, monkeypatch):
    # lcm-logger stamps events with the wall clock: a robot's clock set by NTP during the take (a jump of an hour
    # forward, or back) made `primctl replay` and `start --source` wait out the hour (or send the rest at once,
    # unpaced). The replay goes on at the recorded spacing across the jump, and says where it was.
    from primctl.live import replay
    from primctl.mocap.errors import InputWarning

    path = tmp_path / "ntp.lcmlog"
    events = list(_frames(20))
    jumped = [(utime + (3600 * 10 ** 6 if i >= 10 else 0), channel, data) for i, (utime, channel, data)
              in enumerate(events)]
    back = [(utime - (7200 * 10 ** 6 if i >= 15 else 0), channel, data) for i, (utime, channel, data)
            in enumerate(jumped)]
    _log(path, back)
    slept, clock = [], [0.0]

    def sleep(seconds):
        slept.append(seconds)
        clock[0] += seconds
    monkeypatch.setattr(replay.time, "sleep", sleep)
    monkeypatch.setattr(replay.time, "monotonic", lambda: clock[0])

    class Bus:
        sent = []

        def publish(self, channel, data):
            self.sent.append(channel)
    with pytest.warns(InputWarning) as warned:
        assert replay.replay_log(Bus(), path, speed=1.0) == 20
    texts = [str(w.message) for w in warned]
    assert any("ntp.lcmlog: its log times jump by +3600 s before message 11" in t for t in texts), texts
    assert any("jump by -7200 s before message 16" in t for t in texts), texts
    assert max(slept) < 0.02 and sum(slept) == pytest.approx(19 / 120 - 2 / 120, abs=0.002), slept


def test_a_message_on_a_channel_whose_name_is_not_utf8_is_left_out_and_the_log_read(tmp_path):
    # lcm's EventLog stops its iteration at an event whose channel name is not UTF-8 (another program's bytes
    # on the bus): the whole log was refused as "not a readable bus recording (UnicodeDecodeError ...)".
    from primctl.mocap.errors import InputWarning
    from primctl.sources import open_source

    path = tmp_path / "mixed.lcmlog"
    _log(path, list(_frames(120)))
    with open(path, "ab") as log:  # an event as lcm-logger writes it: sync, number, time, name and data lengths
        channel, data = b"LAB\xff\xfeSENSOR", b"\x00" * 16
        log.write(struct.pack(">IqqII", 0xEDA1DA01, 120, 1_000_000, len(channel), len(data)) + channel + data)
    _log(tmp_path / "more.lcmlog", list(_frames(240))[120:])
    with open(path, "ab") as log:
        log.write((tmp_path / "more.lcmlog").read_bytes())
    with pytest.warns(InputWarning, match=r"mixed.lcmlog: 1 message on a channel whose name is not UTF-8 "
                                          r"\(b'LAB\\xff\\xfeSENSOR'\) left out"):
        source = open_source(path)
    assert isinstance(source, LogSource) and (source.channel, source.frames) == ("PRIMCTL_JOINTS_IN", 240)
