"""An AMC recording with its own ASF skeleton, not CMU's subject 86: `show pose` draws it on that skeleton's body
(its bones' names, lengths, axes and rotation orders), and `retarget` refuses a skeleton whose bones the robot
maps do not follow, naming it. show pose drew every such frame on subject 86's body, the bones it does not name at
rest and the others in CMU's rotation order, exit 0; retarget ended in an internal error (KeyError 'lfemur')."""

from __future__ import annotations

import numpy as np

from amc_pieces import first_frames
from asf_orders import write_both
from conftest import run_primctl
from primctl import data
from primctl.view.poses import recording_pose

RENAMED = {"lfemur": "LeftUpLeg", "ltibia": "LeftLeg", "lfoot": "LeftFoot"}


def _renamed(folder, renamed: bool):
    folder.mkdir()
    asf, amc = (data.CMU / "86.asf").read_text(), first_frames(data.recording("86_01"), 60)
    if renamed:
        for old, new in RENAMED.items():
            asf, amc = asf.replace(old, new), amc.replace(old, new)
    (folder / "s.asf").write_text(asf)
    (folder / "s.amc").write_text(amc)
    return folder / "s.amc"


def _link(poses, name):
    return poses.link_frames[0, list(poses.body.model.link_names).index(name), :3, 3]


def test_show_pose_draws_an_amc_on_the_bones_its_skeleton_names(tmp_path):
    cmu = _renamed(tmp_path / "cmu", False)
    other = _renamed(tmp_path / "other", True)
    for frame in (10, 50):
        reference, drawn = recording_pose(f"{cmu}@{frame}"), recording_pose(f"{other}@{frame}")
        for old, new in RENAMED.items():
            np.testing.assert_allclose(_link(drawn, new), _link(reference, old), atol=1e-9, err_msg=new)
        np.testing.assert_allclose(_link(drawn, "rtibia"), _link(reference, "rtibia"), atol=1e-9)


def test_show_pose_of_a_motion_in_other_rotation_orders_is_the_same_pose(tmp_path):
    xyz, zyx = write_both(tmp_path)
    a, b = recording_pose(f"{xyz}@20"), recording_pose(f"{zyx}@20")
    bones = [name for name in a.body.model.link_names if not name.endswith("_link")]  # (not a chain's inner links)
    assert len(bones) > 30
    far = max(np.linalg.norm(_link(a, bone) - _link(b, bone)) for bone in bones)
    assert far < 1e-6, far


def test_retarget_refuses_a_skeleton_whose_bones_the_map_does_not_follow_naming_them(tmp_path):
    other = _renamed(tmp_path / "other", True)
    result = run_primctl("retarget", other, "--robot", "g1", "-o", tmp_path / "g1.csv", check=False)
    assert result.returncode == 3, result.stderr
    assert "s.asf" in result.stderr and "'lfemur'" in result.stderr and "g1.toml" in result.stderr, result.stderr
    assert "internal error" not in result.stderr
    assert not (tmp_path / "g1.csv").exists()


def test_an_amc_without_its_skeleton_whose_joints_are_not_cmus_is_refused_naming_the_line(tmp_path):
    # Read with subject 86's skeleton, the joint it does not name ended in an internal error (KeyError) in show
    # pose, retarget and learn --virtual-markers.
    text = first_frames(data.recording("86_01"), 30).replace("\nlfemur ", "\nLeftUpLeg ")
    amc = tmp_path / "take.amc"
    amc.write_text(text)
    line = text[:text.index("LeftUpLeg")].count("\n") + 1
    for command in (("show", "pose", f"{amc}@5", "-o", tmp_path / "p.png"),
                    ("retarget", amc, "--robot", "g1", "-o", tmp_path / "g1.csv"),
                    ("learn", amc, "--virtual-markers", "--report", tmp_path / "v.json")):
        result = run_primctl(*command, check=False)
        assert result.returncode == 3, (command, result.stderr)
        assert f"take.amc:{line}: joint 'LeftUpLeg'" in result.stderr and "86.asf" in result.stderr, result.stderr
    # its joint angles alone learn as they are (numbered channels)
    run_primctl("learn", amc, "--report", tmp_path / "r.json")


def test_a_joint_its_skeleton_lacks_is_refused_naming_its_line(tmp_path):
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "s.asf").write_text((data.CMU / "86.asf").read_text())
    text = first_frames(data.recording("86_01"), 10).replace("\nlfemur ", "\nlextra 1 2 3\nlfemur ")
    (folder / "s.amc").write_text(text)
    line = text[:text.index("lextra")].count("\n") + 1
    result = run_primctl("learn", folder / "s.amc", "--report", tmp_path / "r.json", check=False)
    assert result.returncode == 3, result.stderr
    assert f"s.amc:{line}: joint 'lextra' is not a bone of skeleton" in result.stderr, result.stderr
