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


def test_the_live_view_poses_an_amcs_frames_on_its_own_skeleton(tmp_path):
    # start --source X.amc drew the engine's joint frames on subject 86's body with 86's rotation orders: the same
    # motion in other orders, and bones 86 does not name, were drawn otherwise than offline.
    from primctl.sources import MarkerOptions, Recording
    from primctl.view.poses import JointFramePoser, drawn_body
    xyz, zyx = write_both(tmp_path / "orders")
    cmu, other = _renamed(tmp_path / "cmu", False), _renamed(tmp_path / "other", True)
    poses = {}
    for name, path in (("xyz", xyz), ("zyx", zyx), ("cmu", cmu), ("other", other)):
        recording = Recording(path, MarkerOptions())
        body = drawn_body(recording)
        assert body.skeleton is recording.motion.skeleton
        live = JointFramePoser(body).link_frames(recording.channel_names, np.deg2rad(recording.motion.frames[20]))
        links = list(body.model.link_names)
        poses[name] = {link: live[k, :3, 3] - live[links.index("root"), :3, 3] for k, link in enumerate(links)
                       if not link.endswith("_link")}
    assert max(np.linalg.norm(poses["xyz"][b] - poses["zyx"][b]) for b in poses["xyz"]) < 1e-6
    for old, new in RENAMED.items():
        np.testing.assert_allclose(poses["other"][new], poses["cmu"][old], atol=1e-9)


def test_a_knowledge_base_of_an_amc_in_other_orders_draws_its_motion_on_the_recordings_skeleton(tmp_path):
    # show primitive and the live view's primitives drew a knowledge base's motion on subject 86's body with CMU's
    # rotation orders, whatever the skeleton of the recordings it learned.
    from primctl.kb.generation import knowledge_base_body
    from primctl.mocap import read_amc
    from primctl.view.poses import motion_poses
    xyz, zyx = write_both(tmp_path / "orders", frames=300)
    poses = []
    for path in (xyz, zyx):
        kb = path.parent / "kb.sqlite"
        run_primctl("learn", path, "--kb", kb)
        body = knowledge_base_body(kb)
        assert body is not None and body.skeleton.path == str(path.parent / "86.asf")
        motion = read_amc(path)
        drawn = motion_poses(motion.channel_names, np.deg2rad(motion.frames[::50]), 120.0, "x", body)
        links = list(body.model.link_names)
        poses.append({link: drawn.link_frames[:, k, :3, 3] - drawn.link_frames[:, links.index("root"), :3, 3]
                      for k, link in enumerate(links) if not link.endswith("_link")})
    assert max(np.abs(poses[0][b] - poses[1][b]).max() for b in poses[0]) < 1e-6


def test_an_amc_finds_the_skeleton_its_header_names_beside_it(tmp_path):
    # Vicon writes the skeleton's path in the AMC's header (#!OML:ASF C:\...\walk_skeleton.ASF); a take named
    # otherwise than its skeleton was read without it (numbered channels, and posed on subject 86's bones).
    from primctl.mocap import read_amc
    (tmp_path / "walk_skeleton.asf").write_text((data.CMU / "86.asf").read_text())
    text = first_frames(data.recording("86_01"), 10).splitlines()
    text[0] = r"#!OML:ASF C:\Vicon\Sessions\walk_skeleton.ASF"
    (tmp_path / "Trial 3.amc").write_text("\n".join(text) + "\n")
    motion = read_amc(tmp_path / "Trial 3.amc")
    assert motion.skeleton is not None and motion.skeleton.path == str(tmp_path / "walk_skeleton.asf")
    assert "lfemur.rx" in motion.channel_names
    # a header naming a skeleton that is not there leaves the file without one, as before
    text[0] = r"#!OML:ASF C:\Vicon\Sessions\elsewhere.ASF"
    (tmp_path / "Trial 4.amc").write_text("\n".join(text) + "\n")
    assert read_amc(tmp_path / "Trial 4.amc").skeleton is None
