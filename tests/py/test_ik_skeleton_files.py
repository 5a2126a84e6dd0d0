"""The skeleton `primctl ik -o X.amc` writes beside the AMC (and the one `-o X.bvh` poses): the body the IK solved
with, bone for bone, whatever the subject's calibration did to it (joints placed by a static trial's rules, not
only scaled) and whichever ASF of the same layout `--asf` names; a model whose link frames are not the ASF's axes
is refused before the IK."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import run_primctl
from primctl import data
from primctl.kinematics.body import (Configurations, body_from_bvh, body_from_skeleton, bvh_motion_configurations,
                                     forward, motion_configurations)
from primctl.kinematics.fitting import solve_markers
from primctl.mocap import read_amc, read_asf
from primctl.mocap.bvh import read_bvh
from primctl.sources import MarkerOptions, Recording


def _links(body, frames):
    return {name: frames[:, k, :3, 3] for k, name in enumerate(body.model.link_names)}


def _fit(take, subject=None):
    recording = Recording(take, MarkerOptions(subject=None if subject is None else str(subject)))
    solved = solve_markers(recording.body, recording.markers)
    fitted = Configurations(solved["base_positions"], solved["base_rotations"], solved["joints"])
    return recording.body, _links(recording.body, forward(recording.body, fitted)[0])


def _farthest(ours: dict, theirs: dict) -> tuple[float, str]:
    """The largest distance (m) between the same link in two posed bodies, and its link (every link the ASF's
    skeleton has: its bones, their tips)."""
    return max((float(np.linalg.norm(ours[name] - theirs[name], axis=1).max()), name) for name in theirs)


def _assert_the_amc_replays_the_fit(take, subject, tmp_path):
    """ik -o fit.amc of the take with the subject: the AMC read with the ASF written beside it poses every link
    within 0.2 mm of the fit's."""
    run_primctl("ik", take, "--subject", subject, "--report", tmp_path / "ik.json", "-o", tmp_path / "fit.amc")
    skeleton = read_asf(tmp_path / "fit.asf")
    replayed = body_from_skeleton(skeleton)
    posed = forward(replayed, motion_configurations(read_amc(tmp_path / "fit.amc", skeleton=skeleton), replayed,
                                                    skeleton))[0]
    _, fitted = _fit(take, subject)
    distance, link = _farthest(fitted, _links(replayed, posed))
    assert distance < 2e-4, f"{link} {1000 * distance:.1f} mm from the fit"


@pytest.fixture(scope="module")
def static_subject(tmp_path_factory):
    """pig_static calibrated as a static trial: the hips placed at Plug-in Gait's centres (calibration.json's
    placed_joints_m), 4 cm from where scaling the model's hip bones puts them."""
    folder = tmp_path_factory.mktemp("pig") / "subject"
    run_primctl("calibrate", data.capture("pig_static"), "--static", "-o", folder)
    return folder


def test_the_amc_of_a_static_trial_s_subject_replays_the_fit_where_its_hips_were_placed(tmp_path, static_subject):
    # Before: the ASF beside the AMC took calibration.json's segment scales alone, so the hips a static trial places
    # (a joint moved, not a bone scaled) were lost: every bone of both legs replayed 38-40 mm from the fit.
    take = data.capture("pig_movement")
    _assert_the_amc_replays_the_fit(take, static_subject, tmp_path)


def test_the_bvh_of_a_static_trial_s_subject_poses_every_bone_where_the_fit_does(tmp_path, static_subject):
    take = data.capture("pig_movement")
    run_primctl("ik", take, "--subject", static_subject, "--report", tmp_path / "ik.json", "-o", tmp_path / "fit.bvh")
    motion = read_bvh(tmp_path / "fit.bvh")
    replayed = body_from_bvh(motion.hierarchy)
    posed = _links(replayed, forward(replayed, bvh_motion_configurations(motion, replayed))[0])
    _, fitted = _fit(take, static_subject)
    bones = read_asf(data.CMU / "86.asf").bones
    distance, link = _farthest({b: fitted[b] for b in bones}, {b: posed[b] for b in bones if b in posed})
    assert distance < 2e-4, f"{link} {1000 * distance:.1f} mm from the fit"


def test_another_subject_s_asf_of_the_same_layout_gets_the_model_s_bones(tmp_path):
    # The shipped model (subject 86's bones) solved the take and `--asf cmu_135.asf` wrote its angles on subject
    # 135's bones: the AMC replayed up to 95 mm from the fit, with nothing said.
    take = data.capture("cmu_135_02")
    run_primctl("ik", take, "--marker-set", "cmu41", "--report", tmp_path / "ik.json", "-o", tmp_path / "fit.amc",
                "--asf", data.CAPTURES / "cmu_135.asf")
    skeleton = read_asf(tmp_path / "fit.asf")
    assert skeleton.name == read_asf(data.CAPTURES / "cmu_135.asf").name  # (its text, the model's lengths)
    replayed = body_from_skeleton(skeleton)
    posed = forward(replayed, motion_configurations(read_amc(tmp_path / "fit.amc", skeleton=skeleton), replayed,
                                                    skeleton))[0]
    _, fitted = _fit(take)
    distance, link = _farthest(fitted, _links(replayed, posed))
    assert distance < 2e-4, f"{link} {1000 * distance:.1f} mm from the fit"


def test_an_asf_whose_axes_are_not_the_model_s_link_frames_is_refused_before_the_ik(tmp_path):
    # Its angles would turn other axes than the IK's joints: the AMC would be another motion.
    text = (data.CMU / "86.asf").read_text()
    turned = text.replace("axis 0 0 20  XYZ", "axis 0 0 35  XYZ", 1)
    assert turned != text
    asf = tmp_path / "turned.asf"
    asf.write_text(turned)
    result = run_primctl("ik", data.capture("cmu_135_02"), "--marker-set", "cmu41", "--report", tmp_path / "ik.json",
                         "-o", tmp_path / "fit.amc", "--asf", asf, check=False)
    assert result.returncode == 3, result.stderr
    assert f"{asf}" in result.stderr and "lfemur" in result.stderr and "axes" in result.stderr, result.stderr
    assert "IK of" not in result.stderr
    assert not (tmp_path / "fit.amc").exists() and not (tmp_path / "ik.json").exists()


def test_the_amc_s_skeleton_is_the_subject_s_model_as_edited_not_its_calibration_summary(tmp_path):
    # The ASF beside the AMC took its bone lengths from calibration.json's segment_scales (rounded to 4 digits), not
    # from model.urdf, the body the IK solves with: a subject whose model.urdf was edited by hand (a femur made
    # longer) replayed its leg off the fit, and one without calibration.json could not write an AMC at all.
    take = data.capture("cmu_135_02")
    subject = tmp_path / "S"
    run_primctl("calibrate", take, "--frames", "0:240", "-o", subject)
    urdf = (subject / "model.urdf").read_text()
    start = urdf.index('<joint name="ltibia_rx"')
    origin = urdf.index('<origin xyz="', start) + len('<origin xyz="')
    end = urdf.index('"', origin)
    longer = " ".join(f"{1.2 * float(v):.12g}" for v in urdf[origin:end].split())
    (subject / "model.urdf").write_text(urdf[:origin] + longer + urdf[end:])
    (subject / "calibration.json").unlink()
    _assert_the_amc_replays_the_fit(take, subject, tmp_path)


@pytest.mark.parametrize("output", [None, "fit.csv"])
def test_an_asf_for_no_skeleton_output_is_refused(tmp_path, output):
    # `ik --asf` without -o, or with -o X.csv, ignored the skeleton (even one that does not exist) without a word.
    result = run_primctl("ik", data.capture("pig_movement"), "--report", tmp_path / "r.json",
                         *(["-o", tmp_path / output] if output else []), "--asf", tmp_path / "none.asf", check=False)
    assert result.returncode == 2 and "--asf" in result.stderr and ".amc or .bvh" in result.stderr, result.stderr
    assert not (tmp_path / "r.json").exists()
