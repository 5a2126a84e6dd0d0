"""Opens text files that may be gzip-compressed, with CRLF or LF endings."""

from __future__ import annotations

import contextlib
import gzip
import os
import zlib

from primctl.mocap.errors import MocapFormatError
from primctl.printable import shown

# A text recording larger than this (after decompression) is refused rather than read into memory.
MAX_TEXT_BYTES = 2 * 1024 ** 3


@contextlib.contextmanager
def _read_errors(path: str):
    """Reading the file: its gzip and I/O errors as MocapFormatError naming it."""
    try:
        yield
    except gzip.BadGzipFile as error:
        raise MocapFormatError(path, None, f"not a gzip file ({error})") from None
    except EOFError:
        raise MocapFormatError(path, None, "the gzip stream is cut short (the file is truncated)") from None
    except zlib.error as error:
        raise MocapFormatError(path, None, f"damaged gzip data ({error})") from None
    except OSError as error:
        raise MocapFormatError(path, None, f"cannot read: {error.strerror or error}") from error


def _read_gzip(path: str) -> bytes:
    with gzip.open(path, "rb") as handle:
        raw = handle.read(MAX_TEXT_BYTES + 1)
    return raw


def read_lines(path: str | os.PathLike) -> list[str]:
    """The file's lines, a leading UTF-8 byte order mark left out. Bytes that are not UTF-8 are kept as surrogate
    escapes (errors show them as \\xNN; names made of them are refused by the readers, see checked_name)."""
    return read_lines_ended(path)[0]


def read_lines_ended(path: str | os.PathLike) -> tuple[list[str], bool]:
    """read_lines, and whether the file's text ends with a line break (or is empty): a file cut while it was
    written ends inside its last line."""
    path = os.fspath(path)
    with _read_errors(path):
        if path.endswith(".gz"):
            raw = _read_gzip(path)
        else:
            with open(path, "rb") as handle:
                raw = handle.read(MAX_TEXT_BYTES + 1)
    if len(raw) > MAX_TEXT_BYTES:
        raise MocapFormatError(path, None, f"larger than {MAX_TEXT_BYTES // 1024 ** 3} GiB of text")
    if raw.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte order mark (Windows editors, "utf-8-sig" writers)
        raw = raw[3:]
    return raw.decode("utf-8", "surrogateescape").splitlines(), not raw or raw.endswith((b"\n", b"\r"))


def iter_lines(path: str | os.PathLike):
    """The file's lines one at a time, as read_lines gives them (the same text, a leading UTF-8 byte order mark
    left out, the same errors), holding one line of the file at a time: a line is read up to its LF, then split
    as str.splitlines splits (CR and the other line breaks inside it)."""
    path = os.fspath(path)
    try:
        handle = gzip.open(path, "rb") if path.endswith(".gz") else open(path, "rb")
    except OSError as error:
        raise MocapFormatError(path, None, f"cannot read: {error.strerror or error}") from error
    with handle:
        total, first = 0, True
        while True:
            with _read_errors(path):
                raw = handle.readline(MAX_TEXT_BYTES + 1 - total)
            if not raw:
                return
            total += len(raw)
            if total > MAX_TEXT_BYTES:
                raise MocapFormatError(path, None, f"larger than {MAX_TEXT_BYTES // 1024 ** 3} GiB of text")
            if first and raw.startswith(b"\xef\xbb\xbf"):
                raw = raw[3:]
            first = False
            yield from raw.decode("utf-8", "surrogateescape").splitlines()


def gzip_damage(path: str | os.PathLike) -> MocapFormatError | None:
    """The error of a gzip file whose stream is damaged or cut short (read through to its end, a piece at a
    time), or None where it is whole: a reader that parses as it reads meets the damage's garbage, or a piece
    cut mid-line, before the gzip check at the stream's end can say what is wrong."""
    path = os.fspath(path)
    if not path.endswith(".gz"):
        return None
    try:
        with _read_errors(path), gzip.open(path, "rb") as handle:
            while handle.read(1 << 20):
                pass
    except MocapFormatError as error:
        # (a file that cannot be read, an OSError its error is made from: the reader's own error says it)
        return None if isinstance(error.__cause__, OSError) else error
    return None


def is_number(word: str) -> bool:
    """A word Python reads as a float (an AMC frame's value, an ASF limit; 'inf' and 'nan' included)."""
    try:
        float(word)
        return True
    except ValueError:
        return False


def checked_name(path, line: int | None, word: str, what: str) -> str:
    """A name taken from a file (joint, bone, channel): refused when it holds bytes that are not UTF-8 or control
    characters, since it becomes a channel name in reports and knowledge bases."""
    if shown(word) != word:
        raise MocapFormatError(path, line, f"{what} '{word}' is not plain text (non-UTF-8 bytes or control "
                                           f"characters)")
    return word
