"""Recordings bundled with primctl (see cmu/README.md for their origin and the CMU acknowledgement)."""

from __future__ import annotations

from pathlib import Path

CMU = Path(__file__).resolve().parent / "cmu"

DEMO_RECORDINGS = ["86_01", "86_09", "13_29", "13_30"]


def recording(name: str) -> Path:
    return CMU / f"{name}.amc.gz"


def label_files() -> list[Path]:
    return [CMU / "86.segments.txt", CMU / "13_29.labels12.txt", CMU / "13_30.labels12.txt"]
