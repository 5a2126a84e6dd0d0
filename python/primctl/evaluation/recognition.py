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


def _majorities(frames: dict[int, Counter]) -> dict[int, object]:
    """The type with the most frames of every node (ties: by name)."""
    return {node: max(counts.items(), key=lambda item: (item[1], str(item[0])))[0] for node, counts in frames.items()}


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


def node_types(segments: list[dict], types: list[object], parents: dict[int, int] | None = None
               ) -> dict[int, object]:
    """The majority type of every node: over the frames of the segments placed in it or ending in it (each
    segment counted once per node). With `parents` (node -> parent), also over those placed in or ending in a
    node below it: a node above the leaves, which recognition while moving may name, is what the leaves under it
    are."""
    parents = parents or {}
    frames: dict[int, Counter] = defaultdict(Counter)
    for s, kind in zip(segments, types):
        if kind is None:
            continue
        reached = set()
        for node in {s.get("node"), s.get("final_node")} - {None, 0}:
            while node is not None and node > 0 and node not in reached:
                reached.add(node)
                node = parents.get(node)
        for node in reached:
            frames[node][kind] += s["end"] - s["start"]
    return _majorities(frames)


@dataclasses.dataclass
class RecognitionScore:
    eligible: int          # learned segments after the KNOWN_AFTER-th of their type
    recognized: int        # of those, placed in an existing primitive
    correct: int           # of those, in a node whose majority type is theirs
    unlearned: int         # segments too short to learn from (not in eligible)
    # Of the eligible segments not recognized: those that formed a new primitive at their end whose majority type
    # is theirs (the second example of a variant of their type: told apart as new, with an earlier one of it),
    # and those left at the root.
    new_of_their_type: int = 0
    at_root: int = 0

    @property
    def rate(self) -> float:
        return self.correct / self.eligible if self.eligible else 0.0

    @property
    def precision(self) -> float:
        return self.correct / self.recognized if self.recognized else 0.0

    def text(self) -> str:
        return (f"recognition {self.rate:.2f} ({self.correct} of {self.eligible} known-type segments), precision "
                f"{self.precision:.2f} ({self.correct} of {self.recognized} recognized)")

    def misses_text(self) -> str:
        """What became of the known-type segments not recognized into their type's node."""
        missed = self.eligible - self.correct
        wrong = self.recognized - self.correct
        other = missed - wrong - self.new_of_their_type - self.at_root
        return (f"of the {missed} not recognized into their type's node: {self.new_of_their_type} formed a new "
                f"primitive of their own type (with an earlier segment of it: a variant's second example), "
                f"{self.at_root} stayed at the root, {wrong} were recognized into another type's node"
                + (f", {other} formed a primitive of another type" if other else ""))


def recognition_score(segments: list[dict], truths: dict[str, GroundTruth], known_after: int = KNOWN_AFTER,
                      counted: slice | None = None) -> RecognitionScore:
    """Of the learned segments after the known_after-th of their labelled type (in learning order), the fraction
    recognized into a node whose majority type is theirs (rate), and of those recognized, the fraction that are
    (precision). counted: the segments scored (e.g. the last pass only); all earlier ones count as seen."""
    types = segment_types(segments, truths)
    majority = node_types(segments, types)
    seen: Counter = Counter()
    eligible = recognized = correct = unlearned = new_own = at_root = 0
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
        elif s["node"] == 0:
            at_root += 1
        else:
            new_own += majority.get(s["node"]) == kind
    return RecognitionScore(eligible, recognized, correct, unlearned, new_own, at_root)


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


def summary_lines(segments: list[dict], truths: dict[str, GroundTruth], frame_rate: float,
                  parents: dict[int, int] | None = None) -> list[str]:
    """What `primctl eval` prints about what the demonstrator was told, for segments in learning order;
    parents: node -> parent, of the report's nodes."""
    known = [s for s in segments if s["recording"] in truths]
    lines = [f"what the demonstrator is told (segments in learning order; a type is known after its "
             f"{KNOWN_AFTER}rd segment):",
             f"  {recognition_score(known, truths).text()}"]
    measures = (("decided", "decision latency",
                 lambda: decision_latency(known, frame_rate).text("decision latency (segment end to decision)")),
                ("recognizing", "in-progress recognition",
                 lambda: in_progress_latency(known, truths, frame_rate, parents).text()),
                ("predicted", "next-primitive prediction", lambda: prediction_accuracy(known).text()))
    for key, what, text in measures:
        if any(key in s for s in known):
            lines.append(f"  {text()}")
        else:  # (a knowledge base's report, primctl kb report: scored, it was 0 of every segment)
            lines.append(f"  {what}: not in the reports (a knowledge base does not keep it, so primctl kb report "
                         f"leaves it out; learn --report has it)")
    return lines


@dataclasses.dataclass
class InProgress:
    latencies: Latencies   # per known-type segment told correctly while it went on: its start to that report
    eligible: int          # learned segments after the KNOWN_AFTER-th of their type
    reports: int           # "recognizing N" during them (N a known node)
    correct_reports: int   # of those, N's majority type is the segment's
    new: int               # learned segments up to the KNOWN_AFTER-th of their type (a motion not known yet)
    new_forced: int        # of those, told a known primitive at some point while they went on
    shown: int = 0         # eligible segments whose type the last report up to their end names (a report is
                           # made on a change: a repetition keeps the one before on show)

    @property
    def told(self) -> int:
        return len(self.latencies.seconds)

    @property
    def share(self) -> float:
        return self.told / self.eligible if self.eligible else 0.0

    def median_of_all(self) -> float:
        """The median over every eligible segment, one never told counting as told never (inf): what a
        demonstrator meets, where the latencies' median is over those told."""
        if not self.eligible:
            return float("nan")
        never = [float("inf")] * (self.eligible - self.told)
        return float(np.median(sorted(self.latencies.seconds) + never))

    def within(self, seconds: float) -> int:
        return sum(s <= seconds for s in self.latencies.seconds)

    @property
    def report_precision(self) -> float:
        return self.correct_reports / self.reports if self.reports else 0.0

    def text(self) -> str:
        shown = self.shown / self.eligible if self.eligible else 0.0
        overall = self.median_of_all()
        overall = "never" if overall == float("inf") else f"{overall:.2f} s"
        return (f"{self.latencies.text('in-progress recognition')}; told correctly before their end "
                f"{self.share:.2f} ({self.told} of {self.eligible} known-type segments, {self.within(1.0)} within "
                f"1 s of their start; median over all {self.eligible}, never told as never: {overall}), shown at "
                f"their end {shown:.2f}; {self.report_precision:.2f} of {self.reports} reports right; new motions "
                f"told a known one {self.new_forced} of {self.new}")


def in_progress_latency(segments: list[dict], truths: dict[str, GroundTruth], frame_rate: float,
                        parents: dict[int, int] | None = None, known_after: int = KNOWN_AFTER) -> InProgress:
    """Recognition while moving, from each segment's "recognizing" entries ([input frame, node, probability,
    ...], told during the segment): for the learned segments after the known_after-th of their type, stream
    time from the segment's start to the first report whose node's majority type (node_types, over the nodes
    below it too) is theirs, and the share told so before they end, and the share whose type is on show at their
    end (the last report up to then, in learning order); of the reports naming a known node, the share that are
    right; and how many of the first segments of each type (motions not known yet) were told a known primitive."""
    types = segment_types(segments, truths)
    majority = node_types(segments, types, parents)
    seen: Counter = Counter()
    seconds, eligible, reports, correct, new, forced, shown = [], 0, 0, 0, 0, 0, 0
    on_show = None  # the node of the last report
    for s, kind in zip(segments, types):
        for entry in s.get("recognizing") or []:
            on_show = entry[1]
        if s.get("node") is None or kind is None:
            continue
        seen[kind] += 1
        told = [entry for entry in s.get("recognizing") or [] if entry[1] is not None and entry[1] > 0]
        if seen[kind] <= known_after:
            new += 1
            forced += bool(told)
            continue
        eligible += 1
        shown += on_show is not None and on_show > 0 and majority.get(on_show) == kind
        reports += len(told)
        right = [entry for entry in told if majority.get(entry[1]) == kind]
        correct += len(right)
        if right:
            seconds.append((right[0][0] + 1 - s["start"]) / frame_rate)
    return InProgress(Latencies(seconds), eligible, reports, correct, new, forced, shown)


@dataclasses.dataclass
class PredictionScore:
    pairs: int           # a segment placed in a primitive, then the next learned one placed in a primitive too
    top1: int            # the next one's node was the first predicted
    top3: int            # ... among those predicted (up to three)
    baseline_top1: int   # ... the most frequent primitive so far
    baseline_top3: int   # ... among the three most frequent so far

    def rate(self, hits: int) -> float:
        return hits / self.pairs if self.pairs else 0.0

    def text(self) -> str:
        return (f"next-primitive prediction top-1 {self.rate(self.top1):.2f}, top-3 {self.rate(self.top3):.2f} "
                f"(most frequent so far: {self.rate(self.baseline_top1):.2f}, "
                f"{self.rate(self.baseline_top3):.2f}; of {self.pairs})")


def prediction_accuracy(segments: list[dict]) -> PredictionScore:
    """After each segment placed in a primitive, was the next learned segment's primitive predicted ("predicted":
    [[node, probability], ...], most likely first) first, or at all; next to always predicting the primitives
    placed most often so far (ties: the most recently placed first). Segments too short to learn from are passed
    over, as the graph passes over them; a next segment placed in no primitive ends the pair (the graph counts
    no transition into it)."""
    learned = [s for s in segments if s.get("node") is not None]
    placed: Counter = Counter()
    last_placed: dict[int, int] = {}
    pairs = top1 = top3 = base1 = base3 = 0
    for k, s in enumerate(learned):
        if s["node"] == 0:
            continue
        placed[s["node"]] += 1
        last_placed[s["node"]] = k
        if k + 1 >= len(learned) or learned[k + 1]["node"] == 0:
            continue
        actual = learned[k + 1]["node"]
        predicted = [entry[0] for entry in s.get("predicted") or []]
        frequent = sorted(placed, key=lambda node: (-placed[node], -last_placed[node]))
        pairs += 1
        top1 += predicted[:1] == [actual]
        top3 += actual in predicted[:3]
        base1 += frequent[:1] == [actual]
        base3 += actual in frequent[:3]
    return PredictionScore(pairs, top1, top3, base1, base3)
