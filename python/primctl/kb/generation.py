"""Motion and primitive sequences from a knowledge base: deterministic generation from a primitive's HMM,
most likely paths and random walks over the primitive graph."""

from __future__ import annotations

import csv
import dataclasses

import numpy as np

from primctl import _core
from primctl.kb.names import called
from primctl.kb.store import KnowledgeBaseError, open_knowledge_base
from primctl.kinematics.robots import load_robot
from primctl.outputs import atomic_output


# The low-pass width (frames) generation accepts, as the core defines it (hmm::generation_setting_ranges): the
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
    channels: list[str]   # "<joint>.<dof>"
    rate: float           # Hz
    frames: np.ndarray    # (T, channels), in the recording's units (degrees for AMC)
    primitives: np.ndarray | None = None  # (T,) the primitive each frame was generated from
    names: dict = dataclasses.field(default_factory=dict)  # primitive -> its name (kb name)

    def parts(self) -> list[dict]:
        """The primitives one after the other: {"primitive", "name" (or None), "first_frame", "frames"}."""
        nodes = self.primitives if self.primitives is not None else np.full(len(self.frames), self.primitive)
        out, start = [], 0
        for k in range(1, len(nodes) + 1):
            if k == len(nodes) or nodes[k] != nodes[start]:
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


def generate_primitive(path, primitive: int, smoothing: float | None = None, groups: bool = False) -> GeneratedMotion:
    """The motion of a primitive (a leaf), generated from its HMM; groups: any node of the tree (a group's HMM, as
    the graph's paths go through them)."""
    if smoothing is not None:
        smoothing = check_smoothing(smoothing)
    kb, restored = _restored(path)
    try:
        if groups:
            check_node(restored.tree, primitive, path)
        else:
            check_primitive(restored.tree, primitive, path)
        settings = _core.GenerationSettings()
        if smoothing is not None:
            settings.smoothing = smoothing
        frames = np.asarray(_core.hmm_generate(restored.tree.node(primitive).model, settings))
        scale = float(kb.meta("angle_scale", 1.0))
        return GeneratedMotion(primitive=primitive, channels=list(kb.meta("channels") or []),
                               rate=float(kb.meta("processing_rate", 30.0)), frames=frames / scale,
                               primitives=np.full(len(frames), primitive), names=restored.names)
    finally:
        kb.close()


def robot_of(path):
    """The robot a knowledge base learned in the joint space of (kinematics.robots.Robot), or None."""
    kb = open_knowledge_base(path)
    try:
        saved = kb.meta("robot")
    finally:
        kb.close()
    return None if saved is None else load_robot(saved["spec"])


# The exports' last two columns: the primitive each frame comes from and its name ("" when it has none).
PRIMITIVE_COLUMNS = ["primitive", "name"]


def write_motion_csv(motion: GeneratedMotion, output) -> None:
    """time, one column per channel, then the frame's primitive and its name."""
    channels = motion.channels or [f"channel{k}" for k in range(motion.frames.shape[1])]
    with atomic_output(output, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time"] + channels + PRIMITIVE_COLUMNS)
        for t, (row, (node, name)) in enumerate(zip(motion.frames, motion.frame_primitives())):
            writer.writerow([f"{t / motion.rate:.4f}"] + [f"{v:.5f}" for v in row] + [node, name])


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
    return dataclasses.replace(parts[0], primitive=sequence[0], frames=np.concatenate([p.frames for p in parts]),
                               primitives=np.concatenate([p.primitives for p in parts]))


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
