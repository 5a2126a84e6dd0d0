"""IK speed and accuracy on a real recording, and KDL's tree IK in the same run.

    .venv/bin/python benchmarks/bench_ik.py [--recording 86_01] [--noise-mm 0] [--dropout 0] [--frames N]
                                            [--calibrated] [--no-kdl] [--profile]

Turns the recording into virtual markers of the shipped body model (34 markers, 48 joints + floating base),
writes them with the true configurations for the C++ benchmark `bench_ik`, runs it on one core and prints its
figures (time per frame, iterations, marker RMS; KDL's TreeIkSolverPos_NR_JL on endpoint frames as reference).
With --calibrated the markers are those of a subject unlike the model (every marker 1-3 cm from the shipped
set's place, thighs 7 % longer) and the IK runs on that subject as `primctl calibrate` fits it from the first
10 s: the time per frame of a calibrated subject. --no-kdl leaves out KDL's (slow) reference; --profile runs the
IK under `perf record` and prints where its time goes (perf report, functions above 1 %), KDL left out.
PRIMCTL_BENCH_IK=path runs another bench_ik binary on the same data (an older build: before/after, same load).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

from primctl import _core, data
from primctl.kinematics.body import MODELS, default_body, motion_configurations
from primctl.kinematics.subject import calibrate_body

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests", "py", "helpers"))
from subjects import unlike_subject  # noqa: E402
from primctl.kinematics.virtual import Imperfections, virtual_markers
from primctl.mocap import read_amc, read_asf

HERE = os.path.dirname(os.path.abspath(__file__))
# PRIMCTL_BENCH_IK=path runs another bench_ik (e.g. an older build, for a before/after comparison).
BUILD = os.environ.get("PRIMCTL_BENCH_IK") or os.path.join(os.path.dirname(HERE), "build", "editable", "benchmarks",
                                                           "bench_ik")


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--recording", default="86_01", help="bundled recording the virtual markers are made of")
    parser.add_argument("--noise-mm", type=float, default=0.0, help="Gaussian noise on every marker, mm")
    parser.add_argument("--dropout", type=float, default=0.0, help="share of occluded marker samples, 0-1")
    parser.add_argument("--frames", type=int, default=0, help="first N frames only")
    parser.add_argument("--calibrated", action="store_true", help="a subject unlike the model, calibrated first")
    parser.add_argument("--no-kdl", action="store_true", help="leave out KDL's tree IK (minutes at 5 mm noise)")
    parser.add_argument("--profile", action="store_true", help="perf profile of the IK (needs perf)")
    args = parser.parse_args()
    if not os.path.exists(BUILD):
        sys.exit(f"{BUILD} is missing: run bash scripts/build.sh first")
    body = default_body()
    motion = read_amc(data.recording(args.recording))
    subject = unlike_subject(body) if args.calibrated else body
    truth = motion_configurations(motion, subject, read_asf(data.CMU / "86.asf"))
    stream = virtual_markers(subject, truth, motion.frame_rate,
                             Imperfections(noise_mm=args.noise_mm, dropout=args.dropout, occlusion_frames=12, seed=1))
    urdf_path = os.path.join(MODELS, "cmu86.urdf")
    if args.calibrated:
        window = int(10 * motion.frame_rate)
        calibration = calibrate_body(body, stream.positions[:window], _core.CalibrationSettings(), _core.IkSettings())
        body = calibration.body
        print(f"calibrated on the first 10 s: marker error median "
              f"{np.nanmedian(calibration.result.frame_error_before_mm):.1f} -> "
              f"{np.nanmedian(calibration.result.frame_error_after_mm):.2f} mm")
    n = args.frames or len(motion)
    c = stream.truth
    with tempfile.TemporaryDirectory() as folder:
        marker_path, frames_path = os.path.join(folder, "markers.txt"), os.path.join(folder, "frames.bin")
        if args.calibrated:
            urdf_path = os.path.join(folder, "subject.urdf")
            with open(urdf_path, "w") as handle:
                handle.write(body.urdf)
        with open(marker_path, "w") as handle:
            for m in body.model.markers:
                offset = ", ".join(repr(float(v)) for v in m.offset).replace(",", "")
                handle.write(f"{m.name} {m.link} {offset} {float(m.weight)!r}\n")
        with open(frames_path, "wb") as handle:
            handle.write(np.array([n, len(body.marker_names), len(body.joint_names)], dtype="<i8").tobytes())
            for i in range(n):
                handle.write(np.ascontiguousarray(stream.positions[i].T, dtype="<f8").tobytes(order="F"))
                handle.write(np.concatenate([c.base_positions[i], c.base_rotations[i].ravel()]).astype("<f8").tobytes())
                handle.write(c.joints[i].astype("<f8").tobytes())
        print(f"{args.recording}: {n} frames at {motion.frame_rate:g} fps, virtual markers with {args.noise_mm:g} mm "
              f"noise, {100 * args.dropout:g} % occlusion", flush=True)
        command = ["taskset", "-c", "0", BUILD, urdf_path, marker_path, frames_path]
        if args.no_kdl or args.profile:
            command.append("--no-kdl")
        if not args.profile:
            subprocess.run(command, check=True)
            return
        profile = os.path.join(folder, "perf.data")
        subprocess.run(["perf", "record", "-q", "-F", "5000", "-o", profile, "--"] + command, check=True)
        report = subprocess.run(["perf", "report", "-i", profile, "--no-children", "--percent-limit", "1", "--stdio",
                                 "--sort", "symbol"], check=True, capture_output=True, text=True).stdout
        print("\n".join(line.rstrip() for line in report.splitlines() if line.strip() and not line.startswith("#")))


if __name__ == "__main__":
    main()
