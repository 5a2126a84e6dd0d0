"""Recordings retargeted to a robot: the human body's configuration per frame (AMC angles on the CMU body
model of the recording's own skeleton, or markers through the marker IK), then the core's Retargeter. The
learner's robot input stream is made here: the joints the retargeter moves, by URDF name, in radians."""

from __future__ import annotations

import dataclasses

import numpy as np

from primctl import _core
from primctl.config import Config
from primctl.kinematics.body import Body, Configurations, body_from_skeleton, default_body, motion_configurations
from primctl.kinematics.fitting import check_solved, fit_counts, solve_markers
from primctl.kinematics.retargeting import RobotMotion, retarget_configurations
from primctl.kinematics.robots import Robot
from primctl.mocap import MocapFormatError, read_asf
from primctl.data import CMU


@dataclasses.dataclass
class HumanMotion:
    body: Body
    configurations: Configurations
    frame_rate: float
    ik_fit: dict | None = None  # markers: how the IK fitted (fitting.fit_counts)


def human_motion(recording, ik: _core.IkSettings | None = None) -> HumanMotion:
    """The human body's configurations of a sources.Recording: markers through the marker IK (fitting.py:
    warm-started, its first frame placed by a rigid fit), joint angles on the body of the recording's skeleton
    (an AMC without one, as CMU subject 13's: subject 86's)."""
    if recording.markers is not None:
        solved = solve_markers(recording.body, recording.markers, ik)
        check_solved(recording.path, solved, ik, "there is no body to retarget",
                     "the body holds the last solved pose there")
        return HumanMotion(recording.body, Configurations(np.asarray(solved["base_positions"]),
                                                          np.asarray(solved["base_rotations"]),
                                                          np.asarray(solved["joints"])), recording.frame_rate,
                           fit_counts(solved["status"], solved["rms"]))
    motion = recording.motion
    if motion.path.lower().endswith(".bvh"):
        raise MocapFormatError(motion.path, None, "retargeting reads AMC joint angles (on the CMU body model) or "
                                                  "markers (C3D, --virtual-markers); BVH has its own skeleton")
    if motion.skeleton is not None:
        body, skeleton = body_from_skeleton(motion.skeleton), motion.skeleton
    else:
        body, skeleton = default_body(), read_asf(CMU / "86.asf")
    return HumanMotion(body, motion_configurations(motion, body, skeleton), motion.frame_rate)


def retarget_settings(config: Config, frame_rate: float) -> _core.RetargetSettings:
    settings = config.retarget.to_core()
    settings.frame_rate = float(frame_rate)
    return settings


def retarget_recording(recording, robot: Robot, config: Config) -> RobotMotion:
    human = human_motion(recording, config.ik.to_core())
    motion = retarget_configurations(robot, human.body, human.configurations, human.frame_rate,
                                     retarget_settings(config, human.frame_rate))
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
