"""A calibrated subject: a body model and its marker set fitted to one person by `primctl calibrate` (the fit
itself is the core's, _core.calibrate: cpp/include/primctl/kinematics/calibration.hpp), kept as a folder that
`--subject` names:

    SUBJECT/model.urdf         the body model with the subject's segment lengths (joint origins and bones scaled)
    SUBJECT/markers.toml       the marker set with the offsets fitted in their links
    SUBJECT/calibration.json   how it was made: trial, frames, marker errors before and after, segment scales
"""

from __future__ import annotations

import dataclasses
import json
import os
import xml.etree.ElementTree as ET

import numpy as np

from primctl import _core
from primctl.kinematics.body import Body, load_body
from primctl.kinematics.fitting import error_stats
from primctl.kinematics.markerset import MarkerSetError, write_marker_set
from primctl.outputs import atomic_output

MODEL_FILE = "model.urdf"
MARKERS_FILE = "markers.toml"
SUMMARY_FILE = "calibration.json"


def _scaled_xyz(element, scale: float) -> None:
    origin = element.find("origin") if element is not None else None
    if origin is not None and origin.get("xyz"):
        xyz = np.array([float(v) for v in origin.get("xyz").split()]) * scale
        origin.set("xyz", " ".join(f"{v:.12g}" for v in xyz))


def scaled_urdf(urdf: str, link_scales: dict[str, float]) -> str:
    """The URDF text with BodyModel.scaled's geometry: every joint whose parent is link l moved to
    link_scales[l] times its place, and l's cylinder (the bone drawn to its children) as much longer."""
    root = ET.fromstring(urdf)
    for joint in root.iter("joint"):
        parent = joint.find("parent")
        scale = link_scales.get(parent.get("link"), 1.0) if parent is not None else 1.0
        if scale != 1.0:
            _scaled_xyz(joint, scale)
    for link in root.iter("link"):
        scale = link_scales.get(link.get("name"), 1.0)
        if scale == 1.0:
            continue
        for visual in link.iter("visual"):
            _scaled_xyz(visual, scale)
            for cylinder in visual.iter("cylinder"):
                cylinder.set("length", f"{float(cylinder.get('length')) * scale:.6g}")
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


@dataclasses.dataclass
class Calibration:
    body: Body                          # the calibrated subject
    result: _core.CalibrationResult     # what the core fitted
    link_scales: dict[str, float]       # the scaled links (1 elsewhere)

    def summary(self, trial: str, frames: tuple[int, int], source: Body) -> dict:
        r = self.result
        names = [m.name for m in r.markers]

        def per_marker(errors):
            return {n: (None if not np.isfinite(e) else round(float(e), 2)) for n, e in zip(names, errors)}

        return {"trial": trial, "frames": list(frames), "fitted_frames": len(r.fitted_frames),
                "model": source.source, "rounds_median_mm": [round(v, 3) for v in r.round_median_mm],
                "marker_error_mm": {"before": error_stats(r.frame_error_before_mm),
                                    "after": error_stats(r.frame_error_after_mm)},
                "per_marker_error_mm": {"before": per_marker(r.marker_error_before_mm),
                                        "after": per_marker(r.marker_error_after_mm)},
                "segment_scales": {k: round(v, 4) for k, v in self.link_scales.items()},
                "marker_moved_mm": {m.name: round(1e3 * float(np.linalg.norm(np.asarray(m.offset) - np.asarray(g.offset))), 1)
                                    for m, g in zip(r.markers, source.model.markers)}}


# The bones a static trial holds at the model's zero pose (a person standing upright, feet forward; CMU's ASF rest
# pose): legs, spine and neck. The arms are left out: a static trial holds them out, down or bent at the
# elbows, as the lab asks.
STANDING_BONES = ("lfemur", "ltibia", "lfoot", "ltoes", "rfemur", "rtibia", "rfoot", "rtoes", "lowerback",
                  "upperback", "thorax", "lowerneck", "upperneck", "head")


def standing_joints(joint_names) -> np.ndarray:
    """1 for each joint `<bone>_<dof>` of STANDING_BONES, 0 for the others (calibrate's standing_joints)."""
    return np.array([1.0 if name.rsplit("_", 1)[0] in STANDING_BONES else 0.0 for name in joint_names])


def calibrate_body(body: Body, positions: np.ndarray, settings: _core.CalibrationSettings,
                   ik: _core.IkSettings, static: bool = False) -> Calibration:
    """Fits `body` (its model and marker set) to a trial, positions (n, M, 3) metres in its marker order. static:
    the trial is a standing pose (legs, spine and neck held toward the zero pose, settings.standing_prior_mm_per_deg)."""
    standing = standing_joints(body.joint_names) if static else np.zeros(0)
    result = _core.calibrate(body.model, np.ascontiguousarray(positions, dtype=np.float64), settings, ik, standing)
    links = body.model.link_names
    scales = {links[k]: float(s) for k, s in enumerate(result.link_scales) if s != 1.0}
    model = _core.calibrated_model(body.model, result)
    urdf = scaled_urdf(body.urdf, scales)
    return Calibration(body=Body(model=model, source=body.source, urdf=urdf, marker_set=body.marker_set), result=result, link_scales=scales)


def subject_files(folder) -> list[str]:
    """The files of a subject folder (inputs of a command that takes --subject, outputs of calibrate -o)."""
    folder = os.fspath(folder)
    return [os.path.join(folder, name) for name in (MODEL_FILE, MARKERS_FILE, SUMMARY_FILE)]


def write_subject(folder, calibration: Calibration, summary: dict) -> None:
    """Writes the subject folder (made if needed; its three files replaced whole)."""
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    with atomic_output(os.path.join(folder, MODEL_FILE)) as handle:
        handle.write(calibration.body.urdf)
    write_marker_set(calibration.result.markers, os.path.join(folder, MARKERS_FILE),
                     f"Calibrated on {summary['trial']} frames {summary['frames'][0]}:{summary['frames'][1]} "
                     f"(primctl calibrate). Offsets in link frames, metres.")
    write_summary(folder, summary)


def write_summary(folder, summary: dict) -> None:
    """Writes (replaces) the subject folder's calibration.json."""
    with atomic_output(os.path.join(os.fspath(folder), SUMMARY_FILE)) as handle:
        json.dump(summary, handle, indent=1)
        handle.write("\n")


def load_subject(folder) -> Body:
    """The calibrated subject in `folder` (written by primctl calibrate)."""
    folder = os.fspath(folder)
    missing = [name for name in (MODEL_FILE, MARKERS_FILE) if not os.path.isfile(os.path.join(folder, name))]
    if missing:
        raise MarkerSetError(f"{folder}: not a calibrated subject (no {' or '.join(missing)}; primctl calibrate "
                             f"writes one)")
    return load_body(os.path.join(folder, MODEL_FILE), os.path.join(folder, MARKERS_FILE))
