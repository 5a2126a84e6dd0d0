"""Marker sets: which marker sits on which link, where (in the link frame, metres), how much it counts.

File format (TOML):

    [[marker]]
    name = "LKNE"
    link = "lfemur"
    offset = [0.05, -0.41, 0.0]
    weight = 1.0        # optional
"""

from __future__ import annotations

import os

import numpy as np

from primctl import _core
from primctl.outputs import atomic_output
from primctl.tomlfile import read_toml
from primctl.kinematics.asf_urdf import axis_frame, metres_per_unit
from primctl.mocap.asf import ROOT, AsfSkeleton


class MarkerSetError(ValueError):
    pass


def read_marker_set(path) -> list[_core.Marker]:
    path = os.fspath(path)
    data = read_toml(path, MarkerSetError)
    entries = data.get("marker")
    if not isinstance(entries, list) or not entries:
        raise MarkerSetError(f"{path}: a marker set is a list of [[marker]] tables, found none")
    markers = []
    for k, entry in enumerate(entries):
        where = f"{path}: marker[{k}]"
        for key in ("name", "link", "offset"):
            if key not in entry:
                raise MarkerSetError(f"{where} has no '{key}'")
        offset = entry["offset"]
        if not (isinstance(offset, list) and len(offset) == 3 and all(isinstance(v, (int, float)) for v in offset)):
            raise MarkerSetError(f"{where} ({entry['name']}): offset must be three numbers, got {offset!r}")
        unknown = set(entry) - {"name", "link", "offset", "weight"}
        if unknown:
            raise MarkerSetError(f"{where} ({entry['name']}): unknown fields {sorted(unknown)}")
        markers.append(_core.Marker(str(entry["name"]), str(entry["link"]), np.array(offset, dtype=float),
                                    float(entry.get("weight", 1.0))))
    return markers


def write_marker_set(markers, path, comment: str = "") -> None:
    lines = [f"# {line}" for line in comment.splitlines()] + [""]
    for m in markers:
        offset = ", ".join(f"{v:.5f}" for v in m.offset)
        lines += ["[[marker]]", f'name = "{m.name}"', f'link = "{m.link}"', f"offset = [{offset}]",
                  f"weight = {m.weight:g}", ""]
    with atomic_output(path) as handle:
        handle.write("\n".join(lines))


def rest_geometry(skeleton: AsfSkeleton) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Start and end of every bone in the rest pose (world, metres); the root is a point at the origin."""
    unit = metres_per_unit(skeleton)
    parent_of = skeleton.parent_of()
    out = {ROOT: (np.zeros(3), np.zeros(3))}

    def visit(node):
        for child in skeleton.children.get(node, []):
            start = out[parent_of[child]][1]
            b = skeleton.bones[child]
            out[child] = (start, start + b.length * unit * b.direction)
            visit(child)

    visit(ROOT)
    return out


# (name, link, where on the bone (0 start .. 1 end), left, up, forward offsets in metres; "side" markers are
# mirrored: L uses +left, R uses -left on the l/r bone)
_BODY = [
    ("FHD", "head", 0.6, 0.07, 0.0, 0.08), ("BHD", "head", 0.6, 0.07, 0.0, -0.08),
    ("SHO", "clavicle", 1.0, 0.0, 0.05, 0.0), ("ELB", "humerus", 1.0, 0.0, 0.0, -0.04),
    ("WRA", "wrist", 0.0, 0.0, 0.0, 0.035), ("WRB", "wrist", 0.0, 0.0, 0.0, -0.035),
    ("FIN", "hand", 1.0, 0.0, 0.02, 0.0), ("THI", "femur", 0.5, 0.07, 0.0, 0.0),
    ("KNE", "femur", 1.0, 0.055, 0.0, 0.0), ("TIB", "tibia", 0.5, 0.055, 0.0, 0.0),
    ("ANK", "tibia", 1.0, 0.045, 0.0, 0.0), ("HEE", "foot", 0.0, 0.0, -0.03, -0.07),
    ("TOE", "foot", 1.0, 0.0, 0.02, 0.0),
]
_TRUNK = [
    ("C7", "thorax", 1.0, 0.0, 0.0, -0.08), ("T10", "upperback", 0.5, 0.0, 0.0, -0.11),
    ("CLAV", "thorax", 1.0, 0.0, -0.02, 0.07), ("STRN", "thorax", 0.4, 0.0, 0.0, 0.12),
]
_PELVIS = [("ASI", 0.11, 0.06, 0.11), ("PSI", 0.05, 0.09, -0.1)]  # left, up, forward from the root


def body_axes(geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The body's left, up and forward directions at rest (world), from rest_geometry: hip to hip, pelvis to
    thorax."""
    left = geometry["lhipjoint"][1] - geometry["rhipjoint"][1]
    left /= np.linalg.norm(left)
    up = geometry["thorax"][1] - geometry["lowerback"][0]
    up -= left * (up @ left)
    up /= np.linalg.norm(up)
    return left, up, np.cross(left, up)


def default_marker_set(skeleton: AsfSkeleton) -> list[_core.Marker]:
    """34 markers placed like a standard full-body set (head, trunk, shoulders, elbows, wrists, hands, pelvis,
    thighs, knees, shins, ankles, heels, toes), computed from the skeleton's rest geometry."""
    geometry = rest_geometry(skeleton)
    left, up, forward = body_axes(geometry)

    def marker(name, link, world):
        start = geometry[link][0] if link != ROOT else np.zeros(3)
        offset = axis_frame(skeleton, link).T @ (world - start)
        return _core.Marker(name, link, offset, 1.0)

    def along(link, where):
        start, end = geometry[link]
        return start + where * (end - start)

    markers = []
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for name, bone, where, l, u, f in _BODY:
            link = "head" if bone == "head" else side.lower() + bone
            world = along(link, where) + sign * l * left + u * up + f * forward
            markers.append(marker(side + name, link, world))
    for name, link, where, l, u, f in _TRUNK:
        markers.append(marker(name, link, along(link, where) + l * left + u * up + f * forward))
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for name, l, u, f in _PELVIS:
            markers.append(marker(side + name, ROOT, sign * l * left + u * up + f * forward))
    return markers
