"""TRC marker files (Track Row Column: Motion Analysis's text format, the one OpenSim and OpenCap read and write),
read into the same marker points as a C3D file (c3d_file.C3dPoints), so that every command that takes a C3D
capture takes a TRC one.

    PathFileType  4  (X/Y/Z)  walk.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    100.00    100.00      300        41          mm     100.00        1                   300
    Frame#  Time  LASI        RASI        ...
                  X1  Y1  Z1  X2  Y2  Z2  ...
    (a blank line, by most writers)
    1       0.000 123.4 ...

Fields are separated by tabs (by white space in a file without tabs). A gap is an empty field or NaN (-nan too); a
marker with all three coordinates 0 is a gap too, as in C3D. A last line cut short (the export stopped mid-write) is
left out, with a warning. TRC states no up axis: it is found from the markers
(`--up-axis auto`), as for a C3D file that does not say.
"""

from __future__ import annotations

import math
import os

import numpy as np

from primctl.mocap.c3d_file import BEYOND, MAX_COORDINATE_M, UNIT_SCALE, C3dPoints, marker_names
from primctl.mocap.errors import MocapFormatError, check_frame_rate, warn_input
from primctl.mocap.textfile import read_lines_ended

# The header's lines (1-based): the file type, the names of the values, the values, the markers, the axes.
_KEYS_LINE, _VALUES_LINE, _NAMES_LINE, _AXES_LINE = 2, 3, 4, 5


def _fields(line: str) -> list[str]:
    return [f.strip() for f in line.rstrip("\r\n").split("\t")] if "\t" in line else line.split()


def _number(path: str, line: int, text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise MocapFormatError(path, line, f"{what} is not a number: {text!r}") from None
    if not math.isfinite(value):
        raise MocapFormatError(path, line, f"{what} is not a finite number: {text!r}")
    return value


def _time(text: str) -> float:
    """A row's Time field, NaN when it is empty or no number (the Time column is only checked, never used)."""
    try:
        return float(text)
    except ValueError:
        return math.nan


# A Time column whose rate is farther than this share from the header's says the header (or the column) is wrong.
RATE_TOLERANCE = 0.05


def _check_times(path: str, frame_numbers: list[float], times: list[float], lines: list[int], rate: float,
                 rate_key: str) -> None:
    """A warning naming the file when its Time column runs at another rate than its header's DataRate (the frames'
    rate, which every segment's time scale is taken from): the time from its first to its last timed row over their
    frame numbers (printed times' rounding, 0.008 0.017 ..., averages out)."""
    timed = [k for k, time in enumerate(times) if math.isfinite(time)]
    if len(timed) < 2:
        return
    first, last = timed[0], timed[-1]
    frames, seconds = frame_numbers[last] - frame_numbers[first], times[last] - times[first]
    if frames <= 0 or seconds <= 0:
        return
    column = frames / seconds
    if abs(column - rate) > RATE_TOLERANCE * rate:
        warn_input(path, lines[first], f"its Time column runs {seconds:g} s from frame {frame_numbers[first]:g} to "
                                       f"{frame_numbers[last]:g}, {column:.4g} Hz, where {rate_key} says {rate:g} Hz: "
                                       f"the frames are read at {rate:g} Hz (the segments' time scale); if the Time "
                                       f"column is right, the header is not")


def read_trc_points(path) -> C3dPoints:
    """The marker points of a TRC file (every frame), or MocapFormatError naming the file, the line and what is
    wrong."""
    path = os.fspath(path)
    lines, ended = read_lines_ended(path)
    if not lines or not lines[0].startswith("PathFileType"):
        raise MocapFormatError(path, 1, "a TRC file starts with PathFileType (the header of Motion Analysis's and "
                                        "OpenSim's marker files)")
    if len(lines) < _AXES_LINE:
        raise MocapFormatError(path, len(lines), f"the header ends after {len(lines)} lines: a TRC file has five "
                                                 f"(file type, the names of its values, their values, the marker "
                                                 f"names, X1 Y1 Z1 ...)")
    keys, values = _fields(lines[_KEYS_LINE - 1]), _fields(lines[_VALUES_LINE - 1])
    header = dict(zip(keys, values))
    names = [key for key in keys if key]
    for key in ("NumMarkers", "Units", "DataRate" if "DataRate" in names else "CameraRate"):
        if key in names and key not in header:
            raise MocapFormatError(path, _VALUES_LINE, f"no value for {key}: {len([v for v in values if v])} values "
                                                       f"for the {len(names)} names of line {_KEYS_LINE}")
    for key in ("NumMarkers", "Units"):
        if key not in header:
            raise MocapFormatError(path, _KEYS_LINE, f"no {key} in the header's names ({' '.join(keys)})")
    rate_key = "DataRate" if "DataRate" in header else "CameraRate"
    if rate_key not in header:
        raise MocapFormatError(path, _KEYS_LINE, f"no DataRate (nor CameraRate) in the header's names "
                                                 f"({' '.join(keys)})")
    rate = check_frame_rate(path, _VALUES_LINE, _number(path, _VALUES_LINE, header[rate_key], rate_key), rate_key)
    count = _number(path, _VALUES_LINE, header["NumMarkers"], "NumMarkers")
    if count < 1 or count != int(count):
        raise MocapFormatError(path, _VALUES_LINE, f"NumMarkers is {header['NumMarkers']}: a whole number of "
                                                   f"markers, at least 1")
    count = int(count)
    unit = header["Units"].strip().lower()
    if unit not in UNIT_SCALE:
        raise MocapFormatError(path, _VALUES_LINE, f"Units is '{header['Units']}', expected one of "
                                                   f"{sorted(UNIT_SCALE)}")
    announced = header.get("NumFrames")
    labels = [f for f in _fields(lines[_NAMES_LINE - 1])[2:] if f]
    if len(labels) != count:
        raise MocapFormatError(path, _NAMES_LINE, f"names {len(labels)} markers, the header's NumMarkers "
                                                  f"{count}")
    if len(set(labels)) != len(labels):
        twice = sorted({label for label in labels if labels.count(label) > 1})
        raise MocapFormatError(path, _NAMES_LINE, f"names a marker twice: {', '.join(twice)}")
    width = 2 + 3 * count
    rows, frame_numbers, frame_lines, times = [], [], [], []
    # The frames follow the axes line (X1 Y1 Z1 ...), which some writers leave out: a fifth line that starts with
    # a frame number is the first frame.
    first = (_fields(lines[_AXES_LINE - 1]) or [""])[0]
    try:
        float(first)
        start = _AXES_LINE
    except ValueError:
        start = _AXES_LINE + 1
    last = max((k for k, line in enumerate(lines, start=1) if line.strip()), default=0)
    truncated = None  # what cut the file's last line short
    for number, line in enumerate(lines[start - 1:], start=start):
        if not line.strip():
            continue
        fields = _fields(line)
        while len(fields) > width and not fields[-1]:
            fields.pop()  # a trailing tab
        if len(fields) > width:
            raise MocapFormatError(path, number, f"{len(fields)} fields, a frame of {count} markers has {width} "
                                                 f"(Frame#, Time, X Y Z of each)")
        try:
            if len(fields) < 2:
                raise MocapFormatError(path, number, f"{len(fields)} field, a frame of {count} markers has {width} "
                                                     f"(Frame#, Time, X Y Z of each)")
            if number == last and rows and not ended and len(fields) < width:  # (a whole row without its line break)
                truncated = f"its last line has {len(fields)} of {width} fields and no line break"
                break
            frame_number = _number(path, number, fields[0], "Frame#")
            row = np.full(3 * count, np.nan)
            for k, text in enumerate(fields[2:]):
                if text and text.lower().lstrip("+-") != "nan":  # (C prints the NaN of 0.0 / 0.0 as -nan)
                    row[k] = _number(path, number, text, f"{'XYZ'[k % 3]} of {labels[k // 3]}")
        except MocapFormatError as error:
            if number != last or not rows:
                raise
            truncated = f"its last line is cut short ({error.message})"
            break
        frame_numbers.append(frame_number)
        frame_lines.append(number)
        times.append(_time(fields[1]))
        rows.append(row)  # a row cut short (a writer leaving a gap's fields off at the end): gaps
    if not rows:
        raise MocapFormatError(path, len(lines), "no frames after the header")
    if truncated is not None:
        warn_input(path, last, f"cut mid-frame: {truncated}; read the {len(rows)} whole frames before it"
                   + (f" (NumFrames says {announced})" if announced is not None else ""))
        announced = None  # (said)
    if announced is not None:
        try:
            expected = float(announced)  # (only for the warning below: a NumFrames that is no count says nothing)
        except ValueError:
            expected = None
        if expected is not None and math.isfinite(expected) and len(rows) < expected:
            expected = int(expected)
            warn_input(path, None, f"cut short: the header announces {expected} frames, the file holds {len(rows)}; "
                                   f"read those {len(rows)}")
        elif expected is not None and math.isfinite(expected) and len(rows) > expected:
            # (a header copied from another take, or rows appended: every whole row is read, and the count said)
            warn_input(path, _VALUES_LINE, f"NumFrames says {announced}, the file holds {len(rows)} frames (lines "
                                           f"{frame_lines[0]} to {frame_lines[-1]}); read all {len(rows)}")
    steps = np.diff(frame_numbers)
    jumps = np.flatnonzero(steps != 1)
    if len(jumps):  # rows left out of an export: what follows comes early
        k = int(jumps[0])
        missing = int(np.sum(steps[steps > 1] - 1))
        plural = "s" if len(jumps) > 1 else ""
        warn_input(path, frame_lines[k + 1], f"frame numbers jump from {frame_numbers[k]:g} to "
                                             f"{frame_numbers[k + 1]:g} ({len(jumps)} jump{plural}, {missing} frames "
                                             f"missing); the {len(rows)} frames are read as consecutive")
    _check_times(path, frame_numbers, times, frame_lines, rate, rate_key)
    positions = np.stack(rows).reshape(len(rows), count, 3) * UNIT_SCALE[unit]
    empty = np.isnan(positions).any(axis=2)
    zero = ~empty & np.all(positions == 0.0, axis=2)
    with np.errstate(invalid="ignore"):
        wild = ~empty & ~zero & ~np.all(np.abs(positions) <= MAX_COORDINATE_M, axis=2)
    positions[empty | zero | wild] = np.nan
    names, prefix = marker_names(labels)
    return C3dPoints(path=path, labels=labels, names=names, positions=positions, frame_rate=rate, prefix=prefix,
                     extra=[], up_axis=None,
                     gaps={"empty field": empty.sum(axis=0), "zero position": zero.sum(axis=0),
                           BEYOND: wild.sum(axis=0)},
                     units=[unit] * count, first_frame=int(frame_numbers[0]))

