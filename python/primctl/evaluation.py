"""Evaluation of segmentations against ground truth, next to baselines computed in the same run."""

from __future__ import annotations

import dataclasses
import os

from primctl.baselines import FIXED_SEGMENT_SECONDS, KERNEL_CPD_PENALTY, fixed_length_boundaries, kernel_cpd_boundaries
from primctl.config import Config
from primctl.labels import GroundTruth, read_ground_truth, recording_name
from primctl.metrics import BoundaryScore, boundary_score
from primctl.mocap import read_amc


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


def load_truths(label_paths) -> dict[str, GroundTruth]:
    truths = {}
    for path in label_paths:
        for truth in read_ground_truth(path):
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
        if baselines:
            motion = read_amc(source)
            scores[methods[1]] = boundary_score(fixed_length_boundaries(len(motion), frame_rate), truth, frame_rate)
            scores[methods[2]] = boundary_score(kernel_cpd_boundaries(motion, config, kernel_cpd_penalty), truth,
                                                frame_rate)
        rows[name] = scores
    return SegmentationTable(methods=methods, rows=rows)


def match_recordings(sources, truths: dict[str, GroundTruth]) -> tuple[dict, list[str]]:
    matched, missing = {}, []
    for source in sources:
        name = recording_name(source)
        if name in truths:
            matched[name] = source
        else:
            missing.append(source)
    return matched, missing
