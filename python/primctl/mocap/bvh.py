"""BVH joint-angle files as Motions: channels `<joint>.<rx|ry|rz|tx|ty|tz>` in file order, degrees, the
frame rate from `Frame Time`. The first joint is the root (`Motion.root_joint`)."""

from __future__ import annotations

import os

import numpy as np

from primctl.mocap.amc import Motion
from primctl.mocap.errors import MocapFormatError, check_frame_rate, frames_array, warn_input
from primctl.mocap.textfile import checked_name, read_lines
from primctl.printable import shown

_CHANNEL = {"xrotation": "rx", "yrotation": "ry", "zrotation": "rz",
            "xposition": "tx", "yposition": "ty", "zposition": "tz"}


def read_bvh(path) -> Motion:
    path = os.fspath(path)
    lines = read_lines(path)
    joints, widths, names = [], [], []
    number = 0
    if not lines or lines[0].strip().upper() != "HIERARCHY":
        raise MocapFormatError(path, 1, "a BVH file starts with HIERARCHY")
    # The grammar: ROOT <name>, JOINT <name> and End Site each open a '{' block (the '{' ends that line or stands
    # on the next); a block holds OFFSET and, in a ROOT or JOINT, one CHANNELS line, then the child JOINTs (and
    # End Sites); '}' stands on a line of its own. One ROOT; MOTION follows its closing '}'.
    blocks = []     # the open blocks, outermost first: [kind, joint name or None, its line, its first child's line]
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
            blocks.append([opening[0], opening[1], opening[2], None])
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
                blocks.append([kind, name, number, None])
                opening = None
        elif key in ("OFFSET", "CHANNELS"):
            if not blocks:
                raise MocapFormatError(path, number, f"{key} outside every ROOT, JOINT or End Site block")
            kind, current, at, child = blocks[-1]
            if child is not None:
                raise MocapFormatError(path, number, f"{key} of {kind} {current} (line {at}) after its child "
                                                     f"on line {child}: OFFSET and CHANNELS come first")
            if key == "OFFSET":
                continue
            if kind == "End Site":
                raise MocapFormatError(path, number, f"CHANNELS in the End Site of line {at}: an End Site has "
                                                     f"none")
            if current in channels:
                raise MocapFormatError(path, number, f"a second CHANNELS for joint '{current}' (the first on line "
                                                     f"{channels[current]})")
            channels[current] = number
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
                raise MocapFormatError(path, number, f"joint '{current}' lists channel {repeated[0]} twice")
            joints.append(current)
            widths.append(count)
            names += [f"{current}.{_CHANNEL[k.lower()]}" for k in kinds]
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
    header = {}
    at = number + 1
    while at <= len(lines) and len(header) < 2:
        text = lines[at - 1].strip()
        if text:
            label, _, value = text.partition(":")
            header[label.strip().lower()] = (at, value.strip())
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
    rows, row_lines = [], []
    truncated = None
    for k in range(at, len(lines) + 1):
        text = lines[k - 1].split()
        if not text:
            continue
        if len(text) != len(names):
            if k == last and rows and len(text) < len(names):
                truncated = f"its last line has {len(text)} of {len(names)} values"
                break
            raise MocapFormatError(path, k, f"{len(text)} values, the hierarchy declares {len(names)} channels")
        try:
            rows.append([float(v) for v in text])
            row_lines.append(k)
        except ValueError:
            if k == last and rows:
                truncated = "its last line is cut short"
                break
            raise MocapFormatError(path, k, "a value is not a number") from None
    if truncated is not None:
        warn_input(path, last, f"cut mid-frame: {truncated}; read the {len(rows)} complete frames before it"
                   + (f" (Frames says {frame_count})" if frame_count != len(rows) else ""))
    elif len(rows) < frame_count and rows:
        warn_input(path, len(lines), f"Frames says {frame_count}, the file has {len(rows)} (cut short?); read "
                                     f"those {len(rows)}")
    elif len(rows) != frame_count:
        raise MocapFormatError(path, len(lines), f"Frames says {frame_count}, the file has {len(rows)}")
    frames = frames_array(path, names, rows, 0, lambda row, _: row_lines[row])
    motion = Motion(path=path, joints=joints, joint_widths=widths, channel_names=names, frames=frames,
                    frame_rate=rate, first_frame_number=0, skeleton=None)
    motion.root_joint = joints[0] if joints else "root"
    return motion
