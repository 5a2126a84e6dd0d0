"""A URDF file's text, read as urdfdom reads it: UTF-8 (a leading byte order mark left out).

urdfdom's XML parser takes the bytes as UTF-8 whatever the XML declaration says, and so does primd, which reads
the file itself: a URDF whose declaration names another encoding (encoding="ISO-8859-1") and has bytes that are
not ASCII is refused here, naming the file, its line and the declaration, rather than read with names other than
the file means (Latin-1 "Ã©" is UTF-8 "é"). One that is ASCII reads the same in either and is taken."""

from __future__ import annotations

import codecs
import os
import re
import xml.etree.ElementTree as ET

# The XML declaration's encoding pseudo-attribute (XML 1.0, EncName), at the file's very start.
_DECLARED = re.compile(rb"<\?xml\s[^>]*?\bencoding\s*=\s*([\"'])([A-Za-z][A-Za-z0-9._-]*)\1")
_UTF8 = {"utf-8", "ascii"}  # (codecs' names: US-ASCII is a subset of UTF-8)


def _line(raw: bytes, offset: int) -> int:
    return raw.count(b"\n", 0, offset) + 1


def urdf_problem(path: str, raw: bytes) -> str | None:
    """What keeps the bytes of the URDF at `path` from being read as UTF-8 as they mean, or None."""
    text = raw[3:] if raw.startswith(b"\xef\xbb\xbf") else raw
    declared = _DECLARED.match(text.lstrip())
    name = declared.group(2).decode("ascii") if declared else None
    try:
        known = codecs.lookup(name).name if name else "utf-8"
    except LookupError:
        known = None
    if known not in _UTF8:
        wide = next((k for k, byte in enumerate(raw) if byte >= 0x80), None)
        if wide is not None:
            return (f"{path}:{_line(raw, wide)}: its XML declaration says encoding=\"{name}\", and it has bytes that "
                    f"are not ASCII (the first on this line): primctl reads a URDF as UTF-8, as "
                    f"urdfdom does, and would take its names for others; convert it to UTF-8 (iconv -f {name} -t "
                    f"UTF-8) and say so in the declaration (encoding=\"UTF-8\")")
        return None
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as error:
        return (f"{path}:{_line(raw, error.start)}: not UTF-8 text (byte 0x{raw[error.start]:02x} on line "
                f"{_line(raw, error.start)}): a URDF is read as UTF-8; convert it (iconv -f ENCODING -t UTF-8)")
    return None


def read_urdf_text(path: str | os.PathLike, error_class) -> str:
    """The URDF file's text; error_class(message) for a file that cannot be read, or is not UTF-8 as it means
    (urdf_problem), naming the file."""
    from primctl.printable import shown

    try:
        with open(path, "rb") as handle:
            raw = handle.read()
    except OSError as error:
        raise error_class(f"{shown(path)}: cannot read the URDF ({error.strerror or error})") from None
    problem = urdf_problem(shown(path), raw)
    if problem is not None:
        raise error_class(problem)
    return raw.decode("utf-8")


def parse_urdf(text: str) -> ET.Element:
    """The URDF's XML tree, its tags without a namespace: urdfdom reads `<robot xmlns="http://www.ros.org/wiki/urdf">`
    by its tags' local names, and so must every reading here (ElementTree names them "{namespace}link", and a
    search for "link" found none: the robot's meshes were left out without a word, a subject's bones not scaled)."""
    root = ET.fromstring(text)
    for element in root.iter():
        if isinstance(element.tag, str) and element.tag.startswith("{"):
            element.tag = element.tag.split("}", 1)[1]
    return root
