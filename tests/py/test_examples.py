"""The examples of a lab's own programs on primctl's bus (examples/), run as a user runs them, in a private
network namespace: a capture bridge streaming a real capture's markers as its lab has them (Z up, labels with
the subject's prefix) and a robot's program listening to the engine's events."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from primctl import data
from primctl.kinematics.markerset import MARKER_SETS
from primctl.live.netns import TEST_URL, in_namespace
from conftest import REPO

# examples/cpp/listen_events.cpp, built with the tests (scripts/build.sh)
LISTEN_CPP = REPO / "build" / "editable" / "examples" / "listen_events"


def test_a_lab_bridge_streams_a_capture_the_engine_learns_and_a_program_hears_its_events(tmp_path):
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    assert LISTEN_CPP.is_file(), f"{LISTEN_CPP} is built with the tests: bash scripts/build.sh"
    labels = tmp_path / "labels.toml"  # the capture labels its markers "male:LFHD": named for the CMU 41 set
    labels.write_text("[labels]\n" + "".join(f'"male:{name}" = "{name}"\n' for name in MARKER_SETS["cmu41"]))
    python, url = sys.executable, f"'{TEST_URL}'"
    script = f"""
{python} -m primctl.cli start --source lcm --url {url} --marker-set cmu41 --label-map {labels} --up-axis z \\
    --no-view --kb kb.sqlite > engine.out 2>&1 &
ENGINE=$!
for i in $(seq 600); do grep -q "listening for" engine.out && break; sleep 0.1; done
{python} {REPO}/examples/listen_events.py --url {url} > events.out 2>&1 &
LISTENER=$!
{LISTEN_CPP} {url} > events_cpp.out 2>&1 &
LISTENER_CPP=$!
sleep 0.5
{python} {REPO}/examples/stream_markers.py {data.capture("cmu_135_02")} --url {url} --speed 4
sleep 2
kill -INT $ENGINE; wait $ENGINE; echo "engine exit $?"
kill -INT $LISTENER $LISTENER_CPP; wait $LISTENER; wait $LISTENER_CPP
cat engine.out; echo "=== python"; cat events.out; echo "=== c++"; cat events_cpp.out
"""
    result = subprocess.run(in_namespace(["sh", "-c", script]), capture_output=True, text=True, timeout=300,
                            cwd=tmp_path)
    out = result.stdout
    assert "sent 1800 frames of 41 markers at 480 Hz on PRIMCTL_MARKERS" in out, out + result.stderr
    assert "engine exit 0" in out and "markers on the bus: 41 of the cmu41 set's 41 in the first frame" in out, out
    assert "warning" not in out, out  # the labels renamed, the lab's Z up turned: nothing to say
    events, events_cpp = (part.splitlines() for part in out.split("=== python")[1].split("=== c++"))
    heard = {int(line.split()[1].rstrip(":")) for line in events if line.startswith("segment ")}
    assert any(line.startswith("new primitive ") for line in events), out
    # What the program heard is what the engine saved, segment by segment.
    from primctl.kb.store import open_knowledge_base

    kb = open_knowledge_base(tmp_path / "kb.sqlite")
    try:
        saved = {row["number"] for row in kb.segment_rows()}
    finally:
        kb.close()
    assert len(saved) >= 3 and heard == saved, out
    # The C++ program heard the same, line for line (its counts line aside).
    assert [line for line in events_cpp if line.strip()] == [line for line in events if line.strip()], out


@pytest.mark.parametrize("speed", ["0", "-2", "nan", "fast"])
def test_the_lab_bridge_refuses_a_speed_that_is_no_rate(tmp_path, speed):
    # --speed 0 sent the first frame, then failed dividing by zero; a negative one sent every frame at once,
    # saying a rate of -240 Hz.
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    command = [sys.executable, str(REPO / "examples" / "stream_markers.py"), str(data.capture("cmu_135_02")),
               "--url", TEST_URL, "--speed", speed]
    result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert result.returncode == 2 and "--speed" in result.stderr and "more than 0" in result.stderr, result.stderr
    assert "sent" not in result.stdout and "Traceback" not in result.stderr


@pytest.mark.parametrize("seconds", ["0", "-1", "soon", "nan"])
def test_the_event_listeners_refuse_a_duration_that_is_no_time(tmp_path, seconds):
    # --seconds 0 (or -1, nan) stopped the Python listener at once, having heard nothing, where the C++ one,
    # reading any of them (and "soon") as 0, listened until Ctrl-C: both now refuse it as a usage error.
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    assert LISTEN_CPP.is_file(), f"{LISTEN_CPP} is built with the tests: bash scripts/build.sh"
    for command in ([sys.executable, str(REPO / "examples" / "listen_events.py"), "--url", TEST_URL, "--seconds",
                     seconds], [str(LISTEN_CPP), TEST_URL, seconds]):
        result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=20, cwd=tmp_path)
        assert result.returncode == 2 and "more than 0" in result.stderr, (command, result.stderr)
        assert "heard" not in result.stdout, command


def test_the_lab_bridge_sends_a_capture_s_zero_positions_as_hidden(tmp_path):
    # Exporters (Motive's, older Vicon ones) write a gap as (0, 0, 0) with a residual of 0, which primctl's reader
    # takes as a gap: the bridge sent it as a seen marker at the lab's origin, an outlier the IK fitted to.
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    import c3d
    import numpy as np

    writer = c3d.Writer(point_rate=100.0, point_units="mm  ")
    writer.set_point_labels(["LFHD", "RFHD"])
    frames = []
    for k in range(3):
        points = np.zeros((2, 5), dtype=np.float32)
        points[0, :3] = [100.0, 200.0, 1700.0 + k]  # seen; RFHD's row stays zeros: a gap, residual 0
        frames.append((points, np.zeros((0, 0), dtype=np.float32)))
    writer.add_frames(frames)
    capture = tmp_path / "gaps.c3d"
    with open(capture, "wb") as handle:
        writer.write(handle)
    listener = tmp_path / "listen.py"
    listener.write_text(f"""import lcm
from primctl_msgs import marker_frame_t
bus, got = lcm.LCM({TEST_URL!r}), []
bus.subscribe("PRIMCTL_MARKERS", lambda c, d: got.append(marker_frame_t.decode(d)))
while len(got) < 3:
    bus.handle_timeout(5000)
for m in got:
    print(m.names, list(m.valid), [round(v, 4) for v in m.positions[0]])
""")
    script = (f"{sys.executable} {listener} > got.txt & L=$!; sleep 0.5; {sys.executable} "
              f"{REPO / 'examples' / 'stream_markers.py'} {capture} --url '{TEST_URL}' --speed 10; wait $L; "
              f"cat got.txt")
    result = subprocess.run(in_namespace(["sh", "-c", script]), capture_output=True, text=True, timeout=120,
                            cwd=tmp_path)
    lines = result.stdout.splitlines()
    assert "sent 3 frames of 2 markers at 1000 Hz on PRIMCTL_MARKERS" in lines, result.stdout + result.stderr
    heard = [line for line in lines if line.startswith("[")]
    assert heard == [f"['LFHD', 'RFHD'] [True, False] [0.1, 0.2, {1.7 + k / 1000:.4g}]" for k in range(3)], heard


def test_the_documented_lcm_gen_command_makes_types_a_lab_program_compiles(tmp_path):
    # examples/cpp/listen_events.cpp said a lab's build makes the types with `lcm-gen --cpp lcmtypes/*.lcm`:
    # lcm-gen's default C++ (c++98) declares joint_frame_t's and marker_frame_t's MAX_ABS_POSITION as
    # `static const double ... = 1e4`, which no C++ compiler takes ("'constexpr' needed"), so a program hearing
    # the joint or marker frames did not compile. docs/live.md gives the command; run as written, it must make
    # C++ that compiles with every type, Python that decodes, and Java that javac compiles against lcm.jar.
    import re
    import shlex

    import lcm

    text = (REPO / "docs" / "live.md").read_text()
    commands = re.findall(r"^(lcm-gen .*lcmtypes/\*\.lcm)$", text, re.MULTILINE)
    assert len(commands) == 1, commands
    assert commands[0] in (REPO / "examples" / "cpp" / "listen_events.cpp").read_text()
    lcm_gen = shutil.which("lcm-gen", path=os.path.dirname(sys.executable))
    argv = [lcm_gen] + [word for word in shlex.split(commands[0])[1:] if not word.endswith("*.lcm")]
    subprocess.run(argv + sorted(str(p) for p in (REPO / "lcmtypes").glob("*.lcm")), cwd=tmp_path, check=True)
    headers = sorted((tmp_path / "primctl_msgs").glob("*.hpp"))
    assert len(headers) == len(list((REPO / "lcmtypes").glob("*.lcm")))
    unit = tmp_path / "all_types.cpp"
    unit.write_text("".join(f'#include "primctl_msgs/{h.name}"\n' for h in headers) +
                    "int main() { primctl_msgs::joint_frame_t j; return j.MAX_ABS_POSITION > 0 ? 0 : 1; }\n")
    compiled = subprocess.run(["c++", "-std=c++17", "-fsyntax-only", "-I", str(tmp_path), str(unit)],
                              capture_output=True, text=True)
    assert compiled.returncode == 0, compiled.stderr[-3000:]
    decoded = subprocess.run([sys.executable, "-c", "import primctl_msgs as m; f = m.marker_frame_t(); "
                              "f.num_markers, f.names, f.positions, f.valid = 2, ['a', 'b'], [[1, 2, 3]] * 2, "
                              "[True, False]; print(m.marker_frame_t.decode(f.encode()).valid)"],
                             cwd=tmp_path, capture_output=True, text=True, env={**os.environ, "PYTHONPATH": ""})
    assert decoded.stdout.strip() == "[True, False]", decoded.stderr
    javac, jar = shutil.which("javac"), Path(lcm.__file__).parents[1] / "share" / "java" / "lcm.jar"
    if javac is None or not jar.is_file():
        pytest.skip("needs javac and the lcm wheel's lcm.jar")
    sources = sorted(str(p) for p in (tmp_path / "primctl_msgs").glob("*.java"))
    assert len(sources) == len(headers)
    subprocess.run([javac, "-nowarn", "-cp", str(jar), "-d", str(tmp_path / "classes"), *sources], check=True)
