"""BVH skeletons as URDF body models, so that a BVH recording is drawn, recorded for Foxglove and posed live on
its own skeleton.

Geometry (the BVH convention): every joint's frame is the world's at rest; joint j sits at its OFFSET o_j in its
parent's frame and turns by R_j = R_1 R_2 R_3, its rotation channels in the order the file lists them, so its
frame in the world is F_j = F_p R_j at p_j = p_p + F_p o_j. The ROOT's rotation channels turn the whole body and
its position channels place it.

URDF: link `<joint>` carries F_j. The joint from p to j has the fixed origin (o_j, identity) and one revolute
joint per rotation channel, named `<joint>_<dof>` (rx, ry or rz) in the file's order, each intermediate link
`<joint>_<dof>_link`; a joint without rotation channels is fixed to its parent. End Sites become fixed links
`<joint>_end` (`<joint>_end2`, ... for more than one). The ROOT's link is the floating base (its rotation and
position channels are its 6-DoF pose, not URDF joints). Position channels of other joints are not joints of the
model: such a joint stays at its OFFSET. Bones are cylinders from a joint to each child. Lengths become metres by
the file's unit, which BVH does not state: the one that makes the skeleton's height at rest nearest a person's
(`length_unit`). A Z-up file (`up_axis`) keeps its axes in the URDF; its poses are turned upright (`upright`:
the base's rotation and place).
"""

from __future__ import annotations

import os

import numpy as np

from primctl.kinematics.asf_urdf import urdf_origin, xml_attribute, xml_comment
from primctl.kinematics.bvh_names import key_links
from primctl.kinematics.rotations import euler, rotation_taking_z_to
from primctl.mocap.bvh import BvhHierarchy
from primctl.mocap.errors import MocapFormatError

ROTATIONS = ("rx", "ry", "rz")
# The length units BVH files are written in (metres per unit): metres, centimetres, millimetres, inches.
LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
LENGTH_WORDS = {"m": "metres", "cm": "centimetres", "mm": "millimetres", "in": "inches"}
PERSON_HEIGHT_M = 1.7
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def rest_positions(hierarchy: BvhHierarchy) -> dict[str, np.ndarray]:
    """Each joint's place at rest in the file's unit (the ROOT at its OFFSET)."""
    out: dict[str, np.ndarray] = {}
    for joint in hierarchy.joints:
        out[joint.name] = (out[joint.parent] if joint.parent is not None else np.zeros(3)) + joint.offset
    return out


def _rest_extent(hierarchy: BvhHierarchy) -> np.ndarray:
    """(3,) the skeleton's extent at rest along x, y and z, End Sites included, in the file's unit."""
    places = rest_positions(hierarchy)
    points = [places[j.name] for j in hierarchy.joints] + [places[j.name] + e for j in hierarchy.joints
                                                            for e in j.ends]
    return np.max(points, axis=0) - np.min(points, axis=0)


def _flat_along_y(extent: np.ndarray) -> bool:
    return not extent[1] > 0.25 * extent.max()


def up_axis(hierarchy: BvhHierarchy) -> str:
    """"y", BVH's up, or "z" for a Z-up exporter's skeleton (some 3ds Max and MotionBuilder exports): one whose
    pelvis is at rest above its ankles along z more than along y; when its joints are not read as those body parts
    (bvh_names.key_links), one flat along y (under a quarter of its largest extent) and taller along z. A skeleton
    lying at rest (LAFAN1's: every bone along its joint's x axis) is BVH's Y-up."""
    try:
        links = key_links(hierarchy)
    except ValueError:
        extent = _rest_extent(hierarchy)
        return "z" if _flat_along_y(extent) and extent[2] > extent[1] else "y"
    places = rest_positions(hierarchy)
    legs = places[links["root"]] - 0.5 * (places[links["lfoot"]] + places[links["rfoot"]])
    return "z" if legs[2] > abs(legs[1]) and legs[2] > abs(legs[0]) else "y"


def upright(hierarchy: BvhHierarchy) -> np.ndarray:
    """The rotation (3, 3) taking the file's axes into the model's (Y up): identity, or for a Z-up file
    (up_axis) a quarter turn about x, (x, y, z) -> (x, z, -y) (its front, -y, then faces +z as BVH's does)."""
    return Z_UP_TO_Y_UP if up_axis(hierarchy) == "z" else np.eye(3)


def length_unit(hierarchy: BvhHierarchy) -> tuple[str, float]:
    """(name, metres per unit) of the unit in which the skeleton at rest, End Sites included, is nearest a
    person's height (its extent along y, BVH's up, or its largest extent when y is flat)."""
    extent = _rest_extent(hierarchy)
    height = float(extent.max()) if _flat_along_y(extent) else float(extent[1])
    if not height > 0:
        return "m", 1.0
    return min(LENGTH_UNITS.items(), key=lambda unit: abs(np.log(height * unit[1] / PERSON_HEIGHT_M)))


def hierarchy_to_urdf(hierarchy: BvhHierarchy, name: str | None = None, bone_radius: float = 0.025) -> str:
    if not hierarchy.joints:
        raise MocapFormatError(hierarchy.path, None, "has no joints to make a body model of")
    _, unit = length_unit(hierarchy)
    root = hierarchy.root
    lines = ['<?xml version="1.0"?>',
             f'<!-- Generated by primctl model from-bvh from {xml_comment(os.path.basename(hierarchy.path))}. The root '
             'link is the floating base. -->',
             f'<robot name="{xml_attribute(name or os.path.splitext(os.path.basename(hierarchy.path))[0])}">',
             '  <material name="bone"><color rgba="0.8 0.8 0.75 1"/></material>']
    for joint in hierarchy.joints:
        xml_joint = xml_attribute(joint.name)
        if joint.parent is not None:
            previous = xml_attribute(joint.parent)
            dofs = [d for d in joint.channels if d in ROTATIONS]
            for k, dof in enumerate(dofs):
                child = xml_joint if k == len(dofs) - 1 else f"{xml_joint}_{dof}_link"
                if child != xml_joint:
                    lines.append(f'  <link name="{child}"/>')
                origin = urdf_origin(joint.offset * unit if k == 0 else np.zeros(3), np.eye(3))
                lines += [f'  <joint name="{xml_joint}_{dof}" type="revolute">', f'    <parent link="{previous}"/>',
                          f'    <child link="{child}"/>', f'    {origin}',
                          f'    <axis xyz="{ {"rx": "1 0 0", "ry": "0 1 0", "rz": "0 0 1"}[dof]}"/>',
                          f'    <limit lower="{-np.pi:.12g}" upper="{np.pi:.12g}" effort="100" velocity="20"/>',
                          '  </joint>']
                previous = child
            if not dofs:
                lines += [f'  <joint name="{xml_joint}_fixed" type="fixed">', f'    <parent link="{previous}"/>',
                          f'    <child link="{xml_joint}"/>', f'    {urdf_origin(joint.offset * unit, np.eye(3))}',
                          '  </joint>']
        tips = [child.offset * unit for child in hierarchy.children(joint.name)] + [e * unit for e in joint.ends]
        visuals = [f'    <visual>{urdf_origin(tip / 2, rotation_taking_z_to(tip))}<geometry><cylinder '
                   f'radius="{bone_radius:.4g}" length="{np.linalg.norm(tip):.6g}"/></geometry><material '
                   f'name="bone"/></visual>' for tip in tips if np.linalg.norm(tip) > 1e-6]
        mass = "10" if joint is root else "1"
        lines += [f'  <link name="{xml_joint}">',
                  f'    <inertial><mass value="{mass}"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
                  'izz="0.01"/></inertial>', *visuals, '  </link>']
        for k, end in enumerate(joint.ends):
            end_link = f"{xml_joint}_end" + (str(k + 1) if k else "")
            lines += [f'  <link name="{end_link}"/>', f'  <joint name="{end_link}_fixed" type="fixed">',
                      f'    <parent link="{xml_joint}"/>', f'    <child link="{end_link}"/>',
                      f'    {urdf_origin(end * unit, np.eye(3))}', '  </joint>']
    lines.append('</robot>')
    return "\n".join(lines) + "\n"


def joint_rotation(dofs: list[str], angles_radians: np.ndarray) -> np.ndarray:
    """(n, 3, 3) R = R_1 R_2 R_3 of a joint's rotation channels in file order, angles (n, len(dofs)) radians:
    the last channel applied first (rotations.euler's order, its letters reversed)."""
    order = "".join(dof[1] for dof in reversed(dofs)).upper()
    angles = np.atleast_2d(angles_radians)
    out = np.empty((len(angles), 3, 3))
    for k, row in enumerate(angles):
        out[k] = euler(row[::-1], order)
    return out
