"""The checks of the API's arguments, as the command line's argparse types check its options: a Python value of the
wrong kind (a float or a string for a count, True for a number) is a TypeError naming the argument, one out of range
a ValueError naming it and the range. Integers are Python's or numpy's; nothing is truncated or parsed."""

from __future__ import annotations

import math
import numbers

import numpy as np

from primctl.config import STREAM_RATES

MAX_SEED = 2 ** 64 - 1
MAX_NODE = 2 ** 31 - 1  # the core numbers a tree's nodes in int


def _shown(value) -> str:
    text = repr(value.item() if hasattr(value, "item") and getattr(value, "shape", None) == () else value)
    return text if len(text) <= 60 else text[:57] + "..."


def integer(value, name: str, low: int, high: int, high_text: str | None = None) -> int:
    """value as an int in [low, high]: an integer (Python's or numpy's), not a bool, a float or a string."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {_shown(value)}")
    value = int(value)
    if not low <= value <= high:
        raise ValueError(f"{name} = {value} is out of range [{low}, {high_text or high}]")
    return value


def node_id(value, name: str) -> int:
    """A node's id as an int: an integer (Python's or numpy's), not a string, a float or a bool. Whether the tree
    has it is the caller's to say (its message lists the nodes there are); one past what any tree numbers is out
    of range here."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer (a node's id), got {_shown(value)}")
    if not -MAX_NODE <= value <= MAX_NODE:
        raise ValueError(f"{name} = {int(value)} is out of range [1, {MAX_NODE}]")
    return int(value)


def real(value, name: str) -> float:
    """value as a float: a real number (Python's or numpy's), not a bool or a string; nan and inf as they are."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {_shown(value)}")
    return float(value)


def number(value, name: str, positive: bool = False) -> float:
    """value as a finite float >= 0 (> 0 if positive): a real number, not a bool or a string."""
    value = real(value, name)
    if not (math.isfinite(value) and (value > 0 if positive else value >= 0)):
        raise ValueError(f"{name} = {value:g} is not a finite number {'>' if positive else '>='} 0")
    return value


def ranged(value, name: str, allowed) -> float:
    """value as a float within one of the core's setting ranges (_core.setting_ranges()): a real number."""
    value = real(value, name)
    if not allowed.contains(value):
        raise ValueError(f"{name} = {value:g} is out of range {allowed.text}")
    return value


def frame_rate(value, where: str) -> float:
    """A stream's frame rate in Hz, the range of the command line's --frame-rate."""
    if not (isinstance(value, numbers.Real) and not isinstance(value, bool) and float(value) in STREAM_RATES):
        raise ValueError(f"{where}: frame_rate = {_shown(value)} is not a frame rate in "
                         f"[{STREAM_RATES.low:g}, {STREAM_RATES.high:g}] Hz")
    return float(value)


def frames(X, columns: str = "channels", one_column: bool = True) -> np.ndarray:
    """X as a C-ordered float64 array of frames (any numeric array, list of lists, memoryview, DataFrame): a 2-D
    (frames, columns) one, or if one_column 1-D (one column, as ruptures reads a 1-D signal). ValueError naming X
    for what holds no numbers (None, a scalar, strings, ragged rows) or has no columns."""
    try:
        array = None if X is None else np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"X must be a (frames, {columns}) array of numbers: {error}") from None
    if array is None or array.ndim == 0:
        raise ValueError(f"X must be a (frames, {columns}) array of numbers, got {_shown(X)}")
    array = np.ascontiguousarray(array)
    if array.ndim == 1 and one_column:
        array = array[:, None]
    if array.ndim != 2:
        raise ValueError(f"X must be a 2-D array (frames, {columns}), got shape {array.shape}")
    if array.shape[1] == 0:
        raise ValueError(f"X has no {columns}: shape {array.shape}")
    return array


def seed(value, name: str) -> int:
    """A random seed: an integer in [0, 2^64 - 1], the range of the command line's --seed."""
    return integer(value, name, 0, MAX_SEED, "2^64 - 1")
