"""Generating a primitive's motion (kb/generation.py, hmm/exemplar_generation.hpp) and the GIF it plays as
(view/skeleton.py): the medoid exemplar warped to the mean state durations, with root motion, against the
state-means baseline; the GIF's frame delays."""

import io
import json

import numpy as np
import pytest

from primctl import _core, data
from primctl.kb.generation import ROOT_TRANSLATION, generate_primitive
from primctl.kb.store import open_knowledge_base
from primctl.view.skeleton import gif_bytes, gif_durations


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    from primctl import data
    from primctl.config import Config
    from primctl.pipeline.runs import learn_files

    kb = tmp_path_factory.mktemp("generation") / "kb.sqlite"
    _, _, handle = learn_files([data.recording("86_01")], Config(), kb_path=str(kb), quiet=True)
    handle.close()
    opened = open_knowledge_base(kb)
    try:
        restored = opened.restore()
        scale = float(opened.meta("angle_scale"))
    finally:
        opened.close()
    primitives = [n.id for n in restored.tree.nodes
                  if n.id != 0 and restored.tree.is_leaf(n.id) and len(n.members) >= 2]
    assert primitives, "86_01 gives primitives of several exemplars"
    return kb, restored, scale, primitives


def _mean_speed(frames):
    return float(np.abs(np.diff(frames, axis=0)).mean())


def test_generated_motion_keeps_the_exemplars_dynamics_where_state_means_do_not(learned):
    # Measured against the exemplars other than the medoid (the generated motion is the medoid's, warped): as close
    # by DTW as the state means, which average the exemplars' poses, and as lively as the exemplars, which the
    # state means are not (held poses, blurred in between).
    kb, restored, scale, primitives = learned
    ratios, livelier = [], 0
    for primitive in primitives:
        exemplars = [np.asarray(e.data) for e in restored.tree.node(primitive).members]
        others = [e for k, e in enumerate(exemplars) if k != _core.medoid_exemplar(exemplars)]
        motion = generate_primitive(kb, primitive)
        means = generate_primitive(kb, primitive, method="state-means")
        assert motion.method == "exemplars" and means.method == "state-means"
        features = motion.frames[:, :means.frames.shape[1]] * scale  # (the kernels' units, as the exemplars)
        ours = np.mean([_core.dtw_distance(features, e) for e in others])
        baseline = np.mean([_core.dtw_distance(means.frames * scale, e) for e in others])
        ratios.append(ours / baseline)
        speed = np.mean([_mean_speed(e) for e in exemplars])
        livelier += abs(np.log(_mean_speed(features) / speed)) < abs(np.log(_mean_speed(means.frames * scale) / speed))
        lengths = [len(e) for e in exemplars]
        assert 0.5 * min(lengths) <= len(features) <= 1.5 * max(lengths)  # the exemplars' tempo
    assert np.median(ratios) < 1.2, ratios
    assert livelier >= 0.75 * len(primitives), (livelier, len(primitives))


def test_generated_motion_carries_the_root_motion_of_its_source(learned):
    kb, restored, scale, primitives = learned
    travelled = []
    for primitive in primitives:
        motion = generate_primitive(kb, primitive)
        assert motion.note == "", motion.note
        assert motion.channels[-6:] == ["root.tx", "root.ty", "root.tz", "root.rx", "root.ry", "root.rz"]
        assert not any(name.startswith("root.") for name in motion.channels[:-6])
        columns = [motion.channels.index(name) for name in ROOT_TRANSLATION]
        root = motion.frames[:, columns]
        assert abs(root[0, 0]) < 1.0 and abs(root[0, 2]) < 1.0  # (horizontally from where its segment starts)
        travelled.append(float(np.linalg.norm(root[-1, [0, 2]] - root[0, [0, 2]])))
        # Angles are scaled by the knowledge base's angle scale, the root's translation is not.
        angles = motion.angles(scale)
        np.testing.assert_array_equal(angles[:, columns], root)
        np.testing.assert_allclose(angles[:, 0], motion.frames[:, 0] * scale)
    assert max(travelled) > 2.0  # some primitive of 86_01 walks (AMC units: about 5.6 cm each)


def test_root_motion_is_left_out_with_a_note_when_its_source_is_gone(learned, tmp_path):
    import shutil
    import sqlite3

    kb, _, _, primitives = learned
    copy = tmp_path / "kb.sqlite"
    shutil.copy(kb, copy)
    db = sqlite3.connect(copy)
    db.execute("UPDATE segments SET source = ?", (str(tmp_path / "moved.amc"),))
    db.commit()
    db.close()
    motion = generate_primitive(copy, primitives[0])
    assert "no root motion" in motion.note and "moved.amc" in motion.note
    assert not any(name.startswith("root.") for name in motion.channels)


def test_root_motion_left_out_of_a_bus_recordings_primitive_says_so_without_misleading_advice(learned, tmp_path):
    """A knowledge base learned from a recording of the bus (`start --source x.mcap`): its segments' source is the
    MCAP file, which generation does not read root motion from. The note gave the file reader's advice for the
    command at hand ("not a motion capture file: replay it into the engine with primctl start --source"), which is
    how the knowledge base was made, not what `generate` can do; it says what the source is and that the motion
    goes on without the root."""
    import shutil
    import sqlite3

    from mcap.writer import Writer

    kb, _, _, primitives = learned
    recording = tmp_path / "session.mcap"
    with open(recording, "wb") as handle:
        writer = Writer(handle)
        writer.start()
        writer.finish()
    copy = tmp_path / "kb.sqlite"
    shutil.copy(kb, copy)
    db = sqlite3.connect(copy)
    db.execute("UPDATE segments SET source = ?", (str(recording),))
    db.commit()
    db.close()
    motion = generate_primitive(copy, primitives[0])
    assert not any(name.startswith("root.") for name in motion.channels)
    assert motion.note.startswith("no root motion: ") and "session.mcap" in motion.note, motion.note
    assert "a recording of the bus" in motion.note and "replay it" not in motion.note, motion.note


def test_generate_without_smoothing_does_what_its_help_says(learned, tmp_path):
    # `generate --help` said "(default 2)", where generation low-passes only when --smoothing is given
    # (docs/generation.md): leaving the option out gave the motion of --smoothing 0, not of --smoothing 2.
    from conftest import run_primctl

    kb, _, _, primitives = learned
    outputs = {}
    for option in ([], ["--smoothing", "0"], ["--smoothing", "2"]):
        path = tmp_path / f"p{len(outputs)}.csv"
        run_primctl("generate", "--kb", kb, "--primitive", primitives[0], "-o", path, *option)
        outputs[" ".join(option)] = path.read_text()
    assert outputs[""] == outputs["--smoothing 0"] != outputs["--smoothing 2"]
    usage = " ".join(run_primctl("generate", "--help").stdout.split())
    assert "(default 2)" not in usage and "default: none" in usage


def test_a_walk_that_ends_before_its_steps_says_why(learned):
    # `sequence --sample 3` from a primitive with no transition out printed that primitive alone, with exit 0
    # and nothing saying that none of the 3 transitions asked for were taken.
    from conftest import run_primctl

    kb, restored, _, _ = learned
    sources = {edge.from_ for edge in restored.graph.edges}
    dead_end = next(node for node in restored.graph.nodes if node not in sources)
    result = run_primctl("sequence", "--kb", kb, "--from", dead_end, "--sample", 3)
    assert result.stdout.split()[0] == str(dead_end) and "->" not in result.stdout
    assert f"note: the walk ends at {dead_end} after 0 of the 3 transitions asked for: no transition out of it " \
           f"has been learned" in result.stderr
    start = next(iter(sources))
    walked = run_primctl("sequence", "--kb", kb, "--from", start, "--sample", 1)
    assert walked.stdout.count("->") == 1 and "note: the walk ends" not in walked.stderr


def test_a_long_walk_exported_lists_its_primitives_once(learned, tmp_path):
    # `sequence --sample 10000 --export` listed all 10,001 primitive numbers again in its status line on stderr,
    # after printing the sequence on stdout.
    from conftest import run_primctl

    kb, restored, _, _ = learned
    start = next(iter({edge.from_ for edge in restored.graph.edges}))
    out = tmp_path / "walk.csv"
    result = run_primctl("sequence", "--kb", kb, "--from", start, "--sample", 40, "--seed", 1, "--export", out)
    walked = [int(n) for n in result.stdout.replace("->", " ").split() if n.isdigit()]
    assert out.exists() and len(walked) > 12, result.stdout
    wrote = next(line for line in result.stderr.splitlines() if line.startswith(f"wrote {out}"))
    assert f"({len(walked)} in all, listed on stdout)" in wrote
    listed = wrote.split("primitives ", 1)[1].split(" (", 1)[0]
    assert len(listed.split()) <= 12 and listed.startswith(" ".join(map(str, walked[:8])))


def test_an_unknown_method_is_refused(learned):
    kb, _, _, primitives = learned
    with pytest.raises(ValueError, match="generation method must be one of exemplars, state-means"):
        generate_primitive(kb, primitives[0], method="medoid")


@pytest.mark.parametrize("rate,count", [(30.0, 90), (30.0, 7), (24.0, 48), (25.0, 10)])
def test_gif_delays_add_up_to_the_motions_duration(rate, count):
    from PIL import Image

    durations = gif_durations(count, rate)
    assert all(d % 10 == 0 for d in durations)  # whole hundredths, as a GIF stores them
    assert abs(sum(durations) - 1000.0 * count / rate) <= 5.0
    # Written and read back: Pillow gives each frame's delay.
    frames = [np.full((8, 8, 3), 20 * k % 255, np.uint8) for k in range(count)]
    gif = Image.open(io.BytesIO(gif_bytes(frames, rate)))
    shown = []
    for k in range(gif.n_frames):
        gif.seek(k)
        shown.append(gif.info["duration"])
    assert abs(sum(shown) - 1000.0 * count / rate) <= 5.0, (shown, rate)


def test_exported_angles_are_degrees_whether_the_knowledge_base_learned_degrees_or_radians(tmp_path):
    # A knowledge base learned from markers holds the IK's radians, one learned from AMC files degrees: the CSV
    # export wrote each in its own unit under the same column names, and nothing said which.
    from conftest import run_primctl
    from primctl import data

    for kb, extra in (("amc.sqlite", []), ("ik.sqlite", ["--virtual-markers"])):
        run_primctl("learn", data.recording("86_01"), *extra, "--kb", tmp_path / kb, "--report", tmp_path / "r.json")
        report = json.loads((tmp_path / "r.json").read_text())
        primitive = next(n["id"] for n in report["nodes"] if n["primitive"])
        motion = generate_primitive(tmp_path / kb, primitive)
        result = run_primctl("generate", "--kb", tmp_path / kb, "--primitive", primitive, "-o", tmp_path / "p.csv")
        assert "(degrees)" in result.stderr
        header = (tmp_path / "p.csv").read_text().splitlines()[0].split(",")
        written = np.loadtxt(tmp_path / "p.csv", delimiter=",", skiprows=1, usecols=range(1, len(header) - 2))
        angles = [k for k, name in enumerate(motion.channels) if name not in ROOT_TRANSLATION]
        radians_per_unit = np.pi / 180 if kb == "amc.sqlite" else 1.0
        np.testing.assert_allclose(written[:, angles], np.rad2deg(motion.frames[:, angles] * radians_per_unit),
                                   atol=1e-3)
        assert np.abs(written[:, angles]).max() > 10  # a motion's angles in degrees, not radians


def _root_pose(motion):
    """The generated motion's root as the pictures read it: base rotations (n, 3, 3) and horizontal positions
    (n, 2: x, z) in the recording's length unit."""
    from primctl.kinematics.body import channel_configurations, default_body
    from primctl.view.poses import default_skeleton

    channels = list(motion.channels)
    radians = motion.angles(np.pi / 180)
    c = channel_configurations(channels, radians, default_body(), default_skeleton())
    return c.base_rotations, motion.frames[:, [channels.index("root.tx"), channels.index("root.tz")]]


def _heading(rotation):
    """The turn of a rotation about the up axis (y), radians."""
    return 2 * np.arctan2(rotation[0, 2] - rotation[2, 0], 1 + np.trace(rotation))


def test_a_sequence_carries_each_primitives_heading_on_from_where_the_one_before_ended(learned):
    # `sequence --export` carried the root's position on from one primitive to the next but not its heading: each
    # primitive kept the heading and walking direction of the recording it came from, so the body turned on the
    # spot at the junction (183 degrees between two of 86_01's primitives) and walked off the other way.
    from primctl.kb.generation import sequence_motion

    kb, _, _, primitives = learned
    alone = {node: generate_primitive(kb, node) for node in primitives}
    jumps = []
    for a, b in zip(primitives, primitives[1:]):
        ra, _ = _root_pose(alone[a])
        rb, _ = _root_pose(alone[b])
        jumps.append(abs(np.angle(np.exp(1j * (_heading(ra[-1]) - _heading(rb[0]))))))
    assert max(jumps) > np.radians(45), "the test needs primitives recorded facing different ways"
    motion = sequence_motion(kb, primitives)
    rotations, positions = _root_pose(motion)
    for part in motion.parts():
        first, n = part["first_frame"], part["frames"]
        own_rotations, own_positions = _root_pose(alone[part["primitive"]])
        assert n == len(own_rotations)
        if first:  # the heading it ends with is the heading the next begins with, and where it ends, it begins
            assert abs(np.angle(np.exp(1j * (_heading(rotations[first - 1]) - _heading(rotations[first]))))) < 1e-6
            assert np.linalg.norm(positions[first] - positions[first - 1]) < np.linalg.norm(
                own_positions[1] - own_positions[0]) + 1e-6 + np.linalg.norm(own_positions[0])
        # Within each primitive the root moves as in the primitive alone, turned as a whole about the up axis.
        turn = rotations[first] @ own_rotations[0].T
        assert np.allclose(turn[1], [0, 1, 0], atol=1e-9), turn  # (about y only)
        np.testing.assert_allclose(np.einsum("ij,njk->nik", turn, own_rotations), rotations[first:first + n],
                                   atol=1e-9)
        moved = own_positions - own_positions[0]
        c, s = turn[0, 0], turn[0, 2]
        turned = np.stack([c * moved[:, 0] + s * moved[:, 1], -s * moved[:, 0] + c * moved[:, 1]], axis=1)
        np.testing.assert_allclose(positions[first:first + n] - positions[first], turned, atol=1e-9)
        # and its angles stay unwrapped (no turn by 360 degrees from one frame to the next: a near gimbal lock, as
        # 86_01's root at ry = -450, moves rx and rz by up to 90 degrees a frame at 120 Hz, a small rotation)
        angles = motion.frames[first:first + n, [motion.channels.index(f"root.r{a}") for a in "xyz"]]
        assert np.abs(np.diff(angles, axis=0)).max() < 180


def test_a_generated_motions_times_give_back_its_frame_rate(learned, tmp_path):
    # The human CSV's time column had 4 decimals: at 30 frames per second 0.0333 s a frame, from which a reader
    # infers 30.03 Hz (and the step drifts by 0.3 ms a second). The times are written as the doubles they are.
    from conftest import run_primctl

    kb, _, _, primitives = learned
    path = tmp_path / "p.csv"
    run_primctl("generate", "--kb", kb, "--primitive", primitives[0], "-o", path)
    times = np.loadtxt(path, delimiter=",", skiprows=1, usecols=[0])
    rate = generate_primitive(kb, primitives[0]).rate
    assert len(times) > 10
    np.testing.assert_allclose(times, np.arange(len(times)) / rate, rtol=0, atol=1e-12)


def test_root_motion_is_found_from_any_folder_when_learned_from_a_relative_path(tmp_path):
    # A knowledge base keeps each segment's source as it was given: learned as `learn rec.amc.gz` in one folder,
    # `generate` run from another left the root motion out ("not a joint-angle file here"), the file being there.
    import shutil

    from conftest import run_primctl

    here, elsewhere = tmp_path / "takes", tmp_path / "elsewhere"
    here.mkdir()
    elsewhere.mkdir()
    shutil.copy(data.recording("86_01"), here / "walk.amc.gz")
    shutil.copy(data.CMU / "86.asf", here / "86.asf")
    run_primctl("learn", "walk.amc.gz", "--kb", tmp_path / "kb.sqlite", cwd=here)
    kb = open_knowledge_base(tmp_path / "kb.sqlite")
    try:
        primitive = next(n.id for n in kb.restore().tree.nodes if n.id and not n.children)
    finally:
        kb.close()
    result = run_primctl("generate", "--kb", tmp_path / "kb.sqlite", "--primitive", primitive, "-o", "p.csv",
                         cwd=elsewhere)
    header = (elsewhere / "p.csv").read_text().splitlines()[0].split(",")
    assert "root.tx" in header and "no root motion" not in result.stderr, result.stderr


def test_the_generation_benchmark_compares_primitives_and_runs_on_a_tree_with_groups(tmp_path):
    # benchmarks/bench_generation.py (docs/generation.md's figures) asked generate_primitive() for every node of
    # two exemplars or more, groups too, which generation refuses since a group is not a primitive: it stopped
    # at the first group with a traceback.
    import subprocess
    import sys

    from conftest import REPO

    result = subprocess.run([sys.executable, str(REPO / "benchmarks" / "bench_generation.py"), "--recordings",
                             "86_01"], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    rows = [row for row in map(str.split, result.stdout.splitlines()) if len(row) == 8 and row[0].isdigit()]
    assert rows, result.stdout
    # every row is a primitive: a leaf of the tree the benchmark learned (the same recording, learned again)
    from primctl.config import Config
    from primctl.pipeline.runs import learn_files

    kb = tmp_path / "kb.sqlite"
    _, _, handle = learn_files([data.recording("86_01")], Config(), kb_path=str(kb), quiet=True)
    handle.close()
    opened = open_knowledge_base(kb)
    try:
        tree = opened.restore().tree
    finally:
        opened.close()
    assert any(not tree.is_leaf(n.id) and len(n.members) >= 2 for n in tree.nodes if n.id), "a group to skip"
    assert all(tree.is_leaf(int(row[0])) for row in rows), rows
    assert f"{len(rows)} primitives." in result.stdout


def _bvh_of(name: str, folder, root: str):
    """86_01 (or another bundled AMC recording) written as a BVH file through subject 86's ASF, its ROOT named
    `root` (Hips in LAFAN1's, Mixamo's and CMU's own BVH conversions)."""
    from primctl import data
    from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
    from primctl.mocap import read_amc, read_asf
    from primctl.mocap.bvh import write_bvh

    skeleton = read_asf(data.CMU / "86.asf")
    motion, hierarchy = read_amc(data.recording(name)), asf_hierarchy(skeleton)
    path = folder / f"{name}_{root}.bvh"
    write_bvh(path, hierarchy, *asf_motion_as_bvh(skeleton, hierarchy, motion.channel_names, motion.frames), 120.0)
    text = path.read_text()
    assert "ROOT root\n" in text
    path.write_text(text.replace("ROOT root\n", f"ROOT {root}\n"))
    return path


def test_a_bvh_knowledge_base_generates_its_root_motion_whatever_its_root_is_named(tmp_path):
    """Generation read the root motion of a BVH recording only when its ROOT was named `root`: every BVH file of a
    lab (LAFAN1, Mixamo, CMU's conversions: Hips) gave "no root motion: the root of X has channels ['Hips.tx',
    ...], not root.tx, .ty, .tz", though the file has it. And `show primitive` of a BVH knowledge base held the
    body at its ROOT's OFFSET (the generated root.tx, .ty, .tz were not given to the skeleton): a walk on the spot.
    The same take with its ROOT named Hips now generates the same motion, root included, the BVH export writes it
    on the Hips channels, and the walking primitive's pelvis travels on the body."""
    from conftest import run_primctl
    from primctl.kb.generation import write_motion_bvh
    from primctl.mocap import read_bvh
    from primctl.view.poses import primitive_poses

    motions = {}
    for root in ("root", "Hips"):
        bvh = _bvh_of("86_01", tmp_path, root)
        kb = tmp_path / f"{root}.sqlite"
        run_primctl("learn", bvh, "--kb", kb)
        opened = open_knowledge_base(kb)
        restored = opened.restore()
        opened.close()
        leaves = [n.id for n in restored.tree.nodes if n.id and restored.tree.is_leaf(n.id)]
        motions[root] = {leaf: generate_primitive(kb, leaf) for leaf in leaves}
    assert motions["root"].keys() == motions["Hips"].keys()
    for leaf, motion in motions["Hips"].items():
        assert "no root motion" not in motion.note, motion.note
        assert motion.channels == motions["root"][leaf].channels
        assert all(name in motion.channels for name in ROOT_TRANSLATION)
        np.testing.assert_array_equal(motion.frames, motions["root"][leaf].frames)
    # The walking primitive moves through the room on the BVH file's skeleton, and its BVH export carries it.
    kb = tmp_path / "Hips.sqlite"
    travel = {}
    for leaf in motions["Hips"]:
        pelvis = primitive_poses(kb, leaf).link_frames[:, 0, :3, 3]
        travel[leaf] = float(np.hypot(*np.ptp(pelvis[:, [0, 2]], axis=0)))
    walk = max(travel, key=travel.get)
    assert travel[walk] > 0.5, travel
    write_motion_bvh(kb, motions["Hips"][walk], tmp_path / "walk.bvh")
    exported = read_bvh(tmp_path / "walk.bvh")
    assert exported.root_joint == "Hips"
    x, z = (exported.frames[:, exported.channel_names.index(f"Hips.{a}")] for a in ("tx", "tz"))
    assert np.hypot(np.ptp(x), np.ptp(z)) > 50  # centimetres: the pelvis' travel, as the skeleton's unit
