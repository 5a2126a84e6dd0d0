"""BVH joint-angle files as Motions: channels `<joint>.<rx|ry|rz|tx|ty|tz>` in file order, degrees (rotations
unwrapped in time: continuous through half a turn), the frame rate from `Frame Time`. The first joint is the root
(`Motion.root_joint`). The hierarchy (each joint's parent, OFFSET and channels, and the End Sites) comes with it
(`Motion.hierarchy`, a BvhHierarchy): the skeleton the angles turn, which primctl.kinematics.bvh_urdf makes a
body model of. A file written Z up is read as the Y-up file it stands for (skeleton and channels turned)."""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np

from primctl.mocap.amc import Motion
from primctl.mocap.errors import MocapFormatError, check_frame_rate, frames_array, warn_input
from primctl.mocap.textfile import checked_name, read_lines
from primctl.outputs import atomic_output
from primctl.printable import shown

_CHANNEL = {"xrotation": "rx", "yrotation": "ry", "zrotation": "rz",
            "xposition": "tx", "yposition": "ty", "zposition": "tz"}


@dataclasses.dataclass
class BvhJoint:
    name: str
    parent: str | None       # None for the ROOT
    offset: np.ndarray       # (3,) where it sits in its parent's frame, in the file's length unit
    channels: list[str]      # its channels' dofs in file order (rz, rx, ry, tx, ...); [] without CHANNELS
    ends: list[np.ndarray] = dataclasses.field(default_factory=list)  # its End Sites' offsets


@dataclasses.dataclass
class BvhHierarchy:
    """A BVH file's skeleton: joints parents first (file order). Every joint's frame is the world's at rest (BVH
    has no bone axes): a joint's rotation channels turn it about its parent's axes in the order they are listed
    (R = R_1 R_2 R_3), and it sits at its OFFSET from its parent (position channels, on the ROOT, place it)."""

    path: str
    joints: list[BvhJoint]
    stood_up_from: str | None = None  # "z": the file was written Z up and is read turned into Y up (read_bvh)

    @property
    def root(self) -> BvhJoint:
        return self.joints[0]

    def children(self, name: str) -> list[BvhJoint]:
        return [j for j in self.joints if j.parent == name]


def read_bvh(path) -> Motion:
    path = os.fspath(path)
    lines = read_lines(path)
    if not lines or lines[0].strip().upper() != "HIERARCHY":
        raise MocapFormatError(path, 1, "a BVH file starts with HIERARCHY")
    hierarchy, joints, widths, names, number = _read_hierarchy(path, lines)
    rate, rows, row_lines = _read_motion(path, lines, number, names)
    frames = frames_array(path, names, rows, 0, lambda row, _: row_lines[row])
    # Exporters write each rotation within [-180, 180]: a turn through half a turn would jump by 360 degrees
    # between two frames. Read unwrapped (the same rotations, continuous), as the segmenter and the HMMs need them.
    # (A missing value, NaN, stays missing; the samples either side of it are unwrapped against each other.)
    for k, name in enumerate(names):
        seen = np.isfinite(frames[:, k])
        if name.rsplit(".", 1)[1].startswith("r") and seen.sum() > 1:
            frames[seen, k] = np.unwrap(frames[seen, k], period=360.0)
    for joint in hierarchy:
        joint.ends = [where[0] for where in joint.ends]
    skeleton = BvhHierarchy(path, hierarchy)
    # A Z-up exporter's file (3ds Max, Blender, some MotionBuilder set-ups) is read as the Y-up file it stands
    # for: its channels named by the axes of BVH's Y up, so that a joint's turn about the vertical is its `ry`
    # whatever the exporter's up, and the same motion written Z up and Y up gives the same channels (matched by
    # name into a knowledge base, drawn, retargeted and exported alike).
    from primctl.kinematics.bvh_urdf import up_axis  # (the skeleton's up is told from its joints' body parts)
    if up_axis(skeleton) == "z":
        names = _stand_up(skeleton, names, frames)
    motion = Motion(path=path, joints=joints, joint_widths=widths, channel_names=names, frames=frames,
                    frame_rate=rate, first_frame_number=0, skeleton=None)
    motion.root_joint = joints[0] if joints else "root"
    motion.hierarchy = skeleton
    return motion


# A Z-up file's axes in BVH's Y up: the quarter turn about x, (x, y, z) -> (x, z, -y) (its front, -y, then faces
# +z as BVH's does; kinematics/bvh_urdf.py Z_UP_TO_Y_UP): each file axis is a model axis and a sign.
_Z_UP_AXES = {"x": ("x", 1.0), "y": ("z", -1.0), "z": ("y", 1.0)}


def _stand_up(hierarchy: BvhHierarchy, names: list[str], frames: np.ndarray) -> list[str]:
    """A Z-up file's skeleton and motion turned into Y up, exactly: offsets and End Sites turned, each channel
    renamed by the axis its file axis becomes and its values negated where that axis is the negative one (a
    rotation about the file's y is one about -z: R_y(a) turned is R_z(-a)). `frames` is changed in place; the
    channel names are returned, `hierarchy.stood_up_from` says "z"."""
    from primctl.kinematics.bvh_urdf import Z_UP_TO_Y_UP

    turned = {}
    for joint in hierarchy.joints:
        joint.offset = Z_UP_TO_Y_UP @ np.asarray(joint.offset, dtype=float)
        joint.ends = [Z_UP_TO_Y_UP @ np.asarray(end, dtype=float) for end in joint.ends]
        dofs = []
        for dof in joint.channels:
            axis, sign = _Z_UP_AXES[dof[1]]
            dofs.append(dof[0] + axis)
            turned[f"{joint.name}.{dof}"] = (f"{joint.name}.{dof[0]}{axis}", sign)
        joint.channels = dofs
    hierarchy.stood_up_from = "z"
    out = []
    for k, name in enumerate(names):
        name, sign = turned[name]
        if sign < 0:
            frames[:, k] = -frames[:, k]
        out.append(name)
    return out


def _read_hierarchy(path: str, lines: list[str]):
    """The HIERARCHY section: its BvhJoints in file order, the joints with channels, their widths and channel
    names (`<joint>.<channel>`), and the line of MOTION."""
    joints, widths, names = [], [], []
    number = 0
    # The grammar: ROOT <name>, JOINT <name> and End Site each open a '{' block (the '{' ends that line or stands
    # on the next); a block holds OFFSET and, in a ROOT or JOINT, one CHANNELS line, then the child JOINTs (and
    # End Sites); '}' stands on a line of its own. One ROOT; MOTION follows its closing '}'.
    blocks = []     # the open blocks, outermost first: [kind, joint name or None, its line, its first child's line,
    #                 its BvhJoint (an End Site: its offset's list)]
    hierarchy = []  # BvhJoints in file order
    opening = None  # (kind, name, line) of a ROOT/JOINT/End Site line whose '{' is still to come
    declared = {}   # joint -> its line
    channels = {}   # joint -> the line of its CHANNELS
    root = None     # the line of the ROOT
    for number in range(2, len(lines) + 1):
        text = lines[number - 1].strip()
        words = text.split()
        if not words:
            continue
        key = words[0].upper()
        opens = key in ("ROOT", "JOINT") or (key == "END" and len(words) > 1 and words[1].upper() == "SITE")
        if ("{" in text and text != "{" and not (opens and words[-1] == "{" and text.count("{") == 1)
                or "}" in text and text != "}"):
            raise MocapFormatError(path, number, f"'{shown(text, 60)}': nothing follows a '{{' or shares a line "
                                                 f"with a '}}' (a '{{' ends a ROOT, JOINT or End Site line or "
                                                 f"stands alone, a '}}' stands alone)")
        if opening is not None and text != "{":
            named = f"{opening[0]} {opening[1]}" if opening[1] is not None else opening[0]
            raise MocapFormatError(path, number, f"{named} on line {opening[2]} is not followed by '{{'")
        if text == "{":
            if opening is None:
                raise MocapFormatError(path, number, "a '{' that opens no ROOT, JOINT or End Site")
            blocks.append([opening[0], opening[1], opening[2], None, _entry(opening, blocks, hierarchy)])
            opening = None
        elif text == "}":
            if not blocks:
                raise MocapFormatError(path, number, "a '}' closes nothing (the hierarchy's braces do not balance)")
            blocks.pop()
        elif opens:
            inline = words[-1] == "{"
            rest = words[1:-1] if inline else words[1:]
            if key == "END":  # exporters may name the end ("End Site Head_end"): the name is not used
                kind, name = "End Site", None
            else:
                # A name may hold spaces (3ds Max's "Bip01 L Thigh", Blender's "Left Leg"): the rest of the line.
                if not rest:
                    raise MocapFormatError(path, number, f"{key} without a name")
                kind, name = key, checked_name(path, number, " ".join(rest), "joint")
            if key == "ROOT":
                if root is not None:
                    raise MocapFormatError(path, number, f"a second ROOT (the first on line {root}): a BVH file "
                                                         f"has one")
                root = number
            elif not blocks:
                raise MocapFormatError(path, number, f"{kind} outside every block (after the ROOT's closing "
                                                     f"'}}'?)" if root is not None else f"{kind} before the ROOT")
            elif blocks[-1][0] == "End Site":
                raise MocapFormatError(path, number, f"{kind} inside the End Site of line {blocks[-1][2]}")
            elif blocks[-1][3] is None:
                blocks[-1][3] = number
            if name is not None:
                if name in declared:
                    raise MocapFormatError(path, number, f"joint '{name}' is declared twice (first on line "
                                                         f"{declared[name]})")
                declared[name] = number
            opening = (kind, name, number)
            if inline:
                blocks.append([kind, name, number, None, _entry(opening, blocks, hierarchy)])
                opening = None
        elif key in ("OFFSET", "CHANNELS"):
            if not blocks:
                raise MocapFormatError(path, number, f"{key} outside every ROOT, JOINT or End Site block")
            kind, current, at, child, entry = blocks[-1]
            if child is not None:
                raise MocapFormatError(path, number, f"{key} of {kind} {current} (line {at}) after its child "
                                                     f"on line {child}: OFFSET and CHANNELS come first")
            if key == "OFFSET":
                offset = _offset(path, number, words[1:])
                if kind == "End Site":
                    entry[:] = [offset]
                else:
                    entry.offset = offset
                continue
            if kind == "End Site":
                raise MocapFormatError(path, number, f"CHANNELS in the End Site of line {at}: an End Site has "
                                                     f"none")
            if current in channels:
                raise MocapFormatError(path, number, f"a second CHANNELS for joint '{current}' (the first on line "
                                                     f"{channels[current]})")
            channels[current] = number
            entry.channels = _channel_line(path, number, words, current)
            joints.append(current)
            widths.append(len(entry.channels))
            names += [f"{current}.{channel}" for channel in entry.channels]
        elif key == "MOTION":
            if blocks:
                raise MocapFormatError(path, number, f"the hierarchy leaves {len(blocks)} '{{' open (a '}}' is "
                                                     f"missing)")
            if root is None:
                raise MocapFormatError(path, number, "MOTION before any ROOT")
            break
        else:
            raise MocapFormatError(path, number, f"'{shown(words[0], 30)}' is not a BVH hierarchy keyword (ROOT, "
                                                 f"JOINT, End Site, OFFSET, CHANNELS, MOTION)")
    else:
        raise MocapFormatError(path, number, "no MOTION section")
    return hierarchy, joints, widths, names, number


def _read_motion(path: str, lines: list[str], number: int, names: list[str]):
    """The MOTION section after its line `number`: the frame rate, the frames' values (rows) and each row's line;
    a last line cut short is left out, and said."""
    header = {}
    at = number + 1
    while at <= len(lines) and len(header) < 2:
        text = lines[at - 1].strip()
        if text:
            label, _, value = text.partition(":")
            header[" ".join(label.split()).lower()] = (at, value.strip())  # ("Frame\tTime:" as "Frame Time:")
        at += 1
    try:
        frame_count = int(header["frames"][1])
        frame_time = float(header["frame time"][1])
    except (KeyError, ValueError):
        raise MocapFormatError(path, at - 1, "expected 'Frames: N' and 'Frame Time: T' after MOTION") from None
    if not frame_time > 0:  # also NaN
        raise MocapFormatError(path, header["frame time"][0], f"frame time must be positive, got {frame_time}")
    if frame_count < 0:
        raise MocapFormatError(path, header["frames"][0], f"Frames must be >= 0, got {frame_count}")
    rate = check_frame_rate(path, header["frame time"][0], 1.0 / frame_time,
                            f"Frame Time {frame_time:g} s is a frame rate of")
    last = len(lines)
    while last >= at and not lines[last - 1].strip():
        last -= 1
    # The frames in blocks of lines, each parsed at once (numpy's text parser: twice as fast as a float per value,
    # 8 bytes a value where a list of floats per frame took four times that); a block it cannot parse whole, or
    # whose lines do not all hold a value per channel, is read line by line to say where and what.
    width = len(names)
    numbered = [k for k in range(at, last + 1) if lines[k - 1].strip()]
    blocks, row_lines = [], []
    truncated = None
    for start in range(0, len(numbered), _BLOCK_LINES):
        block = numbered[start:start + _BLOCK_LINES]
        texts = [lines[k - 1] for k in block]
        values = None
        if all(len(text.split()) == width for text in texts):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error", DeprecationWarning)  # (numpy's word for unparsed text)
                    values = np.fromstring(" ".join(texts), dtype=np.float64, sep=" ")
            except (ValueError, DeprecationWarning):
                values = None
            if values is not None and values.size != width * len(block):
                values = None
        if values is None:
            values, truncated = _rows_one_by_one(path, lines, block, width, last, bool(row_lines))
            block = block[:len(values)]
        blocks.append(values.reshape(len(block), width))
        row_lines += block
        if truncated is not None:
            break
    rows = np.concatenate(blocks) if blocks else np.zeros((0, width))
    if truncated is not None:
        warn_input(path, last, f"cut mid-frame: {truncated}; read the {len(rows)} complete frames before it"
                   + (f" (Frames says {frame_count})" if frame_count != len(rows) else ""))
    elif len(rows) < frame_count and len(rows):
        warn_input(path, len(lines), f"Frames says {frame_count}, the file has {len(rows)} (cut short?); read "
                                     f"those {len(rows)}")
    elif len(rows) > frame_count:
        # An exporter that counts its frames but one (the reference pose it writes first, say), or a file edited
        # by hand: every complete frame of the file is read, and the count its header gives is said.
        warn_input(path, header["frames"][0], f"Frames says {frame_count}, the file has {len(rows)} complete "
                                              f"frames (lines {row_lines[0]} to {row_lines[-1]}); read all "
                                              f"{len(rows)}")
    elif len(rows) != frame_count:  # (Frames says some, the file has none)
        raise MocapFormatError(path, header["frames"][0], f"Frames says {frame_count}, the file has {len(rows)}")
    return rate, rows, row_lines


_BLOCK_LINES = 4096  # the frames' lines parsed at once


def _rows_one_by_one(path: str, lines: list[str], block: list[int], width: int, last: int, before: bool):
    """(values (n, width), what cut the file short or None) of the lines `block`, one by one: MocapFormatError
    naming the line of one without a value per channel or with one that is not a number, unless it is the file's
    last (`last`) after complete frames (`before`: frames read before this block), which is left out and said."""
    rows = []
    for k in block:
        text = lines[k - 1].split()
        if len(text) != width:
            if k == last and (rows or before) and len(text) < width:
                return np.array(rows, dtype=np.float64).reshape(-1, width), \
                    f"its last line has {len(text)} of {width} values"
            raise MocapFormatError(path, k, f"{len(text)} values, the hierarchy declares {width} channels")
        try:
            rows.append([float(v) for v in text])
        except ValueError:
            if k == last and (rows or before):
                return np.array(rows, dtype=np.float64).reshape(-1, width), "its last line is cut short"
            raise MocapFormatError(path, k, "a value is not a number") from None
    return np.array(rows, dtype=np.float64).reshape(-1, width), None


def _channel_line(path: str, number: int, words: list[str], joint: str) -> list[str]:
    """The channels a joint's CHANNELS line (its words) lists, by primctl's names (_CHANNEL: "Xrotation" -> "rx")."""
    try:
        count = int(words[1])
    except (IndexError, ValueError):
        raise MocapFormatError(path, number, "CHANNELS needs a count") from None
    kinds = words[2:]
    if len(kinds) != count:
        raise MocapFormatError(path, number, f"CHANNELS says {count} but lists {len(kinds)}")
    for channel in kinds:
        if channel.lower() not in _CHANNEL:
            raise MocapFormatError(path, number, f"unknown channel '{shown(channel, 30)}'")
    repeated = sorted({k for k in kinds if [w.lower() for w in kinds].count(k.lower()) > 1})
    if repeated:
        raise MocapFormatError(path, number, f"joint '{joint}' lists channel {repeated[0]} twice")
    return [_CHANNEL[k.lower()] for k in kinds]


def _entry(opening, blocks, hierarchy):
    """The record of a block being opened: a ROOT's or JOINT's BvhJoint (added to the hierarchy, its parent the
    enclosing joint), or an End Site's offset list, which its joint's `ends` takes."""
    kind, name, _ = opening
    parent = blocks[-1][1] if blocks else None
    if kind == "End Site":
        where = [np.zeros(3)]
        blocks[-1][4].ends.append(where)  # (read_bvh refuses an End Site outside a joint before it comes here)
        return where
    joint = BvhJoint(name, parent, np.zeros(3), [])
    hierarchy.append(joint)
    return joint


def _offset(path, number, values) -> np.ndarray:
    try:
        offset = np.array([float(v) for v in values], dtype=float)
    except ValueError:
        raise MocapFormatError(path, number, "OFFSET needs 3 numbers, a value is not a number") from None
    if offset.shape != (3,) or not np.isfinite(offset).all():
        raise MocapFormatError(path, number, f"OFFSET needs 3 finite numbers, got {len(values)} values"
                               if offset.shape != (3,) else "OFFSET needs 3 finite numbers")
    return offset


_KINDS = {dof: kind.capitalize() for kind, dof in _CHANNEL.items()}  # rx -> Xrotation: as written


def write_bvh(path, hierarchy: BvhHierarchy, channel_names, frames: np.ndarray, frame_rate: float) -> None:
    """A BVH file of the hierarchy and the motion `frames` (n, len(channel_names)), columns `<joint>.<dof>` in
    the file's units (degrees; the ROOT's positions in the hierarchy's length unit); a channel of the hierarchy
    the motion lacks is written 0. read_bvh reads it back as written (to the digits written)."""
    column = {name: k for k, name in enumerate(channel_names)}
    frames = np.atleast_2d(np.asarray(frames, dtype=float))
    order = []  # the channels in the order the hierarchy is written (depth first), as the frames' values go
    lines = ["HIERARCHY"]
    children: dict[str | None, list[BvhJoint]] = {}
    for joint in hierarchy.joints:
        children.setdefault(joint.parent, []).append(joint)
    # Depth first without recursion (a chain of any depth): a joint opens its block, then its children's, then
    # its End Sites and its closing brace (the "close" items).
    pending: list[tuple[str, BvhJoint, int]] = [("open", hierarchy.root, 0)]
    while pending:
        what, joint, depth = pending.pop()
        pad = "  " * depth
        if what == "close":
            for end in joint.ends:
                lines.extend([f"{pad}  End Site", f"{pad}  {{",
                              f"{pad}    OFFSET {' '.join(f'{v:.6f}' for v in end)}", f"{pad}  }}"])
            lines.append(f"{pad}}}")
            continue
        order.extend(f"{joint.name}.{dof}" for dof in joint.channels)
        lines.append(f"{pad}{'ROOT' if joint.parent is None else 'JOINT'} {joint.name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {' '.join(f'{v:.6f}' for v in joint.offset)}")
        if joint.channels:
            lines.append(f"{pad}  CHANNELS {len(joint.channels)} {' '.join(_KINDS[d] for d in joint.channels)}")
        pending.append(("close", joint, depth))
        pending.extend(("open", child, depth + 1) for child in reversed(children.get(joint.name, [])))
    lines += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {1.0 / frame_rate:.8f}"]
    values = np.column_stack([frames[:, column[name]] if name in column else np.zeros(len(frames))
                              for name in order]) if order else np.zeros((len(frames), 0))
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    with atomic_output(path) as handle:
        handle.write("\n".join(lines) + "\n")
