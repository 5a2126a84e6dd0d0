"""Visualization: GraphViz drawings of the tree and graph, the OSMesa skeleton, `primctl show`, and the live
view served by `primctl start`, checked in Debian's headless Chromium."""

import io
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
import types
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, run_primctl
from primctl.live.netns import in_namespace

ARTIFACTS = Path(os.environ.get("PRIMCTL_TEST_ARTIFACTS", REPO / "out" / "test-artifacts"))


@pytest.fixture(scope="module")
def learned_kb(tmp_path_factory):
    from primctl import data
    from primctl.config import Config
    from primctl.pipeline.runs import learn_files

    kb = tmp_path_factory.mktemp("view") / "kb.sqlite"
    _, segments, handle = learn_files([data.recording("86_01"), data.recording("86_09")], Config(),
                                      kb_path=str(kb), quiet=True)
    handle.close()
    return kb


def _state():
    from primctl.view.graphs import LearnedState, NodeView

    s = LearnedState()
    s.nodes = {0: NodeView(0, -1, [1, 3], 0, 4, 9), 1: NodeView(1, 0, [2], 8, 2, 3), 2: NodeView(2, 1, [], 4, 4, 1),
               3: NodeView(3, 0, [], 3, 3, 2)}
    s.edges = {(2, 3): 3, (2, 2): 1, (3, 2): 2}
    return s


def _fill_of(svg: str, element_id: str) -> str:
    import xml.etree.ElementTree as ET

    root = ET.fromstring(svg)
    for g in root.iter("{http://www.w3.org/2000/svg}g"):
        if g.get("id") == element_id:
            for shape in g:
                if shape.tag.split("}")[1] in ("ellipse", "polygon"):
                    return shape.get("fill")
    raise AssertionError(f"no {element_id} in the drawing")


def test_tree_drawing_colours_the_formed_and_the_recognized_node():
    from primctl.view import graphs

    s = _state()
    s.recognized, s.formed = 2, {3}
    svg = graphs.render(graphs.tree_dot(s), "svg").decode()
    assert _fill_of(svg, "tree-node-2") == graphs.RECOGNIZED
    assert _fill_of(svg, "tree-node-3") == graphs.FORMED
    assert _fill_of(svg, "tree-node-1") == graphs.GROUP          # inner group
    s.recognized, s.formed = None, set()
    svg = graphs.render(graphs.tree_dot(s), "svg").decode()
    assert _fill_of(svg, "tree-node-2") == graphs.PRIMITIVE
    assert "8 ex. / 3 placed" in svg
    assert graphs.render(graphs.tree_dot(s), "png")[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="jpg"):
        graphs.render(graphs.tree_dot(s), "jpg")


def test_graph_drawing_labels_edges_with_counts_and_the_cores_probabilities():
    from primctl.view import graphs

    s = _state()
    svg = graphs.render(graphs.graph_dot(s), "svg").decode()
    # 2 -> 3 three times out of four departures from 2
    assert "3 (0.75)" in svg and "1 (0.25)" in svg and "2 (1.00)" in svg
    assert 'id="graph&#45;edge&#45;2&#45;3"' in svg or 'id="graph-edge-2-3"' in svg


def test_names_with_backslashes_are_drawn_as_they_are_written():
    # A primitive named 'back\' (kb name takes it) made `show graph` fail with an internal error (dot: "syntax
    # error": the backslash ate the label's closing quote) and `show tree` draw "backprimitive"; '\N' drew the
    # node's DOT id, 'a\\b' one backslash.
    import xml.etree.ElementTree as ET

    from primctl.view import graphs

    s = _state()
    s.names = {2: "back\\", 3: "a\\\\b \\N"}
    for dot in (graphs.tree_dot(s), graphs.graph_dot(s)):
        svg = graphs.render(dot, "svg").decode()
        texts = [t.text for t in ET.fromstring(svg).iter("{http://www.w3.org/2000/svg}text")]
        assert "back\\" in texts and "a\\\\b \\N" in texts, texts


def test_names_with_ampersands_are_drawn_as_they_are_written():
    # A primitive named '&amp; &#1234;' was drawn '& \u04d2' in the tree and the graph: dot reads HTML entities
    # in every label.
    import xml.etree.ElementTree as ET

    from primctl.view import graphs

    s = _state()
    s.names = {2: "&amp; &#1234; &lt;b&gt;", 3: "salt & pepper"}
    for dot in (graphs.tree_dot(s), graphs.graph_dot(s)):
        svg = graphs.render(dot, "svg").decode()
        texts = [t.text for t in ET.fromstring(svg).iter("{http://www.w3.org/2000/svg}text")]
        assert "&amp; &#1234; &lt;b&gt;" in texts and "salt & pepper" in texts, texts


def test_captions_draw_letters_beyond_ascii():
    # `show pose "take ü.amc@10"` captioned the picture "take ▯ frame 10": Pillow's default font draws every letter
    # beyond ASCII as the same box, as it draws a code point no font has. The timeline's text is drawn the same way.
    from PIL import ImageFont

    from primctl.view import skeleton, timeline

    try:
        ImageFont.truetype("DejaVuSans.ttf", 12)
    except OSError:
        pytest.skip("no DejaVu Sans on this system (fonts-dejavu-core)")
    blank = np.full((240, 320, 3), 255, dtype=np.uint8)
    drawn = {text: skeleton._caption(blank, text) for text in ("Müller", "Muller", "M\U0010fffdller")}
    assert not np.array_equal(drawn["Müller"], drawn["M\U0010fffdller"])
    assert not np.array_equal(drawn["Müller"], drawn["Muller"])
    font = timeline._font(12)
    assert font.getmask("ü").getbbox() != font.getmask("\U0010fffd").getbbox()


def test_a_large_graph_is_laid_out_force_directed_with_every_edge():
    from primctl.view import graphs
    from primctl.view.graphs import LearnedState, NodeView

    s = LearnedState()
    s.nodes[0] = NodeView(0, -1, list(range(1, 41)), 0, 0, 0)
    for i in range(1, 41):
        s.nodes[i] = NodeView(i, 0, [], 3, 3, 1)
    s.edges = {(a, b): 1 + (a * b) % 4 for a in range(1, 41) for b in range(1, 41) if (a * 7 + b) % 13 == 0}
    assert len(s.edges) > graphs.DOT_EDGE_LIMIT
    dot = graphs.graph_dot(s)
    assert dot.engine == "sfdp"
    svg = graphs.render(dot, "svg").decode().replace("&#45;", "-")
    assert all(f'id="graph-edge-{a}-{b}"' in svg for a, b in s.edges)


def test_show_writes_the_dot_source_that_graphviz_draws_as_primctl_does(learned_kb, tmp_path):
    # `show tree -o tree.dot` (or .gv, .pdf) was refused: "a tree is written as .svg or .png", so a GraphViz user
    # could not restyle or render the drawing with their own tools. The source must draw what primctl draws,
    # with sfdp for a large graph (`dot -Tsvg` follows its layout attribute).
    import xml.etree.ElementTree as ET

    from primctl.view import graphs
    from primctl.view.graphs import LearnedState, NodeView

    def texts(svg: bytes) -> list:
        return sorted(t.text or "" for t in ET.fromstring(svg).iter("{http://www.w3.org/2000/svg}text"))

    for what in ("tree", "graph"):
        svg, source, pdf = tmp_path / f"{what}.svg", tmp_path / f"{what}.dot", tmp_path / f"{what}.pdf"
        for output in (svg, source, tmp_path / f"{what}.gv", pdf):
            run_primctl("show", what, "--kb", learned_kb, "-o", output)
        assert source.read_text().lstrip().startswith("digraph"), source.read_text()[:200]
        assert (tmp_path / f"{what}.gv").read_text() == source.read_text()
        drawn = subprocess.run(["dot", "-Tsvg", str(source)], capture_output=True, check=True).stdout
        assert texts(drawn) == texts(svg.read_bytes()) and len(texts(drawn)) > 3
        assert pdf.read_bytes().startswith(b"%PDF")
    s = LearnedState()
    s.nodes[0] = NodeView(0, -1, list(range(1, 41)), 0, 0, 0)
    for i in range(1, 41):
        s.nodes[i] = NodeView(i, 0, [], 3, 3, 1)
    s.edges = {(a, b): 1 + (a * b) % 4 for a in range(1, 41) for b in range(1, 41) if (a * 7 + b) % 13 == 0}
    large = graphs.render(graphs.graph_dot(s), "dot").decode()
    assert "layout=sfdp" in large
    drawn = subprocess.run(["dot", "-Tsvg"], input=large.encode(), capture_output=True, check=True).stdout
    assert texts(drawn) == texts(graphs.render(graphs.graph_dot(s), "svg"))


def _default_frames(frame):
    from primctl import data
    from primctl.kinematics.body import default_body, forward, motion_configurations
    from primctl.mocap import read_amc, read_asf

    body = default_body()
    motion = read_amc(data.recording("86_01"))
    c = motion_configurations(motion, body, read_asf(data.CMU / "86.asf"))
    frames, markers = forward(body, c)
    return body, frames[frame], markers[frame]


def test_skeleton_is_drawn_where_the_camera_sees_the_pelvis_and_markers_only_when_given():
    from primctl.view.skeleton import BACKGROUND, SkeletonRenderer, look_at, perspective

    body, frames, markers = _default_frames(300)
    renderer = SkeletonRenderer(body, 320, 240, supersample=1)
    try:
        plain = renderer.render(frames).astype(int)
        with_markers = renderer.render(frames, markers).astype(int)
        empty_markers = renderer.render(frames, np.full_like(markers, np.nan)).astype(int)
    finally:
        renderer.close()
    assert plain.shape == (240, 320, 3)
    background = np.array(BACKGROUND) * 255
    # The pelvis projects onto a pixel of the body (not background): camera and forward kinematics agree.
    view = renderer.view
    pelvis = view @ np.append(frames[0, :3, 3], 1.0)
    clip = perspective(40.0, 320 / 240, 0.05, 50.0) @ pelvis
    x, y = clip[:2] / clip[3]
    col, row = int((x + 1) / 2 * 320), int((1 - y) / 2 * 240)
    patch = plain[row - 2:row + 3, col - 2:col + 3].reshape(-1, 3)
    assert np.abs(patch - background).sum(axis=1).max() > 60
    # Body pixels: a figure, not a blank or full image.
    body_pixels = (np.abs(plain - background).sum(axis=2) > 60).mean()
    assert 0.01 < body_pixels < 0.5
    red = lambda img: ((img[:, :, 0] > 180) & (img[:, :, 1] < 60) & (img[:, :, 2] < 60)).sum()
    assert red(with_markers) > 30 and red(plain) == 0 and red(empty_markers) == 0
    assert look_at((0, 0, 5), (0, 0, 0)).shape == (4, 4)


def test_show_writes_tree_graph_primitive_gif_and_pose(learned_kb, tmp_path):
    from PIL import Image

    run_primctl("show", "tree", "--kb", learned_kb, "-o", tmp_path / "tree.svg")
    assert "tree-node-1" in (tmp_path / "tree.svg").read_text().replace("&#45;", "-")
    run_primctl("show", "graph", "--kb", learned_kb, "-o", tmp_path / "graph.png")
    assert Image.open(tmp_path / "graph.png").size[0] > 100
    from primctl.kb.generation import leaves_below
    from primctl.kb.store import open_knowledge_base

    kb = open_knowledge_base(learned_kb)
    primitive = leaves_below(kb.restore().tree, 0)[0]  # a leaf (node 1 is a group here: show primitive refuses it)
    kb.close()
    result = run_primctl("show", "primitive", primitive, "--kb", learned_kb, "-o", tmp_path / "p1.gif")
    gif = Image.open(tmp_path / "p1.gif")
    frames = int(result.stderr.split(": ", 1)[1].split(" frames")[0])
    assert gif.n_frames == frames > 10
    run_primctl("show", "primitive", primitive, "--kb", learned_kb, "-o", tmp_path / "p1.png")
    strip = Image.open(tmp_path / "p1.png")
    assert strip.size[0] == 6 * strip.size[1] * 4 // 3
    run_primctl("show", "pose", f"{REPO / 'python/primctl/data/cmu/86_01.amc.gz'}@120", "-o", tmp_path / "pose.png")
    assert Image.open(tmp_path / "pose.png").size == (480, 360)


@pytest.mark.parametrize("name", ["cmu_135_02", "pig_movement"])  # Z up shown by the markers, stated by the file
def test_show_pose_of_a_real_c3d_capture_draws_the_fitted_body_upright(tmp_path, name):
    from PIL import Image

    from primctl import data
    from primctl.view.poses import recording_pose
    from primctl.view.skeleton import SkeletonRenderer

    spec = f"{data.capture(name)}@200"
    result = run_primctl("show", "pose", spec, "-o", tmp_path / "pose.png")
    assert "markers, error median" in result.stderr and f"{name}.c3d: missing: none" in result.stderr
    assert Image.open(tmp_path / "pose.png").size == (480, 360)
    poses = recording_pose(spec)
    names = poses.body.marker_names
    head = [names.index(n) for n in ("LFHD", "RFHD", "LBHD", "RBHD")]
    feet = [names.index(n) for n in ("LHEE", "RHEE", "LTOE", "RTOE")]
    errors = poses.marker_errors()[0]
    assert np.isfinite(errors).all() and np.median(errors) < 0.15  # fitted (a generic, uncalibrated set)
    links = list(poses.body.model.link_names)
    assert poses.link_frames[0, links.index("head"), 1, 3] - poses.link_frames[0, links.index("ltoes"), 1, 3] > 1.0
    renderer = SkeletonRenderer(poses.body)
    try:
        picture = renderer.render(poses.link_frames[0], poses.markers[0], model_markers=poses.model_markers[0])
        rows = renderer.project(poses.markers[0])[:, 1]
    finally:
        renderer.close()
    assert rows[head].max() + 100 < rows[feet].min()  # the head drawn well above the feet
    red = (picture[:, :, 0] > 180) & (picture[:, :, 1] < 60) & (picture[:, :, 2] < 60)
    blue = (picture[:, :, 2] > 180) & (picture[:, :, 0] < 80) & (picture[:, :, 1] < 120)
    assert red.sum() > 100 and blue.sum() > 30  # measured markers with their error lines, the model's markers
    columns = renderer.project(poses.markers[0])[:, 0]
    for k in head:  # a measured head marker is drawn where it projects
        r, c = int(round(rows[k])), int(round(columns[k]))
        assert red[max(0, r - 3):r + 4, max(0, c - 3):c + 4].any()


def test_show_pose_takes_a_label_map(tmp_path):
    from primctl import data
    from primctl.mocap.c3d_file import read_c3d_points, write_c3d

    points = read_c3d_points(data.capture("pig_static"))
    renamed = tmp_path / "renamed.c3d"
    write_c3d(renamed, [f"P{k}" for k in range(len(points.names))], points.positions[:50], points.frame_rate,
              up_axis="+z")
    mapping = tmp_path / "labels.toml"
    mapping.write_text("[labels]\n" + "".join(f'P{k} = "{n}"\n' for k, n in enumerate(points.names)))
    result = run_primctl("show", "pose", f"{renamed}@10", "--label-map", mapping, "-o", tmp_path / "p.png")
    assert "marker set plug-in-gait (by its labels): 39 of its 39" in result.stderr
    typo = tmp_path / "typo.toml"
    typo.write_text('[labels]\nP0X = "LFHD"\n')
    refused = run_primctl("show", "pose", f"{renamed}@10", "--label-map", typo, "-o", tmp_path / "q.png",
                          check=False)
    assert refused.returncode == 3 and '"P0X" is not a label of' in refused.stderr


@pytest.mark.parametrize("args, message, status", [
    (["tree", "-o", "t.jpg"], "the following arguments are required: --kb", 2),
    (["tree", "--kb", "{kb}", "-o", "t.jpg"], "written as .svg, .png, .pdf, .dot or .gv", 2),
    # What the knowledge base does not hold: its exit status, as for generate (show made every error a 2).
    (["primitive", "99", "--kb", "{kb}", "-o", "p.gif"], "no primitive 99", 5),
    (["primitive", "one", "--kb", "{kb}", "-o", "p.gif"], "'one' is not a primitive number", 2),
    (["pose", "missing.amc@3", "-o", "p.png"], "missing.amc: no such file", 3),  # an input missing (was 2)
    (["pose", "{amc}", "-o", "p.png"], "FILE@FRAME", 2),
    (["pose", "{amc}@99999", "-o", "p.png"], "has 4579 frames", 2),
])
def test_show_refuses_bad_requests_clearly(learned_kb, tmp_path, args, message, status):
    amc = REPO / "python/primctl/data/cmu/86_01.amc.gz"
    args = [a.format(kb=learned_kb, amc=amc) for a in args]
    result = run_primctl("show", *args, cwd=tmp_path, check=False)
    assert result.returncode == status and message in result.stderr, result.stderr


def _tree_svg_showing(view, element_id: str, timeout: float = 10.0) -> str:
    """The view's tree drawing once it shows element_id (it is redrawn in its own thread)."""
    deadline, svg = time.time() + timeout, ""
    while element_id not in svg and time.time() < deadline:
        svg = urllib.request.urlopen(view.url + "tree.svg", timeout=5).read().decode().replace("&#45;", "-")
    return svg


def test_live_view_serves_the_page_events_and_drawings_without_lcm():
    from primctl.kinematics.body import default_body
    from primctl.view import graphs
    from primctl.view.live import LiveView

    view = LiveView(default_body(), port=0)
    try:
        page = urllib.request.urlopen(view.url, timeout=5).read().decode()
        assert "EventSource" in page
        stream = urllib.request.urlopen(view.url + "events", timeout=5)
        got = []
        reader = threading.Thread(target=lambda: got.extend(stream.readline() for _ in range(8)), daemon=True)
        reader.start()
        view.formed(types.SimpleNamespace(node=1, parent=0, num_members=3, segment=4))
        reader.join(timeout=10)
        assert any(b"new primitive 1" in line for line in got), got
        svg = _tree_svg_showing(view, "tree-node-1")
        assert _fill_of(svg, "tree-node-1") == graphs.FORMED
    finally:
        view.close()


def test_live_view_shows_what_is_recognized_while_moving_and_the_next_primitives():
    from primctl.kinematics.body import default_body
    from primctl.view.live import LiveView

    view = LiveView(default_body(), port=0)
    try:
        page = urllib.request.urlopen(view.url, timeout=5).read().decode()
        assert 'id="current"' in page and 'id="next"' in page
        view.recognizing(types.SimpleNamespace(node=4, probability=0.973, frame=120, start_frame=60))
        view.prediction(types.SimpleNamespace(from_node=4, num_next=2, next_nodes=[5, 2], probabilities=[0.62, 0.2]))
        view.prediction(types.SimpleNamespace(from_node=2, num_next=0, next_nodes=[], probabilities=[]))  # nothing
        # A page opened now is shown the current state at once, and the notices.
        stream = urllib.request.urlopen(view.url + "events", timeout=5)
        lines = []
        reader = threading.Thread(target=lambda: lines.extend(stream.readline() for _ in range(12)), daemon=True)
        reader.start()
        reader.join(timeout=10)
        events = [json.loads(line[len(b"data: "):]) for line in lines if line.startswith(b"data: ")]
        current = [e for e in events if "recognizing" in e and "next" in e]
        assert current and current[-1]["recognizing"] == "recognizing 4 (0.97)"
        assert current[-1]["next"] == "next: 5 (0.62), 2 (0.20)" and current[-1]["node"] == 4
        texts = [e.get("text") for e in events]
        assert "recognizing 4 (0.97) at frame 120" in texts
        assert "next: 5 (0.62), 2 (0.20) (after primitive 4)" in texts
        assert not any("after primitive 2" in (t or "") for t in texts)
    finally:
        view.close()


def test_live_view_draws_the_newest_pose_with_its_markers():

    from PIL import Image

    import primctl_msgs
    from primctl import data
    from primctl.live.replay import marker_message
    from primctl.view.live import LiveView

    body, frames, markers = _default_frames(300)
    # The engine's IK output for that pose: joint frame with the base pose (quaternion w, x, y, z).
    from primctl.kinematics.body import motion_configurations
    from primctl.mocap import read_amc, read_asf
    c = motion_configurations(read_amc(data.recording("86_01")), body, read_asf(data.CMU / "86.asf"))
    r = c.base_rotations[300]
    w = np.sqrt(max(1e-12, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    q = [w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)]
    m = primctl_msgs.joint_frame_t()
    m.frame, m.num_joints, m.names, m.positions = 300, len(body.joint_names), body.joint_names, list(c.joints[300])
    m.base_position, m.base_orientation, m.base_valid = list(c.base_positions[300]), q, True
    view = LiveView(body, port=0)
    try:
        view.marker_frame(marker_message(300, 0, body.marker_names, markers))
        for _ in range(5):  # several frames in a burst: the newest is drawn, the others dropped
            view.joint_frame(m.encode())
        # No page is open: the pose is drawn when asked for.
        picture = np.asarray(Image.open(io.BytesIO(urllib.request.urlopen(view.url + "skeleton.jpg",
                                                                          timeout=60).read())))
        assert picture.shape == (360, 480, 3)
        red = ((picture[:, :, 0] > 170) & (picture[:, :, 1] < 80) & (picture[:, :, 2] < 80)).sum()
        assert red > 30  # the markers are drawn over the body
        assert view.counters["frames_in"] == 5 and view.counters["frames_drawn"] == 1
        snapshot = urllib.request.urlopen(view.url + "skeleton.png").read()
        assert Image.open(io.BytesIO(snapshot)).format == "PNG"
    finally:
        view.close()


def test_live_view_draws_only_while_a_page_is_open_or_a_picture_is_asked_for():
    """Drawing a pose takes 50-90 ms of a core and the tree and graph 50-200 ms, which the engine beside the view
    would miss: a session nobody watches (primctl start without a browser) drew every pose it could before."""
    import primctl_msgs
    from primctl.kinematics.body import default_body
    from primctl.view.live import LiveView

    body = default_body()
    m = primctl_msgs.joint_frame_t()
    m.num_joints, m.names, m.positions = len(body.joint_names), body.joint_names, [0.0] * len(body.joint_names)
    view = LiveView(body, port=0)
    try:
        for frame in range(10):
            m.frame = frame
            view.joint_frame(m.encode())
            view.formed(types.SimpleNamespace(node=frame + 1, parent=0, num_members=2, segment=frame))
            time.sleep(0.1)
        time.sleep(1.0)
        assert view.counters["frames_in"] == 10
        assert view.counters["frames_drawn"] == 0 and view.counters["graph_draws"] == 0
        # Asked for, the newest is drawn then.
        assert urllib.request.urlopen(view.url + "skeleton.jpg", timeout=60).read()[:2] == b"\xff\xd8"
        assert view.counters["frames_drawn"] == 1
        svg = urllib.request.urlopen(view.url + "tree.svg", timeout=60).read().decode().replace("&#45;", "-")
        assert "tree-node-10" in svg and view.counters["graph_draws"] == 1
        # Again, with nothing new: served as drawn.
        urllib.request.urlopen(view.url + "skeleton.jpg", timeout=60).read()
        urllib.request.urlopen(view.url + "graph.svg", timeout=60).read()
        assert view.counters["frames_drawn"] == 1 and view.counters["graph_draws"] == 1
        # A page open: every change is drawn as it comes (the pose up to the view's rate).
        stream = urllib.request.urlopen(view.url + "events", timeout=5)
        threading.Thread(target=lambda: [stream.readline() for _ in range(1000)], daemon=True).start()
        for frame in range(10, 13):
            m.frame = frame
            view.joint_frame(m.encode())
            time.sleep(0.5)
        view.formed(types.SimpleNamespace(node=11, parent=0, num_members=2, segment=10))
        deadline = time.time() + 30
        while (view.counters["frames_drawn"] < 3 or view.counters["graph_draws"] < 2) and time.time() < deadline:
            time.sleep(0.05)
        assert view.counters["frames_drawn"] >= 3 and view.counters["graph_draws"] >= 2
    finally:
        view.close()


def test_a_pose_message_that_does_not_decode_leaves_the_live_view_drawing():
    """The view takes its poses as raw bytes from the bus and decodes the newest in its drawing thread: one that
    did not decode (another program's message on the channel) ended that thread, and no pose was drawn again."""
    import primctl_msgs
    from primctl.kinematics.body import default_body
    from primctl.view.live import LiveView

    body = default_body()
    m = primctl_msgs.joint_frame_t()
    m.frame, m.num_joints, m.names = 7, len(body.joint_names), body.joint_names
    m.positions = [0.0] * len(body.joint_names)
    view = LiveView(body, port=0)
    try:
        view.joint_frame(b"\x00" * 40)
        view.joint_frame(m.encode()[:-3])  # its type's, cut short
        with pytest.raises(urllib.error.HTTPError, match="404"):  # nothing drawn: no pose came that decodes
            urllib.request.urlopen(view.url + "skeleton.png", timeout=60)
        assert "does not decode" in (view.error or "")
        view.joint_frame(m.encode())
        picture = urllib.request.urlopen(view.url + "skeleton.jpg", timeout=60).read()
        assert picture[:2] == b"\xff\xd8" and view.counters["frames_drawn"] == 1
        # The same of a marker message: the pose is drawn without markers.
        view.error = None
        view.marker_frame(b"\x01" * 24)
        view.joint_frame(m.encode())
        picture = urllib.request.urlopen(view.url + "skeleton.jpg", timeout=60).read()
        assert picture[:2] == b"\xff\xd8" and view.counters["frames_drawn"] == 2
        assert "marker message that does not decode" in (view.error or "")
    finally:
        view.close()


def test_live_view_plays_a_learned_primitive_back_as_a_gif(learned_kb):
    from PIL import Image

    from primctl.kinematics.body import default_body
    from primctl.kb.store import open_knowledge_base
    from primctl.view.live import LiveView

    kb = open_knowledge_base(learned_kb)
    restored, channels, rate = kb.restore(), kb.meta("channels"), float(kb.meta("processing_rate"))
    kb.close()
    view = LiveView(default_body(), port=0)
    try:
        view.configure(channels, rate)
        view.start_from(restored)
        gif = urllib.request.urlopen(view.url + "primitive/1.gif", timeout=60).read()
        picture = Image.open(io.BytesIO(gif))
        assert picture.format == "GIF" and picture.n_frames > 10
        assert urllib.request.urlopen(view.url + "primitive/1.gif", timeout=60).read() == gif  # kept
        with pytest.raises(urllib.error.HTTPError, match="404"):
            urllib.request.urlopen(view.url + f"primitive/{len(restored.tree.nodes) + 5}.gif", timeout=10)
        # the tree it continues from is drawn before the engine sends anything
        svg = _tree_svg_showing(view, "tree-node-1")
        assert all(f"tree-node-{n.id}" in svg for n in restored.tree.nodes)
    finally:
        view.close()


def _needs_a_namespace_and_chromium():
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    if shutil.which("chromium") is None:
        if os.environ.get("CI"):
            pytest.fail("Debian's chromium is missing: scripts/setup.sh installs it")
        pytest.skip("needs Debian's chromium")


def test_live_view_in_headless_chromium_shows_notices_and_recolours_the_recognized_node():
    _needs_a_namespace_and_chromium()
    from primctl.view import graphs

    helper = Path(__file__).parent / "helpers" / "live_view.py"
    result = subprocess.run(in_namespace([sys.executable, helper, ARTIFACTS]), capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["exit"] == 0
    history = summary["history"]
    final = history[-1]
    assert "new-primitive" in final["notices"] and "recognized" in final["notices"]
    # Recognized while moving, and the next primitives predicted: shown large while the recording played.
    assert any(re.fullmatch(r"recognizing \d+ \(\d\.\d\d\)", h["current"]) for h in history), final["current"]
    assert any(re.match(r"next: \d+ \(\d\.\d\d\)", h["next"]) for h in history), final["next"]
    assert "recognizing" in final["notices"] and "prediction" in final["notices"]
    # While a recognition is shown, the node it names is drawn orange in the tree and in the graph, and their
    # other nodes are not (a node may be formed and recognized within one sample of the page, so its colour
    # before is not always seen).
    recolored = {"tree": set(), "graph": set()}
    for seen in history:
        named = {int(m.group(1)) for t in seen.get("texts", []) for m in [re.search(r"recognized primitive (\d+)", t)]
                 if m}
        for picture, nodes in recolored.items():
            drawn = {n: fill for n, fill in seen["fills"].items() if n.startswith(f"{picture}-node-")}
            orange = {n for n, fill in drawn.items() if fill == graphs.RECOGNIZED}
            if len(orange) < len(drawn):
                nodes |= {n for n in orange if int(n.rsplit("-", 1)[1]) in named}
    assert recolored["tree"] and recolored["graph"], f"no node named by a recognition drawn orange: {recolored}"
    # The pose was redrawn many times while the recording played.
    versions = [int(h["skeleton"]) for h in history if h["skeleton"]]
    assert versions and versions[-1] - versions[0] > 20
    for shot in summary["screenshots"]:
        assert Path(shot).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and Path(shot).stat().st_size > 20000
    _check_timeline_and_folding(history)


def _check_timeline_and_folding(history):
    """The page's timeline filled with segments in the primitives' colours, and the segments of no primitive
    folded into one counted line, never listed one by one."""
    from primctl.view.palette import NO_PRIMITIVE, PRIMITIVE_COLOURS

    final = history[-1]
    assert len(final["timeline"]) > 5 and set(final["timeline"]) <= set(PRIMITIVE_COLOURS) | {NO_PRIMITIVE}
    assert set(final["timeline"]) & set(PRIMITIVE_COLOURS)
    assert all(h["unfolded"] == 0 for h in history)
    counts = [int(h["folded"]) for h in history if h["folded"]]
    assert counts and counts == sorted(counts)


def _learned_and_named(folder):
    """A knowledge base learned from 86_09 whose primitives are named after the labels (eval --apply-names)."""
    from primctl import data
    from primctl.kb.store import open_knowledge_base

    kb, report = folder / "named.sqlite", folder / "named.json"
    run_primctl("learn", data.recording("86_09"), "--kb", kb, "--report", report)
    run_primctl("eval", report, "--labels", data.CMU / "86.segments.txt", "--apply-names", "--kb", kb)
    store = open_knowledge_base(kb)
    names = store.names()
    store.close()
    assert names
    return kb, names


def test_live_view_in_headless_chromium_names_the_current_primitive_and_plays_a_clicked_one(tmp_path):
    _needs_a_namespace_and_chromium()
    kb, names = _learned_and_named(tmp_path)
    helper = Path(__file__).parent / "helpers" / "live_view.py"
    result = subprocess.run(in_namespace([sys.executable, helper, ARTIFACTS, kb]), capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["exit"] == 0, summary["stdout"]
    history = summary["history"]
    # The current primitive is shown large by its name when it has one (the knowledge base's).
    shown = {h["primitive"] for h in history}
    assert shown & set(names.values()), shown
    _check_timeline_and_folding(history)
    # Playback: progress shown while the motion is drawn, then the GIF plays.
    playback = summary["clicked"]["playback"]
    assert playback[-1]["gif"] and not playback[-1]["bar"]
    assert any(p["bar"] and (p["status"].startswith("drawing frame") or p["status"].startswith("generating"))
               for p in playback[:-1])
    assert Path(summary["clicked"]["shot"]).stat().st_size > 20000


def test_an_open_page_shows_the_next_session_alone_once_its_view_is_served_again():
    """A page left open while `primctl start` ends and is run again on the same port (the engine died, the
    session was stopped) reconnects to the new view: it shows that session's tree and notices, not the old
    session's tree (the new drawings' versions start at 1 again, below those the page had drawn) nor its notices
    beside the new ones (a view sends every notice so far to a page that connects)."""
    _needs_a_namespace_and_chromium()
    helper = Path(__file__).parent / "helpers" / "view_reconnect.py"
    result = subprocess.run(in_namespace([sys.executable, helper]), capture_output=True, text=True, timeout=300,
                            cwd=helper.parent)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    seen = json.loads(result.stdout.strip().splitlines()[-1])
    before, after = seen["before"], seen["after"]
    assert before["tree"] == ["tree-node-0", "tree-node-1", "tree-node-2", "tree-node-3"], before
    assert [t.split("  ", 1)[1] for t in before["texts"]] == [f"new primitive {n} (under 0, from 3 segments)"
                                                              for n in (3, 2, 1)], before
    assert after["tree"] == ["tree-node-0", "tree-node-1"], after
    assert [t.split("  ", 1)[1] for t in after["texts"]] == ["new primitive 1 (under 0, from 3 segments)"], after


def test_an_isolated_session_serves_its_live_view_on_this_machines_loopback():
    import re

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    session = subprocess.Popen([sys.executable, "-m", "primctl.cli", "start", "--isolated", "--speed", "4",
                                "--url", "udpm://239.255.76.67:7667?ttl=0", "--quiet", "--view-port", "0"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = re.search(r"live view: (http://127\.0\.0\.1:\d+/)", session.stdout.readline()).group(1)
        seen, deadline = {}, time.time() + 60
        while session.poll() is None and time.time() < deadline and seen.get("segments", 0) < 3:
            try:  # from outside the namespace the session runs in
                seen = json.load(urllib.request.urlopen(url + "status.json", timeout=2))
            except OSError:
                pass
            time.sleep(0.3)
        assert seen.get("segments", 0) >= 3 and seen["state"] == "running", seen
        out, err = session.communicate(timeout=120)
    finally:
        if session.poll() is None:
            session.kill()
    assert session.returncode == 0, err[-2000:]
    assert "session: 4579 frames sent" in out



def test_an_isolated_session_that_refuses_its_input_tells_no_live_view_address(tmp_path):
    # The view's address was printed by the command that made the namespace, before the session inside it read
    # its input: a robot without its map was refused (exit 3) after "live view: http://..." was shown.
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    robot = tmp_path / "bare.urdf"
    robot.write_text('<robot name="bare"><link name="base"/></robot>')
    result = subprocess.run([sys.executable, "-m", "primctl.cli", "start", "--isolated", "--robot", str(robot),
                             "--view-port", "0"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 3, result.stderr
    assert "no retarget map beside it" in result.stderr
    assert "live view" not in result.stdout + result.stderr

def test_body_side_reads_the_side_from_cmu_bvh_and_robot_link_names():
    from primctl.view.skeleton import body_side

    assert [body_side(n) for n in ("lfemur", "rhumerus_rz_link", "ltoes_end", "rclavicle", "lowerback", "root",
                                   "thorax_ry_link", "head")] == ["left", "right", "left", "right", None, None, None,
                                                                  None]
    assert [body_side(n) for n in ("LeftUpLeg", "RightHand", "leg_left_1_link", "arm_right_3_link", "l_hip_1",
                                   "r_shoulder_2", "left_knee_link", "Spine", "torso_2_link")] == [
        "left", "right", "left", "right", "left", "right", "left", None, None]


def test_left_and_right_limbs_are_drawn_in_their_own_colours():
    from primctl.view.skeleton import SkeletonRenderer

    body, frames, _ = _default_frames(300)
    renderer = SkeletonRenderer(body, 320, 240, supersample=1)
    try:
        picture = renderer.render(frames).astype(int)
        names = list(body.model.link_names)
        middles = {side: (frames[names.index(f"{side}tibia"), :3, 3] + frames[names.index(f"{side}femur"), :3, 3]) / 2
                   for side in "lr"}
        where = {side: renderer.project(point[None, :])[0] for side, point in middles.items()}
    finally:
        renderer.close()
    r, g, b = picture[:, :, 0], picture[:, :, 1], picture[:, :, 2]
    teal = (b > 1.5 * r) & (g > 1.5 * r)   # LEFT_BONE, lit or shaded
    amber = (r > 2 * b) & (g > 1.3 * b)    # RIGHT_BONE
    assert teal.sum() > 150 and amber.sum() > 150
    for side, colour in (("l", teal), ("r", amber)):
        col, row = (int(v) for v in where[side])
        assert colour[row - 4:row + 5, col - 4:col + 5].any(), side  # each thigh in its side's colour


class _Events:
    """The live view's event stream read over HTTP in a thread: the (event, data) pairs so far."""

    def __init__(self, view):
        self.stream = urllib.request.urlopen(view.url + "events", timeout=10)
        self.seen = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        event = None
        try:
            for line in self.stream:
                if line.startswith(b"event: "):
                    event = line[len(b"event: "):].strip().decode()
                elif line.startswith(b"data: "):
                    self.seen.append((event, json.loads(line[len(b"data: "):])))
        except (OSError, ValueError):
            pass

    def wait(self, predicate, timeout=10.0):
        deadline = time.time() + timeout
        while time.time() < deadline:
            found = [data for event, data in list(self.seen) if predicate(event, data)]
            if found:
                return found
            time.sleep(0.02)
        raise AssertionError(f"not sent within {timeout} s; sent: {self.seen[-10:]}")


def _view_knowing_walk_as_4():
    """A live view started from an empty knowledge base that names primitive 4 "walk"."""
    from primctl.kinematics.body import default_body
    from primctl.view.live import LiveView

    view = LiveView(default_body(), port=0)
    view.start_from(types.SimpleNamespace(tree=types.SimpleNamespace(nodes=[]), graph=types.SimpleNamespace(
        edges=[]), names={4: "walk"}))
    return view


def _segment(number, start, end, node, learned=True):
    return types.SimpleNamespace(segment=number, start_frame=start, end_frame=end, node=node, learned=learned,
                                 recognized=bool(node), distance=1.0, decided_frame=end)


def test_live_view_folds_the_segments_of_no_primitive_and_keeps_a_minute_of_segments_by_primitive():
    from primctl.kinematics.body import default_body
    from primctl.view.live import TIMELINE_SECONDS, LiveView
    from primctl.view.palette import NO_PRIMITIVE, primitive_colour

    view = LiveView(default_body(), port=0)
    try:
        view.configure([], 30.0, input_rate=100.0)
        events = _Events(view)
        ends = [(k * 1000, (k + 1) * 1000) for k in range(9)]  # 10 s each at 100 frames/s
        nodes = [0, 0, 3, 0, 5, 3, 0, 5, 0]
        for number, ((start, end), node) in enumerate(zip(ends, nodes)):
            view.segment(_segment(number, start, end, node))
        # No notice per segment of no primitive: one line counting them, saying the latest.
        folded = events.wait(lambda e, d: e == "folded" and d["count"] == 5)[-1]
        assert folded["latest"] == "segment 8: frames 8000-9000 -> no primitive yet"
        texts = [d["text"] for e, d in events.seen if e == "notice"]
        assert not any("no primitive yet" in t for t in texts)
        assert texts == [f"segment {n}: frames {s}-{e} -> primitive {node}"
                         for n, ((s, e), node) in enumerate(zip(ends, nodes)) if node]
        # The timeline: the segments of the last minute of the stream (older ones gone), each in its colour.
        timeline = events.wait(lambda e, d: e == "timeline" and d["segments"][-1]["segment"] == 8)[-1]
        assert timeline["to"] == 90.0 and timeline["from"] == 90.0 - TIMELINE_SECONDS
        kept = [s["segment"] for s in timeline["segments"]]
        assert kept == [2, 3, 4, 5, 6, 7, 8]  # segment 2 ends at 30 s, the start of the minute
        assert [s["colour"] for s in timeline["segments"]] == [
            primitive_colour(3), NO_PRIMITIVE, primitive_colour(5), primitive_colour(3), NO_PRIMITIVE,
            primitive_colour(5), NO_PRIMITIVE]
        assert timeline["segments"][0]["start"] == 20.0 and timeline["segments"][0]["end"] == 30.0
        # A page opened now gets the folded line and the timeline at once.
        late = _Events(view)
        late.wait(lambda e, d: e == "folded" and d["count"] == 5)
        late.wait(lambda e, d: e == "timeline" and len(d["segments"]) == 7)
    finally:
        view.close()


def test_live_view_keeps_a_minute_of_segments_when_the_stream_starts_again_from_frame_zero():
    # A listening session outlives its sources: a lab's bridge restarted, `primctl replay` run again, each
    # numbering its frames from 0. The timeline kept every segment after the first restart (the oldest ones, of
    # higher frame numbers, never fell out of the minute), sent them all on every new segment and drew the
    # streams on top of each other.
    from primctl.kinematics.body import default_body
    from primctl.view.live import TIMELINE_SECONDS, LiveView

    view = LiveView(default_body(), port=0)
    try:
        view.configure([], 30.0, input_rate=100.0)
        events = _Events(view)
        number = 0
        for _ in range(4):  # four streams of two minutes, 10 s segments, each numbered from frame 0
            for k in range(12):
                view.segment(_segment(number, k * 1000, (k + 1) * 1000, 3))
                number += 1
        timeline = events.wait(lambda e, d: e == "timeline" and d["segments"][-1]["segment"] == number - 1)[-1]
        kept = [s["segment"] for s in timeline["segments"]]
        assert kept == list(range(number - 7, number))  # the last minute (and the segment ending at its start)
        assert timeline["to"] - timeline["from"] == TIMELINE_SECONDS
        # Drawn one after the other, newest at the right edge: stream time goes on across the restarts.
        starts = [s["start"] for s in timeline["segments"]]
        assert starts == sorted(starts) and timeline["segments"][-1]["end"] == timeline["to"]
        assert all(s["end"] - s["start"] == 10.0 for s in timeline["segments"])
        assert timeline["segments"][0]["end"] == timeline["from"]
    finally:
        view.close()


def test_live_view_shows_the_current_primitive_large_by_its_name_while_recognizing_and_when_placed():
    from primctl.view.palette import primitive_colour

    view = _view_knowing_walk_as_4()
    try:
        events = _Events(view)
        view.recognizing(types.SimpleNamespace(node=4, probability=0.91, frame=120, start_frame=60))
        current = events.wait(lambda e, d: e == "current" and d["primitive"])[-1]
        assert current["primitive"] == {"node": 4, "name": "walk", "colour": primitive_colour(4),
                                        "how": "recognizing", "probability": 0.91}
        assert current["recognizing"] == 'recognizing 4 "walk" (0.91)'
        # A segment that ended before the motion being recognized began is placed: the recognition stays current.
        view.recognizing(types.SimpleNamespace(node=4, probability=0.95, frame=320, start_frame=300))
        view.segment(_segment(6, 0, 250, 6))
        events.wait(lambda e, d: e == "current" and d["placed"] == "last segment: primitive 6")
        assert all(d["primitive"]["node"] == 4 for e, d in events.seen if e == "current" and d["primitive"])
        view.segment(_segment(7, 250, 400, 6))
        current = events.wait(lambda e, d: e == "current" and (d["primitive"] or {}).get("node") == 6)[-1]
        assert current["primitive"]["how"] == "placed" and current["primitive"]["name"] is None
        assert current["placed"] == "last segment: primitive 6"
        view.prediction(types.SimpleNamespace(from_node=6, num_next=1, next_nodes=[4], probabilities=[0.7]))
        assert events.wait(lambda e, d: e == "notice" and d["kind"] == "prediction")[-1]["text"] == \
            'next: 4 "walk" (0.70) (after primitive 6)'
        # The page learns the knowledge base's names when it opens (to title a playback by them).
        assert _Events(view).wait(lambda e, d: e == "names")[-1] == {"4": "walk"}
    finally:
        view.close()


def test_live_view_events_give_a_named_primitives_name_beside_its_number():
    # The notices and the recognition in "current" carried the primitive's number alone (the name only inside
    # the text): a tool reading /events had to parse the text for it. "name" goes beside "node", as in the
    # timeline's segments and the current primitive: the knowledge base's name, null when it has none.
    view = _view_knowing_walk_as_4()
    try:
        events = _Events(view)
        view.recognizing(types.SimpleNamespace(node=4, probability=0.91, frame=120, start_frame=60))
        current = events.wait(lambda e, d: e == "current" and d["node"] == 4)[-1]
        assert current["name"] == "walk" and current["recognizing"] == 'recognizing 4 "walk" (0.91)'
        view.segment(_segment(7, 0, 250, 4))
        view.segment(_segment(8, 250, 400, 6))
        view.prediction(types.SimpleNamespace(from_node=6, num_next=1, next_nodes=[4], probabilities=[0.7]))
        events.wait(lambda e, d: e == "notice" and d["kind"] == "prediction")
        for stream in (events, _Events(view)):  # as they were sent, and a late page's backlog
            stream.wait(lambda e, d: e == "notice" and d["kind"] == "prediction")
            notices = [d for e, d in list(stream.seen) if e == "notice"]
            said = [(d["kind"], d["node"], d["name"]) for d in notices]
            assert said == [("recognizing", 4, "walk"), ("segment", 4, "walk"), ("segment", 6, None),
                            ("prediction", 6, None)]
            assert all(set(d) == {"kind", "text", "node", "name", "time"} for d in notices)
            assert notices[1]["text"] == 'segment 7: frames 0-250 -> primitive 4 "walk"'
        view.recognizing(types.SimpleNamespace(node=6, probability=0.8, frame=420, start_frame=400))
        current = events.wait(lambda e, d: e == "current" and d["node"] == 6)[-1]
        assert current["name"] is None and current["primitive"]["node"] == 6
    finally:
        view.close()


def test_live_view_playback_tells_its_progress_then_serves_the_gif(learned_kb):
    from PIL import Image

    from primctl.kinematics.body import default_body
    from primctl.view.live import LiveView

    kb = open_knowledge_base_for_view(learned_kb)
    view = LiveView(default_body(), port=0)
    try:
        view.configure(kb["channels"], kb["rate"])
        view.start_from(kb["restored"])
        progress = lambda node: json.loads(urllib.request.urlopen(view.url + f"primitive/{node}.json").read())
        assert progress(1)["state"] == "none"
        assert progress(10 ** 6)["state"] == "unknown"
        seen = []
        reader = threading.Thread(target=lambda: seen.append(
            urllib.request.urlopen(view.url + "primitive/1.gif", timeout=120).read()))
        reader.start()
        states = []
        while reader.is_alive():
            states.append(progress(1))
            time.sleep(0.05)
        reader.join()
        frames = Image.open(io.BytesIO(seen[0])).n_frames
        drawing = [s for s in states if s["state"] == "drawing"]
        assert drawing and all(s["total"] == frames and 0 <= s["done"] <= frames for s in drawing)
        assert [s["done"] for s in drawing] == sorted(s["done"] for s in drawing)
        # then the GIF is written, every frame drawn
        phases = [s["state"] for s in states if s["state"] in ("drawing", "encoding")]
        assert "encoding" in phases and phases == sorted(phases)  # drawing < encoding, in this order
        assert all(s["done"] == frames for s in states if s["state"] == "encoding")
        assert progress(1) == {"state": "ready", "done": frames, "total": frames, "error": None}
        with pytest.raises(urllib.error.HTTPError, match="400"):
            urllib.request.urlopen(view.url + "primitive/x.json")
    finally:
        view.close()


def open_knowledge_base_for_view(path):
    from primctl.kb.store import open_knowledge_base

    kb = open_knowledge_base(path)
    try:
        return {"restored": kb.restore(), "channels": kb.meta("channels"), "rate": float(kb.meta("processing_rate"))}
    finally:
        kb.close()


def test_the_live_page_has_the_current_primitive_the_timeline_the_folded_line_and_the_playback_progress():
    from importlib import resources

    page = resources.files("primctl.view").joinpath("live.html").read_text()
    for element in ('id="primitive-name"', 'id="primitive-swatch"', 'id="timeline"', 'id="playback-progress"',
                    'id="playback-status"', 'id="limbs"', 'id="current"'):
        assert element in page, element
    for listener in ('"timeline"', '"folded"', '"current"', '"names"'):
        assert f"events.addEventListener({listener}" in page, listener
    assert '"/primitive/" + node + ".json"' in page  # the progress polled while the GIF is made


def test_the_live_view_s_status_says_how_the_ik_fits_a_marker_stream():
    # The view's status (its page's line, /status.json) said nothing of the fit: a stream of markers in the
    # wrong unit or missing a limb showed "running: 1800 frames" while every frame was a poor fit.
    import primctl_msgs
    from primctl.kinematics.body import default_body
    from primctl.live.replay import marker_message
    from primctl.view.live import LiveView

    m = primctl_msgs.engine_status_t()
    m.state, m.frames, m.ik_failures, m.ik_poor_fits = "running", 1800, 120, 1800
    m.ik_worst_marker, m.ik_max_error_mm = "RHEE", 902913.04
    view = LiveView(default_body(), port=0)
    try:
        view.status(m, 120.0)
        assert "ik" not in view.status_fields  # (no marker frame yet: joint input shows none)
        view.marker_frame(marker_message(0, 0, ["head"], np.array([[0.1, 1.7, 0.2]])))
        view.status(m, 120.0)
        served = json.load(urllib.request.urlopen(view.url + "status.json", timeout=5))
        assert served["ik"] == {"not_fitted": 120, "poor_fits": 1800, "last_worst_marker": "RHEE",
                                "last_max_error_mm": 902913.0}, served
    finally:
        view.close()


def test_a_named_primitives_pictures_are_captioned_with_its_name(learned_kb, tmp_path):
    """`show primitive` captions every frame with the primitive; a named one (`kb name`) is called by its name
    there, as in the tree, the graph, kb info and the live view's playback (it was "primitive 4" alone), on the
    human body and on a robot."""
    from primctl import data
    from primctl.kb.generation import leaves_below
    from primctl.kb.store import open_knowledge_base
    from primctl.kinematics.robots import load_robot
    from primctl.view.poses import primitive_poses
    from primctl.view.robot_poses import robot_primitive_poses

    kb_path = tmp_path / "named.sqlite"
    shutil.copy(learned_kb, kb_path)
    kb = open_knowledge_base(kb_path)
    primitive = leaves_below(kb.restore().tree, 0)[0]
    kb.close()
    assert primitive_poses(kb_path, primitive).label == f"primitive {primitive}"
    run_primctl("kb", "name", kb_path, primitive, "walk")
    assert primitive_poses(kb_path, primitive).label == f'primitive {primitive} "walk"'

    robot_kb = tmp_path / "talos.sqlite"
    run_primctl("learn", data.recording("86_01"), "--robot", "talos", "--kb", robot_kb)
    kb = open_knowledge_base(robot_kb)
    primitive = leaves_below(kb.restore().tree, 0)[0]
    kb.close()
    run_primctl("kb", "name", robot_kb, primitive, "walk")
    poses = robot_primitive_poses(robot_kb, primitive, load_robot("talos"))
    assert poses.label == f'talos primitive {primitive} "walk"'


def test_the_live_views_playback_is_the_primitives_generated_motion(learned_kb):
    """docs/generation.md: `generate`, `show primitive`, the live view's playback and `sequence --export` generate
    a primitive the same way (its medoid exemplar warped to its states' mean durations). The playback drew the
    state-means baseline instead (each state's mean held and smoothed: another length, a walk nearly still):
    its GIF has the generated motion's frames, for every node the engine's state gives it, a group too."""
    from PIL import Image

    from primctl.kb.generation import generate_primitive
    from primctl.kb.store import open_knowledge_base
    from primctl.kinematics.body import default_body
    from primctl.view.live import LiveView

    kb = open_knowledge_base(learned_kb)
    restored, channels, rate = kb.restore(), kb.meta("channels"), float(kb.meta("processing_rate"))
    kb.close()
    leaf = next(n.id for n in restored.tree.nodes if n.id and not n.children)
    group = next(n.id for n in restored.tree.nodes if n.id and n.children)
    view = LiveView(default_body(), port=0)
    try:
        view.configure(channels, rate)
        view.start_from(restored)
        for node in (leaf, group):
            gif = Image.open(io.BytesIO(urllib.request.urlopen(view.url + f"primitive/{node}.gif", timeout=60).read()))
            generated = generate_primitive(learned_kb, node, groups=True)
            assert generated.method == "exemplars"
            assert gif.n_frames == len(generated.frames), node
    finally:
        view.close()


def test_a_primitive_that_travels_is_drawn_whole_in_every_frame(learned_kb):
    """`show primitive` (and the live view's playback) keep the camera on the motion's mean pelvis position: a
    walking primitive that covers a metre and a half came so close to the camera at its start that its legs left
    the picture (3 of 6 frames of docs/images/primitive-strip.png). The camera now stands back as far as the whole
    motion needs: every link of every frame lies within the picture, for every primitive of the knowledge base."""
    from primctl.kb.generation import leaves_below
    from primctl.kb.store import open_knowledge_base
    from primctl.kinematics.body import default_body
    from primctl.view.poses import primitive_poses
    from primctl.view.show import animate
    from primctl.view.skeleton import SkeletonRenderer

    kb = open_knowledge_base(learned_kb)
    leaves = leaves_below(kb.restore().tree, 0)
    kb.close()
    body = default_body()
    travelled = {}
    for primitive in leaves:
        poses = primitive_poses(learned_kb, primitive, body)
        pelvis = poses.link_frames[:, 0, :3, 3]
        travelled[primitive] = float(np.ptp(pelvis[:, [0, 2]], axis=0).max())
        renderer = SkeletonRenderer(body, 240, 180, supersample=1)
        try:
            animate(poses, body, renderer, frames=[0])  # (the camera is set for the whole motion)
            points = poses.link_frames[:, :, :3, 3].reshape(-1, 3)
            pixels = renderer.project(points)
        finally:
            renderer.close()
        inside = (pixels[:, 0] >= 0) & (pixels[:, 0] < 240) & (pixels[:, 1] >= 0) & (pixels[:, 1] < 180)
        assert inside.all(), (primitive, travelled[primitive], pixels[~inside][:5])
    assert max(travelled.values()) > 1.0  # (one of them walks: the case that left the picture)


def test_a_replayed_recordings_joint_frames_carry_its_root_so_the_live_body_jumps_lands_and_travels():
    """`start --source FILE.amc` and `replay FILE.amc` sent the recording's channels without a base pose: the live
    view and Foxglove (JointFramePoser) then held the pelvis at the first frame's height, at the origin, so that
    86_01's body never left the ground in its jump and landed 23 cm above the floor (frame 1100, a crouch), and it
    walked on the spot. The frames carry the recording's root pose now, as `show pose FILE@N` places the body: the
    pelvis within 1 cm of it, the lowest point on the floor where the recording's is."""
    from primctl import data
    from primctl.kinematics.body import default_body, forward, motion_configurations
    from primctl.live.replay import replay
    from primctl.mocap import read_asf
    from primctl.sources import MarkerOptions, Recording
    from primctl.view.poses import JointFramePoser

    import primctl_msgs

    class Bus:
        def __init__(self):
            self.sent = []

        def publish(self, channel, data):
            self.sent.append(primctl_msgs.joint_frame_t.decode(data))

    recording = Recording(data.recording("86_01"), MarkerOptions())
    bus = Bus()
    replay(bus, recording, speed=1000.0, angle_scale=np.pi / 180, limit=3001)
    body = default_body()
    c = motion_configurations(recording.motion, body, read_asf(data.CMU / "86.asf"))
    recorded, _ = forward(body, c)
    poser = JointFramePoser(body)
    for frame in (0, 1000, 1100, 3000):  # standing, in the air, landed in a crouch, walking 1.3 m away
        m = bus.sent[frame]
        live = poser.link_frames(list(m.names), list(m.positions), *((m.base_position, m.base_orientation)
                                                                     if m.base_valid else (None, None)))
        assert np.abs(live[0, :3, 3] - recorded[frame][0, :3, 3]).max() < 0.01, frame
        assert abs(live[:, 1, 3].min() - recorded[frame][:, 1, 3].min()) < 0.01, frame
    # (the channels as before: the recording's values in radians, which the engine learns from)
    np.testing.assert_array_equal([m.positions for m in bus.sent[:5]], recording.motion.frames[:5] * (np.pi / 180))
