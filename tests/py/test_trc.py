"""TRC marker files (python/primctl/mocap/trc_file.py): Motion Analysis's and OpenSim's text format, read into the
same marker points as C3D, so that ik, calibrate, learn, show pose and start take them. primctl refused every TRC
file ("primctl reads recordings by their extension")."""

import warnings

import numpy as np
import pytest

from conftest import run_primctl
from trc_text import write_trc
from primctl import data
from primctl.mocap import MocapFormatError, read_motion
from primctl.mocap.c3d_file import read_c3d_points
from primctl.mocap.errors import InputWarning
from primctl.mocap.trc_file import read_trc_points
from primctl.sources import MarkerOptions
from primctl.sources.files import Recording


@pytest.fixture(scope="module")
def cmu_points():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_c3d_points(data.capture("cmu_135_02"))


@pytest.fixture(scope="module")
def cmu_trc(tmp_path_factory, cmu_points):
    """The bundled CMU capture (its labels with their 'male:' prefix) as a TRC file in millimetres."""
    path = tmp_path_factory.mktemp("trc") / "cmu_135_02.trc"
    write_trc(path, cmu_points.labels, cmu_points.positions, cmu_points.frame_rate)
    return path


def test_a_trc_capture_reads_as_the_c3d_it_was_written_from(cmu_points, cmu_trc):
    points = read_trc_points(cmu_trc)
    assert points.names == cmu_points.names and points.prefix == cmu_points.prefix == "male:"
    assert points.frame_rate == cmu_points.frame_rate and points.first_frame == 1
    np.testing.assert_allclose(points.positions, cmu_points.positions, atol=1e-8)
    trc, c3d = Recording(cmu_trc, MarkerOptions()), Recording(data.capture("cmu_135_02"), MarkerOptions())
    for key in ("marker_set", "found", "missing", "up_axis"):
        assert trc.marker_summary[key] == c3d.marker_summary[key], key
    assert trc.marker_summary["up_axis_from"] == "the markers"  # TRC does not say; the C3D file neither
    np.testing.assert_allclose(trc.markers, c3d.markers, atol=1e-8)


def test_ik_calibrate_and_learn_take_a_trc_file(cmu_trc, tmp_path):
    run_primctl("calibrate", cmu_trc, "--frames", "0:600", "-o", tmp_path / "s")
    report = tmp_path / "ik.json"
    run_primctl("ik", cmu_trc, "--subject", tmp_path / "s", "--report", report)
    import json

    fitted = json.loads(report.read_text())
    assert fitted["frames"] == 1800 and fitted["marker_error_mm"]["median"] < 15.0
    learned = tmp_path / "learn.json"
    run_primctl("learn", cmu_trc, "--subject", tmp_path / "s", "--report", learned)
    assert json.loads(learned.read_text())["segments"]
    run_primctl("show", "pose", f"{cmu_trc}@300", "--subject", tmp_path / "s", "-o", tmp_path / "pose.png")
    assert (tmp_path / "pose.png").stat().st_size > 5000


def test_an_opensim_trc_in_its_y_up_frame_stands_as_the_lab_s_z_up_one(cmu_points, tmp_path):
    # OpenSim's frame is Y up (a Z-up lab's (x, y, z) as (y, z, x)); TRC does not say: the markers tell.
    turned = cmu_points.positions[..., [1, 2, 0]]
    path = tmp_path / "opensim.trc"
    write_trc(path, cmu_points.labels, turned, cmu_points.frame_rate, units="m")
    recording = Recording(path, MarkerOptions())
    assert recording.marker_summary["up_axis"] == "+y"
    z_up = Recording(data.capture("cmu_135_02"), MarkerOptions())
    np.testing.assert_allclose(recording.markers, z_up.markers, atol=6e-6)  # (metres to 5 decimals)



def test_an_up_axis_given_that_the_markers_contradict_is_warned_of(cmu_points, tmp_path):
    # OpenSim's Y-up file given `--up-axis z` (a lab's usual axis): the body was fitted lying, as well as standing
    # (the same marker error), without a word; a live stream so turned was warned of, a file not.
    path = tmp_path / "opensim.trc"
    write_trc(path, cmu_points.labels, cmu_points.positions[:240][..., [1, 2, 0]], cmu_points.frame_rate)
    told = run_primctl("ik", path, "--up-axis", "z", "--report", tmp_path / "z.json").stderr
    assert f"warning: {path}: --up-axis z turns the body to lie" in told and "give --up-axis y" in told, told
    for axis in ("y", "auto"):
        result = run_primctl("ik", path, "--up-axis", axis, "--report", tmp_path / "y.json")
        assert "--up-axis" not in result.stderr.replace("(from --up-axis)", ""), result.stderr

def _text_with(tmp_path, cmu_points, frames=3, edit=None, name="edited.trc") -> str:
    path = tmp_path / name
    write_trc(path, cmu_points.labels[:3], cmu_points.positions[:frames, :3], cmu_points.frame_rate)
    lines = path.read_text().split("\n")
    if edit:
        edit(lines)
    path.write_text("\n".join(lines))
    return path


def test_gaps_are_told_by_how_the_file_marks_them(cmu_points, tmp_path):
    def gaps(lines):
        fields = lines[6].split("\t")
        fields[2:5] = ["", "", ""]           # an empty marker: LFHD of frame 1
        lines[6] = "\t".join(fields)
        fields = lines[7].split("\t")
        fields[5:8] = ["NaN", "NaN", "NaN"]  # NaN: the second marker of frame 2
        fields[8:11] = ["0", "0", "0"]       # at the lab's origin: a gap, as in C3D
        lines[7] = "\t".join(fields)
        lines[8] = "\t".join(lines[8].split("\t")[:5])  # frame 3 stops after its first marker
    points = read_trc_points(_text_with(tmp_path, cmu_points, edit=gaps))
    assert list(points.gaps["empty field"]) == [1, 2, 1] and list(points.gaps["zero position"]) == [0, 0, 1]
    seen = np.isfinite(points.positions).all(axis=2)
    assert seen.tolist() == [[False, True, True], [True, False, False], [True, False, False]]



@pytest.mark.parametrize("nan", ["nan", "-nan", "+NaN", "-NaN"])
def test_a_gap_written_as_a_signed_nan_is_a_gap(cmu_points, tmp_path, nan):
    # C and C++ writers print the NaN of 0.0 / 0.0 on x86 as "-nan" (its sign bit set): such a file was refused
    # ("X of male:RFHD is not a finite number: '-nan'").
    def gap(lines):
        fields = lines[6].split("\t")
        fields[5:8] = [nan] * 3
        lines[6] = "\t".join(fields)
    points = read_trc_points(_text_with(tmp_path, cmu_points, edit=gap))
    assert list(points.gaps["empty field"]) == [0, 1, 0]
    assert np.isnan(points.positions[0, 1]).all() and np.isfinite(points.positions[1:]).all()

def test_a_file_written_with_spaces_reads_as_with_tabs(cmu_points, tmp_path):
    tabs = _text_with(tmp_path, cmu_points)
    spaces = tmp_path / "spaces.trc"
    spaces.write_text("\n".join(" ".join(f for f in line.split("\t") if f) for line in tabs.read_text().split("\n")))
    np.testing.assert_allclose(read_trc_points(spaces).positions, read_trc_points(tabs).positions)



def test_a_trc_file_with_a_byte_order_mark_reads_as_without(cmu_points, tmp_path):
    # A file saved by a Windows editor (or written with encoding="utf-8-sig") starts with a UTF-8 BOM: it was
    # refused as not starting with PathFileType.
    plain = _text_with(tmp_path, cmu_points)
    marked = tmp_path / "bom.trc"
    marked.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    np.testing.assert_array_equal(read_trc_points(marked).positions, read_trc_points(plain).positions)


def test_a_trc_file_without_the_axes_line_loses_no_frame(cmu_points, tmp_path):
    # Some writers leave out the header's fifth line (X1 Y1 Z1 ...) and the blank one: the frame on line 5 was
    # taken for it and dropped without a word.
    full = _text_with(tmp_path, cmu_points, frames=4)
    lines = full.read_text().split("\n")
    cut = tmp_path / "no_axes.trc"
    cut.write_text("\n".join(lines[:4] + lines[6:]))
    np.testing.assert_array_equal(read_trc_points(cut).positions, read_trc_points(full).positions)

@pytest.mark.parametrize("edit, where, said", [
    (lambda l: l.__setitem__(0, "Frame#\tTime"), ":1:", "starts with PathFileType"),
    (lambda l: l.__setitem__(2, l[2].replace("\t3\tmm", "\t4\tmm")), ":4:",
     "names 3 markers, the header's NumMarkers 4"),
    (lambda l: l.__setitem__(2, l[2].replace("\tmm\t", "\tfeet\t")), ":3:", "Units is 'feet'"),
    (lambda l: l.__setitem__(2, "\t".join(l[2].split("\t")[:3])), ":3:",
     "no value for NumMarkers: 3 values for the 8 names of line 2"),
    (lambda l: l.__setitem__(2, l[2].replace("120.00", "fast", 1)), ":3:", "DataRate is not a number: 'fast'"),
    (lambda l: l.__setitem__(7, l[7].replace(l[7].split("\t")[6], "1,5")), ":8:", "Y of male:RFHD is not a number"),
    (lambda l: l.__setitem__(6, l[6] + "\t1\t2\t3"), ":7:", "14 fields, a frame of 3 markers has 11"),
    (lambda l: l.__setitem__(3, l[3].replace("RFHD", "LFHD")), ":4:", "names a marker twice: male:LFHD"),
    (lambda l: l.__delitem__(slice(5, None)), ":5:", "no frames after the header"),
    (lambda l: l.__delitem__(slice(3, None)), ":3:", "the header ends after 3 lines"),
])
def test_a_malformed_trc_file_is_refused_naming_the_line(cmu_points, tmp_path, edit, where, said):
    path = _text_with(tmp_path, cmu_points, edit=edit)
    with pytest.raises(MocapFormatError) as error:
        read_trc_points(path)
    assert f"{path.name}{where}" in str(error.value) and said in str(error.value), str(error.value)
    result = run_primctl("ik", path, "--report", tmp_path / "r.json", check=False)
    assert result.returncode == 3 and said in result.stderr and "Traceback" not in result.stderr


def test_a_trc_file_cut_short_is_read_as_far_as_it_goes(cmu_points, tmp_path):
    path = _text_with(tmp_path, cmu_points, frames=5, edit=lambda lines: lines.__delitem__(slice(9, None)))
    with pytest.warns(InputWarning, match="cut short: the header announces 5 frames, the file holds 3"):
        assert len(read_trc_points(path)) == 3



def test_frame_numbers_that_skip_frames_are_warned_of(cmu_points, tmp_path):
    # Rows left out of an export (frames 3 and 4 of 1 2 5 6 ...) were read as consecutive frames without a word:
    # the motion after the jump came two frames (at 120 Hz, 17 ms) early.
    def skip(lines):
        del lines[8:10]
        lines[2] = lines[2].replace("\t6\t", "\t4\t")  # (the header counts the frames written)
    path = _text_with(tmp_path, cmu_points, frames=6, edit=skip, name="skipped.trc")
    with pytest.warns(InputWarning, match=r"skipped\.trc:9: frame numbers jump from 2 to 5 \(1 jump, 2 frames "
                                          r"missing\); the 4 frames are read as consecutive"):
        assert len(read_trc_points(path)) == 4
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_trc_points(_text_with(tmp_path, cmu_points, frames=6))


def test_positions_in_another_unit_than_the_header_s_name_its_units_field(cmu_points, tmp_path):
    # Metres written under Units "mm": the warning named C3D's POINT:UNITS, which a TRC file has not.
    path = tmp_path / "metres.trc"
    write_trc(path, cmu_points.labels, cmu_points.positions[:120] / 1000, cmu_points.frame_rate)
    result = run_primctl("ik", path, "--report", tmp_path / "ik.json")
    assert "markers span" in result.stderr and "(the median over its frames; Units is 'mm')" in result.stderr, \
        result.stderr
    assert "POINT:UNITS" not in result.stderr

def test_joint_angle_commands_refuse_trc_markers_by_name(cmu_trc):
    with pytest.raises(MocapFormatError, match="TRC markers: this command reads joint angles"):
        read_motion(cmu_trc)


def test_markerless_keypoints_in_a_trc_file_are_fitted_as_the_body25_set(tmp_path):
    # OpenCap and other markerless systems write the BODY_25 keypoints (joint centres, face and feet points)
    # triangulated to 3D as TRC: no shipped set had their names, so none was found.
    from primctl.kinematics.body import default_body, motion_configurations
    from primctl.kinematics.fitting import solve_markers
    from primctl.kinematics.virtual import Imperfections, virtual_markers
    from primctl.mocap import read_amc, read_asf

    skeleton = read_asf(data.CMU / "86.asf")
    motion = read_amc(data.recording("86_01"), skeleton=skeleton)
    motion.frames = motion.frames[:600:2]
    body = default_body("body25")
    stream = virtual_markers(body, motion_configurations(motion, body, skeleton), 60.0,
                             Imperfections(noise_mm=10.0, seed=3))  # video keypoints: centimetre noise
    path = tmp_path / "opencap.trc"
    write_trc(path, stream.names, stream.positions, 60.0, units="m")  # OpenSim's frame: Y up, as the model's
    recording = Recording(path, MarkerOptions())
    assert recording.marker_summary["marker_set"] == "body25" and recording.marker_summary["missing"] == []
    assert recording.marker_summary["up_axis"] == "+y"
    solved = solve_markers(recording.body, recording.markers)
    joints = list(recording.body.joint_names)
    for joint in ("ltibia_rx", "rtibia_rx", "lradius_rx", "rradius_rx", "lfemur_rx", "rfemur_rx"):
        k = joints.index(joint)
        error = np.degrees(np.abs(solved["joints"][:, k] - stream.truth.joints[:, k]))
        assert np.median(error) < 5.0, (joint, np.median(error))  # measured 1.3 to 3.9


@pytest.mark.parametrize("rate", [100.0, 120.0])
def test_ik_to_amc_of_a_capture_not_at_120_hz_says_the_rate_the_amc_cannot(cmu_points, tmp_path, rate):
    # An AMC file does not say its frame rate: the AMC written from a 100 Hz capture was read back at CMU's 120 Hz
    # by learn, segment, replay and retarget, and ik said nothing of it.
    path = tmp_path / f"take{rate:g}.trc"
    write_trc(path, cmu_points.labels, cmu_points.positions[:240], rate)
    result = run_primctl("ik", path, "--report", tmp_path / "r.json", "-o", tmp_path / "fit.amc")
    told = f"--frame-rate {rate:g}" in result.stderr
    assert told == (rate != 120.0), result.stderr
    if told:
        assert "fit.amc" in result.stderr and f"{rate:g} Hz" in result.stderr
        report = tmp_path / "seg.json"
        run_primctl("segment", tmp_path / "fit.amc", "--frame-rate", f"{rate:g}", "--report", report)
        import json

        assert json.loads(report.read_text())["frame_rates"] == {str(tmp_path / "fit.amc"): rate}
