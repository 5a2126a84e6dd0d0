"""Learning primitives from recordings, and reading what a knowledge base holds, from Python:

    learned = primctl.learn(["86_01.amc.gz", "86_09.amc.gz"])       # the tree, the graph, the segments
    with primctl.KnowledgeBase("kb.sqlite") as kb:                  # what primctl learn --kb saved
        motion = kb.generate(kb.primitives[0])

Both are the command line's own code (primctl/pipeline, primctl/kb) over the C++ core."""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from primctl import _core
from primctl.api import arguments
from primctl.api.hmm import GaussianHMM
from primctl.cli import MAX_SAMPLE_STEPS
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


def _recording_paths(recordings) -> list[str]:
    """The recordings' paths: one path (str, bytes, os.PathLike) or an iterable of them."""
    if isinstance(recordings, (str, bytes, os.PathLike)):
        recordings = [recordings]
    elif isinstance(recordings, np.ndarray):
        raise TypeError("learn(): recordings is a numpy array; learn() takes recording files (AMC, BVH, C3D, TRC) "
                        "and learns from them as primctl learn does (Segmenter segments an array)")
    else:
        try:
            recordings = list(recordings)
        except TypeError:
            raise TypeError(f"learn(): recordings must be a recording file's path or a list of them, got "
                            f"{type(recordings).__name__}") from None
    paths = []
    for k, recording in enumerate(recordings):
        if not isinstance(recording, (str, bytes, os.PathLike)):
            what = "a numpy array" if isinstance(recording, np.ndarray) else type(recording).__name__
            raise TypeError(f"learn(): recordings[{k}] is {what}, not a recording file's path (AMC, BVH, C3D, TRC)")
        paths.append(os.fsdecode(recording))
    return paths


@dataclasses.dataclass(repr=False)
class Learned:
    """What learn() found: the primitive tree and graph (the core's objects) and every segment."""
    tree: _core.PrimitiveTree
    graph: _core.PrimitiveGraph
    segments: list[SegmentRecord]
    report: dict  # as primctl learn --report writes it: segments, nodes, edges (and the IK's fit for markers)
    sources: list[str] = dataclasses.field(default_factory=list)  # the recordings as given to learn(), in order

    def __repr__(self) -> str:
        counted = lambda n, what: f"{n} {what}{'' if n == 1 else 's'}"
        return (f"Learned({counted(len(self.segments), 'segment')} of {counted(len(self.sources), 'recording')}, "
                f"{counted(len(self.primitives), 'primitive')}, {counted(len(self.groups), 'group')})")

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
        """The frames where a new segment of the recording `source` (as given to learn()) starts; ValueError for a
        recording not given, or given more than once (its passes' segments are in .segments, in the order
        learned)."""
        source = os.fsdecode(source)
        if source not in self.sources:
            more = len(self.sources) - 5
            given = ", ".join(self.sources[:5]) + (f" and {more} more" if more > 0 else "")
            raise ValueError(f"{source} was not given to learn() (its recordings: {given})")
        if self.sources.count(source) > 1:
            raise ValueError(f"{source} was given {self.sources.count(source)} times to learn(): its boundaries "
                             f"are those of each pass; its segments are in .segments, in the order learned")
        return [s.start for s in self.segments if s.source == source][1:]

    def __reduce__(self):
        """Pickled (pickle, multiprocessing, copy.deepcopy) as the learned state in the engine's snapshot format
        (engine/snapshot.hpp: every node with its models, pools and members, the exemplars, the edges) with the
        tree's settings: the copy is a whole tree and graph of its own, its caches recomputed exactly."""
        settings = {f["name"]: getattr(self.tree.settings, f["name"]) for f in _core.TreeSettings.fields()}
        snapshot = _core.write_snapshot(self.tree, self.graph, -1, 0)
        return _unpickled, (snapshot, settings, list(self.graph.nodes), self.segments, self.report, self.sources)

    def hmm(self, node: int) -> GaussianHMM:
        """The HMM of a node of the tree (a primitive, or a group) as a GaussianHMM."""
        node = arguments.node_id(node, "node")
        if node == 0:
            raise ValueError("node 0 is the root of the tree: it has no HMM (its children are the top groups and "
                             "primitives)")
        return GaussianHMM.from_core(self.tree.node(node).model)


def _unpickled(snapshot: bytes, settings: dict, graph_nodes: list, segments, report, sources) -> Learned:
    """A pickled Learned (Learned.__reduce__) rebuilt."""
    state = _core.SnapshotReader().read(snapshot)
    tree_settings = _core.TreeSettings()
    for name, value in settings.items():
        setattr(tree_settings, name, value)
    tree = _core.PrimitiveTree.restore(tree_settings, state["dimension"], state["nodes"])
    return Learned(tree, _core.PrimitiveGraph.restore(graph_nodes, state["edges"]), segments, report, sources)


def learn(recordings, config=None, kb=None, asf=None, robot=None, markers: MarkerOptions | None = None,
          quiet: bool = True, frame_rate: float | None = None) -> Learned:
    """Segments the recordings (AMC, BVH, C3D or TRC files, in this order) and learns their primitives, as
    `primctl learn` does. config: None, a TOML file, a dict of tables ({"segmentation": {...}}) or a Config;
    kb: a knowledge base file to resume from and save to; robot: a robot's name or URDF to learn in its joint
    space; markers: C3D options (body model, marker set); quiet: no progress on stderr; frame_rate: that of the
    AMC files (they do not say it; default CMU's 120 Hz)."""
    paths = _recording_paths(recordings)
    if not paths:
        raise ValueError("learn() needs at least one recording")
    if frame_rate is not None:
        frame_rate = arguments.frame_rate(frame_rate, "learn()")
    config = _config(config)
    kb, asf = (None if p is None else os.fsdecode(p) for p in (kb, asf))
    run, segments, store = learn_files(paths, config, kb_path=kb, command="primctl.learn()", asf=asf, quiet=quiet,
                                       markers=markers, robot=load_robot(robot) if robot else None,
                                       frame_rate=frame_rate)
    if store is not None:
        store.close()
    return Learned(tree=run.tree, graph=run.graph, segments=list(segments), report=learning_report(run, segments),
                   sources=paths)


class KnowledgeBase:
    """A knowledge base file (primctl learn --kb, primctl start --kb), opened for reading: its primitives, tree
    and graph as saved, their motion and sequences. A writer may go on meanwhile: each read sees one saved state.
    Once closed (close(), the end of a with block), using it is a ValueError, as a closed file's; a reader holds no
    lock, so it pickles as its file (the copy opens it again)."""

    def __init__(self, path):
        self.path = os.fsdecode(path)  # (a bytes name too: messages and the files beside it are made of text)
        self._store = open_knowledge_base(self.path)

    @classmethod
    def open(cls, path) -> "KnowledgeBase":
        """KnowledgeBase(path)."""
        return cls(path)

    def close(self) -> None:
        """Closes the file; closing it again does nothing."""
        if self._store is not None:
            self._store.close()
            self._store = None

    @property
    def closed(self) -> bool:
        """True once close() was called (or its with block ended)."""
        return self._store is None

    def __reduce__(self):
        return type(self), (self.path,)

    def _open(self):
        if self._store is None:
            raise ValueError(f"{self.path}: this KnowledgeBase is closed")
        return self._store

    def __enter__(self) -> "KnowledgeBase":
        self._open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _state(self):
        restored = self._open().restore()
        if restored is None:
            raise KnowledgeBaseError(f"{self.path}: nothing learned yet")
        return restored

    @property
    def tree(self) -> _core.PrimitiveTree:
        """The primitive tree as last saved (KnowledgeBaseError while nothing is learned)."""
        return self._state().tree

    @property
    def graph(self) -> _core.PrimitiveGraph:
        """The primitive graph (transitions between nodes) as last saved."""
        return self._state().graph

    @property
    def primitives(self) -> list[int]:
        """The primitives: the leaves of the tree, by id (empty while nothing is learned)."""
        restored = self._open().restore()
        return [] if restored is None else _primitives(restored.tree)

    @property
    def channels(self) -> list[str]:
        """The joint channels the primitives move, in the order of their HMMs' dimensions."""
        return list(self._open().meta("channels") or [])

    @property
    def frame_rate(self) -> float:
        """Frames per second of the primitives' motion (the processing rate)."""
        return float(self._open().meta("processing_rate", 30.0))

    def hmm(self, primitive: int) -> GaussianHMM:
        """The HMM of a primitive as a GaussianHMM (in the knowledge base's units: radians)."""
        primitive = arguments.node_id(primitive, "primitive")
        tree = self.tree
        check_primitive(tree, primitive, self.path)
        return GaussianHMM.from_core(tree.node(primitive).model)

    def generate(self, primitive: int, smoothing: float | None = None) -> GeneratedMotion:
        """A primitive's motion (primctl generate): .frames (T, channels) in the recordings' units, .channels,
        .rate."""
        primitive = arguments.node_id(primitive, "primitive")
        if smoothing is not None:
            smoothing = arguments.ranged(smoothing, "smoothing", _core.setting_ranges()["generation"]["smoothing"])
        self._open()
        return generate_primitive(self.path, primitive, smoothing=smoothing)

    def sequence(self, start: int, to: int | None = None, sample: int | None = None, seed: int = 0) -> list[int]:
        """The most likely path from `start` to `to` in the graph ([] when there is none), or a random walk of
        `sample` transitions (0 to 10000; it ends early at a node no transition leaves) drawn with `seed`."""
        if (to is None) == (sample is None):
            raise ValueError("sequence() takes to= (the most likely path) or sample= (a random walk), one of them")
        start = arguments.node_id(start, "start")
        to = None if to is None else arguments.node_id(to, "to")
        if sample is not None:
            sample = arguments.integer(sample, "sample", 0, MAX_SAMPLE_STEPS)
        seed = arguments.seed(seed, "seed")
        self._open()
        return primitive_sequence(self.path, start, to=to, sample=sample, seed=seed)

    def sessions(self) -> list[dict]:
        """The sessions that learned into it, oldest first: dicts of id, started, finished, command, version and
        files (each: source, frames, segments, finished)."""
        return self._open().sessions()

    def report(self) -> dict:
        """Every session's segments and where they belong now, as primctl kb report writes it."""
        self._open()
        return report_of(self.path)

    def describe(self) -> str:
        """The text of primctl kb info."""
        self._open()
        return describe(self.path)

    def __repr__(self) -> str:
        if self.closed:
            return f"KnowledgeBase({self.path!r}, closed)"
        try:
            return f"KnowledgeBase({self.path!r}: {len(self.primitives)} primitives)"
        except KnowledgeBaseError as error:  # (a file damaged or removed meanwhile: shown, not raised)
            return f"KnowledgeBase({self.path!r}: unreadable: {error})"
