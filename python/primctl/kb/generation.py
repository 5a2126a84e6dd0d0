"""Motion and primitive sequences from a knowledge base: deterministic generation of a primitive (its medoid
exemplar time-warped to its HMM's mean state durations, with the root motion of the segment it came from; or
the HMM's state means), most likely paths and random walks over the primitive graph. docs/generation.md."""

from __future__ import annotations

import csv
import dataclasses
import functools
import os

import numpy as np

from primctl import _core
from primctl.data import CMU
from primctl.kb.names import called
from primctl.kb.store import KnowledgeBaseError, channel_joint, open_knowledge_base
from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh, dof_named
from primctl.kinematics.body import BodyModelError, body_from_bvh, body_from_skeleton, root_angles, root_rotations
from primctl.kinematics.robots import RobotError, load_robot
from primctl.kinematics.rotations import heading_about_y, ry
from primctl.mocap.captures import is_marker_capture
from primctl.mocap import MocapFormatError, read_asf, read_bvh, read_motion
from primctl.mocap.amc import find_skeleton
from primctl.mocap.bvh import write_bvh
from primctl.mocap.asf import ROOT
from primctl.outputs import atomic_output, exact
from primctl.sources.logs import is_bus_recording

# How a primitive is generated: "exemplars" (generate_from_exemplars in the core: the medoid exemplar warped to
# the mean state durations, root motion included) or "state-means" (hmm_generate: the HMM's state means, the
# baseline the benchmark measures against).
METHODS = ("exemplars", "state-means")
# The root's translation channels: not angles, so not scaled by the knowledge base's angle scale.
ROOT_TRANSLATION = ("root.tx", "root.ty", "root.tz")


# The low-pass width (frames) generation accepts, as the core defines it (GenerationSettings' field table): the
# core sizes its filter from it, so it refuses anything outside; checked here first for a message without a
# traceback from the command line.
_SMOOTHING = _core.setting_ranges()["generation"]["smoothing"]
SMOOTHING_RANGE = (_SMOOTHING.min, _SMOOTHING.max)


def check_smoothing(smoothing: float) -> float:
    try:
        value = float(smoothing)
    except (TypeError, ValueError):
        raise ValueError(f"smoothing must be a number of frames, got {smoothing!r}") from None
    if not _SMOOTHING.contains(value):
        raise ValueError(f"smoothing = {value!r} frames is out of range {_SMOOTHING.text}")
    return value


@dataclasses.dataclass
class GeneratedMotion:
    primitive: int
    channels: list[str]   # "<joint>.<dof>"; root motion (when included) as root.tx, ..., root.rz at the end
    rate: float           # Hz
    frames: np.ndarray    # (T, channels), in the recording's units (degrees for AMC, its length unit for root.t*)
    primitives: np.ndarray | None = None  # (T,) the primitive each frame was generated from
    names: dict = dataclasses.field(default_factory=dict)  # primitive -> its name (kb name)
    method: str = "exemplars"
    note: str = ""        # what was left out and why (no root motion: its source is not readable), or ""
    angle_scale: float = 1.0  # the knowledge base's: radians per unit of the frames' angles (AMC: pi / 180)
    lengths: list[int] | None = None  # a sequence's: the frames of each of its primitives, one after the other

    def angles(self, angle_scale: float) -> np.ndarray:
        """The frames with every angle times angle_scale (the knowledge base's: degrees to radians) and the root's
        translation as it is."""
        scales = np.array([1.0 if name in ROOT_TRANSLATION else angle_scale for name in self.channels])
        return self.frames * scales

    def degrees(self) -> np.ndarray:
        """The frames with every angle in degrees, whatever the recordings learned were in (AMC degrees, or the
        IK's radians), and the root's translation as it is: what the CSV export writes."""
        scales = np.array([1.0 if name in ROOT_TRANSLATION else np.rad2deg(self.angle_scale) for name in self.channels])
        return self.frames * scales

    def parts(self) -> list[dict]:
        """The primitives one after the other: {"primitive", "name" (or None), "first_frame", "frames"}; a
        sequence's as it went (a primitive that follows itself is two parts)."""
        nodes = self.primitives if self.primitives is not None else np.full(len(self.frames), self.primitive)
        ends = set(np.cumsum(self.lengths).tolist()) if self.lengths is not None else set()
        out, start = [], 0
        for k in range(1, len(nodes) + 1):
            if k == len(nodes) or k in ends or nodes[k] != nodes[start]:
                node = int(nodes[start])
                out.append({"primitive": node, "name": self.names.get(node), "first_frame": start,
                            "frames": k - start})
                start = k
        return out

    def frame_primitives(self) -> list[tuple[int, str]]:
        """(primitive, name or "") of every frame: the exports' last two columns."""
        return [(part["primitive"], part["name"] or "") for part in self.parts() for _ in range(part["frames"])]


def _restored(path):
    kb = open_knowledge_base(path)
    try:
        restored = kb.restore()
        if restored is None:
            raise KnowledgeBaseError(f"{path}: nothing learned yet")
        return kb, restored
    except Exception:
        kb.close()
        raise


def leaves_below(tree: _core.PrimitiveTree, node: int) -> list[int]:
    """The primitives (leaves) at or below a node of the tree, in id order."""
    if node != 0 and tree.is_leaf(node):
        return [node]
    return sorted(leaf for child in tree.node(node).children for leaf in leaves_below(tree, child))


def check_primitive(tree: _core.PrimitiveTree, primitive: int, path) -> None:
    """A primitive is a leaf of the tree: a group above primitives, or a number the tree does not have, is
    refused, naming the primitives there are (below the group, or in the tree)."""
    check_node(tree, primitive, path)
    if not tree.is_leaf(primitive):
        raise KnowledgeBaseError(f"{path}: node {primitive} is a group of primitives, not a primitive; the "
                                 f"primitives below it: {_listed(leaves_below(tree, primitive))}")


def check_node(tree: _core.PrimitiveTree, node: int, path) -> None:
    if not 0 < node < len(tree.nodes):
        raise KnowledgeBaseError(f"{path}: no primitive {node} (primitives: {_listed(leaves_below(tree, 0))})")


def _listed(ids: list[int]) -> str:
    return ", ".join(map(str, ids)) if ids else "none yet"


def generate_primitive(path, primitive: int, smoothing: float | None = None, method: str = "exemplars",
                       groups: bool = False) -> GeneratedMotion:
    """The motion of a primitive (a leaf), generated from its exemplars (docs/generation.md) or its HMM's state
    means (method "state-means"); groups: any node of the tree (a group's, as the graph's paths go through
    them)."""
    if smoothing is not None:
        smoothing = check_smoothing(smoothing)
    if method not in METHODS:
        raise ValueError(f"generation method must be one of {', '.join(METHODS)}, got {method!r}")
    kb, restored = _restored(path)
    try:
        if groups:
            check_node(restored.tree, primitive, path)
        else:
            check_primitive(restored.tree, primitive, path)
        node = restored.tree.node(primitive)
        members = list(node.members)
        scale = float(kb.meta("angle_scale", 1.0))
        channels = list(kb.meta("channels") or [])
        rate = float(kb.meta("processing_rate", 30.0))
        # (a robot knowledge base's export stays in the robot's joint space; a configuration that learns the root's
        # channels has them in the exemplars already)
        learned_root = kb.meta("robot") is not None or any(name.startswith("root.") for name in channels)
        root = {"channels": [], "note": "" if members else "no exemplar kept: state means"}

        def root_of(medoid):  # the root channels over the medoid's segment, from its source recording
            root["channels"], values, root["note"] = _root_motion(kb, medoid.segment)
            return values

        frames, carried, method = node_motion(node, smoothing, method, None if learned_root else root_of)
        frames = frames / scale
        if carried is not None:
            frames, channels = np.concatenate([frames, carried], axis=1), channels + root["channels"]
        return GeneratedMotion(primitive=primitive, channels=channels, rate=rate, frames=frames,
                               primitives=np.full(len(frames), primitive), names=restored.names,
                               method=method, note=root["note"], angle_scale=scale)
    finally:
        kb.close()


def node_motion(node, smoothing: float | None = None, method: str = "exemplars", carried_for=None
                ) -> tuple[np.ndarray, np.ndarray | None, str]:
    """The motion of a node of the tree (a _core node: its model and its members, as a knowledge base or the
    engine's state gives them), in the kernels' units: (frames (T, channels), the values carried_for(medoid
    member) gives (the root channels over the medoid's segment; None: none) warped with them, or None; the method
    used). Exemplars: the medoid warped to the mean state durations (docs/generation.md), unsmoothed unless
    smoothing is given; state means (method "state-means", or a node that kept no exemplar) smoothed by default.
    One implementation for `generate`, `show primitive`, `sequence --export` and the live view's playback."""
    if method not in METHODS:
        raise ValueError(f"generation method must be one of {', '.join(METHODS)}, got {method!r}")
    settings = _core.GenerationSettings()
    if smoothing is not None:
        settings.smoothing = check_smoothing(smoothing)
    members = list(node.members)
    if method == "state-means" or not members:
        return np.asarray(_core.hmm_generate(node.model, settings)), None, "state-means"
    if smoothing is None:
        settings.smoothing = 0.0  # a recorded motion, resampled: low-passed only when asked
    exemplars = [np.asarray(e.data) for e in members]
    medoid = _core.medoid_exemplar(exemplars)
    carried = carried_for(members[medoid]) if carried_for is not None else None
    generated = _core.generate_from_exemplars(node.model, exemplars, medoid, carried=carried, settings=settings)
    return (np.asarray(generated["frames"]), None if carried is None else np.asarray(generated["carried"]),
            "exemplars")


def _root_motion(kb, segment: int) -> tuple[list[str], np.ndarray | None, str]:
    """The root channels (root.tx, ..., in the recording's units) over a learned segment, read from its source
    recording, the horizontal translation from where the segment starts; ([], None, why) where that recording
    is not a joint-angle file that can be read now (moved, markers, a live stream)."""
    row = next((r for r in kb.segment_rows() if r["number"] == segment), None)
    if row is None:
        return [], None, f"no root motion: segment {segment} is not in the knowledge base's segments"
    source, path = row["source"], kb.source_path(row)
    where = source if path == source else f"{source} ({path})"
    if not os.path.isfile(path) or is_marker_capture(source):
        return [], None, f"no root motion: {where} (the source of segment {segment}) is not a joint-angle file here"
    if is_bus_recording(path):  # (a session that replayed one: its root is not read back from the bus)
        return [], None, (f"no root motion: {where} (the source of segment {segment}) is a recording of the bus, "
                          f"not a joint-angle file")
    try:
        names, channels = _root_channels(path, os.stat(path).st_mtime_ns)
    except (OSError, MocapFormatError) as error:
        return [], None, f"no root motion: {source} cannot be read ({error})"
    if not set(ROOT_TRANSLATION) <= set(names):
        return [], None, f"no root motion: the root of {source} has channels {names}, not root.tx, .ty, .tz"
    start, end = int(row["start"]), min(int(row["end"]), len(channels))
    if end <= start:
        return [], None, f"no root motion: segment {segment} [{start}, {end}) is not within {source}"
    root = channels[start:end].copy()
    for axis in ("root.tx", "root.tz"):  # (y is up: the height stays)
        root[:, names.index(axis)] -= root[0, names.index(axis)]
    return names, root, ""


@functools.lru_cache(maxsize=8)
def _root_channels(source: str, modified_ns: int) -> tuple[list[str], np.ndarray]:
    """The names and values (frames, channels) of a recording's root channels; cached by the file's modification
    time, as the live view generates one primitive after another from the same few recordings."""
    motion = read_motion(source)
    first = 0
    for joint, width in zip(motion.joints, motion.joint_widths):
        if joint == motion.root_joint:
            break
        first += width
    else:
        return [], np.zeros((len(motion), 0))
    names = list(motion.channel_names[first:first + width])
    if all(name.rsplit(".", 1)[-1].isdigit() for name in names):
        # An AMC file read without its skeleton numbers its channels: the root's are named as the CMU skeleton's.
        names = [f"root.{dof.lower()}" for dof in read_asf(CMU / "86.asf").dof_names(ROOT)][:width]
    # A BVH file's ROOT has its own name (Hips in most): its channels are the root's, root.tx ... root.rz, in a
    # generated motion (write_motion_bvh and the pictures give them back to the skeleton's ROOT).
    names = [f"{ROOT}.{name.rsplit('.', 1)[-1]}" for name in names]
    return names, motion.frames[:, first:first + width]


def robot_of(path):
    """The robot a knowledge base learned in the joint space of (kinematics.robots.Robot), or None. RobotError
    naming the knowledge base when the robot cannot be loaded or its URDF lacks a joint learned (edited since)."""
    kb = open_knowledge_base(path)
    try:
        saved, channels = kb.meta("robot"), kb.meta("channels") or []
    finally:
        kb.close()
    if saved is None:
        return None
    learned_in = f"{path}: learned in robot {saved['name']}'s joint space ({saved['spec']})"
    try:
        robot = load_robot(saved["spec"])
    except RobotError as error:
        raise RobotError(f"{learned_in}, which cannot be loaded here: {error}") from None
    missing = [name for name in channels if name not in robot.joint_names]
    if missing:
        raise RobotError(f"{learned_in}, whose URDF {robot.urdf_path} has no joint {', '.join(missing[:5])}"
                         f"{f' and {len(missing) - 5} more' if len(missing) > 5 else ''} now (renamed or removed "
                         f"since it was learned)")
    return robot


# The exports' last two columns: the primitive each frame comes from and its name ("" when it has none).
PRIMITIVE_COLUMNS = ["primitive", "name"]


def write_motion_csv(motion: GeneratedMotion, output) -> None:
    """time (s, as the double it is), one column per channel (angles in degrees, the root's translation in the
    recording's length unit), then the frame's primitive and its name."""
    channels = motion.channels or [f"channel{k}" for k in range(motion.frames.shape[1])]
    with atomic_output(output, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time"] + channels + PRIMITIVE_COLUMNS)
        for t, (row, (node, name)) in enumerate(zip(motion.degrees(), motion.frame_primitives())):
            writer.writerow([exact(t / motion.rate)] + [f"{v:.5f}" for v in row] + [node, name])


def knowledge_base_body(kb_path):
    """The body a knowledge base's primitives are drawn on where its recordings bring one: the skeleton of a BVH
    file it learned from, when that file is found here (kb.source_path), else the ASF skeleton of an AMC
    recording it learned, found beside it (its bones' names, lengths, axes and rotation orders); None otherwise
    (the body model of the run)."""
    paths = _recording_paths(kb_path, (".bvh", ".amc", ".amc.gz"))
    for path in (p for p in paths if p.lower().endswith(".bvh")):
        if os.path.isfile(path):
            try:
                return body_from_bvh(read_bvh(path).hierarchy)
            except (MocapFormatError, BodyModelError):
                continue  # (another of its BVH files may still be read)
    skeleton = _skeleton_beside([p for p in paths if not p.lower().endswith(".bvh")])
    return body_from_skeleton(skeleton, markers=[]) if skeleton is not None else None


def _recording_paths(kb_path, suffixes: tuple[str, ...]) -> list[str]:
    """Where a knowledge base's recordings of these suffixes are found from here (kb.source_paths: the sessions'
    folders read once), each once, in the order learned."""
    kb = open_knowledge_base(kb_path)
    try:
        return list(dict.fromkeys(kb.source_paths([row for row in kb.segment_rows()
                                                   if row["source"].lower().endswith(suffixes)])))
    finally:
        kb.close()


def _skeleton_beside(amc_paths):
    """The ASF skeleton of the first of these AMC recordings found here that has one beside it
    (mocap.find_skeleton), or None."""
    for path in amc_paths:
        asf = find_skeleton(path) if os.path.isfile(path) else None
        if asf is not None:
            try:
                return read_asf(asf)
            except MocapFormatError:
                continue
    return None


def knowledge_base_skeleton(kb_path):
    """The ASF skeleton a knowledge base learned AMC recordings with: that of the first of its AMC recordings
    found here that has one (mocap.find_skeleton), else the CMU subject 86's (as an AMC without its own is read)."""
    return _skeleton_beside(_recording_paths(kb_path, (".amc", ".amc.gz"))) or read_asf(CMU / "86.asf")


def bvh_channel_names(channels, hierarchy) -> list[str]:
    """A generated motion's channels as a BVH skeleton names them: its root's (root.tx ... root.rz) on the
    skeleton's ROOT, whatever it is called (Hips)."""
    prefix = f"{ROOT}."
    return [f"{hierarchy.root.name}.{name[len(prefix):]}" if name.startswith(prefix) else name for name in channels]


def write_motion_bvh(kb_path, motion: GeneratedMotion, output) -> str:
    """A human knowledge base's generated motion as BVH: on the skeleton of the BVH file it learned from (where
    found), else on its AMC recordings' ASF skeleton (kinematics/asf_bvh.py); returns which, for the progress
    line. The primitives of the frames are not in a BVH file (the CSV export has them)."""
    body = knowledge_base_body(kb_path)
    if body is not None and body.hierarchy is not None:
        write_bvh(output, body.hierarchy, bvh_channel_names(motion.channels, body.hierarchy), motion.degrees(),
                  motion.rate)
        return f"on the skeleton of {body.source} (BVH)"
    skeleton = knowledge_base_skeleton(kb_path)
    if not {channel_joint(dof_named(name, skeleton)) for name in motion.channels} & set(skeleton.bones):
        # (none of its joints is a bone of the skeleton: written on it, the motion would be its rest pose)
        gone = [path for path in _recording_paths(kb_path, (".bvh",)) if not os.path.isfile(path)]
        raise BodyModelError(f"{kb_path}: its channels ({', '.join(motion.channels[:4])}, ...) are not joints of "
                             f"{skeleton.path}, the skeleton a BVH would be written on"
                             + (f": the BVH file it learned from is not here ({gone[0]}; the skeleton is read from "
                                f"it)" if gone else "") + "; write the motion as .csv")
    hierarchy = asf_hierarchy(skeleton)
    write_bvh(output, hierarchy, *asf_motion_as_bvh(skeleton, hierarchy, motion.channels, motion.degrees()),
              motion.rate)
    return f"on the skeleton of {skeleton.path} (its bones' rotations in BVH's axes, centimetres)"


def primitive_sequence(path, start: int, to: int | None = None, sample: int | None = None, seed: int = 0) -> list[int]:
    kb, restored = _restored(path)
    try:
        graph = restored.graph
        for node in (start, to):
            if node is not None and not graph.has_node(node):
                raise KnowledgeBaseError(f"{path}: no primitive {node} in the graph (it has {graph.nodes})")
        if to is not None:
            return list(graph.most_likely_path(start, to))
        return list(graph.sample_walk(start, int(sample), int(seed)))
    finally:
        kb.close()


def sequence_motion(path, sequence: list[int], smoothing: float | None = None) -> GeneratedMotion:
    """The primitives of a sequence generated one after the other (each deterministic, as generate_primitive),
    as one motion."""
    parts = [generate_primitive(path, node, smoothing=smoothing, groups=True) for node in sequence]
    channels = parts[0].channels
    if any(p.channels != channels for p in parts):  # root motion for some only: the joints alone, for all
        channels = [c for c in channels if not c.startswith("root.")]
        parts = [dataclasses.replace(p, channels=channels, frames=p.frames[:, :len(channels)]) for p in parts]
    # Each primitive's root starts where the one before ended, facing the way it faced: turned about the up axis
    # (y) as a whole, its travel with it.
    frames, offset = [], np.zeros(len(channels))
    horizontal = [channels.index(c) for c in ("root.tx", "root.tz") if c in channels]
    turning = [channels.index(f"root.r{a}") for a in "xyz"] if len(horizontal) == 2 and all(
        f"root.r{a}" in channels for a in "xyz") else []
    # (its root's rotation order and axes: the knowledge base's recordings' skeleton, as the pictures read it)
    skeleton = knowledge_base_skeleton(path) if turning else None
    end = None  # the rotation and the angles (radians) the part before ended with
    for part in parts:
        moved = part.frames.copy()
        if turning:
            radians = moved[:, turning] * part.angle_scale
            rotations = root_rotations(radians, skeleton)
            if end is not None:
                turn = ry(heading_about_y(end[0]) - heading_about_y(rotations[0]))
                rotations = np.einsum("ij,njk->nik", turn, rotations)
                travel = moved[:, horizontal] - moved[0, horizontal]
                moved[:, horizontal] = moved[0, horizontal] + travel @ turn[np.ix_([0, 2], [0, 2])].T
                radians = root_angles(rotations, skeleton, near=end[1])
                moved[:, turning] = radians / part.angle_scale
            end = (rotations[-1], radians[-1])
        moved[:, horizontal] += offset[horizontal]
        frames.append(moved)
        offset[horizontal] = moved[-1, horizontal]
    notes = "; ".join(dict.fromkeys(p.note for p in parts if p.note))
    return dataclasses.replace(parts[0], primitive=sequence[0], channels=channels, frames=np.concatenate(frames),
                               primitives=np.concatenate([p.primitives for p in parts]), note=notes,
                               lengths=[len(p.frames) for p in parts])


def format_sequence(path, sequence: list[int]) -> str:
    if not sequence:
        return "no path: the target cannot be reached from the start in the learned graph"
    kb, restored = _restored(path)
    try:
        graph = restored.graph
        probability = 1.0
        parts = [called(sequence[0], restored.names)]
        for a, b in zip(sequence[:-1], sequence[1:]):
            p = graph.probability(a, b)
            probability *= p
            parts.append(f"-({p:.2f})-> {called(b, restored.names)}")
        return " ".join(parts) + f"   (probability {probability:.3g})"
    finally:
        kb.close()
