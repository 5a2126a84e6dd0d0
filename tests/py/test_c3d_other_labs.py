"""C3D files as other labs' systems write them, made from the bundled real captures (python/primctl/data/c3d/):
subject prefixes beside points without one, string parameters padded with NUL bytes, an up axis the file states
that its markers contradict."""

import warnings

import c3d
import numpy as np
import pytest

from conftest import run_primctl
from primctl import data
from primctl.kinematics.markerset import MARKER_SETS
from primctl.mocap.c3d_file import common_prefix, read_c3d_points
from primctl.sources import open_source


def quietly(function, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return function(*args, **kwargs)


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
