"""Learning speed: segment-to-placement latency as the primitive tree grows, and `primctl learn` throughput.

    .venv/bin/python benchmarks/bench_learning.py [--nodes 50]

Latency: real segments of the bundled recordings (as the segmenter cuts them), then their time-reversed
and left/right-mirrored versions (mostly new movements for the tree), inserted one by one into a fresh tree until
it has the requested number of nodes; each insertion (encoding the segment as an HMM, tree search,
retraining, clustering) is timed. Goal: <= 50 ms per segment at 50 nodes.
Throughput: the whole offline pipeline (read AMC, segment, learn) over the four recordings, with and without
saving every change to a knowledge base; frames per second and multiple of real time (120 fps).
Recognition while moving: the four recordings learned in memory with recognition off, matched from the members'
start only (recognition.phases 1) and as configured; what recognition costs per processed frame (best of three
runs each, in this process).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import numpy as np

from primctl import _core, data
from primctl.config import Config, config_from_dict
from primctl.pipeline.learning import LearningRun, learner_settings
from primctl.pipeline.runs import learn_files
from primctl.mocap import read_amc
from primctl.pipeline.segmentation import mirror_map, segment_motion, segmenter_settings


def real_segments(config: Config) -> tuple[list[np.ndarray], list[str]]:
    segments, names = [], None
    for name in data.DEMO_RECORDINGS:
        motion = read_amc(data.recording(name))
        settings = segmenter_settings(motion, config)
        # (the first recording's: 86_01's skeleton names the dofs, subject 13's trials number them in its layout)
        names = names or [motion.channel_names[k] for k in settings.channels]
        processed, sources = _core.preprocess(np.ascontiguousarray(motion.frames), settings)
        for start, end in segment_motion(motion, config).segments():
            piece = processed[np.searchsorted(sources, start):np.searchsorted(sources, end)]
            if len(piece) >= config.tree.min_segment_frames:
                segments.append(piece)
    return segments, names


def mirrored(piece: np.ndarray, names: list[str]) -> np.ndarray:
    """The segment's mirror image, left and right exchanged (pipeline.segmentation.mirror_map): the tree compares
    each segment with its image too (tree.mirror 1, the default), so the images of known movements are mostly
    recognized; with the reversed ones they still grow the tree, and each insertion costs both comparisons."""
    of, sign = mirror_map(names)
    image = np.empty_like(piece)
    image[:, of] = piece * np.asarray(sign)
    return image


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--nodes", type=int, default=50, help="insert segments until the tree has this many nodes")
    args = parser.parse_args()
    config = Config()
    base, names = real_segments(config)
    variants = base + [p[::-1].copy() for p in base] + [mirrored(p, names) for p in base] + \
        [mirrored(p, names)[::-1].copy() for p in base]
    tree = _core.PrimitiveTree(config.tree.to_core())
    timings: dict[int, list[float]] = {}
    slowest = (0.0, None)
    inserted = 0
    for round_ in range(20):
        rng = np.random.default_rng(round_)
        for piece in variants:
            noisy = piece + rng.normal(0, 0.01, piece.shape) if round_ else piece
            began = time.perf_counter()
            placement = tree.insert(inserted, np.ascontiguousarray(noisy))
            elapsed = time.perf_counter() - began
            if elapsed > slowest[0]:
                slowest = (elapsed, f"{len(noisy)} frames, placed in node {placement.node} with "
                                    f"{len(tree.node(placement.node).members)} members, {len(placement.new_nodes)} "
                                    f"groups formed, tree of {len(tree.nodes)} nodes")
            inserted += 1
            timings.setdefault(len(tree.nodes) // 10 * 10, []).append(elapsed)
            if len(tree.nodes) >= args.nodes:
                break
        if len(tree.nodes) >= args.nodes:
            break
    print(f"placement latency ({inserted} segments of {np.mean([len(p) for p in variants]):.0f} frames x "
          f"{base[0].shape[1]} channels on average; tree reached {len(tree.nodes)} nodes)")
    print(f"  {'nodes':>9} {'segments':>9} {'median ms':>10} {'p95 ms':>8} {'max ms':>8}")
    for bucket in sorted(timings):
        t = sorted(timings[bucket])
        print(f"  {bucket:>4}-{bucket + 9:<4} {len(t):>9} {1e3 * statistics.median(t):>10.1f} "
              f"{1e3 * t[int(0.95 * (len(t) - 1))]:>8.1f} {1e3 * t[-1]:>8.1f}")
    everything = sorted(t for v in timings.values() for t in v)
    p95 = everything[int(0.95 * (len(everything) - 1))]
    print(f"  slowest: {1e3 * slowest[0]:.1f} ms ({slowest[1]})")
    print(f"  goal <= 50 ms per segment: {'met' if slowest[0] <= 0.05 else 'NOT met'} for every segment; "
          f"p95 over all {1e3 * p95:.1f} ms")

    files = [data.recording(name) for name in data.DEMO_RECORDINGS]
    frames = sum(len(read_amc(f)) for f in files)
    print(f"primctl learn on the {len(files)} bundled recordings ({frames} frames, {frames / 120:.0f} s at 120 fps)")
    for label, with_kb in (("in memory", False), ("saving to a knowledge base", True)):
        with tempfile.TemporaryDirectory() as folder:
            began = time.perf_counter()
            _, _, kb = learn_files(files, config, kb_path=os.path.join(folder, "kb.sqlite") if with_kb else None,
                                   quiet=True)
            elapsed = time.perf_counter() - began
            if kb is not None:
                kb.close()
        print(f"  {label:<28} {elapsed:6.2f} s  {frames / elapsed:9,.0f} frames/s  "
              f"{frames / 120 / elapsed:6.0f}x real time")

    motions = [read_amc(f) for f in files]
    processed = sum(len(_core.preprocess(np.ascontiguousarray(m.frames), learner_settings(m, config).segmentation)[1])
                    for m in motions)
    runs = {"off": {"max_leaves": 0, "references": 0}, "from the start only": {"phases": 1},
            f"as configured (phases {config.recognition.phases})": {}}
    seconds = {}
    for label, recognition in runs.items():
        variant = config_from_dict({"recognition": dict(vars(config.recognition), **recognition)}, "bench")
        best = float("inf")
        for _ in range(3):
            began = time.perf_counter()
            run = LearningRun(variant)
            for name, motion in zip(data.DEMO_RECORDINGS, motions):
                run.learn(motion, name)
            best = min(best, time.perf_counter() - began)
        seconds[label] = best
    print(f"recognition while moving, the same recordings learned in memory ({processed} processed frames, best of 3)")
    for label, elapsed in seconds.items():
        cost = "" if label == "off" else (f"  recognition {1e3 * (elapsed - seconds['off']) / processed:.3f} ms per "
                                          f"processed frame")
        print(f"  {label:<28} {elapsed:6.2f} s{cost}")


if __name__ == "__main__":
    main()
