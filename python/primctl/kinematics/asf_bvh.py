"""Acclaim skeletons and their motions (ASF/AMC) as BVH, for the tools that read BVH (Blender, MotionBuilder):
the same poses in BVH's convention, where every joint's frame is the world's at rest.

Bone b of the ASF turns by R_b about its own axes C_b (docs/kinematics.md, "Model"; in the order its dof line
lists them): in the world's axes at rest that is C_b R_b C_b^-1, which the BVH joint b carries as Zrotation
Yrotation Xrotation (R = Rz Ry Rx). Joint b sits where its parent bone ends (its OFFSET the parent's vector,
l_p d_p; the root's children at the root); leaf bones get an End Site at their tip. The ROOT is `root`, placed by
its position channels at the root's translation. Lengths in centimetres.
"""

from __future__ import annotations

import numpy as np

from primctl.kinematics.asf_urdf import axis_frame, metres_per_unit, motion_rotation
from primctl.kinematics.rotations import rpy_of
from primctl.mocap.asf import ROOT, AsfSkeleton
from primctl.mocap.bvh import BvhHierarchy, BvhJoint

WRITTEN_ORDER = ["rz", "ry", "rx"]  # the order each bone's BVH channels are written in: R = Rz Ry Rx


def dof_named(name: str, skeleton: AsfSkeleton) -> str:
    """`<bone>.<k>` (an AMC read without its skeleton numbers its channels) as the k-th degree of freedom of the
    bone in `skeleton`, as motion_configurations reads it; any other name as it is."""
    bone, _, dof = name.rpartition(".")
    if not dof.isdigit():
        return name
    try:
        dofs = skeleton.dof_names(bone)
    except (KeyError, ValueError):
        dofs = []
    return f"{bone}.{dofs[int(dof)]}" if int(dof) < len(dofs) else name


def asf_hierarchy(skeleton: AsfSkeleton) -> BvhHierarchy:
    """The ASF's bones as a BVH hierarchy (parents first, depth first), every bone with three rotation channels."""
    cm = 100 * metres_per_unit(skeleton)
    parent_of = skeleton.parent_of()
    joints = [BvhJoint(ROOT, None, skeleton.root_position * cm, ["tx", "ty", "tz"] + WRITTEN_ORDER)]
    pending = list(reversed(skeleton.children.get(ROOT, [])))
    while pending:
        bone = pending.pop()
        parent = parent_of[bone]
        offset = (np.zeros(3) if parent == ROOT else
                  skeleton.bones[parent].length * skeleton.bones[parent].direction * cm)
        kids = skeleton.children.get(bone, [])
        ends = [] if kids else [skeleton.bones[bone].length * skeleton.bones[bone].direction * cm]
        joints.append(BvhJoint(bone, parent, offset, list(WRITTEN_ORDER), ends))
        pending.extend(reversed(kids))
    return BvhHierarchy(skeleton.path, joints)


def asf_motion_as_bvh(skeleton: AsfSkeleton, hierarchy: BvhHierarchy, channel_names, frames_deg: np.ndarray
                      ) -> tuple[list[str], np.ndarray]:
    """(the BVH channels, their values (n, channels)) of an AMC-named motion (`<bone>.<dof>` degrees, or
    `<bone>.<k>` numbered, dof_named; root.t* in the skeleton's length unit), for asf_hierarchy(skeleton): each
    bone's rotation in the world's axes at rest, the root's translation in centimetres. Channels the motion lacks
    are 0."""
    column = {dof_named(name, skeleton): k for k, name in enumerate(channel_names)}
    frames = np.atleast_2d(np.asarray(frames_deg, dtype=float))
    cm = 100 * metres_per_unit(skeleton)

    def channel(name):
        return frames[:, column[name]] if name in column else np.zeros(len(frames))

    names, values = [], []
    for joint in hierarchy.joints:
        if joint.parent is None:
            for axis in "xyz":
                names.append(f"{ROOT}.t{axis}")
                values.append(channel(f"{ROOT}.t{axis}") * cm + joint.offset["xyz".index(axis)])
        C = axis_frame(skeleton, joint.name)
        angles = np.deg2rad(np.stack([channel(f"{joint.name}.r{axis}") for axis in "xyz"], axis=1))
        # (roll, pitch, yaw)
        turned = np.array([rpy_of(C @ motion_rotation(skeleton, joint.name, a) @ C.T) for a in angles])
        # (unwrapped in time, as read_bvh reads rotations: a turn through half a turn stays continuous)
        turned = np.unwrap(turned, axis=0) if len(turned) > 1 else turned
        for dof, k in zip(WRITTEN_ORDER, (2, 1, 0)):
            names.append(f"{joint.name}.{dof}")
            values.append(np.rad2deg(turned[:, k]))
    return names, np.stack(values, axis=1)
