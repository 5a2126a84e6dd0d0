"""Evaluation of segmentations and learned labellings against ground truth, next to baselines computed in the
same run (definitions of the metrics: docs/architecture.md, "Judging results")."""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from primctl.evaluation.baselines import FIXED_SEGMENT_SECONDS, KERNEL_CPD_PENALTY, fixed_length_boundaries, \
    kernel_cpd_boundaries
from primctl.config import Config
from primctl.evaluation.labelling import LabellingScore, Majority, majority_labels, score_labelling
from primctl.evaluation.labels import GroundTruth, read_ground_truth
from primctl.evaluation.metrics import BoundaryScore, boundary_score
from primctl.mocap import MocapFormatError, read_motion
from primctl.printable import shown

UNLEARNED = -1  # label of frames whose segment was too short to learn from


@dataclasses.dataclass
class SegmentationTable:
    methods: list[str]
    rows: dict[str, dict[str, BoundaryScore]]  # recording -> method -> score

    def totals(self) -> dict[str, BoundaryScore]:
        out = {}
        for method in self.methods:
            total = BoundaryScore(0, 0, 0, 0)
            for scores in self.rows.values():
                total = total + scores[method]
            out[method] = total
        return out

    def format(self) -> str:
        header = f"{'recording':<12}" + "".join(f"{m:>27}" for m in self.methods)
        sub = f"{'':<12}" + "".join(f"{'recall  precision  (n)':>27}" for _ in self.methods)
        lines = [header, sub]
        for name, scores in list(self.rows.items()) + [("total", self.totals())]:
            cells = "".join(f"{s.recall:>9.2f} {s.precision:>10.2f} {f'({s.predicted})':>6}" for s in
                            (scores[m] for m in self.methods))
            lines.append(f"{name:<12}" + cells)
        return "\n".join(lines)


class Truths(dict):
    """Ground truth by recording name, found by a recording's name in any case ('WALK_A' finds 'walk_a')."""

    def _key(self, name):
        if dict.__contains__(self, name) or not isinstance(name, str):
            return name
        return next((key for key in self if key.casefold() == name.casefold()), name)

    def __contains__(self, name) -> bool:
        return dict.__contains__(self, self._key(name))

    def __getitem__(self, name) -> GroundTruth:
        return dict.__getitem__(self, self._key(name))

    def get(self, name, default=None):
        return dict.get(self, self._key(name), default)


def load_truths(label_paths) -> Truths:
    """The labels of every recording the files label (a file given twice is read once); a recording labelled
    twice, by two files or two blocks of one, is refused (MocapFormatError naming both): which would it be
    scored against?"""
    truths, read = Truths(), set()
    for path in label_paths:
        if os.path.realpath(path) in read:
            continue
        read.add(os.path.realpath(path))
        for truth in read_ground_truth(path):
            if truth.recording in truths:
                earlier = truths[truth.recording]
                where = (f"an earlier block of it labels {truth.recording} already" if earlier.path == truth.path
                         else f"{shown(earlier.path)} labels {truth.recording} already")
                raise MocapFormatError(truth.path, truth.line or None, f"{where}: give each recording's labels once")
            truths[truth.recording] = truth
    return truths


def resolve_source(source: str, report_path: str) -> str:
    if os.path.isabs(source) or os.path.exists(source):
        return source
    beside = os.path.join(os.path.dirname(os.path.abspath(report_path)), source)
    return beside if os.path.exists(beside) else source


def evaluate_segmentations(predicted: dict[str, tuple[str, list[int]]], truths: dict[str, GroundTruth],
                           config: Config, frame_rate: float, baselines: bool = True,
                           kernel_cpd_penalty: float = KERNEL_CPD_PENALTY) -> SegmentationTable:
    """predicted: recording name -> (source file, boundaries)."""
    methods = ["primctl"] + ([f"fixed {FIXED_SEGMENT_SECONDS:g} s", f"KernelCPD pen={kernel_cpd_penalty:g}"]
                             if baselines else [])
    rows = {}
    for name, (source, boundaries) in predicted.items():
        truth = truths[name]
        scores = {"primctl": boundary_score(boundaries, truth, frame_rate)}
        if baselines:  # (the recording as it is, an AMC file at the rate the evaluation is told)
            motion = read_motion(source, frame_rate=frame_rate)
            scores[methods[1]] = boundary_score(fixed_length_boundaries(len(motion), frame_rate), truth, frame_rate)
            scores[methods[2]] = boundary_score(kernel_cpd_boundaries(motion, config, kernel_cpd_penalty), truth,
                                                frame_rate)
        rows[name] = scores
    return SegmentationTable(methods=methods, rows=rows)


@dataclasses.dataclass
class LearningEvaluation:
    per_file: dict[str, tuple[BoundaryScore, LabellingScore]]
    total: tuple[BoundaryScore, LabellingScore]
    baseline_per_file: dict[str, tuple[BoundaryScore, LabellingScore]]
    baseline_total: tuple[BoundaryScore, LabellingScore]
    nodes: int
    online_per_file: dict[str, tuple[BoundaryScore, LabellingScore]] = dataclasses.field(default_factory=dict)
    online_total: tuple[BoundaryScore, LabellingScore] | None = None

    def format(self) -> str:
        head = (f"{'recording':<10} {'method':<16} {'recall':>6} {'prec.':>6} {'homog.':>6} {'compl.':>6} "
                f"{'V':>5} {'purity':>6}  types learned")
        lines = [head]

        def row(name, method, pair):
            b, s = pair
            types = f"{len(s.types_learned)}/{len(s.types)} {', '.join(map(str, s.types_learned))}"
            lines.append(f"{name:<10} {method:<16} {b.recall:>6.2f} {b.precision:>6.2f} {s.homogeneity:>6.2f} "
                         f"{s.completeness:>6.2f} {s.v_measure:>5.2f} {s.purity:>6.2f}  {types}")

        for name in self.per_file:
            row(name, "primctl", self.per_file[name])
            if name in self.online_per_file:
                row("", "primctl, online", self.online_per_file[name])
            row("", f"fixed {FIXED_SEGMENT_SECONDS:g} s, random", self.baseline_per_file[name])
        row("total", "primctl", self.total)
        if self.online_total is not None:
            row("", "primctl, online", self.online_total)
        row("", f"fixed {FIXED_SEGMENT_SECONDS:g} s, random", self.baseline_total)
        lines.append("(primctl: frames labelled by the node their segment belongs to at the end; online: by the node "
                     "it was placed in when it ended)")
        return "\n".join(lines)


def learned_frames(segments) -> int:
    """The frames of a recording its segments cover (a report's segments cover the whole stream learned): what
    is scored, whatever frames the labels go on to."""
    return max(s["end"] for s in segments)


def scored_frames(segments, truth: GroundTruth) -> int:
    """The frames of a recording that are scored: those its segments cover, up to the end of its labels (frames
    past them are not scored, however many a report claims)."""
    return min(learned_frames(segments), truth.frame_count)


def frame_nodes(frame_count: int, segments, key: str = "final_node") -> np.ndarray:
    labels = np.full(frame_count, UNLEARNED, dtype=np.int64)
    for s in segments:
        node = s.get(key, s.get("node"))
        labels[s["start"]:min(s["end"], frame_count)] = UNLEARNED if node is None else node
    return labels


def evaluate_learning(by_recording: dict[str, list[dict]], truths: dict[str, GroundTruth], frame_rate: float,
                      node_count: int, seed: int = 0) -> LearningEvaluation:
    """by_recording: recording name -> its report segments. The baseline cuts every recording into fixed 2 s
    segments and gives each a node drawn at random among as many nodes as the tree has."""
    rng = np.random.default_rng(seed)
    per_file, baseline, online = {}, {}, {}
    all_truth, all_pred, all_base, all_online = [], [], [], []
    b_total, bb_total = BoundaryScore(0, 0, 0, 0), BoundaryScore(0, 0, 0, 0)
    for name, segments in by_recording.items():
        truth = truths[name]
        n = scored_frames(segments, truth)
        labels = list(truth.frame_labels(n))
        predicted = frame_nodes(n, segments)
        placed = frame_nodes(n, segments, key="node")
        fixed = fixed_length_boundaries(n, frame_rate)
        random_nodes = np.repeat(rng.integers(0, max(1, node_count), size=len(fixed) + 1),
                                 np.diff(np.concatenate([[0], fixed, [n]])))
        boundaries = [s["start"] for s in segments[1:]]
        bs, bb = boundary_score(boundaries, truth, frame_rate), boundary_score(fixed, truth, frame_rate)
        per_file[name] = (bs, score_labelling(labels, predicted))
        online[name] = (bs, score_labelling(labels, placed))
        baseline[name] = (bb, score_labelling(labels, random_nodes))
        b_total, bb_total = b_total + bs, bb_total + bb
        all_truth += labels
        all_pred += list(predicted)
        all_online += list(placed)
        all_base += list(random_nodes)
    return LearningEvaluation(per_file=per_file, total=(b_total, score_labelling(all_truth, all_pred)),
                              baseline_per_file=baseline,
                              baseline_total=(bb_total, score_labelling(all_truth, all_base)),
                              nodes=node_count, online_per_file=online,
                              online_total=(b_total, score_labelling(all_truth, all_online)))


def suggested_names(by_recording: dict[str, list[dict]], truths: dict[str, GroundTruth]) -> dict[int, Majority]:
    """node -> the human label most of its frames have, over every recording (frames labelled by the node their
    segment belongs to at the end, as evaluate_learning's "primctl" row); the root and unlearned frames name
    nothing."""
    truth, predicted = [], []
    for name, segments in by_recording.items():
        n = scored_frames(segments, truths[name])
        truth += list(truths[name].frame_labels(n))
        predicted += list(frame_nodes(n, segments))
    return majority_labels(truth, predicted, excluded_nodes=(0, UNLEARNED))

