"""Marker IK over a whole recording, and how well it fitted: the figures of `primctl ik` and of the
calibration summary. The IK itself is the core's (_core.MarkerIk)."""

from __future__ import annotations

import numpy as np

from primctl import _core

CONVERGED = int(_core.IkStatus.converged)
TOO_FEW = int(_core.IkStatus.too_few_markers)


def solve_markers(body, positions: np.ndarray, ik: _core.IkSettings | None = None) -> dict:
    """IK of every frame (n, M, 3 metres, NaN occluded) in order, warm-started from the first frame with enough
    markers (placed by a rigid fit, then settled): _core.MarkerIk.solve_sequence's arrays."""
    ik = ik if ik is not None else _core.IkSettings()
    solver = _core.MarkerIk(body.model, ik)
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    state = body.model.neutral()
    visible = np.isfinite(positions).all(axis=2).sum(axis=1)
    enough = np.flatnonzero(visible >= max(3, ik.min_markers))
    if len(enough):
        first = positions[enough[0]]
        solver.initialize(first, state)
        for _ in range(5):
            solver.solve(first, state)
    return solver.solve_sequence(positions, state)


def fit_report(names: list[str], positions: np.ndarray, solved: dict) -> dict:
    """{"frames", "occluded_fraction", "converged_fraction", "marker_error_mm": {"median", "p95"},
    "per_marker_error_mm": {name: median}}: errors over the solved frames (per-frame RMS; per marker, its
    median over the frames it was used in; null for a marker never used)."""
    n = len(positions)
    status = np.asarray(solved["status"])
    used = status != TOO_FEW
    rms = 1e3 * np.asarray(solved["rms"])[used]
    errors = 1e3 * np.asarray(solved["marker_errors"])[used]

    def stat(values, q):
        return round(float(np.percentile(values, q)), 3) if len(values) else None

    per_marker = {}
    for m, name in enumerate(names):
        seen = errors[:, m][np.isfinite(errors[:, m])] if len(errors) else np.zeros(0)
        per_marker[name] = round(float(np.median(seen)), 3) if len(seen) else None
    return {"frames": int(n),
            "occluded_fraction": round(float(np.mean(~np.isfinite(positions).all(axis=2))), 6) if n else 0.0,
            "converged_fraction": round(float(np.mean(status == CONVERGED)), 6) if n else 0.0,
            "marker_error_mm": {"median": stat(rms, 50), "p95": stat(rms, 95)},
            "per_marker_error_mm": per_marker}
