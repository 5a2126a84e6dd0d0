"""The IK's start (MarkerIk.initialize) on the bundled CMU take: a stream started at every 50th frame.

    .venv/bin/python benchmarks/bench_ik_start.py [--every 50] [--gap 50] [--repeat 5]

Three subjects of the take (cmu_135_02): CMU's own skeleton of subject 135 with the cmu41 set, calibrated on the
first 10 s as the README says for one's own model (`model from-asf --markers --marker-set cmu41`, `calibrate
--model --marker-set`); the shipped model calibrated on the same frames (`calibrate`); the shipped model with its
generic cmu41 set, uncalibrated (markers ~4 cm off everywhere). For each: per start frame, the first frame's RMS
marker error as `solve_markers` fits a stream started there (initialize, then 5 solves), the take tracked from
its first frame at that frame, and the reference without initialize's limb tries (ik.max_marker_error_mm so
large that no limb's marker counts as far: otherwise the same solves, so the start as before the tries); the
time of one initialize (median of --repeat) with and without the tries; and, with every marker hidden for --gap
frames before the start frame (the body found again, MarkerIk.track), the frames of the next 100 fitted over 10
mm worse than the tracked take.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from primctl import _core, data
from primctl.kinematics.fitting import solve_markers
from primctl.sources import MarkerOptions, open_source


def primctl(*args) -> None:
    subprocess.run([sys.executable, "-m", "primctl.cli", *map(str, args)], check=True, capture_output=True)


def subjects(folder: Path) -> dict:
    capture = data.capture("cmu_135_02")
    model, markers = folder / "135.urdf", folder / "135.toml"
    primctl("model", "from-asf", data.CAPTURES / "cmu_135.asf", "-o", model, "--markers", markers,
            "--marker-set", "cmu41")
    primctl("calibrate", capture, "--frames", "0:1200", "--model", model, "--marker-set", markers,
            "-o", folder / "own")
    primctl("calibrate", capture, "--frames", "0:1200", "-o", folder / "shipped")
    found = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for label, options in (("CMU's skeleton of 135, calibrated", MarkerOptions(subject=str(folder / "own"))),
                               ("shipped model, calibrated", MarkerOptions(subject=str(folder / "shipped"))),
                               ("shipped model, generic set", MarkerOptions())):
            found[label] = open_source(capture, options)
    return found


def start_rms_mm(body, markers: np.ndarray, ik: _core.IkSettings) -> float:
    return 1e3 * float(solve_markers(body, markers[:5], ik)["rms"][0])


def initialize_ms(body, frame: np.ndarray, ik: _core.IkSettings, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        solver, state = _core.MarkerIk(body.model, ik), body.model.neutral()
        started = time.perf_counter()
        solver.initialize(frame, state)
        times.append(time.perf_counter() - started)
    return 1e3 * float(np.median(times))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--every", type=int, default=50)
    parser.add_argument("--gap", type=int, default=50)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        found = subjects(Path(folder))
    ik, reference = _core.IkSettings(), _core.IkSettings()
    reference.max_marker_error_mm = 1e6
    for label, source in found.items():
        body, markers = source.body, source.markers
        tracked = 1e3 * np.asarray(solve_markers(body, markers, ik)["rms"])
        print(f"{label} ({len(markers)} frames): start frame: the first frame's RMS (mm) started there / without "
              f"the limb tries / the take tracked; initialize ms with / without; frames of the next 100 over 10 mm "
              f"worse than tracked after every marker hid for {args.gap} frames, with / without")
        rows = []
        for start in range(0, len(markers), args.every):
            frame = np.ascontiguousarray(markers[start])
            now, before = start_rms_mm(body, markers[start:], ik), start_rms_mm(body, markers[start:], reference)
            ms_now = initialize_ms(body, frame, ik, args.repeat)
            ms_before = initialize_ms(body, frame, reference, args.repeat)
            off = []
            for settings in (ik, reference):
                if start < args.gap:
                    off.append(0)
                    continue
                hidden = markers.copy()
                hidden[start - args.gap:start] = np.nan
                rms = 1e3 * np.asarray(solve_markers(body, hidden, settings)["rms"])
                after = slice(start, min(start + 100, len(markers)))
                off.append(int(np.sum(rms[after] > tracked[after] + 10)))
            rows.append((now - tracked[start], before - tracked[start], ms_now, ms_before, off))
            print(f"  {start:5d}: {now:6.1f} / {before:6.1f} / {tracked[start]:6.1f} mm; initialize {ms_now:5.2f} / "
                  f"{ms_before:5.2f} ms; after a gap {off[0]:3d} / {off[1]:3d}")
        excess = np.array([r[:2] for r in rows])
        ms = np.array([r[2:4] for r in rows])
        gaps = np.array([r[4] for r in rows])
        print(f"  starts over 10 mm worse than tracked: {int(np.sum(excess[:, 0] > 10))} / "
              f"{int(np.sum(excess[:, 1] > 10))} of {len(rows)} (worst {excess[:, 0].max():.1f} / "
              f"{excess[:, 1].max():.1f} mm); initialize median {np.median(ms[:, 0]):.2f} / {np.median(ms[:, 1]):.2f}"
              f" ms, max {ms[:, 0].max():.2f} / {ms[:, 1].max():.2f} ms; frames off after the gaps {gaps[:, 0].sum()}"
              f" / {gaps[:, 1].sum()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
