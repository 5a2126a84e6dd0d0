"""Streaming segmentation of recordings, through the C++ segmenter."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from primctl import _core
from primctl.config import DEFAULT_EXCLUDED_JOINTS, Config, ConfigError
from primctl.kb.store import channel_order
from primctl.data import CMU
from primctl.mocap import Motion, read_asf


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
    joints = {name.split(".")[0] for name in channel_names}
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
              if name.split(".")[0] not in excluded and name not in config.input.exclude_channels]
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
        segmentation.downsample = downsample_for(frame_rate, config.input.processing_rate)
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


# The bones of CMU's (Acclaim) skeletons that have a side, each named by its side's letter and its partner's name.
# Their ASF axes are mirror images of each other across the body's sagittal plane (lfemur `axis 0 0 20`, rfemur
# `0 0 -20`; lhumerus `180 -30 -90`, rhumerus `180 30 90`), so the mirror image of a pose exchanges the two
# bones' angles, a rotation about x (flexion) kept and those about y and z negated; the spine's and the head's
# bones keep their own angles, with the same signs. The marker path's joints are these bones' too (`<bone>_<dof>`).
SIDED_BONES = {"hipjoint", "femur", "tibia", "foot", "toes", "clavicle", "humerus", "radius", "wrist", "hand",
               "fingers", "thumb"}
MIDLINE_BONES = {"root", "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head"}


def mirror_map(names: list[str]) -> tuple[list[int], list[float]] | None:
    """The mirror image of the tree's values named `names` (`<bone>.<dof>`, in the tree's order): for each value,
    the value it becomes and its sign (tree.mirror_of, tree.mirror_sign). None where the names are not all CMU's
    bones with rotation dofs, or a bone lacks its partner: other bodies are compared as they are only."""
    index = {name: k for k, name in enumerate(names)}
    of, sign = [], []
    for name in names:
        bone, _, written = name.partition(".")
        dof = written
        if written.isdigit():  # an AMC read without its ASF: its dofs are CMU's, as the shipped skeleton names them
            dofs = _cmu_dofs().get(bone, [])
            dof = dofs[int(written)] if int(written) < len(dofs) else ""
        if dof not in ("rx", "ry", "rz"):
            return None
        if bone in MIDLINE_BONES:
            partner = bone
        elif bone[:1] in ("l", "r") and bone[1:] in SIDED_BONES:
            partner = ("r" if bone[0] == "l" else "l") + bone[1:]
        else:
            return None
        if f"{partner}.{written}" not in index:
            return None
        of.append(index[f"{partner}.{written}"])
        sign.append(1.0 if dof == "rx" else -1.0)
    return of, sign


@functools.lru_cache(maxsize=1)
def _cmu_dofs() -> dict[str, list[str]]:
    """The dofs of every bone of the shipped CMU skeleton (the one an AMC without its ASF is read with)."""
    skeleton = read_asf(CMU / "86.asf")
    return {bone: [d.lower() for d in skeleton.dof_names(bone)] for bone in skeleton.bones}


def with_mirror(tree: _core.TreeSettings, names: list[str]) -> _core.TreeSettings:
    """The tree's settings with its mirror map for values named `names` (none when tree.mirror is 0 or the
    names have no map: mirror_map)."""
    found = mirror_map(names) if tree.mirror else None
    tree.mirror_of, tree.mirror_sign = found if found is not None else ([], [])
    return tree


def downsample_for(frame_rate: float, processing_rate: float) -> float:
    """Input frames per processed frame for a stream at frame_rate to be processed at processing_rate: their
    ratio, whole or not (120 Hz: 4; 100 Hz: 3.33, each processed frame the time average over 3 1/3 input frames,
    cpp/include/primctl/segmentation/preprocessor.hpp). A stream slower than the processing rate is not
    upsampled: it is processed at its own rate."""
    return max(1.0, float(frame_rate) / float(processing_rate))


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
