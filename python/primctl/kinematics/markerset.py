"""Marker sets: which marker sits on which link, where (in the link frame, metres), how much it counts.

File format (TOML):

    [[marker]]
    name = "LKNE"
    link = "lfemur"
    offset = [0.05, -0.41, 0.0]
    weight = 1.0        # optional: how much it counts in the IK
    prior = 1.0         # optional: how firmly calibration holds this offset (a factor on
                        # calibration.offset_prior_frames; an anatomical marker large, a wand 0)
"""

from __future__ import annotations

import os

import numpy as np
import tomli_w

from primctl import _core
from primctl.outputs import atomic_output
from primctl.tomlfile import is_finite_number, read_toml
from primctl.kinematics.asf_urdf import axis_frame, metres_per_unit
from primctl.mocap.asf import ROOT, AsfSkeleton
from primctl.mocap.errors import MocapFormatError


class MarkerSetError(ValueError):
    pass


def read_marker_set(path) -> list[_core.Marker]:
    path = os.fspath(path)
    data = read_toml(path, MarkerSetError)
    entries = data.get("marker")
    if not isinstance(entries, list) or not entries:
        raise MarkerSetError(f"{path}: a marker set is a list of [[marker]] tables, found none")
    markers = []
    seen: dict[str, int] = {}
    for k, entry in enumerate(entries):
        where = f"{path}: marker[{k}]"
        for key in ("name", "link", "offset"):
            if key not in entry:
                raise MarkerSetError(f"{where} has no '{key}'")
        for key in ("name", "link"):
            if not isinstance(entry[key], str) or not entry[key].strip():
                raise MarkerSetError(f"{where}: {key} must be a name (text), got {entry[key]!r}")
        offset = entry["offset"]
        if not (isinstance(offset, list) and len(offset) == 3 and all(is_finite_number(v) for v in offset)):
            raise MarkerSetError(f"{where} ({entry['name']}): offset must be three numbers, got {offset!r}")
        unknown = set(entry) - {"name", "link", "offset", "weight", "prior"}
        if unknown:
            raise MarkerSetError(f"{where} ({entry['name']}): unknown fields {sorted(unknown)}")
        for key in ("weight", "prior"):
            value = entry.get(key, 1.0)
            if not is_finite_number(value) or value < 0:
                raise MarkerSetError(f"{where} ({entry['name']}): {key} must be a number >= 0, got {value!r}")
        if str(entry["name"]) in seen:
            raise MarkerSetError(f"{where}: marker {entry['name']} is defined twice "
                                 f"(marker[{seen[str(entry['name'])]}] is the first)")
        seen[str(entry["name"])] = k
        markers.append(_core.Marker(str(entry["name"]), str(entry["link"]), np.array(offset, dtype=float),
                                    float(entry.get("weight", 1.0)), float(entry.get("prior", 1.0))))
    if not any(m.weight > 0 for m in markers):  # (the IK counts only markers it weighs: it would say none is seen)
        raise MarkerSetError(f"{path}: every marker has weight 0: the IK fits none of them (1 is the usual weight, 0 "
                             f"leaves a marker out)")
    return markers


def marker_set_text(markers, comment: str = "") -> str:
    """The marker set as read_marker_set() reads it (offsets to 0.01 mm), `comment` as # lines above it."""
    table = {"marker": [{"name": m.name, "link": m.link, "offset": [round(float(v), 5) for v in m.offset],
                         "weight": float(m.weight), **({"prior": float(m.prior)} if m.prior != 1.0 else {})}
                        for m in markers]}
    heading = "".join(f"# {line}\n" for line in comment.splitlines())
    return heading + ("\n" if heading else "") + tomli_w.dumps(table)


def write_marker_set(markers, path, comment: str = "") -> None:
    """Writes the marker set's file (marker_set_text)."""
    with atomic_output(path) as handle:
        handle.write(marker_set_text(markers, comment))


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


# Where each marker of the sets below sits, generically (a subject calibration fits them to a person).
# Side markers (L and R, mirrored: L uses +left, R uses -left on the l/r bone): bone, where on it (0 start ..
# 1 end), left, up, forward offsets in metres in the rest pose (arms out, palms down). The wrist bar's two
# markers (WRA thumb side, WRB little-finger side) sit at the wrist joint, over the styloid processes: the end of
# the CMU skeleton's `wrist` bone, which is the distal forearm (the twist segment, 9 cm long), where the hand
# starts. The elbow marker (ELB) is placed by its own rule, on the lateral epicondyle (_lateral_epicondyle). The head
# markers sit on a headband, the front ones (FHD, at the temples) higher than the back ones (BHD): on both bundled
# real captures FHD is 18.5 cm above C7 and 5-6 cm above BHD (the markers' median heights over the first second). A
# CMU skeleton's neck is short for that: at 60 % up the head bone, as they were, the front markers sat 10 cm above C7
# and the calibration stretched the neck to its scale bound on the CMU take (x1.40; pig_static x1.36); at the head
# bone's end, 3 cm above and below it, FHD sits 16 cm above C7 on subject 86 and the neck comes to x1.25 (pig_static
# x1.19; docs/kinematics.md).
_SIDE = {
    "FHD": ("head", 1.0, 0.07, 0.03, 0.08), "BHD": ("head", 1.0, 0.07, -0.03, -0.08),
    "SHO": ("clavicle", 1.0, 0.0, 0.05, 0.0), "UPA": ("humerus", 0.5, 0.0, 0.035, -0.03),
    "FRM": ("radius", 0.5, 0.0, 0.03, -0.03),
    "WRA": ("wrist", 1.0, 0.0, 0.0, 0.035), "WRB": ("wrist", 1.0, 0.0, 0.0, -0.035),
    "FIN": ("hand", 1.0, 0.0, 0.02, 0.0), "THI": ("femur", 0.5, 0.07, 0.0, 0.0),
    "KNE": ("femur", 1.0, 0.055, 0.0, 0.0), "TIB": ("tibia", 0.5, 0.055, 0.0, 0.0),
    "SHN": ("tibia", 0.4, 0.05, 0.0, 0.02), "ANK": ("tibia", 1.0, 0.045, 0.0, 0.0),
    "HEE": ("foot", 0.0, 0.0, -0.03, -0.07), "TOE": ("foot", 1.0, 0.0, 0.02, 0.0),
    "MT5": ("foot", 0.8, 0.045, 0.0, 0.0),
}
# Trunk markers: bone, where, left, up, forward as _SIDE, and the link the marker rides on where that is not the
# bone its place is measured on (RBAK / RBAC: the marker on the right scapula). A CMU skeleton's neck starts low:
# its thorax ends, and its clavicles and lowerneck start, about 10 cm below the acromion markers, where a real C7
# (the vertebra prominens) lies above them and the jugular notch (CLAV) a little below; the xiphoid (STRN) lies
# near T10's height. So C7 and CLAV ride on the thorax, placed from the lowerneck's end (its top, about the
# shoulders' height), STRN at the thorax's start. Measured on the bundled real captures, model free (the markers'
# median heights over the first second): C7 6 and 1 cm above the acromion markers (cmu_135_02, pig_static), CLAV
# 2 and 6 cm below them, STRN 0 and 5 cm above T10; C7-CLAV 14 and 17 cm apart, CLAV-STRN 24 and 17 cm, C7-T10 33
# and 27 cm. Placed this way on subject 86: C7 2 cm above SHO, CLAV 3 cm below, STRN 6 cm above T10; 14, 20 and
# 30 cm apart (tests/py/test_marker_placement.py). The places these replaced (C7 and CLAV at the thorax's end, STRN
# 40 % up the thorax: C7 10 cm below the shoulder markers, CLAV-STRN 7 cm, C7-T10 18 cm) sat 5-11 cm from where
# every calibration moved them, and the calibration bent the trunk to hold them (thorax and neck at their scale
# bounds, the thorax frame 12.5 degrees from CMU's fit: docs/kinematics.md, "The arms against CMU's fit").
_TRUNK = {
    "C7": ("lowerneck", 1.0, 0.0, 0.04, -0.08, "thorax"), "T10": ("upperback", 0.5, 0.0, 0.0, -0.11),
    "CLAV": ("lowerneck", 1.0, 0.0, -0.02, 0.05, "thorax"), "STRN": ("thorax", 0.0, 0.0, 0.0, 0.13),
    "RBAK": ("thorax", 0.8, -0.08, 0.0, -0.10), "RBAC": ("thorax", 0.8, -0.08, 0.0, -0.10),
}
# Pelvis markers on the root (L and R, mirrored), placed from the hip joint centres as Bell, Pedersen and Brand's
# regression (J. Biomech. 23(6), 1990) puts those relative to the iliac spines: the hip centre lies 0.36 of the
# inter-ASIS distance (IAD) out from the midline, 0.30 IAD below and 0.19 IAD behind the ASIS; the posterior
# spines lie 0.2 IAD out, 0.75 IAD behind the anterior ones. Left, up, forward in IAD from the midpoint of the
# hip centres. CMU's front and back waist markers (FWT, BWT) sit like the spines', the back ones further out.
_PELVIS = {"ASI": (0.5, 0.30, 0.19), "PSI": (0.2, 0.30, 0.19 - 0.75), "FWT": (0.5, 0.30, 0.19),
           "BWT": (0.35, 0.30, 0.19 - 0.75)}
# Keypoints of markerless pose estimation (OpenPose's BODY_25, which OpenCap and others triangulate to 3D and
# write as TRC): joint centres, at the end of the bone before the joint (a shoulder at the clavicle's end, a
# wrist at the end of CMU's wrist bone, where the hand starts), and points of the face and feet. Side keypoints
# (L/R + name): bone, where, left, up, forward as _SIDE.
_KEYPOINT_SIDE = {
    "Shoulder": ("clavicle", 1.0, 0.0, 0.0, 0.0), "Elbow": ("humerus", 1.0, 0.0, 0.0, 0.0),
    "Wrist": ("wrist", 1.0, 0.0, 0.0, 0.0), "Hip": ("hipjoint", 1.0, 0.0, 0.0, 0.0),
    "Knee": ("femur", 1.0, 0.0, 0.0, 0.0), "Ankle": ("tibia", 1.0, 0.0, 0.0, 0.0),
    "Heel": ("foot", 0.0, 0.0, -0.05, -0.05), "BigToe": ("toes", 1.0, -0.01, -0.01, 0.0),
    "SmallToe": ("toes", 0.6, 0.035, -0.01, 0.0), "Eye": ("head", 0.55, 0.032, 0.0, 0.08),
    "Ear": ("head", 0.45, 0.075, 0.0, 0.0),
}
# Unsided keypoints: the nose on the head; the neck midway between the shoulders, on the thorax; the middle of
# the hips, on the root.
_KEYPOINT_NOSE = ("head", 0.4, 0.0, 0.0, 0.10)
# Plug-in Gait's sacral marker, which labs put on instead of the two posterior spines' (LPSI, RPSI): midway
# between where those sit (the point Plug-in Gait's pelvis frame takes from them).
_SACRUM = (0.0, 0.30, 0.19 - 0.75)


# Wand and cluster markers (on a stick or plate wherever it sat on the thigh, shank, upper arm, forearm or
# scapula): their place is the subject's, so calibration moves them freely (prior 0); the anatomical markers, placed
# by rule on landmarks, keep the default prior (calibration.offset_prior_frames). Measured with
# benchmarks/bench_calibration.py (docs/kinematics.md): freeing the wands lowers the error of pig_movement calibrated
# on pig_static and the CMU joint-angle differences; holding the anatomical markers firmer (x4, x25) raised the
# marker error, the generic landmarks being centimetres off a real subject's.
WAND_MARKERS = {"THI", "TIB", "SHN", "UPA", "FRM", "RBAK", "RBAC"}


def _lateral_epicondyle(skeleton: AsfSkeleton, geometry, side: str) -> np.ndarray:
    """Where an elbow marker sits at rest (world): on the lateral epicondyle, as the CMU and Plug-in Gait sets
    place it, which lies on the elbow's flexion axis, lateral of the joint by half the elbow's width plus the
    marker's radius (the adults' typical width of Plug-in Gait's elbow centre, ArmCentreSettings, which puts that
    centre the same distance medial of the marker). The flexion axis is the forearm's hinge (the `radius` bone's
    one joint, its x axis in a CMU skeleton); the forearm flexes towards the front (anterior) with the joint's
    larger range, and lateral is anterior x distal on the left arm, distal x anterior on the right (the
    anatomical position: arm hanging, palm forward)."""
    humerus, radius = side + "humerus", side + "radius"
    start, end = geometry[humerus]
    distal = (end - start) / np.linalg.norm(end - start)
    bone = skeleton.bones[radius]
    dof = bone.dofs[0] if bone.dofs else "rx"  # a forearm held fixed: its hinge where a CMU skeleton has it
    hinge = axis_frame(skeleton, radius) @ {"rx": np.array([1.0, 0, 0]), "ry": np.array([0, 1.0, 0]),
                                            "rz": np.array([0, 0, 1.0])}[dof]
    low, high = bone.limits[0] if bone.limits else (-1.0, 1.0)
    anterior = np.cross(hinge, distal) * (1.0 if abs(high) >= abs(low) else -1.0)
    lateral = np.cross(anterior, distal) if side == "l" else np.cross(distal, anterior)
    distance = _core.elbow_marker_distance(_core.ArmCentreSettings(), side == "l")
    return end + distance * lateral / np.linalg.norm(lateral)


def _placement_prior(name: str) -> float:
    return 0.0 if name in WAND_MARKERS or name[1:] in WAND_MARKERS else 1.0


def _sides(*suffixes) -> list[str]:
    return [side + suffix for side in "LR" for suffix in suffixes]


def body_axes(geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The body's left, up and forward directions at rest (world), from rest_geometry: hip to hip, pelvis to
    thorax."""
    left = geometry["lhipjoint"][1] - geometry["rhipjoint"][1]
    left /= np.linalg.norm(left)
    up = geometry["thorax"][1] - geometry["lowerback"][0]
    up -= left * (up @ left)
    up /= np.linalg.norm(up)
    return left, up, np.cross(left, up)


# The marker sets by name, each in its own order: primctl's own 34 markers (what virtual markers are made of),
# the CMU Graphics Lab's 41, Vicon's Plug-in Gait full body (39, with the upper arm and forearm markers) and lower
# body (16, what most clinical gait labs put on), each of the two also with the sacral marker instead of the
# posterior spines' (38, 15), and the 25 keypoints of OpenPose's BODY_25 (markerless capture).
MARKER_SETS = {
    "standard34": (_sides("FHD", "BHD", "SHO", "ELB", "WRA", "WRB", "FIN", "THI", "KNE", "TIB", "ANK", "HEE", "TOE")
                   + ["C7", "T10", "CLAV", "STRN"] + _sides("ASI", "PSI")),
    "cmu41": (_sides("FHD", "BHD") + ["C7", "T10", "CLAV", "STRN", "RBAC"]
              + _sides("SHO", "UPA", "ELB", "FRM", "WRA", "WRB", "FIN") + _sides("FWT") + _sides("BWT")
              + _sides("THI", "KNE", "SHN", "ANK", "HEE", "TOE", "MT5")),
    "plug-in-gait": (_sides("FHD", "BHD") + ["C7", "T10", "CLAV", "STRN", "RBAK"]
                     + _sides("SHO", "UPA", "ELB", "FRM", "WRA", "WRB", "FIN") + _sides("ASI") + _sides("PSI")
                     + _sides("THI", "KNE", "TIB", "ANK", "HEE", "TOE")),
}
MARKER_SETS["body25"] = (["Nose", "Neck"] + [side + part for side in "RL" for part in ("Shoulder", "Elbow", "Wrist")]
                         + ["MidHip"] + [side + part for side in "RL" for part in ("Hip", "Knee", "Ankle")]
                         + ["REye", "LEye", "REar", "LEar"]
                         + [side + part for side in "LR" for part in ("BigToe", "SmallToe", "Heel")])
MARKER_SETS["plug-in-gait-lower"] = _sides("ASI") + _sides("PSI") + _sides("THI", "KNE", "TIB", "ANK", "HEE", "TOE")


def _with_sacrum(names: list[str]) -> list[str]:
    """A set with SACR in place of LPSI and RPSI."""
    return [("SACR" if n == "LPSI" else n) for n in names if n != "RPSI"]


MARKER_SETS["plug-in-gait-sacr"] = _with_sacrum(MARKER_SETS["plug-in-gait"])
MARKER_SETS["plug-in-gait-lower-sacr"] = _with_sacrum(MARKER_SETS["plug-in-gait-lower"])

DEFAULT_MARKER_SET = "standard34"


class _PlacedOn(dict):
    """A skeleton's rest geometry, as a marker set is placed on it: a bone it lacks is an input error naming the
    skeleton (the sets are placed on a CMU skeleton's bones by their names), not a KeyError."""

    def __init__(self, skeleton: AsfSkeleton, name: str, geometry):
        super().__init__(geometry)
        self.skeleton, self.name = skeleton, name

    def __missing__(self, bone):
        raise MocapFormatError(self.skeleton.path, None, f"has no bone '{bone}', on which the {self.name} marker set "
                                                         f"is placed (a CMU skeleton's bone names)")


def marker_set(skeleton: AsfSkeleton, name: str) -> list[_core.Marker]:
    """The markers of MARKER_SETS[name] placed on the skeleton (computed from its rest geometry), in the set's
    order."""
    if name not in MARKER_SETS:
        raise MarkerSetError(f"no marker set named '{name}' (known: {', '.join(MARKER_SETS)})")
    geometry = _PlacedOn(skeleton, name, rest_geometry(skeleton))
    left, up, forward = body_axes(geometry)

    def marker(name, link, world):
        start = geometry[link][0] if link != ROOT else np.zeros(3)
        offset = axis_frame(skeleton, link).T @ (world - start)
        return _core.Marker(name, link, offset, 1.0, _placement_prior(name))

    def along(link, where):
        start, end = geometry[link]
        return start + where * (end - start)

    hips = (geometry["lhipjoint"][1] + geometry["rhipjoint"][1]) / 2
    inter_asis = (geometry["lhipjoint"][1] - hips) @ left / 0.36
    markers = []
    for full in MARKER_SETS[name]:
        side, sign, suffix = full[0], 1.0 if full[0] == "L" else -1.0, full[1:]
        if (suffix in _PELVIS and side in "LR") or full == "SACR":
            l, u, f = _PELVIS[suffix] if full != "SACR" else _SACRUM
            markers.append(marker(full, ROOT, hips + inter_asis * (sign * l * left + u * up + f * forward)))
        elif suffix == "ELB" and side in "LR":
            link = side.lower() + "humerus"
            markers.append(marker(full, link, _lateral_epicondyle(skeleton, geometry, side.lower())))
        elif suffix in _KEYPOINT_SIDE and side in "LR":
            bone, where, l, u, f = _KEYPOINT_SIDE[suffix]
            link = "head" if bone == "head" else side.lower() + bone
            markers.append(marker(full, link, along(link, where) + sign * l * left + u * up + f * forward))
        elif full == "Nose":
            bone, where, l, u, f = _KEYPOINT_NOSE
            markers.append(marker(full, bone, along(bone, where) + l * left + u * up + f * forward))
        elif full == "Neck":
            markers.append(marker(full, "thorax", (geometry["lclavicle"][1] + geometry["rclavicle"][1]) / 2))
        elif full == "MidHip":
            markers.append(marker(full, ROOT, hips))
        elif suffix in _SIDE and side in "LR":
            bone, where, l, u, f = _SIDE[suffix]
            link = "head" if bone == "head" else side.lower() + bone
            markers.append(marker(full, link, along(link, where) + sign * l * left + u * up + f * forward))
        else:
            bone, where, l, u, f, *rides_on = _TRUNK[full]
            markers.append(marker(full, rides_on[0] if rides_on else bone,
                                  along(bone, where) + l * left + u * up + f * forward))
    return markers


def default_marker_set(skeleton: AsfSkeleton) -> list[_core.Marker]:
    """34 markers placed like a standard full-body set (head, trunk, shoulders, elbows, wrists, hands, pelvis,
    thighs, knees, shins, ankles, heels, toes), computed from the skeleton's rest geometry."""
    return marker_set(skeleton, DEFAULT_MARKER_SET)


def choose_marker_set(names) -> str:
    """The set of MARKER_SETS that the names (a file's marker labels) match best: the most of its markers found,
    then the fewest of its markers missing (a file of primctl's own 34 markers is also all of Plug-in Gait's but
    five), then the order of MARKER_SETS. Names are compared ignoring case."""
    have = {str(n).casefold() for n in names}

    def rank(item):
        order, (name, members) = item
        found = sum(1 for m in members if m.casefold() in have)
        return (found, found - len(members), -order)

    return max(enumerate(MARKER_SETS.items()), key=rank)[1][0]
