"""The offline learning pipeline over recordings, through the C++ Learner (segmentation -> tree -> graph)."""

from __future__ import annotations

import dataclasses

import numpy as np

from primctl import _core
from primctl.config import Config
from primctl.kinematics.fitting import fit_counts
from primctl.mocap import Motion
from primctl.pipeline.segmentation import (ik_channel_names, kept_names, mirror_map, segmenter_settings,
                                           settings_for_channels, skeleton_of, with_mirror)

EVENT_NAMES = {_core.EventKind.segment: "segment", _core.EventKind.primitive_formed: "primitive_formed",
               _core.EventKind.recognized: "recognized", _core.EventKind.transition: "transition",
               _core.EventKind.recognizing: "recognizing", _core.EventKind.prediction: "prediction"}
# Events that only observe: nothing learned changed (no knowledge-base save).
OBSERVATIONS = {"recognizing"}


def learner_settings(motion: Motion, config: Config, segmentation=None, order=None) -> _core.LearnerSettings:
    """order: the channels the tree holds, in its order (segmenter_settings), for a recording's own settings."""
    return config.learner.to_core(
        segmentation=segmentation if segmentation is not None else segmenter_settings(motion, config, order),
        tree=config.tree.to_core(), recognition=config.recognition.to_core())


# Each recording (each file learned, each session of the live engine) is a demonstration of its own: its first
# primitive follows none, so the graph learns no transition from the primitive the one before ended in (the end of
# 86_01 to the start of 86_09 was an edge of probability 1, which `sequence` walked through). The run and the
# knowledge base still record the last primitive (`last_primitive`); the next recording or session does not follow it.
NO_PRIMITIVE = -1


def event_dict(event: _core.Event, source: str) -> dict:
    kind = EVENT_NAMES[event.kind]
    out = {"kind": kind, "source": source, "segment": event.segment}
    if kind == "segment":
        out.update(start=event.start, end=event.end, node=event.node, distance=event.distance,
                   recognized=event.recognized, learned=event.learned, decided=event.decided)
    elif kind == "primitive_formed":
        out.update(node=event.node, parent=event.parent, members=list(event.members))
    elif kind == "recognized":
        out.update(node=event.node, distance=event.distance)
    elif kind == "recognizing":
        out.update(start=event.start, frame=event.frame, node=event.node, probability=event.probability)
    elif kind == "prediction":
        out.update(node=event.node, next=[[s.node, s.probability] for s in event.next])
    else:
        out.update(**{"from": event.from_, "to": event.to, "count": event.count})
    return out


@dataclasses.dataclass
class SegmentRecord:
    source: str
    number: int          # segment number across the whole run (the tree's segment id)
    start: int
    end: int
    node: int            # node it was placed in
    recognized: bool
    learned: bool
    final_node: int      # node it belongs to now (it moves when a group forms from it)
    distance: float = 0.0
    decided: int = -1    # input frame whose arrival made its placement final (-1: not known)
    # While it went on: [input frame, node (-1: none known), probability, start of the motion followed] per
    # "recognizing" told during it (offline runs).
    recognizing: list = dataclasses.field(default_factory=list)
    # After it was placed in a primitive: the likeliest next ones, [node, probability], most likely first.
    predicted: list = dataclasses.field(default_factory=list)


class LearningRun:
    """Feeds recordings, in order, to one tree and graph; keeps the segment records and events."""

    def __init__(self, config: Config, tree: _core.PrimitiveTree | None = None,
                 graph: _core.PrimitiveGraph | None = None, last_primitive: int = -1, first_segment: int = 0):
        self.config = config
        self.tree, self.graph, self.last_primitive = tree, graph, last_primitive
        self.segments: list[SegmentRecord] = []
        self.events: list[dict] = []
        self.next_segment = first_segment
        self.ik_fit: dict[str, dict] = {}  # per marker source: how the IK fitted (fitting.fit_counts)
        # Per source: (input frames with a value missing in a learned channel, input frames).
        self.invalid_frames: dict[str, tuple[int, int]] = {}
        self.marker_sets: dict[str, dict] = {}  # per C3D source: its marker set, markers found and missing, gaps
        self.frame_rates: dict[str, float] = {}  # per source learned from a file: its frame rate (Hz)
        # The channels the tree holds, in its order (a knowledge base's, or the first stream's): every stream's
        # kept channels are taken in it by name (pipeline.segmentation.in_order_of). None: none learned yet.
        self.channel_order: list[str] | None = None
        # The tree's mirror map (pipeline.segmentation.mirror_map; () for none): a knowledge base's, or the first
        # stream's skeleton's. None: not known yet.
        self.mirror: tuple | None = None

    def _in_order(self, settings, channel_names: list[str], skeleton=None):
        """The learner's settings after the tree's channel order is set from them, when it is the first stream,
        and its mirror map from the stream's skeleton (pipeline.segmentation.skeleton_of) or robot (None: by the
        names)."""
        if self.channel_order is None:
            self.channel_order = kept_names(settings.segmentation, list(channel_names))
        if self.mirror is None:
            self.mirror = mirror_map(self.channel_order, skeleton) or ()
        settings.tree = with_mirror(settings.tree, self.channel_order, self.mirror)
        return settings

    def learner_for(self, motion: Motion) -> _core.Learner:
        settings = self._in_order(learner_settings(motion, self.config, order=self.channel_order),
                                  motion.channel_names, skeleton_of(motion))
        if self.tree is None:
            self.tree, self.graph = _core.PrimitiveTree(settings.tree), _core.PrimitiveGraph()
        return _core.Learner(settings, self.tree, self.graph, NO_PRIMITIVE, self.next_segment)

    def _handler(self, source: str, on_step, new_events: list[dict]):
        by_number = {s.number: s for s in self.segments}
        told = []  # "recognizing" events not yet inside a closed segment

        def handle(events, learner):
            records, changed = [], []
            for event in events:
                record = event_dict(event, source)
                if record["kind"] == "recognizing":
                    told.append([record["frame"], record["node"], record["probability"], record["start"]])
                elif record["kind"] == "segment":
                    segment = SegmentRecord(source, record["segment"], record["start"], record["end"],
                                            record["node"], record["recognized"], record["learned"], record["node"],
                                            record["distance"], record["decided"])
                    segment.recognizing = [entry for entry in told if segment.start <= entry[0] < segment.end]
                    told[:] = [entry for entry in told if entry[0] >= segment.end]
                    self.segments.append(segment)
                    by_number[segment.number] = segment
                    changed.append(segment)
                elif record["kind"] == "prediction" and record["segment"] in by_number:
                    by_number[record["segment"]].predicted = record["next"]
                elif record["kind"] == "primitive_formed":
                    for number in record["members"]:
                        if number in by_number:
                            by_number[number].final_node = record["node"]
                            changed.append(by_number[number])
                records.append(record)
            new_events.extend(records)
            self.events.extend(records)
            if on_step is not None and any(r["kind"] not in OBSERVATIONS for r in records):
                on_step(records, changed, learner)

        return handle

    def _finish(self, learner) -> None:
        self.tree, self.graph, self.last_primitive = learner.tree, learner.graph, learner.last_primitive
        self.next_segment = learner.next_segment

    def learn(self, motion: Motion, source: str, on_step=None, on_progress=None, chunk: int = 2000) -> list[dict]:
        """Runs one joint-angle recording. on_step(events, changed_segments, learner) is called after every frame
        that completed events (the unit of persistence); on_progress(frames_done) between chunks of frames."""
        return self._learn_frames(self.learner_for(motion), motion.frames, source, on_step, on_progress, chunk)

    def learn_channels(self, frames: np.ndarray, channel_names: list[str], frame_rate: float, source: str,
                       on_step=None, on_progress=None, chunk: int = 2000, robot=None) -> list[dict]:
        """Runs a stream of named channels in the kernels' units (a robot's joints, radians), as learn() does;
        robot: the kinematics.robots.Robot whose joints they are (their mirror map is its geometry's)."""
        segmentation = settings_for_channels(channel_names, frame_rate, self.config, 1.0, source,
                                             order=self.channel_order)
        settings = self._in_order(learner_settings(None, self.config, segmentation), channel_names, robot)
        if self.tree is None:
            self.tree, self.graph = _core.PrimitiveTree(settings.tree), _core.PrimitiveGraph()
        learner = _core.Learner(settings, self.tree, self.graph, NO_PRIMITIVE, self.next_segment)
        return self._learn_frames(learner, frames, source, on_step, on_progress, chunk)

    def _learn_frames(self, learner, frames, source: str, on_step, on_progress, chunk: int) -> list[dict]:
        new_events: list[dict] = []
        handle = self._handler(source, on_step, new_events)
        frames = np.ascontiguousarray(frames, dtype=np.float64)
        for start in range(0, len(frames), chunk):
            learner.run(frames[start:start + chunk], lambda index, events: handle(events, learner))
            if on_progress is not None:
                on_progress(min(len(frames), start + chunk))
        handle(learner.finish(), learner)
        counters = learner.segmenter.counters
        self.invalid_frames[source] = (int(counters.invalid_frames), int(counters.frames))
        self._finish(learner)
        return new_events

    def learn_markers(self, body, positions: np.ndarray, frame_rate: float, source: str, on_step=None,
                      on_progress=None, ik_settings=None, chunk: int = 2000) -> list[dict]:
        """Runs a marker recording (n, M, 3) through IK and the learner; how the IK fitted goes in ik_fit."""
        names = ik_channel_names(body.joint_names)
        segmentation = settings_for_channels(names, frame_rate, self.config, 1.0, source, order=self.channel_order)
        settings = self._in_order(learner_settings(None, self.config, segmentation), names)
        ik = ik_settings or self.config.ik.to_core()
        if self.tree is None:
            self.tree, self.graph = _core.PrimitiveTree(settings.tree), _core.PrimitiveGraph()
        markers = _core.MarkerLearner(body.model, ik, settings, self.tree, self.graph, NO_PRIMITIVE,
                                      self.next_segment)
        learner = markers.learner
        new_events: list[dict] = []
        handle = self._handler(source, on_step, new_events)
        rms, status = [np.zeros(0)], [np.zeros(0, dtype=int)]
        positions = np.ascontiguousarray(positions, dtype=np.float64)
        for start in range(0, len(positions), chunk):
            _, frame_rms, frame_status = markers.run(positions[start:start + chunk],
                                                     lambda index, events: handle(events, learner))
            rms.append(np.asarray(frame_rms))
            status.append(np.asarray(frame_status))
            if on_progress is not None:
                on_progress(min(len(positions), start + chunk))
        handle(markers.finish(), learner)
        self._finish(learner)
        self.ik_fit[source] = fit_counts(np.concatenate(status), np.concatenate(rms))
        return new_events
