"""Recordings bundled with primctl: CMU joint angles (cmu/README.md: their origin and the CMU acknowledgement)
and real optical marker captures (c3d/README.md: origin, licences, how they were trimmed)."""

from __future__ import annotations

from pathlib import Path

CMU = Path(__file__).resolve().parent / "cmu"
CAPTURES = Path(__file__).resolve().parent / "c3d"

DEMO_RECORDINGS = ["86_01", "86_09", "13_29", "13_30"]
# The real C3D captures: CMU subject 135 (the CMU 41-marker set), a Plug-in Gait static and walking trial.
REAL_CAPTURES = ["cmu_135_02", "pig_static", "pig_movement"]


def recording(name: str) -> Path:
    return CMU / f"{name}.amc.gz"


def capture(name: str) -> Path:
    """A bundled real optical capture (REAL_CAPTURES) by name."""
    return CAPTURES / f"{name}.c3d"


def label_files() -> list[Path]:
    return [CMU / "86.segments.txt", CMU / "13_29.labels12.txt", CMU / "13_30.labels12.txt"]
