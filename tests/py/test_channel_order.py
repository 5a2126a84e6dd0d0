"""A knowledge base learned from joint angles (an AMC: its skeleton's bones, each bone's dofs rx ry rz, degrees)
continued from markers (the IK: the body model's joints, each bone's rz ry rx, radians), and the other way round:
the same joints and degrees of freedom by name are taken in the order the knowledge base recorded, offline and
in primd (the core's segmenter reads its input columns in the order segmentation.channels lists), each stream's
angles scaled to radians; channels that are not the same by name are refused, naming them (docs/kinematics.md,
"One knowledge base from joint angles and markers")."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import run_primctl
from primctl import data
from primctl.kb import store
from primctl.kb.store import KnowledgeBaseError, open_knowledge_base
from primctl.mocap import read_motion

AMC = data.CAPTURES / "cmu_135_02.amc.gz"
C3D = data.CAPTURES / "cmu_135_02.c3d"


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _kb(path):
    """(segment rows, recorded channels, angle scale) of a knowledge base."""
    kb = open_knowledge_base(path)
    try:
        return kb.segment_rows(), kb.meta("channels"), kb.meta("angle_scale")
    finally:
        kb.close()


def test_the_same_channels_in_another_order_are_taken_by_name():
    channel_order = store.channel_order
    held = ["lowerback.rx", "lowerback.ry", "lowerback.rz", "ltibia.rx", "lfemur.rx", "lfemur.rz"]
    given = ["lfemur.rz", "lfemur.rx", "ltibia.rx", "lowerback.rz", "lowerback.ry", "lowerback.rx"]
    order = channel_order("kb: holds primitives", held, "take.c3d", given)
    assert [given[k] for k in order] == held
    # A joint of one channel numbered on one side (an AMC read without its skeleton) is that channel.
    order = channel_order("kb", ["ltibia.0", "lfemur.rx"], "take.c3d", ["lfemur.rx", "ltibia.rx"])
    assert order == [1, 0]
    # Both in one order, one side numbered: by position, as before.
    assert channel_order("kb", ["lfemur.0", "lfemur.1"], "t.amc", ["lfemur.rz", "lfemur.ry"]) == [0, 1]


def test_channels_that_are_not_the_same_by_name_are_refused_naming_them():
    channel_order = store.channel_order
    with pytest.raises(KnowledgeBaseError, match=r"kb: holds primitives of the channels lfemur\.ry, which take\.c3d "
                                                 r"does not give \(the recording has lfemur\.rx instead\); "
                                                 r"it cannot be learned into it"):
        channel_order("kb: holds primitives", ["lfemur.rz", "lfemur.ry"], "take.c3d", ["lfemur.rx", "lfemur.rz"])
    # A single-channel joint's dof is a dof: ltibia.rz is not ltibia.rx.
    with pytest.raises(KnowledgeBaseError, match=r"ltibia\.rx.*ltibia\.rz instead"):
        channel_order("kb", ["ltibia.rx", "lfemur.rx"], "lcm udpm://x", ["lfemur.rx", "ltibia.rz"])
    # Numbered degrees of freedom in another order cannot be matched: the skeleton is asked for.
    with pytest.raises(KnowledgeBaseError, match=r"lfemur\.0, lfemur\.1, .*into another knowledge base"):
        channel_order("kb", ["lfemur.0", "lfemur.1", "ltibia.0"], "take.c3d", ["ltibia.rx", "lfemur.rz", "lfemur.ry"])
    with pytest.raises(KnowledgeBaseError, match=r"\(the recording has lfemur\.1, lfemur\.0 instead\) .*give its "
                                                 r"ASF with --asf\)"):
        channel_order("kb", ["ltibia.rx", "lfemur.rz", "lfemur.ry"], "t.amc", ["lfemur.1", "lfemur.0", "ltibia.0"])
    with pytest.raises(KnowledgeBaseError, match=r"of 2 channels, s\.amc gives 1 .*\(lfemur has 2 channels there"):
        channel_order("kb", ["lfemur.rz", "lfemur.ry"], "s.amc", ["lfemur.rz"])


def test_the_bundled_amc_is_read_with_its_subject_s_skeleton_beside_it():
    # cmu_135_02.amc.gz's skeleton is cmu_135.asf beside it: only cmu_135_02.asf and cmu.asf were looked for, and
    # its degrees of freedom were read numbered (lfemur.0), which no stream of named ones can be matched with.
    motion = read_motion(AMC)
    assert motion.skeleton is not None and os.path.basename(motion.skeleton.path) == "cmu_135.asf"
    assert "lfemur.rx" in motion.channel_names and "lfemur.0" not in motion.channel_names


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    """Subject 135 calibrated on the take's first 10 s, as the docs use a C3D file (README, example 5)."""
    out = tmp_path_factory.mktemp("subject") / "s135"
    run_primctl("calibrate", C3D, "--frames", "0:1200", "-o", out)
    return out


@pytest.fixture(scope="module")
def amc_kb(tmp_path_factory):
    """A knowledge base learned from the take's AMC alone (its ASF beside it: the dofs named)."""
    kb = tmp_path_factory.mktemp("amc") / "kb.sqlite"
    run_primctl("learn", AMC, "--kb", kb)
    return kb


def _history(rows):
    return [(r["number"], r["session"], r["source"], r["start"], r["end"], r["node"], r["recognized"]) for r in rows]


def _alike(rows, earlier):
    """Of the segments `rows` adds to the knowledge base whose segments were `earlier`: how many were placed in the
    primitive (not the root) that the AMC's segment overlapping them most is in now, and how many were recognised
    into a primitive the AMC had formed."""
    amc, added = rows[:len(earlier)], rows[len(earlier):]
    formed = {r["final_node"] for r in earlier} - {0}
    same = 0
    for row in added:
        overlap = [(min(row["end"], a["end"]) - max(row["start"], a["start"]), a) for a in amc]
        best = max(overlap, key=lambda pair: pair[0])[1]
        same += row["node"] == best["final_node"] != 0
    return same, sum(1 for r in added if r["recognized"] and r["node"] in formed), added


def test_the_c3d_of_a_take_learns_into_the_knowledge_base_of_its_amc(amc_kb, subject, tmp_path):
    # Refused (exit 5): "holds primitives of the joints [...] in another order or layout than cmu_135_02.c3d (its
    # channel 1 is lowerback.rx, the recording's lfemur.rz)", and the angle unit after it. The IK's channels are
    # the AMC's by name: taken in the order the knowledge base recorded, in radians as the AMC's degrees become.
    kb = tmp_path / "kb.sqlite"
    shutil.copy(amc_kb, kb)
    before, channels, scale = _kb(kb)
    result = run_primctl("learn", C3D, "--subject", subject, "--kb", kb, check=False)
    assert result.returncode == 0, result.stderr
    after, channels_after, scale_after = _kb(kb)
    assert channels_after == channels and channels[:2] == ["lowerback.rx", "lowerback.ry"] and len(channels) == 44
    assert scale_after == scale == pytest.approx(np.pi / 180)
    assert _history(after[:len(before)]) == _history(before)  # nothing learned is lost
    # The same take through the markers: most of its segments fall in the primitive of the AMC's segment at the
    # same time (measured 7 of 10 with the trunk and head markers' places, as with the trunk's alone, 6 before them; 0
    # of 10 with the IK's channels taken in their own order, 10 of 10 for the AMC learned again), and some are
    # recognised into primitives the AMC formed.
    same, recognised, added = _alike(after, before)
    assert len(added) >= 8 and 2 * same >= len(added) and recognised >= 1, (same, recognised, _history(after))


def test_the_amc_of_a_take_learns_into_the_knowledge_base_of_its_c3d(subject, tmp_path):
    # The other way round: the knowledge base keeps the IK's order and radians; the AMC's degrees are taken in it.
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", C3D, "--subject", subject, "--kb", kb)
    before, channels, scale = _kb(kb)
    result = run_primctl("learn", AMC, "--kb", kb, check=False)
    assert result.returncode == 0, result.stderr
    after, channels_after, scale_after = _kb(kb)
    assert channels_after == channels and channels[:2] == ["lfemur.rz", "lfemur.ry"] and scale_after == scale == 1.0
    assert _history(after[:len(before)]) == _history(before)
    same, _, added = _alike(after, before)  # (measured 5 of 10 in the C3D segment's primitive; 0 taken by position)
    assert len(added) >= 8 and 2 * same >= len(added) - 2, (same, _history(after))


def test_a_knowledge_base_of_an_amc_read_without_its_skeleton_refuses_the_c3d_naming_the_channels(subject, tmp_path):
    # Numbered degrees of freedom (lfemur.0) cannot be matched with the IK's named ones in another order.
    amc = tmp_path / "take.amc.gz"
    shutil.copy(AMC, amc)
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", amc, "--kb", kb)
    before = _digest(kb)
    result = run_primctl("learn", C3D, "--subject", subject, "--kb", kb, check=False)
    assert result.returncode == 5, result.stderr
    assert "of the channels lowerback.0, lowerback.1," in result.stderr and "cmu_135_02.c3d" in result.stderr
    assert "(the recording has lfemur.rz, lfemur.ry, lfemur.rx," in result.stderr, result.stderr
    assert "learn the AMC files with their ASF, --asf, into another knowledge base" in result.stderr
    assert _digest(kb) == before


def _needs_namespace():
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")


def test_primd_takes_the_c3d_into_the_knowledge_base_of_its_amc_as_learn_does(amc_kb, subject, tmp_path):
    # `start --source TAKE.c3d --kb KB` of a knowledge base learned from the AMC was refused as learn was; primd
    # now reads the IK's joints in the knowledge base's order (segmentation.channels, the permutation by name):
    # its segments are those `learn` finds, in the same nodes.
    from primctl.live.netns import TEST_URL, in_namespace

    _needs_namespace()
    offline, live = tmp_path / "offline.sqlite", tmp_path / "live.sqlite"
    shutil.copy(amc_kb, offline)
    shutil.copy(amc_kb, live)
    run_primctl("learn", C3D, "--subject", subject, "--kb", offline)
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", C3D, "--subject", subject, "--speed", "4",
               "--url", TEST_URL, "--kb", live, "--no-view"]
    result = subprocess.run(in_namespace([str(c) for c in command]), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1800 processed (0 lost" in result.stdout, result.stdout
    (ours, channels, _), (theirs, channels_offline, _) = _kb(live), _kb(offline)
    assert channels == channels_offline and channels[0] == "lowerback.rx"
    earlier = _kb(amc_kb)[0]
    assert _history(ours[:len(earlier)]) == _history(earlier)
    ours, theirs = ours[len(earlier):], theirs[len(earlier):]
    assert len(ours) == len(theirs) >= 8
    # (boundaries within one processed frame, 4 input frames, as test_bvh_retarget compares start with learn)
    assert np.abs(np.array([(r["start"], r["end"]) for r in ours])
                  - np.array([(r["start"], r["end"]) for r in theirs])).max() <= 4
    assert [r["node"] for r in ours] == [r["node"] for r in theirs]
    same, recognised, _ = _alike(_kb(live)[0], earlier)
    assert 2 * same >= len(ours) and recognised >= 1, (same, recognised)


def test_a_live_marker_stream_on_lcm_learns_into_the_knowledge_base_of_the_amc_as_learn_does(amc_kb, subject,
                                                                                            tmp_path):
    # `start --source lcm --subject S --kb KB` (the IK's channels) listening to the take's markers replayed on the
    # bus, into the knowledge base of the take's AMC: refused before, now the segments `learn` finds.
    from conftest import listen_and_replay
    from primctl.live.netns import TEST_URL

    _needs_namespace()
    offline, live = tmp_path / "offline.sqlite", tmp_path / "live.sqlite"
    shutil.copy(amc_kb, offline)
    shutil.copy(amc_kb, live)
    run_primctl("learn", C3D, "--subject", subject, "--kb", offline)
    result = listen_and_replay(tmp_path, ["--subject", subject, "--kb", live, "--url", TEST_URL, "--no-view"],
                               [C3D, "--url", f"'{TEST_URL}'", "--speed", "4"])
    assert result.returncode == 0 and "listener exit 0" in result.stdout, result.stdout + result.stderr
    assert "1800 processed (0 lost" in result.stdout, result.stdout
    earlier = _kb(amc_kb)[0]
    ours, theirs = _kb(live)[0][len(earlier):], _kb(offline)[0][len(earlier):]
    assert len(ours) == len(theirs) >= 8
    assert np.abs(np.array([(r["start"], r["end"]) for r in ours])
                  - np.array([(r["start"], r["end"]) for r in theirs])).max() <= 4
    # (the boundaries alone do not tell: the segmenter's distances are the same in any order of the channels; the
    # nodes do)
    assert [r["node"] for r in ours] == [r["node"] for r in theirs]
