"""What the demonstrator is told, scored against human labels: recognition at segment end (rate, precision),
how soon decisions come, recognition while moving and next-primitive prediction (definitions:
docs/architecture.md, "Judging results").

Every function takes the segments of a learning run in learning order, as report segments (dicts with
"recording", "start", "end", "node", "recognized", "final_node" and, when known, "decided", "recognizing",
"predicted"), with the recording name under "recording".
"""

from __future__ import annotations

import dataclasses
from collections import Counter, defaultdict

import numpy as np

from primctl.evaluation.labels import GroundTruth

# A motion type is "known" from its fourth segment on (in learning order): three examples are what the tree
# needs at least to form a group of them (tree.min_group_size).
KNOWN_AFTER = 3


def segment_types(segments: list[dict], truths: dict[str, GroundTruth]) -> list[object]:
    """The labelled type of each segment: the label of most of its frames (None when it has no labelled frame)."""
    labels_of = {}
    out = []
    for s in segments:
        truth = truths[s["recording"]]
        if s["recording"] not in labels_of:
            labels_of[s["recording"]] = truth.frame_labels()
        labels = [t for t in labels_of[s["recording"]][s["start"]:s["end"]] if t is not None]
        out.append(Counter(labels).most_common(1)[0][0] if labels else None)
    return out


def node_types(segments: list[dict], types: list[object]) -> dict[int, object]:
    """The majority type of every node: over the frames of the segments placed in it or ending in it (each
    segment counted once per node)."""
    frames: dict[int, Counter] = defaultdict(Counter)
    for s, kind in zip(segments, types):
        if kind is None:
            continue
        for node in {s.get("node"), s.get("final_node")} - {None, 0}:
            frames[node][kind] += s["end"] - s["start"]
    return {node: max(counts.items(), key=lambda item: (item[1], str(item[0])))[0] for node, counts in frames.items()}


@dataclasses.dataclass
class RecognitionScore:
    eligible: int          # learned segments after the KNOWN_AFTER-th of their type
    recognized: int        # of those, placed in an existing primitive
    correct: int           # of those, in a node whose majority type is theirs
    unlearned: int         # segments too short to learn from (not in eligible)

    @property
    def rate(self) -> float:
        return self.correct / self.eligible if self.eligible else 0.0

    @property
    def precision(self) -> float:
        return self.correct / self.recognized if self.recognized else 0.0

    def text(self) -> str:
        return (f"recognition {self.rate:.2f} ({self.correct} of {self.eligible} known-type segments), precision "
                f"{self.precision:.2f} ({self.correct} of {self.recognized} recognized)")


def recognition_score(segments: list[dict], truths: dict[str, GroundTruth], known_after: int = KNOWN_AFTER,
                      counted: slice | None = None) -> RecognitionScore:
    """Of the learned segments after the known_after-th of their labelled type (in learning order), the fraction
    recognized into a node whose majority type is theirs (rate), and of those recognized, the fraction that are
    (precision). counted: the segments scored (e.g. the last pass only); all earlier ones count as seen."""
    types = segment_types(segments, truths)
    majority = node_types(segments, types)
    seen: Counter = Counter()
    eligible = recognized = correct = unlearned = 0
    indices = range(len(segments))[counted] if counted is not None else range(len(segments))
    scored = set(indices)
    for k, (s, kind) in enumerate(zip(segments, types)):
        if s.get("node") is None:
            unlearned += k in scored
            continue
        if kind is None:
            continue
        seen[kind] += 1
        if k not in scored or seen[kind] <= known_after:
            continue
        eligible += 1
        if s.get("recognized"):
            recognized += 1
            correct += majority.get(s["node"]) == kind
    return RecognitionScore(eligible, recognized, correct, unlearned)


@dataclasses.dataclass
class Latencies:
    seconds: list[float]

    def quantile(self, q: float) -> float:
        return float(np.quantile(self.seconds, q)) if self.seconds else float("nan")

    def text(self, what: str) -> str:
        if not self.seconds:
            return f"{what}: none measured"
        return (f"{what}: median {self.quantile(0.5):.2f} s, p95 {self.quantile(0.95):.2f} s "
                f"(of {len(self.seconds)})")


def decision_latency(segments: list[dict], frame_rate: float) -> Latencies:
    """Stream time from a segment's end to the input frame that made its placement final."""
    return Latencies([(s["decided"] + 1 - s["end"]) / frame_rate for s in segments
                      if s.get("decided", -1) is not None and s.get("decided", -1) >= 0])


def summary_lines(segments: list[dict], truths: dict[str, GroundTruth], frame_rate: float) -> list[str]:
    """What `primctl eval` prints about what the demonstrator was told, for segments in learning order."""
    known = [s for s in segments if s["recording"] in truths]
    lines = [f"what the demonstrator is told (segments in learning order; a type is known after its "
             f"{KNOWN_AFTER}rd segment):",
             f"  {recognition_score(known, truths).text()}",
             f"  {decision_latency(known, frame_rate).text('decision latency (segment end to decision)')}"]
    return lines
