"""The IK holds a spine's segments to bend alike (ik.coupling_mm_per_deg): a trunk's markers do not tell how a
bend is shared between lowerback, upperback and thorax."""

import numpy as np
import pytest

from primctl import _core, data
from primctl.kinematics.body import default_body, motion_configurations
from primctl.kinematics.fitting import solve_markers
from primctl.kinematics.virtual import Imperfections, virtual_markers
from primctl.mocap import read_amc, read_asf


@pytest.fixture(scope="module")
def noisy():
    body = default_body()
    configurations = motion_configurations(read_amc(data.recording("86_01")), body, read_asf(data.CMU / "86.asf"))
    stream = virtual_markers(body, configurations, 120.0, Imperfections(noise_mm=5.0, dropout=0.3, seed=1))
    truth = np.clip(configurations.joints, body.model.lower_limits, body.model.upper_limits)
    return body, stream.positions[:1500], truth[:1500]


def _spine_errors(body, positions, truth, coupling_mm_per_deg):
    ik = _core.IkSettings()
    ik.coupling_mm_per_deg = coupling_mm_per_deg
    solved = solve_markers(body, positions, ik)
    spine = sorted({k for pair in body.model.coupled_joints for k in pair})  # lowerback, upperback, thorax
    return np.degrees(np.abs(solved["joints"] - truth))[:, spine]


def test_the_spine_bends_alike_and_is_nearer_the_truth_under_noise(noisy):
    body, positions, truth = noisy
    assert len(body.model.coupled_joints) == 6  # rz, ry, rx of lowerback-upperback and upperback-thorax
    free = _spine_errors(body, positions, truth, 0.0)
    coupled = _spine_errors(body, positions, truth, _core.IkSettings().coupling_mm_per_deg)
    # Without the coupling the split wandered under 5 mm noise (4.1 degrees median, 26 at the 95th percentile).
    assert np.median(free) > 3.0 and np.percentile(free, 95) > 15.0
    assert np.median(coupled) < 2.0 and np.percentile(coupled, 95) < 8.0


def test_coupled_joints_must_lie_on_one_chain():
    body = default_body()
    names = body.joint_names
    model = body.model
    assert model.coupled_joints[0] == (names.index("lowerback_rz"), names.index("upperback_rz"))
    model.set_coupled_joints([(names.index("lfemur_rx"), names.index("rfemur_rx"))])
    with pytest.raises(_core.CoreError, match="not one below the other on a chain"):
        _core.MarkerIk(model, _core.IkSettings())
    with pytest.raises(_core.CoreError, match="not two of its"):
        model.set_coupled_joints([(0, len(names))])
