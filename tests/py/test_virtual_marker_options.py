"""The options of virtual markers (learn, retarget, start, replay --virtual-markers) mean what their help says:
--dropout is the share of marker samples occluded (it hid 25.7 % for 0.3, 65.7 % for 1.0, and took values above
1), --noise-mm a standard deviation (it took -5 and nan); out of range, or given without --virtual-markers (which
silently ignored them), each is a usage error (exit status 2) before anything is read or written."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import run_primctl
from primctl import data
from primctl.kinematics.virtual import occluded
from test_option_ranges import _usage_error

AMC = data.recording("86_01")


@pytest.mark.parametrize("options, named", [
    (["--noise-mm", "-5"], "--noise-mm"),
    (["--noise-mm", "nan"], "--noise-mm"),
    (["--noise-mm", "inf"], "--noise-mm"),
    (["--dropout", "1.0"], "--dropout"),
    (["--dropout", "1.5"], "--dropout"),
    (["--dropout", "-0.1"], "--dropout"),
    (["--dropout", "nan"], "--dropout"),
])
def test_virtual_marker_options_out_of_range_are_usage_errors(tmp_path, options, named):
    kb = tmp_path / "v.db"
    _usage_error(run_primctl("learn", AMC, "--virtual-markers", *options, "--kb", kb, check=False), named)
    assert not kb.exists()  # (it used to be left empty)
    _usage_error(run_primctl("retarget", AMC, "--robot", "g1", "--virtual-markers", *options, "-o",
                             tmp_path / "r.csv", check=False), named)
    _usage_error(run_primctl("start", "--source", AMC, "--virtual-markers", *options, "--no-view", check=False),
                 named)


@pytest.mark.parametrize("option, value", [("--noise-mm", "1"), ("--dropout", "0.1"), ("--seed", "3"),
                                           ("--noise-mm", "0")])
def test_virtual_marker_options_without_virtual_markers_are_refused(tmp_path, option, value):
    kb = tmp_path / "k.db"
    _usage_error(run_primctl("learn", AMC, option, value, "--kb", kb, check=False), option, "--virtual-markers")
    assert not kb.exists()
    _usage_error(run_primctl("retarget", AMC, "--robot", "g1", option, value, "-o", tmp_path / "r.csv",
                             check=False), option, "--virtual-markers")


@pytest.mark.parametrize("share", [0.05, 0.3, 0.7, 0.95])
@pytest.mark.parametrize("length", [1, 10, 12])
def test_the_dropout_is_the_share_of_occluded_samples(share, length):
    # --dropout 0.3 used to hide 25.7 % of the samples (occlusions of 10 frames), 1.0 hid 65.7 %.
    hidden = occluded(6000, 40, share, length, np.random.default_rng(7))
    assert hidden.mean() == pytest.approx(share, abs=0.01)
    assert hidden[length - 1:].mean() == pytest.approx(share, abs=0.01)  # (all the frames that every one can reach)
    if length > 1:  # in occlusions of at least `length` frames: a gap shorter than that is none of them
        column = np.concatenate([[False], hidden[:, 0], [False]]).astype(int)
        edges = np.flatnonzero(np.diff(column))
        gaps = edges[1::2] - edges[::2]
        inside = (edges[::2] > 0) & (edges[1::2] < len(hidden))  # (a gap cut by either end may be shorter)
        assert (gaps[inside] >= length).all()


def test_a_share_of_one_or_more_is_refused_by_the_synthesis_too():
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        occluded(10, 3, 1.0, 10, np.random.default_rng(0))


def test_virtual_markers_of_a_bvh_file_are_refused_naming_it(tmp_path):
    # Virtual markers are placed on the URDF body model from the joint angles of an AMC file (its ASF, or
    # subject 86's); a BVH file's joints were looked up among the ASF's bones: an internal error (KeyError 'Hips').
    from test_marker_input import BVH

    bvh = tmp_path / "take.bvh"
    bvh.write_text(BVH)
    for command in (["learn", bvh, "--virtual-markers", "--report", tmp_path / "r.json"],
                    ["start", "--source", bvh, "--virtual-markers", "--url", "memq://", "--no-view"]):
        result = run_primctl(*command, check=False)
        assert result.returncode == 3, (command, result.returncode, result.stderr)
        message = result.stderr.strip()
        assert message.startswith(f"primctl: {bvh}: ") and "BVH" in message and "\n" not in message, message
    assert not (tmp_path / "r.json").exists()


def test_virtual_markers_of_markers_already_are_refused_not_ignored(tmp_path):
    # `learn take.c3d --virtual-markers --noise-mm 5` learned the capture's own markers, without noise, and
    # `start --source x.mcap --virtual-markers` replayed the recording as it was, both without a word.
    c3d = data.capture("pig_movement")
    log = tmp_path / "joints.lcmlog"
    from test_record import _joint_log
    _joint_log(log, ["PRIMCTL_JOINTS_IN"])
    runs = [["learn", c3d, "--virtual-markers", "--noise-mm", "5", "--report", tmp_path / "r.json"],
            ["retarget", c3d, "--virtual-markers", "--robot", "g1", "-o", tmp_path / "r.csv"],
            ["start", "--source", c3d, "--virtual-markers", "--url", "memq://", "--no-view"],
            ["start", "--source", log, "--virtual-markers", "--url", "memq://", "--no-view"],
            ["replay", c3d, "--virtual-markers", "--url", "memq://"],
            ["replay", log, "--virtual-markers", "--url", "memq://"]]
    for command in runs:
        _usage_error(run_primctl(*command, check=False), "--virtual-markers: for joint-angle files (AMC)")
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "r.csv").exists()
    # Among joint-angle files it is taken for them.
    result = run_primctl("learn", AMC, c3d, "--virtual-markers", "--report", tmp_path / "m.json", check=False)
    assert result.returncode == 0, result.stderr
