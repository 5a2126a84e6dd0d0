"""Streaming segmentation of recordings, through the C++ segmenter."""

from __future__ import annotations

import dataclasses
import functools
import re

import numpy as np

from primctl import _core
from primctl.config import DEFAULT_EXCLUDED_JOINTS, Config, ConfigError
from primctl.kb.store import channel_joint, channel_order, rotation_orders
from primctl.data import CMU
from primctl.kinematics.asf_urdf import axis_frame
from primctl.kinematics.bvh_names import SIDED_BONES, body_side
from primctl.kinematics.bvh_urdf import rest_positions
from primctl.kinematics.robots import Robot
from primctl.mocap import Motion, read_asf
from primctl.mocap.asf import ROOT
from primctl.mocap.bvh import BvhHierarchy


@dataclasses.dataclass
class Segmentation:
    source: str
    frame_count: int
    boundaries: np.ndarray  # int64 input frame numbers where a new segment starts, increasing, in (0, n)
    kernel_width: float
    counters: dict

    def segments(self) -> list[tuple[int, int]]:
        """[start, end) pairs covering every frame of the recording."""
        edges = [0, *(int(b) for b in self.boundaries), self.frame_count]
        return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def select_channel_indices(channel_names: list[str], config: Config, what: str, root_joint: str = "root") -> list[int]:
    """The channels (named `<joint>.<dof>`) the [input] table keeps; "root" in input.exclude_joints stands for
    the stream's root joint whatever its name (a BVH's Hips)."""
    excluded = set(config.input.exclude_joints)
    if "root" in excluded:
        excluded.add(root_joint)
    # (a channel is `<joint>.<dof>`, its joint all before the last dot: Blender names its bones thigh.L, spine.001)
    joints = {channel_joint(name) for name in channel_names}
    # A joint named by hand that the stream lacks is a typo; the default list names CMU's hands and feet, which
    # other skeletons (a BVH's) do not have.
    typos = [j for j in config.input.exclude_joints
             if j not in joints and j != "root" and j not in DEFAULT_EXCLUDED_JOINTS]
    if typos:
        raise ConfigError(f"input.exclude_joints names joints {what} does not have: {typos} (it has e.g. "
                          f"{sorted(joints)[:6]})")
    unknown = [name for name in config.input.exclude_channels if name not in channel_names]
    if unknown:
        raise ConfigError(f"input.exclude_channels names channels {what} does not have: {unknown} "
                          f"(it has e.g. {channel_names[:4]})")
    chosen = [k for k, name in enumerate(channel_names)
              if channel_joint(name) not in excluded and name not in config.input.exclude_channels]
    if not chosen:
        raise ConfigError(f"input.exclude_joints / exclude_channels leave no channel of {what}")
    return chosen


def select_channels(motion: Motion, config: Config) -> list[int]:
    return select_channel_indices(list(motion.channel_names), config, motion.name, motion.root_joint)


def settings_for_channels(channel_names: list[str], frame_rate: float, config: Config, scale: float,
                          what: str, root_joint: str = "root", order: list[str] | None = None
                          ) -> _core.SegmenterSettings:
    """The C++ settings for a stream of these channels: configured values plus what the stream decides. order:
    the channels a tree or knowledge base holds, in its order (in_order_of); None: the stream's own."""
    segmentation = dataclasses.replace(config.segmentation)
    segmentation.input_width = len(channel_names)
    segmentation.channels = select_channel_indices(channel_names, config, what, root_joint)
    segmentation.channel_scale = [scale] * len(segmentation.channels)
    if "downsample" not in config.explicit.get("segmentation", set()):
        segmentation.downsample = downsample_for(frame_rate, config.input.processing_rate, what)
    settings = segmentation.to_core()
    return settings if order is None else in_order_of(settings, channel_names, order, what)


def in_order_of(settings: _core.SegmenterSettings, channel_names: list[str], order: list[str],
                what: str) -> _core.SegmenterSettings:
    """The segmenter's settings for a stream of `channel_names` taking its kept channels in `order` (the channels a
    knowledge base holds, by name: kb.store.channel_order), each with its own scale: the core reads its input
    columns in that order (segmentation.channels), offline and in primd alike, so that every stream's frames reach
    the tree in the layout it holds. KnowledgeBaseError where the channels are not the same by name."""
    columns = list(settings.channels) or list(range(settings.input_width))
    scales = list(settings.channel_scale) or [1.0] * len(columns)
    taken = channel_order("the knowledge base holds primitives", list(order), what,
                          [channel_names[k] for k in columns])
    settings.channels = [columns[k] for k in taken]
    settings.channel_scale = [scales[k] for k in taken]
    return settings


def kept_names(settings: _core.SegmenterSettings, channel_names: list[str]) -> list[str]:
    """The channels the segmenter with these settings takes from a stream of `channel_names`, in its order."""
    return [channel_names[k] for k in (list(settings.channels) or range(settings.input_width))]


def mirror_map(names: list[str], body=None) -> tuple[list[int], list[float]] | None:
    """The mirror image of the tree's values named `names` (`<joint>.<dof>`, in the tree's order): for each value,
    the value it becomes and its sign (tree.mirror_of, tree.mirror_sign). None where there is none.

    With the recording's skeleton (`body`: an ASF skeleton or a BVH hierarchy) the map is the skeleton's own
    (skeleton_mirror_map); with a robot (kinematics.robots.Robot: the values its joints, named as in its URDF),
    the robot's (robot_mirror_map). Without one, the names must be CMU's bones with rotation dofs, taken to have CMU's
    axes: the map is the shipped CMU skeleton's, whose left and right bones have mirror-image ASF axes (lfemur
    `axis 0 0 20`, rfemur `0 0 -20`), so that a rotation about x is kept and those about y and z negated, the
    spine's and the head's bones too; an AMC read without its ASF numbers its dofs, which are then that
    skeleton's. The marker path's joints are these bones' too (`<bone>_<dof>`)."""
    if isinstance(body, Robot):
        return robot_mirror_map(names, body)
    if body is not None:
        return skeleton_mirror_map(names, body)
    return skeleton_mirror_map(names, _cmu_skeleton(), rotations_only=True)


def _cmu_partner(bone: str) -> str | None:
    """The bone of CMU's skeleton on the other side (lfemur, rfemur); None for a name not CMU's sided one's."""
    if bone[:1] in ("l", "r") and bone[1:] in SIDED_BONES:
        return ("r" if bone[0] == "l" else "l") + bone[1:]
    return None


# Where a joint's side (kinematics.bvh_names.body_side) is written in its name, as exporters write it: Left /
# Right anywhere (LeftUpLeg, mixamorig:LeftArm), L / R as a word or before a capital (L_Thigh, Bip01 L Thigh,
# LHipJoint), a prefix l_ / r_ (iCub's l_hip_pitch), a suffix _l / _r or .L / .R (thigh_l, thigh.L); CMU's bones
# (lfemur) by _cmu_partner. Each: the left side's pattern, the right side's; the partner's name is the name with it
# exchanged.
_SIDES = [(re.compile(left), re.compile(right)) for left, right in (
    (r"Left", r"Right"), (r"left", r"right"), (r"LEFT", r"RIGHT"),
    (r"(?<![A-Za-z])L(?=[A-Z_ .]|$)", r"(?<![A-Za-z])R(?=[A-Z_ .]|$)"), (r"^l(?=[_ .])", r"^r(?=[_ .])"),
    (r"(?<=[_.])[lL]$", r"(?<=[_.])[rR]$"))]
_OTHER_SIDE = {"Left": "Right", "left": "right", "LEFT": "RIGHT", "L": "R", "l": "r"}
_OTHER_SIDE.update({v: k for k, v in _OTHER_SIDE.items()})


def joint_partner(name: str, joints) -> str | None:
    """The joint of `joints` on the other side of the body from `name` (a joint of no side: itself); None when the
    name has a side and its partner is not among `joints`."""
    cmu = _cmu_partner(name)
    if cmu is not None:
        return cmu if cmu in joints else None
    side = body_side(name)
    if side is None:
        return name
    for left, right in _SIDES:
        written = left if side == "left" else right
        if written.search(name):
            partner = written.sub(lambda match: _OTHER_SIDE[match.group(0)], name)
            return partner if partner in joints and body_side(partner) not in (None, side) else None
    return None


def skeleton_mirror_map(names: list[str], body, tolerance: float = 0.05,
                        rotations_only: bool = False) -> tuple[list[int], list[float]] | None:
    """The mirror map of values named `<joint>.<dof>` (rotations rx/ry/rz, translations tx/ty/tz) by a skeleton's
    own geometry: an ASF skeleton (mocap.AsfSkeleton: each bone's frame its axis line) or a BVH hierarchy
    (mocap.bvh.BvhHierarchy: every joint's frame the world's at rest).

    The mirror is the reflection S across the body's sagittal plane, its normal the axis along which the sided
    joints' rest places differ most. Joint a's value becomes its partner b's (joint_partner): a turn R of a about
    its frame C_a is, mirrored, S C_a R C_a^T S = C_b R' C_b^T, so R' = M R M^T with M = C_b^T S C_a; where M is a
    diagonal matrix of signs (within `tolerance`), a rotation about axis k keeps its angle times -M_kk and a
    translation along k its value times M_kk. None when a joint's partner is missing, a pair's M is not
    diagonal (left and right frames that are not mirror images: another exporter's axes), or a dof is not one of
    those six (rotations_only: of the three rotations)."""
    frames, places = _joint_frames(body)
    index = {name: k for k, name in enumerate(names)}
    pairs = {joint: joint_partner(joint, frames) for joint in frames}
    reflection = _sagittal_reflection(pairs, places)
    if reflection is None:
        return None
    of, sign = [], []
    for name in names:
        joint, _, written = name.rpartition(".")
        dof = written
        if written.isdigit() and not isinstance(body, BvhHierarchy) and joint in frames:  # an AMC's numbered dofs
            dofs = [d.lower() for d in body.dof_names(joint)]
            dof = dofs[int(written)] if int(written) < len(dofs) else ""
        partner = pairs.get(joint)
        if partner is None or dof not in _DOF_AXES or f"{partner}.{written}" not in index or (
                rotations_only and not dof.startswith("r")):
            return None
        m = frames[partner].T @ reflection @ frames[joint]
        if np.abs(m - np.diag(np.diag(m))).max() > tolerance:
            return None
        kind, axis = _DOF_AXES[dof]
        of.append(index[f"{partner}.{written}"])
        sign.append(float(np.sign(m[axis, axis]) * (-1.0 if kind == "r" else 1.0)))
    return of, sign


def _sagittal_reflection(pairs: dict[str, str | None], places: dict[str, np.ndarray]) -> np.ndarray | None:
    """The reflection S (3x3) across the body's sagittal plane: its normal the axis along which the rest places
    of the sided joints (`pairs`: each joint's partner, joint_partner) differ most. None without a sided pair."""
    sided = [(a, b) for a, b in pairs.items() if b is not None and b != a]
    if not sided:
        return None
    lateral = int(np.argmax(sum((np.abs(places[a] - places[b]) for a, b in sided), np.zeros(3))))
    return np.diag([-1.0 if k == lateral else 1.0 for k in range(3)])


def robot_mirror_map(names: list[str], robot: Robot, tolerance: float = 0.05) -> tuple[list[int], list[float]] | None:
    """The mirror map of a robot's joint values named `names` (its URDF's joint names) by its geometry at the
    zero pose (Robot.joint_axes_at_rest). The joints are paired by the side their names say (joint_partner:
    leg_left_1_joint / leg_right_1_joint, LHipPitch / RHipPitch, left_knee_joint ...); S reflects across the
    sagittal plane (_sagittal_reflection). A turn by q about joint a's world axis u_a is, mirrored, a turn by -q
    about S u_a (a reflection reverses the sense of turning); a slide along u_a slides along S u_a. So where its
    partner b's axis u_b is S u_a (within `tolerance`) the value becomes b's negated (a turn) or kept (a slide),
    where u_b is -S u_a the other way round. A joint of no side is its own partner (a waist's yaw: negated; its
    pitch: kept). None when a joint's partner is missing, its axis is not the mirror image of the joint's (a robot
    whose sides are not mirror images at its zero pose), or a joint of no side is off the sagittal plane (by more
    than `tolerance` times the sided pairs' mean distance apart: a knee named without a side read, genou_gauche,
    which is its own partner by its name and not by its place)."""
    axes = robot.joint_axes_at_rest()
    index = {name: k for k, name in enumerate(names)}
    pairs = {joint: joint_partner(joint, axes) for joint in axes}
    places = {joint: place for joint, (_, _, place) in axes.items()}
    reflection = _sagittal_reflection(pairs, places)
    if reflection is None:
        return None
    sided = [(places[a], places[b]) for a, b in pairs.items() if b is not None and b != a]
    width = float(np.mean([np.linalg.norm(a - b) for a, b in sided]))
    middle = np.mean([(a + b) / 2 for a, b in sided], axis=0)
    of, sign = [], []
    for name in names:
        partner = pairs.get(name)
        if partner is None or partner not in index:
            return None
        if partner == name and np.linalg.norm(reflection @ (places[name] - middle) - (places[name] - middle)) > \
                tolerance * width:
            return None
        kind, axis, _ = axes[name]
        image = reflection @ axis
        along = float(image @ axes[partner][1])
        if np.abs(image - np.sign(along) * axes[partner][1]).max() > tolerance:
            return None
        of.append(index[partner])
        sign.append(float(np.sign(along) * (-1.0 if kind == "r" else 1.0)))
    return of, sign


_DOF_AXES = {f"{kind}{axis}": (kind, k) for kind in "rt" for k, axis in enumerate("xyz")}


def _joint_frames(body) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Each joint's frame at rest (3x3, its axes in the world's) and rest place, of an ASF skeleton (a bone's frame
    its axis line, its place where it ends) or a BVH hierarchy (every frame the world's, its place its OFFSETs')."""
    if isinstance(body, BvhHierarchy):
        places = rest_positions(body)
        return {name: np.eye(3) for name in places}, places
    parent = {child: bone for bone, children in body.children.items() for child in children}
    places: dict[str, np.ndarray] = {}

    def place(bone):
        if bone not in places:
            b = body.bones.get(bone)
            start = place(parent[bone]) if bone in parent else np.zeros(3)
            places[bone] = start + (np.asarray(b.direction) * b.length if b is not None else 0.0)
        return places[bone]

    frames = {}
    for bone in [ROOT, *body.bones]:
        place(bone)
        frames[bone] = axis_frame(body, bone)
    return frames, places


@functools.lru_cache(maxsize=1)
def _cmu_skeleton():
    """The shipped CMU skeleton (the one an AMC without its ASF is read with)."""
    return read_asf(CMU / "86.asf")


def skeleton_of(source):
    """The skeleton a recording's values are angles of (a Motion's, or a file source's that has one): an AMC's ASF
    skeleton or a BVH file's hierarchy; None otherwise (the channels' names then give the mirror map)."""
    motion = source if isinstance(source, Motion) else getattr(source, "motion", None)
    return None if motion is None else motion.skeleton or motion.hierarchy


def stream_rotation_orders(source, channels: list[str], through_ik: bool = False) -> dict[str, str] | None:
    """The rotation orders (kb.store.rotation_orders) of the joints of a stream's `channels`: an AMC's as its
    skeleton lists them, a BVH file's and the IK's (through_ik, or a source of markers: the body model's chain)
    reversed; None where nothing says them (an AMC read without its ASF, a bus recording's joint frames)."""
    if through_ik or getattr(source, "markers", None) is not None:
        return rotation_orders(channels, as_listed=False)
    motion = source if isinstance(source, Motion) else getattr(source, "motion", None)
    if motion is None or (motion.skeleton is None and motion.hierarchy is None):
        return None
    return rotation_orders(channels, as_listed=motion.skeleton is not None)


def with_mirror(tree: _core.TreeSettings, names: list[str], mirror=None) -> _core.TreeSettings:
    """The tree's settings with its mirror map: `mirror` when given (a knowledge base's, or one of the recording's
    skeleton: mirror_map), else the one of values named `names`; none when tree.mirror is 0 or there is none
    (an empty map, () or None)."""
    found = (mirror if mirror is not None else mirror_map(names)) if tree.mirror else None
    tree.mirror_of, tree.mirror_sign = found if found else ([], [])
    return tree


def downsample_for(frame_rate: float, processing_rate: float, what: str = "a stream") -> float:
    """Input frames per processed frame for a stream at frame_rate to be processed at processing_rate: their
    ratio, whole or not (120 Hz: 4; 100 Hz: 3.33, each processed frame the time average over 3 1/3 input frames,
    cpp/include/primctl/segmentation/preprocessor.hpp). A stream slower than the processing rate is upsampled
    (25 Hz at 30 Hz: 5/6, each processed frame interpolated between the two input frames around it), down to
    the core's smallest ratio (a stream a hundred times slower): ConfigError below it."""
    ratio = float(frame_rate) / float(processing_rate)
    smallest = _core.setting_ranges()["segmentation"]["downsample"].min
    if ratio < smallest:
        raise ConfigError(f"{what} at {float(frame_rate):g} Hz cannot be processed at input.processing_rate = "
                          f"{float(processing_rate):g} Hz: it would be upsampled by more than {1 / smallest:g} "
                          f"times (segmentation.downsample {ratio:.6g} is below {smallest:g})")
    return ratio


def processed_rate(frame_rate: float, settings) -> float:
    """The processed frames per second of a stream at frame_rate segmented with these settings (the core's or
    the [segmentation] table's): 30.0 for 250 Hz processed at 30 Hz, not 29.999999999999996."""
    return float(f"{float(frame_rate) / float(settings.downsample):.12g}")


def segmenter_settings(motion: Motion, config: Config, order: list[str] | None = None) -> _core.SegmenterSettings:
    """The C++ settings for one joint-angle recording (AMC angles are scaled by input.angle_scale); order: as
    settings_for_channels."""
    return settings_for_channels(list(motion.channel_names), motion.frame_rate, config, config.input.angle_scale,
                                 motion.name, motion.root_joint, order)


def ik_channel_names(joint_names: list[str]) -> list[str]:
    """IK output channels as `<joint>.<dof>` (URDF joints `<bone>_<dof>` as primctl model from-asf names them)."""
    return [name.replace("_", ".", 1) if name.count("_") == 1 else name for name in joint_names]


def segment_motion(motion: Motion, config: Config) -> Segmentation:
    segmenter = _core.Segmenter(segmenter_settings(motion, config))
    decided = segmenter.run(np.ascontiguousarray(motion.frames, dtype=np.float64))
    rest = segmenter.finish()
    counters = segmenter.counters
    return Segmentation(
        source=motion.path, frame_count=len(motion), boundaries=np.concatenate([decided, rest]).astype(np.int64),
        kernel_width=segmenter.kernel_width,
        counters={name: getattr(counters, name) for name in
                  ("frames", "invalid_frames", "processed_frames", "points", "windows", "boundaries",
                   "forced_decisions")})
