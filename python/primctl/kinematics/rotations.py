"""Elementary rotations and the Acclaim (ASF/AMC) Euler convention."""

from __future__ import annotations

import numpy as np


def rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


_AXES = {"X": rx, "Y": ry, "Z": rz}


def euler(angles_radians, order: str = "XYZ") -> np.ndarray:
    """Rotation applying the axes in `order` (first letter first): XYZ gives Rz @ Ry @ Rx."""
    rotation = np.eye(3)
    for axis, angle in zip(order.upper(), angles_radians):
        rotation = _AXES[axis](angle) @ rotation
    return rotation


def euler_by_axis(angles_xyz, order: str = "XYZ") -> np.ndarray:
    """Rotation by the angles about x, y and z (radians, in that order whatever `order`), applied in `order` (first
    letter first, about fixed axes): the Acclaim convention of an ASF `axis` line (`axis ax ay az ZYX`), a bone's
    dof line and the root's order line, which list the sequence, the values staying those of x, y and z."""
    order = order.upper()
    return euler([angles_xyz["XYZ".index(axis)] for axis in order], order)


def euler_angles(rotation: np.ndarray, order: str = "XYZ") -> np.ndarray:
    """The angles (radians, in `order`'s sequence) that euler(angles, order) turns into `rotation` (three
    different axes), the middle one in [-pi/2, pi/2]; at the gimbal lock the first is 0."""
    r = np.asarray(rotation)
    i, j, k = ("XYZ".index(axis) for axis in order.upper())
    sign = 1.0 if (j - i) % 3 == 1 else -1.0  # +1 for the cyclic orders XYZ, YZX, ZXY
    middle = np.arcsin(np.clip(-sign * r[k, i], -1.0, 1.0))
    if abs(np.cos(middle)) < 1e-9:
        return np.array([0.0, middle, np.arctan2(-sign * r[i, j], r[j, j])])
    return np.array([np.arctan2(sign * r[k, j], r[k, k]), middle, np.arctan2(sign * r[j, i], r[i, i])])


def euler_angles_by_axis(rotation: np.ndarray, order: str = "XYZ") -> np.ndarray:
    """The angles about x, y and z (radians, in that order) that euler_by_axis(angles, order) turns into
    `rotation`."""
    found = euler_angles(rotation, order)
    return np.array([found[order.upper().index(axis)] for axis in "XYZ"])


def rpy_of(rotation: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    r = np.asarray(rotation)
    pitch = np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0]))
    if abs(np.cos(pitch)) < 1e-9:  # gimbal: put everything in yaw
        return 0.0, float(pitch), float(np.arctan2(-r[0, 1], r[1, 1]))
    return float(np.arctan2(r[2, 1], r[2, 2])), float(pitch), float(np.arctan2(r[1, 0], r[0, 0]))


def heading_about_y(rotation: np.ndarray) -> float:
    """The turn of a rotation about the y axis (the up of the CMU world), radians: the twist of its swing-twist
    decomposition, 2 atan2(q_y, q_w) of its quaternion."""
    r = np.asarray(rotation)
    return float(2 * np.arctan2(r[0, 2] - r[2, 0], 1 + r[0, 0] + r[1, 1] + r[2, 2]))


def rotation_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angle (degrees) of the rotation between rotation matrices a and b (3, 3) or (..., 3, 3): how far the
    frame b is turned from a."""
    relative = np.einsum("...ji,...jk->...ik", np.asarray(a, float), np.asarray(b, float))
    return np.degrees(np.arccos(np.clip((np.trace(relative, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0)))


def rotation_taking_z_to(v: np.ndarray) -> np.ndarray:
    """A rotation whose z axis points along v."""
    z = np.asarray(v, dtype=float) / np.linalg.norm(v)
    helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def quaternion_rotation(quaternion) -> np.ndarray:
    """The rotation matrix of a quaternion (w, x, y, z; normalised first), as joint_frame_t carries the base."""
    w, x, y, z = np.asarray(quaternion, float) / np.linalg.norm(quaternion)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
