"""Where the generic marker sets put markers on a CMU skeleton, checked against the joints the markers are placed
over (anatomy, not a capture's figures)."""

import numpy as np
import pytest

from primctl import _core, data
from primctl.kinematics.body import body_from_skeleton
from primctl.kinematics.markerset import MARKER_SETS, marker_set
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
