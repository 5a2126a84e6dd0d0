"""C3D files of real labs, on the bundled real captures (python/primctl/data/c3d/) and files made from them:
gaps (negative residuals, exact zeros), units per point, label prefixes, points that are not markers, files
without labels or points, the marker set a file's labels choose, label maps, the lab's up axis."""

import json
import os
import shutil
import struct
import subprocess
import sys

import c3d
import numpy as np
import pytest

from conftest import run_primctl
from primctl import data
from primctl.kinematics.body import MARKER_SET_FILES, default_body
from primctl.kinematics.lab_frame import lab_to_model
from primctl.kinematics.markerset import MARKER_SETS, WAND_MARKERS, choose_marker_set, marker_set, read_marker_set
from primctl.live.netns import in_namespace
from primctl.mocap import MocapFormatError, read_amc, read_asf
from primctl.mocap.c3d_file import common_prefix, read_c3d, read_c3d_points, write_c3d
from primctl.sources import MarkerOptions, open_source
from quiet import quietly

HEAD = ["LFHD", "RFHD", "LBHD", "RBHD"]
FEET = ["LHEE", "RHEE", "LTOE", "RTOE"]
EXPECTED_SET = {"cmu_135_02": "cmu41", "pig_static": "plug-in-gait", "pig_movement": "plug-in-gait"}


@pytest.fixture(scope="module")
def real():
    return {name: quietly(read_c3d_points, data.capture(name)) for name in data.REAL_CAPTURES}


def _height_of(recording, names):
    """The mean model-frame height (y) of the named markers over the frames that see them."""
    columns = [recording.body.marker_names.index(n) for n in names]
    return float(np.nanmean(recording.markers[:, columns, 1]))


def _copy(points, path, positions=None, labels=None, up_axis="+z", frames=None):
    """The points of a real file written again (lab frame), e.g. with gaps or labels of another lab."""
    positions = points.positions if positions is None else positions
    write_c3d(path, labels or points.names, positions[:frames], points.frame_rate, up_axis=up_axis)
    return path


def test_zero_positions_are_gaps_as_a_qualisys_export_stores_them(tmp_path, real):
    points = real["pig_movement"]
    positions = points.positions[:200].copy()
    rng = np.random.default_rng(4)
    planted = rng.random(positions.shape[:2]) < 0.2
    assert np.isfinite(positions).all()  # the real walk is gap-filled: every gap below is a planted one
    positions[planted] = 0.0  # written as (0, 0, 0) with a residual word of 0: valid for the C3D convention
    path = _copy(points, tmp_path / "qualisys.c3d", positions, up_axis="+z")
    with open(path, "rb") as handle:
        residuals = np.stack([p[:, 3] for _, p, _ in quietly(lambda: list(c3d.Reader(handle).read_frames()))])
    assert (residuals >= 0).all()  # the package decodes every sample as seen, the zero ones included
    read = quietly(read_c3d_points, path)
    assert np.array_equal(np.isnan(read.positions[:, :, 0]), planted)
    assert read.gaps["zero position"].sum() == planted.sum() and read.gaps["negative residual"].sum() == 0
    report = tmp_path / "learn.json"
    result = run_primctl("learn", path, "--report", report)
    assert f"gaps {100 * planted.mean():.1f} % of the samples (0 negative residual, {planted.sum()} zero position" \
        in result.stderr
    summary = json.loads(report.read_text())["marker_sets"][str(path)]
    assert summary["gap_fraction"] == pytest.approx(planted.mean())
    assert summary["gaps"] == {"negative residual": 0, "zero position": int(planted.sum()), "beyond 100 m": 0}


def test_negative_residuals_are_gaps(tmp_path, real):
    points = real["cmu_135_02"]
    positions = points.positions[:100].copy()
    hidden = np.random.default_rng(5).random(positions.shape[:2]) < 0.1
    positions[hidden] = np.nan  # write_c3d marks these with a residual of -1
    read = quietly(read_c3d_points, _copy(points, tmp_path / "vicon.c3d", positions))
    assert np.array_equal(np.isnan(read.positions[:, :, 0]), hidden)
    assert read.gaps["negative residual"].sum() == hidden.sum() and read.gaps["zero position"].sum() == 0


def _write_with_units(path, labels, positions_mm_by_unit, units, rate):
    """A C3D file whose POINT:UNITS has one unit per point (as some exporters write it)."""
    writer = c3d.Writer(point_rate=rate)
    writer.set_point_labels(labels)
    width = max(len(u) for u in units)
    writer.point_group.add_str("UNITS", "one unit per point", "".join(u.ljust(width) for u in units), width,
                               len(units))
    frames = []
    for frame in positions_mm_by_unit:
        points = np.zeros((len(labels), 5), dtype=np.float32)
        points[:, :3] = frame
        frames.append((points, np.zeros((0, 0), dtype=np.float32)))
    writer.add_frames(frames)
    with open(path, "wb") as handle:
        writer.write(handle)


def test_learning_a_capture_whose_every_frame_lacks_markers_says_nothing_was_learned(tmp_path, real):
    # All of the IK's markers but two occluded in every frame: it printed "marker RMS median None mm" after
    # "learned 1 segments", as if something had been.
    points = real["cmu_135_02"]
    positions = np.array(points.positions[:600], dtype=float)
    positions[:, 2:, :] = np.nan
    path = _copy(points, tmp_path / "occluded.c3d", positions=positions)
    result = run_primctl("learn", path, check=False)
    assert result.returncode == 0, result.stderr
    assert "None mm" not in result.stderr
    assert "IK on occluded.c3d: no frame solved: each of its 600 frames has fewer markers" in result.stderr
    assert "note: occluded.c3d: nothing was learned from it" in result.stderr


def test_one_unit_per_point_is_read_per_point(tmp_path, real):
    points = real["cmu_135_02"]
    metres = points.positions[:30]
    names = points.names
    units = ["mm" if k % 3 else "cm" for k in range(len(names))] + ["deg"]
    per_unit = {"mm": 1e3, "cm": 1e2}
    values = np.concatenate([metres * np.array([per_unit[u] for u in units[:-1]])[None, :, None],
                             np.full((len(metres), 1, 3), 45.0)], axis=1)  # and an angle, in degrees
    path = tmp_path / "units.c3d"
    _write_with_units(path, names + ["LKneeAngles"], values, units, points.frame_rate)
    read = quietly(read_c3d_points, path)
    assert read.names == names and read.extra == ["LKneeAngles"]  # the point in degrees is not a marker
    np.testing.assert_allclose(read.positions, metres, atol=2e-6)


def test_a_point_of_unknown_unit_is_refused_naming_it(tmp_path, real):
    points = real["cmu_135_02"]
    units = ["mm"] * (len(points.names) - 1) + ["furlong"]
    path = tmp_path / "odd.c3d"
    _write_with_units(path, points.names, points.positions[:5] * 1e3, units, points.frame_rate)
    with pytest.raises(MocapFormatError, match=f"odd.c3d: POINT:UNITS is 'furlong' for point {points.names[-1]}"):
        quietly(read_c3d_points, path)


@pytest.mark.parametrize("prefix", ["male:", "Subject:", "lab:Subject:", "Subject_", "S01-", "Bob "])
def test_label_prefixes_of_any_form_are_stripped(tmp_path, real, prefix):
    points = real["pig_static"]
    labels = [prefix + n for n in points.names] + [prefix + "PELO", "*7"]
    positions = np.concatenate([points.positions[:20], points.positions[:20, :2]], axis=1)
    read = quietly(read_c3d_points, _copy(points, tmp_path / "prefixed.c3d", positions, labels))
    assert read.names == points.names
    assert read.prefix == prefix
    assert read.extra == [prefix + "PELO", "*7"]  # a Plug-in Gait segment frame, an unlabelled point


def test_labels_that_share_only_their_first_letters_keep_them():
    left = ["LFHD", "LBHD", "LSHO", "LELB", "LKNE", "LANK"]
    assert common_prefix(left) == ""
    assert common_prefix(["L_" + n for n in ["ASIS", "PSIS"]]) == "L_"  # a separator: taken as a prefix
    assert common_prefix(["Subject_LFHD"]) == ""  # one label: nothing to compare with


def test_points_that_are_not_markers_are_left_out(real):
    points = real["pig_static"]
    with open(data.capture("pig_static"), "rb") as handle:
        reader = quietly(c3d.Reader, handle)
        angles = [str(a).strip() for a in reader.get("POINT:ANGLES").string_array]
        labels = [str(a).strip() for a in reader.point_labels]
    assert set(points.names) == set(MARKER_SETS["plug-in-gait"])
    assert set(angles) <= set(points.extra) and not set(angles) & set(points.names)
    assert len(points.names) + len(points.extra) == len(labels)
    assert all(label.startswith("*") or label in angles or len(label) == 4 for label in points.extra)


def _patched(path, target, edit):
    raw = bytearray(path.read_bytes())
    edit(raw)
    target.write_bytes(bytes(raw))
    return target


def _point_group_id(raw) -> int:
    at = raw.index(b"POINT")
    return -struct.unpack("b", raw[at - 1:at])[0]


def _rename_point_parameter(raw, name: bytes, new: bytes) -> None:
    group = _point_group_id(raw)
    start = 512 * (raw[0] - 1)  # the parameter section's first block (header byte 0, counted from 1)
    at = raw.index(name, start)
    while struct.unpack("b", raw[at - 1:at])[0] != group:
        at = raw.index(name, at + 1)
    raw[at:at + len(name)] = new


def test_files_without_labels_or_points_are_refused_naming_the_file(tmp_path, real):
    written = _copy(real["cmu_135_02"], tmp_path / "take.c3d", frames=10)
    unlabelled = _patched(written, tmp_path / "unlabelled.c3d",
                          lambda raw: _rename_point_parameter(raw, b"LABELS", b"LABELX"))

    def no_points(raw):
        _rename_point_parameter(raw, b"USED", b"USEX")
        raw[2:4] = struct.pack("<H", 0)  # the header's point count

    empty = _patched(written, tmp_path / "empty.c3d", no_points)
    for path, needle in ((unlabelled, "has no POINT:LABELS parameter"), (empty, "holds no points")):
        result = run_primctl("learn", path, check=False)
        assert result.returncode == 3, result.stderr
        assert result.stderr.startswith(f"primctl: {path}: {needle}") and "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("name", data.REAL_CAPTURES)
def test_the_marker_set_a_real_file_matches_is_chosen(name):
    recording = quietly(open_source, data.capture(name))
    summary = recording.marker_summary
    assert summary["marker_set"] == EXPECTED_SET[name] and summary["chosen"] == "by its labels"
    assert summary["found"] == MARKER_SETS[EXPECTED_SET[name]] and summary["missing"] == []
    assert recording.body.marker_names == MARKER_SETS[EXPECTED_SET[name]]


def test_a_file_of_primctl_own_markers_chooses_its_set(tmp_path):
    body = default_body()
    positions = np.random.default_rng(2).normal(size=(5, len(body.marker_names), 3))
    path = tmp_path / "virtual.c3d"
    write_c3d(path, body.marker_names, positions, 120.0)  # all 34 are Plug-in Gait markers too
    assert quietly(open_source, path).marker_summary["marker_set"] == "standard34"


def test_a_run_says_which_markers_it_found_and_which_are_missing(tmp_path, real):
    points = real["cmu_135_02"]
    dropped = ["LFWT", "RSHN", "RMT5"]
    kept = [k for k, n in enumerate(points.names) if n not in dropped]
    path = _copy(points, tmp_path / "fewer.c3d", points.positions[:300, kept], [points.names[k] for k in kept],
                 up_axis=None)
    result = run_primctl("learn", path, "--report", tmp_path / "r.json")
    lines = result.stderr.splitlines()
    found = next(line for line in lines if line.startswith("fewer.c3d: found: "))
    missing = next(line for line in lines if line.startswith("fewer.c3d: missing: "))
    assert missing.split(": ")[-1].split() == [n for n in MARKER_SETS["cmu41"] if n in dropped]
    assert set(found.split(": ")[-1].split()) == set(MARKER_SETS["cmu41"]) - set(dropped)
    assert f"marker set cmu41 (by its labels): {len(kept)} of its 41 markers found" in result.stderr
    summary = json.loads((tmp_path / "r.json").read_text())["marker_sets"][str(path)]
    assert sorted(summary["missing"]) == sorted(dropped)


def test_a_marker_set_can_be_named(tmp_path):
    recording = quietly(open_source, data.capture("pig_static"), MarkerOptions(marker_set="standard34"))
    assert recording.marker_summary["chosen"] == "named" and len(recording.marker_summary["found"]) == 34
    unknown = run_primctl("learn", data.capture("pig_static"), "--marker-set", "plugingait", check=False)
    assert unknown.returncode == 3 and "plug-in-gait" in unknown.stderr


@pytest.mark.parametrize("entry, needle", [
    ('LFHDX = "LFHD"', '"LFHDX" is not a label of'),
    ('"Subject:LFHD" = "LFHD"', '"Subject:LFHD" is not a label of'),
    ('LFHD = "LFHDD"', 'the marker set has no marker LFHDD'),
    ('LKneeAngles = "LKNE"', "is a point of"),
])
def test_a_label_map_entry_the_file_or_set_lacks_is_refused_listing_what_they_have(tmp_path, real, entry, needle):
    mapping = tmp_path / "labels.toml"
    mapping.write_text(f"[labels]\n{entry}\n")
    result = run_primctl("learn", data.capture("pig_static"), "--label-map", mapping, check=False)
    assert result.returncode == 3, result.stderr
    assert result.stderr.startswith(f"primctl: {mapping}: [labels] ") and needle in result.stderr
    listed = real["pig_static"].names if "is not a label" in needle else MARKER_SETS["plug-in-gait"]
    if "is a point of" not in needle:
        assert all(name in result.stderr for name in listed)


def test_a_label_map_giving_two_of_the_file_s_points_one_marker_is_refused(tmp_path, real):
    # LFHD = "LBHD" and RFHD = "LBHD" was taken: the file's LBHD left out, one of the two forehead points used
    # ("points LFHD and RFHD are both marker LBHD: the one with data in 323 of 323 frames is used"), the
    # head drawn and learned from whichever it was, exit 0.
    mapping = tmp_path / "labels.toml"
    mapping.write_text('[labels]\nLFHD = "LBHD"\nRFHD = "LBHD"\n')
    result = run_primctl("learn", data.capture("pig_static"), "--label-map", mapping, check=False)
    assert result.returncode == 3, result.stderr
    assert result.stderr.startswith(f"primctl: {mapping}: [labels] \"LFHD\" and \"RFHD\" both give marker LBHD a "
                                    f"point of ") and "a marker is one point" in result.stderr, result.stderr
    # Two entries for one point (its whole label and its name) are one choice, as before.
    points = real["pig_static"]
    path = _copy(points, tmp_path / "bob.c3d", labels=[f"Bob:{n}" for n in points.names], frames=40)
    mapping.write_text('[labels]\n"Bob:LFHD" = "LBHD"\nLFHD = "LBHD"\nLBHD = "LFHD"\n')
    recording = quietly(open_source, path, MarkerOptions(label_map=str(mapping)))
    assert recording.marker_summary["missing"] == []


def test_a_label_map_renames_the_labels_of_a_real_file(tmp_path, real):
    points = real["cmu_135_02"]
    path = _copy(points, tmp_path / "numbered.c3d", labels=[f"M{k}" for k in range(len(points.names))], frames=50)
    mapping = tmp_path / "labels.toml"
    mapping.write_text("[labels]\n" + "".join(f'M{k} = "{n}"\n' for k, n in enumerate(points.names)))
    recording = quietly(open_source, path, MarkerOptions(label_map=str(mapping)))
    assert recording.marker_summary["marker_set"] == "cmu41" and recording.marker_summary["missing"] == []


def test_the_lab_up_axis_is_mapped_to_the_model_so_bodies_stand(tmp_path, real):
    for name in data.REAL_CAPTURES:  # Z up: stated by the Plug-in Gait files, shown by the CMU file's markers
        recording = quietly(open_source, data.capture(name))
        assert recording.marker_summary["up_axis"] == "+z"
        assert _height_of(recording, HEAD) - _height_of(recording, FEET) > 1.0
    points = real["pig_static"]
    model = points.positions @ lab_to_model("+z").T
    for axis in ("+x", "-x", "+y", "-y", "-z"):
        lab = model @ lab_to_model(axis)  # the same trial recorded by a lab whose up axis is `axis`
        for stated in (axis, None):
            path = _copy(points, tmp_path / f"lab{axis}{stated}.c3d", lab, up_axis=stated, frames=60)
            recording = quietly(open_source, path)
            assert recording.marker_summary["up_axis"] == axis
            assert recording.marker_summary["up_axis_from"] == ("POINT:Y_SCREEN" if stated else "the markers")
            assert _height_of(recording, HEAD) - _height_of(recording, FEET) > 1.0


def test_the_up_axis_setting_overrides_the_file(tmp_path):
    recording = quietly(open_source, data.capture("pig_static"), MarkerOptions(up_axis="y"))
    assert recording.marker_summary["up_axis"] == "+y" and recording.marker_summary["up_axis_from"] == "--up-axis"
    assert abs(_height_of(recording, HEAD) - _height_of(recording, FEET)) < 0.5  # lying: the setting was wrong


@pytest.mark.parametrize("name", list(MARKER_SET_FILES))
def test_the_shipped_marker_sets_are_what_the_generator_makes(name):
    shipped = read_marker_set(data.CMU.parent / "models" / MARKER_SET_FILES[name])
    made = marker_set(read_asf(data.CMU / "86.asf"), name)
    assert [m.name for m in shipped] == [m.name for m in made] == MARKER_SETS[name]
    assert [m.link for m in shipped] == [m.link for m in made]
    np.testing.assert_allclose([m.offset for m in shipped], [m.offset for m in made], atol=1e-5)
    assert [m.prior for m in shipped] == [m.prior for m in made]
    assert {m.name for m in shipped if m.prior == 0} == {m.name for m in made if {m.name, m.name[1:]} & WAND_MARKERS}


@pytest.mark.parametrize("name", list(MARKER_SETS))
def test_a_file_of_a_set_s_labels_is_given_that_set(name):
    # Every shipped set is chosen for a file whose labels are its markers, whatever else the sets share (Plug-in
    # Gait's lower body is all in standard34 and in Plug-in Gait's full body; its sacral variant in neither).
    assert choose_marker_set(MARKER_SETS[name]) == name
    assert choose_marker_set([label.lower() for label in MARKER_SETS[name]]) == name


def test_the_bundled_amc_covers_the_same_frames_as_its_c3d(real):
    motion = read_amc(data.CAPTURES / "cmu_135_02.amc.gz", skeleton=read_asf(data.CAPTURES / "cmu_135.asf"))
    assert len(motion) == len(real["cmu_135_02"]) and motion.frame_rate == real["cmu_135_02"].frame_rate


def test_read_c3d_keeps_matching_a_set_by_name(tmp_path, real):
    points = real["pig_movement"]
    recording = quietly(read_c3d, data.capture("pig_movement"), MARKER_SETS["standard34"])
    assert recording.missing == [] and set(recording.unmatched_labels) == set(points.names) - set(
        MARKER_SETS["standard34"])


def test_the_live_engine_takes_a_real_capture_with_its_marker_set():
    # udpm only inside a private network namespace (this machine's multicast must not leave it)
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", data.capture("pig_movement"), "--url",
               "udpm://239.255.76.67:7667?ttl=0", "--speed", "0", "--no-view", "--quiet"]
    result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    frames = len(quietly(read_c3d_points, data.capture("pig_movement")))
    assert "marker set plug-in-gait (by its labels)" in result.stderr and "missing: none" in result.stderr
    assert f"{frames} frames sent, {frames} processed (0 lost" in result.stdout


def test_a_live_session_of_markers_is_listed_in_the_knowledge_base_as_learn_lists_it(tmp_path):
    # kb info said "pig_movement.c3d (markers): 323 frames" for `learn` and "pig_movement.c3d: 323 frames" for
    # `start --source` of the same capture: the live session's markers went through the IK as well.
    from conftest import run_primctl

    capture = data.capture("pig_movement")
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", capture, "--url",
               "udpm://239.255.76.67:7667?ttl=0", "--speed", "0", "--no-view", "--quiet", "--kb", tmp_path / "l.db"]
    result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    run_primctl("learn", capture, "--kb", tmp_path / "o.db")
    frames = len(quietly(read_c3d_points, capture))
    for kb in ("l.db", "o.db"):
        info = run_primctl("kb", "info", tmp_path / kb).stdout
        assert f"{capture} (markers): {frames} frames" in info, info


def _listened_segments(tmp_path, listen_options, replay_options, name):
    """(the listener's segments as (start, end, node), its output): `start --source lcm` of the bundled CMU
    capture replayed in the namespace with `replay_options`."""
    from conftest import listen_and_replay
    from primctl.kb.store import open_knowledge_base

    url = "udpm://239.255.76.67:7667?ttl=0"
    kb = tmp_path / f"{name}.sqlite"
    result = listen_and_replay(tmp_path, ["--url", f"'{url}'", "--no-view", "--kb", kb, *listen_options],
                               [data.capture("cmu_135_02"), "--url", f"'{url}'", "--speed", 4, *replay_options],
                               timeout=300)
    assert result.returncode == 0 and "listener exit 0" in result.stdout, result.stdout + result.stderr
    store = open_knowledge_base(kb)
    try:
        return [(r["start"], r["end"], r["node"]) for r in store.segment_rows()], result.stdout
    finally:
        store.close()


def test_a_lab_stream_with_another_up_axis_is_turned_by_the_engine_and_an_unturned_one_said(tmp_path):
    """A lab's markers streamed Z up (as Vicon and Qualisys give them) were taken as they came by `start --source
    lcm`, in the model's Y-up frame: the body fitted lying on its side, with nothing said (--up-axis was for C3D
    files only). `--up-axis z` has the engine turn every frame: the session learns what the same capture learns
    streamed in the model's frame; without it the first frames' warning names the axis."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    cmu41 = ["--marker-set", "cmu41"]
    # replay turns the file into the model's frame
    upright, told = _listened_segments(tmp_path, cmu41, [], "upright")
    assert upright and "up axis" not in told and "markers on the bus: 41 of the cmu41 set's 41" in told
    # replay --up-axis y: the capture's own Z-up coordinates go on the bus as they are in the file.
    turned, told = _listened_segments(tmp_path, [*cmu41, "--up-axis", "z"], ["--up-axis", "y"], "turned")
    assert turned == upright and "up axis" not in told
    # Neither the axis nor the set given (the engine's default set, standard34): both said.
    lying, told = _listened_segments(tmp_path, [], ["--up-axis", "y"], "lying")
    assert "the markers show the lab's up axis as +z" in told and "--up-axis z" in told
    assert "start again with --marker-set cmu41" in told


def test_a_lab_stream_s_label_map_names_the_markers_as_the_stream_does(tmp_path):
    """`start --source lcm --label-map L` ignored the map (it renamed C3D labels only): a bridge sending
    "Subj:LFHD" reached primd, which matches names exactly, with none of the set's markers. The engine's marker
    lines now carry the stream's names; a map naming a marker the set lacks, two labels for one marker, or a label
    primd's configuration cannot hold is refused naming the map."""
    from primctl import _core
    from primctl.live.engine_config import engine_config_text
    from primctl.sources import MarkerOptions
    from primctl.kinematics.markerset import MarkerSetError

    def options(table):
        path = tmp_path / "labels.toml"
        path.write_text("[labels]\n" + "".join(f'"{k}" = "{v}"\n' for k, v in table.items()))
        return MarkerOptions(marker_set="cmu41", label_map=str(path))

    body = MarkerOptions(marker_set="cmu41").body()
    streamed = options({"Subj:LFHD": "LFHD", "Subj:rfhd": "rfhd"}).stream_names(body)
    assert streamed[:3] == ["Subj:LFHD", "LBHD", "Subj:rfhd"] and len(streamed) == 41
    text = engine_config_text(_core.LearnerSettings(), "markers", body=body, marker_names=streamed)
    assert "marker = Subj:LFHD head " in text and "marker = LBHD head " in text and "marker = LFHD " not in text
    for table, needle in (({"Subj:XYZ": "XYZ"}, "the marker set has no marker XYZ"),
                          ({"a": "LFHD", "b": "LFHD"}, '"a" and "b" both name marker LFHD'),
                          ({" ": "LFHD"}, "is not empty"),
                          ({"RFHD": "LFHD"}, "so two markers would be named RFHD")):
        with pytest.raises(MarkerSetError, match=needle):
            options(table).stream_names(body)


def test_a_lab_stream_s_first_frame_says_which_markers_it_names_and_suggests_the_set_it_matches():
    from primctl.kinematics.markerset import MARKER_SETS
    from primctl.sources.markers import stream_marker_lines

    cmu41 = MARKER_SETS["cmu41"]
    lines = stream_marker_lines(cmu41, MARKER_SETS["standard34"], "standard34")
    assert lines[0].startswith("markers on the bus: ") and "missing: " in lines[0] and "LASI" in lines[0]
    assert lines[1] == "warning: the stream's names are those of the cmu41 set (41 of its 41): start again with " \
                       "--marker-set cmu41"
    assert stream_marker_lines(cmu41, cmu41, "cmu41") == ["markers on the bus: 41 of the cmu41 set's 41 in the "
                                                          "first frame"]
    prefixed = stream_marker_lines([f"Subj:{n}" for n in cmu41], cmu41, "cmu41")
    assert "none of the set's markers is on the bus" in prefixed[-1] and "--label-map" in prefixed[-1]


def test_a_lab_stream_s_label_map_giving_a_marker_another_marker_s_name_is_refused(tmp_path):
    """A label map renaming marker LFHD to "RFHD" (a lab whose head markers are swapped) left marker RFHD streamed
    as its own name "RFHD" too: two of primd's marker lines named "RFHD", which matches names exactly, so one of
    the two markers got the other's point and the other none, silently. Refused, naming the map and both; the swap
    of both is what the map must say."""
    from primctl.sources import MarkerOptions
    from primctl.kinematics.markerset import MarkerSetError

    def options(table):
        path = tmp_path / "labels.toml"
        path.write_text("[labels]\n" + "".join(f'"{k}" = "{v}"\n' for k, v in table.items()))
        return MarkerOptions(marker_set="cmu41", label_map=str(path))

    body = MarkerOptions(marker_set="cmu41").body()
    with pytest.raises(MarkerSetError, match=r'"RFHD" = "LFHD".*marker RFHD keeps its own name RFHD'):
        options({"RFHD": "LFHD"}).stream_names(body)
    swapped = options({"RFHD": "LFHD", "LFHD": "RFHD"}).stream_names(body)
    assert swapped[body.marker_names.index("LFHD")] == "RFHD" and swapped[body.marker_names.index("RFHD")] == "LFHD"
    assert len(set(swapped)) == len(swapped)


def test_a_lab_stream_naming_all_the_set_s_markers_and_more_of_a_better_set_is_told_that_set():
    """A Plug-in Gait lab's stream (pig_movement's 39 markers) names all 34 of the engine's default set,
    standard34, which are Plug-in Gait's names: the session said "34 of 34", suggested nothing, and fitted every
    frame poorly (RTIB 100 mm off) on markers placed otherwise, where the same capture offline is solved on
    plug-in-gait, the set its labels match best."""
    from primctl.kinematics.markerset import MARKER_SETS
    from primctl.sources.markers import stream_marker_lines

    pig = MARKER_SETS["plug-in-gait"] + ["LTHAP", "C7_", "PELO"]  # (a lab's stream names more than a set)
    lines = stream_marker_lines(pig, MARKER_SETS["standard34"], "standard34")
    assert lines[0] == "markers on the bus: 34 of the standard34 set's 34 in the first frame"
    assert lines[1:] == ["warning: the stream's names are those of the plug-in-gait set (39 of its 39): start "
                         "again with --marker-set plug-in-gait"]
    # A stream of primctl's own 34 is also 34 of Plug-in Gait's: nothing to suggest.
    assert stream_marker_lines(MARKER_SETS["standard34"], MARKER_SETS["standard34"], "standard34") == [
        "markers on the bus: 34 of the standard34 set's 34 in the first frame"]


def test_a_lab_stream_s_markers_are_said_of_its_first_frame_that_sees_one():
    """A bridge sending frames before the subject is tracked (no names, or every marker hidden) had the session
    say of that first frame "none of the set's markers is on the bus", then nothing of the frames that followed:
    what is said is of the first frame with a marker seen."""
    from primctl.kinematics.markerset import MARKER_SETS
    from primctl.sources.markers import StreamMarkerCheck

    cmu41 = MARKER_SETS["cmu41"]
    check = StreamMarkerCheck(cmu41, "cmu41")
    assert check.frame([], []) == [] and check.frame(cmu41, [False] * 41) == []
    assert check.frame(cmu41[:40], [True] * 40) == ["markers on the bus: 40 of the cmu41 set's 41 in the first "
                                                    f"frame; missing: {cmu41[40]}"]
    assert check.done and check.frame([], []) == []


def test_a_lab_stream_s_names_with_white_space_reach_primd(tmp_path):
    """A lab whose subject is "Skeleton 001" streams "Skeleton 001:LFHD": its label map was refused (primd's
    marker lines are words), leaving no way to listen to it. The name goes percent-encoded in the marker line,
    which primd decodes (tests/cpp/primd/test_config.cpp, ReadsPercentEncodedMarkerNames)."""
    from primctl import _core
    from primctl.live.engine_config import engine_config_text
    from primctl.sources import MarkerOptions

    path = tmp_path / "labels.toml"
    path.write_text('[labels]\n"Skeleton 001:LFHD" = "LFHD"\n"50%\tRFHD" = "RFHD"\n')
    body = MarkerOptions(marker_set="cmu41").body()
    streamed = MarkerOptions(marker_set="cmu41", label_map=str(path)).stream_names(body)
    assert streamed[:3] == ["Skeleton 001:LFHD", "LBHD", "50%\tRFHD"]
    text = engine_config_text(_core.LearnerSettings(), "markers", body=body, marker_names=streamed)
    assert "marker = Skeleton%20001:LFHD head " in text and "marker = 50%25%09RFHD head " in text


def test_the_engine_s_status_line_says_when_its_last_frame_was_not_fitted():
    # A stream whose names changed mid-session (or whose markers all hid) had every later frame fail the IK, and
    # the status line said "IK poor fits 700 (last frame:  0 mm off)": a marker of no name, no error.
    import primctl_msgs
    from primctl.live.controller import engine_status_line

    m = primctl_msgs.engine_status_t()
    m.state, m.frames, m.nodes, m.ik_failures, m.ik_poor_fits = "running", 1800, 1, 1100, 700
    line = engine_status_line(m, 120.0)
    assert "IK failures 1100, IK poor fits 700 (last frame not fitted: too few of the set's markers)" in line, line
    m.ik_worst_marker, m.ik_max_error_mm = "LTHI", 99.2
    assert "IK poor fits 700 (last frame: LTHI 99 mm off)" in engine_status_line(m, 120.0)


def test_a_stream_whose_markers_stop_being_fitted_is_said_once_until_they_are_again():
    # A bridge renaming its markers mid-session (another subject name) had every later frame fail the IK: the
    # segments went on being cut from the last pose held, and only the status line's counter told.
    import primctl_msgs
    from primctl.live.controller import FitWatch

    def status(frames, failures):
        m = primctl_msgs.engine_status_t()
        m.state, m.frames, m.ik_failures = "running", frames, failures
        return m

    watch = FitWatch()
    assert watch.status(status(400, 0)) is None and watch.status(status(800, 30)) is None  # some fitted
    warning = watch.status(status(1200, 430))
    assert warning is not None and "none of the last 400 marker frames" in warning and "names" in warning
    assert watch.status(status(1600, 830)) is None  # said once
    assert watch.status(status(2000, 900)) is None and watch.status(status(2400, 1300)) is not None  # again
    assert FitWatch().status(status(30, 30)) is None  # (too few frames to tell)


def test_a_lab_stream_in_millimetres_is_said_from_its_first_frames():
    # marker_frame_t's positions are metres; a bridge from Vicon DataStream or NatNet passes on the millimetres
    # those SDKs give. Such a stream (the bundled capture times 1000) was fitted every frame "poor" (1800 of 1800,
    # "last frame: RHEE 902913 mm off") and learned from, with no word of the unit; C3D and TRC files were warned
    # of by the same span rule (files._check_body_size). The first frames' check says it, naming the span.
    from primctl.kinematics.lab_frame import StreamUpAxis, lab_to_model
    from primctl.sources import MarkerOptions, open_source

    body = MarkerOptions(marker_set="cmu41").body()
    markers = open_source(data.capture("cmu_135_02"), MarkerOptions(marker_set="cmu41")).markers  # model frame
    for scale, up, needle in ((1000.0, "auto", "in millimetres"), (0.01, "auto", "in metres"), (1.0, "auto", None),
                              (1000.0, "z", "in millimetres")):
        watch, said = StreamUpAxis(body.model, up), []
        frames = markers * scale if up == "auto" else (markers * scale) @ lab_to_model("z")  # (the lab's Z up)
        for frame in frames[:StreamUpAxis.FRAMES + 5]:
            warning = watch.frame(frame)
            if warning is not None:
                said.append(warning)
        if needle is None:
            assert said == [], said
        else:
            assert len(said) == 1 and "the markers span" in said[0] and needle in said[0], (scale, said)
            assert "marker_frame_t positions are metres" in said[0] and "lying" not in said[0], said


def test_a_lab_stream_s_markers_that_stop_being_seen_mid_session_are_named_and_so_are_new_names():
    # A whole leg hidden for five seconds (a subject behind a box, a camera knocked), or a marker renamed by the
    # bridge mid-session (LFHD sent as LFHD_x): the IK went on fitting the rest, holding the leg where it was
    # last seen, the segments were learned from that, and nothing was said (the first frame's check was all; the
    # engine's status names only each frame's worst marker). The watch names the set's markers not seen for two
    # seconds, the names on the bus the set does not have, and the markers seen again.
    from primctl.kinematics.markerset import MARKER_SETS
    from primctl.sources.markers import StreamMarkerWatch

    names = list(MARKER_SETS["cmu41"])
    watch, said = StreamMarkerWatch(names, rate=100.0), []
    leg = ["LTHI", "LKNE", "LSHN", "LANK"]
    for f in range(1000):
        frame = [("LFHD_x" if n == "LFHD" and f >= 700 else n) for n in names]
        seen = [not (n in leg and 100 <= f < 600) and not (n == "LWRA" and f % 2) for n in names]  # LWRA flickers
        said += [(f, line) for line in watch.frame(frame, seen)]
    assert [f for f, _ in said] == [299, 600, 899], said
    assert said[0][1].startswith("warning: markers of the set not seen for 2 s (200 frames): LTHI LKNE LSHN LANK")
    assert said[1][1] == "markers seen again: LTHI LKNE LSHN LANK"
    assert said[2][1].startswith("warning: markers of the set not seen for 2 s (200 frames): LFHD")
    assert "the frames name markers the set does not have: LFHD_x" in said[2][1] and "--label-map" in said[2][1]
    assert "LWRA" not in " ".join(line for _, line in said)
    # Every marker gone for a second or more (the subject out of the volume): one line, not 41 names.
    watch = StreamMarkerWatch(names, rate=100.0)
    said = [(f, line) for f in range(800) for line in watch.frame(names, [not 100 <= f < 500] * len(names))]
    assert [f for f, _ in said] == [299, 500], said
    assert said[0][1].startswith("warning: none of the set's markers seen for 2 s (200 frames)"), said
    assert said[1][1].startswith("markers seen again: LFHD") and "(41 in all)" in said[1][1], said


def test_a_lab_stream_at_another_rate_than_the_session_s_is_said_from_its_capture_times():
    # A Qualisys lab streaming at 250 Hz (or Vicon at 100 or 200) and started without --rate: the engine took
    # its frames as 120 Hz, so every segment and window was cut at the wrong time scale (a primitive of a
    # 250 Hz stream is half as long as the same motion's in a 120 Hz knowledge base), and nothing said so. The
    # frames' capture times tell the stream's rate; a replay at another speed keeps them (not the arrival times).
    from primctl.sources.markers import StreamRate

    for stream, session, said in ((250.0, 120.0, True), (100.0, 120.0, True), (120.0, 120.0, False),
                                  (200.0, 200.0, False), (121.0, 120.0, False)):
        watch, lines = StreamRate(session), []
        for f in range(400):
            lines += watch.frame(1000 + f, int(5e6 + f * 1e6 / stream))
        if said:
            assert len(lines) == 1 and f"come at {stream:g} Hz" in lines[0] and f"--rate {stream:g}" in lines[0] \
                and f"{session:g} Hz" in lines[0], (stream, lines)
        else:
            assert lines == [], (stream, lines)
    # Frames without capture times (utime 0, or not moving on), or renumbered: nothing to tell by.
    for utime in (lambda f: 0, lambda f: 7, lambda f: int(1e9 - f * 4000)):
        watch = StreamRate(120.0)
        assert sum((watch.frame(f, utime(f)) for f in range(400)), []) == []


def test_a_jump_of_the_senders_clock_in_the_first_second_is_not_taken_for_the_stream_s_rate():
    # A bridge whose clock NTP steps an hour forward (or a few seconds back, then on) a quarter of a second into
    # the stream: the rate was taken from the span since the first frame, "the stream's frames come at
    # 0.008333 Hz ... start again with --rate 0.008333" (a rate no session takes) for a 120 Hz stream.
    from primctl.sources.markers import StreamRate

    for jump in (3600e6, 30e6, -10e6, -0.5e6):
        for stream, session in ((120.0, 120.0), (250.0, 120.0)):
            watch, lines = StreamRate(session), []
            for f in range(600):
                lines += watch.frame(f, int(5e6 + f * 1e6 / stream + (jump if f >= 30 else 0)))
            if stream == session:
                assert lines == [], (jump, lines)
            else:
                assert len(lines) == 1 and "come at 250 Hz" in lines[0] and "--rate 250" in lines[0], (jump, lines)
    # Lost frames are not a slower stream: the capture time per frame is taken across them.
    watch = StreamRate(120.0)
    assert sum((watch.frame(f, int(f * 1e6 / 120)) for f in range(0, 1200, 3)), []) == []


def test_a_lab_stream_of_another_set_than_a_calibrated_subject_s_is_told_the_set_it_names():
    # A Plug-in Gait lab's stream to an engine given a subject calibrated on the CMU set: "32 of the
    # .../markers.toml set's 41; missing: RBAC LFWT ..." and every frame a poor fit (323 of 323), the set the
    # stream does name suggested only when the body's set is a shipped one, not a subject's or one's own file.
    from primctl.kinematics.markerset import MARKER_SETS
    from primctl.sources.markers import stream_marker_lines

    pig, cmu41 = MARKER_SETS["plug-in-gait"], MARKER_SETS["cmu41"]
    lines = stream_marker_lines(pig, cmu41, "/lab/s135/markers.toml")
    assert lines[0].startswith("markers on the bus: 32 of the /lab/s135/markers.toml set's 41"), lines
    assert len(lines) == 2 and lines[1].startswith("warning: the stream's names are those of the plug-in-gait set "
                                                   "(39 of its 39), the /lab/s135/markers.toml set names 32 "
                                                   "of them"), lines
    assert "calibrate" in lines[1], lines
    assert stream_marker_lines(cmu41, cmu41, "/lab/s135/markers.toml") == [
        "markers on the bus: 41 of the /lab/s135/markers.toml set's 41 in the first frame"]


def test_a_lab_stream_naming_a_marker_twice_is_said_from_its_first_frame():
    # Two subjects in the volume, a bridge stripping their prefixes (Bob:LFHD and Ann:LFHD both sent as LFHD):
    # primd reads the last of each name, so the body was fitted to a mix of the two, with nothing said.
    from primctl.kinematics.markerset import MARKER_SETS
    from primctl.sources.markers import stream_marker_lines

    cmu41 = list(MARKER_SETS["cmu41"])
    lines = stream_marker_lines(cmu41 + cmu41[:5], cmu41, "cmu41")
    assert any(line.startswith("warning: the frames name 5 of the set's markers more than once: LFHD LBHD RFHD "
                               "RBHD C7") and "the last of each" in line for line in lines), lines
    assert not any("more than once" in line for line in stream_marker_lines(cmu41 + ["Wand1", "Wand1"], cmu41,
                                                                            "cmu41"))
