"""The lab's frame and the model's: which lab axis points up, and the rotation that takes lab positions into the
model's frame (Y up, as CMU's ASF/AMC world), so that bodies stand upright whatever the lab's convention.

Most optical systems (Vicon, Qualisys) record Z up; a C3D file says which axis its software draws upwards in
POINT:Y_SCREEN. Where the file says nothing, the markers tell: the core's rigid fit of the body model's zero pose
to a few frames (MarkerIk.rigid_fit, Kabsch over every marker seen) turns the model's up axis into the lab's.
"""

from __future__ import annotations

import warnings

import numpy as np

from primctl import _core
from primctl.mocap.c3d_file import AXES, axis_name
from primctl.mocap.errors import warn_input

# The extent of a person's markers (metres: a child's lower body to a tall adult's raised arms) is far inside
# these; a median span beyond them is positions in another unit than said (metres under "mm", a stream in mm,
# millimetres under "cm": a standing body 17 m across, a lower body 10 m; a skeleton is held to 5 m too, asf.py).
BODY_SPAN_RANGE_M = (0.2, 5.0)
MILLIMETRES_SPAN_M = 200.0  # beyond: a body's millimetres (a lower body's 1000 m) more likely than ten times it


def marker_span(positions: np.ndarray) -> float | None:
    """How far a body's markers (n, M, 3, NaN hidden) span, metres: the median over up to 300 of the frames that
    show 6 of them (a head's four span 20 cm) of the largest extent along an axis; None without such a frame."""
    seen = np.isfinite(positions).all(axis=2)
    frames = np.flatnonzero(seen.sum(axis=1) >= 6)
    if frames.size == 0:
        return None
    picked = positions[frames[np.linspace(0, frames.size - 1, min(300, frames.size)).round().astype(int)]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(np.median(np.max(np.nanmax(picked, axis=1) - np.nanmin(picked, axis=1), axis=1)))


def shown_span(span: float) -> str:
    return f"{1e3 * span:.1f} mm" if span < 1 else f"{span:.1f} m"


# What the setting takes: "auto" (the file's word, else the markers'), or an axis ("z" for "+z").
UP_AXIS_CHOICES = ("auto", "x", "y", "z", "-x", "-y", "-z")
USUAL_UP_AXIS = "+z"  # the usual lab convention, where neither the file nor the markers tell

# Lab -> model for each up axis: the cyclic permutation of the axes that takes it to +Y (for Z up, CMU's own
# mapping of its Vicon captures to its AMC world: model (x, y, z) = lab (y, z, x)), then a half turn about
# the model's X for a negative axis.
_CYCLIC = {"x": [[0, 0, 1], [1, 0, 0], [0, 1, 0]], "y": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
           "z": [[0, 1, 0], [0, 0, 1], [1, 0, 0]]}


def normalized_up_axis(text: str) -> str:
    """'z', 'Z', '+z' -> '+z'; ValueError naming the choices otherwise."""
    axis = axis_name(text)
    if axis is None:
        raise ValueError(f"up axis '{text}' is not one of {', '.join(AXES)}")
    return axis


def lab_to_model(up_axis: str) -> np.ndarray:
    """The rotation (3, 3) taking lab coordinates whose up axis is `up_axis` into the model's (Y up)."""
    axis = normalized_up_axis(up_axis)
    rotation = np.array(_CYCLIC[axis[1]], dtype=float)
    if axis[0] == "-":
        rotation = np.diag([1.0, -1.0, -1.0]) @ rotation
    return rotation


def to_model_frame(positions: np.ndarray, up_axis: str) -> np.ndarray:
    """Lab positions (..., 3) in the model's frame."""
    return np.asarray(positions, float) @ lab_to_model(up_axis).T


def _up_votes(model, positions: np.ndarray, samples: int, min_markers: int) -> list[str]:
    """The lab axis the body's up points along in each of `samples` frames spread over the take that show
    `min_markers` markers: the rigid fit of the model's zero pose (the whole body's extent, not the pelvis alone:
    the IK's start, MarkerIk.initialize, tilted a pelvis that only LASI and RASI pin about the line between them and
    bent the hips to reach the legs, and a lower-body file was found lying)."""
    visible = np.isfinite(positions).all(axis=2).sum(axis=1) >= min_markers
    frames = np.flatnonzero(visible)
    if frames.size == 0:
        return []
    picked = frames[np.linspace(0, frames.size - 1, min(samples, frames.size)).round().astype(int)]
    ik = _core.MarkerIk(model)
    votes = []
    for index in picked:
        state = model.neutral()
        if ik.rigid_fit(np.ascontiguousarray(positions[index], dtype=np.float64), state):
            up = np.asarray(state.base_rotation)[:, 1]  # the model's up (its Y) in the lab
            k = int(np.argmax(np.abs(up)))
            votes.append(("+" if up[k] > 0 else "-") + "xyz"[k])
    return votes


def _majority(votes: list[str]) -> tuple[str | None, int]:
    if not votes:
        return None, 0
    axes, counts = np.unique(votes, return_counts=True)
    return str(axes[np.argmax(counts)]), int(counts.max())


# The frames the markers' up axis is voted on, and the markers each must show.
UP_SAMPLES, UP_MIN_MARKERS = 9, 6


def estimate_up_axis(model, positions: np.ndarray, samples: int = UP_SAMPLES,
                     min_markers: int = UP_MIN_MARKERS) -> str | None:
    """The lab axis the body's up points along, from the rigid fit of the model to `samples` frames spread over
    the take (positions (n, M, 3) in the model's marker order, NaN occluded); the axis most frames agree on,
    None when too few frames show `min_markers` markers."""
    return _majority(_up_votes(model, positions, samples, min_markers))[0]


class StreamUpAxis:
    """What a live marker stream's first frames show of the lab's up axis, against what the engine is told (the
    setting; "auto": the stream taken in the model's frame, Y up): `frame()` takes frames (positions (M, 3) in the
    model's marker order, NaN hidden) until FRAMES of them show `min_markers`, then returns a warning when the
    body's up (estimate_up_axis, on those frames as the engine turns them) is not the model's, else None."""

    FRAMES = 30

    def __init__(self, model, setting: str = "auto", min_markers: int = UP_MIN_MARKERS):
        self.model, self.setting, self.min_markers = model, setting, min_markers
        self.rows: list[np.ndarray] = []
        self.done = False

    def frame(self, positions: np.ndarray) -> str | None:
        if self.done or int(np.isfinite(positions).all(axis=1).sum()) < self.min_markers:
            return None
        self.rows.append(np.asarray(positions, dtype=float))
        if len(self.rows) < self.FRAMES:
            return None
        self.done = True
        frames = np.stack(self.rows)
        span = marker_span(frames)
        low, high = BODY_SPAN_RANGE_M
        if span is not None and not low <= span <= high:  # (no up axis to tell from them either)
            unit = ("these look like positions in millimetres (a Vicon or NatNet SDK's unit): the bridge divides "
                    "them by 1000" if span > MILLIMETRES_SPAN_M else "these are not in metres")
            return (f"the markers span {shown_span(span)} (the median over the first {self.FRAMES} frames), a "
                    f"person's 1 to 2.5 m: marker_frame_t positions are metres, and {unit}; no fit of a body to "
                    f"them means anything")
        if self.setting != "auto":
            frames = to_model_frame(frames, self.setting)
        found = estimate_up_axis(self.model, frames, min_markers=self.min_markers)
        if found is None or found == "+y":
            return None
        if self.setting == "auto":  # (the frames as streamed: the axis found is the lab's up)
            return (f"the markers show the lab's up axis as {found}: the body lies on its side in the model's frame "
                    f"(Y up), which the IK, the pictures and a robot's floor take them in; start again with "
                    f"--up-axis {found.lstrip('+')}")
        return (f"turned by --up-axis {self.setting}, the markers still show the body's up along {found} of the "
                f"model's frame (Y up): is the lab's up axis another?")


def _say_contradicted(axis: str, model, positions: np.ndarray, where, message) -> None:
    """Warns (naming `where`) when most of the frames the markers are fitted to show the body standing along another
    axis than `axis`: message(shown, count, frames voting) says it."""
    votes = _up_votes(model, positions, UP_SAMPLES, UP_MIN_MARKERS)
    shown, count = _majority(votes)
    if shown is not None and shown != axis and 2 * count > len(votes):
        warn_input(where, None, message(shown, count, len(votes)))


def resolve_up_axis(setting: str, stated: str | None, model, positions: np.ndarray, path=None) -> tuple[str, str]:
    """(the lab's up axis, where it comes from): the setting unless it is "auto", else what the file states,
    else what the markers show (estimate_up_axis), else the usual lab convention. A given or stated axis that most
    of the frames the markers are fitted to contradict is kept, with a warning naming the file (`path`): a Y_SCREEN
    left as another lab's convention lays the body down without changing any figure of the fit (a trial of a
    lying subject gives the same warning, rightly ignored)."""
    if setting != "auto":
        given = normalized_up_axis(setting)
        _say_contradicted(given, model, positions, path or "the capture",
                          lambda shown, count, votes: f"--up-axis {setting} turns the body to lie: its markers show "
                          f"it standing along {shown} in {count} of the {votes} frames fitted; {given} is used, as "
                          f"asked; if the lab's up is another, give --up-axis {shown.lstrip('+')}")
        return given, "--up-axis"
    if stated is not None:
        stated = normalized_up_axis(stated)
        _say_contradicted(stated, model, positions, path or "C3D file",
                          lambda shown, count, votes: f"POINT:Y_SCREEN says the lab's up axis is {stated}, but its "
                          f"markers show the body standing along {shown} in {count} of the {votes} frames fitted: "
                          f"{stated} is used, as the file says; if the file is wrong, give --up-axis "
                          f"{shown.lstrip('+')}")
        return stated, "POINT:Y_SCREEN"
    found = estimate_up_axis(model, positions)
    if found is not None:
        return found, "the markers"
    return USUAL_UP_AXIS, "the usual lab convention"
