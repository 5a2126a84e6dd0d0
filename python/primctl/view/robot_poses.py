"""Poses of a robot to draw on its own meshes: a learned primitive of a robot knowledge base, a recording's frame
retargeted to the robot. Link frames are the robot's (z-up world); the renderer turns them into its view."""

from __future__ import annotations

import numpy as np

from primctl import _core
from primctl.kb.generation import generate_primitive
from primctl.kinematics.body import Body, Configurations
from primctl.kinematics.retargeting import retarget_configurations, within_limits
from primctl.kinematics.robots import Robot
from primctl.pipeline.retarget import human_motion
from primctl.sources import MarkerOptions, Recording
from primctl.view.meshes import link_meshes
from primctl.view.poses import Poses, _check_frame, parse_frame_spec

# The CMU body's standing height, which the renderer's camera distance is made for.
HUMAN_HEIGHT = 1.75
# Frames retargeted before the one drawn: the retargeter is warm-started, and feet are planted over time.
LEAD_IN = 240


def robot_height(robot: Robot) -> float:
    """Standing height (metres): the highest link origin above the lowest sole point, at rest."""
    frames = _rest_frames(robot)
    return float(frames[:, 2, 3].max() - robot.lowest_sole(frames[None])[0])


def _rest_frames(robot: Robot) -> np.ndarray:
    rest = np.clip(np.zeros((1, len(robot.joint_names))), robot.lower_limits, robot.upper_limits)
    frames, _ = _core.forward_kinematics(robot.model, np.zeros((1, 3)), np.eye(3)[None], rest)
    return frames[0]


def robot_renderer(robot: Robot, **options):
    """A SkeletonRenderer drawing the robot's visual meshes, its camera set for the robot's size."""
    from primctl.view.skeleton import SkeletonRenderer, z_up_view  # OpenGL (OSMesa): imported by pictures only

    size = robot_height(robot) / HUMAN_HEIGHT
    body = Body(model=robot.model, source=robot.urdf_path, urdf="")
    options.setdefault("distance", 3.2 * size)
    options.setdefault("aim_height", 0.9 * size)
    return SkeletonRenderer(body, meshes=link_meshes(robot.visuals()), world=z_up_view(robot_heading(robot)),
                            **options)


def robot_heading(robot: Robot) -> float:
    """Where the robot faces at rest (radians about z from x): left of its right foot is its left (iCub's root
    frame looks backward, the others' forward)."""
    frames = _rest_frames(robot)
    left_foot, right_foot = robot.foot_links()
    left = frames[left_foot, :3, 3] - frames[right_foot, :3, 3]
    forward = np.cross(left, [0.0, 0.0, 1.0])
    return float(np.arctan2(forward[1], forward[0]))


def robot_motion_poses(robot: Robot, joints: np.ndarray, rate: float, label: str, base_positions=None,
                       base_rotations=None) -> Poses:
    """The robot in these joint configurations (T, J); without a base pose it stands where it is at rest,
    lifted or lowered so that its lowest sole point over the clip touches the floor."""
    n = len(joints)
    rotations = np.tile(np.eye(3), (n, 1, 1)) if base_rotations is None else np.asarray(base_rotations, float)
    positions = np.zeros((n, 3)) if base_positions is None else np.asarray(base_positions, float)
    frames, _ = _core.forward_kinematics(robot.model, positions, rotations, np.asarray(joints, float))
    if base_positions is None:
        lowest = float(robot.lowest_sole(frames).min())
        positions = positions.copy()
        positions[:, 2] -= lowest
        frames, _ = _core.forward_kinematics(robot.model, positions, rotations, np.asarray(joints, float))
    return Poses(frames, None, rate, label)


def robot_primitive_poses(kb_path, primitive: int, robot: Robot) -> Poses:
    """A robot knowledge base's primitive, generated and brought within the robot's limits (as `generate`
    exports it)."""
    motion = generate_primitive(kb_path, primitive)
    joints = within_limits(robot, motion.channels, motion.frames, motion.rate)
    return robot_motion_poses(robot, joints, motion.rate, f"{robot.name} primitive {primitive}")


def robot_recording_pose(spec: str, robot: Robot, body: Body | None = None,
                         markers: MarkerOptions | None = None) -> Poses:
    """FILE@FRAME of an AMC or C3D recording retargeted to the robot (from LEAD_IN frames before it); a C3D file
    is solved on `body`, by default the one `markers` makes for its labels."""
    path, frame = parse_frame_spec(spec)
    recording = Recording(path, markers or MarkerOptions(), body=body)
    _check_frame(path, frame, recording.frames)
    human = human_motion(recording)
    first = max(0, frame - LEAD_IN)
    c = human.configurations
    clip = Configurations(c.base_positions[first:frame + 1], c.base_rotations[first:frame + 1],
                          c.joints[first:frame + 1])
    motion = retarget_configurations(robot, human.body, clip, human.frame_rate)
    poses = robot_motion_poses(robot, motion.joints[-1:], human.frame_rate, f"{recording.name} frame {frame} on "
                               f"{robot.name}", motion.base_positions[-1:], motion.base_rotations[-1:])
    poses.notes = recording.marker_lines() if recording.markers is not None else []
    return poses
