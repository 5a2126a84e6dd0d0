"""`primctl show segments`: the timeline of a report's segments coloured by primitive against the labels, checked
pixel by pixel where each segment and each label run is drawn (PNG) and element by element (SVG)."""

import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import run_primctl
from PIL import Image

from primctl import data
from primctl.evaluation.labels import read_ground_truth
from primctl.view import timeline
from primctl.view.palette import NO_PRIMITIVE, label_colour, primitive_colour, rgb

LABELS = data.CMU / "86.segments.txt"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("timeline")
    path = folder / "report.json"
    run_primctl("learn", data.recording("86_01"), "--report", path)
    return path


def _inside(band, row, start, end):
    """The pixel (column, row) in the middle of frames [start, end) of a row, or None if too narrow to sample."""
    x0, x1 = band.x(start), band.x(end)
    if x1 - x0 < 3:
        return None
    top, bottom = band.rows[row]
    return int((x0 + x1) / 2), int((top + bottom) / 2)


def test_each_segment_is_drawn_in_its_primitives_colour_above_the_labels_runs(report, tmp_path):
    out = tmp_path / "timeline.png"
    result = run_primctl("show", "segments", report, "--labels", LABELS, "-o", out)
    assert "1 recordings (1 with labels)" in result.stderr
    image = np.asarray(Image.open(out).convert("RGB"))
    picture = timeline.timeline(report, [LABELS])
    assert image.shape == (picture.height, picture.width, 3)
    band = picture.bands[0]
    segments = json.loads(report.read_text())["segments"]
    checked = set()
    for s in segments:
        where = _inside(band, "primitives", s["start"], s["end"])
        if where is None or any(band.x(t["start"]) - 1 <= where[0] <= band.x(t["start"]) + 1 for t in segments):
            continue
        assert tuple(image[where[1], where[0]]) == rgb(primitive_colour(s["final_node"])), s
        checked.add(s["final_node"])
    assert len(checked) >= 3  # segments of several primitives sampled
    truth = next(t for t in read_ground_truth(LABELS) if t.recording == "86_01")
    names = sorted(set(truth.labels))
    ends = list(truth.starts[1:]) + [truth.frame_count]
    for label, start, end in zip(truth.labels, truth.starts, ends):
        x, y = _inside(band, "labels", start, end)
        colours = {tuple(image[y, x + dx]) for dx in range(-12, 13)}  # around any text written on it
        assert rgb(label_colour(names.index(label))) in colours, label
    # primctl's boundaries: dark lines across the rows, at each segment's start
    first = segments[1]["start"]
    x, top, bottom = round(band.x(first)), band.rows["primitives"][0], band.rows["labels"][1]
    assert all(tuple(image[y, x]) == rgb(timeline.BOUNDARY) for y in range(int(top), int(bottom)))


def test_labels_that_know_none_of_the_recordings_are_said_not_dropped_silently(report, tmp_path):
    # `show segments REPORT --labels 13_29.labels12.txt` (the wrong file) drew the timeline without labels and
    # said only "(0 with labels)", where eval names each recording it has no labels for.
    out = tmp_path / "timeline.png"
    wrong = data.CMU / "13_29.labels12.txt"
    result = run_primctl("show", "segments", report, "--labels", wrong, "-o", out)
    source = json.loads(report.read_text())["segments"][0]["source"]
    assert f"note: no labels for {source} (labels know 13_29): drawn without" in result.stderr
    assert "1 recordings (0 with labels)" in result.stderr and out.exists()
    right = run_primctl("show", "segments", report, "--labels", LABELS, "-o", out)
    assert "note: no labels" not in right.stderr
    alone = run_primctl("show", "segments", report, "-o", out)
    assert "note: no labels" not in alone.stderr


def test_the_svg_has_one_rectangle_per_segment_in_order_with_its_colour(report, tmp_path):
    out = tmp_path / "timeline.svg"
    run_primctl("show", "segments", report, "-o", out)
    root = ET.fromstring(out.read_text())
    rects = [r for r in root.iter("{http://www.w3.org/2000/svg}rect") if r.find("{http://www.w3.org/2000/svg}title")
             is not None and r.find("{http://www.w3.org/2000/svg}title").text.startswith("frames ")]
    segments = json.loads(report.read_text())["segments"]
    assert [r.get("fill") for r in rects] == [primitive_colour(s["final_node"]) for s in segments]
    xs = [float(r.get("x")) for r in rects]
    assert xs == sorted(xs) and abs(xs[0] - timeline.LEFT) < 1e-6


def test_unlearned_segments_are_grey_and_names_are_in_the_legend(tmp_path):
    report = tmp_path / "r.json"
    report.write_text(json.dumps({
        "segments": [{"source": "a.amc", "start": 0, "end": 100, "node": 1, "final_node": 1},
                     {"source": "a.amc", "start": 100, "end": 110, "node": None, "final_node": None},
                     {"source": "a.amc", "start": 110, "end": 300, "node": 2, "final_node": 2}],
        "nodes": [{"id": 1, "name": "walk"}, {"id": 2, "name": None}]}))
    picture = timeline.timeline(report)
    texts = [s.text for s in picture.shapes if isinstance(s, timeline.Text)]
    assert 'primitive 1 "walk"' in texts and "primitive 2" in texts and "no primitive" in texts
    fills = [s.fill for s in picture.shapes if isinstance(s, timeline.Rect) and s.title.startswith("frames")]
    assert fills == [primitive_colour(1), NO_PRIMITIVE, primitive_colour(2)]


def test_a_segment_placed_in_a_group_is_called_a_group(report):
    # A segment placed in a group (an inner node of the tree) was listed in the legend and its tooltip as
    # "primitive N", where kb info, the tree and the graph call N a group.
    whole = json.loads(report.read_text())
    groups = {n["id"] for n in whole["nodes"] if n["id"] != 0 and not n["primitive"]}
    in_groups = {s["final_node"] for s in whole["segments"]} & groups
    assert in_groups, "the test needs a segment that belongs to a group"
    picture = timeline.timeline(report)
    texts = [s.text for s in picture.shapes if isinstance(s, timeline.Text)]
    titles = [s.title for s in picture.shapes if isinstance(s, timeline.Rect) and s.title.startswith("frames")]
    for node in {s["final_node"] for s in whole["segments"] if s["final_node"]}:
        kind = "group" if node in groups else "primitive"
        assert f"{kind} {node}" in texts, texts
        assert any(title.endswith(f": {kind} {node}") for title in titles)
    assert not any(text == f"primitive {node}" or text.startswith(f"primitive {node} ") or
                   text.endswith(f": primitive {node}") for node in in_groups for text in texts + titles)


@pytest.mark.parametrize("content, output, status, message", [
    ('{"segments": []}', "t.png", 3, "no segments to draw"),
    ("not json", "t.png", 3, "not JSON"),
    ('{"segments": [{"source": "a", "start": 0, "end": 5}]}', "t.gif", 2, "written as .png or .svg"),
])
def test_show_segments_refuses_bad_input_clearly(tmp_path, content, output, status, message):
    report = tmp_path / "r.json"
    report.write_text(content)
    result = run_primctl("show", "segments", report, "-o", tmp_path / output, check=False)
    assert result.returncode == status and message in result.stderr, result.stderr
    assert not (tmp_path / output).exists()


BIG = 2 ** 63 - 1  # the largest frame number of the bus (int64_t); the engine saturates at it


def _show(*args):
    """show segments in a process of its own, given two minutes (its tick loop ran for ever on a huge span)."""
    return subprocess.run([sys.executable, "-m", "primctl.cli", "show", "segments", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def test_a_live_session_of_a_stream_numbered_near_2_63_is_drawn_from_its_first_frame(tmp_path):
    # kb report of a session that listened to a lab's stream numbered from near 2^63 (its last segment ending at
    # the saturated 2^63 - 1), and a second stream after a restart at 0: show segments refused the report
    # ("the first segment of lcm starts at 9223372036854773807, not 0"), though primctl wrote it; so it did a
    # session's replaying a recording of such a stream.
    near = BIG - 2000
    report = tmp_path / "live.json"
    report.write_text(json.dumps({"segments": [
        {"source": "lcm", "start": near, "end": near + 600, "node": 1, "final_node": 1},
        {"source": "lcm", "start": near + 600, "end": BIG, "node": 2, "final_node": 2},
        {"source": "lcm", "start": 0, "end": 240, "node": 1, "final_node": 1},
        # start --source of a recording of the bus: its frames keep the numbers they were sent with
        {"source": "take.mcap", "start": 10 ** 6, "end": 10 ** 6 + 120, "node": 1, "final_node": 1}]}))
    result = _show(report, "-o", tmp_path / "live.png")
    assert result.returncode == 0 and "3 recordings" in result.stderr, result.stderr
    picture = timeline.timeline(report)
    first, restart, recorded = picture.bands
    assert (recorded.x(10 ** 6), recorded.x(10 ** 6 + 120)) == (timeline.LEFT, timeline.WIDTH - timeline.RIGHT)
    assert (first.x(near), first.x(BIG)) == (timeline.LEFT, timeline.WIDTH - timeline.RIGHT)
    assert first.x(near + 600) == pytest.approx(timeline.LEFT + (timeline.WIDTH - timeline.LEFT - timeline.RIGHT) * 0.3)
    texts = [s.text for s in picture.shapes if isinstance(s, timeline.Text)]
    assert f"lcm: 2 segments, frames {near} to {BIG} (16.7 s at 120 Hz)" in texts, texts
    assert "lcm: 1 segments, 240 frames (2.0 s at 120 Hz)" in texts
    ticks = [s for s in picture.shapes if isinstance(s, timeline.Text) and s.text.endswith(" s")]
    assert [t.text for t in ticks[:3]] == ["0 s", "2 s", "4 s"]
    # A file's segments still start at 0 and go on one from the other.
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"segments": [{"source": "a.amc", "start": 5, "end": 100}]}))
    result = _show(bad, "-o", tmp_path / "bad.png")
    assert result.returncode == 3 and "the first segment of a.amc starts at 5, not 0" in result.stderr


def test_a_report_claiming_frames_up_to_2_63_is_drawn_with_its_labels_and_a_few_ticks(tmp_path):
    # A report whose last segment ends at 2^63 - 1: without labels show segments never ended (a tick every
    # 1800 s over 2^63 frames); with them it was an internal error (an array of 2^63 frames' labels).
    report = tmp_path / "huge.json"
    report.write_text(json.dumps({"segments": [{"source": "86_01", "start": 0, "end": 100, "node": 1},
                                               {"source": "86_01", "start": 100, "end": BIG, "node": 2}]}))
    for labels in ([], ["--labels", LABELS]):
        result = _show(report, *labels, "-o", tmp_path / "huge.svg")
        assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    picture = timeline.timeline(report, [LABELS])
    ticks = [s for s in picture.shapes if isinstance(s, timeline.Text) and s.text.endswith(" s")]
    assert 2 <= len(ticks) <= 11
    truth = next(t for t in read_ground_truth(LABELS) if t.recording == "86_01")
    runs = [s for s in picture.shapes if isinstance(s, timeline.Rect) and s.y == picture.bands[0].rows["labels"][0]]
    assert runs[-1].title == f"frames {truth.frame_count}-{BIG}: not labelled"
    assert len(runs) == len(truth.labels) + 1


def test_a_streams_segments_of_negative_and_saturated_frame_numbers_are_drawn(tmp_path):
    # The engine takes any 64-bit frame number and saturates a segment's end at 2^63 - 1, so kb report gives a
    # live session's segments such as [2^63 - 1, 2^63 - 1) and [-40, -2) (test_knowledge.py saves them): show
    # segments refused the report ("needs integers 0 <= start < end"). A file's segments are still checked so.
    report = tmp_path / "odd.json"
    report.write_text(json.dumps({"segments": [
        {"source": "lcm", "start": BIG - 100, "end": BIG, "node": 1},
        {"source": "lcm", "start": BIG, "end": BIG, "node": None},
        {"source": "lcm", "start": -40, "end": -2, "node": 2},
        {"source": "lcm", "start": -2, "end": 0, "node": 1},
        {"source": "lcm", "start": 0, "end": 30, "node": 1}]}))
    result = _show(report, "-o", tmp_path / "odd.svg")
    assert result.returncode == 0 and "2 recordings" in result.stderr, result.stderr
    texts = [s.text for s in timeline.timeline(report).shapes if isinstance(s, timeline.Text)]
    assert "lcm: 3 segments, frames -40 to 30 (0.6 s at 120 Hz)" in texts, texts
    for bad in ({"source": "a.amc", "start": 5, "end": 5}, {"source": "lcm", "start": 5, "end": 4},
                {"source": "lcm", "start": 0, "end": 2 ** 63}):
        report.write_text(json.dumps({"segments": [bad]}))
        result = _show(report, "-o", tmp_path / "odd.svg")
        assert result.returncode == 3 and "segments[0]: needs " in result.stderr, result.stderr


def test_a_report_of_recordings_at_two_rates_draws_each_at_its_own(tmp_path):
    # learn writes one report for captures at 100 and 150 Hz ("frame_rates" says each); show segments drew both
    # at 120 Hz, a 15 s take as 12.5 s, and said so in its titles.
    report = tmp_path / "r.json"
    segments = [{"source": source, "start": start, "end": end, "node": 1, "recognized": False}
                for source, frames in (("take100.trc", 1500), ("take150.c3d", 2250))
                for start, end in ((0, frames // 2), (frames // 2, frames))]
    report.write_text(json.dumps({"segments": segments, "nodes": [], "edges": [],
                                  "frame_rates": {"take100.trc": 100.0, "take150.c3d": 150.0}}))
    run_primctl("show", "segments", report, "-o", tmp_path / "t.svg")
    titles = [t.text for t in ET.parse(tmp_path / "t.svg").iter("{http://www.w3.org/2000/svg}text")
              if t.text and "segments" in t.text]
    assert titles == ["take100.trc: 2 segments, 1500 frames (15.0 s at 100 Hz)",
                      "take150.c3d: 2 segments, 2250 frames (15.0 s at 150 Hz)"], titles
    run_primctl("show", "segments", report, "--frame-rate", "50", "-o", tmp_path / "fifty.svg")
    titles = [t.text for t in ET.parse(tmp_path / "fifty.svg").iter("{http://www.w3.org/2000/svg}text")
              if t.text and "segments" in t.text]
    assert titles == ["take100.trc: 2 segments, 1500 frames (30.0 s at 50 Hz)",
                      "take150.c3d: 2 segments, 2250 frames (45.0 s at 50 Hz)"], titles


def test_labels_counted_at_the_original_s_rate_are_drawn_in_a_copy_s_frames(tmp_path):
    # A 30 Hz copy of 86_01 was drawn against CMU's labels, which count 120 Hz frames, as if they counted its own:
    # 4579 frames "152.6 s at 30 Hz", the labels four times too long beside its 38 s. --labels-rate says theirs.
    report = tmp_path / "r.json"
    report.write_text(json.dumps({"segments": [{"source": "86_01.bvh", "start": 0, "end": 600, "node": 1},
                                               {"source": "86_01.bvh", "start": 600, "end": 1145, "node": 2}],
                                  "frame_rates": {"86_01.bvh": 30.0}}))
    labels = data.CMU / "86.segments.txt"
    unsaid = timeline.timeline(report, [labels], {"86_01.bvh": 30.0})
    said = timeline.timeline(report, [labels], {"86_01.bvh": 30.0}, labels_rate=120.0)
    assert unsaid.bands[0].frames == 4579 and said.bands[0].frames == 1145
    result = run_primctl("show", "segments", report, "--labels", labels, "--labels-rate", 120, "-o", tmp_path / "t.svg")
    assert "1145 frames (38.2 s at 30 Hz)" in (tmp_path / "t.svg").read_text(), result.stderr
