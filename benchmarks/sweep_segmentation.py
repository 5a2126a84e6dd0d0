"""Sensitivity of the segmenter's boundary recall / precision to its main settings on the bundled recordings.

    .venv/bin/python benchmarks/sweep_segmentation.py [--quick]

Each line changes one or two settings from the defaults. The point is to see whether the defaults sit on a
plateau (figures barely move around them) rather than on a peak fitted to these four files.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import time

from primctl import data
from primctl.config import Config
from primctl.evaluation.evaluate import load_truths
from primctl.evaluation.metrics import BoundaryScore, boundary_score
from primctl.mocap import read_amc
from primctl.pipeline.segmentation import segment_motion


def score(motions, truths, **changes) -> BoundaryScore:
    config = Config()
    config.segmentation = dataclasses.replace(config.segmentation, **changes)
    total = BoundaryScore(0, 0, 0, 0)
    for name, motion in motions.items():
        total = total + boundary_score(segment_motion(motion, config).boundaries, truths[name], motion.frame_rate)
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--quick", action="store_true", help="a smaller grid")
    args = parser.parse_args()
    motions = {name: read_amc(data.recording(name)) for name in data.DEMO_RECORDINGS}
    truths = load_truths(data.label_files())
    windows = [30, 60, 90] if args.quick else [30, 45, 60, 75, 90]
    costs = [2, 5, 12] if args.quick else [2, 3, 5, 8, 12, 20]
    print(f"{'window_length':>13} {'switch_cost':>11} {'recall':>7} {'precision':>9} {'F1':>5} {'boundaries':>10}")
    started = time.perf_counter()
    for window, cost in itertools.product(windows, costs):
        s = score(motions, truths, window_length=window, switch_cost=float(cost))
        print(f"{window:>13} {cost:>11} {s.recall:>7.2f} {s.precision:>9.2f} {s.f1:>5.2f} {s.predicted:>10}",
              flush=True)
    print()
    print(f"{'kernel_width_scale':>18} {'embedding':>9} {'recall':>7} {'precision':>9} {'F1':>5}")
    for scale, (m, tau) in itertools.product([0.5, 1.0, 2.0], [(1, 1), (2, 3), (3, 3)]):
        s = score(motions, truths, kernel_width_scale=scale, embedding_dimension=m, embedding_delay=tau)
        print(f"{scale:>18} {f'{m} x {tau}':>9} {s.recall:>7.2f} {s.precision:>9.2f} {s.f1:>5.2f}", flush=True)
    print(f"\n({time.perf_counter() - started:.1f} s)")


if __name__ == "__main__":
    main()
