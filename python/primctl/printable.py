"""Text from outside (file names, bytes read from files) made safe to show on a terminal.

Every error and warning message that quotes a file name or a file's content passes it through `shown()`:
bytes that are not UTF-8 (file names arrive as str with surrogate escapes, file contents are decoded with
them) become `\\xNN`, and so do control characters (ESC, BEL, CR, ... and the C1 controls), so that a file cannot
move the cursor, retitle the terminal or hide text in a message. The command line also passes its whole
message through it before printing, which changes nothing already shown.
"""

from __future__ import annotations

import os
import unicodedata

__all__ = ["shown", "shown_path"]

# Characters shown as they are although unicodedata calls them format characters: none. Bidirectional
# overrides (U+202E, ...) and zero-width characters are Cf and are escaped like the controls.
_ESCAPED_CATEGORIES = {"Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"}


def _escape(character: str) -> str:
    code = ord(character)
    if 0xDC80 <= code <= 0xDCFF:  # a byte that was not UTF-8 (surrogateescape)
        return f"\\x{code - 0xDC00:02x}"
    if code <= 0xFF:
        return f"\\x{code:02x}"
    if code <= 0xFFFF:
        return f"\\u{code:04x}"
    return f"\\U{code:08x}"


def shown(text, limit: int | None = None) -> str:
    """`text` (str, bytes or a path) as printable text: non-UTF-8 bytes and control characters as escapes.
    With `limit`, at most that many characters of the source are shown, then '...'."""
    if isinstance(text, os.PathLike):
        text = os.fspath(text)
    if isinstance(text, (bytes, bytearray, memoryview)):
        text = bytes(text).decode("utf-8", "surrogateescape")
    elif not isinstance(text, str):
        text = str(text)
    cut = limit is not None and len(text) > limit
    if cut:
        text = text[:limit]
    parts = []
    for character in text:
        if character == " " or (character.isprintable() and unicodedata.category(character) not in _ESCAPED_CATEGORIES):
            parts.append(character)
        else:
            parts.append(_escape(character))
    return "".join(parts) + ("..." if cut else "")


def shown_path(path) -> str:
    """A file name as printable text (the same as shown(), named for what it is given)."""
    return shown(path)
