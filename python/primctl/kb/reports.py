"""Segment reports: the JSON contract other tools read.

    {"segments": [{"source": "<file>", "start": s, "end": e, ...}, ...], ...}

frames [s, e) in the input file's own frame numbering (0-based, before any downsampling), covering each file. The
segments a live session learned from the bus (source "lcm") or from a recording of it (.mcap, .lcmlog) are in the
stream's own numbering, which starts wherever the lab's stream does; each stream (the engine starts one where the
numbering jumps) covers itself.
"""

from __future__ import annotations

import json
import os
import shlex

from primctl.outputs import atomic_output
from primctl.pipeline.segmentation import Segmentation
from primctl.printable import shown
from primctl.tomlfile import is_finite_number, is_integer


class ReportError(ValueError):
    pass


# The largest node id (the engine's are int32_t); a report's node beyond it, or below 0, is not one of a tree.
MAX_NODE = 2 ** 31 - 1

# The source of the segments a live session learned from the bus (primctl start --source lcm).
LIVE_SOURCE = "lcm"


def is_stream(source: str) -> bool:
    """Whether a report's source is a stream of the bus, numbered as it was sent: the bus itself or a recording
    of it (primctl start --source x.mcap), by its name or, when it is still there, its first bytes (an LCM log
    lcm-logger named FILE.0)."""
    from primctl.sources.logs import is_bus_recording  # (the readers of the bus's recordings: lcm, mcap)

    return source == LIVE_SOURCE or is_bus_recording(source, any_log_name=True)


def segmentation_report(results: list[Segmentation], sources: list[str], frame_rates=None) -> dict:
    """The segments of every source, and "frame_rates": {source: Hz} when given (what `eval` scores at)."""
    segments = []
    for result, source in zip(results, sources):
        for start, end in result.segments():
            segments.append({"source": source, "start": start, "end": end})
    report = {"segments": segments}
    if frame_rates:
        report["frame_rates"] = {source: float(rate) for source, rate in zip(sources, frame_rates)}
    return report


def report_text(report: dict) -> str:
    return json.dumps(report, indent=1) + "\n"


def write_report(report: dict, path: str | os.PathLike) -> None:
    text = report_text(report)
    with atomic_output(path) as handle:
        handle.write(text)


def read_report_segments(path: str | os.PathLike) -> tuple[list[tuple[str, list[dict]]], dict]:
    """The segments (whole objects) of every run of a source through the learner, in file order, as (source,
    segments) pairs, and the whole report; checks the contract. A source learned twice (a recording learned again
    into the same knowledge base: its segments start at 0 again after its end) is two runs; so is each stream of
    the bus (is_stream), which starts at its first frame, whatever its number."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as handle:
            raw = handle.read()
    except OSError as error:
        raise ReportError(f"{shown(path)}: cannot read ({error.strerror or error})") from error
    if raw.startswith(b"SQLite format 3\x00"):
        raise ReportError(f"{shown(path)}: a knowledge base, not a report (primctl kb report "
                          f"{shlex.quote(shown(path))} -o report.json writes the report of every session it holds)")
    try:
        data = json.loads(raw.decode("utf-8"))
    except RecursionError:  # arrays or objects nested too deeply for the parser
        raise ReportError(f"{shown(path)}: not JSON (nested too deeply to read)") from None
    except UnicodeDecodeError as error:
        raise ReportError(f"{shown(path)}: not JSON (not UTF-8 text: byte {error.start})") from None
    except ValueError as error:  # JSONDecodeError, and integers too long to convert
        raise ReportError(f"{shown(path)}: not JSON ({shown(error)})") from None
    if not isinstance(data, dict) or not isinstance(data.get("segments"), list):
        raise ReportError(f"{path}: a report is an object with a 'segments' list")
    runs: list[tuple[str, list[dict]]] = []
    last_run: dict[str, list[dict]] = {}  # source -> its latest run
    for k, segment in enumerate(data["segments"]):
        where = f"{path}: segments[{k}]"
        if not isinstance(segment, dict):
            raise ReportError(f"{where} is not an object")
        for key in ("source", "start", "end"):
            if key not in segment:
                raise ReportError(f"{where} has no '{key}'")
        start, end = segment["start"], segment["end"]
        source = str(segment["source"])
        live = is_stream(source)
        if live:  # the engine takes any 64-bit frame number, and a segment's end saturates at the largest
            if not (isinstance(start, int) and isinstance(end, int)) or not -2 ** 63 <= start <= end < 2 ** 63:
                raise ReportError(f"{where}: needs 64-bit integers start <= end (a stream's frame numbers), got "
                                  f"{start!r}, {end!r}")
        elif not (isinstance(start, int) and isinstance(end, int)) or not 0 <= start < end:
            raise ReportError(f"{where}: needs integers 0 <= start < end, got {start!r}, {end!r}")
        for key in ("node", "final_node"):
            value = segment.get(key)
            if value is not None and not (is_integer(value) and 0 <= value <= MAX_NODE):
                raise ReportError(f"{where}: {key} must be a node of the tree (an integer from 0 to {MAX_NODE}) or "
                                  f"null, got {value!r}")
        _check_optional_fields(segment, where)
        spans = last_run.get(source)
        # The source's first run, or the start of another one (of the bus: where the numbering does not go on).
        if spans is None or (start != spans[-1]["end"] if live else start == 0):
            if start != 0 and not live:
                raise ReportError(f"{where}: the first segment of {segment['source']} starts at {start}, not 0")
            spans = last_run[source] = []
            runs.append((source, spans))
        elif start != spans[-1]["end"]:
            raise ReportError(f"{where}: starts at {start}, the previous segment of {segment['source']} "
                              f"ended at {spans[-1]['end']}")
        spans.append(segment)
    return runs, data


def _check_optional_fields(segment: dict, where: str) -> None:
    """What the scores of recognition read, when a report has it: decided an integer, recognizing a list of
    [input frame, node or null, probability, ...], predicted a list of [node, probability]."""
    if "decided" in segment and not is_integer(segment["decided"]):
        raise ReportError(f"{where}: decided must be an integer, got {shown(segment['decided'])}")
    if "recognized" in segment and not isinstance(segment["recognized"], bool):
        raise ReportError(f"{where}: recognized must be true or false, got {shown(segment['recognized'])}")
    node_or_null = lambda value: value is None or is_integer(value)  # noqa: E731
    shapes = {"recognizing": ("[input frame, node, probability, ...]", 3, (is_integer, node_or_null, is_finite_number)),
              "predicted": ("[node, probability]", 2, (is_integer, is_finite_number))}
    for key, (shape, length, checks) in shapes.items():
        entries = segment.get(key, [])
        if not isinstance(entries, list):
            raise ReportError(f"{where}: {key} must be a list of {shape}, got {shown(entries)}")
        for k, entry in enumerate(entries):
            if not (isinstance(entry, list) and len(entry) >= length and
                    all(check(value) for check, value in zip(checks, entry))):
                raise ReportError(f"{where}: {key}[{k}] must be {shape}, got {shown(entry)}")


def learning_report(run, segments, names=None, told: bool = True) -> dict:
    """The report of a learning run (a primctl.pipeline.learning.LearningRun) and its segments: segments, nodes
    (each with its "name" from `names`, node -> name, or null), edges; for marker input "ik": {source: frames,
    converged_fraction, poor_fit_frames, too_few_marker_frames, marker_error_mm {median, p95}}; and, when C3D
    files were learned, "marker_sets": {source: {"marker_set", "chosen", "found", "missing", "not_in_set",
    "prefix", "extra_points", "up_axis", "up_axis_from", "gap_fraction", "gaps"}}; "frame_rates": {source: Hz} of
    the files learned (what `eval` scores at). told False: the segments
    without what was told about them ("decided", "recognizing", "predicted"), for segments that do not keep it (a
    knowledge base's)."""
    tree, graph = run.tree, run.graph
    nodes = []
    if tree is not None:
        for node in tree.nodes:
            nodes.append({"id": node.id, "parent": None if node.parent < 0 else node.parent,
                          "exemplars": len(node.members) if node.id != 0 else len(node.pool),
                          "primitive": node.id != 0 and not node.children, "placements": node.placements,
                          "depth": node.depth, "name": (names or {}).get(node.id)})
    edges = [{"from": e.from_, "to": e.to, "count": e.count, "probability": graph.probability(e.from_, e.to)}
             for e in (graph.edges if graph is not None else [])]
    report = {"segments": [report_segment(s, told) for s in segments], "nodes": nodes, "edges": edges}
    if run.ik_fit:  # marker input: how the IK fitted each source (fitting.fit_counts)
        report["ik"] = dict(run.ik_fit)
    if run.marker_sets:
        report["marker_sets"] = dict(run.marker_sets)
    if getattr(run, "frame_rates", None):
        report["frame_rates"] = {source: rate for source, rate in run.frame_rates.items()
                                 if any(s["source"] == source for s in report["segments"])}
    return report


def report_segment(s, told: bool = True) -> dict:
    """A segment of a report, from a SegmentRecord (a segment too short to learn from has node None); told False:
    without "decided", "recognizing" and "predicted" (learning_report)."""
    segment = {"source": s.source, "start": s.start, "end": s.end, "node": s.node if s.learned else None,
               "recognized": bool(s.recognized), "final_node": s.final_node if s.learned else None,
               "distance": s.distance}
    if told:
        segment.update(decided=s.decided, recognizing=[list(entry) for entry in s.recognizing],
                       predicted=[list(entry) for entry in s.predicted])
    return segment
