"""Opens text files that may be gzip-compressed, with CRLF or LF endings."""

from __future__ import annotations

import gzip
import os

from primctl.mocap.errors import MocapFormatError


def read_lines(path: str | os.PathLike) -> list[str]:
    path = os.fspath(path)
    try:
        if path.endswith(".gz"):
            with gzip.open(path, "rb") as handle:
                raw = handle.read()
        else:
            with open(path, "rb") as handle:
                raw = handle.read()
    except OSError as error:
        raise MocapFormatError(path, None, f"cannot read: {error.strerror or error}") from error
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return text.splitlines()
