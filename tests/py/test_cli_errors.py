"""Command-line arguments and moments a hostile user found that still ended in a traceback or an internal error:
each must be one line 'primctl ...' with its exit status, refused before anything starts."""

import os
import signal
import stat
import subprocess
import sys
import time

import pytest
from conftest import run_primctl

from primctl import data
from primctl.live.netns import in_namespace


@pytest.mark.parametrize("args,needle", [
    (["replay", "x.amc", "--speed", "1e-300"], "--speed: 1e-300 is too slow"),   # OverflowError, exit 70
    (["replay", "x.amc", "--speed", "-1"], "--speed: -1 is out of range [0, 1000]"),  # was accepted
    (["replay", "x.amc", "--speed", "nan"], "--speed: nan is out of range"),     # was accepted
    (["start", "--rate", "nan"], "--rate: nan is out of range [1, 10000]"),      # ValueError, exit 70
    (["start", "--rate", "0"], "--rate: 0 is out of range [1, 10000]"),          # was accepted
    (["start", "--prefix", "A" * 300], "is not a channel prefix: 1 to 53"),      # "LCM Error: channel name too long"
    (["replay", "x.amc", "--prefix", "bad prefix"], "is not a channel prefix"),
    # a log file or memq cannot carry the engine's messages back: 57 s, then "no status from the engine", exit 1
    (["start", "--url", "file:///tmp/x.log", "--no-view"], "needs a bus both share (udpm, mpudpm, tcpq), not file://"),
    (["start", "--url", "memq://", "--no-view"], "not memq://"),
    (["start", "--realtime-priority", "150"], "--realtime-priority: 150 is out of range [0, 99]"),
])
def test_absurd_arguments_are_refused_before_anything_starts(args, needle):
    result = run_primctl(*args, check=False)
    assert result.returncode == 2, result.stderr
    assert needle in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_an_address_lcm_cannot_use_is_an_engine_error_not_an_internal_one(tmp_path):
    # udpm://999.1.1.1 passes the URL's form but LCM cannot open it: RuntimeError, exit 70 (start and replay).
    if os.geteuid() != 0:
        pytest.skip("needs root and unshare to make a private network namespace")
    url = "udpm://999.1.1.1:7667?ttl=0"
    for args in (["start", "--url", url, "--no-view"], ["replay", str(data.recording("13_30")), "--url", url]):
        result = subprocess.run(in_namespace([sys.executable, "-m", "primctl.cli", *args]), capture_output=True,
                                text=True, timeout=120)
        assert result.returncode == 6, result.stderr
        assert "LCM cannot use udpm://999.1.1.1:7667?ttl=0" in result.stderr and "Traceback" not in result.stderr


def test_names_that_are_not_utf8_are_escaped_or_refused_not_an_internal_error(tmp_path):
    # A --kb name in another encoding crashed recording the command line (UnicodeEncodeError, exit 70) and left
    # the file behind; so did `start --source` of such a file.
    kb = os.fsdecode(bytes(tmp_path) + b"/kb\xfe.sqlite")
    result = run_primctl("learn", data.recording("13_30"), "--kb", kb, check=False)
    assert result.returncode == 0, result.stderr
    from primctl.kb.store import open_knowledge_base
    handle = open_knowledge_base(kb)
    assert "kb\\xfe.sqlite" in handle.sessions()[0]["command"]
    handle.close()
    odd = os.fsdecode(bytes(tmp_path) + b"/take\xff.amc.gz")
    os.symlink(data.recording("13_30"), odd)
    result = run_primctl("start", "--source", odd, "--no-view", "--kb", tmp_path / "live.sqlite", check=False)
    assert result.returncode == 2 and "must be printable UTF-8 text" in result.stderr, result.stderr
    assert not (tmp_path / "live.sqlite").exists()


def test_ctrl_c_twice_while_learning_is_still_one_line(tmp_path):
    # The second Ctrl-C landed while the first was being reported (in the error path's imports): a traceback.
    recordings = [str(data.recording(name)) for name in data.DEMO_RECORDINGS]
    for k, gap in enumerate((0.005, 0.01, 0.02)):
        learn = subprocess.Popen([sys.executable, "-m", "primctl.cli", "learn", *recordings,
                                  "--kb", str(tmp_path / f"kb{k}.sqlite")],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        first = learn.stderr.readline()  # the first progress line: learning is under way
        assert first.startswith("[1/"), first
        learn.send_signal(signal.SIGINT)
        time.sleep(gap)
        learn.send_signal(signal.SIGINT)
        out, err = learn.communicate(timeout=60)
        assert learn.returncode == 130, err
        assert "Traceback" not in err and "interrupted" in err, err


def test_a_reader_leaving_the_output_early_is_not_an_error_message(tmp_path):
    # `primctl kb info KB | head -3` printed "primctl: Broken pipe" and exit 7.
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", data.recording("13_30"), "--kb", kb)
    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader has left before the first line: every write fails (EPIPE)
    result = subprocess.run([sys.executable, "-m", "primctl.cli", "kb", "info", str(kb)], stdout=write_end,
                            stderr=subprocess.PIPE, text=True, timeout=60)
    os.close(write_end)
    assert result.returncode == 141, result.stderr
    assert result.stderr == "", result.stderr


def test_show_keeps_the_exit_status_of_a_knowledge_base_error(tmp_path):
    # show turned every ValueError (a damaged or missing knowledge base included) into "bad arguments", exit 2.
    result = run_primctl("show", "tree", "--kb", tmp_path / "none.sqlite", "-o", tmp_path / "t.svg", check=False)
    assert result.returncode == 5, result.stderr


def test_start_runs_its_engine_at_the_real_time_priority_asked_for(tmp_path):
    # The engine's receiving thread at SCHED_FIFO: what keeps a busy machine from losing frames (docs/live.md).
    if os.geteuid() != 0:
        pytest.skip("needs root: a private network namespace, and SCHED_FIFO")
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", str(data.recording("13_30")), "--speed", "0",
               "--no-view", "--url", "udpm://239.255.76.67:7667?ttl=0", "--realtime-priority", "10"]
    result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "real-time priority 10" in result.stdout and "cannot run at real-time priority" not in result.stdout, \
        result.stdout[-2000:]


def test_start_refuses_an_option_of_the_other_kind_of_source():
    # `start --source FILE --joints-like F` and `start --source lcm --virtual-markers` ran with the option
    # ignored without a word. (memq:// so that nothing reaches a bus, whatever happens: start refuses it later.)
    amc = str(data.recording("86_01"))
    result = run_primctl("start", "--source", amc, "--joints-like", amc, "--url", "memq://", "--no-view",
                         check=False)
    assert result.returncode == 2 and "--joints-like" in result.stderr and "for --source lcm only" in \
        result.stderr, result.stderr
    result = run_primctl("start", "--source", "lcm", "--virtual-markers", "--url", "memq://", "--no-view",
                         check=False)
    assert result.returncode == 2 and "--virtual-markers: for a joint-angle file replayed as markers" in \
        result.stderr, result.stderr
    # Each in its place is still taken: the bus check after the source comes next.
    result = run_primctl("start", "--source", amc, "--virtual-markers", "--url", "memq://", "--no-view",
                         check=False)
    assert result.returncode == 2 and "needs a bus both share" in result.stderr, result.stderr


def test_start_refuses_the_timing_options_of_the_other_kind_of_source():
    # `start --source FILE --rate 200` and `start --source lcm --speed 5` ran with the option ignored without a
    # word: a file is replayed at its own frame rate, a listening session takes the stream as it comes; a
    # --joints-like recording times the joint frames listened to. (An AMC file does not say its rate: --rate says
    # it, tests/py/test_amc_frame_rate.py; a BVH file says its own.)
    amc = str(data.recording("86_01"))
    for options, named in ((["--rate", "60"], "--rate 60"),
                           (["--source", "lcm", "--speed", "5"], "--speed 5")):
        result = run_primctl("start", *options, "--url", "memq://", "--no-view", check=False)
        assert result.returncode == 2 and f"primctl: {named}: " in result.stderr, (options, result.stderr)
    # Each in its place is still taken: the bus check after the source comes next.
    for options in (["--source", amc, "--speed", "5"], ["--source", "lcm", "--rate", "200"],
                    ["--source", amc, "--rate", "60"], ["--source", "lcm", "--joints-like", amc, "--rate", "60"]):
        result = run_primctl("start", *options, "--url", "memq://", "--no-view", check=False)
        assert result.returncode == 2 and "needs a bus both share" in result.stderr, (options, result.stderr)


def test_start_refuses_the_live_view_s_options_without_the_live_view():
    # `start --no-view --linger` ended with the session (nothing to linger on) and `--no-view --view-port N`
    # served nothing, both without a word.
    for options, named in ((["--linger"], "--linger"), (["--view-port", "9000"], "--view-port"),
                           (["--linger", "--view-port", "9000"], "--linger and --view-port")):
        result = run_primctl("start", "--no-view", *options, "--url", "memq://", check=False)
        assert result.returncode == 2 and f"primctl: {named}: for the live view" in result.stderr, \
            (options, result.stderr)
    result = run_primctl("start", "--no-view", "--url", "memq://", check=False)
    assert result.returncode == 2 and "needs a bus both share" in result.stderr, result.stderr


def test_start_says_why_foxglove_is_not_served_from_an_isolated_session():
    # It said "--foxglove serves on this machine's bus: not with --isolated": Foxglove's server listens on
    # 127.0.0.1, not on the bus; what keeps it out of reach is the private namespace --isolated runs the session in.
    result = run_primctl("start", "--isolated", "--foxglove", check=False)
    assert result.returncode == 2, result.stderr
    assert ("primctl: --foxglove: its server would listen inside --isolated's private network namespace, out of "
            "Foxglove's reach on this machine") in result.stderr, result.stderr


def test_sigterm_while_learning_ends_as_ctrl_c_does_saying_what_the_knowledge_base_keeps(tmp_path):
    # A batch scheduler's time limit, `timeout` or `kill` send SIGTERM: learn and demo were ended by it without a
    # word (exit status 143), where Ctrl-C says what the knowledge base keeps.
    recordings = [str(data.recording(name)) for name in data.DEMO_RECORDINGS]
    kb = tmp_path / "kb.sqlite"
    learn = subprocess.Popen([sys.executable, "-m", "primctl.cli", "learn", *recordings, "--kb", str(kb)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = learn.stderr.readline()  # the first progress line: learning is under way
    assert first.startswith("[1/"), first
    learn.send_signal(signal.SIGTERM)
    out, err = learn.communicate(timeout=60)
    assert learn.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("primctl: interrupted") and str(kb) in last and "Traceback" not in err, err


@pytest.mark.parametrize("command,status", [
    (["learn", "{fifo}"], 3),
    (["learn", "{amc}", "--config", "{fifo}"], 3),
    (["kb", "info", "{fifo}"], 5),
    (["learn", "{amc}", "--kb", "{fifo}"], 5),
])
def test_a_fifo_given_as_an_input_is_refused_at_once_not_waited_on(tmp_path, command, status):
    # Reading a named pipe waits for a writer: `learn fifo.amc` and `kb info FIFO` waited forever.
    fifo = tmp_path / "pipe.amc"
    os.mkfifo(fifo)
    args = [a.format(fifo=fifo, amc=data.recording("13_30")) for a in command]
    result = subprocess.run([sys.executable, "-m", "primctl.cli", *args], capture_output=True, text=True, timeout=60)
    assert result.returncode == status, result.stderr
    assert "FIFO" in result.stderr and "Traceback" not in result.stderr
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)  # left as it was


def test_an_option_not_given_is_no_input_to_check():
    # demo passes --config as given, None without it: the check for FIFOs ended in a TypeError (exit 70).
    from primctl.commands.common import refuse_overwriting_inputs

    refuse_overwriting_inputs([("--config", None)], [("--output", None)])


def test_start_refuses_a_marker_capture_as_the_layout_of_joint_frames():
    # `start --source lcm --joints-like take.c3d` listened to marker frames (in the capture's marker set), not to
    # joint frames, without a word.
    c3d = str(data.CAPTURES / "pig_static.c3d")
    result = run_primctl("start", "--source", "lcm", "--joints-like", c3d, "--url", "memq://", "--no-view",
                         check=False)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == (f"primctl: --joints-like {c3d}: a marker capture; the layout of joint frames is "
                                     f"a joint-angle recording's (AMC, BVH); to listen to markers, leave "
                                     f"--joints-like out"), result.stderr


def test_spy_without_a_display_says_so_before_starting_lcm_spy():
    # On a headless machine (a robot's computer over ssh) `primctl spy` started lcm-spy, which scanned its
    # classpath and died in a 20-line Java trace ("java.awt.HeadlessException: No X11 DISPLAY variable was set")
    # with exit status 1. It is a window: said before anything is started, with what records the bus instead.
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    result = subprocess.run([sys.executable, "-m", "primctl.cli", "spy", "--url", "memq://"], capture_output=True,
                            text=True, env=env, timeout=60)
    assert result.returncode == 2, result.stderr
    assert "primctl: spy: lcm-spy is a window and there is no display here (DISPLAY is not set)" in result.stderr
    assert "xvfb-run" in result.stderr and "primctl record" in result.stderr
    assert "HeadlessException" not in result.stderr and "lcm-spy with" not in result.stderr, result.stderr
