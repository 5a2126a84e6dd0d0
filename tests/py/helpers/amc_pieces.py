"""Short pieces of the bundled CMU recordings, for tests that write their own variants of a real AMC file."""

from __future__ import annotations

import gzip
import re
from pathlib import Path

import numpy as np


def first_frames(amc_gz: Path, frames: int) -> str:
    """The text of an AMC file (gzip) up to its `frames`-th frame: its header and those frames, as in the file."""
    kept, count = [], 0
    for line in gzip.decompress(Path(amc_gz).read_bytes()).decode().splitlines():
        if line.strip().isdigit():
            count += 1
            if count > frames:
                break
        kept.append(line)
    return "\n".join(kept) + "\n"


def every_other_frame(amc_gz: Path, frames: int) -> str:
    """Every second of the first `frames` frames of an AMC file (gzip), numbered again from 1: the same motion
    captured at half the rate."""
    lines = first_frames(amc_gz, frames).splitlines()
    starts = [k for k, line in enumerate(lines) if line.strip().isdigit()] + [len(lines)]
    kept = lines[:starts[0]]
    for number, k in enumerate(range(0, len(starts) - 1, 2), start=1):
        kept += [str(number)] + lines[starts[k] + 1:starts[k + 1]]
    return "\n".join(kept) + "\n"


def asf_in_radians(text: str) -> str:
    """An ASF's text with `angle rad`: its axes and its limits in radians (a root orientation of 0 0 0, as CMU's, is
    the same in both)."""
    def axis(match):
        values = [np.deg2rad(float(v)) for v in match.group(1).split()]
        return "axis " + " ".join(f"{v:.12g}" for v in values) + " " + match.group(2)

    def limit(match):
        low, high = (w if "inf" in w else f"{np.deg2rad(float(w)):.12g}" for w in (match.group(1), match.group(2)))
        return f"({low} {high})"

    text = text.replace("angle deg", "angle rad")
    text = re.sub(r"axis ([-\d.e+ ]+?)\s+(XYZ)", axis, text)
    return re.sub(r"\(([-\d.e+inf]+) ([-\d.e+inf]+)\)", limit, text)
