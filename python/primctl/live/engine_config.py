"""The configuration file of the engine process (primd): written by the controller from the same settings
objects the offline pipeline uses, every field spelled out (primd has no defaults of its own)."""

from __future__ import annotations

import os
import shutil
import sys

import numpy as np

from primctl import _core
from primctl.kinematics.robots import RobotError
from primctl.pipeline.retarget import learned_channels
from primctl.printable import shown

DEFAULT_URL = ""  # LCM's default: udpm://239.255.76.67:7667?ttl=0 on a lab network
DEFAULT_PREFIX = "PRIMCTL_"


def engine_config_text(settings: _core.LearnerSettings, input_kind: str, url: str = DEFAULT_URL,
                       prefix: str = DEFAULT_PREFIX, body=None, session: int = 0,
                       input_sessions: str = "any", ik: _core.IkSettings | None = None, robot=None,
                       retarget: _core.RetargetSettings | None = None, joint_names=None,
                       lab_to_model=None, marker_names=None, human_rest=None) -> str:
    """`session`: the id every message of this engine carries (it obeys only commands with it);
    `input_sessions`: "own" learns only from frames of its session (a file the controller replays), "any" also
    from sources outside any session (session 0: a lab's stream, `primctl replay`); `ik`: the marker IK's
    settings (default: the core's). `robot` (kinematics.robots.Robot): the engine retargets each frame's human
    pose (of `body`, whose source must then be its URDF file) to it and learns its joints (pipeline.retarget.
    learned_joints, which the settings' segmentation must be made for), with the `retarget` settings.
    `joint_names` (joint input): the frames' joints in order, which primd checks every frame against (a frame of
    the stream's width naming them otherwise is rejected); names holding a comma are not checked. `lab_to_model`
    (marker input, a rotation (3, 3), kinematics.lab_frame.lab_to_model): the engine turns every marker frame by
    it into the model's frame (a lab stream with another up axis); `marker_names` (marker input): the body's
    markers by the names the stream gives them (MarkerOptions.stream_names), else their own; `human_rest` (one
    frame of kinematics.body.Configurations, pipeline.retarget.HumanMotion.rest): the human pose matched with the
    robot's rest, when not the body's zero pose."""
    if input_kind not in ("joints", "markers"):
        raise ValueError(f"input must be 'joints' or 'markers', got {input_kind!r}")
    if input_sessions not in ("own", "any"):
        raise ValueError(f"input_sessions must be 'own' or 'any', got {input_sessions!r}")
    lines = ["# primd configuration, written by primctl", f"lcm_url = {url}", f"channel_prefix = {prefix}",
             f"input = {input_kind}", f"session = {int(session)}", f"input_sessions = {input_sessions}"]
    if input_kind == "joints" and joint_names and not any("," in n or "\n" in n for n in joint_names):
        lines.append(f"joints = {','.join(joint_names)}")
    lines += _core.settings_text(settings).splitlines()  # every field of every table, by the core's field tables
    if (input_kind == "markers" or robot is not None) and body is None:
        raise ValueError("marker input and an engine on a robot need the body model")
    if input_kind == "markers" or robot is not None:
        lines.append(f"model = {body.source}")
    if robot is not None:
        lines += robot_config_lines(robot, retarget, body, human_rest)
    if input_kind == "markers":
        lines += _core.settings_text(ik if ik is not None else _core.IkSettings()).splitlines()
        streamed = marker_names or [m.name for m in body.model.markers]
        for m, name in zip(body.model.markers, streamed):
            x, y, z = (repr(float(v)) for v in m.offset)
            lines.append(f"marker = {marker_word(name)} {m.link} {x} {y} {z} {float(m.weight)!r}")
        if lab_to_model is not None:
            lines.append("markers.lab_to_model = " + " ".join(repr(float(v)) for v in np.ravel(lab_to_model)))
    return "\n".join(lines) + "\n"


def marker_word(name: str) -> str:
    """A marker's name as one word of primd's marker line: '%' and white space percent-encoded (a lab's stream may
    name them "Skeleton 001:LFHD"), which primd decodes."""
    return "".join("".join(f"%{b:02X}" for b in c.encode()) if c == "%" or c.isspace() else c for c in name)


def robot_config_lines(robot, retarget: _core.RetargetSettings | None = None, body=None,
                       human_rest=None) -> list[str]:
    """The robot's lines of primd's configuration: its URDF, the joints learned, its retarget map (key bodies,
    feet; their human links as the human `body` names them, Robot.following), the [retarget] settings and the
    human pose matched with the robot's rest (`human_rest`, one frame of Configurations; None: the body's zero
    pose) (cpp/primd/engine_node.cpp reads them)."""
    learned = learned_channels(robot)
    for name in learned:
        if "," in name or name != name.strip() or not name.isprintable():
            raise RobotError(f"{shown(robot.urdf_path)}: joint {name!r}: the live engine's configuration lists the "
                             f"joints it learns by commas, on one line, and cannot carry this name (rename the joint "
                             f"in the URDF; retarget and learn take it as it is)")
    lines = [f"robot.name = {robot.name}", f"robot.urdf = {robot.urdf_path}", f"robot.joints = {','.join(learned)}"]
    for b in (robot.following(body) if body is not None else robot).map.bodies:
        lines.append(f"robot.body = {b.name} {b.human_link} {b.robot_link} {b.parent or '-'} "
                     f"{float(b.position_weight)!r} {float(b.orientation_weight)!r} {b.align.name}")
    for foot in robot.map.feet:
        lines.append(f"robot.foot = {foot.body} " + " ".join(repr(float(v)) for p in foot.sole for v in p))
    lines += _core.settings_text(retarget if retarget is not None else _core.RetargetSettings()).splitlines()
    if human_rest is not None:
        values = np.concatenate([np.ravel(human_rest.base_positions[0]), np.ravel(human_rest.base_rotations[0]),
                                 np.ravel(human_rest.joints[0])])
        lines.append("robot.human_rest = " + " ".join(repr(float(v)) for v in values))
    return lines


def primd_executable() -> str:
    """The engine binary: $PRIMCTL_PRIMD, else the one installed beside this Python, else on PATH."""
    explicit = os.environ.get("PRIMCTL_PRIMD")
    if explicit:
        return explicit
    beside = os.path.join(os.path.dirname(sys.executable), "primd")
    if os.path.exists(beside):
        return beside
    found = shutil.which("primd")
    if found:
        return found
    raise FileNotFoundError("primd (the engine) is not installed: run bash scripts/build.sh")


def lcm_types_jar() -> str:
    """The jar of primctl's LCM types, for lcm-spy's classpath."""
    path = os.path.join(sys.prefix, "share", "primctl", "primctl_msgs.jar")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path} is missing: run bash scripts/build.sh")
    return path
