"""Learning primitives from recordings, and reading what a knowledge base holds, from Python:

    learned = primctl.learn(["86_01.amc.gz", "86_09.amc.gz"])       # the tree, the graph, the segments
    with primctl.KnowledgeBase("kb.sqlite") as kb:                  # what primctl learn --kb saved
        motion = kb.generate(kb.primitives[0])

Both are the command line's own code (primctl/pipeline, primctl/kb) over the C++ core."""

from __future__ import annotations

import dataclasses
import os

from primctl import _core
from primctl.api.hmm import GaussianHMM
from primctl.config import Config, config_from_dict, load_config
from primctl.kb.generation import (GeneratedMotion, check_primitive, generate_primitive, leaves_below,
                                   primitive_sequence)
from primctl.kb.reports import learning_report
from primctl.kb.store import KnowledgeBaseError, open_knowledge_base
from primctl.kb.view import describe, report_of
from primctl.kinematics.robots import load_robot
from primctl.pipeline.learning import SegmentRecord
from primctl.pipeline.runs import learn_files
from primctl.sources import MarkerOptions


def _config(config) -> Config:
    """A Config from None (the defaults), a TOML file's path, a dict of tables or a Config."""
    if config is None or isinstance(config, (str, os.PathLike)):
        return load_config(config)
    if isinstance(config, dict):
        return config_from_dict(config, source="config")
    if isinstance(config, Config):
        return config
    raise TypeError(f"config must be None, a TOML file, a dict of tables or a primctl.config.Config, got "
                    f"{type(config).__name__}")


def _primitives(tree: _core.PrimitiveTree) -> list[int]:
    return leaves_below(tree, 0)


@dataclasses.dataclass
class Learned:
    """What learn() found: the primitive tree and graph (the core's objects) and every segment."""
    tree: _core.PrimitiveTree
    graph: _core.PrimitiveGraph
    segments: list[SegmentRecord]
    report: dict  # as primctl learn --report writes it: segments, nodes, edges (and the IK's fit for markers)

    @property
    def primitives(self) -> list[int]:
        """The primitives: the leaves of the tree, by id."""
        return _primitives(self.tree)

    @property
    def groups(self) -> list[int]:
        """The groups of primitives above them (inner nodes of the tree, the root left out)."""
        leaves = set(self.primitives)
        return [n.id for n in self.tree.nodes if n.id != 0 and n.id not in leaves]

    def boundaries(self, source) -> list[int]:
        """The frames where a new segment of the recording `source` (as given to learn()) starts."""
        source = os.fspath(source)
        return [s.start for s in self.segments if s.source == source][1:]

    def hmm(self, node: int) -> GaussianHMM:
        """The HMM of a node of the tree (a primitive, or a group) as a GaussianHMM."""
        return GaussianHMM.from_core(self.tree.node(node).model)


def learn(recordings, config=None, kb=None, asf=None, robot=None, markers: MarkerOptions | None = None,
          quiet: bool = True, frame_rate: float | None = None) -> Learned:
    """Segments the recordings (AMC, BVH or C3D files, in this order) and learns their primitives, as
    `primctl learn` does. config: None, a TOML file, a dict of tables ({"segmentation": {...}}) or a Config;
    kb: a knowledge base file to resume from and save to; robot: a robot's name or URDF to learn in its joint
    space; markers: C3D options (body model, marker set); quiet: no progress on stderr; frame_rate: that of the
    AMC files (they do not say it; default CMU's 120 Hz)."""
    paths = [os.fspath(r) for r in ([recordings] if isinstance(recordings, (str, os.PathLike)) else recordings)]
    if not paths:
        raise ValueError("learn() needs at least one recording")
    config = _config(config)
    run, segments, store = learn_files(paths, config, kb_path=kb, command="primctl.learn()", asf=asf, quiet=quiet,
                                       markers=markers, robot=load_robot(robot) if robot else None,
                                       frame_rate=frame_rate)
    if store is not None:
        store.close()
    return Learned(tree=run.tree, graph=run.graph, segments=list(segments), report=learning_report(run, segments))


class KnowledgeBase:
    """A knowledge base file (primctl learn --kb, primctl start --kb), opened for reading: its primitives, tree
    and graph as saved, their motion and sequences. A writer may go on meanwhile: each read sees one saved state."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self._store = open_knowledge_base(self.path)

    @classmethod
    def open(cls, path) -> "KnowledgeBase":
        return cls(path)

    def close(self) -> None:
        self._store.close()

    def __enter__(self) -> "KnowledgeBase":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _state(self):
        restored = self._store.restore()
        if restored is None:
            raise KnowledgeBaseError(f"{self.path}: nothing learned yet")
        return restored

    @property
    def tree(self) -> _core.PrimitiveTree:
        return self._state().tree

    @property
    def graph(self) -> _core.PrimitiveGraph:
        return self._state().graph

    @property
    def primitives(self) -> list[int]:
        """The primitives: the leaves of the tree, by id (empty while nothing is learned)."""
        restored = self._store.restore()
        return [] if restored is None else _primitives(restored.tree)

    @property
    def channels(self) -> list[str]:
        """The joint channels the primitives move, in the order of their HMMs' dimensions."""
        return list(self._store.meta("channels") or [])

    @property
    def frame_rate(self) -> float:
        """Frames per second of the primitives' motion (the processing rate)."""
        return float(self._store.meta("processing_rate", 30.0))

    def hmm(self, primitive: int) -> GaussianHMM:
        """The HMM of a primitive as a GaussianHMM (in the knowledge base's units: radians)."""
        tree = self.tree
        check_primitive(tree, primitive, self.path)
        return GaussianHMM.from_core(tree.node(primitive).model)

    def generate(self, primitive: int, smoothing: float | None = None) -> GeneratedMotion:
        """A primitive's motion (primctl generate): .frames (T, channels) in the recordings' units, .channels,
        .rate."""
        return generate_primitive(self.path, primitive, smoothing=smoothing)

    def sequence(self, start: int, to: int | None = None, sample: int | None = None, seed: int = 0) -> list[int]:
        """The most likely path from `start` to `to` in the graph, or a random walk of `sample` steps."""
        if (to is None) == (sample is None):
            raise ValueError("sequence() takes to= (the most likely path) or sample= (a random walk), one of them")
        return primitive_sequence(self.path, start, to=to, sample=sample, seed=seed)

    def sessions(self) -> list[dict]:
        return self._store.sessions()

    def report(self) -> dict:
        """Every session's segments and where they belong now, as primctl kb report writes it."""
        return report_of(self.path)

    def describe(self) -> str:
        """The text of primctl kb info."""
        return describe(self.path)

    def __repr__(self) -> str:
        return f"KnowledgeBase({self.path!r}: {len(self.primitives)} primitives)"
