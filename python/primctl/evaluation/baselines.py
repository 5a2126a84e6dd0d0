"""Reference segmenters that primctl's segmentation is judged against, computed in the same evaluation run.

- Fixed-length segments: a boundary every `seconds` (2 s by default; the trivial baseline of
  docs/architecture.md, "Judging results").
- ruptures' KernelCPD with the rbf kernel, offline and with knowledge of the whole recording (a strong
  change-point baseline), on exactly the frames the segmenter sees (same channels, scale and downsampling:
  primctl._core.preprocess). Penalty: KERNEL_CPD_PENALTY per change point, rbf gamma by the median heuristic,
  minimum segment length 1 s. The rbf cost of a segment of n frames lies in [0, n], so the penalty reads as
  "a change point must explain at least this many frames' worth of dissimilarity"; 10 was chosen once as a
  round value of the right order (not tuned per file).
"""

from __future__ import annotations

import numpy as np

from primctl import _core
from primctl.config import Config
from primctl.mocap import Motion
from primctl.pipeline.segmentation import processed_rate, segmenter_settings

KERNEL_CPD_PENALTY = 10.0
FIXED_SEGMENT_SECONDS = 2.0


def fixed_length_boundaries(frame_count: int, frame_rate: float, seconds: float = FIXED_SEGMENT_SECONDS) -> np.ndarray:
    step = max(1, int(round(seconds * frame_rate)))
    return np.arange(step, frame_count, step, dtype=np.int64)


def kernel_cpd_boundaries(motion: Motion, config: Config, penalty: float = KERNEL_CPD_PENALTY) -> np.ndarray:
    import ruptures  # heavy (seconds: its scientific stack): the KernelCPD baseline only

    settings = segmenter_settings(motion, config)
    processed, sources = _core.preprocess(np.ascontiguousarray(motion.frames, dtype=np.float64), settings)
    if len(processed) < 4:
        return np.zeros(0, dtype=np.int64)
    rate = processed_rate(motion.frame_rate, settings)
    sample = processed[:: max(1, len(processed) // 500)]
    squared = ((sample[:, None, :] - sample[None, :, :]) ** 2).sum(-1)
    median = np.median(squared[np.triu_indices(len(sample), 1)])
    gamma = 1.0 / median if median > 0 else 1.0
    algorithm = ruptures.KernelCPD(kernel="rbf", params={"gamma": gamma}, min_size=max(2, int(rate)))
    ends = algorithm.fit(processed).predict(pen=penalty)
    return np.array([sources[e] for e in ends[:-1]], dtype=np.int64)
