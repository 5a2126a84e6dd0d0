"""The first frame of a marker stream: solved from the model's zero pose, where a limb can be far from its pose."""

import numpy as np
import pytest

from primctl import data
from primctl.kinematics.body import default_body, motion_configurations
from primctl.kinematics.fitting import POOR_FIT, solve_markers
from primctl.kinematics.virtual import Imperfections, virtual_markers
from primctl.mocap import read_amc, read_asf


@pytest.fixture(scope="module")
def body():
    return default_body()


# Takes and noise seeds whose first frame, solved at once from the zero pose (the rigid fit, then the IK over
# every marker), left the left wrist half a turn away (lwrist ry at its -180 degree limit, the truth 24, the hand
# at its limits) for the first 120 frames, until the motion brought it back: 110 and 122 poor fits. (86_01 with
# seed 0 does so for 42 frames from either start: its first frame misses LELB, and the arm's other pose fits the
# markers it has as well.)
@pytest.mark.parametrize("take, seed", [("13_30", 2), ("13_30", 6), ("13_30", 0)])
def test_the_first_frame_is_solved_from_the_trunk_outwards(body, take, seed):
    configurations = motion_configurations(read_amc(data.recording(take)), body, read_asf(data.CMU / "86.asf"))
    stream = virtual_markers(body, configurations, 120.0, Imperfections(noise_mm=1.0, dropout=0.05, seed=seed))
    solved = solve_markers(body, stream.positions[:240])
    assert int(np.sum(np.asarray(solved["status"]) == POOR_FIT)) == 0
    # The forearms are where they are: within the 1 mm noise (up to 8 degrees on the 7 cm wrist bar), not half a
    # turn away.
    error = np.degrees(np.abs(solved["joints"][:240] - configurations.joints[:240]))
    for joint in ("lwrist_ry", "rwrist_ry", "lradius_rx", "rradius_rx"):
        assert error[:, body.joint_names.index(joint)].max() < 15.0, joint


def test_a_body_found_again_after_every_marker_hid_is_started_as_at_first_sight(tmp_path):
    # The bundled CMU take through its calibrated subject, every marker hidden for 1.7 s (frames 1500-1699: the
    # subject out of the volume): warm-started from the pose last seen, the IK settled 66 mm off (median RMS)
    # and all 100 frames after the gap were poor fits, in `ik`, `learn` and primd alike. The first frame seen
    # again is also started as the stream's first is, and the better fit kept: as good as before the gap.
    import warnings

    from conftest import run_primctl
    from primctl.sources import MarkerOptions, open_source

    capture = data.capture("cmu_135_02")
    run_primctl("calibrate", capture, "--frames", "0:1200", "-o", tmp_path / "s135")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        source = open_source(capture, MarkerOptions(subject=str(tmp_path / "s135")))
    markers = source.markers.copy()
    markers[1500:1700] = np.nan
    solved = solve_markers(source.body, markers)
    status, rms = np.asarray(solved["status"]), 1e3 * np.asarray(solved["rms"])
    before = np.median(rms[1300:1500])
    assert (status[1700:] == POOR_FIT).sum() <= 5, np.unique(status[1700:], return_counts=True)
    assert np.median(rms[1700:]) < 1.5 * before, (np.median(rms[1700:]), before)
