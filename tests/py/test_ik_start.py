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


@pytest.fixture(scope="module")
def own_skeleton_subject(tmp_path_factory):
    """CMU's own skeleton of subject 135 as the model, with its cmu41 set, calibrated on the take's first 10 s as the
    README says for one's own model (model from-asf --markers, calibrate --model --marker-set): (the subject's
    folder, the take's markers on it, the take tracked by the IK from its first frame)."""
    import warnings

    from conftest import run_primctl
    from primctl.sources import MarkerOptions, open_source

    folder = tmp_path_factory.mktemp("own")
    capture = data.capture("cmu_135_02")
    model, markers = folder / "135.urdf", folder / "135.toml"
    run_primctl("model", "from-asf", data.CAPTURES / "cmu_135.asf", "-o", model, "--markers", markers,
                "--marker-set", "cmu41")
    run_primctl("calibrate", capture, "--frames", "0:1200", "--model", model, "--marker-set", markers,
                "-o", folder / "s135")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        source = open_source(capture, MarkerOptions(subject=str(folder / "s135")))
    return folder / "s135", source, solve_markers(source.body, source.markers)


def test_show_pose_fits_a_frame_as_ik_does_on_a_subject_of_one_s_own_skeleton(own_skeleton_subject):
    # `show pose TAKE.c3d@N` started the IK afresh 120 frames before N: on CMU's own skeleton of subject 135,
    # calibrated as the README says for one's own model, a fresh start at frame 650 settled the right arm in
    # another pose (55 mm RMS at frame 770, RWRA 209 mm off in the picture) where `ik` tracking the take from its
    # first frame fits it within 6 mm. The picture is now the pose `ik` gives that frame.
    import warnings

    from primctl.kinematics.body import Configurations, forward
    from primctl.sources import MarkerOptions
    from primctl.view.poses import recording_pose

    subject, source, solved = own_skeleton_subject
    tracked = forward(source.body, Configurations(solved["base_positions"], solved["base_rotations"],
                                                  solved["joints"]))[1]
    farthest = []
    for frame in range(145, 1800, 25):  # (770 and 1345 among them)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            poses = recording_pose(f"{data.capture('cmu_135_02')}@{frame}", markers=MarkerOptions(subject=str(subject)))
        farthest.append((float(np.linalg.norm(poses.model_markers[0] - tracked[frame], axis=1).max()), frame))
    assert max(farthest)[0] < 1e-6, [f"@{f}: {1e3 * d:.0f} mm" for d, f in sorted(farthest)[-3:]]


def test_a_stream_started_mid_take_is_fitted_as_the_take_tracked_from_its_start(own_skeleton_subject):
    # Started at frames 300, 450, 650, 700 or 1200 of the take (every 50th tried), the first frame was fitted
    # 33-91 mm RMS off where the tracked take is 7-17 mm: MarkerIk::initialize settled the right arm in another
    # branch (the forearm half a turn away, the humerus turned the other way) and fitted the markers next to its
    # joints. It now tries a limb with a marker that far from other starts of its joints.
    _, source, solved = own_skeleton_subject
    tracked = 1e3 * np.asarray(solved["rms"])
    started = {start: 1e3 * float(solve_markers(source.body, source.markers[start:start + 5])["rms"][0])
               for start in range(0, 1800, 50)}
    worst = max(started, key=lambda k: started[k] - tracked[k])
    assert started[worst] < tracked[worst] + 10, (worst, started[worst], tracked[worst])


def test_a_stream_found_again_mid_take_is_fitted_as_the_take_tracked(own_skeleton_subject):
    # Every marker hidden for frames 600-649 (the subject out of the volume for 0.4 s): the body found again at
    # frame 650 (MarkerIk::track: the last pose against a start as at first sight) was fitted with the right arm
    # in another branch by both, and 54 of the next 100 frames stayed over 10 mm worse than the take tracked
    # through (71 poor fits), for 0.6 s.
    _, source, solved = own_skeleton_subject
    tracked = 1e3 * np.asarray(solved["rms"])
    markers = source.markers.copy()
    markers[600:650] = np.nan
    rms = 1e3 * np.asarray(solve_markers(source.body, markers)["rms"])
    worse = np.flatnonzero(rms[650:750] > tracked[650:750] + 10) + 650
    assert len(worse) == 0, (len(worse), worse[:5])


def test_a_stream_started_mid_take_on_the_shipped_model_starts_as_tracked():
    # The shipped model with the generic cmu41 set, uncalibrated (every frame some 4 cm off: each limb has a
    # marker over ik.max_marker_error_mm, so initialize tries them all): the limb tries keep a start as good as
    # the take tracked from its first frame at all 36 starts, as it was before them.
    import warnings

    from primctl.sources import MarkerOptions, open_source

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        source = open_source(data.capture("cmu_135_02"), MarkerOptions())
    tracked = 1e3 * np.asarray(solve_markers(source.body, source.markers)["rms"])
    started = {start: 1e3 * float(solve_markers(source.body, source.markers[start:start + 5])["rms"][0])
               for start in range(0, 1800, 50)}
    worst = max(started, key=lambda k: started[k] - tracked[k])
    assert started[worst] < tracked[worst] + 1, (worst, started[worst], tracked[worst])


def test_a_limb_of_a_body_that_does_not_fit_keeps_no_try_that_leaves_it_far():
    # pig_static's first frame on the generic body (uncalibrated: the tibia wands 11 cm off, what a calibration
    # starts from): a try of the legs 2 mm RMS better, every leg still far, bent the standing subject's hips 55
    # degrees (lfemur_rx -58, rfemur_rx -53), and the calibration from there fitted pig_movement worse (95th
    # percentile 21.4 -> 22.6 mm). A try is kept only when it brings the limb's markers within
    # ik.max_marker_error_mm.
    from primctl import _core
    from primctl.sources import MarkerOptions
    from primctl.sources.files import Recording

    static = Recording(data.capture("pig_static"), MarkerOptions(marker_set="plug-in-gait"))
    body, frame = static.body, np.ascontiguousarray(static.markers[0])
    ik, state = _core.MarkerIk(body.model, _core.IkSettings()), body.model.neutral()
    assert ik.initialize(frame, state)
    hips = np.degrees(np.asarray(state.joints)[[body.joint_names.index(n) for n in ("lfemur_rx", "rfemur_rx")]])
    assert np.abs(hips).max() < 30, hips
