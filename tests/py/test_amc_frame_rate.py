"""An AMC file does not say its frame rate: primctl reads it at CMU's 120 Hz unless told another. Some CMU trials
are 60 Hz; a researcher says so with --frame-rate (learn, segment, replay) or --rate (start --source X.amc), and
the recording is then segmented and learned at that rate (its processed rate, the knowledge base's check, the
windows in seconds). A command reading AMC files at the assumed rate says so."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from amc_pieces import every_other_frame
from conftest import run_primctl
from primctl import data
from primctl.config import Config
from primctl.mocap import read_amc, read_motion
from primctl.pipeline.learning import LearningRun


@pytest.fixture()
def take60(tmp_path):
    """Every second frame of the first 2400 frames of 86_09: a 60 Hz trial of 20 s, as t60.amc."""
    path = tmp_path / "t60.amc"
    path.write_text(every_other_frame(data.recording("86_09"), 2400))
    return path


def _segments(report):
    return [(s["start"], s["end"]) for s in json.loads(report.read_text())["segments"]]


def test_read_motion_takes_the_rate_of_an_amc_file(take60):
    assert read_motion(take60).frame_rate == 120.0
    assert read_motion(take60, frame_rate=60.0).frame_rate == 60.0


def test_learn_learns_a_60_hz_trial_at_the_rate_it_is_told(take60, tmp_path):
    # learn had no way to say it: a 60 Hz trial was downsampled as a 120 Hz one (15 processed frames per second
    # taken for 30, every window twice as long in time).
    report = tmp_path / "r.json"
    result = run_primctl("learn", take60, "--frame-rate", "60", "--report", report)
    assert "at 120 Hz" not in result.stderr
    expected = LearningRun(Config())
    expected.learn(read_amc(take60, frame_rate=60.0), str(take60))
    assert _segments(report) == [(s.start, s.end) for s in expected.segments]
    assumed = tmp_path / "assumed.json"
    result = run_primctl("learn", take60, "--report", assumed)
    assert "t60.amc" in result.stderr and "120 Hz" in result.stderr and "--frame-rate" in result.stderr, \
        result.stderr
    assert _segments(assumed) != _segments(report)


def test_a_60_hz_trial_told_its_rate_learns_into_a_120_hz_knowledge_base_and_is_refused_when_not(take60, tmp_path):
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", data.recording("86_01"), "--kb", kb)
    run_primctl("learn", take60, "--frame-rate", "60", "--kb", kb)
    assert "t60.amc" in run_primctl("kb", "info", kb).stdout
    # Told 20 Hz and blocks of one frame, it is processed at 20 Hz, which the knowledge base of 30 Hz refuses.
    # (Told 20 Hz alone it is upsampled to 30 Hz: slower than input.processing_rate, processed at its own rate,
    # it was refused.)
    own_rate = tmp_path / "own_rate.toml"
    own_rate.write_text("[segmentation]\ndownsample = 1\n")
    result = run_primctl("learn", take60, "--frame-rate", "20", "--kb", kb, "--config", own_rate, check=False)
    assert result.returncode == 5 and "t60.amc" in result.stderr and "gives 20" in result.stderr, result.stderr


def test_segment_takes_the_rate(take60, tmp_path):
    report = tmp_path / "s.json"
    run_primctl("segment", take60, "--frame-rate", "60", "--report", report)
    told = _segments(report)
    run_primctl("segment", take60, "--report", report)
    assert _segments(report) != told


def test_frame_rate_is_refused_for_files_that_say_their_own(tmp_path):
    bvh = tmp_path / "t.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n End Site\n"
                   " {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.01\n0 0 0\n1 1 1\n")
    result = run_primctl("learn", bvh, "--frame-rate", "60", "--report", tmp_path / "r.json", check=False)
    assert result.returncode == 2 and "t.bvh" in result.stderr and "--frame-rate" in result.stderr, result.stderr
    for command in (["start", "--source", bvh, "--rate", "60", "--no-view"], ["replay", bvh, "--frame-rate", "60"]):
        result = run_primctl(*command, "--url", "memq://", check=False)
        assert result.returncode == 2 and "t.bvh says its own" in result.stderr, (command, result.stderr)


def test_start_replays_an_amc_file_at_the_rate_given(take60, tmp_path):
    # start --source X.amc --rate 60 was refused: "the frames of X.amc have its own rate" (an AMC has none).
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    from primctl.live.netns import TEST_URL, in_namespace

    result = subprocess.run(in_namespace([sys.executable, "-m", "primctl.cli", "start", "--source", str(take60),
                                          "--rate", "60", "--speed", "0", "--url", TEST_URL, "--no-view"]),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "1200 frames at 60 Hz" in result.stdout + result.stderr, result.stdout


def test_the_python_api_learns_at_the_rate_given(take60):
    import primctl

    told = primctl.learn(take60, frame_rate=60.0)
    expected = LearningRun(Config())
    expected.learn(read_amc(take60, frame_rate=60.0), str(take60))
    assert [(s.start, s.end) for s in told.segments] == [(s.start, s.end) for s in expected.segments]


def test_reports_say_the_rate_and_eval_scores_at_it(take60, tmp_path):
    # A trial learned at 60 Hz was scored at eval's default 120 Hz: the boundary windows widened by 60 frames
    # (1 s, not 0.5 s), the fixed 2 s baseline 4 s long, the latencies halved, without a word.
    report = tmp_path / "r.json"
    run_primctl("learn", take60, "--frame-rate", "60", "--report", report)
    assert json.loads(report.read_text())["frame_rates"] == {str(take60): 60.0}
    labels = tmp_path / "t60.labels12.txt"
    labels.write_text(" ".join(["1"] * 40 + ["3"] * 30 + ["1"] * 30) + "\n")
    told = run_primctl("eval", report, "--labels", labels, "--frame-rate", "60")
    read = run_primctl("eval", report, "--labels", labels)
    assert read.stdout == told.stdout
    assert run_primctl("eval", report, "--labels", labels, "--frame-rate", "120").stdout != told.stdout
    segments = tmp_path / "s.json"
    run_primctl("segment", take60, "--frame-rate", "60", "--report", segments)
    assert json.loads(segments.read_text())["frame_rates"] == {str(take60): 60.0}
    told = run_primctl("eval", "segments", segments, "--labels", labels, "--frame-rate", "60", "--no-baselines")
    read = run_primctl("eval", "segments", segments, "--labels", labels, "--no-baselines")
    assert read.stdout == told.stdout and "60 fps" in read.stdout


def test_eval_of_reports_at_two_rates_or_against_the_rate_given_says_so(take60, tmp_path):
    sixty, other = tmp_path / "a.json", tmp_path / "b.json"
    run_primctl("learn", take60, "--frame-rate", "60", "--report", sixty)
    run_primctl("learn", data.recording("13_29"), "--report", other)
    labels = tmp_path / "t60.labels12.txt"
    labels.write_text(" ".join(["1"] * 100) + "\n")
    result = run_primctl("eval", sixty, other, "--labels", labels, data.CMU / "13_29.labels12.txt", check=False)
    assert result.returncode == 3 and "60 Hz" in result.stderr and "120 Hz" in result.stderr, result.stderr
    result = run_primctl("eval", sixty, "--labels", labels, "--frame-rate", "120")
    assert "warning" in result.stderr and "60 Hz" in result.stderr, result.stderr


def test_show_segments_draws_a_report_at_the_rate_it_says(take60, tmp_path):
    report = tmp_path / "r.json"
    run_primctl("learn", take60, "--frame-rate", "60", "--report", report)
    drawn = run_primctl("show", "segments", report, "-o", tmp_path / "a.svg")
    told = run_primctl("show", "segments", report, "--frame-rate", "60", "-o", tmp_path / "b.svg")
    assert drawn.returncode == told.returncode == 0
    assert (tmp_path / "a.svg").read_bytes() == (tmp_path / "b.svg").read_bytes()
    run_primctl("show", "segments", report, "--frame-rate", "120", "-o", tmp_path / "c.svg")
    assert (tmp_path / "c.svg").read_bytes() != (tmp_path / "b.svg").read_bytes()


def test_retarget_takes_the_rate_of_an_amc_file(take60, tmp_path):
    # retarget had no --frame-rate: a 60 Hz trial's trajectory was timed at 120 Hz, the robot's velocity limits
    # per frame half what they are.
    output = tmp_path / "g1.csv"
    result = run_primctl("retarget", take60, "--frame-rate", "60", "--robot", "g1", "-o", output)
    assert "1200 frames at 60 Hz" in result.stderr, result.stderr
    times = [line.split(",")[0] for line in output.read_text().splitlines()[1:3]]
    assert [float(t) for t in times] == [0.0, 1 / 60]
