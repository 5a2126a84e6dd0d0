"""How much a generated primitive looks like its exemplars: the core's exemplar generation (the medoid exemplar
time-warped to the mean state durations, generate_from_exemplars) against the state-means baseline (hmm_generate),
on the primitives learned from the bundled demo recordings.

    .venv/bin/python benchmarks/bench_generation.py [--recordings 86_01,86_09]

Per primitive (a leaf of the tree) with at least two exemplars: the mean DTW distance (dtw_distance in the
core: mean Euclidean distance per aligned pair of frames, in the kernels' units, radians scaled by
input.angle_scale) of each method's motion to each exemplar but the medoid (the exemplar generation's own source),
the motion's mean frame-to-frame change over the exemplars' (1: as lively as they are; state means hold poses),
its length over theirs, and how far its root travels. Then the medians and the ratio of the two methods' DTW
distances, measured in this same run.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from primctl import _core, data
from primctl.config import Config
from primctl.kb.generation import ROOT_TRANSLATION, generate_primitive
from primctl.kb.store import open_knowledge_base
from primctl.kinematics.asf_urdf import metres_per_unit
from primctl.mocap import read_asf
from primctl.pipeline.runs import learn_files


def mean_speed(frames: np.ndarray) -> float:
    return float(np.abs(np.diff(frames, axis=0)).mean()) if len(frames) > 1 else 0.0


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--recordings", default=",".join(data.DEMO_RECORDINGS),
                        help="bundled recordings to learn from (default: %(default)s)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        kb_path = f"{folder}/kb.sqlite"
        started = time.perf_counter()
        _, _, handle = learn_files([data.recording(n) for n in args.recordings.split(",")], Config(),
                                   kb_path=kb_path, quiet=True)
        handle.close()
        print(f"learned {args.recordings} in {time.perf_counter() - started:.1f} s")
        kb = open_knowledge_base(kb_path)
        try:
            restored, scale = kb.restore(), float(kb.meta("angle_scale"))
        finally:
            kb.close()
        rows, timings = [], {"exemplars": 0.0, "state-means": 0.0}
        metres = metres_per_unit(read_asf(data.CMU / "86.asf"))
        print(f"{'primitive':>9} {'exemplars':>9} {'DTW ours':>9} {'DTW means':>9} {'speed ours':>10} "
              f"{'speed means':>11} {'length':>7} {'root m':>7}")
        for node in restored.tree.nodes:
            if node.id == 0 or not restored.tree.is_leaf(node.id) or len(node.members) < 2:
                continue  # (a group is no primitive: generation refuses it)
            exemplars = [np.asarray(e.data) for e in node.members]
            # (the generated motion is the medoid's, warped: compared with the others)
            others = [e for k, e in enumerate(exemplars) if k != _core.medoid_exemplar(exemplars)]
            measured = {}
            for method in ("exemplars", "state-means"):
                started = time.perf_counter()
                motion = generate_primitive(kb_path, node.id, method=method)
                timings[method] += time.perf_counter() - started
                width = exemplars[0].shape[1]
                features = motion.frames[:, :width] * scale
                root = 0.0
                if all(name in motion.channels for name in ROOT_TRANSLATION):
                    columns = [motion.channels.index(name) for name in ("root.tx", "root.tz")]
                    root = float(np.linalg.norm(motion.frames[-1, columns] - motion.frames[0, columns])) * metres
                measured[method] = (np.mean([_core.dtw_distance(features, e) for e in others]),
                                    mean_speed(features) / np.mean([mean_speed(e) for e in exemplars]),
                                    len(features) / np.mean([len(e) for e in exemplars]), root)
            ours, means = measured["exemplars"], measured["state-means"]
            rows.append((ours[0], means[0], ours[1], means[1]))
            print(f"{node.id:>9} {len(exemplars):>9} {ours[0]:>9.3f} {means[0]:>9.3f} {ours[1]:>10.2f} "
                  f"{means[1]:>11.2f} {ours[2]:>7.2f} {ours[3]:>7.2f}")
        table = np.array(rows)
        print(f"\n{len(rows)} primitives. Median DTW distance to the exemplars: exemplar generation "
              f"{np.median(table[:, 0]):.3f}, state means {np.median(table[:, 1]):.3f} "
              f"(ratio {np.median(table[:, 0] / table[:, 1]):.2f}; lower is closer; closer in "
              f"{int(np.sum(table[:, 0] < table[:, 1]))} of {len(rows)})")
        print(f"Median frame-to-frame change over the exemplars': exemplar generation {np.median(table[:, 2]):.2f}, "
              f"state means {np.median(table[:, 3]):.2f} (1 = as lively as the exemplars)")
        print(f"Time per primitive: exemplar generation {1000 * timings['exemplars'] / len(rows):.0f} ms, state means "
              f"{1000 * timings['state-means'] / len(rows):.0f} ms (knowledge base read included)")


if __name__ == "__main__":
    main()
