"""A motion's mirror image (left and right exchanged) recognized as the primitive of the motion (tree.mirror = 1,
the default):
the map of CMU's bones that the tree is given, checked against the skeleton's own kinematics, and a recording's
mirror image learned after it, offline and in the engine's settings."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from conftest import run_primctl
from mirror_poses import posed_and_mirrored
from primctl import _core, data
from primctl.config import config_from_dict
from primctl.kb.store import open_knowledge_base
from primctl.kinematics.robots import load_robot
from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
from primctl.kinematics.body import (body_from_bvh, body_from_skeleton, bvh_motion_configurations, forward,
                                     motion_configurations)
from primctl.mocap.bvh import write_bvh
from primctl.live.controller import engine_settings
from primctl.mocap import read_motion
from primctl.pipeline.learning import LearningRun
from primctl.pipeline.retarget import learned_channels
from primctl.pipeline.segmentation import joint_partner, mirror_map, with_mirror
from primctl.sources import open_source

SKELETON = data.recording("86_01").with_name("86.asf")  # (subject 13's trials are read with it, as the demo does)
SKELETON_86 = read_motion(data.recording("86_01"), skeleton=SKELETON).skeleton


def _mirrored(motion, of, sign):
    """The motion's mirror image by a map of its own channels (the root's left as it is)."""
    frames = motion.frames.copy()
    for k, (to, s) in enumerate(zip(of, sign)):
        frames[:, to] = s * motion.frames[:, k]
    return dataclasses.replace(motion, frames=frames)


def _channel_map(names, skeleton=None, root="root"):
    """mirror_map (by the names, or the skeleton's) over all of a recording's channels, the root's kept as they
    are."""
    body = [n for n in names if not n.startswith(root + ".")]
    of, sign = mirror_map(body, skeleton)
    index = {n: k for k, n in enumerate(names)}
    full_of, full_sign = list(range(len(names))), [1.0] * len(names)
    for k, name in enumerate(body):
        full_of[index[name]], full_sign[index[name]] = index[body[of[k]]], sign[k]
    return full_of, full_sign


def test_the_map_exchanges_the_sides_keeping_flexion_and_turning_the_other_rotations():
    names = ["lowerback.rx", "lowerback.ry", "lfemur.rx", "lfemur.rz", "rfemur.rx", "rfemur.rz", "ltibia.rx",
             "rtibia.rx"]
    of, sign = mirror_map(names)
    assert [names[k] for k in of] == ["lowerback.rx", "lowerback.ry", "rfemur.rx", "rfemur.rz", "lfemur.rx",
                                      "lfemur.rz", "rtibia.rx", "ltibia.rx"]
    assert sign == [1, -1, 1, -1, 1, -1, 1, 1]
    # An AMC read without its ASF numbers the dofs: they are CMU's (the shipped skeleton's: femur rx ry rz).
    assert mirror_map(["lfemur.0", "lfemur.1", "rfemur.0", "rfemur.1"]) == ([2, 3, 0, 1], [1, -1, 1, -1])
    # The root's numbered dofs too (its order tx ty tz rx ry rz): they had no dof, and so the whole map none.
    assert mirror_map(["root.3", "root.4", "root.5", "lfemur.0", "rfemur.0"]) == mirror_map(
        ["root.rx", "root.ry", "root.rz", "lfemur.rx", "rfemur.rx"]) == ([0, 1, 2, 4, 3], [1, -1, -1, 1, 1])
    # Not CMU's bones, a side without its partner, a dof the bone does not have: no map.
    assert mirror_map(["LeftUpLeg.rx", "RightUpLeg.rx"]) is None
    assert mirror_map(["lfemur.rx", "lowerback.rx"]) is None
    assert mirror_map(["ltibia.1", "rtibia.1"]) is None


def test_the_mirrored_angles_put_the_skeleton_in_its_mirror_image():
    """The map's signs by the skeleton's kinematics: the bones of the mirrored pose lie where the pose's bones lie
    reflected across the body's sagittal plane (x, the root turned to 0), within what the subject's left and right
    bones differ by (median over the frames); a map without the signs (every angle moved as it is) puts them tens
    of centimetres off."""
    motion = read_motion(data.recording("13_29"), skeleton=SKELETON)
    motion = dataclasses.replace(motion, frames=motion.frames[2800:3300:10].copy())
    root = [k for k, n in enumerate(motion.channel_names) if n.startswith("root.")]
    motion.frames[:, root] = 0.0
    of, sign = _channel_map(list(motion.channel_names))
    body = body_from_skeleton(motion.skeleton)
    links = list(body.model.link_names)

    def off_by(signs):
        pose = forward(body, motion_configurations(motion, body, motion.skeleton))[0][:, :, :3, 3]
        image = _mirrored(motion, of, signs)
        mirrored = forward(body, motion_configurations(image, body, motion.skeleton))[0][:, :, :3, 3]
        errors = []
        for bone in ("lfemur", "ltibia", "lfoot", "lhumerus", "lradius", "lwrist", "head"):
            partner = "r" + bone[1:] if bone != "head" else bone
            reflected = pose[:, links.index(bone)] * np.array([-1.0, 1.0, 1.0])
            errors.append(np.median(np.linalg.norm(mirrored[:, links.index(partner)] - reflected, axis=1)))
        return max(errors)

    assert off_by(sign) < 0.06
    assert off_by([1.0] * len(sign)) > 0.15


def _learned_with_its_image(mirror: int):
    """The recording's segments learned, then those of its mirror image: how many of the image's are recognized."""
    motion = read_motion(data.recording("13_29"), skeleton=SKELETON)
    motion = dataclasses.replace(motion, frames=motion.frames[2700:3900].copy())  # knee raises and squats
    config = config_from_dict({"tree": {"mirror": mirror}}, "test")
    run = LearningRun(config)
    run.learn(motion, "13_29")
    first = len(run.segments)
    run.learn(_mirrored(motion, *_channel_map(list(motion.channel_names))), "13_29 mirrored")
    image = run.segments[first:]
    return sum(s.recognized for s in image), len(image), run


def test_a_recordings_mirror_image_is_recognized_as_its_primitives_with_the_mirror():
    with_mirror, count, run = _learned_with_its_image(1)
    without, count_without, _ = _learned_with_its_image(0)
    assert count >= 4 and count_without >= 4
    assert with_mirror >= count - 1, f"{with_mirror} of {count} recognized"
    assert without < with_mirror
    assert len(run.tree.settings.mirror_of) == run.tree.dimension  # the tree was given the map


def test_the_live_engine_is_given_the_map_of_the_channels_it_learns():
    recording = open_source(data.recording("86_01"), bus=False)
    settings, kind, _ = engine_settings(recording, config_from_dict({"tree": {"mirror": 1}}, "test"))
    assert kind == "joints"
    kept = [recording.channel_names[k] for k in settings.segmentation.channels]
    assert [kept[k] for k in settings.tree.mirror_of][:3] == [kept[0], kept[1], kept[2]]  # lowerback: itself
    assert kept[settings.tree.mirror_of[kept.index("lfemur.rx")]] == "rfemur.rx"
    off, _, _ = engine_settings(recording, config_from_dict({"tree": {"mirror": 0}}, "test"))
    assert list(off.tree.mirror_of) == []
    default, _, _ = engine_settings(recording, config_from_dict({}, "test"))
    assert list(default.tree.mirror_of) == list(settings.tree.mirror_of)  # (on by default)


# -- the map from the recording's own skeleton

def _knee_raises_as_bvh(path, rename=lambda joint: joint):
    """13_29's knee raises as a BVH file of the 86 skeleton (every joint's frame the world's at rest), its joints
    renamed; read back."""
    motion = read_motion(data.recording("13_29"), skeleton=SKELETON)
    frames = motion.frames[2800:3300].copy()
    hierarchy = asf_hierarchy(motion.skeleton)
    names, values = asf_motion_as_bvh(motion.skeleton, hierarchy, motion.channel_names, frames)
    for joint in hierarchy.joints:
        joint.name, joint.parent = rename(joint.name), rename(joint.parent) if joint.parent else None
    names = [f"{rename(n.split('.')[0])}.{n.split('.')[1]}" for n in names]
    write_bvh(path, hierarchy, names, values, 120.0)
    return read_motion(path)


def _exporter_name(joint: str) -> str:
    """CMU's bone names as another exporter writes them: lfemur -> LeftFemur, rhumerus -> RightHumerus."""
    if joint[:1] in "lr" and joint[1:] in ("hipjoint", "femur", "tibia", "foot", "toes", "clavicle", "humerus",
                                          "radius", "wrist", "hand", "fingers", "thumb"):
        return ("Left" if joint[0] == "l" else "Right") + joint[1:].capitalize()
    return joint.capitalize()


def test_cmus_skeleton_gives_the_map_its_bones_names_give():
    motion = read_motion(data.recording("13_29"), skeleton=SKELETON)
    names = [n for n in motion.channel_names if not n.startswith("root.")]
    by_skeleton = mirror_map(names, motion.skeleton)
    assert by_skeleton is not None and by_skeleton == mirror_map(names)


def test_an_asf_whose_left_and_right_axes_are_not_mirror_images_gets_no_map():
    """Another exporter's ASF with CMU's bone names but the right femur's axes turned as the left's: the names
    alone would give CMU's map, which would compare wrong images; the skeleton's own gives none."""
    skeleton = copy.deepcopy(read_motion(data.recording("13_29"), skeleton=SKELETON).skeleton)
    skeleton.bones["rfemur"].axis = skeleton.bones["lfemur"].axis.copy()
    names = ["lfemur.rx", "lfemur.ry", "lfemur.rz", "rfemur.rx", "rfemur.ry", "rfemur.rz"]
    assert mirror_map(names) is not None
    assert mirror_map(names, skeleton) is None
    assert mirror_map(names, SKELETON_86) is not None


def test_a_bvh_recordings_map_puts_its_skeleton_in_its_mirror_image(tmp_path):
    """A BVH file of another exporter's names (LeftFemur / RightFemur): its map pairs the sides by their names and
    signs the turns by its frames; the mirrored angles put the bones where the pose's lie reflected (the sagittal
    plane's normal found from the skeleton: x here), and without the signs tens of centimetres off."""
    motion = _knee_raises_as_bvh(tmp_path / "raises.bvh", _exporter_name)
    root = [k for k, n in enumerate(motion.channel_names) if n.startswith("Root.")]
    motion.frames[:, root] = 0.0
    names = list(motion.channel_names)
    assert mirror_map([n for n in names if not n.startswith("Root.")]) is None  # (not CMU's names)
    full_of, full_sign = _channel_map(names, motion.hierarchy, root="Root")
    assert names[full_of[names.index("LeftFemur.rx")]] == "RightFemur.rx"
    body = body_from_bvh(motion.hierarchy)
    links = list(body.model.link_names)
    frames = motion.frames[::10]

    def off_by(signs):
        shown = dataclasses.replace(motion, frames=frames)
        pose = forward(body, bvh_motion_configurations(shown, body))[0][:, :, :3, 3]
        mirrored = forward(body, bvh_motion_configurations(_mirrored(shown, full_of, signs), body))[0][:, :, :3, 3]
        errors = []
        for joint in ("LeftFemur", "LeftTibia", "LeftFoot", "LeftHumerus", "LeftRadius", "Head"):
            partner = joint.replace("Left", "Right")
            reflected = pose[:, links.index(joint)] * np.array([-1.0, 1.0, 1.0])
            errors.append(np.median(np.linalg.norm(mirrored[:, links.index(partner)] - reflected, axis=1)))
        return max(errors)

    assert off_by(full_sign) < 0.06
    assert off_by([1.0] * len(full_sign)) > 0.15


SIDEWAYS = """HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT L_Thigh
  {
    OFFSET 0 0 10
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -45 0
    }
  }
  JOINT R_Thigh
  {
    OFFSET 0 0 -10
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -45 0
    }
  }
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 40 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.0333333
0 90 0 0 0 0 1 2 3 4 5 6 7 8 9
"""


def test_a_bvh_skeleton_whose_sides_lie_along_z_keeps_the_turns_about_z(tmp_path):
    path = tmp_path / "sideways.bvh"
    path.write_text(SIDEWAYS)
    motion = read_motion(path)
    names = [n for n in motion.channel_names if not n.startswith("Hips.")]
    of, sign = mirror_map(names, motion.hierarchy)
    assert [names[k] for k in of] == ["R_Thigh.rz", "R_Thigh.rx", "R_Thigh.ry", "L_Thigh.rz", "L_Thigh.rx",
                                      "L_Thigh.ry", "Spine.rz", "Spine.rx", "Spine.ry"]
    assert sign == [1, -1, -1] * 3
    # A side without its partner: no map.
    assert mirror_map(names, dataclasses.replace(
        motion.hierarchy, joints=[j for j in motion.hierarchy.joints if j.name != "R_Thigh"])) is None


def test_a_knowledge_base_keeps_the_map_of_its_first_recordings_skeleton(tmp_path):
    """learn --kb records the map of the first recording's skeleton (a BVH's channels' names give none); the next
    session takes it from there; the live engine fed the file takes the skeleton's too."""
    _knee_raises_as_bvh(tmp_path / "raises.bvh", _exporter_name)
    kb_path = tmp_path / "kb.db"
    run_primctl("learn", tmp_path / "raises.bvh", "--kb", kb_path, cwd=tmp_path)
    kb = open_knowledge_base(str(kb_path))
    channels, recorded = list(kb.meta("channels")), kb.mirror()
    kb.close()
    assert recorded and len(recorded[0]) == len(channels)
    assert channels[recorded[0][channels.index("LeftFemur.rx")]] == "RightFemur.rx"
    restored = open_knowledge_base(str(kb_path)).restore(
        with_mirror(config_from_dict({}, "test").tree.to_core(), channels, recorded))
    assert list(restored.tree.settings.mirror_of) == recorded[0]
    run_primctl("learn", tmp_path / "raises.bvh", "--kb", kb_path, cwd=tmp_path)  # continued: the same map
    kb = open_knowledge_base(str(kb_path))
    assert kb.mirror() == recorded
    kb.close()
    info = run_primctl("kb", "info", kb_path).stdout
    assert "mirror image: " in info and "LeftFemur / RightFemur" in info, info
    settings, kind, _ = engine_settings(open_source(tmp_path / "raises.bvh", bus=False), config_from_dict({}, "test"))
    assert kind == "joints" and len(settings.tree.mirror_of) == len(settings.segmentation.channels) > 0


def test_joints_are_paired_by_the_side_their_names_say_as_exporters_write_it():
    joints = {"LeftToeBase", "RightToeBase", "mixamorig:LeftArm", "mixamorig:RightArm", "L_Thigh", "R_Thigh",
              "Bip01 L Thigh", "Bip01 R Thigh", "thigh_l", "thigh_r", "hand.L", "hand.R", "LHipJoint", "RHipJoint",
              "lfemur", "rfemur", "LowerBack", "Spine1", "Lumbar", "LeftHandIndex1", "l_hip_pitch", "r_hip_pitch"}
    assert {name: joint_partner(name, joints) for name in sorted(joints)} == {
        "Bip01 L Thigh": "Bip01 R Thigh", "Bip01 R Thigh": "Bip01 L Thigh", "L_Thigh": "R_Thigh",
        "LHipJoint": "RHipJoint", "LeftHandIndex1": None, "LeftToeBase": "RightToeBase", "LowerBack": "LowerBack",
        "Lumbar": "Lumbar", "RHipJoint": "LHipJoint", "R_Thigh": "L_Thigh", "RightToeBase": "LeftToeBase",
        "Spine1": "Spine1", "hand.L": "hand.R", "hand.R": "hand.L", "lfemur": "rfemur",
        "mixamorig:LeftArm": "mixamorig:RightArm", "mixamorig:RightArm": "mixamorig:LeftArm", "rfemur": "lfemur",
        "thigh_l": "thigh_r", "thigh_r": "thigh_l", "l_hip_pitch": "r_hip_pitch", "r_hip_pitch": "l_hip_pitch"}


# -- a robot's joints: the map from its URDF's geometry

def _links_symmetric_at_rest(robot, frames_at_rest, tolerance=1e-3):
    """(link, its partner) of the robot's links whose rest places are mirror images (across y, the URDF's
    lateral axis) within `tolerance` metres: its cameras and other sensors on one side are not."""
    links = list(robot.model.link_names)
    reflect = np.diag([1.0, -1.0, 1.0])
    pairs = []
    for k, link in enumerate(links):
        partner = joint_partner(link, links)
        if partner is not None and np.linalg.norm(
                reflect @ frames_at_rest[k, :3, 3] - frames_at_rest[links.index(partner), :3, 3]) < tolerance:
            pairs.append((k, links.index(partner)))
    return pairs


@pytest.mark.parametrize("name", ["talos", "romeo", "icub", "g1"])
def test_a_robots_map_puts_the_robot_in_its_mirror_image(name):
    """The map of the joints a robot knowledge base learns, from the robot's URDF (its joints' axes at the zero
    pose), turns any configuration into the one whose every link is where its partner's is, reflected. Names of
    four conventions (leg_left_1_joint, LHipPitch, l_hip_pitch, left_hip_pitch_joint)."""
    robot = load_robot(name)
    learned = learned_channels(robot)
    found = mirror_map(learned, robot)
    assert found is not None and sorted(found[0]) == list(range(len(learned)))
    of, sign = found
    *frames, q, columns = posed_and_mirrored(robot, of, sign, seed=3, spread=0.6)
    count = len(robot.joint_names)
    pairs = _links_symmetric_at_rest(robot, frames[0])
    assert len(pairs) > 20
    reflect = np.diag([1.0, -1.0, 1.0])
    worst = max(np.linalg.norm(reflect @ frames[1][a, :3, 3] - frames[2][b, :3, 3]) for a, b in pairs)
    assert worst < 1e-4, f"{name}: a link {1e3 * worst:.2f} mm from its partner's mirror image"
    # Without the signs (every joint's value given to its partner as it is) the image is not the robot's.
    plain = np.zeros((1, count))
    plain[0, [columns[k] for k in of]] = q[0, columns]
    unsigned = _core.forward_kinematics(robot.model, np.zeros((1, 3)), np.eye(3)[None], plain)[0][0]
    assert max(np.linalg.norm(reflect @ frames[1][a, :3, 3] - unsigned[b, :3, 3]) for a, b in pairs) > 0.05


def test_a_robot_knowledge_base_records_the_robots_map_and_the_live_engine_is_given_it(tmp_path):
    kb_path = tmp_path / "talos.sqlite"
    run_primctl("learn", data.recording("13_30"), "--robot", "talos", "--kb", kb_path, cwd=tmp_path)
    kb = open_knowledge_base(str(kb_path))
    channels, recorded = list(kb.meta("channels")), kb.mirror()
    kb.close()
    assert recorded and channels[recorded[0][channels.index("leg_left_4_joint")]] == "leg_right_4_joint"
    assert recorded[1][channels.index("leg_left_4_joint")] == 1  # the knee's flexion kept
    assert recorded[1][channels.index("torso_1_joint")] == -1   # the waist's yaw turned the other way
    info = run_primctl("kb", "info", kb_path).stdout
    assert "mirror image: 13 pairs of joints exchanged (arm_left_1_joint / arm_right_1_joint" in info, info
    talos = load_robot("talos")
    settings, _, _ = engine_settings(open_source(data.recording("13_30"), bus=False), config_from_dict({}, "test"),
                                     robot=talos)
    assert list(settings.tree.mirror_of) == recorded[0]
