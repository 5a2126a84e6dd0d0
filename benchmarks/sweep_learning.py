"""Sensitivity of what is learned (V-measure, motion types learned, recognition) to the main settings.

    .venv/bin/python benchmarks/sweep_learning.py

Each line learns the four bundled recordings in one run with one or two settings changed from the defaults
and scores the final labelling (frames labelled by the node their segment belongs to) and the online one
(the node a segment was placed in when it ended) against the human labels.
"""

from __future__ import annotations

import argparse
import time

from primctl import data
from primctl.config import Config
from primctl.evaluation.evaluate import evaluate_learning, load_truths
from primctl.pipeline.runs import learn_files
from primctl.kb.reports import learning_report
from primctl.evaluation.labels import recording_name

GRID = [
    {},
    {"segmentation.window_length": 24}, {"segmentation.window_length": 45}, {"segmentation.window_length": 60},
    {"segmentation.switch_cost": 2.0}, {"segmentation.switch_cost": 3.0}, {"segmentation.switch_cost": 5.0},
    {"tree.accept_factor": 0.4}, {"tree.accept_factor": 0.75}, {"tree.accept_factor": 1.0},
    {"tree.tightness": 0.4}, {"tree.tightness": 0.6}, {"tree.tightness": 0.7},
    {"tree.nearest_factor": 0.0}, {"tree.nearest_factor": 0.3}, {"tree.nearest_factor": 0.7},
    {"tree.variance_floor": 0.003}, {"tree.variance_floor": 0.03},
    {"tree.segment_states": 5, "tree.group_states": 5}, {"tree.segment_states": 12, "tree.group_states": 12},
]


def main() -> None:
    description = " ".join(__doc__.split("\n\n")[0].split())
    argparse.ArgumentParser(description=description).parse_args()  # (--help says what it does)
    truths = load_truths(data.label_files())
    files = [data.recording(n) for n in data.DEMO_RECORDINGS]
    print(f"{'change from the defaults':<52} {'V':>5} {'types':>6} {'V online':>8} {'recognised':>10} {'groups':>6}")
    started = time.perf_counter()
    for change in GRID:
        config = Config()
        for key, value in change.items():
            table, field = key.split(".")
            setattr(getattr(config, table), field, value)
        run, segments, _ = learn_files(files, config, quiet=True)
        report = learning_report(run, segments)
        by_recording = {}
        for s in report["segments"]:
            by_recording.setdefault(recording_name(s["source"]), []).append(s)
        e = evaluate_learning(by_recording, truths, 120.0, node_count=len(report["nodes"]))
        learned = [s for s in segments if s.learned]
        label = ", ".join(f"{k} = {v}" for k, v in change.items()) or "(defaults)"
        print(f"{label:<52} {e.total[1].v_measure:>5.2f} {len(e.total[1].types_learned):>3}/{len(e.total[1].types):<2} "
              f"{e.online_total[1].v_measure:>8.2f} {sum(s.recognized for s in learned):>4}/{len(learned):<5} "
              f"{len(report['nodes']) - 1:>6}", flush=True)
    print(f"\n({time.perf_counter() - started:.1f} s)")


if __name__ == "__main__":
    main()
