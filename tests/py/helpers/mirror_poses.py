"""A robot in a random pose and in that pose's mirror image as a mirror map gives it, for the tests of the map."""

import numpy as np

from primctl import _core
from primctl.pipeline.retarget import learned_channels


def posed_and_mirrored(robot, of, sign, seed: int, spread: float):
    """(rest, posed, image, q, columns): the robot's link frames (links, 4, 4) at rest, in a random pose of the
    joints it learns (uniform within +-spread radians, generator seed `seed`) and in that pose mirrored by the map
    (of, sign: learned joint k takes sign[k] times the value of learned joint of[k]); q the pose (1, joints),
    columns the learned joints' places in it."""
    learned = learned_channels(robot)
    count = len(robot.joint_names)
    columns = [robot.joint_names.index(joint) for joint in learned]
    q = np.zeros((1, count))
    q[0, columns] = np.random.default_rng(seed).uniform(-spread, spread, len(columns))
    mirrored = np.zeros((1, count))
    mirrored[0, [columns[k] for k in of]] = np.asarray(sign) * q[0, columns]
    rest, posed, image = (_core.forward_kinematics(robot.model, np.zeros((1, 3)), np.eye(3)[None], c)[0][0]
                          for c in (np.zeros((1, count)), q, mirrored))
    return rest, posed, image, q, columns
