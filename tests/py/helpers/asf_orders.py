"""The bundled CMU skeleton and motion written in other rotation orders, as other exporters write them: every bone
of three rotation dofs listed `dof rz ry rx` (its values turned into that order's angles), every `axis` line in ZYX
(its angles those of the same axes), the root's channels `order TX TY TZ RZ RY RX` and its axis ZYX. The motion is
the same one: only how its rotations are written differs. The angles are converted with scipy's Euler convention
(lowercase: about fixed axes), not primctl's, so a reader that gets the order wrong cannot agree by accident."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from amc_pieces import first_frames
from primctl import data

# A root turned at rest (CMU's is not), so that the root's axis line matters too: degrees about x, y, z.
ROOT_ORIENTATION = (10.0, -20.0, 30.0)


def _zyx_by_axis(angles_xyz_deg) -> list[float]:
    """The angles about x, y and z that, applied z first, then y, then x, make the rotation that `angles_xyz_deg`
    applied x first makes."""
    z, y, x = Rotation.from_euler("xyz", angles_xyz_deg, degrees=True).as_euler("zyx", degrees=True)
    return [x, y, z]


def _skeleton(reordered: bool) -> str:
    lines = (data.CMU / "86.asf").read_text().splitlines()
    out, in_root, in_limits, limits, limit_lines = [], False, False, [], []
    for line in lines:
        stripped = line.strip()
        if stripped.startswith(":"):
            in_root = stripped == ":root"
        words = stripped.split()
        if in_root and words[:1] == ["orientation"]:
            values = _zyx_by_axis(ROOT_ORIENTATION) if reordered else ROOT_ORIENTATION
            out.append("   orientation " + " ".join(f"{v:.10f}" for v in values))
            continue
        if in_root and words[:1] == ["axis"] and reordered:
            out.append("   axis ZYX")
            continue
        if in_root and words[:1] == ["order"] and reordered:
            out.append("   order TX TY TZ RZ RY RX")
            continue
        if not reordered:
            out.append(line)
            continue
        if words[:1] == ["axis"] and len(words) == 5:
            values = _zyx_by_axis([float(w) for w in words[1:4]])
            out.append("     axis " + " ".join(f"{v:.10f}" for v in values) + " ZYX")
            continue
        if words == ["dof", "rx", "ry", "rz"]:
            out.append("     dof rz ry rx")
            in_limits, limit_lines = True, []
            continue
        if in_limits:
            if words[:1] == ["limits"] or stripped.startswith("("):
                limit_lines.append(stripped[len("limits"):].strip() if words[0] == "limits" else stripped)
                if len(limit_lines) == 3:
                    limits = list(reversed(limit_lines))
                    out.append("     limits " + limits[0])
                    out += [f"            {limit}" for limit in limits[1:]]
                    in_limits = False
                continue
        out.append(line)
    return "\n".join(out) + "\n"


def three_dof_bones() -> set[str]:
    text = (data.CMU / "86.asf").read_text()
    return set(re.findall(r"name (\w+)\s+direction[^\n]*\s+length[^\n]*\s+axis[^\n]*\s+dof rx ry rz\s", text))


def _motion(frames: int, reordered: bool) -> str:
    three = three_dof_bones()
    out = []
    for line in first_frames(data.recording("86_01"), frames).splitlines():
        words = line.split()
        if len(words) < 2 or not reordered or line.startswith(("#", ":")):
            out.append(line)
            continue
        joint, values = words[0], [float(w) for w in words[1:]]
        if joint == "root":
            x, y, z = _zyx_by_axis(values[3:6])
            values = values[:3] + [z, y, x]  # tx ty tz rz ry rx
        elif joint in three:
            x, y, z = _zyx_by_axis(values)
            values = [z, y, x]  # rz ry rx
        out.append(" ".join([joint] + [f"{v:.10f}" for v in values]))
    return "\n".join(out) + "\n"


def write_both(folder: Path, frames: int = 40) -> tuple[Path, Path]:
    """(xyz/86_01.amc, zyx/86_01.amc), each with its 86.asf beside it: the same motion in CMU's orders and in the
    others."""
    paths = []
    for name, reordered in (("xyz", False), ("zyx", True)):
        sub = folder / name
        sub.mkdir(parents=True, exist_ok=True)
        (sub / "86.asf").write_text(_skeleton(reordered))
        (sub / "86_01.amc").write_text(_motion(frames, reordered))
        paths.append(sub / "86_01.amc")
    return paths[0], paths[1]


def bone_positions(amc: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(the bones, their world positions (frames, bones, 3) and orientations (frames, bones, 3, 3)) of a motion
    through the body model of its own skeleton, as retarget and the views pose it."""
    from primctl.kinematics.body import body_from_skeleton, forward, motion_configurations
    from primctl.mocap import read_amc
    motion = read_amc(amc)
    body = body_from_skeleton(motion.skeleton)
    frames, _ = forward(body, motion_configurations(motion, body, motion.skeleton))
    links = list(body.model.link_names)
    bones = sorted(b for b in links if b in motion.skeleton.bones or b.endswith("_end"))
    index = [links.index(b) for b in bones]
    frames = np.asarray(frames)[:, index]
    return bones, frames[..., :3, 3], frames[..., :3, :3]
