"""The engine process on real LCM: primd started for real, a real recording replayed into it over UDP
multicast inside a private network namespace (never on the host's network)."""

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from conftest import listen_and_replay
from primctl.live.netns import in_namespace

HELPER = Path(__file__).parent / "helpers" / "engine_roundtrip.py"


def run_in_namespace(*command, timeout=240):
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    result = subprocess.run(in_namespace(command),
                            capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, result.stdout + result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def check_run(summary, frames):
    assert summary["exit"] == 0, summary["stderr"]
    segments = summary["segment"]
    assert segments, "no segment event came back"
    assert segments[0]["start"] == 0
    assert all(a["end"] == b["start"] for a, b in zip(segments, segments[1:]))
    assert segments[-1]["end"] == frames  # in the source's own frame numbers, lost frames or not
    assert all(a["end"] == b["start"] for a, b in zip(segments, segments[1:]))
    final = summary["status"][-1]
    assert final["state"] == "stopped"
    assert final["frames"] + final["missing"] == frames  # every frame processed or counted as lost
    assert final["missing"] < frames // 50
    assert final["dropped"] == 4  # the junk packets
    assert final["segments"] == len(segments)
    assert 1 in summary["primitive"], "no primitive formed"


def test_engine_learns_a_joint_stream_over_udpm_and_drops_junk():
    summary = run_in_namespace(sys.executable, HELPER, "joints", "13_30", 2465)
    check_run(summary, 2465)


def test_engine_learns_a_marker_stream_through_ik_over_udpm():
    summary = run_in_namespace(sys.executable, HELPER, "markers", "13_30", 2465)
    check_run(summary, 2465)
    assert summary["joints"] > 2400  # the IK output is published frame by frame


def test_primctl_start_replays_a_file_through_the_engine_and_shows_the_notices():
    from primctl import data

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", str(data.recording("13_30")),
               "--speed", "6", "--url", "udpm://239.255.76.67:7667?ttl=0"]
    result = subprocess.run(in_namespace(command), capture_output=True,
                            text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    out = result.stdout
    assert "replaying 13_30" in out and "*** new primitive" in out
    assert "\nnext: " in out  # the primitives predicted to follow, after segments placed in one
    summary = [l for l in out.splitlines() if l.startswith("session:")][0]
    assert "2465 frames sent" in summary and "engine exit 0" in summary


def test_the_lcm_spy_jar_holds_every_message_type():
    import zipfile

    from primctl.live.engine_config import lcm_types_jar

    names = set(zipfile.ZipFile(lcm_types_jar()).namelist())
    for lcm_file in (Path(__file__).parents[2] / "lcmtypes").glob("*.lcm"):
        type_name = lcm_file.stem.replace("primctl_msgs_", "")
        assert f"primctl_msgs/{type_name}.class" in names


def test_the_lcm_spy_jar_decodes_every_message_type_as_primctl_encodes_it(tmp_path):
    # lcm-spy (primctl spy) decodes a channel with the jar's class whose fingerprint the message carries: each
    # type encoded by the Python types (as primd's C++ ones: one .lcm file each) is read back by the jar's class.
    import lcm
    import primctl_msgs

    from primctl.live.engine_config import lcm_types_jar

    if shutil.which("javac") is None or shutil.which("java") is None:
        pytest.skip("needs a JDK (javac, java)")
    lcm_jar = Path(lcm.__file__).parent.parent / "share" / "java" / "lcm.jar"
    if not lcm_jar.exists():
        pytest.skip(f"no {lcm_jar}")
    arguments = []
    for lcm_file in sorted((Path(__file__).parents[2] / "lcmtypes").glob("*.lcm")):
        type_name = lcm_file.stem.replace("primctl_msgs_", "")
        message = getattr(primctl_msgs, type_name)()
        message.session = 4242
        (tmp_path / f"{type_name}.bin").write_bytes(message.encode())
        arguments += [str(tmp_path / f"{type_name}.bin"), f"primctl_msgs.{type_name}"]
    (tmp_path / "Decode.java").write_text("""
import java.nio.file.*;
public class Decode {
  public static void main(String[] a) throws Exception {
    for (int i = 0; i < a.length; i += 2) {
      Class<?> type = Class.forName(a[i + 1]);
      Object message = type.getConstructor(byte[].class).newInstance((Object) Files.readAllBytes(Paths.get(a[i])));
      System.out.println(type.getName() + " " + type.getField("session").get(message));
    }
  }
}
""")
    classpath = os.pathsep.join([lcm_types_jar(), str(lcm_jar), str(tmp_path)])
    subprocess.run(["javac", "-cp", classpath, str(tmp_path / "Decode.java")], check=True, timeout=120)
    result = subprocess.run(["java", "-cp", classpath, "Decode", *arguments], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    decoded = result.stdout.split()
    assert decoded == [word for name in arguments[1::2] for word in (name, "4242")], result.stdout


def test_recordings_know_every_message_type_and_show_events_as_json():
    # `primctl record` finds primctl's types by fingerprint: a new message type needs nothing there, and each gets
    # its LCM schema (the .lcm file's fields, in order).
    import primctl_msgs
    from foxglove.messages import Timestamp

    from primctl.live.foxglove_bridge import json_schema, lcm_definition, to_json
    from primctl.live.lcm_messages import message_types

    known = {cls.__name__: cls for cls in message_types().values()}
    for lcm_file in (Path(__file__).parents[2] / "lcmtypes").glob("*.lcm"):
        kind = known[lcm_file.stem.replace("primctl_msgs_", "")]
        fields = [line.split()[1] for line in lcm_definition(kind).splitlines() if line.startswith("    ")]
        assert [f.split("[")[0].rstrip(";") for f in fields] == list(kind.__slots__)
    m = primctl_msgs.prediction_event_t()
    m.segment, m.from_node, m.num_next, m.next_nodes, m.probabilities = 7, 2, 2, [5, 3], [0.5, 0.25]
    schema = json_schema(known["prediction_event_t"])
    assert schema["properties"]["next_nodes"]["type"] == "array"
    decoded = known["prediction_event_t"].decode(m.encode())
    shown = to_json(decoded, Timestamp(sec=3, nsec=4))
    assert list(shown["next_nodes"]) == [5, 3] and list(shown["probabilities"]) == [0.5, 0.25]
    assert shown["timestamp"] == {"sec": 3, "nsec": 4} and "utime" not in shown


def test_what_start_tells_while_moving_is_what_learn_tells(tmp_path):
    """The engine's learning thread places a segment after the next one began; the recognizer waits for it at each
    segment's start, so the live session tells, while the motion goes on, the primitives learn tells offline."""
    from primctl import data

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    config = tmp_path / "wait.toml"
    config.write_text("[recognition]\nwait_ms = 60000\n")  # a loaded test machine must not decide this test
    recording = str(data.recording("86_01"))
    report = tmp_path / "report.json"
    learned = subprocess.run([sys.executable, "-m", "primctl.cli", "learn", recording, "--config", str(config),
                              "--report", str(report)], capture_output=True, text=True, timeout=240)
    assert learned.returncode == 0, learned.stdout + learned.stderr
    offline = [f"{event[1]} ({event[2]:.2f})" for segment in json.loads(report.read_text())["segments"]
               for event in segment.get("recognizing") or []]
    # Twice real time: frames lost on the bus (a receive buffer overrun on a loaded machine) would make it learn
    # another stream; the learning thread late is what the C++ tests hold it to, by a gate.
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", recording, "--speed", "2", "--no-view",
               "--config", str(config), "--url", "udpm://239.255.76.67:7667?ttl=0"]
    result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    live = [line[len("recognizing "):] for line in result.stdout.splitlines() if line.startswith("recognizing ")]
    assert len(offline) >= 4
    # The session's closing lines (frames lost, the recognizer's waits) say why, should they differ.
    said = [line for line in (result.stdout + result.stderr).splitlines()
            if line.startswith("session:") or "recognition waited" in line]
    assert live == offline, said


def test_live_sessions_persist_to_the_knowledge_base_and_continue(tmp_path):
    from primctl import data
    from primctl.kb.store import open_knowledge_base

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    kb = tmp_path / "live.sqlite"
    counts = []
    for name in ("13_30", "86_09"):
        command = [sys.executable, "-m", "primctl.cli", "start", "--source", str(data.recording(name)), "--speed", "6",
                   "--url", "udpm://239.255.76.67:7667?ttl=0", "--kb", str(kb), "--quiet"]
        result = subprocess.run(in_namespace(command), capture_output=True,
                                text=True, timeout=240)
        assert result.returncode == 0, result.stdout + result.stderr
        assert "segments saved in" in result.stdout
        handle = open_knowledge_base(kb)
        restored = handle.restore()
        counts.append((restored.next_segment, len(restored.tree.nodes), len(handle.segment_rows())))
        sessions = handle.sessions()
        handle.close()
    assert counts[0][0] > 5 and counts[1][0] > counts[0][0]       # segment numbers continue
    assert counts[1][1] >= counts[0][1]                            # the tree only grows
    assert counts[1][2] == counts[1][0]                            # every segment's record was saved
    assert [s["finished"] is not None for s in sessions] == [True, True]


def test_thousands_of_malformed_packets_are_dropped_and_counted_and_learning_goes_on():
    summary = run_in_namespace(sys.executable, HELPER.parent / "faults.py", "fuzz")
    assert summary["alive_after_fuzz"] and summary["exit"] == 0
    # every packet that arrives is refused and counted (input and command channels)
    assert summary["dropped"] >= 0.98 * summary["packets"]  # 100 % measured with batches of 10 packets
    assert summary["frames"] > 1100 and summary["segments"] >= 3


def test_kill_9_of_engine_and_controller_leaves_a_knowledge_base_that_opens_and_resumes(tmp_path):
    from primctl.kb.store import open_knowledge_base

    kb = tmp_path / "kill.sqlite"
    summary = run_in_namespace(sys.executable, HELPER.parent / "faults.py", "kill", kb)
    assert summary["killed"] >= 1 and summary["committed_primitives"] >= 2
    handle = open_knowledge_base(kb)
    restored = handle.restore()
    assert restored is not None and len(restored.tree.nodes) - 1 >= summary["committed_primitives"]
    assert handle.sessions()[0]["finished"] is None  # the interrupted session is marked so
    handle.close()
    # Learning resumes from it, offline or live.
    from primctl import data
    from primctl.config import Config
    from primctl.pipeline.runs import learn_files
    _, segments, handle = learn_files([data.recording("13_30")], Config(), kb_path=str(kb), quiet=True)
    handle.close()
    assert segments[0].number >= restored.next_segment


def test_lost_state_messages_are_sent_again_and_every_segment_is_saved(tmp_path):
    summary = run_in_namespace(sys.executable, HELPER.parent / "faults.py", "lose", tmp_path / "lose.sqlite")
    assert summary["exit"] == 0
    assert len(summary["lost"]) >= 3, summary                  # the fault really happened
    assert summary["saved_segments"] == summary["segments"] > 10
    assert summary["next_segment"] == summary["segments"]      # the saved state is the engine's last one
    assert summary["rows"] == summary["segments"] and summary["nodes"] > 2


def test_segment_events_lost_on_the_bus_are_said_and_counted(tmp_path):
    # The engine numbers its segments without holes, but a segment event lost on the bus went unnoticed: the
    # knowledge base lacked the segment and nothing said so.
    summary = run_in_namespace(sys.executable, HELPER.parent / "faults.py", "lose-segments", tmp_path / "l.sqlite")
    assert summary["exit"] == 0
    last = summary["next_segment"] - 1
    assert sorted(summary["dropped"]) == [3, 4, last], summary  # the fault really happened
    assert summary["lost"] == 3 and summary["segments"] == summary["next_segment"] - 3
    assert summary["rows"] == summary["segments"]
    kb = tmp_path / "l.sqlite"
    assert summary["warnings"] == [
        f"warning: the events of segments 3 to 4 were lost on the bus: their frames and placements are not in {kb} "
        f"(what was learned from them is)",
        f"warning: the events of segment {last} were lost on the bus: their frames and placements are not in {kb} "
        f"(what was learned from them is)"], summary["warnings"]
    assert "; 3 segment events lost on the bus" in summary["report"]


def test_a_new_primitives_event_lost_on_the_bus_still_gives_its_segments_their_group(tmp_path):
    # The knowledge base gives each segment the group it belongs to from the "new primitive" events: one lost on
    # the bus left its members in the group they were placed in (the root), silently.
    summary = run_in_namespace(sys.executable, HELPER.parent / "faults.py", "lose-formed", tmp_path / "l.sqlite",
                               tmp_path / "reference.sqlite")
    assert len(summary["dropped"]) == 2, summary  # the fault really happened
    assert summary["groups"] == summary["reference"], summary
    assert {node for _, node in summary["groups"]} >= set(summary["dropped"])
    assert summary["warnings"] == [f"warning: the event of new primitive {node} was lost on the bus: its members "
                                   f"were taken from the engine's state" for node in summary["dropped"]]


def test_a_continued_session_sends_only_what_changes_on_the_state_it_started_from(tmp_path):
    summary = run_in_namespace(sys.executable, HELPER.parent / "faults.py", "continue", tmp_path / "continue.sqlite")
    assert summary["exit"] == 0
    first_sequence, full, first_bytes = summary["states"][0]
    assert first_sequence == 1 and not full
    # a delta, not the whole start state again
    assert first_bytes < 0.5 * summary["start_state_bytes"], summary
    assert summary["after"] == summary["before"] + summary["segments"] and summary["rows"] == summary["after"]


def test_lcm_spy_under_xvfb_finds_every_primctl_type():
    if shutil.which("xvfb-run") is None:
        pytest.skip("needs xvfb-run (Debian's xvfb)")
    lcm_types = len(list((Path(__file__).parents[2] / "lcmtypes").glob("*.lcm")))
    # primctl spy runs lcm-spy with the types jar; the GUI is ended once it has said what it found on its
    # classpath (a fixed 10 s ran out first on a loaded machine, the JVM still starting), or after 90 s.
    script = (f"timeout 90 xvfb-run -a {sys.executable} -m primctl.cli spy --url 'udpm://239.255.76.67:7667?ttl=0' "
              "> spy.out 2>&1 & SPY=$!; "
              "while kill -0 $SPY 2>/dev/null && ! grep -q 'LCM types' spy.out; do sleep 0.2; done; "
              "sleep 0.5; kill -TERM $SPY 2>/dev/null; wait $SPY; cat spy.out; true")
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    with tempfile.TemporaryDirectory() as folder:
        result = subprocess.run(in_namespace(["sh", "-c", script]), capture_output=True, text=True, timeout=150,
                                cwd=folder)
    assert f"Found {lcm_types} LCM types" in result.stdout, result.stdout[-2000:]


def test_logs_written_by_lcm_logger_and_mcap_recordings_replay_into_the_engine(tmp_path):
    from primctl import data

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    import lcm

    logger = Path(lcm.LCM_BIN_DIR) / "lcm-logger"  # the binary itself: the Python wrapper does not pass signals on
    url = "udpm://239.255.76.67:7667?ttl=0"
    log, mcap = tmp_path / "take.lcmlog", tmp_path / "take.mcap"
    script = f"""
set -e
{logger} --lcm-url='{url}' {log} > /dev/null 2>&1 &
LOGGER=$!
{sys.executable} -m primctl.cli record -o {mcap} --url '{url}' > {tmp_path}/record.out 2>&1 &
RECORDER=$!
sleep 2
{sys.executable} -m primctl.cli replay {data.recording('13_30')} --url '{url}' --speed 0
sleep 1
# Both end when told to, after the replay (a fixed duration ran out first on a loaded machine).
kill -INT $LOGGER; wait $LOGGER || true
kill -INT $RECORDER; wait $RECORDER || true
for f in {log} {mcap}; do
  {sys.executable} -m primctl.cli start --source $f --url '{url}' --speed 8 --quiet
done
"""
    result = subprocess.run(in_namespace(["sh", "-c", script]), capture_output=True,
                            text=True, timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    sessions = [l for l in result.stdout.splitlines() if l.startswith("session:")]
    assert len(sessions) == 2
    for line in sessions:
        sent = int(line.split()[1])
        assert sent > 2300 and "engine exit 0" in line and " segments, " in line


def test_start_listens_to_joint_frames_laid_out_like_a_recording(tmp_path):
    from primctl import data

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    url = "udpm://239.255.76.67:7667?ttl=0"
    take = data.recording("13_30")
    result = listen_and_replay(tmp_path, ["--joints-like", take, "--url", f"'{url}'", "--no-view"],
                               [take, "--url", f"'{url}'", "--speed", 0], timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = [l for l in result.stdout.splitlines() if l.startswith("session:")][0]
    processed = int(summary.split(" processed")[0].split()[-1])
    assert processed > 2300 and "engine exit 0" in summary and "primitives formed" in summary
    # The session sent nothing: what it tells is what the engine received ("2465 frames sent" was its processed
    # frames, whatever replay had sent).
    assert "frames sent" not in summary and f"session: {processed} input messages received, {processed} " \
                                             f"processed" in summary, summary


def test_joint_frames_listened_to_at_another_rate_than_their_layout_s_are_said_from_their_capture_times(tmp_path):
    # A bridge streaming a CMU skeleton's joint angles at 60 Hz to `start --source lcm --joints-like X.amc`: the
    # engine took them at the AMC's 120 Hz (its segments and processing rate set from that) and nothing was
    # said, as it is for a marker stream; the frames' capture times tell their rate.
    from amc_pieces import first_frames

    from primctl import data

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    url = "udpm://239.255.76.67:7667?ttl=0"
    take = tmp_path / "take.amc"
    take.write_text(first_frames(data.recording("86_01"), 480))
    said = {}
    for sent in (60, 120):
        result = listen_and_replay(tmp_path, ["--joints-like", take, "--url", f"'{url}'", "--no-view"],
                                   [take, "--frame-rate", sent, "--url", f"'{url}'", "--speed", 4], timeout=240)
        assert result.returncode == 0, result.stdout + result.stderr
        assert "listener exit 0" in result.stdout, result.stdout
        said[sent] = [line for line in result.stdout.splitlines() if "by their capture times" in line]
    assert len(said[60]) == 1, said
    assert said[60][0].startswith("warning: the stream's frames come at 60 Hz by their capture times, and the "
                                  "session takes them as 120 Hz"), said
    assert "start again with --rate 60 " in said[60][0] and "take.amc does not say" in said[60][0], said
    assert said[120] == [], said


@pytest.mark.parametrize("kind", ["joints", "markers"])
def test_damaged_frames_listened_to_are_counted_by_the_engine_not_said_as_a_failure_to_show_them(tmp_path, kind):
    # The checks of a stream listened to (its rate; a marker stream's names, up axis and markers seen) decode its
    # frames in the controller: a damaged packet was told as "showing a PRIMCTL_JOINTS_IN message failed (error:
    # unpack requires a buffer of 28 bytes)", although the engine counts it as malformed and goes on.
    from amc_pieces import first_frames

    from primctl import data

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    url = "udpm://239.255.76.67:7667?ttl=0"
    take = tmp_path / "take.amc"
    take.write_text(first_frames(data.recording("86_01"), 100))  # (under a second: the rate still checked after it)
    junk = tmp_path / "junk.py"
    channel, type_name = ("PRIMCTL_JOINTS_IN", "joint_frame_t") if kind == "joints" else ("PRIMCTL_MARKERS",
                                                                                         "marker_frame_t")
    junk.write_text(f"import lcm, primctl_msgs\nbus = lcm.LCM('{url}')\n"
                    f"for tail in (b'', b'\\x00' * 3, b'\\xff' * 40):\n"
                    f"    bus.publish('{channel}', primctl_msgs.{type_name}._get_packed_fingerprint() + tail)\n")
    listen = ["--joints-like", take] if kind == "joints" else []
    replayed = [] if kind == "joints" else ["--virtual-markers"]
    result = listen_and_replay(tmp_path, listen + ["--url", f"'{url}'", "--no-view"],
                               [take, *replayed, "--url", f"'{url}'", "--speed", 4, f"; {sys.executable} {junk}"],
                               timeout=240)
    assert result.returncode == 0 and "listener exit 0" in result.stdout, result.stdout + result.stderr
    summary = next(line for line in result.stdout.splitlines() if line.startswith("session: "))
    assert "3 malformed" in summary, summary
    assert f"showing a {channel} message failed" not in result.stdout, result.stdout


def test_two_sources_on_one_channel_at_once_are_learned_as_one_stream_and_said(tmp_path):
    # Two bridges (or a replay beside a lab's bridge) sending joint frames on one channel at once, numbered from
    # 0 and from 3000: each frame was a new stream for the engine, each restart ended a segment of a frame or two
    # (1019 segments "too short to learn" saved from 2,400 frames), 3 million frames counted lost, nothing
    # learned, and nothing said why. The engine now keeps one stream, drops the other's frames and says so.
    from primctl import data
    from primctl.kb.store import open_knowledge_base

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    url = "udpm://239.255.76.67:7667?ttl=0"
    kb = tmp_path / "kb.sqlite"
    helper = Path(__file__).parent / "helpers" / "two_sources.py"
    primctl = f"{sys.executable} -m primctl.cli"
    script = f"""
{primctl} start --source lcm --joints-like {data.recording('86_01')} --url '{url}' --no-view --kb {kb} \\
    > listen.out 2>&1 &
LISTENER=$!
for i in $(seq 600); do grep -q "listening for" listen.out && break; sleep 0.1; done
{sys.executable} {helper} '{url}' {data.recording('86_01')} {data.recording('86_09')} 1200 3000 4
sleep 2
kill -INT $LISTENER
wait $LISTENER
echo "listener exit $?"
cat listen.out
"""
    result = subprocess.run(in_namespace(["sh", "-c", script]), capture_output=True, text=True, timeout=300,
                            cwd=tmp_path)
    assert result.returncode == 0 and "listener exit 0" in result.stdout, result.stdout + result.stderr
    out = result.stdout
    assert "primd: interleaved frame: JOINTS_IN: frame " in out and "two sources on one channel" in out, out[-3000:]
    summary = next(line for line in out.splitlines() if line.startswith("session: "))
    received, processed = (int(v) for v in re.search(r"session: (\d+) input messages received, (\d+) processed",
                                                     summary).groups())
    restarts = int(re.search(r"(\d+) stream restarts", summary).group(1))
    dropped = int(re.search(r"(\d+) out of order", summary).group(1))
    assert received > 1000 and restarts <= 3, summary
    assert dropped >= received // 3 and processed == received - dropped, summary  # the other source's frames
    placed = [tuple(int(v) for v in m.groups()) for m in re.finditer(r"^segment \d+: frames (\d+)-(\d+)", out,
                                                                     re.MULTILINE)]
    short = [line for line in out.splitlines() if line.startswith("segment ") and "too short to learn" in line]
    assert len(placed) >= 3 and len(short) <= 3, (placed, short)
    # After the first restarts (and the segment the second source's frames were first kept in, which may start
    # with a frame of the first), every segment is of the one source kept (numbered from 0, or from 3000).
    kept = placed[restarts + 1:]
    assert len(kept) >= 2, placed
    assert all(end <= 1200 for _, end in kept) or all(start >= 3000 for start, _ in kept), placed
    store = open_knowledge_base(kb)
    try:
        assert len(store.segment_rows()) == len(placed)
    finally:
        store.close()


def test_the_console_says_a_status_only_when_it_changed_or_a_minute_after_the_same_one():
    # An idle listening session printed "[engine] 0 frames (0/s), 0 segments, ..." every second for as long as
    # nothing came (3600 lines an hour); a running one repeats nothing either.
    from primctl.live.controller import StatusLines
    from primctl_msgs import engine_status_t

    status = engine_status_t()
    status.state, status.nodes = "running", 1
    lines = StatusLines(quiet_seconds=60.0)
    said = [lines.line(status, 0.0, now=float(t)) for t in range(120)]
    assert [t for t, line in enumerate(said) if line is not None] == [0, 60]
    assert said[0].startswith("[engine] 0 frames (0/s), 0 segments")
    status.frames, status.segments = 240, 1
    assert lines.line(status, 240.0, now=120.5).startswith("[engine] 240 frames (240/s), 1 segments")
    assert lines.line(status, 0.0, now=121.0) is None  # the same counters, another rate: nothing new
    status.frames = 480
    assert lines.line(status, 240.0, now=121.5) is not None


def test_an_idle_listening_session_prints_its_unchanged_status_once():
    # Session.on_status, on the listener thread, for 120 statuses of an engine that received nothing.
    import io
    import types

    from primctl.live.controller import Console, FitWatch, Session, StatusLines, SessionSummary
    from primctl_msgs import engine_status_t

    out = io.StringIO()
    session = types.SimpleNamespace(console=Console(out), _rate_mark=(0, 0.0), summary=SessionSummary(),
                                    kind="joints", _fit_watch=FitWatch(), _status_lines=StatusLines(),
                                    engine_rate=0.0)
    status = engine_status_t()
    status.state, status.nodes = "running", 1
    for _ in range(120):
        Session.on_status(session, status)
    assert out.getvalue().count("[engine] 0 frames") == 1, out.getvalue()[:500]


def test_the_closing_line_accounts_for_every_input_message():
    # Late and repeated frames (out_of_order) were left out of the closing line: "2465 frames sent, 2460
    # processed (0 lost, 0 malformed, 0 of other sessions, 0 rejected, 0 stream restarts, 0 failed)".
    from primctl.live.controller import SessionSummary, session_report
    from primctl_msgs import engine_status_t

    status = engine_status_t()
    status.frames, status.out_of_order, status.dropped_messages, status.foreign_messages = 2460, 5, 2, 7
    status.rejected_frames, status.handler_errors, status.state = 3, 1, "stopped"
    line = session_report(SessionSummary(frames_sent=2465, engine_status=status), None)
    assert line.startswith("session: 2465 frames sent, 2460 processed (0 lost, 2 malformed, 7 of other sessions, "
                           "3 rejected, 5 out of order, 0 stream restarts, 1 failed)"), line
    listened = session_report(SessionSummary(listening=True, engine_status=status), None)
    assert listened.startswith("session: 2478 input messages received, 2460 processed ("), listened


def test_a_long_sessions_summary_counts_its_events_without_keeping_them():
    # The closing line counts the primitives formed, the recognitions, what was told while moving and the new
    # transitions; the summary kept every such event (a tuple each) for the whole session, only to count them:
    # the controller grew with the session's length however bounded the learned state was.
    import os
    import tracemalloc
    import types

    from primctl.live.controller import Console, Session, SessionSummary, session_report
    from primctl_msgs import primitive_event_t

    sink = open(os.devnull, "w")  # (what a console says is not kept either)
    session = types.SimpleNamespace(console=Console(sink), summary=SessionSummary(), persistence=None,
                                    primitive_names={})
    formed, recognized = primitive_event_t(), primitive_event_t()
    formed.kind, formed.node = primitive_event_t.FORMED, 4
    recognized.kind, recognized.node = primitive_event_t.RECOGNIZED, 4

    def events(count):
        for k in range(count):
            Session.on_primitive(session, formed if k % 100 == 0 else recognized)
            Session.on_recognition(session, types.SimpleNamespace(frame=1000 + k, node=4, probability=0.9 + k * 1e-9))
            Session.on_transition(session, types.SimpleNamespace(from_node=4, to_node=5, count=k + 1))

    events(1000)  # (the console's own buffers warmed up)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    events(20000)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert grown < 100_000, f"{grown} bytes kept for 20,000 events of each kind"
    line = session_report(session.summary, None)
    # (each call's first transition has count 1: new)
    assert "0 segments, 210 primitives formed, 20790 recognitions, 21000 told while moving, 2 new transitions" \
        in line, line
    sink.close()


def test_the_closing_line_of_a_marker_session_says_how_many_frames_the_ik_could_not_fit():
    # A lab stream whose markers all hid for a second (120 frames not fitted, each an invalid frame for the
    # segmenter) or that came in millimetres (1800 of 1800 poor fits) closed with "1800 processed (0 lost, ...)":
    # only the status lines, which --quiet hides, said anything of the fit.
    from primctl.live.controller import SessionSummary, session_report
    from primctl_msgs import engine_status_t

    status = engine_status_t()
    status.frames, status.invalid_frames, status.ik_failures, status.ik_poor_fits = 1800, 120, 120, 2
    status.state, status.ik_worst_marker, status.ik_max_error_mm = "stopped", "LTHI", 16.0
    line = session_report(SessionSummary(listening=True, engine_status=status), None)
    assert "; IK: 120 of 1800 marker frames not fitted (too few of the set's markers seen), 2 fitted with a " \
           "marker beyond ik.max_marker_error_mm" in line, line
    status.ik_failures = status.ik_poor_fits = status.invalid_frames = 0
    assert "IK" not in session_report(SessionSummary(listening=True, engine_status=status), None)


def test_joint_frames_of_the_layouts_width_with_the_joints_in_another_order_are_rejected(tmp_path):
    """An AMC writer may list a frame's joints in another order (this one sorts them): the same channels, the
    same width, another layout. Learned offline into the knowledge base it is refused (the layout check); sent to
    an engine listening with --joints-like, its frames were learned value by value as the template's layout."""
    import gzip

    from primctl import data
    from primctl.mocap import read_motion

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    url = "udpm://239.255.76.67:7667?ttl=0"
    take = data.recording("13_30")
    lines, frame, out = gzip.decompress(take.read_bytes()).decode().splitlines(), [], []
    for line in lines + ["0"]:
        if line.strip().isdigit():
            out += sorted(frame)
            frame = []
            out.append(line)
        elif frame or (out and out[-1].strip().isdigit()):
            frame.append(line)
        else:
            out.append(line)
    (tmp_path / "sorted.amc").write_text("\n".join(out[:-1]) + "\n")
    kb = tmp_path / "kb.sqlite"
    result = listen_and_replay(tmp_path, ["--joints-like", take, "--url", f"'{url}'", "--no-view", "--kb", kb],
                               [tmp_path / "sorted.amc", "--url", f"'{url}'", "--speed", 0], timeout=240)
    assert result.returncode == 0, result.stdout + result.stderr
    summary = [l for l in result.stdout.splitlines() if l.startswith("session:")][0]
    processed = int(summary.split(" processed")[0].split()[-1])
    rejected = int(summary.split(" rejected")[0].split()[-1])
    assert processed == 0 and rejected > 2300, summary
    ours, theirs = (read_motion(path).channel_names[0] for path in (tmp_path / "sorted.amc", take))
    assert ours != theirs
    assert f"joint 0 is named '{ours}', where this engine's stream has '{theirs}'" in result.stdout, \
        result.stdout[-3000:]


def test_the_packets_and_frames_that_killed_the_engine_are_counted_and_learning_goes_on():
    """Issue 10: each of these crashed primd or stopped its learning; now each is counted once, exactly."""
    s = run_in_namespace(sys.executable, HELPER.parent / "faults.py", "hostile")
    assert s["alive_after_hostile"] and s["exit"] == 0, s["stderr"]
    assert s["outcomes"] == s["sent_input"], s  # every input packet counted once, none lost on the way
    assert s["dropped"] == 2                     # 50,000,000 joints; a name of length 0
    assert s["rejected"] == 26                   # 1e300 and inf; frame 2^63 - 1
    assert s["handler_errors"] == 0 and s["out_of_order"] == 0 and s["foreign"] == 0
    assert s["restarts"] == 2 and s["missing"] == 0  # 2^63 - 2, then the second replay's 0: no gap, no overflow
    assert s["frames"] == 1 + (1200 - 26) + 1 + 1200 and s["invalid"] >= 1
    assert s["commands"] == s["sent_commands"] and s["refused_commands"] == 3  # 0x80000000, bad resend, unknown
    assert s["segments"] >= 6  # learned from both replays
    err = s["stderr"]
    assert "primd: malformed packet: COMMAND: command_t.command: string 0 has length -2147483648" in err, err
    assert "primd: rejected frame: JOINTS_IN: joint 0" in err and "primd: stream restart: JOINTS_IN" in err
    summary = [line for line in err.splitlines() if line.startswith("primd: stopped (shutdown command)")]
    assert summary and "dropped 2, foreign 0, rejected 26" in summary[0], err


def test_engine_exits_when_the_process_that_started_it_is_killed():
    s = run_in_namespace(sys.executable, HELPER.parent / "faults.py", "orphan")
    assert s["with"]["alive_before"] and s["with"]["gone_after"] is not None and s["with"]["gone_after"] < 2.0, s
    assert s["without"]["alive_before"] and s["without"]["gone_after"] is None, s  # the default: it runs on


def test_engine_refuses_settings_out_of_range_naming_the_setting_the_value_and_the_range(tmp_path):
    from primctl import data
    from primctl.config import Config
    from primctl.live.engine_config import engine_config_text, primd_executable
    from primctl.sources import MarkerOptions, Recording
    from primctl.live.controller import engine_settings

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    settings, kind, body = engine_settings(Recording(data.recording("13_30"), MarkerOptions()), Config())
    text = engine_config_text(settings, kind, "udpm://239.255.76.67:7667?ttl=0", body=body)
    cases = {"segmentation.window_length = 1000000000": "window_length = 1000000000 is out of range [2, 3000]",
             "segmentation.window_length = 1e300": "is out of range for an integer setting",
             "tree.tightness = nan": "tightness = nan is out of range (0, 1)",
             "frames.max_gap = -1": "frames.max_gap = -1 is out of range [0, 100000000]",
             "exit_with_parent = yes": "exit_with_parent = 'yes' is not true or false"}
    for line, message in cases.items():
        key = line.split(" = ")[0]
        kept = [l for l in text.splitlines() if not l.startswith(key + " = ")]
        path = tmp_path / "primd.conf"
        path.write_text("\n".join(kept + [line]) + "\n")
        result = subprocess.run(in_namespace([primd_executable(), path]), capture_output=True, text=True, timeout=60)
        assert result.returncode == 2 and message in result.stderr, (line, result.stderr)


@pytest.mark.parametrize("option", ["--help", "-h"])
def test_primd_help_prints_its_usage_and_exits_0(option):
    # Issue 15: `primd --help` said it could not read a configuration file named --help.
    from primctl.live.engine_config import primd_executable

    result = subprocess.run([primd_executable(), option], capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: primd CONFIG") and "primctl start" in result.stdout
    assert result.stderr == ""
