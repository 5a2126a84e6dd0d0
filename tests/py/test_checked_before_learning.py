"""Every input and output of `learn` is checked before anything is learned: a report that cannot be written, a
recording missing at the end of the list or a knowledge base that refuses the input used to be found after the
knowledge base had changed. Now each is refused first, and a knowledge base that is refused is left byte for
byte as it was (docs/primitives.md)."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys

import pytest

from amc_pieces import first_frames
from conftest import run_primctl
from primctl import data
from primctl.live.netns import TEST_URL, in_namespace


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture()
def take(tmp_path):
    """s.amc (the first 600 frames of 86_01) with its skeleton s.asf beside it."""
    path = tmp_path / "s.amc"
    path.write_text(first_frames(data.recording("86_01"), 600))
    shutil.copy(data.CMU / "86.asf", tmp_path / "s.asf")
    return path


def test_a_report_that_cannot_be_written_is_said_before_learning(take, tmp_path):
    (tmp_path / "adir").mkdir()
    result = run_primctl("learn", take, "--kb", tmp_path / "late.db", "--report", tmp_path / "adir", check=False)
    assert result.returncode == 7 and "adir" in result.stderr and "folder" in result.stderr, result.stderr
    assert "learned" not in result.stderr and not (tmp_path / "late.db").exists()
    (tmp_path / "file").write_text("")
    result = run_primctl("learn", take, "--kb", tmp_path / "late.db", "--report", tmp_path / "file" / "r.json",
                         check=False)
    assert result.returncode == 7 and "not a folder" in result.stderr, result.stderr
    assert not (tmp_path / "late.db").exists()


def test_a_recording_missing_at_the_end_of_the_list_is_said_before_learning(take, tmp_path):
    result = run_primctl("learn", take, tmp_path / "no_such.amc", "--kb", tmp_path / "late2.db", "--report",
                         tmp_path / "l2.json", check=False)
    assert result.returncode == 3 and "no_such.amc" in result.stderr, result.stderr
    assert "learned" not in result.stderr and not (tmp_path / "late2.db").exists()
    assert not (tmp_path / "l2.json").exists()


@pytest.fixture()
def numbered(tmp_path):
    """n.amc: the same frames as `take` with no skeleton beside it (its degrees of freedom numbered: lfemur.0)."""
    path = tmp_path / "n.amc"
    path.write_text(first_frames(data.recording("86_01"), 600))
    return path


def test_a_knowledge_base_of_another_layout_is_left_byte_identical(numbered, tmp_path):
    kb = tmp_path / "w.db"
    run_primctl("learn", numbered, "--kb", kb)  # joint angles: the AMC's channels, numbered without its skeleton
    before = _digest(kb)
    sessions = run_primctl("kb", "info", kb).stdout.count("session")
    # Virtual markers are learned through the IK: the body model's joint channels, named, in another order.
    result = run_primctl("learn", numbered, "--virtual-markers", "--kb", kb, check=False)
    assert result.returncode == 5 and "w.db" in result.stderr and "cannot be learned into it" in result.stderr, \
        result.stderr
    assert _digest(kb) == before
    assert run_primctl("kb", "info", kb).stdout.count("session") == sessions


def test_a_layout_refusal_says_where_the_channels_differ(numbered, tmp_path):
    # The refusal listed the knowledge base's joints, sorted, and said "in another order or layout": for joint
    # angles against the IK's channels the two lists are the same joints, and nothing said what differed. (Named
    # the same, they are now taken by name: test_channel_order.py.)
    kb = tmp_path / "w.db"
    run_primctl("learn", numbered, "--kb", kb)
    result = run_primctl("learn", numbered, "--virtual-markers", "--kb", kb, check=False)
    assert result.returncode == 5, result.stderr
    assert "of the channels lowerback.0, lowerback.1, lowerback.2," in result.stderr, result.stderr
    assert "(the recording has lfemur.rz, lfemur.ry, lfemur.rx," in result.stderr and "--asf" in result.stderr


def test_start_refuses_a_knowledge_base_of_another_layout_before_saying_it_continues_it(numbered, tmp_path):
    # `start --source lcm --kb KB` (marker frames, the IK's channels) on a knowledge base of joint angles printed
    # "continuing from KB: 8 groups, ..." and then refused it.
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    kb = tmp_path / "w.db"
    run_primctl("learn", numbered, "--kb", kb)
    before = _digest(kb)
    result = subprocess.run(in_namespace([sys.executable, "-m", "primctl.cli", "start", "--source", "lcm", "--url",
                                          TEST_URL, "--kb", kb, "--no-view"]),
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 5 and "cannot be learned into it" in result.stderr, result.stderr
    assert "continuing" not in result.stdout + result.stderr, result.stdout
    assert "(the stream has lfemur.rz, lfemur.ry" in result.stderr  # (not "the recording")
    assert _digest(kb) == before
