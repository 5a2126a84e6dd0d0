"""The colour of each primitive, the same wherever primitives are coloured: the timeline of a recording's
segments (primctl show segments) and the live view's timeline and current primitive. Twenty colours far apart
(Tableau's and ColorBrewer's qualitative sets), taken in turn by primitive number (primitive 21 has 1's again);
no primitive (the root, a segment too short to learn from) is grey. And the font the pictures' text is written
in."""

from __future__ import annotations

import functools

PRIMITIVE_COLOURS = ("#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2", "#edc948", "#b07aa1", "#ff9da7",
                     "#9c755f", "#1f78b4", "#b2df8a", "#6a3d9a", "#e31a1c", "#33a02c", "#ff7f00", "#a6cee3",
                     "#cab2d6", "#8c564b", "#17becf", "#bcbd22")
NO_PRIMITIVE = "#c8c8c8"
# The labels' colours: another set, so that a label and a primitive are not taken for one another.
LABEL_COLOURS = ("#8dd3c7", "#ffffb3", "#bebada", "#fb8072", "#80b1d3", "#fdb462",
                 "#b3de69", "#fccde5", "#d9d9d9", "#bc80bd", "#ccebc5", "#ffed6f")


def primitive_colour(node) -> str:
    """'#rrggbb' of primitive `node` (None, 0 or negative: no primitive)."""
    if node is None or node <= 0:
        return NO_PRIMITIVE
    return PRIMITIVE_COLOURS[(node - 1) % len(PRIMITIVE_COLOURS)]


def label_colour(index: int) -> str:
    """'#rrggbb' of the index-th label (labels sorted by name)."""
    return LABEL_COLOURS[index % len(LABEL_COLOURS)]


def rgb(colour: str) -> tuple[int, int, int]:
    """(r, g, b) in 0..255 of '#rrggbb'."""
    return tuple(int(colour[k:k + 2], 16) for k in (1, 3, 5))


# A font with the letters of file and primitive names beyond ASCII (DejaVu Sans: fonts-dejavu-core, which
# GraphViz brings on Debian); Pillow's own default draws every one of them as a box.
TEXT_FONT = "DejaVuSans.ttf"


@functools.lru_cache(maxsize=16)
def text_font(size: int):
    """The Pillow font of the pictures' text at `size` pixels: TEXT_FONT where the system has it, else Pillow's
    default (ASCII)."""
    from PIL import ImageFont

    try:
        return ImageFont.truetype(TEXT_FONT, size)
    except OSError:
        return ImageFont.load_default(size=size)
