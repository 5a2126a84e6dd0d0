"""BVH joint-angle files as Motions: channels `<joint>.<rx|ry|rz|tx|ty|tz>` in file order, degrees, the
frame rate from `Frame Time`. The first joint is the root (`Motion.root_joint`)."""

from __future__ import annotations

import os

import numpy as np

from primctl.mocap.amc import Motion
from primctl.mocap.errors import MocapFormatError, check_frame_rate, frames_array, warn_input
from primctl.mocap.textfile import checked_name, read_lines

_CHANNEL = {"xrotation": "rx", "yrotation": "ry", "zrotation": "rz",
            "xposition": "tx", "yposition": "ty", "zposition": "tz"}


def read_bvh(path) -> Motion:
    path = os.fspath(path)
    lines = read_lines(path)
    joints, widths, names = [], [], []
    number = 0
    if not lines or lines[0].strip().upper() != "HIERARCHY":
        raise MocapFormatError(path, 1, "a BVH file starts with HIERARCHY")
    current = None
    declared = {}  # joint -> its line
    depth = 0      # braces open
    for number in range(2, len(lines) + 1):
        words = lines[number - 1].split()
        if not words:
            continue
        key = words[0].upper()
        depth += lines[number - 1].count("{") - lines[number - 1].count("}")
        if depth < 0:
            raise MocapFormatError(path, number, "a '}' closes nothing (the hierarchy's braces do not balance)")
        if key in ("ROOT", "JOINT"):
            if len(words) < 2:
                raise MocapFormatError(path, number, f"{words[0]} without a name")
            current = checked_name(path, number, words[1], "joint")
            if current in declared:
                raise MocapFormatError(path, number, f"joint '{current}' is declared twice (first on line "
                                                     f"{declared[current]})")
            declared[current] = number
        elif key == "CHANNELS":
            if current is None:
                raise MocapFormatError(path, number, "CHANNELS before any ROOT or JOINT")
            try:
                count = int(words[1])
            except (IndexError, ValueError):
                raise MocapFormatError(path, number, "CHANNELS needs a count") from None
            kinds = words[2:]
            if len(kinds) != count:
                raise MocapFormatError(path, number, f"CHANNELS says {count} but lists {len(kinds)}")
            for kind in kinds:
                if kind.lower() not in _CHANNEL:
                    raise MocapFormatError(path, number, f"unknown channel '{kind}'")
            joints.append(current)
            widths.append(count)
            names += [f"{current}.{_CHANNEL[k.lower()]}" for k in kinds]
        elif key == "MOTION":
            if depth > 0:
                raise MocapFormatError(path, number, f"the hierarchy leaves {depth} '{{' open (a '}}' is missing)")
            break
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
    rate = check_frame_rate(path, header["frame time"][0], 1.0 / frame_time, "Frame Time gives a frame rate; it")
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
