"""The marker path given damaged captures and clashing files, as users met it: inputs are never overwritten,
frames the IK cannot solve are said (not passed off as motion), duplicate and absurd samples are handled and
said, and the figures printed are those the written files give."""

from __future__ import annotations

import json
import re
import shutil
import warnings

import numpy as np
import pytest

from conftest import run_primctl
from primctl import data
from primctl.kinematics.asf_urdf import metres_per_unit
from primctl.mocap import read_asf
from primctl.mocap.c3d_file import MAX_COORDINATE_M, read_c3d_points, write_c3d

MOVEMENT = data.CMU.parent / "c3d" / "pig_movement.c3d"
STATIC = data.CMU.parent / "c3d" / "pig_static.c3d"


def _points():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_c3d_points(MOVEMENT)


def _variant(tmp_path, name, change):
    """pig_movement.c3d with its marker positions (n, M, 3 metres) changed by `change(names, positions)`, which
    returns (names, positions)."""
    p = _points()
    names, positions = change(list(p.names), p.positions.copy())
    path = tmp_path / name
    write_c3d(path, names, positions, p.frame_rate, "+z")
    return path


@pytest.fixture(scope="module")
def subject(tmp_path_factory):
    folder = tmp_path_factory.mktemp("subject") / "pig"
    run_primctl("calibrate", STATIC, "-o", folder)
    return folder


def test_an_amc_s_skeleton_written_beside_it_never_replaces_an_input(tmp_path):
    # `ik -o X.amc` writes X.asf beside it: with --asf X.asf it used to scale the user's skeleton in place.
    asf = tmp_path / "mine.asf"
    shutil.copy(data.CMU / "86.asf", asf)
    before = asf.read_bytes()
    result = run_primctl("ik", MOVEMENT, "--asf", asf, "--report", tmp_path / "r.json", "-o", tmp_path / "mine.amc",
                         check=False)
    assert result.returncode == 2 and "mine.asf" in result.stderr and "--asf" in result.stderr
    assert asf.read_bytes() == before and not (tmp_path / "r.json").exists()
    # Nor an output of the same run.
    result = run_primctl("ik", MOVEMENT, "--report", tmp_path / "x.asf", "-o", tmp_path / "x.amc", check=False)
    assert result.returncode == 2 and "x.asf" in result.stderr
    assert not (tmp_path / "x.asf").exists()


def test_the_files_of_a_subject_folder_are_inputs_no_command_overwrites(tmp_path, subject):
    folder = tmp_path / "pig"
    shutil.copytree(subject, folder)
    kept = {p.name: p.read_bytes() for p in folder.iterdir()}
    runs = [("calibrate", MOVEMENT, "--model", folder / "model.urdf", "--marker-set", folder / "markers.toml",
             "-o", folder),
            ("retarget", MOVEMENT, "--subject", folder, "--robot", "g1", "-o", folder / "calibration.json"),
            ("ik", MOVEMENT, "--subject", folder, "--report", folder / "calibration.json")]
    for args in runs:
        result = run_primctl(*args, check=False)
        assert result.returncode == 2, (args, result.stderr)
        assert "choose another file" in result.stderr
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == kept


def test_a_capture_without_a_solvable_frame_is_refused_and_nothing_is_written(tmp_path):
    path = _variant(tmp_path, "allgap.c3d", lambda n, q: (n, q * np.nan))
    for args in [("ik", path, "--report", tmp_path / "r.json", "-o", tmp_path / "j.csv"),
                 ("retarget", path, "--robot", "g1", "-o", tmp_path / "g1.csv")]:
        result = run_primctl(*args, check=False)
        assert result.returncode == 3, result.stderr
        assert "allgap.c3d" in result.stderr and "ik.min_markers" in result.stderr
    assert list(tmp_path.iterdir()) == [path]


def _gap_in_the_middle(names, positions):
    positions[100:200] = np.nan
    return names, positions


def test_frames_the_ik_cannot_solve_are_counted_and_said(tmp_path, subject):
    path = _variant(tmp_path, "gapmid.c3d", _gap_in_the_middle)
    result = run_primctl("ik", path, "--subject", subject, "--report", tmp_path / "r.json", "-o", tmp_path / "j.amc")
    assert "100 of 323 frames have fewer than 4 markers" in result.stderr and "last solved pose" in result.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["too_few_marker_frames"] == 100 and report["frames"] == 323
    # Learning on a robot keeps the IK's account in the report (it had none), and says the frames.
    result = run_primctl("learn", path, "--subject", subject, "--robot", "g1", "--report", tmp_path / "l.json")
    assert "100 of 323 frames have fewer than 4 markers" in result.stderr
    fit = json.loads((tmp_path / "l.json").read_text())["ik"][str(path)]
    assert fit["too_few_marker_frames"] == 100
    # A frame without markers has no pose to draw.
    result = run_primctl("show", "pose", f"{path}@150", "--subject", subject, "-o", tmp_path / "p.png", check=False)
    assert result.returncode != 0 and "frame 150 has 0 markers" in result.stderr
    assert not (tmp_path / "p.png").exists()


def test_a_label_written_twice_takes_the_point_with_data_and_says_so(tmp_path):
    def duplicate(names, positions):
        k = names.index("LFHD")
        empty = positions.copy()
        empty[:, k] = np.nan
        return names + ["LFHD"], np.concatenate([empty, positions[:, [k]]], axis=1)

    path = _variant(tmp_path, "dup.c3d", duplicate)
    result = run_primctl("ik", path, "--report", tmp_path / "r.json")
    assert "LFHD and LFHD are both marker LFHD" in result.stderr and "323 of 323 frames is used" in result.stderr
    assert "not in the set" not in result.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["per_marker_error_mm"]["LFHD"] is not None and report["occluded_fraction"] == 0


def test_a_label_map_naming_whole_labels_chooses_one_of_two_subjects(tmp_path):
    def two(names, positions):
        return ["Bob:" + n for n in names] + ["Ann:" + n for n in names], \
            np.concatenate([positions, positions + [2.0, 0.0, 0.0]], axis=1)

    path = _variant(tmp_path, "two.c3d", two)
    names = list(_points().names)
    labels = tmp_path / "ann.toml"
    labels.write_text("[labels]\n" + "".join(f'"Ann:{n}" = "{n}"\n' for n in names))
    run_primctl("ik", path, "--report", tmp_path / "bob.json", "-o", tmp_path / "bob.csv")
    result = run_primctl("ik", path, "--label-map", labels, "--report", tmp_path / "ann.json", "-o", tmp_path / "ann.csv")
    assert "both marker" not in result.stderr  # every marker chosen by the map
    bob = np.genfromtxt(tmp_path / "bob.csv", delimiter=",", skip_header=1)
    ann = np.genfromtxt(tmp_path / "ann.csv", delimiter=",", skip_header=1)
    # Ann stands 2 m along the lab's x: the fitted base is 2 m away from Bob's (the lab's x is the model's x).
    assert np.median(np.linalg.norm(ann[:, 2:5] - bob[:, 2:5], axis=1)) == pytest.approx(2.0, abs=0.02)


def test_a_label_map_onto_a_marker_the_file_has_says_which_point_is_left_out(tmp_path):
    labels = tmp_path / "swap.toml"
    labels.write_text('[labels]\n"LFHD" = "RFHD"\n')
    result = run_primctl("ik", MOVEMENT, "--label-map", labels, "--report", tmp_path / "r.json")
    assert "gives marker RFHD the point LFHD, so the file's point RFHD is left out" in result.stderr


def test_samples_no_capture_volume_holds_are_gaps_and_counted(tmp_path):
    def wild(names, positions):
        positions[:, names.index("LSHO")] = 1e24
        positions[10:20, names.index("RSHO"), 2] = 1.5 * MAX_COORDINATE_M
        return names, positions

    path = _variant(tmp_path, "huge.c3d", wild)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        read = read_c3d_points(path)
    beyond = read.gaps[f"beyond {MAX_COORDINATE_M:g} m"]
    assert beyond[read.names.index("LSHO")] == len(read) and beyond[read.names.index("RSHO")] == 10
    assert beyond.sum() == len(read) + 10
    assert np.isnan(read.positions[:, read.names.index("LSHO")]).all()
    result = run_primctl("ik", path, "--report", tmp_path / "r.json")
    assert f"{len(read) + 10} beyond 100 m" in result.stderr
    assert json.loads((tmp_path / "r.json").read_text())["marker_error_mm"]["median"] < 100


def test_an_unreadable_subject_summary_still_gives_the_subject_s_skeleton_not_a_generic_one(tmp_path, subject):
    # The skeleton beside the AMC is the subject's model.urdf's (joint_files.body_skeleton); calibration.json, which
    # it was once scaled from (and refused when unreadable, rather than giving the generic skeleton), is not read.
    folder = tmp_path / "pig"
    shutil.copytree(subject, folder)
    (folder / "calibration.json").write_text("{bad")
    run_primctl("ik", MOVEMENT, "--subject", folder, "--report", tmp_path / "r.json", "-o", tmp_path / "j.amc")
    written, generic = read_asf(tmp_path / "j.asf"), read_asf(data.CMU / "86.asf")
    scales = {bone: written.bones[bone].length / b.length for bone, b in generic.bones.items() if b.length > 0}
    assert max(abs(s - 1) for s in scales.values()) > 0.05  # (the subject's bones, not subject 86's)
    urdf = (folder / "model.urdf").read_text()
    at = urdf.index('<joint name="ltibia_rx"')
    tibia = np.array(urdf[urdf.index('xyz="', at) + 5:urdf.index('"', urdf.index('xyz="', at) + 5)].split(), float)
    assert written.bones["lfemur"].length * metres_per_unit(written) == pytest.approx(np.linalg.norm(tibia), abs=1e-6)


def test_an_asf_that_is_not_the_model_s_is_refused_before_the_ik(tmp_path):
    other = tmp_path / "other.asf"
    other.write_text((data.CMU / "86.asf").read_text().replace("lfemur", "lthigh"))
    result = run_primctl("ik", MOVEMENT, "--asf", other, "--report", tmp_path / "o.json", "-o", tmp_path / "o.amc",
                         check=False)
    assert result.returncode == 3 and "other.asf" in result.stderr and "lfemur" in result.stderr
    assert "IK of" not in result.stderr and not (tmp_path / "o.json").exists()


def test_calibrate_prints_what_the_written_subject_gives_with_the_ik(tmp_path):
    result = run_primctl("calibrate", STATIC, "-o", tmp_path / "s")
    summary = json.loads((tmp_path / "s" / "calibration.json").read_text())
    run_primctl("ik", STATIC, "--subject", tmp_path / "s", "--report", tmp_path / "r.json")
    report = json.loads((tmp_path / "r.json").read_text())
    assert summary["ik_marker_error_mm"] == report["marker_error_mm"]
    assert f"the IK of the subject over these frames: {report['marker_error_mm']['median']:.1f}" in result.stderr


def test_body_options_on_a_joint_angle_recording_are_refused_not_ignored(tmp_path, subject):
    # `retarget 86_01.amc.gz --subject S` used to retarget the recording's own skeleton and say nothing of S.
    result = run_primctl("retarget", data.recording("86_01"), "--subject", subject, "--robot", "g1",
                         "-o", tmp_path / "a.csv", check=False)
    assert result.returncode == 2 and "--subject: for marker input" in result.stderr
    assert not (tmp_path / "a.csv").exists()
    # With markers made from it, the subject is the body the IK fits.
    result = run_primctl("retarget", data.recording("86_01"), "--virtual-markers", "--subject", subject, "--robot",
                         "g1", "-o", tmp_path / "v.csv", check=False)
    assert result.returncode == 0, result.stderr


def test_body_options_where_no_marker_is_read_are_refused_by_learn_start_and_replay(tmp_path, subject):
    # `learn 86_01.amc.gz --subject S`, `start --source 86_01.amc.gz --marker-set cmu41` and `replay 86_01.amc.gz
    # --model M` learned or sent the recording's own joint angles and said nothing of the option.
    amc = str(data.recording("86_01"))
    model = subject / "model.urdf"
    runs = [(["learn", amc, "--subject", subject, "--report", tmp_path / "l.json"], "--subject"),
            (["learn", amc, "--marker-set", "cmu41", "--label-map", tmp_path / "none.toml"],
             "--marker-set and --label-map"),
            (["start", "--source", amc, "--marker-set", "cmu41", "--url", "memq://", "--no-view"], "--marker-set"),
            (["start", "--source", "lcm", "--joints-like", amc, "--model", model, "--url", "memq://", "--no-view"],
             "--model"),
            (["replay", amc, "--model", model, "--url", "memq://"], "--model")]
    for arguments, named in runs:
        result = run_primctl(*arguments, check=False)
        assert result.returncode == 2 and f"primctl: {named}: for marker input" in result.stderr, \
            (arguments, result.stderr)
    assert not (tmp_path / "l.json").exists()
    # Where markers are read they are taken: a C3D file among the recordings, or virtual markers. (The AMC's
    # channels and the IK's are the same joints in another order: learned together, the IK's are taken in the
    # AMC's order by name, test_channel_order.py.)
    result = run_primctl("learn", amc, MOVEMENT, "--subject", subject, "--report", tmp_path / "m.json", check=False)
    assert result.returncode == 0 and "for marker input" not in result.stderr, result.stderr
    assert "[2/2] pig_movement (IK)" in result.stderr, result.stderr
    result = run_primctl("start", "--source", amc, "--virtual-markers", "--subject", subject, "--url", "memq://",
                         "--no-view", check=False)
    assert result.returncode == 2 and "needs a bus both share" in result.stderr, result.stderr


def test_clashing_options_and_bad_marker_files_exit_by_their_kind_naming_the_file(tmp_path, subject):
    model = data.CMU.parent / "models" / "cmu86.urdf"
    shipped = (data.CMU.parent / "models" / "cmu86_plug-in-gait.toml").read_text()
    twice = tmp_path / "twice.toml"
    twice.write_text(shipped.replace('name = "RFHD"', 'name = "LFHD"', 1))
    elsewhere = tmp_path / "elsewhere.toml"
    elsewhere.write_text(shipped.replace('link = "head"', 'link = "hed"', 1))
    notanumber = tmp_path / "nan.toml"
    notanumber.write_text(re.sub(r"offset = \[[^]]*\]", "offset = [nan, 0.0, 0.0]", shipped, count=1))
    cases = [  # (arguments, exit status, what the message says); each gave 4, 5 or 6 without the file named
        (["--subject", subject, "--marker-set", "plug-in-gait"], 2, "not both"),
        (["--model", model], 2, "needs both --model and --marker-set"),
        (["--model", model, "--marker-set", twice], 3, "twice.toml: marker[2]: marker LFHD is defined twice"),
        (["--model", model, "--marker-set", elsewhere], 3, "elsewhere.toml"),
        (["--model", model, "--marker-set", notanumber], 3, "nan.toml: marker[0]"),
        (["--label-map", tmp_path / "none.toml"], 3, "none.toml: cannot read"),
    ]
    for extra, status, message in cases:
        result = run_primctl("ik", MOVEMENT, *extra, "--report", tmp_path / "r.json", check=False)
        assert result.returncode == status and message in result.stderr, (extra, result.returncode, result.stderr)
    allgap = _variant(tmp_path, "allgap.c3d", lambda n, q: (n, q * np.nan))
    result = run_primctl("calibrate", allgap, "-o", tmp_path / "s", check=False)
    assert result.returncode == 3 and "allgap.c3d: no frame of 0:323" in result.stderr
    assert not (tmp_path / "s").exists()


def test_options_of_c3d_input_that_a_picture_would_not_use_are_refused_not_ignored(tmp_path, subject):
    # `show primitive N --up-axis z --marker-set cmu41 --label-map F` drew the same picture as without them, and so
    # did `show pose 86_01.amc.gz@100 --up-axis z`; on a robot knowledge base `--model`/`--subject` changed nothing.
    human, robot = tmp_path / "human.sqlite", tmp_path / "talos.sqlite"
    run_primctl("learn", data.recording("86_01"), "--kb", human, "--report", tmp_path / "h.json")
    run_primctl("learn", data.recording("86_01"), "--robot", "talos", "--kb", robot, "--report", tmp_path / "t.json")
    labels = tmp_path / "labels.toml"
    labels.write_text('[labels]\nLFHD = "LFHD"\n')

    def primitive_of(report):
        return next(n["id"] for n in json.loads(report.read_text())["nodes"] if n["primitive"])

    refused = [(["show", "primitive", primitive_of(tmp_path / "h.json"), "--kb", human], options, named)
               for options, named in ((["--up-axis", "z"], "--up-axis"), (["--label-map", labels], "--label-map"),
                                      (["--marker-set", "cmu41"], "--marker-set"))]
    refused += [(["show", "primitive", primitive_of(tmp_path / "t.json"), "--kb", robot], options, named)
                for options, named in ((["--model", data.CMU.parent / "models" / "cmu86.urdf"], "--model"),
                                       (["--subject", subject], "--subject"))]
    refused += [(["show", "pose", f"{data.recording('86_01')}@100"], options, named)
                for options, named in ((["--up-axis", "z"], "--up-axis"), (["--label-map", labels], "--label-map"),
                                       (["--marker-set", "cmu41"], "--marker-set"))]
    for command, options, named in refused:
        output = tmp_path / "p.png"
        result = run_primctl(*command, *options, "-o", output, check=False)
        assert result.returncode == 2 and result.stderr.startswith(f"primctl: {named}:"), (command, options,
                                                                                             result.stderr)
        assert not output.exists()
    # The body options a picture does use still work: a human primitive on a subject's body, a C3D pose.
    run_primctl("show", "primitive", primitive_of(tmp_path / "h.json"), "--kb", human, "--subject", subject, "-o",
                tmp_path / "s.png")
    run_primctl("show", "pose", f"{STATIC}@10", "--up-axis", "z", "-o", tmp_path / "c.png")
    assert (tmp_path / "s.png").exists() and (tmp_path / "c.png").exists()


def test_a_shipped_set_on_a_model_whose_link_frames_are_not_the_shipped_model_s_is_warned_of(tmp_path):
    # A shipped set's offsets are in the shipped model's link frames (subject 86's ASF axes). On a model made by
    # `model from-bvh` from a BVH file of CMU's bone names (its links in the world's axes at rest), `--marker-set
    # plug-in-gait` was taken without a word: its elbow markers sat 38 cm from the elbows and the calibration moved
    # them there. On a model of another CMU skeleton (the same axes) the set is only generic, and not warned of.
    run_primctl("ik", MOVEMENT, "--report", tmp_path / "r.json", "-o", tmp_path / "fit.bvh")
    run_primctl("model", "from-bvh", tmp_path / "fit.bvh", "-o", tmp_path / "bvh.urdf")
    result = run_primctl("ik", MOVEMENT, "--model", tmp_path / "bvh.urdf", "--marker-set", "plug-in-gait",
                         "--report", tmp_path / "b.json")
    assert re.search(r"warning: .*bvh\.urdf: the plug-in-gait set's offsets are in the shipped model's link frames, "
                     r"and \d+ of the links it is on are turned from them here \(up to \d+ degrees: \w+\)",
                     result.stderr), result.stderr
    run_primctl("model", "from-asf", data.CAPTURES / "cmu_135.asf", "-o", tmp_path / "135.urdf")
    alike = run_primctl("ik", MOVEMENT, "--model", tmp_path / "135.urdf", "--marker-set", "plug-in-gait",
                        "--report", tmp_path / "c.json")
    assert "link frames" not in alike.stderr, alike.stderr
    shipped = run_primctl("ik", MOVEMENT, "--model", data.CMU.parent / "models" / "cmu86.urdf", "--marker-set",
                          "plug-in-gait", "--report", tmp_path / "d.json")
    assert "link frames" not in shipped.stderr, shipped.stderr


def test_a_marker_set_whose_every_weight_is_0_is_refused_naming_it(tmp_path):
    # Every frame showed all 39 markers, and ik said "no frame has the 4 markers of the set the IK needs".
    weightless = tmp_path / "weightless.toml"
    weightless.write_text((data.CMU.parent / "models" / "cmu86_plug-in-gait.toml").read_text()
                          .replace("weight = 1\n", "weight = 0\n"))
    result = run_primctl("ik", MOVEMENT, "--model", data.CMU.parent / "models" / "cmu86.urdf", "--marker-set",
                         weightless, "--report", tmp_path / "r.json", check=False)
    assert result.returncode == 3, result.stderr
    assert "weightless.toml: every marker has weight 0" in result.stderr and "no frame has" not in result.stderr
