"""BVH recordings retargeted to robots on their own skeleton (kinematics/bvh_names.py: which joint is which body
part; Robot.following; pipeline/retarget.py: the BVH's body and its standing ankle height), offline and in the
live engine. Retargeting refused every BVH file ("BVH has its own skeleton")."""

import dataclasses
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from amc_pieces import first_frames
from conftest import run_primctl
from primctl import data
from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
from primctl.kinematics.body import body_from_bvh, body_from_skeleton, bvh_motion_configurations, forward, \
    motion_configurations
from primctl.kinematics.bvh_names import key_links, side_and_part
from primctl.kinematics.robots import RobotError, load_robot
from primctl.mocap import MocapFormatError, read_amc, read_asf
from primctl.mocap.bvh import read_bvh, write_bvh
from primctl.pipeline.retarget import ANKLE_HEIGHT_PERCENTILE, bvh_ankle_height

KEYS = ["root", "thorax", "head"] + [s + p for s in "lr" for p in ("humerus", "radius", "wrist", "femur", "tibia",
                                                                      "foot")]
# CMU's BVH conversions of its ASF skeletons (the names LAFAN1 and Mixamo share for the limbs).
CMU_BVH = {"root": "Hips", "lhipjoint": "LHipJoint", "lfemur": "LeftUpLeg", "ltibia": "LeftLeg", "lfoot": "LeftFoot",
           "ltoes": "LeftToeBase", "lowerback": "LowerBack", "upperback": "Spine", "thorax": "Spine1",
           "lowerneck": "Neck", "upperneck": "Neck1", "head": "Head", "lclavicle": "LeftShoulder",
           "lhumerus": "LeftArm", "lradius": "LeftForeArm", "lwrist": "LeftHand", "lhand": "LeftFingerBase",
           "lfingers": "LeftHandIndex1", "lthumb": "LThumb"}
CMU_BVH.update({"r" + k[1:]: v.replace("Left", "Right").replace("LHip", "RHip").replace("LThumb", "RThumb")
                for k, v in list(CMU_BVH.items()) if k[0] == "l" and k not in ("lowerback", "lowerneck")})
# Other exporters' ways, as functions of the CMU BVH name.
NAMINGS = {
    "cmu-bvh": lambda name: name,
    "mixamo": lambda name: "mixamorig:" + name,
    "3ds-max": lambda name: "Bip01 " + re.sub(r"^(Left|Right)", lambda m: m.group(1)[0] + " ", name),
    "xsens": lambda name: {"LeftUpLeg": "LeftUpperLeg", "LeftLeg": "LeftLowerLeg", "LeftArm": "LeftUpperArm",
                           "RightUpLeg": "RightUpperLeg", "RightLeg": "RightLowerLeg", "RightArm": "RightUpperArm",
                           "Hips": "Pelvis", "LowerBack": "L5", "Spine": "L3", "Spine1": "T8"}.get(name, name),
    "unreal": lambda name: {"LeftUpLeg": "thigh_l", "LeftLeg": "calf_l", "LeftFoot": "foot_l", "LeftArm": "upperarm_l",
                            "LeftForeArm": "lowerarm_l", "LeftHand": "hand_l"}.get(
        name, {"RightUpLeg": "thigh_r", "RightLeg": "calf_r", "RightFoot": "foot_r", "RightArm": "upperarm_r",
               "RightForeArm": "lowerarm_r", "RightHand": "hand_r"}.get(name, name)),
    # Biovision's own (LeftCollar, LeftShoulder, LeftElbow, LeftWrist; LeftHip, LeftKnee, LeftAnkle) and its
    # other (LeftUpArm, LeftLowArm; LeftUpLeg, LeftLowLeg)
    "biovision": lambda name: {"LeftShoulder": "LeftCollar", "LeftArm": "LeftShoulder", "LeftForeArm": "LeftElbow",
                               "LeftHand": "LeftWrist", "LeftUpLeg": "LeftHip", "LeftLeg": "LeftKnee",
                               "LeftFoot": "LeftAnkle"}.get(name.replace("Right", "Left"), name.replace(
        "Right", "Left")).replace("Left", "Right" if name.startswith("Right") else "Left"),
    "biovision-up-low": lambda name: name.replace("ForeArm", "LowArm").replace("Arm", "UpArm").replace(
        "LowUpArm", "LowArm").replace("Leg", "LowLeg").replace("UpLowLeg", "UpLeg"),
    # SMPL's joints as BVH converters of AMASS name them: L_Ankle above L_Foot (the toes)
    "smpl": lambda name: {"Hips": "Pelvis", "LeftUpLeg": "L_Hip", "LeftLeg": "L_Knee", "LeftFoot": "L_Ankle",
                          "LeftToeBase": "L_Foot", "LeftShoulder": "L_Collar", "LeftArm": "L_Shoulder",
                          "LeftForeArm": "L_Elbow", "LeftHand": "L_Wrist", "LeftFingerBase": "L_Hand"}.get(
        name.replace("Right", "Left"), name).replace("L_", "R_" if name.startswith("Right") else "L_"),
}


def _renamed(hierarchy, rename):
    joints = [dataclasses.replace(j, name=rename(j.name), parent=None if j.parent is None else rename(j.parent))
              for j in hierarchy.joints]
    return dataclasses.replace(hierarchy, joints=joints)


def _needs_namespace():
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")


def _segments(path):
    from primctl.kb.store import open_knowledge_base

    kb = open_knowledge_base(path)
    try:
        return [(r["start"], r["end"]) for r in kb.segment_rows()]
    finally:
        kb.close()


def _started_as_learned(source, frames: int, tmp_path, least: int):
    """`learn --robot g1` of the BVH file, then `start --source` of it on g1 in a private network namespace, all its
    frames processed; and _learned_alike."""
    from primctl.live.netns import TEST_URL, in_namespace

    run_primctl("learn", source, "--robot", "g1", "--kb", tmp_path / "offline.sqlite")
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", source, "--robot", "g1", "--speed", "4",
               "--url", TEST_URL, "--kb", tmp_path / "live.sqlite", "--no-view"]
    result = subprocess.run(in_namespace([str(c) for c in command]), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"{frames} processed (0 lost" in result.stdout, result.stdout
    _learned_alike(tmp_path, least)


def _learned_alike(tmp_path, least: int):
    """The live knowledge base's segments against `learn --robot`'s: as many, boundaries within 4 input frames (one
    processed frame: the engine gets the base pose as a quaternion, a last-bit difference the solve's tolerance can
    carry to a boundary)."""
    live, offline = _segments(tmp_path / "live.sqlite"), _segments(tmp_path / "offline.sqlite")
    assert len(live) == len(offline) > least
    assert np.abs(np.array(live) - np.array(offline)).max() <= 4, (live, offline)


@pytest.fixture(scope="module")
def skeleton():
    return read_asf(data.CMU / "86.asf")


@pytest.mark.parametrize("naming", list(NAMINGS))
def test_a_bvh_skeleton_s_joints_are_read_as_the_body_parts_a_map_follows(skeleton, naming):
    own = asf_hierarchy(skeleton)
    assert key_links(own) == {key: key for key in KEYS}  # primctl's own BVH of an ASF keeps CMU's names
    rename = lambda name: NAMINGS[naming](CMU_BVH.get(name, name))
    assert key_links(_renamed(own, rename)) == {key: rename(key) for key in KEYS}


def test_names_are_read_as_side_and_part():
    assert side_and_part("mixamorig:LeftForeArm") == ("l", "forearm")
    assert side_and_part("Bip01 R Thigh") == ("r", "thigh")
    assert side_and_part("calf_l") == ("l", "calf")
    assert side_and_part("RightUpperLeg") == ("r", "upperleg")
    assert side_and_part("lhumerus") == ("l", "humerus")
    assert side_and_part("LowerBack")[0] is None and side_and_part("LeftToeBase")[0] is None


def test_a_bvh_whose_joints_are_not_those_parts_is_refused_naming_what_it_lacks(skeleton):
    odd = _renamed(asf_hierarchy(skeleton), lambda n: {"lradius": "Bone_07", "head": "Skull"}.get(n, n))
    with pytest.raises(MocapFormatError, match=r"no joint read as the left forearm, of the body parts a "
                                               r"robot's map follows .*its joints: root, lhipjoint"):
        key_links(odd)
    # Joints of a limb out of its order (a forearm above its upper arm) are not that limb.
    swapped = _renamed(asf_hierarchy(skeleton), lambda n: {"rhumerus": "rradius", "rradius": "rhumerus"}.get(n, n))
    with pytest.raises(MocapFormatError, match=r"no joint read as the right forearm, of the body parts"):
        key_links(swapped)


@pytest.fixture(scope="module")
def bvh_take(tmp_path_factory, skeleton):
    """86_01's first 2400 frames as CMU's BVH conversions name them, and the AMC of the same frames."""
    folder = tmp_path_factory.mktemp("bvh")
    amc = read_amc(data.recording("86_01"), skeleton=skeleton)
    amc.frames = amc.frames[:2400]
    own = asf_hierarchy(skeleton)
    named = _renamed(own, lambda name: CMU_BVH.get(name, name))
    channels, frames = asf_motion_as_bvh(skeleton, own, amc.channel_names, amc.frames)
    channels = [CMU_BVH.get(c.split(".")[0], c.split(".")[0]) + "." + c.split(".")[1] for c in channels]
    path = folder / "86_01 walk.bvh"
    write_bvh(path, named, channels, frames, 120.0)
    amc_path = folder / "86_01.amc"
    amc_path.write_text(first_frames(data.recording("86_01"), 2400))  # the same frames as an AMC file
    shutil.copy(data.CMU / "86.asf", folder / "86.asf")
    return path, amc_path


def test_retargeting_a_bvh_follows_its_skeleton_as_the_amc_it_was_made_of(bvh_take, tmp_path):
    bvh, amc = bvh_take
    settings = tmp_path / "ankle.toml"
    settings.write_text("[retarget]\nhuman_ankle_height = 0.06\n")  # the AMC's (CMU's floor): the same input
    run_primctl("retarget", bvh, "--robot", "g1", "-o", tmp_path / "bvh.csv", "--config", settings)
    run_primctl("retarget", amc, "--robot", "g1", "-o", tmp_path / "amc.csv")
    ours, theirs = (np.loadtxt(tmp_path / f, delimiter=",", skiprows=1) for f in ("bvh.csv", "amc.csv"))
    assert ours.shape == theirs.shape == (2400, 30)
    # The key bodies move alike within 1e-6 m; the robot's solve stops within its tolerance of the same pose.
    difference = np.abs(ours - theirs)[:, 1:]
    assert np.median(difference) < 1e-4 and np.percentile(difference, 95) < 0.01, np.percentile(difference, 95)


def test_a_bvh_s_standing_ankle_height_is_measured_on_the_recording(bvh_take, skeleton):
    # BVH files put their floor where their exporter did: the CMU setting (0.06 m over y = 0) would float or sink
    # the robot's feet; the recording's lower ankle gives it.
    motion = read_bvh(bvh_take[0])
    body = body_from_bvh(motion.hierarchy)
    height = bvh_ankle_height(body, bvh_motion_configurations(motion, body))
    amc = read_amc(bvh_take[1], skeleton=skeleton)
    asf_body = body_from_skeleton(skeleton)
    frames = forward(asf_body, motion_configurations(amc, asf_body, skeleton))[0]
    links = list(asf_body.model.link_names)
    lower = np.minimum(frames[:, links.index("lfoot"), 1, 3], frames[:, links.index("rfoot"), 1, 3])
    assert height == pytest.approx(np.percentile(lower, ANKLE_HEIGHT_PERCENTILE), abs=1e-6)
    assert 0.03 < height < 0.08
    raised = bvh_motion_configurations(motion, body)
    raised.base_positions[:, 1] += 0.25  # an exporter's floor 25 cm below the feet
    assert bvh_ankle_height(body, raised) == pytest.approx(height + 0.25, abs=1e-6)


def test_learn_and_show_pose_on_a_robot_take_a_bvh(bvh_take, tmp_path):
    bvh, _ = bvh_take
    report = tmp_path / "learn.json"
    run_primctl("learn", bvh, "--robot", "g1", "--kb", tmp_path / "g1.sqlite", "--report", report)
    from primctl.kb.generation import robot_of

    assert robot_of(tmp_path / "g1.sqlite").name == "g1"
    assert len(__import__("json").loads(report.read_text())["segments"]) > 3
    run_primctl("show", "pose", f"{bvh}@1200", "--robot", "g1", "-o", tmp_path / "pose.png")
    assert (tmp_path / "pose.png").stat().st_size > 5000


def test_a_map_naming_a_part_no_bvh_joint_is_refused_naming_it(bvh_take, tmp_path):
    g1 = load_robot("g1")
    text = open(g1.map_path).read().replace('human = "thorax"', 'human = "upperback"', 1)
    urdf = g1.urdf_path
    path = tmp_path / "g1.toml"
    path.write_text(re.sub(r'urdf = "[^"]*"', f'urdf = "{urdf}"', text, count=1))
    result = run_primctl("retarget", bvh_take[0], "--robot", path, "-o", tmp_path / "out.csv", check=False)
    assert result.returncode == 3 and "follow upperback, which" in result.stderr, result.stderr
    # A map written for the BVH's own joints is followed as it is.
    own = tmp_path / "own.toml"
    own.write_text(re.sub(r'urdf = "[^"]*"', f'urdf = "{urdf}"', text, count=1).replace(
        'human = "upperback"', 'human = "Spine1"').replace('human = "lfemur"', 'human = "LeftUpLeg"'))
    run_primctl("retarget", bvh_take[0], "--robot", own, "-o", tmp_path / "own.csv")


def test_start_on_a_robot_retargets_a_bvh_in_the_engine_as_learn_does(bvh_take, tmp_path):
    _needs_namespace()
    _started_as_learned(bvh_take[0], 2400, tmp_path, 3)


def test_show_pose_on_a_robot_stands_a_bvh_on_its_own_floor(bvh_take, tmp_path):
    # show pose --robot placed the robot by CMU's ankle height (0.06 m over y = 0): a BVH whose exporter put the
    # floor 25 cm lower drew the robot 25 cm (scaled) in the air.
    from primctl.view.robot_poses import robot_recording_pose

    motion = read_bvh(bvh_take[0])
    column = motion.channel_names.index("Hips.ty")
    raised = tmp_path / "raised.bvh"
    frames = motion.frames.copy()
    frames[:, column] += 25.0  # centimetres, the file's unit
    write_bvh(raised, motion.hierarchy, motion.channel_names, frames, motion.frame_rate)
    g1 = load_robot("g1")
    heights = [robot_recording_pose(f"{path}@1200", g1).link_frames[-1, :, 2, 3].min()
               for path in (bvh_take[0], raised)]
    assert abs(heights[1] - heights[0]) < 0.002, heights
# The same take as other exporters write it: each joint's frame turned at rest by C[joint] (the BVH of a joint's
# frame F C: offsets C_parent^T o, rotations C_parent^T R C), the world turned by W (a Z-up file's axes), every
# joint's position channels written (LAFAN1's six channels per joint); rotations as Zrotation Yrotation Xrotation.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _reposed(path, hierarchy, channels, frames, turns=None, world=np.eye(3), six=False):
    from primctl.kinematics.bvh_urdf import joint_rotation
    from primctl.kinematics.rotations import rpy_of

    turns = turns or {}
    column = {c: k for k, c in enumerate(channels)}
    joints, names, values = [], [], []
    for joint in hierarchy.joints:
        dofs = [d for d in joint.channels if d[0] == "r"]
        rotation = joint_rotation(dofs, np.deg2rad(np.stack([frames[:, column[f"{joint.name}.{d}"]] for d in dofs], 1)))
        above = turns.get(joint.parent, np.eye(3)) if joint.parent is not None else np.eye(3)
        own = turns.get(joint.name, np.eye(3))
        rotation = world @ above.T @ rotation @ own @ world.T
        angles = np.rad2deg(np.unwrap(np.array([rpy_of(r)[::-1] for r in rotation]), axis=0))  # (yaw, pitch, roll)
        offset = world @ (joint.offset if joint.parent is None else above.T @ joint.offset)
        moves = joint.parent is None or six
        joints.append(dataclasses.replace(joint, offset=offset, ends=[world @ own.T @ e for e in joint.ends],
                                          channels=(["tx", "ty", "tz"] if moves else []) + ["rz", "ry", "rx"]))
        place = (np.stack([frames[:, column[f"{joint.name}.t{a}"]] for a in "xyz"], 1) @ world.T
                 if joint.parent is None else np.repeat(offset[None], len(frames), axis=0))
        if moves:
            names += [f"{joint.name}.t{a}" for a in "xyz"]
            values += list(place.T)
        names += [f"{joint.name}.{d}" for d in ("rz", "ry", "rx")]
        values += list(angles.T)
    write_bvh(path, dataclasses.replace(hierarchy, joints=joints), names, np.stack(values, 1), 120.0)
    return path


def _along_x(hierarchy):
    """LAFAN1's joint frames: each joint's x axis along its bone (to its first child away from it, or its End
    Site), its z axis to the body's left as far as it can (CMU's +x; forward, +z, for a bone along it), the
    ROOT's x up: its zero pose lies along x, but for the hips and shoulders, which sit sideways of the pelvis and
    the chest in their frames (LAFAN1 has no hip joints: its Hips hold the thighs)."""

    def along(bone):
        x = bone / np.linalg.norm(bone)
        side = np.array([1.0, 0.0, 0.0]) if abs(x[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
        z = side - side.dot(x) * x
        z /= np.linalg.norm(z)
        return np.column_stack([x, np.cross(z, x), z])

    turns = {hierarchy.root.name: along(np.array([0.0, 1.0, 0.0]))}
    for joint in hierarchy.joints[1:]:
        bones = [b for b in [c.offset for c in hierarchy.children(joint.name)] + list(joint.ends)
                 if np.linalg.norm(b) > 1e-6]
        sideways = joint.name.endswith("HipJoint") or joint.name.endswith("Shoulder")
        turns[joint.name] = along(bones[0]) if bones and not sideways else turns[joint.parent]
    return turns


@pytest.fixture(scope="module")
def bvh_channels(bvh_take):
    motion = read_bvh(bvh_take[0])
    return motion.hierarchy, motion.channel_names, motion.frames


def _retarget_alike(ours, theirs, tmp_path, median, p95):
    """Both files retargeted to G1: their joints within `median` and `p95` radians; the key-body errors of the
    checks line ((median, p95) mm) of each returned."""
    settings = tmp_path / "ankle.toml"
    settings.write_text("[retarget]\nhuman_ankle_height = 0.06\n")
    errors = []
    for name, path in (("ours.csv", ours), ("theirs.csv", theirs)):
        result = run_primctl("retarget", path, "--robot", "g1", "-o", tmp_path / name, "--config", settings)
        errors.append(tuple(int(v) for v in re.search(r"key-body error (\d+) mm median, (\d+) mm p95",
                                                      result.stderr + result.stdout).groups()))
    a, b = (np.loadtxt(tmp_path / f, delimiter=",", skiprows=1) for f in ("ours.csv", "theirs.csv"))
    difference = np.abs(a - b)[:, 1:]
    assert np.median(difference) < median and np.percentile(difference, 95) < p95, \
        (np.median(difference), np.percentile(difference, 95))
    return errors


def test_a_z_up_bvh_retargets_as_the_same_take_y_up(bvh_take, bvh_channels, tmp_path):
    # A Z-up file's poses are turned upright; its rest pose was not: the robot followed a body lying on its back
    # (key-body error 283 mm median, joints 0.76 rad off at the median).
    z_up = _reposed(tmp_path / "z-up.bvh", *bvh_channels, world=Y_UP_TO_Z_UP)
    _retarget_alike(z_up, bvh_take[0], tmp_path, 1e-4, 0.01)
    # show pose --robot draws it so too.
    from primctl.view.robot_poses import robot_recording_pose

    g1 = load_robot("g1")
    drawn = [robot_recording_pose(f"{path}@1200", g1).link_frames[-1, :, :3, 3] for path in (z_up, bvh_take[0])]
    assert np.abs(drawn[0] - drawn[1]).max() < 0.005, np.abs(drawn[0] - drawn[1]).max()


def test_a_lafan1_bvh_whose_zero_pose_lies_along_x_retargets_as_the_same_take(bvh_take, bvh_channels, tmp_path):
    # LAFAN1's zero pose (every bone along its joint's x axis, the Hips' x up, six channels on every joint) lies
    # along x: the retargeter matched it with the robot's rest and refused it ("the feet are not apart sideways"),
    # naming the robot's map. It is matched on the recording's frame that stands most.
    hierarchy, channels, frames = bvh_channels
    lafan = _reposed(tmp_path / "lafan.bvh", hierarchy, channels, frames, turns=_along_x(hierarchy), six=True)
    lying = read_bvh(lafan)
    from primctl.kinematics.bvh_urdf import up_axis

    assert up_axis(lying.hierarchy) == "y"  # (flat along y at rest, wider along z than y: it was read as Z-up)
    from primctl.pipeline.retarget import bvh_rest_pose

    body = body_from_bvh(lying.hierarchy)
    rest = bvh_rest_pose(body, bvh_motion_configurations(lying, body))
    assert rest is not None and np.abs(rest.joints).max() > 0.5  # a frame of the take, not the zero pose
    # The key bodies follow as closely; the joints differ by the turns the take's joints have in that frame (its
    # waist's yaw, its arms' twist), which the robot's rest is matched with.
    (ours, theirs) = _retarget_alike(lafan, bvh_take[0], tmp_path, 0.12, 0.4)
    assert ours[0] <= theirs[0] + 3 and ours[1] <= theirs[1] + 10, (ours, theirs)
    # The robot walks the same path (that frame's heading taken as its forward turned it by 90 degrees).
    import json

    paths = []
    for path in (lafan, bvh_take[0]):
        run_primctl("retarget", path, "--robot", "g1", "-o", tmp_path / "path.json")
        paths.append(np.array(json.loads((tmp_path / "path.json").read_text())["base_positions"]))
    assert np.percentile(np.linalg.norm(paths[0] - paths[1], axis=1), 95) < 0.1


def test_a_standing_zero_pose_is_the_rest_pose_matched(bvh_take):
    from primctl.pipeline.retarget import bvh_rest_pose

    motion = read_bvh(bvh_take[0])
    body = body_from_bvh(motion.hierarchy)
    rest = bvh_rest_pose(body, bvh_motion_configurations(motion, body))
    assert np.array_equal(rest.joints, np.zeros((1, len(body.joint_names))))
    assert np.array_equal(rest.base_rotations, np.eye(3)[None])


def test_start_on_a_robot_matches_a_z_up_bvh_s_rest_as_learn_does(bvh_channels, tmp_path):
    # The engine's retargeter matched the human model's zero pose (a Z-up file's: lying) with the robot's rest,
    # where `learn --robot` stands it up: primd is told the rest pose (robot.human_rest).
    _needs_namespace()
    hierarchy, channels, frames = bvh_channels
    z_up = _reposed(tmp_path / "z-up.bvh", hierarchy, channels, frames[:1200], world=Y_UP_TO_Z_UP)
    _started_as_learned(z_up, 1200, tmp_path, 1)


def test_a_human_rest_pose_of_another_body_is_refused():
    from primctl import _core
    from primctl.kinematics.body import default_body

    rest = _core.Configuration()
    rest.joints = np.zeros(3)
    with pytest.raises(RobotError, match=r"g1.toml: the human rest pose has 3 joint values \(model '[^']*' has 48\)"):
        load_robot("g1").retargeter(default_body().model, None, rest)



def test_a_skeleton_without_a_head_is_read_for_a_map_that_does_not_follow_one(bvh_take, tmp_path):
    # A skeleton without a joint read as the head (a rig ending at its neck, a head named in another language) was
    # refused for every robot, G1's map following no head: the torso is then the deepest joint above both upper
    # arms; a map following the head (TALOS's) is refused naming it.
    text = open(bvh_take[0]).read()
    headless = tmp_path / "headless.bvh"
    headless.write_text(text.replace("JOINT Head\n", "JOINT Kopf\n"))
    links = key_links(read_bvh(headless).hierarchy)
    assert links["thorax"] == "Spine1" and "head" not in links
    run_primctl("retarget", headless, "--robot", "g1", "-o", tmp_path / "g1.csv")
    result = run_primctl("retarget", headless, "--robot", "talos", "-o", tmp_path / "talos.csv", check=False)
    assert result.returncode == 3 and "follow head, which" in result.stderr and "headless.bvh" in result.stderr, \
        result.stderr


def test_a_joint_s_position_channels_that_move_it_off_its_offset_are_said(bvh_channels, tmp_path):
    # Position channels of joints below the ROOT are not joints of the body model (it keeps each OFFSET): equal to
    # the OFFSET (LAFAN1's six channels per joint) they are the same skeleton; a take whose channels move a joint
    # away from it (a stretched limb) was retargeted on the OFFSETs without a word.
    import warnings

    from primctl.mocap.errors import InputWarning

    hierarchy, channels, frames = bvh_channels
    six = _reposed(tmp_path / "six.bvh", hierarchy, channels, frames[:240], six=True)
    motion = read_bvh(six)
    body = body_from_bvh(motion.hierarchy)
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        bvh_motion_configurations(motion, body)
    motion.frames[:, motion.channel_names.index("LeftLeg.ty")] -= 8.0  # centimetres: a shin 8 cm longer
    with pytest.warns(InputWarning, match=r"six.bvh: the position channels of LeftLeg move it up to 0.08 m from "
                                          r"its OFFSET: the skeleton keeps its OFFSETs"):
        bvh_motion_configurations(motion, body)


def test_replay_on_a_robot_to_a_listening_engine_matches_a_z_up_bvh_s_rest_as_learn_does(bvh_channels, tmp_path):
    # A listening engine laid out like the file (--joints-like) is told the file's rest pose as `start --source`
    # is; `replay --robot` sends the configurations.
    _needs_namespace()
    from conftest import listen_and_replay

    hierarchy, channels, frames = bvh_channels
    z_up = _reposed(tmp_path / "z-up.bvh", hierarchy, channels, frames[:1200], world=Y_UP_TO_Z_UP)
    run_primctl("learn", z_up, "--robot", "g1", "--kb", tmp_path / "offline.sqlite")
    url = "udpm://239.255.76.67:7667?ttl=0"
    result = listen_and_replay(tmp_path, ["--robot", "g1", "--joints-like", z_up, "--url", f"'{url}'", "--no-view",
                                          "--kb", tmp_path / "live.sqlite"],
                               [z_up, "--robot", "g1", "--url", f"'{url}'", "--speed", 4], timeout=300)
    assert result.returncode == 0 and "listener exit 0" in result.stdout, result.stdout + result.stderr

    _learned_alike(tmp_path, 1)


def test_a_bvh_of_which_no_pose_stands_is_refused_naming_it(bvh_channels, tmp_path):
    # LAFAN1's skeleton with every rotation 0 (a take that lies along x throughout): its zero pose was matched with
    # the robot's rest, x taken for up, and the robot followed it 2.5 m off at the median, said only by the checks.
    hierarchy, channels, frames = bvh_channels
    lafan = read_bvh(_reposed(tmp_path / "lafan.bvh", hierarchy, channels, frames[:10], turns=_along_x(hierarchy)))
    lying = lafan.frames.copy()
    lying[:, [k for k, name in enumerate(lafan.channel_names) if name.split(".")[1][0] == "r"]] = 0.0
    write_bvh(tmp_path / "lying.bvh", lafan.hierarchy, lafan.channel_names, lying, 120.0)
    result = run_primctl("retarget", tmp_path / "lying.bvh", "--robot", "g1", "-o", tmp_path / "out.csv", check=False)
    assert result.returncode == 3, result.stdout + result.stderr
    assert re.search(r"lying.bvh: neither its zero pose nor any of its 10 frames stands \(the pelvis 0.8 legs' "
                     r"lengths above both ankles, the ankles apart; its best: -?[0-9.]+\): there is no pose to match "
                     r"with the robot's rest", result.stderr), result.stderr
    assert not (tmp_path / "out.csv").exists()
