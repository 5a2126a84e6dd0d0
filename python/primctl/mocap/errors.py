"""The error raised for malformed motion files (it names the file and the line), and the warning issued where
a file is read only in part (a truncated recording, a channel with no usable value)."""

from __future__ import annotations

import math
import os
import warnings

import numpy as np

from primctl.printable import shown

# Frame rates a recording may declare (Hz): anything outside is a damaged header, not a capture.
FRAME_RATE_RANGE = (0.1, 100000.0)

# A joint-angle value beyond this (in the file's units) is damage, not motion: angles in degrees, even unwrapped
# over thousands of turns, and root positions in ASF length units, inches, cm or mm of a capture volume stay far
# below it. Such a value, or an infinite one, makes its frame a missing frame (NaN), as the live engine drops a
# frame with |value| > 1e4 or an infinite one as lost; the segmenter's invalid-frame policy takes it from there.
ABSURD_VALUE = 1e6


class MocapFormatError(ValueError):
    def __init__(self, path: str | os.PathLike, line: int | None, message: str):
        self.path = os.fspath(path)
        self.line = line
        self.message = message  # what is wrong, without the file and line
        where = f"{shown(self.path)}:{line}" if line is not None else shown(self.path)
        super().__init__(f"{where}: {shown(message)}")


class InputWarning(UserWarning):
    """A file was usable only in part; the message names it and says what was left out. The command line
    prints these as 'primctl: warning: ...' and goes on."""


def warn_input(path, line: int | None, message: str) -> None:
    where = f"{shown(os.fspath(path))}:{line}" if line is not None else shown(os.fspath(path))
    warnings.warn(InputWarning(f"{where}: {shown(message)}"), stacklevel=3)


def check_frame_rate(path, line: int | None, rate: float, what: str = "frame rate") -> float:
    """The rate as a float, or MocapFormatError when it is not a finite number in FRAME_RATE_RANGE."""
    low, high = FRAME_RATE_RANGE
    try:
        rate = float(rate)
    except (TypeError, ValueError, OverflowError):
        raise MocapFormatError(path, line, f"{what} {rate!r} is not a number") from None
    if not (math.isfinite(rate) and low <= rate <= high):
        raise MocapFormatError(path, line, f"{what} {rate:g} Hz, out of range [{low:g}, {high:g}] Hz")
    return rate


def warn_unusable_channels(path, names, frames) -> None:
    """One warning naming the channels that have no finite value in any frame (frames: (n, channels))."""
    if len(frames) == 0:
        return
    dead = [name for name, ok in zip(names, np.isfinite(frames).any(axis=0)) if not ok]
    if dead:
        listed = ", ".join(dead[:8]) + (f" and {len(dead) - 8} more" if len(dead) > 8 else "")
        warn_input(path, None, f"{len(dead)} channel{'s' if len(dead) > 1 else ''} without a number in any of "
                               f"the {len(frames)} frames: {listed}")


def frames_array(path, names, rows, first_frame_number: int = 0, line_of=None):
    """The (n, channels) float64 frames of a recording from its rows of values, as every text reader builds
    them: a frame holding an infinite value or one beyond ±ABSURD_VALUE becomes a missing frame (all NaN), with
    one warning naming how many, the first one's frame number (the file's numbering, from first_frame_number),
    channel and value, and its line (line_of(row, channel): the line of that value in the file, if known). NaN
    values are kept as they are. Then channels with no number in any frame are warned about (warn_unusable_channels)."""
    frames = np.array(rows, dtype=np.float64).reshape(len(rows), len(names))
    with np.errstate(invalid="ignore"):
        absurd = np.isinf(frames) | (np.abs(frames) > ABSURD_VALUE)
    bad_rows = np.flatnonzero(absurd.any(axis=1))
    if bad_rows.size:
        first = int(bad_rows[0])
        channel = int(np.flatnonzero(absurd[first])[0])
        value = frames[first, channel]
        line = line_of(first, channel) if line_of is not None else None
        count = bad_rows.size
        frames[bad_rows] = np.nan
        warn_input(path, line, f"{count} frame{'s' if count > 1 else ''} with a value that is infinite or beyond "
                               f"±{ABSURD_VALUE:g} taken as missing (as a lost frame): the first is frame "
                               f"{first_frame_number + first}, channel {names[channel]} ({value:g})")
    warn_unusable_channels(path, names, frames)
    return frames
