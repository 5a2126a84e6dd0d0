"""BVH files as other exporters than primctl's write them: Z up, a frame count that is not the file's, tabs."""

import json
import shutil
import tracemalloc

import numpy as np
import pytest

from conftest import run_primctl, written_z_up
from primctl import data
from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
from primctl.mocap import MocapFormatError, read_amc, read_asf, read_bvh
from primctl.mocap.bvh import _read_hierarchy, _read_motion, write_bvh

FRAMES = 2400  # 20 s of 86_01: walking, then jumping


@pytest.fixture(scope="module")
def y_up(tmp_path_factory):
    """The first 20 s of 86_01 as a BVH file of subject 86's skeleton, Y up (BVH's own), in centimetres."""
    skeleton = read_asf(data.CMU / "86.asf")
    motion = read_amc(data.recording("86_01"), skeleton=skeleton)
    hierarchy = asf_hierarchy(skeleton)
    names, frames = asf_motion_as_bvh(skeleton, hierarchy, motion.channel_names, motion.frames[:FRAMES])
    path = tmp_path_factory.mktemp("bvh") / "take.bvh"
    write_bvh(path, hierarchy, names, frames, 120.0)
    return path


def _learned(report) -> list[tuple]:
    return [(s["start"], s["end"], s["node"], s["recognized"]) for s in json.loads(report.read_text())["segments"]]


def test_a_z_up_bvh_reads_and_learns_as_its_y_up_original(tmp_path, y_up):
    # A Z-up file's channels were named by its own axes: its `lfemur.rz` (the turn about the vertical) was matched
    # by name with the Y-up file's `lfemur.rz` (about the front), so the same take written Z up, learned into the
    # knowledge base of its Y-up original, was recognised in 6 of 15 segments of 86_01 against 13 for the Y-up
    # file again. It is read as the Y-up file it stands for.
    z_up = tmp_path / "take_z.bvh"
    z_up.write_text(written_z_up(y_up.read_text()))
    original, turned = read_bvh(y_up), read_bvh(z_up)
    assert turned.hierarchy.stood_up_from == "z" and original.hierarchy.stood_up_from is None
    assert sorted(turned.channel_names) == sorted(original.channel_names)
    columns = [turned.channel_names.index(name) for name in original.channel_names]
    np.testing.assert_allclose(turned.frames[:, columns], original.frames, rtol=0, atol=1e-6)
    for a, b in zip(original.hierarchy.joints, turned.hierarchy.joints):
        np.testing.assert_allclose(b.offset, a.offset, atol=1e-6)
        assert sorted(b.channels) == sorted(a.channels)
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", y_up, "--kb", kb)
    shutil.copy(kb, tmp_path / "twin.sqlite")
    run_primctl("learn", y_up, "--kb", kb, "--report", tmp_path / "again.json")
    run_primctl("learn", z_up, "--kb", tmp_path / "twin.sqlite", "--report", tmp_path / "z.json")
    again, z = _learned(tmp_path / "again.json"), _learned(tmp_path / "z.json")
    assert sum(recognized for *_, recognized in again) >= 3
    assert z == again
    result = run_primctl("model", "from-bvh", z_up, "-o", tmp_path / "z.urdf")
    assert "Z up" in result.stderr and "read stood up in Y up" in result.stderr, result.stderr


def test_a_frame_count_below_the_file_s_frames_is_said_and_every_frame_read(tmp_path, y_up):
    # Frames that said fewer frames than the file has (an exporter counting its reference pose out, a file cut
    # by hand) refused the whole take, naming its last line, where one that said more was read with a warning.
    lines = y_up.read_text().splitlines()
    at = next(k for k, line in enumerate(lines) if line.startswith("Frames:"))
    lines[at] = f"Frames: {FRAMES - 10}"
    path = tmp_path / "counted.bvh"
    path.write_text("\n".join(lines) + "\n")
    with pytest.warns(UserWarning, match=rf"counted.bvh:{at + 1}: Frames says {FRAMES - 10}, the file has {FRAMES} "
                                         rf"complete frames \(lines {at + 3} to {at + 2 + FRAMES}\); read all"):
        motion = read_bvh(path)
    np.testing.assert_array_equal(motion.frames, read_bvh(y_up).frames)
    result = run_primctl("segment", path, "--report", tmp_path / "seg.json")
    assert f"counted.bvh:{at + 1}: Frames says" in result.stderr


def test_a_motion_header_written_with_tabs_reads(tmp_path, y_up):
    # "Frame<TAB>Time:" (a writer separating every word with tabs) was refused: "expected 'Frames: N' and 'Frame
    # Time: T' after MOTION".
    path = tmp_path / "tabs.bvh"
    path.write_text(y_up.read_text().replace("Frame Time:", "Frame\tTime:\t").replace(" ", "\t"))
    motion = read_bvh(path)
    assert motion.frame_rate == pytest.approx(120.0)
    np.testing.assert_allclose(motion.frames, read_bvh(y_up).frames, rtol=0, atol=0)


def _synthetic(frames: int, joints: int = 30) -> tuple[list[str], np.ndarray]:
    """A BVH file's lines of a ROOT and `joints` joints below it, and its frames' values (random, 6 decimals)."""
    rng = np.random.default_rng(0)
    lines = ["HIERARCHY", "ROOT Hips", "{", "  OFFSET 0 0 0",
             "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for j in range(joints):
        lines += [f"  JOINT J{j}", "  {", "    OFFSET 0 1 0", "    CHANNELS 3 Zrotation Xrotation Yrotation",
                  "    End Site", "    {", "      OFFSET 0 1 0", "    }", "  }"]
    lines += ["}", "MOTION", f"Frames: {frames}", "Frame Time: 0.008333"]
    values = np.round(rng.uniform(-180, 180, (frames, 6 + 3 * joints)), 6)
    return lines + [" ".join(f"{v:.6f}" for v in row) for row in values], values


def test_a_long_take_s_frames_are_read_in_little_more_memory_than_they_take(tmp_path):
    # A list of Python floats per frame took 4.3 times the frames' own 8 bytes a value (a 91,580-frame BVH of 87 MB:
    # 647 MB at the peak, an hour at 120 Hz some 3 GB); blocks of lines parsed at once take about twice.
    lines, values = _synthetic(20000)
    path = str(tmp_path / "long.bvh")
    _, _, _, names, motion_line = _read_hierarchy(path, lines)
    tracemalloc.start()
    try:
        _, rows, row_lines = _read_motion(path, lines, motion_line, names)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    np.testing.assert_array_equal(np.asarray(rows), values)
    assert row_lines[0] == motion_line + 3 and row_lines[-1] == len(lines)
    assert peak < 2.5 * values.nbytes, peak / values.nbytes


@pytest.mark.parametrize("frame, edit, needle", [
    (5000, lambda text: text + " 1.5", "97 values, the hierarchy declares 96 channels"),
    (7000, lambda text: text.replace(".", "x", 1), "a value is not a number"),
    (9000, lambda text: text.replace(".", ",", 1), "a value is not a number"),
])
def test_a_bad_line_deep_in_a_long_take_is_named(tmp_path, frame, edit, needle):
    lines, _ = _synthetic(12000)
    at = len(lines) - 12000 + frame  # (the frame's line, counted from 1)
    lines[at - 1] = edit(lines[at - 1])
    path = tmp_path / "long.bvh"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(MocapFormatError) as error:
        read_bvh(path)
    assert f"long.bvh:{at}: {needle}" in str(error.value)


def test_a_long_take_cut_in_its_last_line_keeps_the_frames_before(tmp_path):
    lines, values = _synthetic(10000)
    path = tmp_path / "cut.bvh"
    path.write_text("\n".join(lines)[:-30])
    with pytest.warns(UserWarning, match=rf"cut.bvh:{len(lines)}: cut mid-frame: its last line has 9\d of 96 values; "
                                         r"read the 9999 complete frames before it"):
        motion = read_bvh(path)
    assert len(motion.frames) == 9999


# Blender's (Rigify's) names of subject 86's bones: a side after a dot, a chain numbered after a dot.
BLENDER = {"root": "hips", "lhipjoint": "pelvis.L", "rhipjoint": "pelvis.R", "lfemur": "thigh.L", "rfemur": "thigh.R",
           "ltibia": "shin.L", "rtibia": "shin.R", "lfoot": "foot.L", "rfoot": "foot.R", "ltoes": "toe.L",
           "rtoes": "toe.R", "lowerback": "spine", "upperback": "spine.001", "thorax": "spine.002",
           "lowerneck": "spine.003", "upperneck": "spine.004", "head": "spine.005", "lclavicle": "shoulder.L",
           "rclavicle": "shoulder.R", "lhumerus": "upper_arm.L", "rhumerus": "upper_arm.R", "lradius": "forearm.L",
           "rradius": "forearm.R", "lwrist": "wrist.L", "rwrist": "wrist.R", "lhand": "hand.L", "rhand": "hand.R",
           "lfingers": "fingers.L", "rfingers": "fingers.R", "lthumb": "thumb.L", "rthumb": "thumb.R"}


def test_bones_named_with_dots_as_blender_names_them_learn_as_the_same_take_named_otherwise(tmp_path, y_up):
    # A channel's joint was what came before its first dot: thigh.L.rx and thigh.R.rx were both joint 'thigh', so
    # input.exclude_joints could not name hand.L (refused as a joint the take does not have), the mirror image was
    # none (the dof read 'L.rx'), and kb info could not say the pairs.
    from primctl.config import DEFAULT_EXCLUDED_JOINTS
    text = y_up.read_text()
    for cmu, blender in BLENDER.items():
        text = text.replace(f"ROOT {cmu}\n", f"ROOT {blender}\n").replace(f"JOINT {cmu}\n", f"JOINT {blender}\n")
    renamed = tmp_path / "blender.bvh"
    renamed.write_text(text)
    settings = tmp_path / "blender.toml"
    excluded = ", ".join(f'"{BLENDER.get(joint, joint)}"' for joint in DEFAULT_EXCLUDED_JOINTS)
    settings.write_text(f"[input]\nexclude_joints = [{excluded}]\n")
    run_primctl("learn", y_up, "--kb", tmp_path / "cmu.sqlite", "--report", tmp_path / "cmu.json")
    run_primctl("learn", renamed, "--kb", tmp_path / "blender.sqlite", "--report", tmp_path / "blender.json",
                "--config", settings)
    assert _learned(tmp_path / "blender.json") == _learned(tmp_path / "cmu.json")
    info = run_primctl("kb", "info", tmp_path / "blender.sqlite").stdout
    assert "mirror image: 8 pairs of joints exchanged" in info and "foot.L / foot.R" in info, info
