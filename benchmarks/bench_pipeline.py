"""Speed of the whole marker path (markers -> IK -> segmentation -> primitive tree) against the joint-angle path,
in one run, on one core.

    .venv/bin/python benchmarks/bench_pipeline.py [--recording 86_01] [--rate 200] [--noise-mm 5] [--dropout 0.3]

The recording's configurations are resampled to --rate (linear in the joints and the base position, the base
rotation projected back onto a rotation) and turned into the shipped body's 34 virtual markers with --noise-mm
of noise and --dropout occlusion (gaps of 12 frames, as bench_ik.py). Then, each timed on its own:
1. IK alone (MarkerIk.solve_sequence, warm-started frame to frame): ms per frame, iterations per frame;
2. the joint-angle path: the learner fed the true joint angles of the same frames (what `primctl learn` does
   with an AMC file);
3. the marker path: MarkerLearner fed the markers (IK, then the same learner), as `primctl learn --virtual-markers`
   and the live engine's marker input do.
Each path prints frames/s and x real time at --rate; the goal of issue 16 is >= 50x real time for the marker
path and <= 0.1 ms per frame for the IK, at 200 Hz, 5 mm noise, 30 % occlusion.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from primctl import data
from primctl.config import Config
from primctl.kinematics.body import Configurations, default_body, motion_configurations
from primctl.kinematics.fitting import CONVERGED, solve_markers
from primctl.kinematics.virtual import Imperfections, virtual_markers
from primctl.mocap import read_amc, read_asf
from primctl.pipeline.learning import LearningRun
from primctl.pipeline.segmentation import ik_channel_names


def resampled(configurations: Configurations, frame_rate: float, rate: float) -> Configurations:
    """The configurations at `rate`, linearly interpolated between the recorded frames."""
    n = len(configurations.joints)
    times = np.arange(int((n - 1) * rate / frame_rate) + 1) * frame_rate / rate
    low = np.minimum(times.astype(int), n - 2)
    w = (times - low)[:, None]

    def blend(values):
        return (1 - w.reshape((-1,) + (1,) * (values.ndim - 1))) * values[low] + \
            w.reshape((-1,) + (1,) * (values.ndim - 1)) * values[low + 1]

    u, _, vt = np.linalg.svd(blend(configurations.base_rotations))
    return Configurations(blend(configurations.base_positions), u @ vt, blend(configurations.joints))


def timed(run) -> tuple[float, object]:
    began = time.perf_counter()
    out = run()
    return time.perf_counter() - began, out


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--recording", default="86_01", help="bundled recording the virtual markers are made of")
    parser.add_argument("--rate", type=float, default=200.0, help="stream rate, Hz")
    parser.add_argument("--noise-mm", type=float, default=5.0, help="Gaussian noise on every marker, mm")
    parser.add_argument("--dropout", type=float, default=0.3, help="share of occluded marker samples, 0-1")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs of each path")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core
    body = default_body()
    motion = read_amc(data.recording(args.recording))
    recorded = motion_configurations(motion, body, read_asf(data.CMU / "86.asf"))
    truth = resampled(recorded, motion.frame_rate, args.rate)
    stream = virtual_markers(body, truth, args.rate,
                             Imperfections(noise_mm=args.noise_mm, dropout=args.dropout, occlusion_frames=12, seed=1))
    positions, joints = stream.positions, np.ascontiguousarray(stream.truth.joints)
    n = len(positions)
    print(f"{args.recording}: {n} frames at {args.rate:g} Hz ({n / args.rate:.1f} s), {positions.shape[1]} virtual "
          f"markers, {args.noise_mm:g} mm noise, {100 * np.mean(~stream.visible):.1f} % occluded; one core, "
          f"best of {args.repeats}")

    ik_time, solved = min((timed(lambda: solve_markers(body, positions)) for _ in range(args.repeats)),
                          key=lambda r: r[0])
    iterations = np.asarray(solved["iterations"])
    error = 1e3 * np.asarray(solved["rms"])[np.asarray(solved["status"]) == CONVERGED]
    print(f"IK alone:          {1e3 * ik_time / n:6.3f} ms/frame  ({n / ik_time:8.0f} frames/s, "
          f"{n / ik_time / args.rate:6.1f}x real time), {iterations.mean():.2f} iterations/frame, marker RMS median "
          f"{np.median(error):.2f} mm   (goal <= 0.1 ms/frame)")

    config = Config()
    names = ik_channel_names(body.joint_names)  # the channels the marker path gives the learner
    joint_time, joint_run = min((timed(lambda: _learn_joints(config, joints, names, args.rate))
                                 for _ in range(args.repeats)), key=lambda r: r[0])
    print(f"joint-angle path:  {1e3 * joint_time / n:6.3f} ms/frame  ({n / joint_time:8.0f} frames/s, "
          f"{n / joint_time / args.rate:6.1f}x real time), {len(joint_run.segments)} segments, "
          f"{len(joint_run.tree.nodes)} tree nodes")
    marker_time, marker_run = min((timed(lambda: _learn_markers(config, body, positions, args.rate))
                                   for _ in range(args.repeats)), key=lambda r: r[0])
    print(f"marker path:       {1e3 * marker_time / n:6.3f} ms/frame  ({n / marker_time:8.0f} frames/s, "
          f"{n / marker_time / args.rate:6.1f}x real time), {len(marker_run.segments)} segments, "
          f"{len(marker_run.tree.nodes)} tree nodes   (goal >= 50x real time)")


def _learn_joints(config: Config, joints: np.ndarray, names: list[str], rate: float) -> LearningRun:
    run = LearningRun(config)
    run.learn_channels(joints, names, rate, "joints")
    return run


def _learn_markers(config: Config, body, positions: np.ndarray, rate: float) -> LearningRun:
    run = LearningRun(config)
    run.learn_markers(body, positions, rate, "markers")
    return run


if __name__ == "__main__":
    main()
