"""Reading TOML files with errors that name the file."""

from __future__ import annotations

import os
import tomllib


def read_toml(path, error: type[Exception]) -> dict:
    """The parsed file; an unreadable or invalid file raises `error` with the path and the reason."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except OSError as failure:
        raise error(f"{path}: cannot read ({failure.strerror or failure})") from failure
    except tomllib.TOMLDecodeError as failure:
        raise error(f"{path}: not valid TOML ({failure})") from failure
