"""Reading TOML files with errors that name the file."""

from __future__ import annotations

import math
import os
import tomllib

from primctl.printable import shown

# Larger settings, marker-set or label-map files are not what these readers are for.
MAX_TOML_BYTES = 16 * 1024 * 1024


def is_integer(value) -> bool:
    """A TOML (or JSON) integer: an int that is not a boolean (Python's True is an int)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_finite_number(value) -> bool:
    """A TOML (or JSON) integer or float, not a boolean, that is a finite float: their integers have no bound in
    Python, and one past float64's range (400 digits) is no number any check or the core can use."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int past float64's range
        return False


def read_toml(path, error: type[Exception]) -> dict:
    """The parsed file; an unreadable or invalid file raises `error` with the path and the reason."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as handle:
            raw = handle.read(MAX_TOML_BYTES + 1)
    except OSError as failure:
        raise error(f"{shown(path)}: cannot read ({failure.strerror or failure})") from failure
    if len(raw) > MAX_TOML_BYTES:
        raise error(f"{shown(path)}: larger than {MAX_TOML_BYTES // 1024 ** 2} MiB; not a settings file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as failure:
        raise error(f"{shown(path)}: not valid TOML (not UTF-8 text: byte 0x{raw[failure.start]:02x} at offset "
                    f"{failure.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as failure:
        raise error(f"{shown(path)}: not valid TOML ({shown(str(failure))})") from None
    except RecursionError:
        raise error(f"{shown(path)}: not valid TOML (nested too deeply)") from None
