"""Subject calibration on real captures: marker error and joint angles before and after, in one run.

    .venv/bin/python benchmarks/bench_calibration.py [--cmu-c3d F --cmu-amc F --cmu-asf F] [--pig-static F
        --pig-movement F] [--seconds 10]

CMU (a take with CMU's own skeleton fit of it): the shipped subject-86 model with a CMU 41-marker set is
calibrated on the take's first `--seconds`, then the IK runs over the whole take with the generic and with the
calibrated subject: marker error (per-frame RMS) median / 95th percentile, frames converged, IK time per frame,
and the joint angles against the AMC (aligned by cross-correlating the left knee), per joint group. Plug-in Gait:
calibrated on the static trial, the IK of the movement trial. Defaults: the bundled captures in
python/primctl/data/c3d/ (trimmed: give the full files for the issue's figures). The marker sets are the
stand-ins of tests/py/helpers/lab_markers.py until the lab presets land.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "py" / "helpers"))

from lab_markers import lab_marker_set  # noqa: E402
from primctl import _core, data  # noqa: E402
from primctl.evaluation.joint_angles import angle_differences  # noqa: E402
from primctl.kinematics.body import Body, MODELS  # noqa: E402
from primctl.kinematics.fitting import fit_report, solve_markers  # noqa: E402
from primctl.kinematics.subject import calibrate_body  # noqa: E402
from primctl.mocap import read_amc  # noqa: E402
from primctl.mocap.c3d_file import read_c3d  # noqa: E402

BUNDLED = data.CMU.parent / "c3d"


def generic_body(kind: str) -> Body:
    urdf_path = Path(MODELS) / "cmu86.urdf"
    model = _core.BodyModel.from_urdf_file(str(urdf_path))
    model.set_markers(lab_marker_set(kind))
    return Body(model=model, source=str(urdf_path), urdf=urdf_path.read_text())


def fitted(body: Body, positions: np.ndarray):
    started = time.perf_counter()
    solved = solve_markers(body, positions)
    elapsed = time.perf_counter() - started
    return solved, fit_report(body.marker_names, positions, solved), 1e3 * elapsed / len(positions)


def line(label: str, report: dict, ms: float) -> str:
    e = report["marker_error_mm"]
    return (f"  {label:<11} marker error median {e['median']:6.1f} mm, p95 {e['p95']:6.1f} mm; "
            f"{100 * report['converged_fraction']:5.1f} % converged; IK {ms:.3f} ms/frame")


def cmu(args) -> None:
    body = generic_body("cmu41")
    take = read_c3d(args.cmu_c3d, body.marker_names)
    window = int(round(args.seconds * take.frame_rate))
    started = time.perf_counter()
    calibration = calibrate_body(body, take.positions[:window], _core.CalibrationSettings(), _core.IkSettings())
    seconds = time.perf_counter() - started
    print(f"{take.name}: {len(take)} frames, calibrated on the first {args.seconds:g} s ({window} frames, "
          f"{len(calibration.result.round_median_mm) - 1} rounds, {seconds:.1f} s)")
    amc = read_amc(args.cmu_amc, skeleton=args.cmu_asf)
    for label, subject in (("generic", body), ("calibrated", calibration.body)):
        solved, report, ms = fitted(subject, take.positions)
        print(line(label, report, ms))
        groups, _, lag = angle_differences(amc.channel_names, amc.frames, subject.joint_names,
                                           np.rad2deg(solved["joints"]))
        print("  " + " " * 11 + " joint angles vs the AMC (median |difference|, lag "
              f"{lag} frames): " + ", ".join(f"{g} {v:.1f} deg" for g, v in groups.items()))


def pig(args) -> None:
    body = generic_body("pig")
    static = read_c3d(args.pig_static, body.marker_names)
    movement = read_c3d(args.pig_movement, body.marker_names)
    calibration = calibrate_body(body, static.positions, _core.CalibrationSettings(), _core.IkSettings())
    print(f"{movement.name} ({len(movement)} frames) with the subject calibrated on {static.name} "
          f"({len(static)} frames)")
    for label, subject in (("generic", body), ("calibrated", calibration.body)):
        print(line(label, *fitted(subject, movement.positions)[1:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cmu-c3d", default=BUNDLED / "cmu_135_02.c3d")
    parser.add_argument("--cmu-amc", default=BUNDLED / "cmu_135_02.amc.gz")
    parser.add_argument("--cmu-asf", default=BUNDLED / "cmu_135.asf")
    parser.add_argument("--pig-static", default=BUNDLED / "pig_static.c3d")
    parser.add_argument("--pig-movement", default=BUNDLED / "pig_movement.c3d")
    parser.add_argument("--seconds", type=float, default=10.0, help="CMU: calibrate on the first seconds")
    args = parser.parse_args()
    for path in (args.cmu_c3d, args.cmu_amc, args.cmu_asf, args.pig_static, args.pig_movement):
        if not Path(path).exists():
            sys.exit(f"{path} is missing (the real captures of issue 13; give their paths)")
    cmu(args)
    pig(args)


if __name__ == "__main__":
    main()
