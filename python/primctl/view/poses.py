"""Poses to draw: a frame of a recording (AMC, or C3D through the IK), a learned primitive's generated motion,
a live joint frame. Everything goes through the core's forward kinematics of one body model."""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from primctl import _core, data
from primctl.kb.generation import ROOT_TRANSLATION, bvh_channel_names, generate_primitive, knowledge_base_body, \
    node_motion
from primctl.kb.names import called
from primctl.kb.store import open_knowledge_base
from primctl.kinematics.asf_bvh import dof_named
from primctl.kinematics.asf_urdf import metres_per_unit
from primctl.kinematics.bvh_urdf import length_unit
from primctl.kinematics.body import Body, BodyModelError, Configurations, body_from_bvh, body_from_skeleton, \
    bvh_configurations, bvh_motion_configurations, channel_configurations, default_body, forward, motion_configurations
from primctl.kinematics.fitting import TOO_FEW, solve_markers
from primctl.kinematics.rotations import quaternion_rotation
from primctl.mocap.captures import is_marker_capture
from primctl.mocap import read_asf
from primctl.mocap.errors import MocapFormatError
from primctl.sources import MarkerOptions, Recording


@dataclasses.dataclass
class Poses:
    link_frames: np.ndarray        # (n, links, 4, 4)
    markers: np.ndarray | None     # (n, M, 3), NaN where occluded; None when markers were not the input
    rate: float
    label: str
    model_markers: np.ndarray | None = None  # (n, M, 3): where the fitted body puts the markers (marker input)
    body: Body | None = None       # the body they are poses of, when the input chose it (a C3D file's marker set)
    notes: list[str] = dataclasses.field(default_factory=list)  # what the input says of itself (markers found ...)

    def marker_errors(self) -> np.ndarray | None:
        """(n, M) metres from each measured marker to the model's, NaN where occluded; None without markers."""
        if self.markers is None or self.model_markers is None:
            return None
        return np.linalg.norm(self.markers - self.model_markers, axis=2)


def default_skeleton():
    return read_asf(data.CMU / "86.asf")


def on_floor(configurations: Configurations, body: Body) -> Configurations:
    """The same motion lifted or lowered so that its lowest point over the whole clip touches the floor (y = 0):
    generated motion and root-less joint frames carry no height of their own."""
    frames, _ = forward(body, configurations)
    lowest = float(frames[:, :, 1, 3].min())
    moved = configurations.base_positions.copy()
    moved[:, 1] -= lowest - 0.02
    return Configurations(moved, configurations.base_rotations, configurations.joints)


def parse_frame_spec(spec: str) -> tuple[str, int]:
    """'FILE@FRAME' (frames counted from 0)."""
    path, at, frame = spec.rpartition("@")
    if not at or not path:
        raise ValueError(f"{spec!r}: give the pose as FILE@FRAME, e.g. 86_01.amc@120")
    try:
        number = int(frame)
    except ValueError:
        raise ValueError(f"{spec!r}: the frame after '@' must be a number, got {frame!r}") from None
    if number < 0:
        raise ValueError(f"{spec!r}: frames are counted from 0")
    return path, number


def recording_pose(spec: str, body: Body | None = None, asf=None, markers: MarkerOptions | None = None) -> Poses:
    """One frame of a recording: AMC angles directly (BVH on its own skeleton), C3D markers through the IK
    (of every frame from the file's first, as `ik` solves them: the pose `ik` gives that frame), with the measured
    markers and the fitted body's. A C3D file without `body` is solved on the body `markers` makes for
    its labels; its markers come in the model's frame (upright whatever the lab's up axis)."""
    path, frame = parse_frame_spec(spec)
    if not os.path.exists(path):
        raise MocapFormatError(path, None, "no such file")
    markers = markers or MarkerOptions()
    bvh = path.lower().endswith(".bvh")
    if bvh and body is not None:
        raise ValueError(f"{path}: a BVH recording is drawn on its own skeleton; a body model or subject is not "
                         f"used (leave --model, --marker-set and --subject out)")
    # An AMC is drawn on its own skeleton's body (its bones' names, lengths, axes and rotation orders) unless a
    # body was asked for; without a skeleton, on the shipped CMU model.
    own = not is_marker_capture(path) and not bvh and body is None and markers.chooses_marker_set
    if not is_marker_capture(path) and not bvh and not own:
        body = body or markers.body()
    recording = Recording(path, markers, asf=asf, body=body)
    body = drawn_body(recording) or markers.body()
    _check_frame(path, frame, recording)
    if recording.markers is not None:
        observed = np.ascontiguousarray(recording.markers[:frame + 1], dtype=np.float64)
        c = _fitted(body, observed, path, frame)
        frames, model_markers = forward(body, c)
        name = os.path.basename(path)
        label = f"{name} frame {frame} (the file's {recording.first_frame + frame}; IK, {body.marker_set})"
        return Poses(frames, observed[-1:], recording.frame_rate, label, model_markers=model_markers, body=body,
                     notes=recording.marker_lines())
    motion = recording.motion
    c = recording_configurations(recording, body)
    pick = Configurations(c.base_positions[frame:frame + 1], c.base_rotations[frame:frame + 1],
                          c.joints[frame:frame + 1])
    if not all(np.isfinite(v).all() for v in (pick.base_positions, pick.base_rotations, pick.joints)):
        raise MocapFormatError(path, None, f"frame {frame} was read as missing (its values are not all numbers, "
                                           f"as the reader said): no pose to draw; choose another frame")
    frames, _ = forward(body, pick)
    return Poses(frames, None, motion.frame_rate, f"{motion.name} frame {frame}", body=body)


def recording_configurations(recording, body: Body) -> Configurations:
    """A joint-angle recording's (sources.Recording) configurations on `body` (the one its poses are drawn on,
    drawn_body): a BVH file's on its own skeleton, an AMC's through its ASF (the shipped subject 86's without
    one); the base where the recording puts its root (metres, y up), as `show pose FILE@N` draws it."""
    motion = recording.motion
    if motion.hierarchy is not None:
        return bvh_motion_configurations(motion, body)
    return motion_configurations(motion, body, motion.skeleton or default_skeleton())


def drawn_body(recording) -> Body | None:
    """The body a recording's own poses are drawn on where it brings one: a C3D file's (the set its labels
    match, or the one given), a BVH file's skeleton, an AMC's own ASF skeleton (its bones' names, lengths, axes
    and rotation orders) where no body was given for it; None for an AMC without one (the body model of the
    run)."""
    motion = getattr(recording, "motion", None)
    if motion is not None and motion.hierarchy is not None:
        return body_from_bvh(motion.hierarchy)
    if motion is not None and motion.skeleton is not None and recording.body is None:
        return body_from_skeleton(motion.skeleton, markers=[])
    return recording.body


def _fitted(body: Body, observed: np.ndarray, path: str, frame: int) -> Configurations:
    """The configuration of the last of the frames (n, M, 3), the file's from its first: the IK of them all in order
    (solve_markers, what `ik`, `learn` and primd track a stream with), so that the pose drawn is the one `ik`
    gives that frame. (Started afresh 120 frames before it, the IK could settle a limb in another pose that `ik`,
    tracking the take, never took: 209 mm off.)"""
    solved = solve_markers(body, observed)
    status = np.asarray(solved["status"])
    if (status == TOO_FEW).all():
        raise MocapFormatError(path, None, f"no frame of 0..{frame} shows the {_core.IkSettings().min_markers} "
                                           f"markers of the set {body.marker_set} the IK needs: no pose to fit")
    if int(status[-1]) == TOO_FEW:
        seen = int(np.isfinite(observed[-1]).all(axis=1).sum())
        raise ValueError(f"{path}: frame {frame} has {seen} markers of the set {body.marker_set}, fewer than the IK "
                         f"needs: its pose cannot be fitted (choose another frame)")
    return Configurations(solved["base_positions"][-1:], solved["base_rotations"][-1:], solved["joints"][-1:])


def _check_frame(path, frame, recording) -> None:
    """ValueError for a frame beyond the recording's; a C3D file's own numbering is said, and where a frame of that
    numbering is (as `@N`). A recording without frames is an input error."""
    if recording.frames == 0:
        raise MocapFormatError(path, None, "has no frames: no pose to draw")
    if frame >= recording.frames:
        raise ValueError(f"{path}: has {recording.frames} frames ({recording.frames_said(frame, '@')}), asked for "
                         f"frame {frame}")


def primitive_poses(kb_path, primitive: int, body: Body | None = None) -> Poses:
    """The generated motion of a learned primitive (deterministic generation from its exemplars) on the body,
    labelled with its number and name."""
    motion = generate_primitive(kb_path, primitive)
    kb = open_knowledge_base(kb_path)
    try:
        scale = float(kb.meta("angle_scale", 1.0))
    finally:
        kb.close()
    return motion_poses(motion.channels, motion.angles(scale), motion.rate,
                        f"primitive {called(primitive, motion.names)}",
                        body or knowledge_base_body(kb_path), where=str(kb_path))




def node_poses(node, channels, rate: float, label: str, body: Body | None = None) -> Poses:
    """The generated motion of a node of the engine's state (its exemplars, as `generate` makes it:
    kb.generation.node_motion; values in radians by channel, no root motion) on the body."""
    return motion_poses(channels, node_motion(node)[0], rate, label, body)


def motion_poses(channels, radians: np.ndarray, rate: float, label: str, body: Body | None = None,
                 where: str = "the engine") -> Poses:
    body = body or default_body()
    channels = list(channels)
    if body.hierarchy is None:  # (an AMC read without its skeleton numbers its channels: as JointFramePoser)
        channels = [dof_named(name, body.skeleton or default_skeleton()) for name in channels]
    if not {".".join(j.rsplit("_", 1)) for j in body.joint_names}.intersection(channels):
        raise BodyModelError(f"{where}: its channels ({', '.join(list(channels)[:4])}, ...) are not joints of the "
                             f"body model {body.source}")
    if body.hierarchy is not None:  # a BVH file's skeleton: turned by its channels, stood on the floor
        # (the root's channels, root.tx ... root.rz in a generated motion, are its ROOT's; its translation, in the
        # file's unit, places it: the motion travels as recorded; without it the skeleton stays at its OFFSET)
        channels = bvh_channel_names(channels, body.hierarchy)
        root = body.hierarchy.root.name
        translation = None
        if all(f"{root}.{a}" in channels for a in ("tx", "ty", "tz")):
            translation = radians[:, [channels.index(f"{root}.{a}") for a in ("tx", "ty", "tz")]] * \
                length_unit(body.hierarchy)[1]
        c = on_floor(bvh_configurations(channels, radians, body, translation), body)
        return Poses(forward(body, c)[0], None, rate, label, body=body)
    skeleton = body.skeleton or default_skeleton()
    translation = None  # the root's translation channels (generated root motion) in the skeleton's length unit
    if all(name in channels for name in ROOT_TRANSLATION):
        translation = radians[:, [channels.index(name) for name in ROOT_TRANSLATION]] * metres_per_unit(skeleton)
    c = on_floor(channel_configurations(channels, radians, body, skeleton, translation), body)
    frames, _ = forward(body, c)
    return Poses(frames, None, rate, label)


class JointFramePoser:
    """Live joint frames (primctl_msgs.joint_frame_t: names, radians, an optional base pose) to link frames."""

    def __init__(self, body: Body):
        self.body = body
        # (the root's rotation order and axes: an ASF body's own skeleton, a BVH body's own hierarchy)
        self.skeleton = (body.skeleton or default_skeleton()) if body.hierarchy is None else None
        self.height = None
        self._numbered: dict[str, str] = {}
        # The channels the configurations read (`<bone>.<dof>` of the body's joints, the root's rotation).
        root = "root" if body.hierarchy is None else body.hierarchy.root.name
        self.channels = {".".join(joint.rsplit("_", 1)) for joint in body.joint_names} | {f"{root}.rx", f"{root}.ry",
                                                                                           f"{root}.rz"}

    def _channel(self, name: str) -> str:
        """`<bone>.<k>` (an AMC read without its skeleton numbers its channels) as the k-th degree of freedom of
        the bone in the CMU skeleton, as motion_configurations reads it offline; any other name as it is."""
        if self.skeleton is None or not name.rpartition(".")[2].isdigit():
            return name
        if name not in self._numbered:
            self._numbered[name] = dof_named(name, self.skeleton)
        return self._numbered[name]

    def link_frames(self, names, positions, base_position=None, base_orientation=None) -> np.ndarray:
        names = [self._channel(n if "." in n else n.replace("_", ".", 1)) for n in names]
        if names and not self.channels.intersection(names):  # (read as zeros: the body in its rest pose)
            raise ValueError(f"none of the frame's joints ({', '.join(names[:3])}, ...) is one of the body's")
        angles = np.asarray(positions, float)[None, :]
        c = (channel_configurations(names, angles, self.body, self.skeleton) if self.body.hierarchy is None
             else bvh_configurations(names, angles, self.body))
        if base_position is not None:
            rotation = quaternion_rotation(base_orientation)
            c = Configurations(np.asarray(base_position, float)[None, :], rotation[None], c.joints)
        elif self.height is None:
            self.height = on_floor(c, self.body).base_positions[0, 1]  # root-less input: stand it on the floor once
        if base_position is None:
            c.base_positions[:, 1] = self.height
        frames, _ = forward(self.body, c)
        return frames[0]
