"""Poses of a robot to draw on its own meshes: a learned primitive of a robot knowledge base, a recording's frame
retargeted to the robot. Link frames are the robot's (z-up world); the renderer turns them into its view."""

from __future__ import annotations

import numpy as np

from primctl import _core
from primctl.config import Config
from primctl.kb.generation import generate_primitive, node_motion
from primctl.kb.names import called
from primctl.kinematics.body import Body, Configurations
from primctl.kinematics.retargeting import retarget_configurations, within_limits
from primctl.kinematics.robots import Robot
from primctl.kinematics.rotations import quaternion_rotation
from primctl.pipeline.retarget import human_motion, retarget_settings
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


def _rest_joints(robot: Robot) -> np.ndarray:
    """(1, J) the robot's rest: every joint at zero, within its limits."""
    return np.clip(np.zeros((1, len(robot.joint_names))), robot.lower_limits, robot.upper_limits)


def _rest_frames(robot: Robot) -> np.ndarray:
    frames, _ = _core.forward_kinematics(robot.model, np.zeros((1, 3)), np.eye(3)[None], _rest_joints(robot))
    return frames[0]


# The live view's meshes: merged on a 1 cm grid (view.meshes.link_meshes), and drawn without supersampling, for
# several poses a second (TALOS: 450 ms a pose in full, 80 ms so; the G1 320 ms and 35 ms; the human body 65 ms).
LIVE_MERGE_DIGITS = 2


def robot_renderer(robot: Robot, merge_digits: int | None = None, **options):
    """A SkeletonRenderer drawing the robot's visual meshes (simplified with merge_digits, see link_meshes), its
    camera set for the robot's size."""
    from primctl.view.skeleton import SkeletonRenderer, z_up_view  # OpenGL (OSMesa): imported by pictures only

    size = robot_height(robot) / HUMAN_HEIGHT
    body = Body(model=robot.model, source=robot.urdf_path, urdf="")
    options.setdefault("distance", 3.2 * size)
    options.setdefault("aim_height", 0.9 * size)
    renderer = SkeletonRenderer(body, meshes=link_meshes(robot.visuals(), merge_digits=merge_digits),
                                world=z_up_view(robot_heading(robot)), **options)
    # Stood back until the robot at rest is in the picture: its height is its highest link origin's, and a robot
    # without a torso or head (two legs under a base, Bolt) was drawn from so near that its legs left the picture.
    rest = robot_motion_poses(robot, _rest_joints(robot), 1.0, "rest").link_frames
    renderer.fit(rest, rest[0, 0, :3, 3])
    return renderer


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
    return robot_motion_poses(robot, joints, motion.rate, f"{robot.name} primitive {called(primitive, motion.names)}")


def robot_node_poses(robot: Robot, node, channels, rate: float, label: str) -> Poses:
    """The generated motion of a node of the engine's state (the live view's playback, as `generate` makes it) of
    a robot's learned joints (channels, radians), within the robot's limits."""
    return robot_motion_poses(robot, within_limits(robot, channels, node_motion(node)[0], rate), rate, label)


def robot_recording_pose(spec: str, robot: Robot, body: Body | None = None,
                         markers: MarkerOptions | None = None) -> Poses:
    """FILE@FRAME of an AMC, BVH or C3D recording retargeted to the robot (from LEAD_IN frames before it); a C3D file
    is solved on `body`, by default the one `markers` makes for its labels."""
    path, frame = parse_frame_spec(spec)
    recording = Recording(path, markers or MarkerOptions(), body=body)
    _check_frame(path, frame, recording)
    human = human_motion(recording)
    first = max(0, frame - LEAD_IN)
    c = human.configurations
    clip = Configurations(c.base_positions[first:frame + 1], c.base_rotations[first:frame + 1],
                          c.joints[first:frame + 1])
    motion = retarget_configurations(robot, human.body, clip, human.frame_rate,
                                     retarget_settings(Config(), human.frame_rate, human), human_rest=human.rest)
    poses = robot_motion_poses(robot, motion.joints[-1:], human.frame_rate, f"{recording.name} frame {frame} on "
                               f"{robot.name}", motion.base_positions[-1:], motion.base_rotations[-1:])
    poses.notes = recording.marker_lines() if recording.markers is not None else []
    return poses


class RobotFramePoser:
    """Live joint frames of a robot (primctl_msgs.joint_frame_t on ROBOT: its URDF joints by name, radians, the
    base pose) to its link frames (z-up world), mimic joints following their masters."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.index = {name: j for j, name in enumerate(robot.joint_names)}
        self.rest = np.clip(np.zeros(len(self.index)), robot.lower_limits, robot.upper_limits)

    def link_frames(self, names, positions, base_position, base_orientation) -> np.ndarray:
        joints = self.rest.copy()
        for name, value in zip(names, positions):
            j = self.index.get(name)
            if j is None:
                raise ValueError(f"a robot frame names joint '{name}', which {self.robot.name} does not have")
            joints[j] = value
        frames, _ = _core.forward_kinematics(self.robot.model, np.asarray(base_position, float)[None],
                                             quaternion_rotation(base_orientation)[None],
                                             self.robot.with_mimics(joints[None]))
        return frames[0]


def link_pose_data(robot: Robot, frames: np.ndarray, frame: int) -> dict:
    """What the live view serves of a robot pose (/robot.json): each link's origin and rotation (z-up world,
    metres) and its parent link (-1 for the root): its skeleton."""
    return {"robot": robot.name, "frame": int(frame), "links": list(robot.model.link_names),
            "parents": [int(robot.model.parent_link(k)) for k in range(len(robot.model.link_names))],
            "positions": np.round(frames[:, :3, 3], 5).tolist(),
            "rotations": np.round(frames[:, :3, :3], 5).tolist()}

