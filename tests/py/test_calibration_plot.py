"""benchmarks/bench_calibration.py --plot: the joint angles over a take, CMU's fit against ours, one panel a channel.
A ball joint's Euler angles have two branches for one rotation; CMU's fit of 135_02 takes the other at 24 s, and
the picture draws the AMC's angles on the branch of our fit's, where they are the same rotation."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
from PIL import Image

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_calibration.py"


def _bench():
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        import bench_calibration
    finally:
        sys.path.remove(str(SCRIPT.parent))
    return bench_calibration


@dataclasses.dataclass
class _Amc:
    channel_names: list
    frames: np.ndarray


def test_the_amcs_humerus_in_its_other_branch_is_drawn_on_the_fits(tmp_path):
    bench = _bench()
    channels = sorted({c for c, _ in bench.PLOTTED} | {f"lhumerus.{d}" for d in ("rz", "ry", "rx")})
    n = 240
    t = np.linspace(0, 1, n)
    fit = np.stack([20 + 30 * np.sin(6 * t + k) for k in range(len(channels))], axis=1)  # degrees, one per channel
    reference = fit.copy()
    rz, ry, rx = (channels.index(f"lhumerus.{d}") for d in ("rz", "ry", "rx"))
    later = t > 0.5  # the same rotation in the other branch for the second half, as CMU's fit does
    reference[later, rz] += 180.0
    reference[later, ry] = 180.0 - reference[later, ry]
    reference[later, rx] += 180.0
    names = [c.replace(".", "_") for c in channels]
    out = tmp_path / "angles.png"
    blue = "#4e79a7"
    bench.plot_angles(str(out), _Amc(channels, reference), {"calibrated": ("ours", names, fit, 0, blue)}, 120.0)
    image = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert image.shape[0] > 5 * 100 and image.shape[1] == 1200
    blue_pixels = np.all(np.abs(image - np.array([0x4E, 0x79, 0xA7])) < 30, axis=2)
    rows = np.flatnonzero(blue_pixels[40:, 200:].any(axis=1)) + 40  # (below the legend)
    # The AMC (black) is drawn over the fit: where it is the same rotation no blue is left. Drawn as its raw
    # angles, the humerus' rz panel (the fourth) would show the fit's line apart from the AMC's half a turn away.
    assert rows.size == 0, f"the fit's line shows at rows {rows[:5]}...: the AMC drawn elsewhere"
    # The check can fail: a fit away from the AMC shows.
    bench.plot_angles(str(out), _Amc(channels, reference), {"calibrated": ("ours", names, fit + 20, 0, blue)}, 120.0)
    image = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert np.all(np.abs(image - np.array([0x4E, 0x79, 0xA7])) < 30, axis=2)[40:, 200:].any()
