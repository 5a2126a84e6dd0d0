"""Names of primitives: what a name may be, and how a primitive is called where people read it (the console's
notices, the live view, the tree and graph pictures, `kb info`, the exports). A name is the person's word for a
primitive ("walk"); the primitive's number stays its identity, so every text shows the number and the name
beside it: `4 "walk"`, or `4` when it has none."""

from __future__ import annotations

from primctl.printable import shown

MAX_NAME_LENGTH = 64


class PrimitiveNameError(ValueError):
    """A name a primitive cannot have; the message says why."""


def check_name(text) -> str:
    """A primitive's name as it is kept: 1 to MAX_NAME_LENGTH printable characters (spaces inside only), not a
    number alone (numbers are the primitives' ids: a name "5" would read as primitive 5)."""
    if not isinstance(text, str):
        raise PrimitiveNameError(f"a name is text, got {shown(text, 40)}")
    name = text.strip()
    if not name:
        raise PrimitiveNameError("a name cannot be empty (to remove one: --clear)")
    if len(name) > MAX_NAME_LENGTH:
        raise PrimitiveNameError(f"'{shown(name, 40)}' is {len(name)} characters long; a name has at most "
                                 f"{MAX_NAME_LENGTH}")
    if not name.isprintable():
        raise PrimitiveNameError(f"'{shown(name, 40)}': a name has printable characters only (no tabs, line "
                                 f"breaks or terminal codes)")
    if name.lstrip("-+").isdigit():
        raise PrimitiveNameError(f"'{name}' is a number: a name is a word (numbers are the primitives' ids)")
    return name


def called(node, names) -> str:
    """How primitive `node` is called in a text: '4 "walk"' when it has a name in `names` (node -> name),
    else '4'."""
    name = (names or {}).get(node)
    return f'{node} "{name}"' if name else f"{node}"
