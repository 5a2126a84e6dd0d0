"""The humeri of a body made from a CMU skeleton turn as a ball joint does: CMU's ASFs limit the humerus' angles
(rz, the arm raised and lowered from the T pose, to (-90, 90) degrees), and CMU's own fits leave those limits in a
third of a walk's frames; an IK held at them fitted the arms of a real capture degrees away from CMU's fit."""

from __future__ import annotations

import numpy as np

from conftest import run_primctl
from primctl import data
from primctl.kinematics.body import default_body, forward, motion_configurations
from primctl.kinematics.fitting import solve_markers
from primctl.kinematics.virtual import within_limits
from primctl.mocap import read_amc, read_asf

HUMERI = [f"{side}humerus_{dof}" for side in "lr" for dof in ("rz", "ry", "rx")]


def test_the_shipped_model_is_model_from_asf_of_subject_86(tmp_path):
    # The shipped URDF is what `model from-asf` makes of 86.asf (its robot name aside): a change to the ASF's
    # conversion reaches the model every command loads by default.
    made = tmp_path / "86.urdf"
    run_primctl("model", "from-asf", data.CMU / "86.asf", "-o", made)
    shipped = (data.CMU.parent / "models" / "cmu86.urdf").read_text()
    assert made.read_text().replace('<robot name="86">', '<robot name="cmu86">') == shipped
    body = default_body()
    for name in HUMERI:
        k = body.joint_names.index(name)
        assert body.model.lower_limits[k] < -np.pi and body.model.upper_limits[k] > np.pi, name


def test_a_walks_arms_past_the_asfs_humerus_limits_are_fitted():
    # 86_01's virtual markers (the shipped set on its own poses): in the frames where CMU's fit has the left arm
    # past the ASF's rz limit (90 degrees: a hanging arm a little in front of the body), the IK fits the markers.
    # Held at the limit (the model of before) they were 4.2 mm RMS off in those frames (median; 8.2 at most), 0.2
    # (0.4) free.
    skeleton = read_asf(data.CMU / "86.asf")
    motion = read_amc(data.recording("86_01"), skeleton=skeleton)
    past = motion.frames[:, motion.channel_names.index("lhumerus.rz")] > 95.0
    assert past.sum() > 100  # (what the test is about: CMU's fit does pass the limit)
    frames = np.flatnonzero(past)[::10]
    body = default_body()
    markers = forward(body, motion_configurations(motion, body, skeleton))[1][frames]
    rms_mm = 1e3 * np.asarray(solve_markers(body, markers)["rms"])
    assert np.median(rms_mm) < 1.0 and rms_mm.max() < 2.0, (np.median(rms_mm), rms_mm.max())


def test_an_arm_tracked_through_a_straight_elbow_into_another_branch_is_found_again():
    # Found with the humeri free: 13_29's virtual markers (arm circles, then jumping jacks) had the left arm follow
    # the wrong twist through a straight elbow and settle with the elbow at its limit, 10-80 mm off from 22.5 s to
    # the end of the take. The tracking now tries a limb that fitted and no longer does from other starts. Over
    # frames 2200-3000: 296 frames more than 10 mm RMS off before, 10 now.
    skeleton = read_asf(data.CMU / "86.asf")
    motion = read_amc(data.recording("13_29"), skeleton=skeleton)
    body = default_body()
    markers = forward(body, within_limits(body, motion_configurations(motion, body, skeleton)))[1][2200:3000]
    rms_mm = 1e3 * np.asarray(solve_markers(body, markers)["rms"])
    assert (rms_mm > 10).sum() < 50 and np.percentile(rms_mm, 95) < 10, ((rms_mm > 10).sum(), np.percentile(rms_mm, 95))
