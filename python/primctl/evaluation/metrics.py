"""Quality metrics of segmentations and labellings against human ground truth (definitions: docs/architecture.md,
"Judging results")."""

from __future__ import annotations

import dataclasses

import numpy as np

from primctl.evaluation.labels import GroundTruth


@dataclasses.dataclass
class BoundaryScore:
    true_boundaries: int
    predicted: int
    recalled: int       # ground-truth boundaries with a prediction in their widened window
    precise: int        # predictions inside some widened window

    @property
    def recall(self) -> float:
        return self.recalled / self.true_boundaries if self.true_boundaries else float("nan")

    @property
    def precision(self) -> float:
        return self.precise / self.predicted if self.predicted else float("nan")

    @property
    def f1(self) -> float:
        r, p = self.recall, self.precision
        return 2 * r * p / (r + p) if r + p > 0 else 0.0

    def __add__(self, other: "BoundaryScore") -> "BoundaryScore":
        return BoundaryScore(self.true_boundaries + other.true_boundaries, self.predicted + other.predicted,
                             self.recalled + other.recalled, self.precise + other.precise)


def boundary_score(predicted, truth: GroundTruth, frame_rate: float, tolerance_seconds: float = 0.5) -> BoundaryScore:
    """Ground-truth boundary windows [low, high] widened by tolerance_seconds on each side. Predictions past
    the labelled frames are not judged."""
    widen = int(round(tolerance_seconds * frame_rate))
    windows = truth.boundary_windows.astype(np.int64)
    low, high = windows[:, 0] - widen, windows[:, 1] + widen
    predicted = np.asarray([p for p in predicted if 0 < p < truth.frame_count], dtype=np.int64)
    hit = (predicted[None, :] >= low[:, None]) & (predicted[None, :] <= high[:, None])
    return BoundaryScore(true_boundaries=len(windows), predicted=len(predicted),
                         recalled=int(hit.any(axis=1).sum()), precise=int(hit.any(axis=0).sum()))
