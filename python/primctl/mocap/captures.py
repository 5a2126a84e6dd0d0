"""Marker captures by their extension: C3D (c3d_file.py) and TRC (trc_file.py), read into the same marker points."""

from __future__ import annotations

import os

from primctl.mocap.c3d_file import C3dPoints, read_c3d_points
from primctl.mocap.trc_file import read_trc_points

MARKER_CAPTURE_EXTENSIONS = (".c3d", ".trc")


def is_marker_capture(path) -> bool:
    """Whether the file is a marker capture by its name (.c3d, .trc, any case)."""
    return os.fspath(path).lower().endswith(MARKER_CAPTURE_EXTENSIONS)


def is_trc(path) -> bool:
    """Whether a marker capture is a TRC file (by its name, any case), else C3D."""
    return os.fspath(path).lower().endswith(".trc")


def units_field(path) -> str:
    """The header field a capture states its unit in: C3D's POINT:UNITS, TRC's Units."""
    return "Units" if is_trc(path) else "POINT:UNITS"


def read_marker_points(path) -> C3dPoints:
    """The marker points of a C3D or TRC file (by its extension)."""
    return read_trc_points(path) if is_trc(path) else read_c3d_points(path)
