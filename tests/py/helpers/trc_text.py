"""TRC files as Motion Analysis's and OpenSim's writers make them (tab-separated, gaps as empty fields), for the
tests of primctl's TRC reader (python/primctl/mocap/trc_file.py)."""

import os

import numpy as np

from primctl.mocap.c3d_file import UNIT_SCALE


def write_trc(path, names: list[str], positions_m: np.ndarray, frame_rate: float, units: str = "mm") -> None:
    """Markers (n, M, 3 metres, NaN = a gap, written as empty fields) as a TRC file in `units`."""
    scale = 1.0 / UNIT_SCALE[units]
    n, count = positions_m.shape[:2]
    head = [f"PathFileType\t4\t(X/Y/Z)\t{os.path.basename(os.fspath(path))}",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
            f"{frame_rate:.2f}\t{frame_rate:.2f}\t{n}\t{count}\t{units}\t{frame_rate:.2f}\t1\t{n}",
            "Frame#\tTime\t" + "\t".join(f"{name}\t\t" for name in names),
            "\t\t" + "\t".join(f"X{k + 1}\tY{k + 1}\tZ{k + 1}" for k in range(count)), ""]
    body = []
    for f in range(n):
        values = ["" if not np.isfinite(v) else f"{v * scale:.5f}" for v in positions_m[f].ravel()]
        body.append(f"{f + 1}\t{f / frame_rate:.5f}\t" + "\t".join(values))
    with open(path, "w", encoding="utf-8") as handle:
        handle.write("\n".join(head + body) + "\n")
