"""Human recordings as robot motion: the human model's configuration per frame (from joint angles through the CMU
body, or the marker IK's result) retargeted by the core's Retargeter, the result's checks (position and velocity
limits, floor contact, planted-foot sliding, key-body errors) and its files (CSV by URDF joint name in radians
with a time column; JSON with the URDF's name and joint order)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from primctl import _core
from primctl.kinematics.body import Body, Configurations
from primctl.kinematics.robots import Robot, RobotError
from primctl.outputs import atomic_output, exact

# A step counts as beyond a velocity limit only past this share of it (the bound itself is met to rounding).
VELOCITY_SLACK = 1e-6


@dataclasses.dataclass
class RobotMotion:
    robot: Robot
    frame_rate: float
    joints: np.ndarray            # (n, J) radians (metres for prismatic joints), mimic joints set
    base_positions: np.ndarray    # (n, 3)
    base_rotations: np.ndarray    # (n, 3, 3)
    planted: np.ndarray           # (n, 2) bool: left, right foot pinned to the floor
    position_errors: np.ndarray   # (n, key bodies) metres from the scaled human key body
    iterations: np.ndarray        # (n,)
    ik_fit: dict | None = None    # from markers: how the IK fitted the human body (fitting.fit_counts)

    def configurations(self) -> Configurations:
        return Configurations(self.base_positions, self.base_rotations, self.joints)


def retarget_configurations(robot: Robot, human: Body, configurations: Configurations, frame_rate: float,
                            settings: _core.RetargetSettings | None = None,
                            retargeter: _core.Retargeter | None = None,
                            human_rest: Configurations | None = None) -> RobotMotion:
    """Retargets the human configurations (n frames at frame_rate) to the robot, in order (a given retargeter
    continues from its last frame); human_rest: the human's pose matched with the robot's rest (one frame; None:
    the human model's zero pose)."""
    if settings is None:
        settings = _core.RetargetSettings()
    settings.frame_rate = float(frame_rate)
    if retargeter is None:
        retargeter = robot.following(human).retargeter(human.model, settings, core_configuration(human_rest))
    out = retargeter.run(np.ascontiguousarray(configurations.base_positions, dtype=np.float64),
                         np.ascontiguousarray(configurations.base_rotations, dtype=np.float64),
                         np.ascontiguousarray(configurations.joints, dtype=np.float64))
    return RobotMotion(robot=robot, frame_rate=float(frame_rate), joints=robot.with_mimics(out["joints"]),
                       base_positions=np.asarray(out["base_positions"]),
                       base_rotations=np.asarray(out["base_rotations"]), planted=np.asarray(out["planted"]),
                       position_errors=np.asarray(out["position_errors"]), iterations=np.asarray(out["iterations"]))


def core_configuration(configurations: Configurations | None, frame: int = 0) -> _core.Configuration | None:
    """One frame of configurations as the core's Configuration (None for None)."""
    if configurations is None:
        return None
    out = _core.Configuration()
    out.base_position = np.asarray(configurations.base_positions[frame], dtype=float)
    out.base_rotation = np.asarray(configurations.base_rotations[frame], dtype=float)
    out.joints = np.asarray(configurations.joints[frame], dtype=float)
    return out


def planted_sliding(motion: RobotMotion, frames: np.ndarray) -> np.ndarray:
    """Per planted interval (of either foot): how far (metres, horizontally) the robot's foot moved from where it
    was planted, at most, while it stayed planted."""
    slides = []
    for f, link in enumerate(motion.robot.foot_links()):
        position = frames[:, link, :2, 3]
        planted = motion.planted[:, f]
        start = None
        for t in range(len(planted) + 1):
            on = t < len(planted) and planted[t]
            if on and start is None:
                start = t
            elif not on and start is not None:
                slides.append(float(np.max(np.linalg.norm(position[start:t] - position[start], axis=1))))
                start = None
    return np.array(slides)


@dataclasses.dataclass
class RetargetQuality:
    frames: int
    position_violations: int     # joint values outside their limits (beyond 1e-9)
    velocity_violations: int     # frame-to-frame steps beyond v * dt
    worst_velocity_ratio: float  # largest |step| / (v dt)
    floor_penetration: float     # metres the lowest sole point went below the floor, at most (>= 0)
    sliding_mean: float          # metres, mean over planted intervals
    sliding_max: float
    planted_intervals: int
    error_median: float          # key-body position error after scaling, metres
    error_p95: float

    def line(self) -> str:
        return (f"{self.frames} frames: {self.position_violations} position / {self.velocity_violations} velocity "
                f"limit violations, floor penetration {1e3 * self.floor_penetration:.1f} mm, planted-foot sliding "
                f"{1e3 * self.sliding_mean:.1f} mm mean ({self.planted_intervals} contacts, max "
                f"{1e3 * self.sliding_max:.1f} mm), key-body error {1e3 * self.error_median:.0f} mm median, "
                f"{1e3 * self.error_p95:.0f} mm p95")


def quality(motion: RobotMotion) -> RetargetQuality:
    """The checks of a retargeted motion, from the joint values themselves (forward kinematics of the robot)."""
    robot = motion.robot
    lower, upper = robot.lower_limits, robot.upper_limits
    q = motion.joints
    position_violations = int(np.sum((q < lower - 1e-9) | (q > upper + 1e-9)))
    steps = np.abs(np.diff(q, axis=0))
    bounded = robot.velocity_limits > 0
    allowed = robot.velocity_limits[bounded] / motion.frame_rate
    ratios = steps[:, bounded] / allowed if len(steps) else np.zeros((0, int(bounded.sum())))
    velocity_violations = int(np.sum(ratios > 1 + VELOCITY_SLACK))
    frames, _ = _core.forward_kinematics(robot.model, motion.base_positions, motion.base_rotations, motion.joints)
    lowest = robot.lowest_sole(frames)
    slides = planted_sliding(motion, frames)
    errors = motion.position_errors.ravel()
    return RetargetQuality(
        frames=len(q), position_violations=position_violations, velocity_violations=velocity_violations,
        worst_velocity_ratio=float(ratios.max()) if ratios.size else 0.0,
        floor_penetration=float(max(0.0, -lowest.min())) if len(lowest) else 0.0,
        sliding_mean=float(slides.mean()) if len(slides) else 0.0,
        sliding_max=float(slides.max()) if len(slides) else 0.0, planted_intervals=len(slides),
        error_median=float(np.median(errors)), error_p95=float(np.percentile(errors, 95)))


def write_robot_trajectory(path: str, robot: Robot, frame_rate: float, joints: np.ndarray, base_positions=None,
                           base_rotations=None, source: str = "", primitives=None) -> None:
    """JSON for a .json output, CSV otherwise. primitives (generated motion): a kb.generation.GeneratedMotion,
    whose primitives are written beside the joints (CSV: two last columns; JSON: "primitives")."""
    if path.lower().endswith(".json"):
        write_robot_json(path, robot, frame_rate, joints, base_positions, base_rotations, source=source,
                         primitives=primitives)
    else:
        write_robot_csv(path, robot.joint_names, frame_rate, joints, primitives)


def write_robot_csv(path, joint_names, frame_rate: float, joints: np.ndarray, primitives=None) -> None:
    """time (s), then one column per URDF joint (radians, metres for prismatic joints); for generated motion then
    the frame's primitive and its name. Every number as the double it is (`exact`)."""
    extra = [] if primitives is None else [f",{node},{_csv_field(name)}"
                                           for node, name in primitives.frame_primitives()]
    with atomic_output(path, "w", newline="") as handle:
        header = ["time"] + [_csv_field(name) for name in joint_names] + (["primitive", "name"] if extra else [])
        handle.write(",".join(header) + "\n")
        for t, row in enumerate(joints):
            handle.write(",".join([exact(t / frame_rate)] + [exact(v) for v in row]) + (extra[t] if extra else "")
                         + "\n")


def _csv_field(text: str) -> str:
    """A CSV field: quoted when it holds a comma, a quote or a line break."""
    return f'"{text.replace(chr(34), chr(34) * 2)}"' if any(c in text for c in ',"\r\n') else text


def write_robot_json(path, robot: Robot, frame_rate: float, joints: np.ndarray, base_positions=None,
                     base_rotations=None, source: str = "", primitives=None) -> None:
    """{"robot", "urdf", "joint_names", "units", "frame_rate", "time", "joints" (frames x joints),
    ["base_positions", "base_quaternions" (w, x, y, z)], "source", ["primitives": [{"primitive", "name",
    "first_frame", "frames"}] of generated motion]}. The time and the joints as the doubles they are (JSON's
    numbers read back exactly: within the limits as the checks found them); the base pose to 6 decimals."""
    document = {"robot": robot.name, "urdf": robot.urdf_path, "joint_names": robot.joint_names,
                "units": "radians (metres for prismatic joints), seconds", "frame_rate": frame_rate,
                "time": [t / frame_rate for t in range(len(joints))],
                "joints": np.asarray(joints, dtype=float).tolist(), "source": source}
    if primitives is not None:
        document["primitives"] = primitives.parts()
    if base_positions is not None:
        document["base_positions"] = np.round(base_positions, 6).tolist()
        document["base_quaternions"] = np.round(quaternions(base_rotations), 6).tolist()
    with atomic_output(path, "w") as handle:
        json.dump(document, handle)
        handle.write("\n")


def quaternions(rotations: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions (w, x, y, z) of rotation matrices (n, 3, 3)."""
    out = np.empty((len(rotations), 4))
    for k, r in enumerate(rotations):
        w = np.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
        x = np.copysign(np.sqrt(max(0.0, 1.0 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
        y = np.copysign(np.sqrt(max(0.0, 1.0 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
        z = np.copysign(np.sqrt(max(0.0, 1.0 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
        out[k] = (w, x, y, z)
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def within_limits(robot: Robot, channel_names, frames: np.ndarray, frame_rate: float) -> np.ndarray:
    """A robot trajectory (T, all joints) from values of some of its joints (T, channels; by URDF name): the
    others at rest, every joint clamped into its position limits, each step limited to what its velocity limit
    allows in one frame (from the first frame on), mimic joints following their masters."""
    index = {name: j for j, name in enumerate(robot.joint_names)}
    unknown = [name for name in channel_names if name not in index]
    if unknown:
        raise RobotError(f"robot {robot.name} has no joint(s) {unknown[:3]} (its joints: {robot.joint_names[:4]}...)")
    # (the retargeter's bounds: a master's hold its mimic joints within theirs)
    lower, upper, velocity = (np.asarray(b) for b in _core.joint_bounds(robot.model, robot.velocity_limits))
    rest = np.clip(np.zeros(len(index)), lower, upper)
    out = np.tile(rest, (len(frames), 1))
    out[:, [index[name] for name in channel_names]] = frames
    out = np.clip(out, lower, upper)
    step = np.where(velocity > 0, velocity / frame_rate, np.inf)
    for t in range(1, len(out)):
        out[t] = out[t - 1] + np.clip(out[t] - out[t - 1], -step, step)
    return robot.with_mimics(out)
