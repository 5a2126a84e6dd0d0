"""Marker IK over a whole recording, and how well it fitted: the figures of `primctl ik` and of the
calibration summary. The IK itself is the core's (_core.MarkerIk)."""

from __future__ import annotations

import numpy as np

from primctl import _core
from primctl.mocap.errors import MocapFormatError, warn_input

CONVERGED = int(_core.IkStatus.converged)
TOO_FEW = int(_core.IkStatus.too_few_markers)
POOR_FIT = int(_core.IkStatus.poor_fit)


def error_stats(errors_mm) -> dict:
    """{"median", "p95"} of marker errors (mm), None for none."""
    errors = np.asarray(errors_mm, dtype=float)
    errors = errors[np.isfinite(errors)]
    if not len(errors):
        return {"median": None, "p95": None}
    return {"median": round(float(np.median(errors)), 3), "p95": round(float(np.percentile(errors, 95)), 3)}


def fit_counts(status, rms) -> dict:
    """How a stream of IK frames fitted (the learn report's "ik" entry): frames, converged_fraction,
    poor_fit_frames (solved with a marker beyond ik.max_marker_error_mm), too_few_marker_frames and the
    per-frame marker error (mm) of the solved frames."""
    status, rms = np.asarray(status), np.asarray(rms)
    n = len(status)
    return {"frames": int(n), "converged_fraction": round(float(np.mean(status == CONVERGED)), 6) if n else 0.0,
            "poor_fit_frames": int(np.sum(status == POOR_FIT)), "too_few_marker_frames": int(np.sum(status == TOO_FEW)),
            "marker_error_mm": error_stats(1e3 * rms[status != TOO_FEW])}


def none_solved(fit: dict) -> bool:
    """Whether a fit_counts result has frames and the IK solved none of them (too few markers in each)."""
    return bool(fit["frames"]) and fit["too_few_marker_frames"] == fit["frames"]


def fit_line(source: str, fit: dict) -> str:
    """How the IK fitted a marker recording (a fit_counts result), as learn and retarget print it."""
    error = fit["marker_error_mm"]
    if none_solved(fit):
        return (f"IK on {source}: no frame solved: each of its {fit['frames']} frames has fewer markers than the IK "
                f"needs (ik.min_markers)")
    return (f"IK on {source}: marker RMS median {error['median']} mm, 95th percentile {error['p95']} mm; "
            f"{100 * fit['converged_fraction']:.1f} % of frames converged, {fit['poor_fit_frames']} poor fits (a "
            f"marker beyond ik.max_marker_error_mm), {fit['too_few_marker_frames']} with too few markers")


# A fit where fewer frames than this share converge (their markers within ik.max_marker_error_mm) is not the
# subject's: its joint angles are the generic body's guess, and what is made of them says so.
CONVERGED_AT_LEAST = 0.5


def fit_warning(source: str, fit: dict) -> str | None:
    """A warning when most frames of a marker recording (a fit_counts result) were not fitted within the IK's
    threshold (the generic body on a real subject: 5 cm off), saying what to do; None otherwise."""
    if none_solved(fit) or not fit["frames"] or fit["converged_fraction"] >= CONVERGED_AT_LEAST:
        return None
    return (f"warning: IK on {source}: only {100 * fit['converged_fraction']:.1f} % of its frames fitted within "
            f"ik.max_marker_error_mm (marker RMS median {fit['marker_error_mm']['median']} mm): the body is not "
            f"this subject's; fit it first (primctl calibrate, on a static trial or the take's first seconds) and "
            f"give it as --subject")


def fit_lines(source: str, fit: dict) -> list[str]:
    """What learn and retarget say of how the IK fitted a marker recording: fit_line, and fit_warning when due."""
    return [line for line in (fit_line(source, fit), fit_warning(source, fit)) if line]


def check_solved(path, solved: dict, ik: _core.IkSettings | None, refused: str, held: str) -> int:
    """The frames of a solve_markers() result the IK could not solve (fewer than ik.min_markers markers):
    MocapFormatError naming `path` when that is every frame (`refused`: what cannot be done then), else a warning
    with their count (`held`: what the output has there). Returns the count."""
    status = np.asarray(solved["status"])
    unsolved, n = int(np.sum(status == TOO_FEW)), len(status)
    needed = (ik or _core.IkSettings()).min_markers
    if n and unsolved == n:
        raise MocapFormatError(path, None, f"no frame has the {needed} markers of the set the IK needs "
                                           f"(ik.min_markers): {refused}")
    if unsolved:
        warn_input(path, None, f"{unsolved} of {n} frames have fewer than {needed} markers and were not solved: "
                               f"{held}")
    return unsolved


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
    """{"frames", "occluded_fraction", "converged_fraction", "poor_fit_frames", "too_few_marker_frames",
    "marker_error_mm": {"median", "p95"}, "per_marker_error_mm": {name: median}}: errors over the solved frames
    (per-frame RMS; per marker, its median over the frames it was used in; null for a marker never used)."""
    n = len(positions)
    status = np.asarray(solved["status"])
    counts = fit_counts(status, solved["rms"])
    errors = 1e3 * np.asarray(solved["marker_errors"])[status != TOO_FEW]
    per_marker = {}
    for m, name in enumerate(names):
        seen = errors[:, m][np.isfinite(errors[:, m])] if len(errors) else np.zeros(0)
        per_marker[name] = round(float(np.median(seen)), 3) if len(seen) else None
    return {"frames": int(n),
            "occluded_fraction": round(float(np.mean(~np.isfinite(positions).all(axis=2))), 6) if n else 0.0,
            "converged_fraction": counts["converged_fraction"], "poor_fit_frames": counts["poor_fit_frames"],
            "too_few_marker_frames": counts["too_few_marker_frames"], "marker_error_mm": counts["marker_error_mm"],
            "per_marker_error_mm": per_marker}


def side_swapped(names: list[str]) -> list[int]:
    """For each marker of a set, the index of its other side's namesake (LASI's RASI, LShoulder's RShoulder: the
    first letter L or R, either case, swapped), itself when the set has none."""
    index = {name: k for k, name in enumerate(names)}
    other = {"L": "R", "R": "L", "l": "r", "r": "l"}
    return [index.get(other.get(name[:1], "") + name[1:], k) for k, name in enumerate(names)]


# A first fit this many times worse than the fit with left and right swapped is the other side's (a file's own fit
# is 2.5-3.6 times better than its swapped one: the bundled captures, generic sets).
MIRRORED_RATIO = 1.5


def mirrored_fit(body, positions: np.ndarray, ik: _core.IkSettings | None = None) -> tuple[float, float] | None:
    """(the fit's RMS, the fit's with every marker's left and right swapped; mm, the median of three frames spread
    over those that show ik.min_markers markers), when the fit of the middle one is beyond ik.max_marker_error_mm
    and the swapped one MIRRORED_RATIO times better: the file's L and R labels are the other side's, or its lab frame
    is mirrored (a left-handed one), and the body is fitted as a mirror image (the CMU take mirrored: 133 mm against
    43). None otherwise, or without such frames."""
    ik = ik if ik is not None else _core.IkSettings()
    visible = np.flatnonzero(np.isfinite(positions).all(axis=2).sum(axis=1) >= max(3, ik.min_markers))
    if not len(visible):
        return None
    frames = [positions[visible[int(round(q * (len(visible) - 1)))]] for q in (0.5, 0.25, 0.75)]
    solver = _core.MarkerIk(body.model, ik)

    def fitted(observed):
        observed = np.ascontiguousarray(observed, dtype=np.float64)
        state = body.model.neutral()
        solver.initialize(observed, state)
        return 1e3 * solver.solve(observed, state).rms

    if not fitted(frames[0]) > ik.max_marker_error_mm:
        return None
    swap = side_swapped(body.marker_names)
    given = float(np.median([fitted(frame) for frame in frames]))
    swapped = float(np.median([fitted(frame[swap]) for frame in frames]))
    return (given, swapped) if MIRRORED_RATIO * swapped < given else None
