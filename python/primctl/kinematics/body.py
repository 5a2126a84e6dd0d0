"""A body model in Python: the C++ BodyModel with its marker set, and joint-angle recordings as its
configurations (AMC channels -> URDF joints, degrees -> radians, the root as the floating base)."""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from primctl import _core
from primctl.kinematics.asf_urdf import (REDUCED_EXCLUDED_BONES, axis_frame, metres_per_unit, motion_rotation,
                                         rotation_order, skeleton_to_urdf)
from primctl.kinematics.bvh_urdf import ROTATIONS, hierarchy_to_urdf, joint_rotation, length_unit, upright
from primctl.kinematics.markerset import DEFAULT_MARKER_SET, MarkerSetError, default_marker_set, read_marker_set
from primctl.kinematics.rotations import euler_angles_by_axis, rotation_angle_deg
from primctl.kinematics.urdf_text import read_urdf_text
from primctl.mocap import Motion
from primctl.mocap.errors import MocapFormatError, warn_input
from primctl.mocap.asf import ROOT, AsfSkeleton
from primctl.outputs import same_file
from primctl.printable import shown

MODELS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "models")


class BodyModelError(ValueError):
    """A body model file (URDF) that cannot be read or that the core refuses: an input error, with the file."""


@dataclasses.dataclass
class Body:
    model: _core.BodyModel
    source: str
    urdf: str = ""  # the model's URDF text (its visuals are what the skeleton view draws)
    marker_set: str = ""  # what its markers are: a preset's name (MARKER_SET_FILES) or a marker set file
    hierarchy: object | None = None  # the BVH skeleton it is made of (mocap.bvh.BvhHierarchy), or None
    skeleton: AsfSkeleton | None = None  # the ASF skeleton it is made of (body_from_skeleton), or None

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.joint_names)

    @property
    def marker_names(self) -> list[str]:
        return [m.name for m in self.model.markers]


# The marker sets (primctl.kinematics.markerset.MARKER_SETS) as shipped for the model of subject 86, generated
# from its ASF.
MARKER_SET_FILES = {"standard34": "cmu86_markers.toml", "cmu41": "cmu86_cmu41.toml",
                    "plug-in-gait": "cmu86_plug-in-gait.toml", "plug-in-gait-sacr": "cmu86_plug-in-gait-sacr.toml",
                    "plug-in-gait-lower": "cmu86_plug-in-gait-lower.toml",
                    "plug-in-gait-lower-sacr": "cmu86_plug-in-gait-lower-sacr.toml", "body25": "cmu86_body25.toml"}


def marker_set_shown(path: str) -> str:
    """A marker set's file as reports and messages name it: a shipped one by its file name, any other (a calibrated
    subject's markers.toml, one's own) by its path."""
    path = os.fspath(path)
    return os.path.basename(path) if os.path.dirname(os.path.abspath(path)) == os.path.abspath(MODELS) else path


def marker_set_path(name_or_path: str) -> str:
    """A shipped marker set's file by its name (MARKER_SET_FILES), or the path given."""
    shipped = MARKER_SET_FILES.get(name_or_path)
    return os.path.join(MODELS, shipped) if shipped else os.fspath(name_or_path)


def load_body(urdf_path, marker_set=None) -> Body:
    """The model of a URDF with a marker set: a shipped one's name (MARKER_SET_FILES) or a TOML file."""
    urdf = read_urdf_text(urdf_path, BodyModelError)
    text = urdf.lstrip("\ufeff \t\r\n")
    if text and not text.startswith("<"):  # (urdfdom calls any text that is not XML "document empty")
        raise BodyModelError(f"{shown(urdf_path)}: not a URDF: not XML (it begins {shown(text[:20])!r}; a URDF is "
                             f"an XML <robot> of links and joints)")
    try:
        model = _core.BodyModel.from_urdf(urdf, os.fspath(urdf_path))
        model.couple_spine()
    except _core.CoreError as error:
        raise BodyModelError(str(error)) from None
    if marker_set is not None:
        path = marker_set_path(marker_set)
        try:
            model.set_markers(read_marker_set(path))
        except _core.CoreError as error:  # a marker on a link the model does not have, say
            raise MarkerSetError(f"{shown(path)}: {error} (on the model {shown(urdf_path)})") from None
        if marker_set in MARKER_SET_FILES and not same_file(urdf_path, os.path.join(MODELS, "cmu86.urdf")):
            _say_other_link_frames(model, marker_set, urdf_path)
    return Body(model=model, source=os.fspath(urdf_path), urdf=urdf,
                marker_set="" if marker_set is None else os.fspath(marker_set))


# A link of another model turned this far (degrees) at rest from the shipped model's holds a shipped set's offsets
# elsewhere than they belong: another CMU skeleton's links have the same axes (0), a BVH file's the world's (20-90).
OTHER_FRAME_DEG = 5.0


def _say_other_link_frames(model, marker_set: str, urdf_path) -> None:
    """A warning naming the model when the links a shipped set's markers are on are turned at rest from the shipped
    model's (the frames its offsets are in): a BVH file's model, whose links have the world's axes."""
    shipped = default_body(marker_set).model
    rest = [_core.forward_kinematics(m, np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, len(m.joint_names))))[0][0]
            for m in (shipped, model)]
    links = [list(m.link_names) for m in (shipped, model)]
    turned = {}
    for link in dict.fromkeys(m.link for m in model.markers):
        if link in links[0]:
            angle = float(rotation_angle_deg(*(r[names.index(link), :3, :3] for r, names in zip(rest, links))))
            if angle > OTHER_FRAME_DEG:
                turned[link] = angle
    if turned:
        worst = max(turned, key=turned.get)
        warn_input(urdf_path, None, f"the {marker_set} set's offsets are in the shipped model's link frames, and "
                                    f"{len(turned)} of the links it is on are turned from them here (up to "
                                    f"{turned[worst]:.0f} degrees: {worst}): its markers sit where they do not "
                                    f"belong on this model; give a set made for it (model from-asf SKELETON "
                                    f"--markers FILE.toml --marker-set {marker_set}, or one's own TOML)")


def body_from_skeleton(skeleton: AsfSkeleton, excluded_bones=REDUCED_EXCLUDED_BONES, markers=None) -> Body:
    urdf = skeleton_to_urdf(skeleton, excluded_bones)
    model = _core.BodyModel.from_urdf(urdf, skeleton.path)
    model.couple_spine()
    model.set_markers(markers if markers is not None else default_marker_set(skeleton))
    return Body(model=model, source=skeleton.path, urdf=urdf, skeleton=skeleton)


def body_from_bvh(hierarchy) -> Body:
    """The body model of a BVH file's skeleton (bvh_urdf.hierarchy_to_urdf), without markers."""
    urdf = hierarchy_to_urdf(hierarchy)
    try:
        model = _core.BodyModel.from_urdf(urdf, hierarchy.path)
    except _core.CoreError as error:
        raise BodyModelError(f"{shown(hierarchy.path)}: its skeleton as a body model: {error}") from None
    return Body(model=model, source=hierarchy.path, urdf=urdf, hierarchy=hierarchy)


def bvh_configurations(names, angles: np.ndarray, body: Body, translation: np.ndarray | None = None
                       ) -> Configurations:
    """Configurations of a BVH skeleton's body (body_from_bvh) from channels `<joint>.<dof>`, rotations in
    radians (n, channels): the ROOT's rotation channels in the file's order turn the base; translation (n, 3)
    metres places it (none: at the ROOT's OFFSET), in the file's axes (a Z-up file's turned upright, as its
    rotation). Joints the channels do not name stay at 0."""
    hierarchy = body.hierarchy
    column = {name: k for k, name in enumerate(names)}
    angles = np.atleast_2d(np.asarray(angles, dtype=float))
    n = len(angles)
    joints = np.zeros((n, len(body.joint_names)))
    for j, joint in enumerate(body.joint_names):
        k = column.get(".".join(joint.rsplit("_", 1)))
        if k is not None:
            joints[:, j] = angles[:, k]
    root = hierarchy.root
    dofs = [d for d in root.channels if d in ROTATIONS]
    root_angles_ = np.stack([angles[:, column[f"{root.name}.{d}"]] if f"{root.name}.{d}" in column
                             else np.zeros(n) for d in dofs], axis=1) if dofs else np.zeros((n, 0))
    if translation is None:
        translation = np.repeat((root.offset * length_unit(hierarchy)[1])[None], n, axis=0)
    turn = upright(hierarchy)  # (a Z-up file's poses stood up in the model's Y-up frame)
    return Configurations(np.asarray(translation, dtype=float) @ turn.T, turn @ joint_rotation(dofs, root_angles_),
                          joints)


def bvh_motion_configurations(motion: Motion, body: Body) -> Configurations:
    """The configurations of every frame of a BVH recording on its own skeleton's body: angles in degrees, the
    ROOT's position channels (the file's unit) placing it (its OFFSET where it has none)."""
    root = body.hierarchy.root
    column = {name: k for k, name in enumerate(motion.channel_names)}
    unit = length_unit(body.hierarchy)[1]
    _say_moved_joints(motion, body.hierarchy, column, unit)
    place = [motion.frames[:, column[f"{root.name}.{a}"]] * unit if f"{root.name}.{a}" in column
             else np.full(len(motion), root.offset[k] * unit) for k, a in enumerate(("tx", "ty", "tz"))]
    return bvh_configurations(motion.channel_names, np.deg2rad(motion.frames), body, np.stack(place, axis=1))


# A joint's position channels this far (metres) from its OFFSET move it: rounding in an exporter's digits does not.
MOVED_JOINT = 0.005


def _say_moved_joints(motion: Motion, hierarchy, column: dict[str, int], unit: float) -> None:
    """A warning naming the joints below the ROOT whose position channels move them off their OFFSETs (the body
    model keeps the OFFSETs: its joints turn, they do not slide); channels equal to the OFFSET (LAFAN1's six
    channels on every joint) are the same skeleton."""
    moved = []
    for joint in hierarchy.joints[1:]:
        axes = [(k, column[f"{joint.name}.t{a}"]) for k, a in enumerate("xyz") if f"{joint.name}.t{a}" in column]
        if not axes:
            continue
        away = np.stack([motion.frames[:, c] - joint.offset[k] for k, c in axes], axis=1) * unit
        distance = float(np.nanmax(np.linalg.norm(away, axis=1), initial=0.0))
        if distance > MOVED_JOINT:
            moved.append((joint.name, distance))
    if moved:
        named = ", ".join(name for name, _ in moved[:5]) + (f" and {len(moved) - 5} more" if len(moved) > 5 else "")
        one = len(moved) == 1
        warn_input(motion.path, None, f"the position channels of {named} move {'it' if one else 'them'} up to "
                                      f"{max(d for _, d in moved):.2f} m from {'its' if one else 'their'} OFFSET: "
                                      f"the skeleton keeps its OFFSETs (its joints turn, they do not slide)")


def default_body(marker_set: str = DEFAULT_MARKER_SET) -> Body:
    """The shipped model of CMU subject 86 (reduced, 48 joints + floating base) with a shipped marker set (by
    default its own 34 markers)."""
    return load_body(os.path.join(MODELS, "cmu86.urdf"), marker_set)


@dataclasses.dataclass
class Configurations:
    base_positions: np.ndarray  # (n, 3) metres
    base_rotations: np.ndarray  # (n, 3, 3)
    joints: np.ndarray          # (n, J) radians


def motion_configurations(motion: Motion, body: Body, skeleton: AsfSkeleton) -> Configurations:
    """The model configurations of every frame of a joint-angle recording. Channels are matched by name
    (`<bone>.<dof>` to joint `<bone>_<dof>`); for an AMC without its own skeleton the given skeleton's DoF names
    are used in AMC order. Joints the model has but the recording does not stay at 0."""
    names = list(motion.channel_names)
    if motion.skeleton is None:
        names = []
        for joint, width in zip(motion.joints, motion.joint_widths):
            line = motion.joint_lines.get(joint)
            if joint != ROOT and joint not in skeleton.bones:
                raise MocapFormatError(motion.path, line, f"joint '{joint}' is not a bone of {skeleton.path}, the "
                                                          f"skeleton a recording without its own ASF is read with: "
                                                          f"give its ASF (--asf, or beside it with its name)")
            dofs = skeleton.dof_names(joint)
            if len(dofs) != width:
                raise MocapFormatError(motion.path, line, f"joint '{joint}' has {width} values, {skeleton.path} "
                                                          f"gives it {len(dofs)} dofs")
            names += [f"{joint}.{d}" for d in dofs]
    column = {name: k for k, name in enumerate(names)}
    _say_sliding_bones(motion, names, skeleton)
    # Motion.frames are degrees once the reader knew the unit (from the file's header or its own skeleton); a
    # motion read without either is in the given skeleton's unit.
    known = motion.skeleton is not None or motion.file_radians is not None
    angles = np.deg2rad(motion.frames) if known or skeleton.angles_in_degrees else motion.frames.copy()
    n = len(motion)
    translation = np.stack([motion.frames[:, column[f"root.{a}"]] if f"root.{a}" in column else np.zeros(n)
                            for a in ("tx", "ty", "tz")], axis=1) * metres_per_unit(skeleton)
    return channel_configurations(names, _in_body_order(angles, names, body, skeleton), body, skeleton, translation)


def _in_body_order(angles: np.ndarray, names: list[str], body: Body, skeleton: AsfSkeleton) -> np.ndarray:
    """The angles (n, channels; radians) with each bone of three rotations that the body's chain turns in another
    order than the skeleton states (a body made of another skeleton, the shipped CMU model for a recording of
    `dof rz ry rx`) re-expressed as the body's angles of the same rotation."""
    column = {name: k for k, name in enumerate(names)}
    joints = list(body.joint_names)
    out = angles
    for bone in skeleton.bones:
        order = rotation_order(skeleton, bone)
        chain = [j.rsplit("_", 1)[1] for j in joints if j.rsplit("_", 1)[0] == bone]
        own = [k for k in (column.get(f"{bone}.r{a}") for a in "xyz") if k is not None]
        if len(own) != 3 or sorted(chain) != ["rx", "ry", "rz"]:
            continue
        turned = "".join(d[1].upper() for d in reversed(chain))  # (the order the body's chain applies them)
        if turned == order:
            continue
        if out is angles:
            out = angles.copy()
        for row in range(len(out)):
            if np.isfinite(out[row, own]).all():
                rotation = motion_rotation(skeleton, bone, out[row, own])
                out[row, own] = euler_angles_by_axis(rotation, turned)
    return out


def _say_sliding_bones(motion: Motion, names: list[str], skeleton: AsfSkeleton) -> None:
    """A warning naming the bones whose translation dofs (tx, ty, tz, or l, a change of length) move them more than
    MOVED_JOINT: the body model keeps the skeleton's bones as the ASF draws them (they turn, they do not slide or
    stretch)."""
    moved: dict[str, float] = {}
    unit = metres_per_unit(skeleton)
    for k, name in enumerate(names):
        bone, _, dof = name.rpartition(".")
        if bone != ROOT and (dof in ("tx", "ty", "tz", "l")):
            distance = float(np.nanmax(np.abs(motion.frames[:, k]), initial=0.0)) * unit
            if distance > MOVED_JOINT:
                moved[bone] = max(moved.get(bone, 0.0), distance)
    if moved:
        named = ", ".join(list(moved)[:5]) + (f" and {len(moved) - 5} more" if len(moved) > 5 else "")
        one = len(moved) == 1
        warn_input(motion.path, None, f"the translation channels (tx ty tz or l) of {named} move "
                                      f"{'it' if one else 'them'} up to {max(moved.values()):.3f} m: the body keeps "
                                      f"the skeleton's bones as {os.path.basename(skeleton.path)} draws them (they "
                                      f"turn, they do not slide or stretch)")


def channel_configurations(names, angles: np.ndarray, body: Body, skeleton: AsfSkeleton,
                           translation: np.ndarray | None = None) -> Configurations:
    """Configurations from joint channels `<bone>.<dof>` with rotations in radians (n, channels); the root's
    translation (n, 3) in metres from the skeleton's root position, or none (the root stays there)."""
    column = {name: k for k, name in enumerate(names)}
    angles = np.atleast_2d(angles)
    n = len(angles)
    joints = np.zeros((n, len(body.joint_names)))
    for j, joint in enumerate(body.joint_names):
        bone, dof = joint.rsplit("_", 1)
        k = column.get(f"{bone}.{dof}")
        if k is not None:
            joints[:, j] = angles[:, k]
    unit = metres_per_unit(skeleton)
    if translation is None:
        translation = np.zeros((n, 3))
    root = np.stack([angles[:, column[f"root.{a}"]] if f"root.{a}" in column else np.zeros(n)
                     for a in ("rx", "ry", "rz")], axis=1)
    rotations = root_rotations(root, skeleton)
    return Configurations(base_positions=translation + skeleton.root_position * unit, base_rotations=rotations,
                          joints=joints)


def root_rotations(angles: np.ndarray, skeleton: AsfSkeleton) -> np.ndarray:
    """The root's world rotations (n, 3, 3) from its channels rx, ry, rz (n, 3; radians): the skeleton's root axis
    frame times the rotation in the order of its root's `order` line (CMU's RX RY RZ: Rz Ry Rx)."""
    C = axis_frame(skeleton, ROOT)
    return np.stack([C @ motion_rotation(skeleton, ROOT, a) for a in np.atleast_2d(angles)])


def root_angles(rotations: np.ndarray, skeleton: AsfSkeleton, near) -> np.ndarray:
    """The root's channels rx, ry, rz (n, 3; radians) of world rotations (n, 3, 3), as root_rotations reads them:
    of the two Euler solutions of each, the one nearest the frame before (the first: `near`, 3 angles), each angle
    unwrapped onto it (a turn of 360 degrees between frames would be a spin to an interpolation)."""
    C = axis_frame(skeleton, ROOT)
    order = rotation_order(skeleton, ROOT)
    middle = "XYZ".index(order[1])  # (the second axis of the order: its angle is the one of the two solutions)
    out = np.empty((len(rotations), 3))
    previous = np.asarray(near, dtype=float)
    for k, rotation in enumerate(rotations):
        angles = euler_angles_by_axis(C.T @ rotation, order)
        other = angles + np.pi
        other[middle] = np.pi - angles[middle]
        options = [angles, other]
        options = [previous + (o - previous + np.pi) % (2 * np.pi) - np.pi for o in options]
        previous = min(options, key=lambda o: float(np.abs(o - previous).sum()))
        out[k] = previous
    return out


def forward(body: Body, configurations: Configurations) -> tuple[np.ndarray, np.ndarray]:
    """(link frames (n, links, 4, 4), markers (n, M, 3))."""
    return _core.forward_kinematics(body.model, configurations.base_positions, configurations.base_rotations,
                                    configurations.joints)
