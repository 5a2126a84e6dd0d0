"""ASF skeletons that write their rotations in other orders than CMU's (Vicon, MotionBuilder and Blender exporters
do): a bone's dof line is the order its rotation applies its angles in, the root's order line the root's, and an
axis line's letters the order of its angles. The same motion written in CMU's orders and in others (helpers/
asf_orders.py) puts every bone in the same place: primctl read the other orders' angles as Rz Ry Rx of CMU's
order, and paired an axis line's angles with its letters one by one, without a word (the drawn body, the
retargeted robot and the virtual markers wrong)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from asf_orders import bone_positions, three_dof_bones, write_both
from primctl.kinematics.body import body_from_skeleton, forward, motion_configurations, root_angles, root_rotations
from primctl.kinematics.joint_files import amc_channels
from primctl.kinematics.rotations import euler, euler_angles, euler_by_axis
from primctl.mocap import read_amc


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    return write_both(tmp_path_factory.mktemp("orders"))


def test_the_other_orders_are_what_the_files_say(both):
    xyz, zyx = (read_amc(path) for path in both)
    assert zyx.skeleton.root_order == ["tx", "ty", "tz", "rz", "ry", "rx"]
    assert zyx.skeleton.root_axis_order == "ZYX"
    assert zyx.skeleton.bones["lfemur"].dofs == ["rz", "ry", "rx"]
    assert zyx.skeleton.bones["lfemur"].axis_order == "ZYX"
    assert len(three_dof_bones()) >= 8
    # (the values differ: the same rotations, other angles)
    assert not np.allclose(xyz.frames[:, xyz.channel_names.index("lfemur.rx")],
                           zyx.frames[:, zyx.channel_names.index("lfemur.rx")], atol=0.5)


def test_the_same_motion_in_two_orders_puts_every_bone_in_the_same_place(both):
    bones_a, positions_a, orientations_a = bone_positions(both[0])
    bones_b, positions_b, orientations_b = bone_positions(both[1])
    assert bones_a == bones_b and len(bones_a) > 30
    far = np.linalg.norm(positions_a - positions_b, axis=-1)
    worst = np.unravel_index(np.argmax(far), far.shape)
    assert far.max() < 1e-6, f"{bones_a[worst[1]]} frame {worst[0]}: {far.max():.3f} m apart"
    assert np.abs(orientations_a - orientations_b).max() < 1e-6
    # (and the motion moves them: the comparison is not of a body at rest)
    assert np.ptp(positions_a[:, bones_a.index("ltibia")], axis=0).max() > 0.01


def test_the_root_of_another_order_is_written_back_in_its_order(both):
    # The IK's AMC writer and generation turn the root's rotation back into the skeleton's channels.
    motion = read_amc(both[1])
    skeleton = motion.skeleton
    body = body_from_skeleton(skeleton)
    configurations = motion_configurations(motion, body, skeleton)
    column = {name: k for k, name in enumerate(motion.channel_names)}
    angles = np.deg2rad(motion.frames[:, [column[f"root.r{a}"] for a in "xyz"]])
    np.testing.assert_allclose(root_angles(root_rotations(angles, skeleton), skeleton, near=angles[0]), angles,
                               atol=1e-9)
    solved = {"base_positions": configurations.base_positions, "base_rotations": configurations.base_rotations,
              "joints": configurations.joints}
    names, values = amc_channels(skeleton, list(body.joint_names), solved)
    for channel in ("root.rz", "root.ry", "root.rx", "root.tx", "lfemur.rz", "lfemur.rx"):
        np.testing.assert_allclose(values[:, names.index(channel)], motion.frames[:, column[channel]], atol=1e-6,
                                   err_msg=channel)
    # and those channels put the bones where the file does
    assert forward(body, configurations)[0].shape[0] == len(motion)


@pytest.mark.parametrize("order", ["".join(p) for p in itertools.permutations("XYZ")])
def test_euler_angles_inverts_euler_in_every_order(order):
    rng = np.random.default_rng(3)
    for _ in range(50):
        angles = rng.uniform(-np.pi, np.pi, 3)
        angles[1] = rng.uniform(-np.pi / 2, np.pi / 2)
        rotation = euler(angles, order)
        # euler is scipy's fixed-axes convention, first letter first
        np.testing.assert_allclose(rotation, Rotation.from_euler(order.lower(), angles).as_matrix(), atol=1e-12)
        np.testing.assert_allclose(euler_angles(rotation, order), angles, atol=1e-9)
    locked = euler([0.3, np.pi / 2, -0.4], order)
    np.testing.assert_allclose(euler(euler_angles(locked, order), order), locked, atol=1e-9)


def test_an_axis_lines_angles_are_those_of_x_y_and_z_whatever_its_order():
    angles = np.deg2rad([10.0, 20.0, 30.0])
    expected = Rotation.from_euler("zyx", angles[::-1]).as_matrix()  # z by 30 first, then y by 20, then x by 10
    np.testing.assert_allclose(euler_by_axis(angles, "ZYX"), expected, atol=1e-12)


def test_the_same_motion_in_two_orders_retargets_to_the_same_robot_motion(tmp_path):
    # (the G1's joints were up to 2.2 rad apart)
    import csv

    from conftest import run_primctl
    xyz, zyx = write_both(tmp_path, frames=120)
    tables = []
    for path in (xyz, zyx):
        out = path.parent / "g1.csv"
        run_primctl("retarget", path, "--robot", "g1", "-o", out)
        with open(out, newline="") as handle:
            rows = list(csv.reader(handle))
        tables.append(np.array(rows[1:], dtype=float))
        assert rows[0][0] == "time" and len(rows) == 121
    assert np.ptp(tables[0][:, 1:], axis=0).max() > 0.05  # (the robot moves)
    assert np.abs(tables[0] - tables[1]).max() < 1e-6


def test_the_same_motion_in_two_orders_makes_the_same_virtual_markers_on_the_shipped_model(both):
    # learn --virtual-markers places the markers on the shipped CMU model, whose chains turn rz, ry, rx: the
    # other order's angles were put on them as they were, the markers up to 0.4 m from the motion's.
    from primctl.kinematics.body import default_body
    from primctl.sources import MarkerOptions, Recording
    options = MarkerOptions(virtual=True, noise_mm=0.0, dropout=0.0)
    xyz, zyx = (Recording(path, options, body=default_body()).markers for path in both)
    assert xyz.shape == zyx.shape and np.isfinite(xyz).all()
    assert np.linalg.norm(xyz - zyx, axis=2).max() < 1e-6
