"""Marker and joint-angle file readers, and learning through IK."""

import json

import numpy as np
import pytest

from conftest import run_primctl
from primctl import data
from primctl.config import Config
from primctl.kinematics.body import default_body, motion_configurations
from primctl.kinematics.virtual import Imperfections, virtual_markers
from primctl.pipeline.learning import LearningRun
from primctl.mocap import MocapFormatError, read_amc, read_asf, read_bvh
from primctl.mocap.c3d_file import read_c3d, write_c3d


@pytest.fixture(scope="module")
def markers():
    body = default_body()
    motion = read_amc(data.recording("13_30"))
    configurations = motion_configurations(motion, body, read_asf(data.CMU / "86.asf"))
    return body, virtual_markers(body, configurations, 120.0, Imperfections(noise_mm=1.0, dropout=0.05, seed=2))


def test_c3d_round_trip_with_prefixed_labels_and_occlusions(tmp_path, markers):
    body, stream = markers
    names = body.marker_names
    path = tmp_path / "take.c3d"
    write_c3d(path, [f"Subject:{n}" for n in names[:-1]] + ["EXTRA"], stream.positions[:200], 120.0)
    unseen = f"1 marker of the set without a position in any of the 200 frames: {names[-1]}"
    with pytest.warns(UserWarning, match=unseen):
        recording = read_c3d(path, names)
    assert recording.frame_rate == pytest.approx(120.0)
    assert recording.positions.shape == (200, len(names), 3)
    assert recording.unmatched_labels == ["EXTRA"]
    # the last marker is not in the file: occluded throughout; the rest match to float32 millimetres
    assert np.isnan(recording.positions[:, -1]).all()
    expected = stream.positions[:200, :-1]
    seen = np.isfinite(expected).all(axis=2)
    np.testing.assert_allclose(recording.positions[:, :-1][seen], expected[seen], atol=1e-6)
    assert np.isnan(recording.positions[:, :-1][~seen]).all()


def test_c3d_errors_name_the_file(tmp_path, markers):
    body, _ = markers
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(b"\x02\x50" + b"\x00" * 100)
    with pytest.raises(MocapFormatError, match="bad.c3d"):
        read_c3d(bad, body.marker_names)
    other = tmp_path / "other.c3d"
    write_c3d(other, ["A", "B", "C"], np.zeros((3, 3, 3)), 100.0)
    with pytest.raises(MocapFormatError, match="none of its 3 labels"):
        read_c3d(other, body.marker_names)


BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Knee
  {
    OFFSET 0 -40 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.01
1 2 3 0 0 0 10 20 30
1 2 3 0 0 0 11 21 31
1 2 3 0 0 0 12 22 32
"""


def test_bvh_reads_channels_rate_and_root(tmp_path):
    path = tmp_path / "take.bvh"
    path.write_text(BVH)
    motion = read_bvh(path)
    assert motion.frame_rate == pytest.approx(100.0)
    assert motion.channel_names[:3] == ["Hips.tx", "Hips.ty", "Hips.tz"]
    assert motion.channel_names[6:] == ["Knee.rz", "Knee.rx", "Knee.ry"]
    assert motion.root_joint == "Hips"
    np.testing.assert_array_equal(motion.frames[:, 6], [10, 11, 12])


@pytest.mark.parametrize("change, line, needle", [
    (("1 2 3 0 0 0 11 21 31", "1 2 3 0 0 0 11 21"), 20, "8 values, the hierarchy declares 9 channels"),
    (("1 2 3 0 0 0 10 20 30\n1 2 3 0 0 0 11 21 31\n1 2 3 0 0 0 12 22 32", ""), 17, "Frames says 3, the file has 0"),
    (("CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation"), 9, "CHANNELS says 4 but lists 3"),
])
def test_bvh_errors_name_file_and_line(tmp_path, change, line, needle):
    path = tmp_path / "bad.bvh"
    path.write_text(BVH.replace(*change))
    with pytest.raises(MocapFormatError) as error:
        read_bvh(path)
    assert f"bad.bvh:{line}:" in str(error.value) and needle in str(error.value)


def test_learning_through_ik_finds_segments_and_groups(markers):
    body, stream = markers
    run = LearningRun(Config())
    events = run.learn_markers(body, stream.positions, 120.0, "13_30 markers")
    segments = [e for e in events if e["kind"] == "segment"]
    assert segments[0]["start"] == 0 and segments[-1]["end"] == len(stream.positions)
    assert len(run.tree.nodes) > 3
    fit = run.ik_fit["13_30 markers"]
    assert fit["frames"] == len(stream.positions)
    assert fit["marker_error_mm"]["median"] < 3  # 1 mm noise
    assert fit["converged_fraction"] > 0.9 and fit["poor_fit_frames"] < 0.05 * len(stream.positions)


def test_learn_command_on_a_c3d_file(tmp_path, markers):
    body, stream = markers
    path = tmp_path / "take.c3d"
    write_c3d(path, body.marker_names, stream.positions, 120.0)
    report = tmp_path / "r.json"
    result = run_primctl("learn", path, "--report", report, "--kb", tmp_path / "kb.sqlite")
    assert "take (IK)" in result.stderr and "IK on take.c3d: marker RMS median" in result.stderr
    written = json.loads(report.read_text())
    assert written["segments"][-1]["end"] == len(stream.positions)
    assert written["ik"][str(path)]["poor_fit_frames"] < 0.01 * len(stream.positions)


def test_learn_counts_the_frames_the_ik_fits_badly(tmp_path, markers):
    # Every frame used to count as fitted, whatever the error; now the report and the summary line count them.
    body, stream = markers
    positions = stream.positions.copy()
    positions[200:260, body.marker_names.index("RKNE")] += [0.0, 0.38, 0.0]
    path = tmp_path / "take.c3d"
    write_c3d(path, body.marker_names, positions, 120.0)
    report = tmp_path / "r.json"
    result = run_primctl("learn", path, "--report", report)
    fit = json.loads(report.read_text())["ik"][str(path)]
    seen = int(np.isfinite(positions[200:260, body.marker_names.index("RKNE")]).all(axis=1).sum())
    assert seen > 30 and fit["poor_fit_frames"] >= seen
    assert f"{fit['poor_fit_frames']} poor fits" in result.stderr


def test_label_map_renames_c3d_labels(tmp_path, markers):
    body, stream = markers
    names = body.marker_names
    path = tmp_path / "renamed.c3d"
    write_c3d(path, [f"M{k:02d}" for k in range(len(names))], stream.positions[:50], 120.0)
    mapping = tmp_path / "labels.toml"
    mapping.write_text("[labels]\n" + "\n".join(f'M{k:02d} = "{n}"' for k, n in enumerate(names)) + "\n")
    result = run_primctl("learn", path, "--label-map", mapping, check=False)
    assert result.returncode == 0, result.stderr
    unmapped = run_primctl("learn", path, check=False)
    assert unmapped.returncode == 3 and "none of its 34 labels" in unmapped.stderr
