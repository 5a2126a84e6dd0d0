"""`primctl show segments`: a timeline of each recording of a learn report, its segments coloured by the primitive
each belongs to, above the human labels' segments (as ruptures' display draws true regimes against detected
change points), with primctl's boundaries as lines across both. Drawn as a list of shapes (rectangles, lines,
text), written as PNG (Pillow) or SVG (the same shapes as SVG elements)."""

from __future__ import annotations

import dataclasses
import html
import io
import os

from PIL import Image, ImageDraw

from primctl.evaluation.evaluate import load_truths
from primctl.evaluation.labels import recording_name
from primctl.kb.names import called
from primctl.kb.reports import ReportError, read_report_segments
from primctl.outputs import atomic_output
from primctl.view.palette import label_colour, primitive_colour, rgb, text_font

FORMATS = ("png", "svg")
WIDTH = 1200
LEFT = 120          # the rows' names
RIGHT = 20
ROW = 30            # a row's height
GAP = 6
TITLE = 24
AXIS = 30
FONT = 12
BOUNDARY = "#222222"


@dataclasses.dataclass
class Rect:
    x: float
    y: float
    width: float
    height: float
    fill: str
    title: str = ""   # SVG tooltip: what the rectangle is


@dataclasses.dataclass
class Line:
    x1: float
    y1: float
    x2: float
    y2: float
    colour: str
    width: float = 1.0


@dataclasses.dataclass
class Text:
    x: float
    y: float          # the top of the text
    text: str
    size: int = FONT
    colour: str = "#222222"


@dataclasses.dataclass
class Band:
    """One recording's rows: where its frames are drawn (x of a frame) and the rows' vertical extent."""
    source: str
    frames: int     # the end of its frames
    top: float
    rows: dict      # "primitives" | "labels" -> (y top, y bottom)
    first: int = 0  # its first frame (a stream of the bus starts at its own number)

    def x(self, frame: int) -> float:
        return self.x_after(frame - self.first)

    def x_after(self, frames: float) -> float:
        """x of the frame `frames` after the first."""
        return LEFT + (WIDTH - LEFT - RIGHT) * frames / max(1, self.frames - self.first)


@dataclasses.dataclass
class Timeline:
    width: int
    height: int
    shapes: list
    bands: list       # Band per recording, top to bottom
    label_names: list = dataclasses.field(default_factory=list)  # the recordings the label files know


def _ticks(seconds: float) -> float:
    """A tick step giving about eight ticks over `seconds` (at most ten, however long)."""
    for step in (0.5, 1, 2, 5, 10, 15, 30, 60, 120, 300, 600, 1800):
        if seconds / step <= 10:
            return step
    step = 3600.0
    while seconds / step > 10:
        step *= 2
    return step


def _runs(labels) -> list[tuple[int, int, object]]:
    """[start, end, label] of runs of equal labels."""
    runs, start = [], 0
    for k in range(1, len(labels) + 1):
        if k == len(labels) or labels[k] != labels[start]:
            runs.append((start, k, labels[start]))
            start = k
    return runs


def timeline(report_path, label_paths=(), frame_rate: float | dict[str, float] = 120.0,
             labels_rate: float | None = None) -> Timeline:
    """The timeline of every recording of a learn report (primctl learn --report, primctl kb report); the labels
    of those the label files know drawn beneath. frame_rate: one for all, or {source: Hz} (120 for one it lacks).
    labels_rate: the rate the label files count frames at (each recording's labels counted in its own frames;
    None: they count the recording's own)."""
    rates = frame_rate if isinstance(frame_rate, dict) else {}
    default_rate = 120.0 if isinstance(frame_rate, dict) else float(frame_rate)
    by_source, whole = read_report_segments(report_path)  # (source, segments) per run
    if not by_source:
        raise ReportError(f"{report_path}: the report has no segments to draw")
    names = {n["id"]: n["name"] for n in whole.get("nodes", [])
             if isinstance(n, dict) and isinstance(n.get("id"), int) and isinstance(n.get("name"), str)}
    groups = {n["id"] for n in whole.get("nodes", [])
              if isinstance(n, dict) and isinstance(n.get("id"), int) and n.get("primitive") is False and n["id"]}

    def called_as(node) -> str:
        """'primitive N "name"', or 'group N' for a node above primitives (as kb info calls them)."""
        return f"{'group' if node in groups else 'primitive'} {called(node, names)}" if node else "no primitive"

    truths = load_truths(label_paths) if label_paths else {}
    drawn = [truths[recording_name(source)] for source, _ in by_source if recording_name(source) in truths]
    all_labels = sorted({str(label) for t in drawn for label in t.labels})  # those of the recordings drawn
    shapes, bands, y = [], [], 8.0
    used_nodes = set()
    for source, segments in by_source:
        frame_rate = rates.get(source, default_rate)
        truth = truths.get(recording_name(source))
        if truth is not None and labels_rate is not None:
            truth = truth.counted_at(frame_rate / labels_rate)
        frames = max(segments[-1]["end"], truth.frame_count if truth else 0)
        first = segments[0]["start"]  # (0 but for a stream of the bus)
        span = f"{frames} frames" if first == 0 else f"frames {first} to {frames}"
        shapes.append(Text(8, y, f"{source}: {len(segments)} segments, {span} "
                                 f"({(frames - first) / frame_rate:.1f} s at {frame_rate:g} Hz)", FONT + 1))
        y += TITLE
        band = Band(source, frames, y, {}, first)
        rows = ["primitives"] + (["labels"] if truth is not None else [])
        for row in rows:
            band.rows[row] = (y, y + ROW)
            shapes.append(Text(8, y + (ROW - FONT) / 2 - 1, "primctl" if row == "primitives" else "labels"))
            y += ROW + GAP
        top, bottom = band.rows["primitives"][0], band.rows[rows[-1]][1]
        p_top, p_bottom = band.rows["primitives"]
        for s in segments:
            node = s.get("final_node", s.get("node"))
            used_nodes.add(node if node else None)
            what = called_as(node)
            shapes.append(Rect(band.x(s["start"]), p_top, band.x(s["end"]) - band.x(s["start"]), p_bottom - p_top,
                               primitive_colour(node), f"frames {s['start']}-{s['end']}: {what}"))
        if truth is not None:
            l_top, l_bottom = band.rows["labels"]
            # The labels' runs, then the frames past them (as many as the report says: not an array of them).
            runs = _runs(list(truth.frame_labels(min(frames, truth.frame_count))))
            for start, end, label in runs + ([(truth.frame_count, frames, None)] if frames > truth.frame_count
                                             else []):
                fill = "#ffffff" if label is None else label_colour(all_labels.index(str(label)))
                shapes.append(Rect(band.x(start), l_top, band.x(end) - band.x(start), l_bottom - l_top, fill,
                                   f"frames {start}-{end}: {label if label is not None else 'not labelled'}"))
                if label is not None and band.x(end) - band.x(start) > 7 * len(str(label)):
                    shapes.append(Text(band.x(start) + 3, l_top + (ROW - FONT) / 2 - 1, str(label), FONT - 1))
        for s in segments[1:]:  # primctl's boundaries, across the rows (ruptures draws them dashed)
            shapes.append(Line(band.x(s["start"]), top - 2, band.x(s["start"]), bottom + 2, BOUNDARY, 1.0))
        axis_y = y - GAP + 2
        shapes.append(Line(LEFT, axis_y, WIDTH - RIGHT, axis_y, "#555555"))
        step, seconds = _ticks((frames - first) / frame_rate), 0.0
        while seconds * frame_rate <= frames - first:
            x = band.x_after(seconds * frame_rate)
            shapes.append(Line(x, axis_y, x, axis_y + 4, "#555555"))
            shapes.append(Text(x - 8, axis_y + 6, f"{seconds:g} s", FONT - 2, "#555555"))
            seconds += step
        y = axis_y + AXIS
        bands.append(band)
    y = _legend(shapes, y, [(primitive_colour(n), called_as(n))
                            for n in sorted(used_nodes, key=lambda n: (n is None, n or 0))], "primctl")
    if all_labels:
        y = _legend(shapes, y, [(label_colour(k), label) for k, label in enumerate(all_labels)], "labels")
    return Timeline(width=WIDTH, height=int(y + 8), shapes=shapes, bands=bands, label_names=sorted(truths))


def _legend(shapes, y: float, entries, title: str) -> float:
    """Colour boxes with their text, in lines across the picture; returns the y below them."""
    shapes.append(Text(8, y + 2, title))
    x = LEFT
    for colour, text in entries:
        width = 22 + 7 * len(text)
        if x + width > WIDTH - RIGHT:
            x, y = LEFT, y + 20
        shapes.append(Rect(x, y + 2, 14, 14, colour, text))
        shapes.append(Text(x + 18, y + 2, text, FONT - 1))
        x += width + 10
    return y + 24


def _font(size: int):
    return text_font(size)


def png_bytes(picture: Timeline) -> bytes:
    image = Image.new("RGB", (picture.width, picture.height), "white")
    draw = ImageDraw.Draw(image)
    for shape in picture.shapes:
        if isinstance(shape, Rect):
            # [x0, x1) in pixels: a segment ends where the next begins, without overlapping it
            x0, x1 = round(shape.x), round(shape.x + shape.width)
            if x1 > x0:
                draw.rectangle([x0, round(shape.y), x1 - 1, round(shape.y + shape.height) - 1], fill=rgb(shape.fill))
        elif isinstance(shape, Line):
            draw.line([(round(shape.x1), round(shape.y1)), (round(shape.x2), round(shape.y2))], fill=rgb(shape.colour),
                      width=max(1, round(shape.width)))
        else:
            draw.text((shape.x, shape.y), shape.text, fill=rgb(shape.colour), font=_font(shape.size))
    out = io.BytesIO()
    image.save(out, format="PNG")
    return out.getvalue()


def svg_text(picture: Timeline) -> str:
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{picture.width}" height="{picture.height}" '
             f'viewBox="0 0 {picture.width} {picture.height}" font-family="Helvetica, Arial, sans-serif">',
             f'<rect width="{picture.width}" height="{picture.height}" fill="white"/>']
    for shape in picture.shapes:
        if isinstance(shape, Rect):
            tip = f"<title>{html.escape(shape.title)}</title>" if shape.title else ""
            parts.append(f'<rect x="{shape.x:.2f}" y="{shape.y:.2f}" width="{shape.width:.2f}" '
                         f'height="{shape.height:.2f}" fill="{shape.fill}">{tip}</rect>')
        elif isinstance(shape, Line):
            parts.append(f'<line x1="{shape.x1:.2f}" y1="{shape.y1:.2f}" x2="{shape.x2:.2f}" y2="{shape.y2:.2f}" '
                         f'stroke="{shape.colour}" stroke-width="{shape.width:g}"/>')
        else:
            parts.append(f'<text x="{shape.x:.2f}" y="{shape.y + shape.size:.2f}" font-size="{shape.size}" '
                         f'fill="{shape.colour}">{html.escape(shape.text)}</text>')
    return "\n".join(parts + ["</svg>"]) + "\n"


def output_format(output) -> str:
    """'png' or 'svg', by the output's extension; ValueError for another."""
    fmt = os.path.splitext(os.fspath(output))[1].lstrip(".").lower()
    if fmt not in FORMATS:
        raise ValueError(f"{output}: a timeline is written as .png or .svg")
    return fmt


def write(picture: Timeline, output) -> str:
    fmt = output_format(output)
    if fmt == "png":
        data = png_bytes(picture)
        with atomic_output(output, "wb") as handle:
            handle.write(data)
    else:
        text = svg_text(picture)
        with atomic_output(output) as handle:
            handle.write(text)
    return os.fspath(output)
