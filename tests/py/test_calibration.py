"""The marker path on its own: `primctl ik` (its report and joint-angle files) and `primctl calibrate` (a
subject fitted to a trial), on virtual captures made here and on the bundled real captures
(python/primctl/data/c3d/) with the shipped lab marker sets."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from conftest import run_primctl
from subjects import unlike_subject
from primctl import _core, data
from primctl.kinematics.fitting import solve_markers
from primctl.kinematics.body import body_from_skeleton, default_body, forward, load_body, motion_configurations
from primctl.kinematics.markerset import MarkerSetError, read_marker_set, write_marker_set
from primctl.kinematics.subject import (ARM_CENTRES, STANDING_BONES, THORAX_MARKERS, arm_centre_settings, calibrate_body,
                                       hip_centre_landmarks, leg_centre_settings, load_subject, scaled_urdf,
                                       standing_joints, write_subject)
from primctl.kinematics.virtual import Imperfections, virtual_markers
from primctl.mocap import read_amc, read_asf
from primctl.mocap.c3d_file import read_c3d, read_c3d_points, read_subject_measurements, write_c3d
from primctl.mocap.errors import InputWarning
from primctl.sources import MarkerOptions
from primctl.sources.files import Recording

REAL = data.CMU.parent / "c3d"
REPORT_FIELDS = {"frames", "occluded_fraction", "converged_fraction", "poor_fit_frames", "too_few_marker_frames",
                 "marker_error_mm", "per_marker_error_mm",
                 "marker_set", "markers_found", "markers_missing", "up_axis"}


def _capture(tmp_path, body, frames=360, dropout=0.0, name="take.c3d"):
    """A virtual C3D capture of 86_01's first frames on `body` (its markers where `body` has them)."""
    motion = read_amc(data.recording("86_01"))
    truth = motion_configurations(motion, body, read_asf(data.CMU / "86.asf"))
    stream = virtual_markers(body, truth, motion.frame_rate,
                             Imperfections(noise_mm=1.0, dropout=dropout, occlusion_frames=12, seed=3))
    positions = stream.positions[:frames]
    path = tmp_path / name
    write_c3d(path, body.marker_names, positions, motion.frame_rate)
    return path, positions


def _subject_body():
    """(the shipped body, a subject unlike it: markers up to 3 cm away, longer thighs)."""
    generic = default_body()
    return generic, unlike_subject(generic, away_m=0.03)


def _ik_report(*args):
    run_primctl("ik", *args)
    report_path = args[args.index("--report") + 1]
    return json.loads(open(report_path).read())



def test_ik_help_names_every_field_of_its_report():
    # `ik --help` listed the report's fields without poor_fit_frames, too_few_marker_frames and up_axis.
    text = " ".join(run_primctl("ik", "--help").stdout.split("options:", 1)[1].split())
    described = text[text.index("--report REPORT"):text.index("-o OUTPUT")]
    assert all(field in described for field in REPORT_FIELDS), (sorted(REPORT_FIELDS), described)

def test_the_ik_report_says_how_many_frames_fit_and_which_markers_did_not(tmp_path):
    body = default_body()
    path, positions = _capture(tmp_path, body, dropout=0.1)
    moved = positions.copy()
    knee = body.marker_names.index("LKNE")
    moved[100:130, knee, 0] += 0.38  # a marker 380 mm off in 30 frames
    write_c3d(path, body.marker_names, moved, 120.0)
    report = _ik_report(path, "--report", tmp_path / "ik.json", "-o", tmp_path / "joints.csv")
    assert set(report) == REPORT_FIELDS
    assert report["frames"] == len(positions)
    assert report["occluded_fraction"] == pytest.approx(np.mean(~np.isfinite(positions).all(axis=2)), abs=1e-6)
    assert 0.05 < report["occluded_fraction"] < 0.2
    # The frames with the marker far off (where it is seen) are not converged; clean frames (1 mm noise) are.
    off = int(np.isfinite(positions[100:130, knee]).all(axis=1).sum())
    assert off > 20
    assert round(report["converged_fraction"] * len(positions)) <= len(positions) - off
    assert report["converged_fraction"] > 0.8
    assert set(report["marker_error_mm"]) == {"median", "p95"}
    assert report["marker_error_mm"]["median"] < 3.0
    assert list(report["per_marker_error_mm"]) == body.marker_names
    assert all(0 < e < 5 for e in report["per_marker_error_mm"].values())
    assert report["marker_set"] == "standard34" and report["markers_found"] == body.marker_names
    assert report["markers_missing"] == []
    header = (tmp_path / "joints.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["frame", "time"] and header[-len(body.joint_names):] == body.joint_names


def test_calibration_fits_a_subject_and_ik_uses_it(tmp_path):
    generic, subject = _subject_body()
    trial, _ = _capture(tmp_path, subject, frames=600, name="trial.c3d")
    take, _ = _capture(tmp_path, subject, frames=360, name="take.c3d")
    write_marker_set(generic.model.markers, tmp_path / "markers.toml")
    run_primctl("calibrate", trial, "--frames", "0:600", "--model", data.CMU.parent / "models" / "cmu86.urdf",
                "--marker-set", tmp_path / "markers.toml", "-o", tmp_path / "subject")
    summary = json.loads((tmp_path / "subject" / "calibration.json").read_text())
    before, after = summary["marker_error_mm"]["before"]["median"], summary["marker_error_mm"]["after"]["median"]
    assert before > 15 and after < 3, (before, after)
    assert summary["segment_scales"]["lfemur"] == pytest.approx(1.07, abs=0.03)
    (tmp_path / "ik.toml").write_text("[ik]\nmax_marker_error_mm = 15.0\n")
    generic_fit = _ik_report(take, "--config", tmp_path / "ik.toml", "--report", tmp_path / "generic.json")
    subject_fit = _ik_report(take, "--subject", tmp_path / "subject", "--config", tmp_path / "ik.toml",
                             "--report", tmp_path / "subject.json")
    assert subject_fit["marker_error_mm"]["median"] < 3 < generic_fit["marker_error_mm"]["median"]
    assert subject_fit["converged_fraction"] > 0.9 > generic_fit["converged_fraction"]
    # The subject's set by its path (every subject's file is named markers.toml: the name alone said nothing).
    assert subject_fit["marker_set"] == os.fspath(tmp_path / "subject" / "markers.toml")
    assert generic_fit["marker_set"] == "standard34"


def test_the_subject_s_urdf_is_the_model_the_core_calibrated(tmp_path):
    # The scaled URDF written for a subject must be the core's BodyModel.scaled geometry, joint for joint.
    generic = default_body()
    links = list(generic.model.link_names)
    scales = np.ones(len(links))
    for link, scale in (("lfemur", 1.1), ("thorax", 0.9), ("lhipjoint", 1.2), ("rhumerus", 0.95)):
        scales[links.index(link)] = scale
    text = scaled_urdf(generic.urdf, {links[k]: s for k, s in enumerate(scales) if s != 1})
    written = _core.BodyModel.from_urdf(text, "scaled.urdf")
    written.set_markers(list(generic.model.markers))
    core = generic.model.scaled(scales)
    rng = np.random.default_rng(1)
    configurations = [rng.uniform(-0.4, 0.4, len(generic.joint_names)) for _ in range(5)]
    joints = np.clip(np.array(configurations), generic.model.lower_limits, generic.model.upper_limits)
    pose = (np.zeros((5, 3)), np.repeat(np.eye(3)[None], 5, axis=0), joints)
    a = _core.forward_kinematics(written, *pose)[1]
    b = _core.forward_kinematics(core, *pose)[1]
    assert np.abs(a - b).max() < 1e-9
    assert np.abs(a - _core.forward_kinematics(generic.model, *pose)[1]).max() > 0.01


def test_ik_writes_amc_that_replays_the_fit_on_its_own_skeleton(tmp_path):
    generic, subject = _subject_body()
    trial, _ = _capture(tmp_path, subject, frames=480, name="trial.c3d")
    run_primctl("calibrate", trial, "-o", tmp_path / "subject")
    run_primctl("ik", trial, "--subject", tmp_path / "subject", "--report", tmp_path / "ik.json",
                "-o", tmp_path / "fit.amc")
    skeleton = read_asf(tmp_path / "fit.asf")
    calibrated = load_subject(tmp_path / "subject")
    replayed = body_from_skeleton(skeleton, markers=list(calibrated.model.markers))
    motion = read_amc(tmp_path / "fit.amc", skeleton=skeleton)
    markers_amc = forward(replayed, motion_configurations(motion, replayed, skeleton))[1]
    # The same frames through the subject's model directly: the AMC is the fit, not an approximation of it.
    fit = solve_markers(calibrated, read_c3d(trial, calibrated.marker_names).positions)
    markers_fit = _core.forward_kinematics(calibrated.model, fit["base_positions"], fit["base_rotations"],
                                           fit["joints"])[1]
    assert len(motion) == 480
    assert np.abs(markers_amc - markers_fit).max() < 1e-4


@pytest.mark.parametrize("trial, take, frames", [
    ("cmu_135_02", "cmu_135_02", "0:600"),
    ("pig_static", "pig_movement", None),
])
def test_calibration_lowers_the_error_on_a_real_capture(tmp_path, trial, take, frames):
    trial, take = data.capture(trial), data.capture(take)
    run_primctl("calibrate", trial, *(["--frames", frames] if frames else []), "-o", tmp_path / "subject")
    before = _ik_report(take, "--report", tmp_path / "before.json")
    after = _ik_report(take, "--subject", tmp_path / "subject", "--report", tmp_path / "after.json")
    assert before["marker_error_mm"]["median"] > 30
    assert after["marker_error_mm"]["median"] < 0.5 * before["marker_error_mm"]["median"]
    assert after["converged_fraction"] > before["converged_fraction"]


def test_a_calibrated_subject_s_feet_have_the_heel_to_toe_line_square_to_the_shank():
    """The rule of the feet's pitch on the real CMU take: the calibrated feet are turned so that at the zero pose each heel-to-
    toe line is square to the shank, and their pitch is CMU's fit's on both sides (as fitted, the right foot was 11
    degrees flatter: the model's own right foot bone, subject 86's, points 9 degrees flatter than its left)."""
    from primctl.evaluation.joint_angles import angle_differences
    take = Recording(data.capture("cmu_135_02"), MarkerOptions(marker_set="cmu41"))
    amc = read_amc(data.CAPTURES / "cmu_135_02.amc.gz", skeleton=data.CAPTURES / "cmu_135.asf")
    pitch = {}
    for rule in (True, False):
        calibration = calibrate_body(take.body, take.markers[:1200], _core.CalibrationSettings(), _core.IkSettings(),
                                     foot_frames=rule)
        solved = solve_markers(calibration.body, take.markers)
        _, joints, _, _ = angle_differences(amc.channel_names, amc.frames, calibration.body.joint_names,
                                            np.rad2deg(solved["joints"]))
        pitch[rule] = (joints["lfoot_rx"], joints["rfoot_rx"])
        if not rule:
            assert "foot_frames" not in calibration.summary("t", (0, 1200), take.body)
            continue
        assert set(calibration.feet) == {"lfoot", "rfoot"}
        assert all(0 < abs(f["turned_deg"]) < 45 for f in calibration.feet.values())
        assert calibration.summary("t", (0, 1200), take.body)["foot_frames"] == calibration.feet
        model = calibration.body.model
        # The subject's URDF has the foot joints' limits moved with the turn, as the core's model.
        written = _core.BodyModel.from_urdf(calibration.body.urdf, "subject.urdf")
        names = list(model.joint_names)
        for side in "lr":
            k = names.index(side + "foot_rx")
            turn = np.deg2rad(calibration.feet[side + "foot"]["turned_deg"])
            assert written.lower_limits[k] == pytest.approx(take.body.model.lower_limits[k] - turn, abs=1e-4)
            assert written.upper_limits[k] == pytest.approx(model.upper_limits[k], abs=1e-9)
        assert np.allclose(written.lower_limits, model.lower_limits, atol=1e-9)
        links = list(model.link_names)
        frames, _ = _core.forward_kinematics(model, np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, len(model.joint_names))))
        offsets = {m.name: np.asarray(m.offset) for m in model.markers}
        for side in "lr":
            foot, shank = frames[0, links.index(side + "foot"), :3, :3], frames[0, links.index(side + "tibia"), :3, :3]
            line = foot @ (offsets[side.upper() + "TOE"] - offsets[side.upper() + "HEE"])
            line /= np.linalg.norm(line)
            along = shank @ model.origin_in_parent(links.index(side + "foot_rz_link"))
            assert abs(line @ along) / np.linalg.norm(along) < 1e-6
    assert max(pitch[True]) < 5.0
    assert pitch[False][1] > 8.0  # the test of the test: as fitted, the right foot's pitch is the model's bone


def _elbow_centres_along_the_axis_mm(body, trial):
    """Per side, the median distance along the fitted flexion axis between the fit's elbow centre (the forearm's
    joint) and Plug-in Gait's elbow centre from the trial's markers (the chord rule, adults' widths), mm."""
    solved = solve_markers(body, trial)
    frames = _core.forward_kinematics(body.model, solved["base_positions"], solved["base_rotations"],
                                      solved["joints"])[0]
    links, names = list(body.model.link_names), body.marker_names
    out = {}
    for side, left in (("L", True), ("R", False)):
        k = links.index(side.lower() + "radius")
        axis = frames[:, k, :3, :3] @ np.asarray(body.model.joint_axis(k))
        points = [trial[:, names.index(n)] for n in THORAX_MARKERS + tuple(side + n for n in ("SHO", "ELB", "WRA", "WRB"))]
        rule = _core.arm_centres(np.ascontiguousarray(np.stack(points, axis=1)), left, arm_centre_settings(None))[:, 1]
        out[side] = 1e3 * float(np.nanmedian(np.abs(np.einsum("ni,ni->n", rule - frames[:, k, :3, 3], axis))))
    return out


def test_a_movement_trial_s_calibration_puts_the_elbow_centres_where_plug_in_gait_s_rule_does():
    """The real CMU take calibrated on its first 10 s: along each elbow's flexion axis (where a hinge's motion does not
    place its centre) the fitted elbow centre is where Plug-in Gait's rule puts it from the markers, the elbow marker
    held half the elbow's width plus its radius from it; without the rule the left one sat 5 cm lateral."""
    take = Recording(data.capture("cmu_135_02"), MarkerOptions(marker_set="cmu41"))
    trial = take.markers[:1200]
    along = {}
    for prior in (None, 0.0):
        settings = _core.CalibrationSettings()
        if prior is not None:
            settings.hinge_marker_prior_frames = prior
        calibration = calibrate_body(take.body, trial, settings, _core.IkSettings())
        along[prior] = _elbow_centres_along_the_axis_mm(calibration.body, trial)
        summary = calibration.summary("t", (0, 1200), take.body)["elbow_markers"]
        assert ("adults' typical elbow width" if prior is None else "off") in summary["elbow_rule"]
        for side in "LR":
            if prior is None:
                assert summary[side + "ELB"]["fitted_mm"] == pytest.approx(44.5, abs=1.0)
            else:
                assert "hinge_marker_prior_frames is 0" in summary[side + "ELB"]["not applied"]
    assert max(along[None].values()) < 6.0, along
    assert along[0.0]["L"] > 30.0, along  # the test of the test: as fitted, the left elbow 5 cm lateral


def test_the_elbow_rule_takes_the_subject_s_elbow_width():
    """With the trial's elbow widths (Plug-in Gait's PROCESSING:LELBOWWIDTH / RELBOWWIDTH) the elbow marker is held
    half that width plus the marker's radius from the elbow's centre; a width no person has is not used."""
    take = Recording(data.capture("cmu_135_02"), MarkerOptions(marker_set="cmu41"))
    with pytest.warns(InputWarning, match="RELBOWWIDTH"):
        calibration = calibrate_body(take.body, take.markers[:600], _core.CalibrationSettings(), _core.IkSettings(),
                                     measurements={"LELBOWWIDTH": 61.0, "RELBOWWIDTH": 9000.0, "MARKERDIAMETER": 10.0})
    assert calibration.elbows["LELB"]["fitted_mm"] == pytest.approx(35.5, abs=1.0)
    assert calibration.elbows["RELB"]["fitted_mm"] == pytest.approx(42.5, abs=1.0)
    assert "one side" in calibration.elbows["elbow_rule"]


def test_the_standing_joints_are_the_legs_spine_and_neck_not_the_arms():
    names = default_body().joint_names
    held = dict(zip(names, standing_joints(names)))
    assert held["lfemur_rz"] == held["rtibia_rx"] == held["thorax_rx"] == held["head_ry"] == 1.0
    assert held["lhumerus_rx"] == held["rradius_rx"] == held["lclavicle_rz"] == 0.0
    assert {n.rsplit("_", 1)[0] for n in names if held[n]} == set(STANDING_BONES) & {n.rsplit("_", 1)[0] for n in names}


def test_a_static_trial_calibrated_as_one_stands_and_fits_the_movement_better(tmp_path):
    # pig_static calibrated as any trial fits itself by turning the left thigh ~40 degrees; held as standing (and
    # its hips placed), the subject fits the movement trial better (docs/kinematics.md: 21.5 -> 15.8 mm).
    static, movement = data.capture("pig_static"), data.capture("pig_movement")
    errors = {}
    for label, flags in (("any", []), ("static", ["--static"])):
        run_primctl("calibrate", static, *flags, "-o", tmp_path / label)
        errors[label] = _ik_report(movement, "--subject", tmp_path / label, "--report", tmp_path / f"{label}.json")
    assert errors["static"]["marker_error_mm"]["median"] < errors["any"]["marker_error_mm"]["median"] - 2.0
    assert errors["static"]["converged_fraction"] > errors["any"]["converged_fraction"]


def _vicon_points(path, labels):
    """Vicon Nexus' own model outputs in a static trial (lab frame, metres, mean over the frames): only to check
    our estimates against, never an input."""
    import c3d
    with open(path, "rb") as handle:
        reader = c3d.Reader(handle)
        names = [s.strip() for s in reader.get("POINT:LABELS").string_array]
        frames = np.stack([points[:, :3].copy() for _, points, _ in reader.read_frames()])
    return {label: 1e-3 * frames[:, names.index(label)].mean(axis=0) for label in labels}


def test_the_leg_centres_of_a_plug_in_gait_static_trial_are_vicon_s_own():
    # Plug-in Gait writes its thigh frame's origin (LFEO) at the knee centre and its proximal point (LFEP) at the
    # hip centre, the shank's origin (LTIO) at the ankle centre: our rule from the markers and the file's
    # measurements (PROCESSING) puts them where Vicon's model did.
    path = data.capture("pig_static")
    points = read_c3d_points(path)
    vicon = _vicon_points(path, ["LFEP", "RFEP", "LFEO", "RFEO", "LTIO", "RTIO"])
    settings = leg_centre_settings(read_subject_measurements(path))
    assert settings.left.leg_length_mm == 877 and settings.right.knee_width_mm == 139
    mean = {n: np.nanmean(points.positions[:, points.names.index(n)], axis=0)
            for n in ("LASI", "RASI", "LPSI", "RPSI") + tuple(s + m for s in "LR" for m in ("THI", "KNE", "TIB", "ANK"))}
    for side, left in (("L", True), ("R", False)):
        frame = np.array([[mean[n] for n in ("LASI", "RASI", "LPSI", "RPSI")] +
                          [mean[side + m] for m in ("THI", "KNE", "TIB", "ANK")]])
        hip, knee, ankle = _core.leg_centres(frame, left, settings)[0]
        assert np.linalg.norm(hip - vicon[side + "FEP"]) < 0.002
        assert np.linalg.norm(knee - vicon[side + "FEO"]) < 0.002
        assert np.linalg.norm(ankle - vicon[side + "TIO"]) < 0.002
        # Without the measurements (Harrington's hip rule, adult widths): within the rules' own spread.
        hip, knee, _ = _core.leg_centres(frame, left, _core.LegCentreSettings())[0]
        assert np.linalg.norm(hip - vicon[side + "FEP"]) < 0.03
        assert np.linalg.norm(knee - vicon[side + "FEO"]) < 0.04
    assert read_subject_measurements(data.capture("cmu_135_02")) == {}


def test_a_static_trial_s_hip_centres_place_the_hips_and_fit_the_movement_better(tmp_path):
    # pig_static with --static: the hips placed in the pelvis at Plug-in Gait's hip centres (docs/kinematics.md:
    # pig_movement 17.9 -> 16.6 mm); the standing prior alone left them 119 mm apart, Vicon's are 225 mm.
    static, movement = data.capture("pig_static"), data.capture("pig_movement")
    recording = Recording(static, MarkerOptions(marker_set="plug-in-gait"))
    settings, ik = _core.CalibrationSettings(), _core.IkSettings()
    errors, hips = {}, {}
    for label, centres in (("standing", False), ("hips", True)):
        calibration = calibrate_body(recording.body, recording.markers, settings, ik, static=True,
                                     measurements=read_subject_measurements(static), hip_centres=centres,
                                     arm_centres=())
        links = calibration.body.model.link_names
        origins = [np.asarray(calibration.body.model.origin_in_parent(links.index(f"{s}femur_rz_link"))) for s in "lr"]
        hips[label] = np.linalg.norm(origins[0] - origins[1])
        write_subject(tmp_path / label, calibration, calibration.summary(str(static), (0, recording.frames),
                                                                         recording.body))
        errors[label] = _ik_report(movement, "--subject", tmp_path / label, "--report", tmp_path / f"{label}.json")
    assert 0.20 < hips["hips"] < 0.25 and hips["standing"] < 0.18
    assert errors["hips"]["marker_error_mm"]["median"] < errors["standing"]["marker_error_mm"]["median"] - 1.0
    assert errors["hips"]["converged_fraction"] >= errors["standing"]["converged_fraction"]
    written = json.loads((tmp_path / "hips" / "calibration.json").read_text())
    assert written["joint_centres"]["hip_rule"].startswith("Davis")
    assert written["joint_centres"]["LHJC"]["fit_mm"] < 5
    # The written subject has the placed hips (its URDF is the model the core calibrated).
    loaded = load_subject(tmp_path / "hips").model
    links = loaded.link_names
    assert np.allclose(loaded.origin_in_parent(links.index("lfemur_rz_link")),
                       calibration.body.model.origin_in_parent(links.index("lfemur_rz_link")), atol=1e-9)


def _strict_json(path):
    def refuse(constant):
        raise ValueError(f"{path}: {constant} is not JSON")
    return json.loads(Path(path).read_text(), parse_constant=refuse)


def test_hip_centres_the_markers_do_not_give_are_not_placed(tmp_path):
    # With the pelvis markers occluded in every frame, the hips collapsed onto the pelvis' midline (32 mm apart),
    # calibration.json said the Davis rule was used and wrote its fit as NaN, which strict JSON readers refuse.
    static = data.capture("pig_static")
    recording = Recording(static, MarkerOptions(marker_set="plug-in-gait"))
    names = recording.body.marker_names
    markers = recording.markers.copy()
    for name in ("LASI", "RASI", "LPSI", "RPSI"):
        markers[:, names.index(name)] = np.nan
    with pytest.warns(InputWarning, match=r"joint centres not placed .*: LHJC \(0 frames\), RHJC \(0 frames\)"), \
            pytest.warns(InputWarning, match="LASI, RASI, LPSI, RPSI have no position in any of the 240 frames"):
        calibration = calibrate_body(recording.body, markers, _core.CalibrationSettings(), _core.IkSettings(),
                                     static=True, measurements=read_subject_measurements(static), source=str(static))
    assert not any("femur" in link for link in calibration.placed)
    assert calibration.landmarks["hip_rule"].startswith("none placed")
    write_subject(tmp_path / "s", calibration, calibration.summary(str(static), (0, recording.frames), recording.body))
    written = _strict_json(tmp_path / "s" / "calibration.json")
    assert written["joint_centres"]["LHJC"] == {"not placed": "its markers give it in 0 of 240 frames"}


def test_a_static_calibration_says_why_it_placed_no_hips():
    # On a marker set without Plug-in Gait's pelvis markers calibration.json wrote "joint_centres": null.
    take = data.capture("cmu_135_02")
    recording = Recording(take, MarkerOptions())
    calibration = calibrate_body(recording.body, recording.markers[:240], _core.CalibrationSettings(),
                                 _core.IkSettings(), static=True, arm_centres=())
    assert calibration.landmarks["hip_rule"].startswith("none: the marker set has not Plug-in Gait's pelvis")


def test_a_measurement_no_person_has_is_not_used_and_named(tmp_path):
    # Legs of 10 m (or measurements in metres) were used as they were: the hips placed 0.7 m low and swapped.
    static = data.capture("pig_static")
    recording = Recording(static, MarkerOptions(marker_set="plug-in-gait"))
    measurements = dict(read_subject_measurements(static), LLEGLENGTH=10000.0, RLEGLENGTH=0.866)
    with pytest.warns(InputWarning) as caught:
        calibration = calibrate_body(recording.body, recording.markers, _core.CalibrationSettings(),
                                     _core.IkSettings(), static=True, measurements=measurements, source=str(static),
                                     arm_centres=())
    said = [str(w.message) for w in caught]
    assert any("PROCESSING:LLEGLENGTH = 10000 mm is not a person's (300 to 1500 mm): not used" in m for m in said)
    assert any("PROCESSING:RLEGLENGTH = 0.866 mm" in m for m in said)
    assert calibration.landmarks["hip_rule"].startswith("Harrington")
    links = calibration.body.model.link_names
    origins = [np.asarray(calibration.body.model.origin_in_parent(links.index(f"{s}femur_rz_link"))) for s in "lr"]
    assert 0.18 < np.linalg.norm(origins[0] - origins[1]) < 0.26  # Vicon's: 0.225 m
    one_side = dict(read_subject_measurements(static), RLEGLENGTH=0.0)
    calibration = calibrate_body(recording.body, recording.markers, _core.CalibrationSettings(), _core.IkSettings(),
                                 static=True, measurements=one_side, arm_centres=())
    assert calibration.landmarks["hip_rule"] == ("left: Davis et al. 1991 as Plug-in Gait (leg length measured); "
                                                 "right: Harrington et al. 2007 (pelvis width and depth; no leg "
                                                 "length measured)")


def test_the_arm_centres_of_a_plug_in_gait_static_trial_are_vicon_s_own():
    # Plug-in Gait writes its clavicle frame's origin (LCLO) at the shoulder centre, the humerus' (LHUO) at the
    # elbow centre and the radius' (LRAO) at the wrist centre: our rules from the thorax and arm markers and the
    # file's shoulder offsets and elbow and wrist widths put them where Vicon's model did, in every frame.
    path = data.capture("pig_static")
    points = read_c3d_points(path)
    vicon = _vicon_points(path, [s + n for s in "LR" for n in ("CLO", "HUO", "RAO")])
    measurements = read_subject_measurements(path)
    settings = arm_centre_settings(measurements)
    assert settings.left.shoulder_offset_mm == 50 and settings.left.elbow_width_mm == 96
    assert settings.right.wrist_width_mm == 65
    for side, left in (("L", True), ("R", False)):
        frames = np.ascontiguousarray(np.stack([points.positions[:, points.names.index(n)] for n in
                                                ("C7", "T10", "CLAV", "STRN") + tuple(side + m for m in
                                                                                     ("SHO", "ELB", "WRA", "WRB"))],
                                               axis=1))
        for centres, tolerance in ((_core.arm_centres(frames, left, settings), 0.002),
                                   # Without the measurements (adults' typical widths): within a centimetre or so.
                                   (_core.arm_centres(frames, left, _core.ArmCentreSettings()), 0.015)):
            for k, name in enumerate(("CLO", "HUO", "RAO")):
                assert np.linalg.norm(centres[:, k].mean(axis=0) - vicon[side + name]) < tolerance, (side, name)
    # A missing wrist marker leaves the elbow and the wrist unknown, the shoulder known.
    frames[:, 7] = np.nan
    centres = _core.arm_centres(frames, False, settings)
    assert np.isfinite(centres[:, 0]).all() and np.isnan(centres[:, 1:]).all()


def test_a_static_trial_s_elbow_and_wrist_centres_fit_the_movement_better(tmp_path):
    # pig_static with --static: the elbows and wrists placed at Plug-in Gait's centres besides the hips
    # (docs/kinematics.md: pig_movement 17.1 -> 12.4 mm median, the forearm wands 23-25 -> 9-14 mm, the upper arm's
    # 30-32 -> 19-20; 27-28 without the centres while the generic wrist bar sat 9 cm up the forearm). With the trunk
    # and head markers' places before 2026-12-18 the forearm wands came to 8-10 mm and the upper arm's to 25-26 (13.3
    # mm median): where C7, CLAV and STRN hold the thorax trades the two (markerset._TRUNK).
    static, movement = data.capture("pig_static"), data.capture("pig_movement")
    recording = Recording(static, MarkerOptions(marker_set="plug-in-gait"))
    settings, ik = _core.CalibrationSettings(), _core.IkSettings()
    reports = {}
    for label, arms in (("hips", ()), ("arms", ARM_CENTRES)):
        calibration = calibrate_body(recording.body, recording.markers, settings, ik, static=True,
                                     measurements=read_subject_measurements(static), arm_centres=arms)
        write_subject(tmp_path / label, calibration, calibration.summary(str(static), (0, recording.frames),
                                                                         recording.body))
        reports[label] = _ik_report(movement, "--subject", tmp_path / label, "--report", tmp_path / f"{label}.json")
    assert ARM_CENTRES == ("EJC", "WJC")
    hips, arms = reports["hips"], reports["arms"]
    assert arms["marker_error_mm"]["median"] < 15.0 < hips["marker_error_mm"]["median"]
    assert arms["converged_fraction"] >= hips["converged_fraction"]
    for wand in ("LFRM", "RFRM"):
        assert arms["per_marker_error_mm"][wand] < min(14.0, 0.7 * hips["per_marker_error_mm"][wand])
    for wand in ("LUPA", "RUPA"):
        assert arms["per_marker_error_mm"][wand] < min(24.0, 0.8 * hips["per_marker_error_mm"][wand])
    written = json.loads((tmp_path / "arms" / "calibration.json").read_text())
    assert written["joint_centres"]["arm_links"] == {"LEJC": "lradius", "LWJC": "lhand", "REJC": "rradius",
                                                     "RWJC": "rhand"}
    assert written["joint_centres"]["arm_rule"].startswith("Plug-in Gait")
    # primctl calibrate --static makes the same subject.
    run_primctl("calibrate", static, "--static", "-o", tmp_path / "command")
    command = _ik_report(movement, "--subject", tmp_path / "command", "--report", tmp_path / "command.json")
    assert command["marker_error_mm"]["median"] == pytest.approx(arms["marker_error_mm"]["median"], abs=0.05)


@pytest.mark.parametrize("args, status, message", [
    (["calibrate", "{take}", "--frames", "10:5", "-o", "{tmp}/s"], 2, "not a frame range A:B"),
    (["calibrate", "{take}", "--frames", "5000:6000", "-o", "{tmp}/s"], 2, "has 120 frames"),
    (["calibrate", "{take}", "--model", "{model}", "-o", "{tmp}/s"], 2, "needs the model's --marker-set"),
    (["ik", "{take}", "--subject", "{tmp}/none", "--report", "{tmp}/r.json"], 3, "not a calibrated subject"),
    (["ik", "{take}", "--report", "{tmp}/r.json", "-o", "{tmp}/j.txt"], 2, "written as .csv, .amc or .bvh"),
    (["ik", "{take}", "--report", "{tmp}/r.json", "--subject", "{tmp}", "--model", "{model}"], 2, "not both"),
])
def test_the_marker_commands_refuse_bad_requests_naming_them(tmp_path, args, status, message):
    take, _ = _capture(tmp_path, default_body(), frames=120)
    model = data.CMU.parent / "models" / "cmu86.urdf"
    result = run_primctl(*[a.format(take=take, tmp=tmp_path, model=model) for a in args], check=False)
    assert result.returncode == status and message in result.stderr, result.stderr


def _pose_error_mm(stderr: str) -> float:
    return float(stderr.split("error median ", 1)[1].split(" mm", 1)[0])


@pytest.mark.parametrize("trial, take, frames", [
    ("cmu_135_02", "cmu_135_02", "0:600"),
    ("pig_static", "pig_movement", None),
])
def test_show_pose_with_a_subject_draws_it_upright_and_closer_to_the_markers(tmp_path, trial, take, frames):
    from primctl.view.poses import recording_pose

    run_primctl("calibrate", data.capture(trial), *(["--frames", frames] if frames else []), "-o", tmp_path / "s")
    spec = f"{data.capture(take)}@200"
    generic = run_primctl("show", "pose", spec, "-o", tmp_path / "generic.png")
    fitted = run_primctl("show", "pose", spec, "--subject", tmp_path / "s", "-o", tmp_path / "subject.png")
    assert f"calibrated subject {tmp_path / 's'}" in fitted.stderr and f"{take}.c3d: missing: none" in fitted.stderr
    assert _pose_error_mm(fitted.stderr) < 0.6 * _pose_error_mm(generic.stderr)
    assert (tmp_path / "subject.png").stat().st_size > 0
    poses = recording_pose(spec, body=load_subject(tmp_path / "s"))
    links = list(poses.body.model.link_names)
    up = poses.link_frames[0, :, 1, 3]  # the model's Y: the lab's Z turned up
    assert up[links.index("head")] - up[links.index("ltoes")] > 1.0
    assert up[links.index("head")] > up[links.index("thorax")] > up[links.index("lfemur")] > up[links.index("lfoot")]


def test_a_marker_s_prior_holds_it_or_frees_it_in_calibration(tmp_path):
    # The same subject (every marker up to 3 cm from the set's place) calibrated with the knee marker held firm
    # (prior 1e4) and with it free (prior 0): held, it stays at the set's place; free, it goes to the subject's.
    generic, subject = _subject_body()
    _, trial = _capture(tmp_path, subject, frames=480)
    knee = generic.marker_names.index("LKNE")
    moved = {}
    for prior in (1e4, 0.0):
        markers = [_core.Marker(m.name, m.link, m.offset, m.weight, prior if k == knee else m.prior)
                   for k, m in enumerate(generic.model.markers)]
        write_marker_set(markers, tmp_path / "set.toml")
        assert read_marker_set(tmp_path / "set.toml")[knee].prior == prior
        body = load_body(data.CMU.parent / "models" / "cmu86.urdf", tmp_path / "set.toml")
        fitted = _core.calibrate(body.model, trial, _core.CalibrationSettings(), _core.IkSettings()).markers[knee]
        moved[prior] = (np.linalg.norm(np.asarray(fitted.offset) - generic.model.markers[knee].offset),
                        np.linalg.norm(np.asarray(fitted.offset) - subject.model.markers[knee].offset))
    assert moved[1e4][0] < 0.002 < moved[1e4][1]
    assert moved[0.0][1] < 0.01 < moved[0.0][0]


@pytest.mark.parametrize("value", ["-1.0", "\"firm\""])
def test_a_marker_set_refuses_a_bad_prior_naming_the_file_and_marker(tmp_path, value):
    (tmp_path / "set.toml").write_text(f'[[marker]]\nname = "LKNE"\nlink = "lfemur"\noffset = [0, 0, 0]\n'
                                       f"prior = {value}\n")
    with pytest.raises(MarkerSetError, match=r"set.toml: marker\[0\] \(LKNE\): prior must be a number >= 0"):
        read_marker_set(tmp_path / "set.toml")


@pytest.mark.parametrize("field,value", [("offset", f"[0, 0, {'9' * 400}]"), ("prior", "9" * 400),
                                         ("weight", "9" * 400)])
def test_a_marker_set_refuses_integers_past_any_float_naming_the_file_and_marker(tmp_path, field, value):
    # TOML integers have no bound: an offset past int64 (20 digits) escaped as numpy's TypeError (exit status 70),
    # a weight or prior past float64's range passed its check and overflowed later. Within float64's range an
    # integer is that float.
    entry = {"offset": "[0, 0, 0]", field: value}
    (tmp_path / "set.toml").write_text('[[marker]]\nname = "LKNE"\nlink = "lfemur"\n'
                                       + "".join(f"{k} = {v}\n" for k, v in entry.items()))
    with pytest.raises(MarkerSetError, match=rf"set.toml: marker\[0\] \(LKNE\): {field} must be"):
        read_marker_set(tmp_path / "set.toml")
    (tmp_path / "set.toml").write_text('[[marker]]\nname = "LKNE"\nlink = "lfemur"\n'
                                       "offset = [0, 100000000000000000000, 0]\n")
    assert list(read_marker_set(tmp_path / "set.toml")[0].offset) == [0.0, 1e20, 0.0]


def test_the_angle_comparison_splits_a_constant_offset_from_what_varies():
    # A fit whose knee follows the reference and whose hip twist is 12 degrees off throughout, up to 2 degrees more
    # or less with the motion: the per-channel figure counts both, the split tells the constant (a convention or a
    # placement) from the part that moves.
    t = np.linspace(0, 4 * np.pi, 480)
    knee, twist = 40 + 30 * np.sin(t), 5 * np.cos(t)
    reference = np.stack([knee, twist + 12 + 2 * np.sin(3 * t)], axis=1)
    fitted = np.stack([knee, twist], axis=1)
    from primctl.evaluation.joint_angles import angle_differences
    groups, joints, lag, split = angle_differences(["ltibia.rx", "lfemur.ry"], reference, ["ltibia_rx", "lfemur_ry"],
                                                   fitted, groups={"leg": ("ltibia", "lfemur")})
    assert lag == 0 and joints["ltibia_rx"] == 0.0
    assert joints["lfemur_ry"] == pytest.approx(12, abs=0.1)
    constant, varying = split["lfemur_ry"]
    assert constant == pytest.approx(12, abs=0.1) and varying == pytest.approx(2 * np.sin(np.pi / 4), abs=0.05)
    # Angles are compared on the circle: 179 against -179 is 2 degrees apart.
    near_half_turn = 177.0 + 2.0 * np.sin(np.linspace(0, np.pi, 60))[:, None]
    _, joints, _, split = angle_differences(["ltibia.rx"], near_half_turn, ["ltibia_rx"], near_half_turn + 2 - 360,
                                            groups={"leg": ("ltibia",)})
    assert joints["ltibia_rx"] == pytest.approx(2.0) and split["ltibia_rx"][0] == pytest.approx(-2.0)


def test_the_angle_comparison_gives_the_groups_channels_together_as_one_median():
    # Two groups: the leg's channel 1 degree off in every frame, the arm's two channels 10 degrees off. Per group
    # 1 and 10; together the median of the three channels' differences, 10 (two of three frames' values are 10).
    t = np.linspace(0, 2 * np.pi, 240)
    reference = np.stack([40 + 30 * np.sin(t), 20 * np.cos(t), 10 * np.sin(2 * t)], axis=1)
    fitted = reference - np.array([1.0, 10.0, 10.0])
    from primctl.evaluation.joint_angles import angle_differences
    names = ["ltibia.rx", "lhumerus.rz", "lradius.rx"]
    groups = {"leg": ("ltibia",), "arm": ("lhumerus", "lradius")}
    per_group = angle_differences(names, reference, [n.replace(".", "_") for n in names], fitted, groups=groups,
                                  together="all")[0]
    assert per_group["leg"] == pytest.approx(1.0) and per_group["arm"] == pytest.approx(10.0)
    assert per_group["all"] == pytest.approx(10.0)
    fitted[:, 1:] = reference[:, 1:] - 2.0  # the arm 2 off: together the median of 1, 2, 2 per frame
    per_group = angle_differences(names, reference, [n.replace(".", "_") for n in names], fitted, groups=groups,
                                  together="all")[0]
    assert per_group["all"] == pytest.approx(2.0)
    assert "all" not in angle_differences(names, reference, [n.replace(".", "_") for n in names], fitted,
                                          groups=groups)[0]


def test_a_marker_the_trial_never_sees_is_said_to_be_left_generic(tmp_path):
    # A static trial without LASI in any frame gave a subject whose LASI stayed at the generic set's place while
    # the other pelvis markers moved to the person's: calibrate said "39 of its 39 markers found" and nothing
    # else, and the IK of the walk with that subject fitted 16 % of frames (LASI 51 mm off) instead of 77 %.
    static = tmp_path / "static.c3d"
    points = read_c3d_points(data.capture("pig_static"))
    positions = points.positions.copy()
    positions[:, points.names.index("LASI")] = np.nan
    write_c3d(static, points.names, positions, points.frame_rate, up_axis="+z")
    result = run_primctl("calibrate", static, "-o", tmp_path / "s")
    assert ("static.c3d: LASI has no position in any of the 240 frames: left where the plug-in-gait set "
            "places it, not fitted to this subject") in result.stderr, result.stderr
    written = _strict_json(tmp_path / "s" / "calibration.json")
    assert written["markers_not_fitted"] == ["LASI"]
    assert _strict_json(_subject_summary_of(data.capture("pig_static"), tmp_path / "t"))["markers_not_fitted"] == []


def _subject_summary_of(trial, folder):
    run_primctl("calibrate", trial, "-o", folder)
    return folder / "calibration.json"


_LOWER_BODY = ("ASI", "PSI", "THI", "KNE", "TIB", "ANK", "HEE", "TOE")


def _lower_body(tmp_path, trial: str, sacral: bool) -> Path:
    """The Plug-in Gait trial's lower-body markers alone, as a clinical gait lab captures them; sacral: SACR (the
    posterior spines' midpoint, where the lab puts it) in place of LPSI and RPSI."""
    points = read_c3d_points(data.capture(trial))
    kept = [k for k, label in enumerate(points.labels) if label[1:] in _LOWER_BODY]
    names, positions = [points.labels[k] for k in kept], points.positions[:, kept]
    if sacral:
        sacrum = 0.5 * (positions[:, names.index("LPSI")] + positions[:, names.index("RPSI")])
        others = [k for k, name in enumerate(names) if name not in ("LPSI", "RPSI")]
        names, positions = [names[k] for k in others] + ["SACR"], np.concatenate(
            [positions[:, others], sacrum[:, None]], axis=1)
    path = tmp_path / f"{trial}_{'sacr' if sacral else 'lower'}.c3d"
    write_c3d(path, names, positions, points.frame_rate, up_axis="+z")
    return path


def test_a_plug_in_gait_lower_body_capture_is_told_its_set_and_its_sacral_marker_places_the_hips(tmp_path):
    # A clinical gait lab's lower-body capture was solved with standard34, 16 of its 34 markers found and the upper
    # body's 18 said missing, left where the set places them; with SACR in place of LPSI and RPSI the sacral marker
    # matched no set's and the hips of a static trial were placed by no rule.
    measurements = read_subject_measurements(data.capture("pig_static"))
    hips, errors = {}, {}
    for sacral, expected in ((False, "plug-in-gait-lower"), (True, "plug-in-gait-lower-sacr")):
        static = Recording(_lower_body(tmp_path, "pig_static", sacral), MarkerOptions())
        assert static.marker_summary["marker_set"] == expected
        assert static.marker_summary["missing"] == [] and len(static.marker_summary["found"]) == 15 + (not sacral)
        calibration = calibrate_body(static.body, static.markers, _core.CalibrationSettings(), _core.IkSettings(),
                                     static=True, measurements=measurements, arm_centres=())
        assert calibration.landmarks["hip_rule"].startswith("Davis et al. 1991"), calibration.landmarks
        hips[sacral] = hip_centre_landmarks(static.body, static.markers, measurements)[1]
        write_subject(tmp_path / expected, calibration, calibration.summary(str(static), (0, static.frames),
                                                                            static.body))
        movement = _lower_body(tmp_path, "pig_movement", sacral)
        generic = _ik_report(movement, "--report", tmp_path / f"{expected}-generic.json")
        fitted = _ik_report(movement, "--subject", tmp_path / expected, "--report", tmp_path / f"{expected}.json")
        assert fitted["marker_error_mm"]["median"] < 0.5 * generic["marker_error_mm"]["median"]
        errors[sacral] = fitted["marker_error_mm"]["median"]
    # Plug-in Gait's pelvis takes the posterior spines' midpoint alone: the sacral marker there gives the same hips.
    np.testing.assert_allclose(hips[True], hips[False], atol=1e-9)
    assert abs(errors[True] - errors[False]) < 2.0, errors
