"""The marker path as a new user with other labs' captures meets it: variants of the bundled real captures
(python/primctl/data/c3d/) written as other labs' tools write them, through the commands a user runs."""

import json
import re
import warnings
from pathlib import Path

import c3d
import numpy as np
import pytest

from conftest import run_primctl
from primctl import data
from primctl.mocap.c3d_file import read_c3d_points, write_c3d
from primctl.mocap.errors import InputWarning
from primctl.mocap.trc_file import read_trc_points
from trc_text import write_trc
from quiet import quietly


@pytest.fixture(scope="module")
def cmu():
    return quietly(read_c3d_points, data.capture("cmu_135_02"))


def _write(path, labels, positions, rate, units="mm"):
    """A C3D file of these points (lab frame, millimetres; NaN: a gap) under POINT:UNITS `units` (whatever unit the
    numbers are in), saying no up axis."""
    write_c3d(path, labels, np.asarray(positions) * 1e-3, rate, up_axis=None, units=units)
    return path


@pytest.mark.parametrize("unit, factor", [("cm", 10), ("dm", 100), ("m", 1000)])
def test_millimetres_under_a_larger_unit_are_said_to_be_in_another_unit(tmp_path, cmu, unit, factor):
    # A lab's export writing millimetres under POINT:UNITS "cm", "dm" or "m": the body 17 m, 170 m or 1.7 km
    # across. Under "cm" nothing was said (the rule warned beyond 20 m) and the IK reported 5 m errors; under "dm"
    # and "m" the samples beyond 100 m of the lab's origin were counted as damaged samples, gaps ("gaps 100.0 %
    # ... beyond 100 m"), and the run ended with "no frame has the 4 markers": no word of the unit.
    path = _write(tmp_path / f"mm_as_{unit}.c3d", cmu.names, 1e3 * cmu.positions[:240], cmu.frame_rate, unit)
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json", check=False)
    said = [line for line in result.stderr.splitlines() if line.startswith(f"primctl: warning: {path}:")
            and f"POINT:UNITS is '{unit}'" in line and "another unit" in line]
    assert said, result.stderr
    # The file as it should be, and the bundled files, are said nothing of.
    right = _write(tmp_path / "right.c3d", cmu.names, 1e3 * cmu.positions[:240], cmu.frame_rate, "mm")
    assert "another unit" not in run_primctl("ik", right, "--report", tmp_path / "ik.json").stderr
    for capture in data.REAL_CAPTURES:
        assert "another unit" not in run_primctl("ik", data.capture(capture), "--report", tmp_path / "r.json").stderr


def test_a_trc_file_in_millimetres_under_metres_names_its_units_field(tmp_path, cmu):
    path = tmp_path / "mm_as_m.trc"
    write_trc(path, cmu.names, 1e3 * cmu.positions[:240], cmu.frame_rate, units="m")
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json", check=False)
    assert re.search(rf"primctl: warning: {re.escape(str(path))}: .*Units is 'm'.*another unit", result.stderr), \
        result.stderr


def test_a_pose_asked_for_in_another_format_is_told_the_one_it_is_written_in(tmp_path):
    # "out/pose.svg: a pose is written as  or .png": the list of one format said as a list of two.
    result = run_primctl("show", "pose", f"{data.capture('pig_movement')}@5", "-o", tmp_path / "pose.svg",
                         check=False)
    assert result.returncode == 2
    assert result.stderr.strip().endswith(f"{tmp_path / 'pose.svg'}: a pose is written as .png"), result.stderr
    assert not (tmp_path / "pose.svg").exists()


@pytest.mark.parametrize("cut", ["after a minus sign", "inside a number", "after the frame number"])
def test_a_trc_file_cut_mid_row_is_read_up_to_its_last_whole_frame(tmp_path, cmu, cut):
    # An export that stopped while writing (a full disk, a crash): cut after the '-' of a value the file was
    # refused ("X of RUPA is not a number: '-'"), cut after the frame number refused too ("1 fields, a frame of 41
    # markers has 125"), and cut inside a number its first digits were read as the value (-11 mm for -1177.5),
    # where a BVH or AMC file cut so reads its whole frames and says it.
    whole = tmp_path / "whole.trc"
    write_trc(whole, cmu.names, cmu.positions[:20], cmu.frame_rate)
    text = whole.read_text()
    row = text.splitlines()[6 + 10]  # frame 11 (the header's five lines, then a blank one)
    fields = row.split("\t")
    value = next(k for k, field in enumerate(fields) if k > 40 and field.startswith("-") and len(field) > 4)
    kept = {"after a minus sign": "\t".join(fields[:value]) + "\t-",
            "inside a number": "\t".join(fields[:value]) + "\t" + fields[value][:3],
            "after the frame number": fields[0]}[cut]
    path = tmp_path / "cut.trc"
    path.write_text(text[:text.index(row)] + kept)
    with pytest.warns(InputWarning, match=r"cut mid-frame: its last line .*; read the 10 whole frames before it"):
        points = read_trc_points(path)
    np.testing.assert_array_equal(points.positions, read_trc_points(whole).positions[:10])
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
    assert f"{path}:17: cut mid-frame" in result.stderr, result.stderr


LOWER_BODY = ["LASI", "RASI", "LPSI", "RPSI", "LTHI", "RTHI", "LKNE", "RKNE", "LTIB", "RTIB", "LANK", "RANK", "LHEE",
              "RHEE", "LTOE", "RTOE"]


def test_a_set_whose_names_share_a_side_s_prefix_finds_them_in_a_file_missing_a_marker_of_the_other_side(tmp_path):
    # A lab's own set naming its markers L_ASI, R_ASI, ... (a TOML marker set) and a trial whose R_TOE was not
    # labelled: "L_" is then the prefix of most labels (8 of 15), was stripped as a subject's prefix ("label prefix
    # 'L_' stripped"), and the whole left side was missing (7 of the 16 markers found), though every label is a name
    # of the set.
    side = lambda name: f"{name[0]}_{name[1:]}"  # noqa: E731
    text = (Path(data.__file__).parent / "models" / "cmu86_plug-in-gait-lower.toml").read_text()
    for name in LOWER_BODY:
        text = text.replace(f'name = "{name}"', f'name = "{side(name)}"')
    marker_set = tmp_path / "lab_lower.toml"
    marker_set.write_text(text)
    points = quietly(read_c3d_points, data.capture("pig_movement"))
    kept = [name for name in LOWER_BODY if name != "RTOE"]
    path = _write(tmp_path / "no_rtoe.c3d", [side(name) for name in kept],
                  1e3 * points.positions[:, [points.names.index(name) for name in kept]], points.frame_rate)
    result = run_primctl("ik", path, "--marker-set", marker_set, "--report", tmp_path / "ik.json")
    assert "15 of its 16 markers found" in result.stderr and "stripped" not in result.stderr, result.stderr
    assert re.search(r"missing: R_TOE\n", result.stderr), result.stderr


def test_two_points_of_one_label_are_not_told_to_be_chosen_by_a_label_map(tmp_path, cmu):
    # Two points both labelled C7 (a file merged from two exports): the warning advised "a label map naming whole
    # labels chooses", which it cannot (both points have the whole label C7; the map's entry gives both).
    labels = list(cmu.names)
    positions = cmu.positions[:120].copy()
    positions[:30, labels.index("C7")] = np.nan  # the first C7 has data in fewer frames: the second is used
    labels[labels.index("T10")] = "C7"
    path = _write(tmp_path / "two_c7.c3d", labels, 1e3 * positions, cmu.frame_rate)
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
    said = [line for line in result.stderr.splitlines() if "are both marker C7" in line]
    assert len(said) == 1 and "the one with data in 120 of 120 frames is used, the other (90)" in said[0], said
    assert "label map naming whole labels chooses" not in said[0]
    assert "cannot tell points of one label apart (the later of the two in the file is used)" in said[0], said


@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_a_sample_that_is_not_a_number_is_counted_as_damaged_not_as_a_negative_residual(tmp_path, cmu, value):
    # A float file whose samples of five markers in 50 frames are NaN (or infinite) with a valid residual: they
    # were counted as "negative residual" gaps, which the file's residuals are not (the docs: a sample not a
    # number is a damaged sample, counted "beyond 100 m").
    positions = 1e3 * cmu.positions[:100].copy()
    positions[:50, :5] = value
    writer = c3d.Writer(point_rate=cmu.frame_rate)
    width = max(len(name) for name in cmu.names)
    writer.point_group.add_str("LABELS", "", "".join(name.ljust(width) for name in cmu.names), width, len(cmu.names))
    frames = []
    for frame in positions:
        points = np.zeros((len(cmu.names), 5), dtype=np.float32)
        points[:, :3] = frame  # the residual word 0: a valid sample
        frames.append((points, np.zeros((0, 0), dtype=np.float32)))
    writer.add_frames(frames)
    path = tmp_path / "damaged.c3d"
    with open(path, "wb") as handle:
        writer.write(handle)
    read = quietly(read_c3d_points, path)
    assert int(read.gaps["negative residual"].sum()) == 0
    assert int(read.gaps["beyond 100 m"].sum()) == 250
    assert np.isnan(read.positions[:50, :5]).all() and np.isfinite(read.positions[50:]).all()
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
    assert "(0 negative residual, 0 zero position, 250 beyond 100 m)" in result.stderr, result.stderr


@pytest.mark.parametrize("size", [0, 300, 512, 600, 2000])
def test_a_c3d_file_cut_before_its_point_data_is_said_to_be_cut_short(tmp_path, size):
    # A copy that stopped inside the header or the parameters: "not a readable C3D file (error: unpack requires a
    # buffer of 512 bytes)", "... of 2 bytes", or, cut inside the parameters after the labels, "no point frames".
    raw = data.capture("pig_movement").read_bytes()
    path = tmp_path / "cut.c3d"
    path.write_bytes(raw[:size])
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json", check=False)
    assert result.returncode == 3, result.stderr
    assert result.stderr.startswith(f"primctl: {path}: cut short before its point data: "), result.stderr
    assert "unpack" not in result.stderr and not (tmp_path / "ik.json").exists()


def _with_header_rate(path, rate, decimals=5):
    """The TRC file at `path` with its header's DataRate and CameraRate said as `rate`, its Time column as it was
    (printed with `decimals` decimals)."""
    lines = path.read_text().splitlines()
    values = lines[2].split("\t")
    values[0] = values[1] = f"{rate:.2f}"
    lines[2] = "\t".join(values)
    for k in range(6, len(lines)):
        fields = lines[k].split("\t")
        fields[1] = f"{float(fields[1]):.{decimals}f}"
        lines[k] = "\t".join(fields)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_trc_header_whose_rate_its_time_column_contradicts_is_said(tmp_path, cmu):
    # A TRC file whose header says 60 Hz (a script that copied another take's header) over rows timed 1/120 s
    # apart: read at 60 Hz without a word, every segment twice as long in time as it was.
    path = tmp_path / "rate.trc"
    write_trc(path, cmu.names, cmu.positions[:240], cmu.frame_rate)
    _with_header_rate(path, 60.0)
    with pytest.warns(InputWarning, match=r"its Time column runs 1.99167 s from frame 1 to 240, 120 Hz, where "
                                          r"DataRate says 60 Hz: the frames are read at 60 Hz"):
        assert read_trc_points(path).frame_rate == 60.0
    # The rate as it is, with the times printed to the millisecond (0.008, 0.017, ...), is said nothing of.
    right = tmp_path / "right.trc"
    write_trc(right, cmu.names, cmu.positions[:240], cmu.frame_rate)
    _with_header_rate(right, 120.0, decimals=3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_trc_points(right).frame_rate == 120.0


def test_a_file_of_no_shipped_set_s_labels_is_not_refused_naming_a_set_it_never_asked_for(tmp_path, cmu):
    # Labels of a lab's own naming (l_asis, r_asis, ...) and no --marker-set: the smallest shipped set was taken,
    # and the refusal said "none of its 16 labels ... is a marker of the set (LASI, RASI, SACR, LTHI, LKNE,
    # LTIB...)", a set the user never chose, without naming it or the others.
    labels = ["l_asis", "r_asis", "l_knee", "r_knee", "l_ankle", "r_ankle", "l_heel", "r_heel"]
    path = _write(tmp_path / "own_names.c3d", labels, 1e3 * cmu.positions[:60, :len(labels)], cmu.frame_rate)
    for command in (["ik", path, "--report", tmp_path / "ik.json"], ["show", "pose", f"{path}@3", "-o",
                                                                        tmp_path / "p.png"]):
        result = run_primctl(*command, check=False)
        assert result.returncode == 3, result.stderr
        assert "is a marker of a shipped marker set (standard34, cmu41, plug-in-gait" in result.stderr, result.stderr
        assert "--label-map" in result.stderr and "(LASI, RASI, SACR" not in result.stderr


def test_frames_without_markers_in_a_bvh_output_are_said_to_be_held_in_the_bvh(tmp_path, cmu):
    # ik -o X.bvh of a take whose markers all hide for 2 s said "the AMC holds the last solved pose there".
    positions = cmu.positions[:480].copy()
    positions[200:440] = np.nan
    path = _write(tmp_path / "hidden.c3d", cmu.names, 1e3 * positions, cmu.frame_rate)
    for output, said in (("j.bvh", "the BVH holds the last solved pose there"),
                         ("j.amc", "the AMC holds the last solved pose there"), ("j.csv", "left empty in the CSV")):
        result = run_primctl("ik", path, "--report", tmp_path / "r.json", "-o", tmp_path / output)
        assert f"240 of 480 frames have fewer than 4 markers and were not solved: {said}" in result.stderr, output


def _side_swapped(name):
    return {"L": "R", "R": "L"}.get(name[:1], "") + name[1:] if name[:1] in "LR" else name


@pytest.mark.parametrize("how", ["lab frame mirrored", "left and right labelled the other way"])
def test_a_capture_whose_body_is_a_mirror_image_is_said_to_be_one(tmp_path, cmu, how):
    # A lab frame with one axis negated (a left-handed export) or a take labelled from the other side (LASI on the
    # right hip): the body was fitted 13 cm off without a word but the advice to calibrate, which made the mirror
    # image a body (61 mm).
    positions = 1e3 * cmu.positions[:240].copy()
    labels = list(cmu.names)
    if how == "lab frame mirrored":
        positions[:, :, 0] *= -1
    else:
        labels = [_side_swapped(name) for name in labels]
    path = _write(tmp_path / "mirror.c3d", labels, positions, cmu.frame_rate)
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
    said = re.search(rf"primctl: warning: {re.escape(str(path))}: its markers fit the body far better with left "
                     rf"and right swapped \(([0-9]+) mm RMS against ([0-9]+) mm\)", result.stderr)
    assert said and 1.5 * float(said.group(1)) < float(said.group(2)), result.stderr
    # The label map it advises sets it right (for the labels; for the frame, the lab's axis, as the fit tells).
    table = tmp_path / "sides.toml"
    table.write_text("[labels]\n" + "".join(f'"{name}" = "{_side_swapped(name)}"\n' for name in labels))
    if how != "lab frame mirrored":
        result = run_primctl("ik", path, "--label-map", table, "--report", tmp_path / "ik.json")
        assert "far better with left and right swapped" not in result.stderr


def test_the_bundled_captures_are_not_said_to_be_mirror_images(tmp_path):
    for capture in data.REAL_CAPTURES:
        result = run_primctl("ik", data.capture(capture), "--report", tmp_path / "r.json")
        assert "left and right swapped" not in result.stderr, capture


def test_a_trc_file_of_more_frames_than_its_header_announces_says_so(tmp_path, cmu):
    # NumFrames 10 over 240 rows (a header copied from another take): read without a word, where fewer rows than
    # announced are said, and a BVH file's Frames count is said either way.
    path = tmp_path / "more.trc"
    write_trc(path, cmu.names, cmu.positions[:240], cmu.frame_rate)
    lines = path.read_text().splitlines()
    values = lines[2].split("\t")
    values[2] = "10"
    lines[2] = "\t".join(values)
    path.write_text("\n".join(lines) + "\n")
    with pytest.warns(InputWarning, match=r"more.trc:3: NumFrames says 10, the file holds 240 frames \(lines 7 to "
                                          r"246\); read all 240"):
        assert len(read_trc_points(path)) == 240


def test_a_capture_of_two_subjects_fits_one_subject_s_markers_not_a_body_of_both(tmp_path, cmu):
    # Bob and Ann in one take (Bob:LFHD ..., Ann:LFHD ..., Ann 2 m away) and Bob's RFHD hidden for 30 frames: each
    # marker took the point with data in the most frames, so the body was Bob's with Ann's RFHD, fitted 285 mm off
    # at the median (RFHD 1.7 m), with one warning per marker.
    bob = 1e3 * cmu.positions[:240].copy()
    ann = bob + np.array([2000.0, 0.0, 0.0])
    bob[100:130, cmu.names.index("RFHD")] = np.nan
    labels = [f"Bob:{name}" for name in cmu.names] + [f"Ann:{name}" for name in cmu.names]
    path = _write(tmp_path / "two.c3d", labels, np.concatenate([bob, ann], axis=1), cmu.frame_rate)
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
    said = [line for line in result.stderr.splitlines()
            if line.startswith("primctl: warning:") and ("subjects" in line or "both marker" in line)]
    assert len(said) == 1 and "the labels of 2 subjects, Bob (41 of the set's markers), Ann (41" in said[0], said
    assert "Ann's markers are used, the 41 points of the others left out" in said[0]
    report = json.loads((tmp_path / "ik.json").read_text())
    assert report["marker_error_mm"]["median"] < 60 and max(report["per_marker_error_mm"].values()) < 150
    # A label map naming Bob's whole labels takes his, hidden RFHD and all.
    table = tmp_path / "bob.toml"
    table.write_text("[labels]\n" + "".join(f'"Bob:{name}" = "{name}"\n' for name in cmu.names))
    result = run_primctl("ik", path, "--label-map", table, "--report", tmp_path / "ik.json")
    report = json.loads((tmp_path / "ik.json").read_text())
    assert report["occluded_fraction"] == pytest.approx(30 / (240 * 41), abs=1e-6)  # (the report rounds to 6)
    assert report["marker_error_mm"]["median"] < 60
