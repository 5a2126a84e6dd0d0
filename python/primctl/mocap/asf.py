"""Acclaim ASF skeleton files (as used by the CMU motion capture database).

An ASF gives, per bone, its direction and length (in the file's length unit, scaled by `:units length`), its
local axis orientation, the degrees of freedom in the order the AMC lists them, and joint limits; the
`:hierarchy` section gives the tree. Angles are degrees unless `:units angle rad` (deg/degree/degrees,
rad/radian/radians in any case; another unit is refused); a skeleton's own angles (axes, the root's orientation,
the limits of rotations) are kept in degrees. A bone's dof line is also the order its rotation applies its angles
in, the root's order line the root's, and the letters of an axis line (`axis 0 0 20 XYZ`) the order of its angles,
which are those of x, y and z (kinematics/asf_urdf.py). '#' starts a comment to the end of the line, commas and
parentheses are white space (the Acclaim definition): limits are '(low high)' pairs, on one line or several.
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from primctl.mocap.errors import MocapFormatError, warn_input
from primctl.printable import shown
from primctl.mocap.textfile import checked_name, is_number, read_lines

ROOT = "root"
# A bone's dof tokens (Acclaim: rotations, translations, and `l`, a change of length along its direction) and the
# root's order tokens; each at most once, in the order the AMC lists the values.
BONE_DOFS = ("rx", "ry", "rz", "tx", "ty", "tz", "l")
ROOT_CHANNELS = ("tx", "ty", "tz", "rx", "ry", "rz")
AXIS_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
# `:units angle <unit>`: True for degrees.
_ANGLE_UNITS = {"deg": True, "degree": True, "degrees": True, "rad": False, "radian": False, "radians": False}


@dataclasses.dataclass
class AsfBone:
    name: str
    direction: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    length: float = 0.0
    axis: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))  # degrees (about x, y, z)
    axis_order: str = "XYZ"
    dofs: list[str] = dataclasses.field(default_factory=list)  # e.g. ["rx", "ry", "rz"]
    limits: list[tuple[float, float]] = dataclasses.field(default_factory=list)  # of the dofs; angles in degrees


@dataclasses.dataclass
class AsfSkeleton:
    path: str
    name: str
    length_scale: float          # `:units length`: file length units per ... (CMU: 0.45)
    angles_in_degrees: bool
    root_order: list[str]        # root channel order, e.g. ["tx", "ty", "tz", "rx", "ry", "rz"]
    root_axis_order: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    bones: dict[str, AsfBone]
    children: dict[str, list[str]]

    def dof_names(self, joint: str) -> list[str]:
        if joint == ROOT:
            return list(self.root_order)
        return list(self.bones[joint].dofs)

    def limits(self, joint: str) -> list[tuple[float, float]]:
        if joint == ROOT:
            return [(-np.inf, np.inf)] * len(self.root_order)
        return list(self.bones[joint].limits)

    def parent_of(self) -> dict[str, str]:
        return {child: parent for parent, kids in self.children.items() for child in kids}


def _floats(path, number, words, count, what):
    if len(words) != count:
        raise MocapFormatError(path, number, f"{what} needs {count} numbers, got {len(words)}")
    try:
        values = np.array([float(w) for w in words])
    except ValueError as error:
        raise MocapFormatError(path, number, f"{what}: not a number ({error})") from None
    if not np.isfinite(values).all():
        raise MocapFormatError(path, number, f"{what}: {' '.join(words)} is not finite")
    return values


def _parse_limits(path, number, text) -> list[tuple[float, float]]:
    """The limits of a line: '(low high)' pairs, one or more (parentheses are white space to Acclaim)."""
    inner = text.replace("(", " ").replace(")", " ").split()
    if not inner or len(inner) % 2:
        raise MocapFormatError(path, number, f"a limit is '(low high)', got '{shown(text.strip(), 60)}'")
    values = []
    for word in inner:
        lowered = word.lower()
        if lowered in ("-inf", "inf", "+inf"):
            values.append(float(lowered))
        else:
            try:
                values.append(float(word))
            except ValueError:
                raise MocapFormatError(path, number, f"limit value '{shown(word, 20)}' is not a number") from None
    pairs = list(zip(values[0::2], values[1::2]))
    for low, high in pairs:
        if np.isnan(low) or np.isnan(high) or low > high:
            raise MocapFormatError(path, number, f"a limit is '(low high)' with low <= high, got ({low:g} {high:g})")
    return pairs


def _tokens(path, number, words, allowed, what) -> list[str]:
    """A dof or order line's tokens (lower case): each one of `allowed`, none twice."""
    tokens = [checked_name(path, number, w, what).lower() for w in words]
    for token in tokens:
        if token not in allowed:
            raise MocapFormatError(path, number, f"{what} '{token}' is not one of {' '.join(allowed)}")
    twice = [t for t in dict.fromkeys(tokens) if tokens.count(t) > 1]
    if twice:
        raise MocapFormatError(path, number, f"{what} '{twice[0]}' is listed twice")
    return tokens


def _axis_order(path, number, word, what) -> str:
    order = word.upper()
    if order not in AXIS_ORDERS:
        raise MocapFormatError(path, number, f"{what} '{shown(word, 20)}' is not an order of the axes "
                                             f"({', '.join(AXIS_ORDERS)})")
    return order


# The extent of a person's skeleton at rest (metres: a child's to a tall adult's arm span, with room) is far
# inside this; beyond it the lengths are in another unit than `:units length` says.
SKELETON_SPAN_RANGE_M = (0.3, 5.0)
INCH = 0.0254  # metres: the Acclaim length unit as CMU's files have it, value / `:units length` inches


def _check_size(path, line, length_scale, bones, children) -> None:
    """A warning naming the `:units length` line where the skeleton at rest spans less or more than a person
    (SKELETON_SPAN_RANGE_M): a Vicon file in millimetres under `length 1.0` is a body 40 m tall to CMU's inches."""
    points, pending = [np.zeros(3)], [(ROOT, np.zeros(3))]
    while pending:
        bone, start = pending.pop()
        for kid in children.get(bone, []):
            end = start + bones[kid].length * bones[kid].direction * INCH / length_scale
            points.append(end)
            pending.append((kid, end))
    span = float(np.max(np.ptp(np.array(points), axis=0)))
    low, high = SKELETON_SPAN_RANGE_M
    if span == 0.0 or low <= span <= high:
        return
    shown_span = f"{1e3 * span:.0f} mm" if span < 1 else f"{span:.1f} m"
    warn_input(path, line, f"the skeleton spans {shown_span} at rest, its lengths read as `:units length "
                           f"{length_scale:g}` says (metres = value x 0.0254 / length, CMU's inches), a person's "
                           f"{low:g} to {high:g} m: its lengths are likely in another unit ('length 25.4' reads "
                           f"millimetres, '2.54' centimetres, '0.0254' metres)")


# A skeleton's own angles beyond a turn, read as radians, are degrees: an axis or a limit past 2 pi (and a hair).
_A_TURN = 2 * np.pi + 1e-6


def _check_angle_unit(path, line, root_orientation, bones) -> None:
    """A warning naming the `:units angle` line where a skeleton that says radians has axis angles or limits of
    rotations beyond a turn: CMU's degrees under `angle rad` made every axis of 20 degrees one of 20 radians and
    every limit in effect none."""
    angles = [("the root's orientation", list(root_orientation))]
    angles += [(f"bone {b.name}'s axis", list(b.axis)) for b in bones.values()]
    angles += [(f"bone {b.name}'s limits", [v for d, lim in zip(b.dofs, b.limits) if d.startswith("r") for v in lim])
               for b in bones.values()]
    beyond = [(what, values) for what, values in angles if any(np.isfinite(v) and abs(v) > _A_TURN for v in values)]
    if not beyond:
        return
    count = sum(1 for _, values in beyond for v in values if np.isfinite(v) and abs(v) > _A_TURN)
    what, values = beyond[0]
    warn_input(path, line, f"the skeleton says its angles are radians, but {count} of its axis angles and limits are "
                           f"beyond a turn ({what} {' '.join(f'{v:g}' for v in values)}): they look like degrees "
                           f"('angle deg')")


def _check_connected(path, bones, bone_lines, children) -> None:
    """Every bone below the root in :hierarchy: a bone it does not reach has no place in the body (its values
    would be read, then drawn nowhere)."""
    reached, pending = set(), [ROOT]
    while pending:
        for kid in children.get(pending.pop(), []):
            if kid not in reached:
                reached.add(kid)
                pending.append(kid)
    lost = [name for name in bones if name not in reached]
    if lost:
        why = ("the file has no :hierarchy section" if not children else
               f"{len(lost)} bone{'s are' if len(lost) > 1 else ' is'} not below the root in :hierarchy")
        raise MocapFormatError(path, bone_lines.get(lost[0]), f"bone '{lost[0]}' has no place in the skeleton: "
                                                              f"{why}" + (f" ({', '.join(lost[:5])}"
                                                                          f"{', ...' if len(lost) > 5 else ''})"
                                                                          if len(lost) > 1 else ""))


def _check_hierarchy(path, children: dict[str, list[str]]) -> None:
    """A tree below the root: no bone is its own ancestor (a cycle would send every walk of the skeleton round it
    for ever), every bone has one parent at most and the root none."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    for start in children:
        if state.get(start):
            continue
        path_nodes, stack = [start], [iter(children.get(start, []))]
        state[start] = 1
        while stack:
            kid = next(stack[-1], None)
            if kid is None:
                state[path_nodes.pop()] = 2
                stack.pop()
                continue
            if state.get(kid) == 1:
                cycle = path_nodes[path_nodes.index(kid):] + [kid]
                raise MocapFormatError(path, None, f":hierarchy has a cycle: {' -> '.join(cycle)}")
            if not state.get(kid):
                state[kid] = 1
                path_nodes.append(kid)
                stack.append(iter(children.get(kid, [])))
    parent: dict[str, str] = {}
    for above, kids in children.items():
        for kid in kids:
            if kid == ROOT:
                raise MocapFormatError(path, None, f":hierarchy makes the root a child of '{above}'")
            if kid in parent:
                raise MocapFormatError(path, None, f":hierarchy gives bone '{kid}' two parents ('{parent[kid]}' "
                                                   f"and '{above}')")
            parent[kid] = above


def read_asf(path: str | os.PathLike) -> AsfSkeleton:
    path = os.fspath(path)
    lines = read_lines(path)
    section = None
    name = os.path.splitext(os.path.basename(path))[0]
    length_scale, length_line = 1.0, None
    degrees, angle_line = True, None
    root_order: list[str] = []
    root_axis_order = "XYZ"
    root_position = np.zeros(3)
    root_orientation = np.zeros(3)
    bones: dict[str, AsfBone] = {}
    children: dict[str, list[str]] = {}
    bone: AsfBone | None = None
    bone_line, bone_lines = 0, {}  # (the line of each bone's begin)
    in_limits = False
    for number, line in enumerate(lines, start=1):
        # '#' comments to the end of the line; commas are white space (the Acclaim definition)
        stripped = line.split("#", 1)[0].strip()
        if not stripped:
            continue
        if section != "documentation" or stripped.startswith(":"):
            stripped = " ".join(stripped.replace(",", " ").split())
        if stripped.startswith(":"):
            words = stripped.split()
            section = words[0][1:]
            if section == "name" and len(words) > 1:
                name = shown(words[1])
            continue
        words = stripped.split()
        key = words[0].lower()
        if section == "units":
            if key == "length" and len(words) == 2:
                length_line = number
                length_scale = float(_floats(path, number, words[1:], 1, "length unit")[0])
                if not length_scale > 0:
                    raise MocapFormatError(path, number, f"the length unit must be positive, got {words[1]}")
            elif key == "angle":
                unit = words[1].lower() if len(words) == 2 else None
                if unit not in _ANGLE_UNITS:
                    raise MocapFormatError(path, number, f"'{shown(stripped, 60)}': the angle unit is 'angle deg' "
                                                         f"or 'angle rad' (degree(s), radian(s))")
                degrees, angle_line = _ANGLE_UNITS[unit], number
        elif section == "root":
            if key == "order":
                root_order = _tokens(path, number, words[1:], ROOT_CHANNELS, "root order channel")
            elif key == "axis":
                if len(words) != 2:
                    raise MocapFormatError(path, number, f"the root's axis line is 'axis <order>' (XYZ), got "
                                                         f"'{shown(stripped, 60)}'")
                root_axis_order = _axis_order(path, number, words[1], "the root's axis order")
            elif key == "position":
                root_position = _floats(path, number, words[1:], 3, "root position")
            elif key == "orientation":
                root_orientation = _floats(path, number, words[1:], 3, "root orientation")
        elif section == "bonedata":
            if key == "begin":
                bone, bone_line = AsfBone(name=""), number
                in_limits = False
                continue
            if bone is None:
                raise MocapFormatError(path, number, f"'{stripped}' outside a begin/end bone block")
            if key == "end":
                if not bone.name:
                    raise MocapFormatError(path, number, "bone without a name")
                if bone.limits and len(bone.limits) != len(bone.dofs):
                    raise MocapFormatError(path, number, f"bone {bone.name}: {len(bone.dofs)} dofs but "
                                           f"{len(bone.limits)} limits")
                if bone.name in bones:
                    raise MocapFormatError(path, bone_line, f"bone '{bone.name}' is defined twice (lines "
                                                            f"{bone_lines[bone.name]} and {bone_line})")
                bones[bone.name], bone_lines[bone.name] = bone, bone_line
                bone = None
                in_limits = False
            elif key == "name":
                if len(words) != 2:
                    raise MocapFormatError(path, number, f"a bone's name line is 'name <bone>', got '{stripped}'")
                bone.name = checked_name(path, number, words[1], "bone name")
            elif key == "direction":
                bone.direction = _floats(path, number, words[1:], 3, "direction")
            elif key == "length":
                bone.length = float(_floats(path, number, words[1:], 1, "length")[0])
                if bone.length < 0:
                    raise MocapFormatError(path, number, f"bone length must be >= 0, got {words[1]}")
            elif key == "axis":
                if len(words) > 5:
                    raise MocapFormatError(path, number, f"an axis line is 'axis <x> <y> <z> <order>', got "
                                                         f"'{shown(stripped, 60)}'")
                bone.axis = _floats(path, number, words[1:4], 3, "axis")
                if len(words) == 5:
                    bone.axis_order = _axis_order(path, number, words[4], f"bone {bone.name or '?'}: axis order")
            elif key == "dof":
                bone.dofs = _tokens(path, number, words[1:], BONE_DOFS, f"bone {bone.name or '?'}: dof")
            elif key == "limits":
                in_limits = True
                bone.limits += _parse_limits(path, number, stripped[len("limits"):])
            elif in_limits and (stripped.startswith("(") or is_number(words[0])):
                bone.limits += _parse_limits(path, number, stripped)
            elif key in ("id", "bodymass", "cofmass"):
                pass
            else:
                raise MocapFormatError(path, number, f"unknown bone field '{words[0]}'")
        elif section == "hierarchy":
            if key in ("begin", "end"):
                continue
            parent, kids = words[0], words[1:]
            for joint in [parent] + kids:
                if joint != ROOT and joint not in bones:
                    raise MocapFormatError(path, number, f"hierarchy names unknown bone '{joint}'")
            children.setdefault(parent, []).extend(kids)
    if not bones:
        raise MocapFormatError(path, None, "no :bonedata bones found (is this an ASF file?)")
    if not root_order:
        raise MocapFormatError(path, None, "no ':root order' line")
    _check_hierarchy(path, children)
    _check_connected(path, bones, bone_lines, children)
    _check_size(path, length_line, length_scale, bones, children)
    if not degrees:  # the skeleton's own angles (axes, orientation, limits) in degrees, as AsfBone keeps them
        _check_angle_unit(path, angle_line, root_orientation, bones)
        root_orientation = np.rad2deg(root_orientation)
        for b in bones.values():
            b.axis = np.rad2deg(b.axis)
            b.limits = [(float(np.rad2deg(low)), float(np.rad2deg(high))) if dof.startswith("r") else (low, high)
                        for dof, (low, high) in zip(b.dofs, b.limits)]
    return AsfSkeleton(path=path, name=name, length_scale=length_scale, angles_in_degrees=degrees,
                       root_order=root_order, root_axis_order=root_axis_order, root_position=root_position,
                       root_orientation=root_orientation, bones=bones, children=children)
