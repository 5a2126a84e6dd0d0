"""The error raised for malformed motion files: it names the file and the line."""

from __future__ import annotations

import os


class MocapFormatError(ValueError):
    def __init__(self, path: str | os.PathLike, line: int | None, message: str):
        self.path = os.fspath(path)
        self.line = line
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")
