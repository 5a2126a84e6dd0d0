"""Where the generic marker sets put markers on a CMU skeleton, checked against the joints the markers are placed
over (anatomy, not a capture's figures)."""

import numpy as np
import pytest

from primctl import _core, data
from primctl.kinematics.body import body_from_skeleton
from primctl.kinematics.markerset import MARKER_SETS, body_axes, marker_set, rest_geometry
from primctl.mocap import read_asf

SKELETONS = {"86": data.CMU / "86.asf", "135": data.CAPTURES / "cmu_135.asf"}


def _rest(skeleton, name):
    """(link origins by name, marker positions by name) of the skeleton in its rest pose with the set."""
    body = body_from_skeleton(skeleton, markers=marker_set(skeleton, name))
    model = body.model
    frames, markers = _core.forward_kinematics(model, np.zeros((1, 3)), np.eye(3)[None],
                                               np.zeros((1, len(body.joint_names))))
    origins = {link: frames[0, k, :3, 3] for k, link in enumerate(model.link_names)}
    return origins, dict(zip(body.marker_names, markers[0]))


@pytest.mark.parametrize("subject", SKELETONS)
@pytest.mark.parametrize("name", [n for n, members in MARKER_SETS.items() if "LWRA" in members])
def test_the_wrist_bar_sits_over_the_wrist_joint(subject, name):
    # The wrist bar's markers lie over the radial and ulnar styloids, across the wrist joint, which in a CMU
    # skeleton is where the hand starts: the `wrist` bone is the distal forearm (its twist segment, ~9 cm), so
    # markers at its start sit a hand's breadth up the forearm, and a calibration stretched the forearm to reach
    # them (radius 1.25-1.33 times the model's, the twist segment 0.74-0.81).
    origins, markers = _rest(read_asf(SKELETONS[subject]), name)
    for side in "lr":
        wrist, hand, elbow = origins[f"{side}wrist"], origins[f"{side}hand"], origins[f"{side}radius"]
        a, b = markers[side.upper() + "WRA"], markers[side.upper() + "WRB"]
        axis = (hand - elbow) / np.linalg.norm(hand - elbow)
        assert np.linalg.norm(hand - wrist) > 0.05  # the twist segment is a real length: the test can fail
        assert abs((a + b) / 2 - hand) @ axis < 0.005, side  # at the wrist joint along the forearm
        for marker in (a, b):  # beside it, a bar's half-width off the forearm's axis
            across = (marker - hand) - axis * ((marker - hand) @ axis)
            assert 0.02 < np.linalg.norm(across) < 0.06


@pytest.mark.parametrize("subject", SKELETONS)
@pytest.mark.parametrize("name", [n for n, members in MARKER_SETS.items() if "LELB" in members])
def test_the_elbow_marker_sits_on_the_lateral_epicondyle(subject, name):
    # The CMU and Plug-in Gait sets put the elbow marker on the lateral epicondyle, on the elbow's flexion axis
    # (Plug-in Gait's elbow centre is half the elbow's width medial of it, along that axis); the real take keeps it
    # within a centimetre of the upper arm's and the forearm's wands at every flexion, as a marker on the axis does.
    # The generic sets had it 4 cm straight behind the joint, 60 degrees round the arm from the axis, and a
    # calibration moved it by 4 cm. Checked by bending the elbow: the marker stays where it is on the axis, and with
    # the arm turned to the anatomical position (hanging, the elbow bending forwards) it is on the outer side.
    skeleton = read_asf(SKELETONS[subject])
    body = body_from_skeleton(skeleton, markers=marker_set(skeleton, name))
    model = body.model
    left, up, forward = body_axes(rest_geometry(skeleton))
    for side, outwards in (("l", left), ("r", -left)):
        joints = np.zeros((2, len(body.joint_names)))
        joints[1, body.joint_names.index(f"{side}radius_rx")] = np.deg2rad(90)  # within the ASF's (-10, 170)
        frames, markers = _core.forward_kinematics(model, np.zeros((2, 3)), np.stack([np.eye(3)] * 2), joints)
        links, names = list(model.link_names), body.marker_names
        shoulder, elbow = frames[0, links.index(f"{side}humerus"), :3, 3], frames[0, links.index(f"{side}radius"), :3, 3]
        hand = frames[:, links.index(f"{side}hand"), :3, 3]
        marker = markers[:, names.index(side.upper() + "ELB")]
        distal = (elbow - shoulder) / np.linalg.norm(elbow - shoulder)
        anterior = (hand[1] - elbow) / np.linalg.norm(hand[1] - elbow)  # where the bent forearm points
        offset = marker[0] - elbow
        assert 0.03 < np.linalg.norm(offset) < 0.06
        # on the flexion axis: square to the upper arm and to the bent forearm
        assert abs(offset @ distal) < 0.005 and abs(offset @ anterior) < 0.005, side
        # turned to the anatomical position (distal down, anterior forwards), it points away from the body
        turn = np.stack([-up, forward, np.cross(-up, forward)], axis=1) @ np.stack(
            [distal, anterior, np.cross(distal, anterior)], axis=1).T
        assert (turn @ offset) @ outwards > 0.95 * np.linalg.norm(offset), side


def _trunk_heights(markers: dict, up: np.ndarray) -> dict:
    """How the trunk and head markers lie along the body's up direction (metres): C7 and CLAV against the acromion
    markers (the higher and the lower of LSHO, RSHO), STRN's distance in height from T10 and from CLAV, the front
    head markers' (the mean of LFHD, RFHD) above C7 and above the back ones'."""
    height = {name: float(np.asarray(markers[name]) @ up)
              for name in ("C7", "CLAV", "STRN", "T10", "LSHO", "RSHO", "LFHD", "RFHD", "LBHD", "RBHD")}
    shoulders = (height["LSHO"], height["RSHO"])
    front, back = (height["LFHD"] + height["RFHD"]) / 2, (height["LBHD"] + height["RBHD"]) / 2
    return {"FHD above C7": front - height["C7"], "FHD above BHD": front - back,
            "C7 above the shoulders": height["C7"] - max(shoulders),
            "CLAV below the shoulders": min(shoulders) - height["CLAV"],
            "C7 above CLAV": height["C7"] - height["CLAV"],
            "STRN from T10": abs(height["STRN"] - height["T10"]), "STRN from CLAV": height["CLAV"] - height["STRN"]}


def _like_a_real_trunk(heights: dict) -> list[str]:
    """What of a real subject's trunk the heights miss: C7 (the vertebra prominens) above the acromions, the
    jugular notch (CLAV) below them, the xiphoid (STRN) nearer T10's height than the notch's, the headband's front
    markers above its back ones and a head's height above C7 (18.5 cm on both bundled captures)."""
    misses = [name for name in ("C7 above the shoulders", "CLAV below the shoulders", "C7 above CLAV", "FHD above BHD")
              if heights[name] <= 0.0]
    misses += ["the front head markers less than 15 cm above C7"] if heights["FHD above C7"] < 0.15 else []
    return misses + (["STRN nearer CLAV than T10"] if heights["STRN from T10"] >= heights["STRN from CLAV"] else [])


@pytest.mark.parametrize("capture", ["cmu_135_02", "pig_static"])
def test_real_subjects_trunks_are_what_the_placement_rule_says(capture):
    # The rule the next test holds the generic sets to, checked on the bundled real captures of two labs, model
    # free: the markers' median places over the first second, the lab's up axis the model's y.
    from primctl.sources import MarkerOptions
    from primctl.sources.files import Recording
    recording = Recording(str(data.capture(capture)), MarkerOptions())
    first = recording.markers[: int(recording.frame_rate)]
    places = {name: np.nanmedian(first[:, k], axis=0) for k, name in enumerate(recording.body.marker_names)}
    heights = _trunk_heights(places, np.array([0.0, 1.0, 0.0]))
    assert _like_a_real_trunk(heights) == [], heights
    assert heights["C7 above the shoulders"] < 0.10 and heights["CLAV below the shoulders"] < 0.10


@pytest.mark.parametrize("subject", SKELETONS)
@pytest.mark.parametrize("name", [n for n, members in MARKER_SETS.items()
                                  if {"C7", "CLAV", "STRN", "LFHD"} <= set(members)])
def test_the_trunk_markers_sit_where_a_real_trunk_has_its_landmarks(subject, name):
    # A CMU skeleton's thorax ends about 10 cm below the shoulders' markers, and the sets had C7 and CLAV there
    # and STRN 40 % up the thorax: C7 below the acromion markers, the sternum 7 cm long; every calibration moved
    # them 6-11 cm and bent the trunk to hold them. Now C7 and CLAV are placed from the lowerneck's top, STRN at
    # the thorax's start (markerset._TRUNK). The head markers sat 60 % up the head bone, the front ones 10 cm above
    # C7 and level with the back ones, and the calibration stretched the CMU take's neck to its bound; now at its
    # end, the front ones 3 cm above it and the back ones 3 cm below (markerset._SIDE).
    skeleton = read_asf(SKELETONS[subject])
    _, markers = _rest(skeleton, name)
    heights = _trunk_heights(markers, body_axes(rest_geometry(skeleton))[1])
    assert _like_a_real_trunk(heights) == [], heights
