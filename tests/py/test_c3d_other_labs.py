"""C3D files as other labs' systems write them, made from the bundled real captures (python/primctl/data/c3d/):
DEC and SGI processors and integer point data, rates whose analog rate is no exact multiple in float32, takes
numbered beyond frame 65535, subject prefixes beside points without one, string parameters padded with NUL bytes,
an up axis the file states that its markers contradict, a lower body whose pelvis two markers pin, a trial that
begins with no marker seen, positions in another unit than POINT:UNITS says."""

import json
import re
import struct
import warnings

import c3d
import numpy as np
import pytest

from c3d_bytes import rewrite, with_unlabelled_points_first
from conftest import run_primctl
from primctl import data
from primctl.kinematics.markerset import MARKER_SETS
from primctl.mocap.c3d_file import common_prefix, read_c3d_points, read_subject_measurements
from primctl.sources import open_source
from quiet import quietly


@pytest.fixture(scope="module")
def cmu():
    return quietly(read_c3d_points, data.capture("cmu_135_02"))


def _write(path, labels, positions_m, rate, up_axis=None, pad=" "):
    """A C3D file of these points (lab frame, metres; NaN: a gap), its string parameters padded with `pad`."""
    writer = c3d.Writer(point_rate=rate)
    width = max(len(label) for label in labels)
    writer.point_group.add_str("LABELS", "", "".join(label.ljust(width, pad) for label in labels), width,
                               len(labels))
    if up_axis is not None:
        writer.point_group.add_str("Y_SCREEN", "", up_axis.upper().ljust(4, pad), 4)
        writer.point_group.add_str("UNITS", "", "mm".ljust(4, pad), 4)
    frames = []
    for frame in positions_m:
        points = np.zeros((len(labels), 5), dtype=np.float32)
        seen = np.isfinite(frame).all(axis=1)
        points[seen, :3] = frame[seen] * 1e3
        points[~seen, 3] = -1.0
        frames.append((points, np.zeros((0, 0), dtype=np.float32)))
    writer.add_frames(frames)
    with open(path, "wb") as handle:
        writer.write(handle)
    return path


def test_a_subject_prefix_is_stripped_though_other_points_of_the_file_lack_it(tmp_path, cmu):
    # A subject's markers named Sub01_LFHD ... beside a reference marker and a force plate's corner markers
    # without the prefix: the prefix was taken only when every label had it, so none of the 41 markers was found
    # and the file was refused ("none of its 44 labels is a marker of the set").
    labels = ["Sub01_" + name for name in cmu.names] + ["Ref", "FP1_C1", "FP1_C2"]
    positions = np.concatenate([cmu.positions[:120], np.full((120, 3, 3), 0.5)], axis=1)
    path = _write(tmp_path / "qtm.c3d", labels, positions, cmu.frame_rate, up_axis="+z")
    read = quietly(read_c3d_points, path)
    assert read.prefix == "Sub01_"
    assert read.names == cmu.names + ["Ref", "FP1_C1", "FP1_C2"]
    summary = quietly(open_source, path).marker_summary
    assert summary["marker_set"] == "cmu41" and summary["missing"] == []
    assert summary["not_in_set"] == ["Ref", "FP1_C1", "FP1_C2"]
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
    assert "41 of its 41 markers found" in result.stderr and "label prefix 'Sub01_' stripped" in result.stderr


def test_the_prefix_most_labels_share_is_the_one_taken():
    assert common_prefix(["S1_LFHD", "S1_RFHD", "S1_C7", "Ref"]) == "S1_"
    assert common_prefix(["Sub 01_LFHD", "Sub 01_RFHD"]) == "Sub 01_"  # the longest all of them share
    # Side prefixes of a set's own names are no subject's: none has most of the labels.
    assert common_prefix(["L_ASIS", "R_ASIS", "L_PSIS", "R_PSIS", "C7"]) == ""
    # Under a subject prefix all share, the longer one only some share is part of their names.
    assert common_prefix(["S_L_ASIS", "S_L_PSIS", "S_L_KNEE", "S_R_ASIS", "S_C7"]) == "S_"


def test_string_parameters_padded_with_nul_bytes_are_read_as_padded_with_spaces(tmp_path, cmu):
    # C3D pads strings with spaces; some writers pad with NUL bytes. Labels "LFHD\0\0..." matched no marker (the
    # file was refused), a unit "mm\0\0" was refused as no length, and Y_SCREEN "+Z\0\0" was not understood.
    path = _write(tmp_path / "nul.c3d", cmu.names, cmu.positions[:60], cmu.frame_rate, up_axis="+z", pad="\0")
    read = quietly(read_c3d_points, path)
    assert read.names == cmu.names and read.up_axis == "+z"
    np.testing.assert_allclose(read.positions, cmu.positions[:60], atol=1e-6)
    summary = quietly(open_source, path).marker_summary
    assert summary["found"] == MARKER_SETS["cmu41"] and summary["up_axis_from"] == "POINT:Y_SCREEN"


def _turned(path, points, rotation, frames, up_axis):
    """The points of a real file recorded again by a lab whose axes are `rotation` of the original's."""
    return _write(path, points.names, points.positions[:frames] @ np.asarray(rotation, float).T,
                  points.frame_rate, up_axis=up_axis)


Z_TO_Y_UP = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # (x, y, z) -> (x, z, -y): a Y-up lab (Motive's convention)


def test_an_up_axis_the_file_states_and_its_markers_contradict_is_said(tmp_path):
    # A Y-up lab's file whose POINT:Y_SCREEN still says +Z (or a Z-up file saying +Y): the body was laid on the
    # floor without a word, and the IK fitted it as well as standing, so no figure told.
    points = quietly(read_c3d_points, data.capture("pig_static"))
    for name, rotation, stated, shown in (("stale.c3d", Z_TO_Y_UP, "+z", "+y"), ("says_y.c3d", np.eye(3), "+y", "+z")):
        path = _turned(tmp_path / name, points, rotation, 60, stated)
        result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
        assert (f"primctl: warning: {path}: POINT:Y_SCREEN says the lab's up axis is {stated}, but its markers "
                f"show the body standing along {shown}") in result.stderr, result.stderr
        assert f"give --up-axis {shown[1]}" in result.stderr
        assert f"up axis {stated} (from POINT:Y_SCREEN)" in result.stderr  # the file's word is kept
        told = run_primctl("ik", path, "--report", tmp_path / "ik.json", "--up-axis", shown[1])
        assert "POINT:Y_SCREEN says" not in told.stderr
    agreeing = _turned(tmp_path / "yup.c3d", points, Z_TO_Y_UP, 60, "+y")
    assert "POINT:Y_SCREEN says" not in run_primctl("ik", agreeing, "--report", tmp_path / "ik.json").stderr
    assert "POINT:Y_SCREEN says" not in run_primctl("ik", data.capture("pig_static"), "--report",
                                                    tmp_path / "ik.json").stderr


@pytest.mark.parametrize("name", ["cmu_135_02", "pig_movement"])  # without analog data, and with it
@pytest.mark.parametrize("processor", ["intel", "dec", "sgi"])
@pytest.mark.parametrize("integer", [False, True])
def test_files_of_every_processor_and_integer_files_give_the_same_markers(tmp_path, name, processor, integer):
    # A DEC file without analog channels was refused as unreadable: the package decodes a DEC 0.0 (its
    # ANALOG:RATE) as -1.7e38, then finds the analog rate inconsistent.
    original = quietly(read_c3d_points, data.capture(name))
    path = tmp_path / f"{processor}{'_int' if integer else ''}.c3d"
    rewrite(data.capture(name), path, processor, integer)
    read = quietly(read_c3d_points, path)
    assert read.names == original.names and read.extra == original.extra and read.up_axis == original.up_axis
    assert read.frame_rate == original.frame_rate
    # Integer data: within half a step (the file's POINT:SCALE, mm), and float32's rounding.
    step = 0.0
    if integer:  # the scale the rewriting chose, as its Intel file says it (the same for every processor)
        rewrite(data.capture(name), tmp_path / "intel.c3d", "intel", integer)
        with open(tmp_path / "intel.c3d", "rb") as handle:
            step = 1e-3 * abs(float(quietly(c3d.Reader, handle).point_scale))
    np.testing.assert_allclose(read.positions, original.positions, rtol=0, atol=0.51 * step)
    assert {kind: gaps.tolist() for kind, gaps in read.gaps.items()} == \
        {kind: gaps.tolist() for kind, gaps in original.gaps.items()}
    if name == "cmu_135_02":
        reports = {}
        for what, source in (("original", data.capture(name)), ("rewritten", path)):
            run_primctl("ik", source, "--report", tmp_path / f"{what}.json")
            reports[what] = json.loads((tmp_path / f"{what}.json").read_text())
        median = reports["original"]["marker_error_mm"]["median"]
        assert reports["rewritten"]["marker_error_mm"]["median"] == pytest.approx(median, abs=0.1 if integer else 0)
        assert reports["rewritten"]["markers_found"] == reports["original"]["markers_found"]


def test_a_take_whose_analog_rate_is_no_exact_multiple_of_its_rate_in_float32_is_read(tmp_path):
    # 59.94 Hz (NTSC) with analog at 9 samples a frame, 539.46 Hz: in float32 539.46 / 59.94 is not exactly 9, and
    # the package refused the file ("inconsistent analog rate! 9 header != 539.46 analog-fps / 59.94 point-fps").
    original = quietly(read_c3d_points, data.capture("pig_movement"))
    path = tmp_path / "ntsc.c3d"
    rewrite(data.capture("pig_movement"), path, floats={"POINT:RATE": 59.94, "ANALOG:RATE": 59.94 * 9})
    read = quietly(read_c3d_points, path)
    assert read.frame_rate == pytest.approx(59.94) and read.names == original.names
    np.testing.assert_array_equal(read.positions, original.positions)
    # and the subject's measurements the calibration uses (the elbow widths): {} from the refused file
    measured = read_subject_measurements(data.capture("pig_movement"))
    assert measured["LELBOWWIDTH"] > 0 and read_subject_measurements(path) == measured


def _set_trial_field(raw: bytearray, name: bytes, frame: int) -> None:
    """TRIAL:<name> (ACTUAL_START_FIELD, ACTUAL_END_FIELD: a frame number in two 16-bit words, low first)."""
    at = raw.index(name, 512)
    data = at + len(name) + 2 + 2 + raw[at + len(name) + 3]  # past the offset, the type and the dimensions
    raw[data:data + 4] = struct.pack("<HH", frame & 0xFFFF, frame >> 16)


def test_a_take_numbered_from_beyond_65535_is_not_said_to_be_cut_short(tmp_path):
    # The last 323 frames of a long capture, numbered 70000 to 70322 (TRIAL:ACTUAL_START_FIELD 4464 + 1 x 65536):
    # the package counts the high word as 65535, so the file seemed to lack a frame ("cut short: the header
    # announces 324 frames, the file holds 323").
    raw = bytearray(data.capture("pig_movement").read_bytes())
    _set_trial_field(raw, b"ACTUAL_START_FIELD", 70000)
    _set_trial_field(raw, b"ACTUAL_END_FIELD", 70322)
    path = tmp_path / "late.c3d"
    path.write_bytes(bytes(raw))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read = read_c3d_points(path)
    assert len(read) == 323


def test_a_lower_body_set_with_its_pelvis_pinned_by_two_markers_is_found_standing(tmp_path):
    # Plug-in Gait's lower body where the lab has a sacral marker (SACR, not in the set) instead of LPSI and RPSI:
    # the pelvis has only LASI and RASI, and the up axis the markers showed (from the IK's start, which tilted the
    # pelvis about the line of the two and bent the hips to reach the legs) was -x: the body laid down, with no
    # POINT:Y_SCREEN to say otherwise, and the same marker error as standing.
    points = quietly(read_c3d_points, data.capture("pig_movement"))
    legs = [points.names.index(side + name) for side in "LR"
            for name in ("ASI", "THI", "KNE", "TIB", "ANK", "HEE", "TOE")]
    for name, rotation, up in (("zup.c3d", np.eye(3), "+z"), ("yup.c3d", Z_TO_Y_UP, "+y")):
        lab = points.positions[:, legs] @ np.asarray(rotation, float).T
        path = _write(tmp_path / name, [points.names[k] for k in legs], lab, points.frame_rate)
        recording = quietly(open_source, path)
        assert recording.marker_summary["up_axis"] == up and recording.marker_summary["up_axis_from"] == "the markers"


def test_a_calibration_fits_the_frames_that_show_markers_and_counts_those(tmp_path):
    # A static trial whose first 60 of 240 frames see no marker (the cameras started before the subject stepped
    # in): "calibrated ... (240 fitted ...)", the empty frames sampled as if fitted.
    points = quietly(read_c3d_points, data.capture("pig_static"))
    positions = points.positions.copy()
    positions[:60] = np.nan
    path = _write(tmp_path / "late_start.c3d", points.names, positions, points.frame_rate, up_axis="+z")
    result = run_primctl("calibrate", path, "--static", "-o", tmp_path / "subject")
    assert f"on late_start frames 0:240 (180 fitted," in result.stderr, result.stderr
    summary = json.loads((tmp_path / "subject" / "calibration.json").read_text())
    assert summary["fitted_frames"] == 180


def test_positions_a_thousand_times_too_small_for_their_unit_are_said(tmp_path):
    # Metres written under POINT:UNITS "mm" (a lab's own export script): the body was fitted to a 2 mm cloud, 192
    # mm off, and the only advice was to calibrate the subject.
    points = quietly(read_c3d_points, data.capture("pig_movement"))
    path = _write(tmp_path / "metres.c3d", points.names, points.positions[:120] / 1000, points.frame_rate, "+z")
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
    said = re.search(rf"primctl: warning: {re.escape(str(path))}: the set's markers span ([0-9.]+) mm \(the median "
                     rf"over its frames; POINT:UNITS is 'mm'\), a person's 1 to 2.5 m", result.stderr)
    assert said and 1.0 <= float(said.group(1)) <= 2.5, result.stderr  # a person's span, a thousand times less
    for capture in data.REAL_CAPTURES:
        assert "markers span" not in run_primctl("ik", data.capture(capture), "--report", tmp_path / "r.json").stderr


def test_show_pose_says_the_file_s_own_frame_numbers(tmp_path):
    # pig_movement's frames are numbered 695 to 1017 by Vicon Nexus; `show pose FILE@N` counts from 0. Asked for
    # Nexus's frame 700 it said only "has 323 frames (0..322)", and the picture of @5 said "frame 5".
    capture = data.capture("pig_movement")
    result = run_primctl("show", "pose", f"{capture}@700", "-o", tmp_path / "p.png", check=False)
    assert result.returncode == 2
    assert ("has 323 frames (0..322; the file numbers them 695 to 1017: its frame 700 is @5), asked for frame 700"
            in result.stderr), result.stderr
    from primctl.view.poses import recording_pose

    poses = quietly(recording_pose, f"{capture}@5")
    assert poses.label.startswith("pig_movement.c3d frame 5 (the file's 700;"), poses.label


def test_a_take_of_more_than_255_points_reads_the_labels_beyond_them_from_labels2(tmp_path):
    # C3D holds at most 255 labels in POINT:LABELS; a take of more points (two subjects, a lab's unlabelled
    # reconstructions) has the rest in LABELS2, LABELS3, ...: here the take's own 41 markers are points 260 to 300.
    original = quietly(read_c3d_points, data.capture("cmu_135_02"))
    path = tmp_path / "many.c3d"
    with_unlabelled_points_first(data.capture("cmu_135_02"), path, 259)
    with open(path, "rb") as handle:
        reader = quietly(c3d.Reader, handle)
        assert reader.point_used == 300 and reader.get("POINT:LABELS2") is not None
    read = quietly(read_c3d_points, path)
    assert read.names == original.names and len(read.extra) == 259 and read.prefix == original.prefix
    np.testing.assert_array_equal(read.positions, original.positions)
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
    assert "41 of its 41 markers found" in result.stderr and "259 points that are not markers ignored" in result.stderr
