"""Subjects for the marker path's tests and benchmarks: stand-ins for the lab marker-set presets (issue 13, part A, on another branch): the CMU 41-marker set and the
Vicon Plug-in Gait full-body set on the shipped subject-86 model, as marker-set TOML files, so that calibration
and IK on real captures can be tested and measured before the presets land. Placed like
primctl.kinematics.markerset.default_marker_set (from the skeleton's rest geometry), with the markers the shipped
34-marker set lacks (upper arm, forearm, fifth metatarsal, the asymmetric back marker) added; generic, like any
preset: calibration is what fits them to a subject.

    python tests/py/helpers/lab_markers.py cmu41|pig OUT.toml
"""

from __future__ import annotations

import sys

import numpy as np

from primctl import _core, data
from primctl.kinematics.asf_urdf import axis_frame
from primctl.kinematics.body import Body
from primctl.kinematics.markerset import body_axes, default_marker_set, rest_geometry, write_marker_set
from primctl.mocap import read_asf

# The shipped set's names as each lab set spells them.
RENAMED = {"cmu41": {"ASI": "FWT", "PSI": "BWT", "TIB": "SHN"}, "pig": {}}
# (name, link, where along the bone, left, up, forward in metres; L/R mirrored); the back marker is one-sided.
EXTRA_SIDED = [("UPA", "humerus", 0.5, 0.045, 0.0, -0.02), ("FRM", "radius", 0.5, 0.04, 0.0, -0.02)]
EXTRA_SIDED_FOOT = [("MT5", "foot", 0.75, 0.04, -0.01, 0.0)]
BACK = {"cmu41": "RBAC", "pig": "RBAK"}
# Both labs' pelvis is the plane of its four markers (front: FWT / ASI, back: BWT / PSI), the root's horizontal
# plane; the shipped set tilts it (its back markers 3 cm higher), which shows as hip flexion.
PELVIS = [("ASI", 0.12, 0.0, 0.10), ("PSI", 0.05, 0.0, -0.10)]  # left, up, forward from the root


def lab_marker_set(kind: str) -> list[_core.Marker]:
    if kind not in RENAMED:
        raise ValueError(f"unknown lab marker set {kind!r} (known: {', '.join(RENAMED)})")
    skeleton = read_asf(data.CMU / "86.asf")
    geometry = rest_geometry(skeleton)
    left, up, forward = body_axes(geometry)

    def placed(name, link, where, l, u, f):
        start, end = geometry[link]
        world = start + where * (end - start) + l * left + u * up + f * forward
        return _core.Marker(name, link, axis_frame(skeleton, link).T @ (world - start), 1.0)

    markers = []
    pelvis = {side + name: (sign * l, u, f) for side, sign in (("L", 1.0), ("R", -1.0)) for name, l, u, f in PELVIS}
    for m in default_marker_set(skeleton):
        if m.name in pelvis:
            l, u, f = pelvis[m.name]
            m = _core.Marker(m.name, m.link, l * left + u * up + f * forward, m.weight)
        side, base = (m.name[0], m.name[1:]) if m.name[0] in "LR" and m.name[1:] in RENAMED[kind] else ("", m.name)
        markers.append(_core.Marker(side + RENAMED[kind].get(base, base), m.link, m.offset, m.weight))
    extras = EXTRA_SIDED + (EXTRA_SIDED_FOOT if kind == "cmu41" else [])
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for name, bone, where, l, u, f in extras:
            markers.append(placed(side + name, side.lower() + bone, where, sign * l, u, f))
    markers.append(placed(BACK[kind], "thorax", 0.3, -0.08, 0.0, -0.09))
    return markers


def unlike_subject(body: Body, seed: int = 5, away_m: float = 0.02) -> Body:
    """A subject unlike `body`: every marker up to `away_m` from the set's place (each coordinate), thighs 7 %
    longer (the test and benchmark subject whose truth is known)."""
    rng = np.random.default_rng(seed)
    markers = [_core.Marker(m.name, m.link, np.asarray(m.offset) + rng.uniform(-away_m, away_m, 3), m.weight)
               for m in body.model.markers]
    links = list(body.model.link_names)
    scales = np.ones(len(links))
    for link in ("lfemur", "rfemur"):
        scales[links.index(link)] = 1.07
    model = body.model.scaled(scales)
    model.set_markers(markers)
    return Body(model=model, source="unlike subject", urdf=body.urdf)


def write_lab_marker_set(kind: str, path) -> None:
    markers = lab_marker_set(kind)
    write_marker_set(markers, path, f"{kind} markers on the shipped subject-86 model (generic placement), "
                                    f"{len(markers)} markers.")


if __name__ == "__main__":
    write_lab_marker_set(sys.argv[1], sys.argv[2])
