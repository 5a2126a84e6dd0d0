"""The IK's joint angles as files: CSV by joint name, AMC with the ASF it reads with (the skeleton the model was
made from, with the body's bones: a calibrated subject's lengths and the joints its calibration placed), so that
any Acclaim tool plays the fit back, or BVH on that skeleton, for the tools that read BVH."""

from __future__ import annotations

import dataclasses
import os
import re

import numpy as np

from primctl import _core
from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
from primctl.kinematics.asf_urdf import axis_frame, metres_per_unit, rotation_order
from primctl.kinematics.fitting import TOO_FEW
from primctl.kinematics.rotations import euler_angles_by_axis, rpy_of
from primctl.mocap.asf import ROOT, AsfSkeleton
from primctl.mocap.bvh import write_bvh
from primctl.mocap.errors import MocapFormatError
from primctl.outputs import atomic_output, exact


def write_joint_csv(path, joint_names: list[str], solved: dict, frame_rate: float) -> None:
    """frame, time (s), the base position (m) and rotation (URDF roll, pitch, yaw, degrees), then every joint
    (degrees), NaN where the IK could not solve the frame."""
    rows = []
    for i, (position, rotation, joints, status) in enumerate(zip(solved["base_positions"], solved["base_rotations"],
                                                                 solved["joints"], solved["status"])):
        values = [*position, *np.rad2deg(rpy_of(rotation)), *np.rad2deg(joints)]
        if status == TOO_FEW:
            values = [np.nan] * len(values)
        rows.append(f"{i},{exact(i / frame_rate)}," + ",".join(f"{v:.6g}" for v in values))
    header = ["frame", "time", "base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw", *joint_names]
    with atomic_output(path) as handle:
        handle.write(",".join(header) + "\n" + "\n".join(rows) + "\n")


def asf_text(skeleton: AsfSkeleton) -> str:
    """The text of the ASF the skeleton was read from (skeleton.path) with every bone's length and direction the
    skeleton's (body_skeleton's: the body's bones); every other line as the file has it."""
    with open(skeleton.path, encoding="utf-8", errors="replace") as handle:
        lines = handle.read().splitlines()
    bone = None
    out = []
    for line in lines:
        words = line.split("#", 1)[0].replace(",", " ").split()  # (a comment after a field is not part of it)
        if words[:1] == ["name"] and len(words) == 2:
            bone = words[1]
        elif words[:1] == ["end"]:
            bone = None
        elif bone is not None and bone in skeleton.bones:
            b = skeleton.bones[bone]
            if words[:1] == ["length"] and len(words) == 2:
                line = re.sub(r"length\s+\S+", f"length {b.length:.9g}", line, count=1)
            elif words[:1] == ["direction"] and len(words) == 4 and \
                    np.abs(np.array([float(w) for w in words[1:]]) - b.direction).max() > 1e-9:
                indent = line[:len(line) - len(line.lstrip())]
                comment = line[line.index("#"):] if "#" in line else ""
                line = f"{indent}direction {' '.join(f'{v:.9g}' for v in b.direction)} {comment}".rstrip()
        out.append(line)
    return "\n".join(out) + "\n"


# A bone's children begin where it ends: the body's starts of them this far apart (m) are no single end.
_SAME_PLACE = 1e-6


def body_skeleton(skeleton: AsfSkeleton, body) -> AsfSkeleton:
    """The skeleton with every bone's direction and length the body model's at rest (from where the body's link of
    the bone begins to where its children's begin, or its `<bone>_end` tip): a calibrated subject's bones as the IK
    solved with them, scaled or with joints placed by a static trial's rules, so that the skeleton written beside
    an AMC (or posed by a BVH file) replays the fit. MocapFormatError naming the ASF when the body's links are not
    its bones in its axes (its angles would turn other axes than the IK's joints) or a bone's children do not
    begin at one place (which an ASF cannot draw)."""
    check_skeleton(skeleton, body.joint_names)
    links = {name: k for k, name in enumerate(body.model.link_names)}
    rest = _core.forward_kinematics(body.model, np.zeros((1, 3)), axis_frame(skeleton, ROOT)[None],
                                    np.zeros((1, len(body.joint_names))))[0][0]
    missing = [b for b in skeleton.bones
               if b not in links or (not skeleton.children.get(b) and f"{b}_end" not in links)]
    if missing:
        raise MocapFormatError(skeleton.path, None, f"is not the skeleton of this model: the model has no link for "
                                                    f"bone(s) {', '.join(missing[:5])} (or their tips); give the ASF "
                                                    f"the model was made from (--asf)")
    turned = [b for b in skeleton.bones if np.abs(rest[links[b], :3, :3] - axis_frame(skeleton, b)).max() > 1e-6]
    if turned:
        raise MocapFormatError(skeleton.path, None, f"is not the skeleton of this model: the axes of bone(s) "
                                                    f"{', '.join(turned[:5])} are not the model's link frames, so its "
                                                    f"angles would turn other axes than the IK's joints; give the ASF "
                                                    f"the model was made from (--asf)")
    unit = metres_per_unit(skeleton)
    bones = {}
    for bone, b in skeleton.bones.items():
        start = rest[links[bone], :3, 3]
        ends = [rest[links[c], :3, 3] for c in skeleton.children.get(bone, [])] or [rest[links[f"{bone}_end"], :3, 3]]
        if max(np.linalg.norm(e - ends[0]) for e in ends) > _SAME_PLACE:
            raise MocapFormatError(skeleton.path, None, f"cannot hold this model's bone {bone}: the model's joints "
                                                        f"of {', '.join(skeleton.children[bone])} do not begin at one "
                                                        f"place, where an ASF bone's children do")
        vector = ends[0] - start
        length = float(np.linalg.norm(vector))
        direction = vector / length if length > 1e-12 else b.direction
        if np.abs(direction - b.direction).max() < 1e-9:
            direction = b.direction
        bones[bone] = dataclasses.replace(b, direction=direction, length=length / unit)
    placed = [c for c in skeleton.children.get(ROOT, []) if np.linalg.norm(rest[links[c], :3, 3]) > _SAME_PLACE]
    if placed:
        raise MocapFormatError(skeleton.path, None, f"cannot hold this model's bone(s) {', '.join(placed)}: the "
                                                    f"model has them begin away from the root, where an ASF's "
                                                    f"bones below the root begin")
    return dataclasses.replace(skeleton, bones=bones)


def amc_skeleton_path(path) -> str:
    """The ASF written beside an AMC: same stem, .asf."""
    return os.path.splitext(os.fspath(path))[0] + ".asf"


def check_skeleton(skeleton: AsfSkeleton, joint_names: list[str]) -> None:
    """MocapFormatError naming the ASF when it has no bone for some of the model's joints (`<bone>_<dof>`)."""
    missing = [j for j in joint_names if j.rsplit("_", 1)[0] not in skeleton.bones]
    if missing:
        raise MocapFormatError(skeleton.path, None, f"is not the skeleton of this model: it has no bone for joint(s) "
                                                    f"{', '.join(missing[:5])}; give the ASF the model was made from "
                                                    f"(--asf)")


def amc_channels(skeleton: AsfSkeleton, joint_names: list[str], solved: dict) -> tuple[list[str], np.ndarray]:
    """The IK's solution as the skeleton's AMC channels: (names `root.<dof>` in its root order, then
    `<bone>.<dof>` of every bone with DoF; values (frames, channels) in the skeleton's angle and length units).
    Bones the model keeps fixed get 0, the root its pose back in the skeleton's frame and units (the inverse of
    primctl.kinematics.body.channel_configurations)."""
    check_skeleton(skeleton, joint_names)
    column = {name: k for k, name in enumerate(joint_names)}
    unit = metres_per_unit(skeleton)
    C, order = axis_frame(skeleton, ROOT), rotation_order(skeleton, ROOT)
    to_angle = np.rad2deg if skeleton.angles_in_degrees else (lambda v: v)
    names = [f"{ROOT}.{d}" for d in skeleton.root_order] + [f"{bone}.{d}" for bone, b in skeleton.bones.items()
                                                            for d in b.dofs]
    rows = []
    for position, rotation, joints in zip(solved["base_positions"], solved["base_rotations"], solved["joints"]):
        translation = np.asarray(position) / unit - skeleton.root_position
        angles = dict(zip(("rx", "ry", "rz"), to_angle(euler_angles_by_axis(C.T @ rotation, order))))
        row = [translation["xyz".index(d[1])] if d.startswith("t") else angles[d] for d in skeleton.root_order]
        for bone, b in skeleton.bones.items():
            row += [to_angle(joints[column[f"{bone}_{d}"]]) if f"{bone}_{d}" in column else 0.0 for d in b.dofs]
        rows.append(row)
    return names, np.array(rows, dtype=float).reshape(len(rows), len(names))


def write_ik_bvh(path, skeleton: AsfSkeleton, joint_names: list[str], solved: dict, frame_rate: float) -> None:
    """The IK's solution as BVH (kinematics/asf_bvh.py) on the skeleton with the body's bones (body_skeleton)."""
    names, values = amc_channels(skeleton, joint_names, solved)
    if not skeleton.angles_in_degrees:
        values = np.where([n.rsplit(".", 1)[1].startswith("r") for n in names], np.rad2deg(values), values)
    hierarchy = asf_hierarchy(skeleton)
    write_bvh(path, hierarchy, *asf_motion_as_bvh(skeleton, hierarchy, names, values), frame_rate)


def write_amc(path, skeleton: AsfSkeleton, joint_names: list[str], solved: dict) -> str:
    """Writes the AMC at `path` and its ASF beside it (same stem, .asf: asf_text, the skeleton with the body's
    bones, body_skeleton); returns the ASF's path (amc_channels)."""
    names, values = amc_channels(skeleton, joint_names, solved)
    asf_path = amc_skeleton_path(path)
    lines = [":FULLY-SPECIFIED", ":DEGREES" if skeleton.angles_in_degrees else ":RADIANS"]
    for i, row in enumerate(values):
        lines.append(str(i + 1))
        k = 0
        for bone in [ROOT] + [bone for bone, b in skeleton.bones.items() if b.dofs]:
            width = len(skeleton.root_order) if bone == ROOT else len(skeleton.bones[bone].dofs)
            lines.append(f"{bone} " + " ".join(f"{v:.6g}" for v in row[k:k + width]))
            k += width
    with atomic_output(asf_path) as handle:
        handle.write(asf_text(skeleton))
    with atomic_output(path) as handle:
        handle.write("\n".join(lines) + "\n")
    return asf_path
