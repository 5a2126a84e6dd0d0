"""Acclaim/CMU skeletons (ASF) as URDF body models.

Geometry (the Acclaim convention, as CMU's own viewers use it): bone b has an axis frame C_b (Euler angles of
`axis`, degrees, in the bone's axis order), a direction d_b (world coordinates at rest) and a length l_b. Its
motion in an AMC frame, R_b, turns about its own axes by its rotation dofs in the order its dof line lists them,
each about the fixed axes, the first listed first (CMU's `dof rx ry rz`: R_b = Rz(rz) Ry(ry) Rx(rx); `dof rz ry
rx`: Rx Ry Rz), so the world orientation of its axes is F_b = F_p C_p^-1 C_b R_b and it starts where its parent p ends:
p_b = p_p + l_p F_p C_p^-1 d_p. The root's axes are F_root = C_root R_root at the root translation, R_root in the
order of the root's `order` line; C of `axis ax ay az ORDER` (the root's `orientation` with its `axis ORDER`) turns
by the angles about x, y and z in ORDER, first letter first.

URDF: link b carries the frame F_b. The joint from p to b has the fixed origin (C_p^-1 l_p d_p, C_p^-1 C_b) and one
revolute joint per degree of freedom, named `<bone>_<dof>` (from the parent out: the last R_b applies first, so rz,
ry, rx for CMU's bones), with the ASF limits; intermediate links are `<bone>_<dof>_link`. A bone without kept
DoF is fixed to its parent. Leaf bones get a fixed `<bone>_end` link at their tip. The URDF's root link `root` is
the floating base (its 6-DoF pose is not a URDF joint). Lengths become metres: value / length_unit x 0.0254 (the
CMU convention, `:units length 0.45`).
"""

from __future__ import annotations

import os
from xml.sax.saxutils import escape

import numpy as np

from primctl.kinematics.rotations import euler_by_axis, rotation_taking_z_to, rpy_of
from primctl.mocap.asf import ROOT, AsfSkeleton
from primctl.mocap.errors import MocapFormatError

INCH = 0.0254
# The reduced default body: the small end joints whose CMU angles are mostly marker noise stay fixed.
REDUCED_EXCLUDED_BONES = ("lfingers", "rfingers", "lthumb", "rthumb", "ltoes", "rtoes")
ROTATION_DOFS = ("rx", "ry", "rz")
# ASF limits that are not the body's: CMU's ASFs give the wrist twist (-180, 0) degrees, and CMU's own fits leave
# it by up to 100 degrees (86_01; 135_02 reaches +96): an IK held there misses the wrist markers by centimetres.
# Not the whole turn: a twist free all round lets an IK that lost a hand for a frame settle half a turn away.
# The humeri's three angles are a ball joint's, whose range no box of Euler angles is: CMU's ASFs give rz (the arm
# raised and lowered from the T pose) (-90, 90), so an arm hanging a little in front of the body is already past
# it, and CMU's own fits leave the ASF's humerus limits in 31 % of the frames of a walk (86_01's left rz, up to
# 103) and in 40-60 % of 135_02's; an IK held at them fitted 135_02's left arm at a limit in 42 % of its frames
# (rz) and 19 % (rx, the twist), its arm angles 6.1 degrees from CMU's (4.7 free).
WIDENED_LIMITS = {("lwrist", "ry"): (-180.0, 100.0), ("rwrist", "ry"): (-180.0, 100.0),
                  **{(humerus, dof): (-180.0, 180.0) for humerus in ("lhumerus", "rhumerus") for dof in ROTATION_DOFS}}


def metres_per_unit(skeleton: AsfSkeleton) -> float:
    return INCH / skeleton.length_scale


def axis_frame(skeleton: AsfSkeleton, bone: str) -> np.ndarray:
    if bone == ROOT:
        return euler_by_axis(np.deg2rad(skeleton.root_orientation), skeleton.root_axis_order)
    b = skeleton.bones[bone]
    return euler_by_axis(np.deg2rad(b.axis), b.axis_order)


def rotation_order(skeleton: AsfSkeleton, bone: str) -> str:
    """The axes a bone's (or the root's) motion turns about, in the order it applies them (first letter first, about
    fixed axes): its rotation dofs as its dof line (the root's order line) lists them, then the axes it does not
    turn about (their angles are 0): CMU's `rx ry rz` is XYZ, R = Rz Ry Rx."""
    dofs = skeleton.root_order if bone == ROOT else skeleton.bones[bone].dofs
    listed = "".join(d[1].upper() for d in dofs if d in ROTATION_DOFS)
    return listed + "".join(axis for axis in "XYZ" if axis not in listed)


def motion_rotation(skeleton: AsfSkeleton, bone: str, angles_xyz) -> np.ndarray:
    """A bone's (or the root's) rotation R_b of its angles about x, y and z (radians, in that order), in the
    order the skeleton applies them (rotation_order)."""
    return euler_by_axis(angles_xyz, rotation_order(skeleton, bone))


def kept_dofs(skeleton: AsfSkeleton, bone: str, excluded=()) -> list[str]:
    """The bone's rotation dofs as the model's chain of joints has them, from the parent out: the last that R_b
    applies first."""
    if bone in excluded:
        return []
    dofs = skeleton.bones[bone].dofs
    return [d for d in reversed(dofs) if d in ROTATION_DOFS]


def _f(v) -> str:
    return " ".join(f"{float(x):.12g}" for x in v)


def xml_attribute(text: str) -> str:
    """Text as an XML attribute's value between double quotes."""
    return escape(text, {'"': "&quot;"})


def xml_comment(text: str) -> str:
    """Text inside an XML comment, which cannot hold '--'."""
    return escape(text).replace("--", "- -")


def urdf_origin(xyz, rotation) -> str:
    return f'<origin xyz="{_f(xyz)}" rpy="{_f(rpy_of(rotation))}"/>'


def skeleton_to_urdf(skeleton: AsfSkeleton, excluded_bones=REDUCED_EXCLUDED_BONES, name: str | None = None,
                     bone_radius: float = 0.025) -> str:
    unit = metres_per_unit(skeleton)
    parent_of = skeleton.parent_of()
    lines = ['<?xml version="1.0"?>',
             f'<!-- Generated by primctl model from-asf from {xml_comment(os.path.basename(skeleton.path))}. The root '
             'link is the floating base. -->',
             f'<robot name="{xml_attribute(name or os.path.splitext(os.path.basename(skeleton.path))[0])}">',
             '  <material name="bone"><color rgba="0.8 0.8 0.75 1"/></material>',
             f'  <link name="{ROOT}">',
             '    <inertial><mass value="10"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>'
             '</inertial>',
             f'    <visual><geometry><sphere radius="{2 * bone_radius:.4g}"/></geometry><material name="bone"/>'
             '</visual>',
             '  </link>']
    order = []  # bones parents first (depth first, without recursion: a deep chain is no problem)
    pending = list(reversed(skeleton.children.get(ROOT, [])))
    while pending:
        bone = pending.pop()
        if bone in order or bone == ROOT:  # read_asf refuses such hierarchies; a skeleton built by hand may not
            raise MocapFormatError(skeleton.path, None, f"the hierarchy reaches bone '{bone}' twice (a cycle or "
                                   "two parents)")
        order.append(bone)
        pending.extend(reversed(skeleton.children.get(bone, [])))
    for bone in order:
        b = skeleton.bones[bone]
        parent = parent_of[bone]
        xml_bone, xml_parent = xml_attribute(bone), xml_attribute(parent)  # (names in the URDF's attributes)
        C_p, C_b = axis_frame(skeleton, parent), axis_frame(skeleton, bone)
        offset = np.zeros(3) if parent == ROOT else C_p.T @ (skeleton.bones[parent].length * unit *
                                                              skeleton.bones[parent].direction)
        rest = C_p.T @ C_b
        dofs = kept_dofs(skeleton, bone, excluded_bones)
        previous = xml_parent
        for k, dof in enumerate(dofs):
            child_link = xml_bone if k == len(dofs) - 1 else f"{xml_bone}_{dof}_link"
            if child_link != xml_bone:
                lines.append(f'  <link name="{child_link}"/>')
            limit_index = b.dofs.index(dof)
            low, high = b.limits[limit_index] if b.limits else (-180.0, 180.0)  # degrees
            low, high = WIDENED_LIMITS.get((bone, dof), (low, high))
            # A range of the whole turn holds the angle nowhere: the joint is continuous. As a revolute joint at
            # (-180, 180) an IK that reached 180 was held there, the same rotation just past it out of its reach
            # (CMU's skeleton of 135 with free humeri: a right arm held at ry = rx = 180, 25 mm off for seconds).
            whole_turn = high - low >= 360.0
            low, high = (np.deg2rad(v) if np.isfinite(v) else (-np.pi if v < 0 else np.pi) for v in (low, high))
            axis = {"rx": "1 0 0", "ry": "0 1 0", "rz": "0 0 1"}[dof]
            origin = urdf_origin(offset, rest) if k == 0 else urdf_origin(np.zeros(3), np.eye(3))
            limit = ('    <limit effort="100" velocity="20"/>' if whole_turn else
                     f'    <limit lower="{low:.12g}" upper="{high:.12g}" effort="100" velocity="20"/>')
            lines += [f'  <joint name="{xml_bone}_{dof}" type="{"continuous" if whole_turn else "revolute"}">',
                      f'    <parent link="{previous}"/>', f'    <child link="{child_link}"/>', f'    {origin}',
                      f'    <axis xyz="{axis}"/>', limit, '  </joint>']
            previous = child_link
        if not dofs:
            lines += [f'  <joint name="{xml_bone}_fixed" type="fixed">', f'    <parent link="{xml_parent}"/>',
                      f'    <child link="{xml_bone}"/>', f'    {urdf_origin(offset, rest)}', '  </joint>']
        # The bone itself, drawn from its start to its tip, in its own axes.
        tip = C_b.T @ (b.length * unit * b.direction)
        length = float(np.linalg.norm(tip))
        visual = ""
        if length > 1e-6:
            visual = (f'    <visual>{urdf_origin(tip / 2, rotation_taking_z_to(tip))}<geometry><cylinder '
                      f'radius="{bone_radius:.4g}" length="{length:.6g}"/></geometry><material name="bone"/>'
                      '</visual>\n')
        lines += [f'  <link name="{xml_bone}">',
                  '    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
                  '</inertial>',
                  visual.rstrip("\n") if visual else "", '  </link>']
        if not skeleton.children.get(bone):
            lines += [f'  <link name="{xml_bone}_end"/>', f'  <joint name="{xml_bone}_end_fixed" type="fixed">',
                      f'    <parent link="{xml_bone}"/>', f'    <child link="{xml_bone}_end"/>',
                      f'    {urdf_origin(tip, np.eye(3))}', '  </joint>']
    lines.append('</robot>')
    return "\n".join(line for line in lines if line) + "\n"


def fixed_bones(skeleton: AsfSkeleton, excluded_bones=REDUCED_EXCLUDED_BONES) -> list[str]:
    """The bones of `excluded_bones` the skeleton has, which its model keeps fixed: one without fingers, thumbs or
    toes (Vicon's and other exporters' skeletons often have none) has nothing of them to leave out."""
    return [bone for bone in excluded_bones if bone in skeleton.bones]


def count_dofs(skeleton: AsfSkeleton, excluded_bones=REDUCED_EXCLUDED_BONES) -> int:
    """Revolute joints of the model (the floating base adds 6)."""
    return sum(len(kept_dofs(skeleton, bone, excluded_bones)) for bone in skeleton.bones)
