"""Recordings retargeted to a robot: the human body's configuration per frame (AMC angles on the CMU body
model of the recording's own skeleton, or markers through the marker IK), then the core's Retargeter. The
learner's robot input stream is made here: the joints the retargeter moves, by URDF name, in radians."""

from __future__ import annotations

import dataclasses

import numpy as np

from primctl import _core
from primctl.config import Config
from primctl.kinematics.body import (Body, Configurations, body_from_bvh, body_from_skeleton, bvh_motion_configurations,
                                     default_body, forward, motion_configurations)
from primctl.kinematics.bvh_names import key_links
from primctl.kinematics.bvh_urdf import upright
from primctl.kinematics.fitting import check_solved, fit_counts, solve_markers
from primctl.kinematics.retargeting import RobotMotion, retarget_configurations
from primctl.kinematics.robots import Robot
from primctl.kinematics.rotations import ry
from primctl.mocap import read_asf
from primctl.mocap.errors import MocapFormatError
from primctl.data import CMU


@dataclasses.dataclass
class HumanMotion:
    body: Body
    configurations: Configurations
    frame_rate: float
    ik_fit: dict | None = None  # markers: how the IK fitted (fitting.fit_counts)
    # A BVH skeleton's standing ankle height (m, over its floor), measured on the recording (bvh_ankle_height);
    # None: the [retarget] setting's (CMU's AMC: its floor is y = 0).
    ankle_height: float | None = None
    # The human's pose matched with the robot's rest (one frame, bvh_rest_pose); None: the body's zero pose.
    rest: Configurations | None = None


def human_motion(recording, ik: _core.IkSettings | None = None) -> HumanMotion:
    """The human body's configurations of a sources.Recording: markers through the marker IK (fitting.py:
    warm-started, its first frame placed by a rigid fit), joint angles on the body of the recording's skeleton
    (an AMC without one, as CMU subject 13's: subject 86's; a BVH file's own skeleton, bvh_urdf)."""
    if recording.markers is not None:
        solved = solve_markers(recording.body, recording.markers, ik)
        check_solved(recording.path, solved, ik, "there is no body to retarget",
                     "the body holds the last solved pose there")
        return HumanMotion(recording.body, Configurations(np.asarray(solved["base_positions"]),
                                                          np.asarray(solved["base_rotations"]),
                                                          np.asarray(solved["joints"])), recording.frame_rate,
                           fit_counts(solved["status"], solved["rms"]))
    motion = recording.motion
    if getattr(motion, "hierarchy", None) is not None:
        body = body_from_bvh(motion.hierarchy)
        configurations = bvh_motion_configurations(motion, body)
        return HumanMotion(body, configurations, motion.frame_rate,
                           ankle_height=bvh_ankle_height(body, configurations),
                           rest=bvh_rest_pose(body, configurations))
    if motion.skeleton is not None:  # (no markers: the retargeter follows the bones)
        body, skeleton = body_from_skeleton(motion.skeleton, markers=[]), motion.skeleton
    else:
        body, skeleton = default_body(), read_asf(CMU / "86.asf")
    return HumanMotion(body, motion_configurations(motion, body, skeleton), motion.frame_rate)


# The percentile of a BVH recording's lower-ankle heights taken as its standing ankle height: a person stands,
# walks or lands in most takes, and a few frames of a glitch or a deep squat do not set the floor.
ANKLE_HEIGHT_PERCENTILE = 5.0


def bvh_ankle_height(body: Body, configurations: Configurations) -> float | None:
    """A BVH recording's standing ankle height (m, model frame, Y up): the ANKLE_HEIGHT_PERCENTILE percentile of
    its lower foot joint's height (bvh_names.key_links' feet). BVH files put their floor where their exporter did
    (not always at 0) and their ankle joints as high as their skeleton has them. None when the skeleton's joints
    are not read as feet (the map then names its own, and the setting holds)."""
    try:
        links = key_links(body.hierarchy)
    except ValueError:
        return None
    names = list(body.model.link_names)
    frames, _ = forward(body, configurations)
    heights = np.stack([frames[:, names.index(links[f]), 1, 3] for f in ("lfoot", "rfoot")], axis=1).min(axis=1)
    heights = heights[np.isfinite(heights)]
    return float(np.percentile(heights, ANKLE_HEIGHT_PERCENTILE)) if len(heights) else None


# A pose stands when its pelvis is this share of the legs' length above both ankles and its ankles are this share
# apart sideways (the retargeter tells left from right and up from down on its rest pose).
STANDING_HEIGHT = 0.8
STANDING_APART = 0.1


def _standing(body: Body, configurations: Configurations, links: dict[str, str]) -> np.ndarray:
    """(n,) how much each pose stands: its pelvis's height above the higher ankle (model frame, Y up) in legs'
    lengths; -inf for a pose whose ankles are not STANDING_APART apart (horizontally)."""
    names = list(body.model.link_names)
    frames, _ = forward(body, configurations)
    at = {key: frames[:, names.index(links[key]), :3, 3] for key in ("root", "lfemur", "ltibia", "lfoot", "rfoot")}
    leg = sum(float(np.linalg.norm(at[b][0] - at[a][0])) for a, b in (("lfemur", "ltibia"), ("ltibia", "lfoot")))
    height = np.minimum(at["root"][:, 1] - at["lfoot"][:, 1], at["root"][:, 1] - at["rfoot"][:, 1]) / max(leg, 1e-9)
    apart = np.linalg.norm((at["lfoot"] - at["rfoot"])[:, [0, 2]], axis=1) / max(leg, 1e-9)
    return np.where(np.isfinite(height) & (apart >= STANDING_APART), height, -np.inf)


def bvh_rest_pose(body: Body, configurations: Configurations) -> Configurations:
    """The BVH skeleton's pose the retargeter matches with the robot's rest (one frame): its zero pose (every
    joint's frame the world's), stood up as its recording's poses are (a Z-up file's, bvh_urdf.upright), when it
    stands (STANDING_HEIGHT, STANDING_APART: a T-pose or an A-pose does); else the recording's frame that stands
    most (LAFAN1's zero pose lies along x, its bones along their joints' x axes); MocapFormatError when none
    does. The zero pose when the skeleton's joints are not read as body parts (a map naming its own)."""
    zero = Configurations(np.zeros((1, 3)), upright(body.hierarchy)[None], np.zeros((1, len(body.joint_names))))
    try:
        links = key_links(body.hierarchy)
    except ValueError:
        return zero
    if _standing(body, zero, links)[0] >= STANDING_HEIGHT or not len(configurations.joints):
        return zero
    score = _standing(body, configurations, links)
    best = int(np.argmax(score))
    if not score[best] >= STANDING_HEIGHT:
        raise MocapFormatError(body.hierarchy.path, None, f"neither its zero pose nor any of its {len(score)} frames "
                               f"stands (the pelvis {STANDING_HEIGHT:g} legs' lengths above both ankles, the ankles "
                               f"apart; its best: {np.max(score, initial=-np.inf):.2f}): there is no pose to match "
                               f"with the robot's rest")
    # Turned about the vertical so that its left (from the right ankle to the left one) is BVH's (+x, the person
    # facing +z): the retargeter takes its heading as the robot's forward, which would turn the robot's whole path.
    rest = Configurations(np.zeros((1, 3)), configurations.base_rotations[best:best + 1].copy(),
                          configurations.joints[best:best + 1])
    names = list(body.model.link_names)
    frames = forward(body, rest)[0][0]
    left = frames[names.index(links["lfoot"]), :3, 3] - frames[names.index(links["rfoot"]), :3, 3]
    rest.base_rotations[0] = ry(np.arctan2(left[2], left[0])) @ rest.base_rotations[0]
    return rest


def retarget_settings(config: Config, frame_rate: float, human: HumanMotion | None = None) -> _core.RetargetSettings:
    """The [retarget] settings for a recording at frame_rate; a BVH recording's measured standing ankle height
    (HumanMotion.ankle_height) unless the configuration sets human_ankle_height."""
    settings = config.retarget.to_core()
    settings.frame_rate = float(frame_rate)
    if (human is not None and human.ankle_height is not None
            and "human_ankle_height" not in config.explicit.get("retarget", set())):
        settings.human_ankle_height = human.ankle_height
    return settings


def _check_followed_bones(human: HumanMotion, robot: Robot, skeleton) -> None:
    """An ASF skeleton whose bones are not named as the robot's map follows them (CMU's names) is refused naming
    the skeleton, the bone and the map."""
    links = set(human.body.model.link_names)
    missing = [b.human_link for b in robot.map.bodies if b.human_link not in links]
    if missing:
        raise MocapFormatError(skeleton.path, None, f"has no bone '{missing[0]}'"
                               + (f" (nor {len(missing) - 1} more)" if len(missing) > 1 else "")
                               + f", which {robot.map_path} follows: the robot maps follow a CMU skeleton's bones "
                                 f"by their names")


def retarget_recording(recording, robot: Robot, config: Config) -> RobotMotion:
    human = human_motion(recording, config.ik.to_core())
    skeleton = getattr(getattr(recording, "motion", None), "skeleton", None)
    if skeleton is not None:
        _check_followed_bones(human, robot, skeleton)
    motion = retarget_configurations(robot, human.body, human.configurations, human.frame_rate,
                                     retarget_settings(config, human.frame_rate, human), human_rest=human.rest)
    motion.ik_fit = human.ik_fit
    return motion


def learned_joints(robot: Robot) -> list[int]:
    """The robot joints a robot knowledge base learns: those the retargeter moves, in the robot's order (the
    others, grippers, fingers and mimic joints, stay at rest)."""
    retargeter = robot.retargeter(default_body().model)
    return [j for j in sorted(retargeter.active_joints) if j not in robot.mimics]


def learned_channels(robot: Robot) -> list[str]:
    """The URDF names of the joints a robot knowledge base learns (learned_joints), the learner's channels."""
    return [robot.joint_names[j] for j in learned_joints(robot)]
