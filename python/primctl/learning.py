"""The offline learning pipeline over recordings, through the C++ Learner (segmentation -> tree -> graph)."""

from __future__ import annotations

import dataclasses

import numpy as np

from primctl import _core
from primctl.config import Config
from primctl.mocap import Motion
from primctl.segmentation import segmenter_settings

EVENT_NAMES = {_core.EventKind.segment: "segment", _core.EventKind.primitive_formed: "primitive_formed",
               _core.EventKind.recognized: "recognized", _core.EventKind.transition: "transition"}


def learner_settings(motion: Motion, config: Config) -> _core.LearnerSettings:
    settings = _core.LearnerSettings()
    settings.segmentation = segmenter_settings(motion, config)
    settings.tree = config.tree.to_core()
    settings.max_segment_frames = config.learner.max_segment_frames
    return settings


def event_dict(event: _core.Event, source: str) -> dict:
    kind = EVENT_NAMES[event.kind]
    out = {"kind": kind, "source": source, "segment": event.segment}
    if kind == "segment":
        out.update(start=event.start, end=event.end, node=event.node, distance=event.distance,
                   recognized=event.recognized, learned=event.learned)
    elif kind == "primitive_formed":
        out.update(node=event.node, parent=event.parent, members=list(event.members))
    elif kind == "recognized":
        out.update(node=event.node, distance=event.distance)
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
    final_node: int      # node it belongs to at the end (moved when a group formed from it)


class LearningRun:
    """Feeds recordings, in order, to one tree and graph; keeps the segment records and events."""

    def __init__(self, config: Config, tree: _core.PrimitiveTree | None = None,
                 graph: _core.PrimitiveGraph | None = None, last_primitive: int = -1, first_segment: int = 0):
        self.config = config
        self.tree, self.graph, self.last_primitive = tree, graph, last_primitive
        self.segments: list[SegmentRecord] = []
        self.events: list[dict] = []
        self.next_segment = first_segment

    def learner_for(self, motion: Motion) -> _core.Learner:
        settings = learner_settings(motion, self.config)
        if self.tree is None:
            self.tree, self.graph = _core.PrimitiveTree(settings.tree), _core.PrimitiveGraph()
        return _core.Learner(settings, self.tree, self.graph, self.last_primitive, self.next_segment)

    def learn(self, motion: Motion, source: str, on_event=None) -> list[dict]:
        """Runs one recording; on_event(event_dict, learner) is called for every event as it happens."""
        learner = self.learner_for(motion)
        new_events: list[dict] = []

        def handle(events):
            for event in events:
                record = event_dict(event, source)
                if record["kind"] == "segment":
                    self.segments.append(SegmentRecord(source, record["segment"], record["start"], record["end"],
                                                       record["node"], record["recognized"], record["learned"],
                                                       record["node"]))
                elif record["kind"] == "primitive_formed":
                    moved = set(record["members"])
                    for segment in self.segments:
                        if segment.number in moved:
                            segment.final_node = record["node"]
                new_events.append(record)
                self.events.append(record)
                if on_event is not None:
                    on_event(record, learner)

        frames = np.ascontiguousarray(motion.frames, dtype=np.float64)
        learner.run(frames, lambda index, events: handle(events))
        handle(learner.finish())
        self.tree, self.graph, self.last_primitive = learner.tree, learner.graph, learner.last_primitive
        self.next_segment = learner.next_segment
        return new_events
