"""A calibrated subject: a body model and its marker set fitted to one person by `primctl calibrate` (the fit
itself is the core's, _core.calibrate: cpp/include/primctl/kinematics/calibration.hpp), kept as a folder that
`--subject` names:

    SUBJECT/model.urdf         the body model with the subject's segment lengths (joint origins and bones scaled)
    SUBJECT/markers.toml       the marker set with the offsets fitted in their links
    SUBJECT/calibration.json   how it was made: trial, frames, marker errors before and after, segment scales
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import warnings
import xml.etree.ElementTree as ET

import numpy as np

from primctl import _core
from primctl.kinematics.body import Body, load_body
from primctl.kinematics.fitting import error_stats
from primctl.kinematics.markerset import MarkerSetError, marker_set_text
from primctl.kinematics.urdf_text import parse_urdf
from primctl.mocap.errors import InputWarning
from primctl.outputs import atomic_output
from primctl.printable import shown

MODEL_FILE = "model.urdf"
MARKERS_FILE = "markers.toml"
SUMMARY_FILE = "calibration.json"


def _scaled_xyz(element, scale: float) -> None:
    origin = element.find("origin") if element is not None else None
    if origin is not None and origin.get("xyz"):
        xyz = np.array([float(v) for v in origin.get("xyz").split()]) * scale
        origin.set("xyz", " ".join(f"{v:.12g}" for v in xyz))


def scaled_urdf(urdf: str, link_scales: dict[str, float], origins: dict[str, np.ndarray] | None = None,
                limits: dict[str, tuple[float, float]] | None = None) -> str:
    """The URDF text with BodyModel.scaled's geometry: every joint whose parent is link l moved to
    link_scales[l] times its place, and l's cylinder (the bone drawn to its children) as much longer; then the
    joints of the links in `origins` (child link -> xyz in the parent's frame, metres: the joints a calibration
    placed, BodyModel.with_origins) moved there, and the joints in `limits` (joint -> (lower, upper), radians: a
    foot's joint whose markers the calibration turned) given those limits."""
    root = parse_urdf(urdf)
    origins = origins or {}
    for joint in root.iter("joint"):
        if joint.get("name") in (limits or {}) and joint.find("limit") is not None:
            lower, upper = limits[joint.get("name")]
            joint.find("limit").set("lower", f"{float(lower):.12g}")
            joint.find("limit").set("upper", f"{float(upper):.12g}")
        parent, child = joint.find("parent"), joint.find("child")
        scale = link_scales.get(parent.get("link"), 1.0) if parent is not None else 1.0
        if child is not None and child.get("link") in origins and joint.find("origin") is not None:
            joint.find("origin").set("xyz", " ".join(f"{float(v):.12g}" for v in origins[child.get("link")]))
        elif scale != 1.0:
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
    placed: dict[str, list[float]] = dataclasses.field(default_factory=dict)  # joints placed by a landmark
    landmarks: dict = dataclasses.field(default_factory=dict)  # the joint centres used: how, and their fit
    feet: dict = dataclasses.field(default_factory=dict)  # foot link -> how its pitch was set (foot_frames)
    elbows: dict = dataclasses.field(default_factory=dict)  # the elbow markers' rule and their place along the axis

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
                # Markers no frame of the trial saw: where the generic set places them.
                "markers_not_fitted": [n for n, e in zip(names, r.marker_error_before_mm) if not np.isfinite(e)],
                **({"joint_centres": self.landmarks, "placed_joints_m": self.placed} if self.landmarks else {}),
                **({"foot_frames": self.feet} if self.feet else {}),
                **({"elbow_markers": self.elbows} if self.elbows else {}),
                "marker_moved_mm": {m.name: round(1e3 * float(np.linalg.norm(np.asarray(m.offset) -
                                                                             np.asarray(g.offset))), 1)
                                    for m, g in zip(r.markers, source.model.markers)}}


# The bones a static trial holds at the model's zero pose (a person standing upright, feet forward; CMU's ASF rest
# pose): legs, spine and neck. The arms are left out: a static trial holds them out, down or bent at the
# elbows, as the lab asks.
STANDING_BONES = ("lfemur", "ltibia", "lfoot", "ltoes", "rfemur", "rtibia", "rfoot", "rtoes", "lowerback",
                  "upperback", "thorax", "lowerneck", "upperneck", "head")


def standing_joints(joint_names) -> np.ndarray:
    """1 for each joint `<bone>_<dof>` of STANDING_BONES, 0 for the others (calibrate's standing_joints)."""
    return np.array([1.0 if name.rsplit("_", 1)[0] in STANDING_BONES else 0.0 for name in joint_names])


# Plug-in Gait's subject measurements (the C3D file's PROCESSING parameters, as Vicon Nexus writes them) that the
# joint centres use: (parameter, field of _core.LegMeasurements / _core.ArmMeasurements) per side.
_LEG_MEASUREMENTS = (("LEGLENGTH", "leg_length_mm"), ("ASISTROCANTERDISTANCE", "asis_trochanter_mm"),
                     ("KNEEWIDTH", "knee_width_mm"), ("ANKLEWIDTH", "ankle_width_mm"))
_ARM_MEASUREMENTS = (("SHOULDEROFFSET", "shoulder_offset_mm"), ("ELBOWWIDTH", "elbow_width_mm"),
                     ("WRISTWIDTH", "wrist_width_mm"))
PELVIS_MARKERS = ("LASI", "RASI", "LPSI", "RPSI")
# Plug-in Gait's pelvis frame takes only the posterior spines' midpoint: a sacral marker stands for both.
SACRAL_MARKER = "SACR"
THORAX_MARKERS = ("C7", "T10", "CLAV", "STRN")


# What a measurement of a person can be (mm, either side): a value outside is a mistake of the file (metres for
# millimetres, a typo) and is not used, with a warning: the rule then goes on as without it.
PLAUSIBLE_MM = {"LEGLENGTH": (300.0, 1500.0), "ASISTROCANTERDISTANCE": (10.0, 250.0), "KNEEWIDTH": (40.0, 250.0),
                "ANKLEWIDTH": (30.0, 200.0), "INTERASISDISTANCE": (100.0, 500.0), "MARKERDIAMETER": (3.0, 50.0),
                "SHOULDEROFFSET": (10.0, 200.0), "ELBOWWIDTH": (30.0, 250.0), "WRISTWIDTH": (20.0, 200.0)}


def _measured(parameters: dict[str, float] | None, source: str | None = None):
    """name -> the measurement in mm, 0 when missing or 0 (not measured, as Vicon Nexus writes it); a value that is
    not a number in PLAUSIBLE_MM's range is not used either, with an InputWarning naming it."""
    parameters = {k.upper(): v for k, v in (parameters or {}).items()}

    def measured(name):
        value = parameters.get(name)
        if value is None or value == 0:
            return 0.0
        low, high = PLAUSIBLE_MM.get(name[1:] if name[:1] in "LR" and name[1:] in PLAUSIBLE_MM else name,
                                     (0.0, np.inf))
        if not (np.isfinite(value) and low <= value <= high):
            warnings.warn(InputWarning(f"{shown(source or 'the trial')}: PROCESSING:{name} = {value:g} mm is not a "
                                       f"person's ({low:g} to {high:g} mm): not used"), stacklevel=2)
            return 0.0
        return float(value)
    return measured


def _centre_settings(settings, measurement_type, fields, parameters, source=None):
    """settings (a _core.LegCentreSettings or ArmCentreSettings) given the marker diameter and each side's
    measurements of `fields` from the trial's parameters."""
    measured = _measured(parameters, source)
    if measured("MARKERDIAMETER"):
        settings.marker_diameter_mm = measured("MARKERDIAMETER")
    for side, attribute in (("L", "left"), ("R", "right")):
        own = measurement_type()
        for parameter, field in fields:
            setattr(own, field, measured(side + parameter))
        setattr(settings, attribute, own)
    return settings


def leg_centre_settings(parameters: dict[str, float] | None, source: str | None = None) -> _core.LegCentreSettings:
    """The core's LegCentreSettings from a trial's subject measurements ({NAME: mm}, upper case, as
    c3d_file.read_subject_measurements gives them; missing, 0 or implausible: not measured; source: the trial,
    for the warnings)."""
    settings = _centre_settings(_core.LegCentreSettings(), _core.LegMeasurements, _LEG_MEASUREMENTS, parameters,
                                source)
    settings.inter_asis_mm = _measured(parameters, source)("INTERASISDISTANCE")
    return settings


def arm_centre_settings(parameters: dict[str, float] | None, source: str | None = None) -> _core.ArmCentreSettings:
    """The core's ArmCentreSettings from a trial's subject measurements (as leg_centre_settings)."""
    return _centre_settings(_core.ArmCentreSettings(), _core.ArmMeasurements, _ARM_MEASUREMENTS, parameters, source)


def hip_centre_landmarks(body: Body, positions: np.ndarray, measurements: dict[str, float] | None,
                         source: str | None = None):
    """The hip joint centres of a static trial as landmarks for the core's calibrate (Plug-in Gait's rule from the
    pelvis markers and the subject's measurements, _core.leg_centres): ([Marker], frames (n, 2, 3), summary), or
    None when the marker set lacks the pelvis markers or the knee markers (whose link's origin is the hip)."""
    names = body.marker_names
    links = {m.name: m.link for m in body.model.markers}
    pelvis_names = list(PELVIS_MARKERS)
    if SACRAL_MARKER in links and not {"LPSI", "RPSI"} <= links.keys():
        pelvis_names[2:] = [SACRAL_MARKER, SACRAL_MARKER]
    if any(n not in links for n in pelvis_names + ["LKNE", "RKNE"]):
        return None
    settings = leg_centre_settings(measurements, source)
    nan = np.full(positions.shape[:1] + (3,), np.nan)
    pelvis = [positions[:, names.index(n)] for n in pelvis_names]
    points, frames = [], []
    for side, left, leg in (("L", True, settings.left), ("R", False, settings.right)):
        legs = [positions[:, names.index(side + n)] if side + n in links else nan for n in ("THI", "KNE", "TIB", "ANK")]
        centres = _core.leg_centres(np.ascontiguousarray(np.stack(pelvis + legs, axis=1)), left, settings)
        points.append(_core.Marker(side + "HJC", links[side + "KNE"], np.zeros(3), 1.0, 1.0))
        frames.append(centres[:, 0])
    # The core takes each side's rule from its own leg length.
    rules = ["Davis et al. 1991 as Plug-in Gait (leg length measured)" if leg.leg_length_mm > 0 else
             "Harrington et al. 2007 (pelvis width and depth; no leg length measured)"
             for leg in (settings.left, settings.right)]
    rule = rules[0] if rules[0] == rules[1] else f"left: {rules[0]}; right: {rules[1]}"
    return points, np.ascontiguousarray(np.stack(frames, axis=1)), {"hip_rule": rule}


# A joint centre is placed only when the trial's markers give it in at least this share of its frames: a static
# trial stands still in view, and a centre seen in a few frames only (its markers occluded) would move its joint on
# those alone.
MIN_CENTRE_SHARE = 0.5


# The markers whose link's origin is each arm centre: the shoulder centre is the joint of the upper arm (the elbow
# marker's link), the elbow centre that of the forearm (the forearm wand's), the wrist centre that of the hand
# (the finger marker's).
_ARM_CENTRE_LINKS = (("SJC", "ELB"), ("EJC", "FRM"), ("WJC", "FIN"))
# The arm centres a static calibration places by default: the elbow and the wrist. Plug-in Gait's shoulder centre
# is a fixed offset below the acromion marker, which rides on the scapula: in a static pose with the arms held out
# the scapula is turned up, and that offset does not hold for the arms down (docs/kinematics.md: pig_movement
# 13.2 mm median with the elbows and wrists, 15.8 with the shoulders too or with neither).
ARM_CENTRES = ("EJC", "WJC")


def arm_centre_landmarks(body: Body, positions: np.ndarray, measurements: dict[str, float] | None,
                         centres: tuple[str, ...] = ARM_CENTRES, source: str | None = None):
    """The arm centres named in `centres` (SJC, EJC, WJC: shoulder, elbow, wrist) of a static trial as landmarks
    for the core's calibrate (Plug-in Gait's upper-body rules from the thorax and arm markers and the subject's
    measurements, _core.arm_centres): ([Marker], frames (n, k, 3), summary), or None when the marker set lacks the
    thorax markers or gives none of them. An arm's centres are left out when it lacks SHO, ELB, WRA or WRB; a
    centre when the marker naming its link is missing or does not sit on a link below the previous centre's."""
    names = body.marker_names
    links = {m.name: m.link for m in body.model.markers}
    if any(n not in links for n in THORAX_MARKERS):
        return None
    model = body.model
    link_names = model.link_names

    def below(link, ancestor):
        k, top = link_names.index(link), link_names.index(ancestor)
        while k > 0 and k != top:
            k = model.parent_link(k)
        return k == top and link != ancestor

    settings = arm_centre_settings(measurements, source)
    thorax = [positions[:, names.index(n)] for n in THORAX_MARKERS]
    points, frames, used = [], [], {}
    for side, left in (("L", True), ("R", False)):
        if any(side + n not in links for n in ("SHO", "ELB", "WRA", "WRB")):
            continue
        arm = [positions[:, names.index(side + n)] for n in ("SHO", "ELB", "WRA", "WRB")]
        estimated = _core.arm_centres(np.ascontiguousarray(np.stack(thorax + arm, axis=1)), left, settings)
        previous = None
        for k, (centre, marker) in enumerate(_ARM_CENTRE_LINKS):
            link = links.get(side + marker)
            if link is None or (previous is not None and not below(link, previous)):
                break
            previous = link
            if centre in centres:
                points.append(_core.Marker(side + centre, link, np.zeros(3), 1.0, 1.0))
                frames.append(estimated[:, k])
                used[side + centre] = link
    if not points:
        return None
    measured = any(getattr(getattr(settings, s), f) > 0 for s in ("left", "right") for _, f in _ARM_MEASUREMENTS)
    rule = "Plug-in Gait's upper body (" + ("the file's shoulder offsets and elbow and wrist widths" if measured
                                            else "no measurements: adults' typical") + ")"
    return points, np.ascontiguousarray(np.stack(frames, axis=1)), {"arm_rule": rule, "arm_links": used}


# The elbow marker, on the lateral epicondyle, and the forearm bone whose joint is the elbow's hinge (a CMU skeleton's).
ELBOW_MARKER, FOREARM = "ELB", "radius"


def elbow_hinge_markers(body: Body, measurements: dict[str, float] | None, source: str | None = None):
    """The elbow markers as the core's HingeMarkers (calibrate holds each at Plug-in Gait's distance from the elbow's
    centre along the flexion axis: half the elbow's width, the trial's measurement or the adults' typical, plus the
    marker's radius) and the rule's summary; ([], summary) when the set has no elbow marker or the model no forearm."""
    settings = arm_centre_settings(measurements, source)
    links = set(body.model.link_names)
    hinges = [_core.HingeMarker(side + ELBOW_MARKER, side.lower() + FOREARM,
                                _core.elbow_marker_distance(settings, left))
              for side, left in (("L", True), ("R", False))
              if side + ELBOW_MARKER in body.marker_names and side.lower() + FOREARM in links]
    measured = [getattr(settings, s).elbow_width_mm > 0 for s in ("left", "right")]
    width = ("the file's elbow widths" if all(measured) else "the adults' typical elbow width" if not any(measured)
             else "the file's elbow width on one side, the adults' typical on the other")
    rule = (f"Plug-in Gait's elbow centre ({width}): each elbow marker held half the width plus the marker's radius "
            f"from the elbow's centre along the flexion axis" if hinges else
            f"none: the marker set has no {ELBOW_MARKER} markers or the model no {FOREARM} links")
    return hinges, {"elbow_rule": rule}


def hinge_summary(fits) -> dict:
    """{marker: {"given_mm", "fitted_mm"} or {"not applied": why}} of the core's HingeMarkerFits."""
    return {f.marker: ({"given_mm": round(float(f.given_mm), 1), "fitted_mm": round(float(f.fitted_mm), 1)}
                       if not f.reason else {"not applied": f.reason}) for f in fits}


# The markers whose line gives a foot's pitch (Plug-in Gait's plantarflexion offset: the heel marker placed at the
# height of the toe marker, over the second metatarsal head), per side.
FOOT_MARKERS = ("HEE", "TOE")


def foot_markers(body: Body) -> list[tuple[str, str]]:
    """(heel, toe) of each side whose marker set has both (the core's calibrate sets that foot's pitch from
    them, align_foot)."""
    names = set(body.marker_names)
    return [(side + FOOT_MARKERS[0], side + FOOT_MARKERS[1]) for side in "LR"
            if all(side + n in names for n in FOOT_MARKERS)]


def foot_summary(feet) -> dict:
    """{foot link: {"turned_deg": angle} or {"not turned": why}} of the core's FootFrames."""
    return {f.link: ({"turned_deg": round(float(f.turned_deg), 2)} if np.isfinite(f.turned_deg) else
                     {"not turned": f.reason}) for f in feet}


def calibrate_body(body: Body, positions: np.ndarray, settings: _core.CalibrationSettings,
                   ik: _core.IkSettings, static: bool = False, measurements: dict[str, float] | None = None,
                   hip_centres: bool = True, arm_centres: tuple[str, ...] = ARM_CENTRES,
                   source: str | None = None, foot_frames: bool = True) -> Calibration:
    """Fits `body` (its model and marker set) to a trial, positions (n, M, 3) metres in its marker order. static:
    the trial is a standing pose: legs, spine and neck held toward the zero pose
    (settings.standing_prior_mm_per_deg), and, when the set has Plug-in Gait's markers, the hip joints placed in
    the pelvis at the hip centres Plug-in Gait's rule gives (hip_centre_landmarks) and the joints of the arm
    centres named in `arm_centres` (arm_centre_landmarks: by default the elbows and the wrists) at its arm
    centres; `measurements`: the trial's subject measurements, c3d_file.read_subject_measurements; hip_centres
    False, arm_centres (): without those. A centre the trial's markers give in fewer than MIN_CENTRE_SHARE of its
    frames is not placed (an InputWarning and the summary say so); source: the trial, for the warnings.
    foot_frames: each foot's pitch set from its heel and toe markers (foot_markers: the heel-to-toe line square to
    the shank at the zero pose, as Plug-in Gait's plantarflexion offset), False: as fitted. In every trial, static
    or not, the elbow markers are held at Plug-in Gait's distance from the elbow's centre along its flexion axis
    (elbow_hinge_markers, with the elbow widths of `measurements` when it has them;
    settings.hinge_marker_prior_frames 0: not)."""
    seen_markers = np.isfinite(positions).all(axis=2).any(axis=0)
    unseen = [name for name, seen in zip(body.marker_names, seen_markers) if not seen]
    if unseen:
        # Nothing pins them: they keep the body's places while the markers around them move to the person's.
        warnings.warn(InputWarning(
            f"{shown(source or 'the trial')}: {', '.join(unseen)} {'has' if len(unseen) == 1 else 'have'} no "
            f"position in any of the {len(positions)} frames: left where the {shown(body.marker_set or 'body')} set "
            f"places {'it' if len(unseen) == 1 else 'them'}, not fitted to this subject"), stacklevel=2)
    standing = standing_joints(body.joint_names) if static else np.zeros(0)
    hips = hip_centre_landmarks(body, positions, measurements, source) if static and hip_centres else None
    arms = arm_centre_landmarks(body, positions, measurements, arm_centres, source) if static and arm_centres else None
    found = [centres for centres in (hips, arms) if centres is not None]
    landmarks = [point for points, _, _ in found for point in points]
    landmark_frames = np.concatenate([f for _, f, _ in found], axis=1) if found else np.zeros((len(positions), 0, 3))
    rule = {key: value for _, _, summary in found for key, value in summary.items()}
    if static and hip_centres and hips is None:
        rule["hip_rule"] = (f"none: the marker set has not Plug-in Gait's pelvis and knee markers "
                            f"({', '.join(PELVIS_MARKERS)} or {SACRAL_MARKER} for the last two, LKNE, RKNE)")
    if static and arm_centres and arms is None:
        rule["arm_rule"] = (f"none: the marker set has not Plug-in Gait's thorax and arm markers "
                            f"({', '.join(THORAX_MARKERS)}, SHO, ELB, WRA, WRB, FRM, FIN)")
    seen = np.isfinite(landmark_frames).all(axis=2).sum(axis=0)
    kept = [k for k in range(len(landmarks)) if seen[k] >= MIN_CENTRE_SHARE * len(positions)]
    dropped = sorted(set(range(len(landmarks))) - set(kept))
    for k in dropped:
        rule[landmarks[k].name] = {"not placed": f"its markers give it in {seen[k]} of {len(positions)} frames"}
    for key, names in (("hip_rule", ("LHJC", "RHJC")), ("arm_rule", tuple(rule.get("arm_links", ())))):
        if key in rule and not rule[key].startswith("none") and not any(landmarks[k].name in names for k in kept):
            rule[key] = "none placed: " + rule[key]
    if dropped:
        warnings.warn(InputWarning(
            f"{shown(source or 'the trial')}: joint centres not placed (their markers give them in fewer than "
            f"{MIN_CENTRE_SHARE:.0%} of the {len(positions)} frames): "
            + ", ".join(f"{landmarks[k].name} ({seen[k]} frames)" for k in dropped)), stacklevel=2)
    landmarks = [landmarks[k] for k in kept]
    landmark_frames = np.ascontiguousarray(landmark_frames[:, kept]) if landmarks else None
    hinges, elbow_rule = elbow_hinge_markers(body, measurements, source)
    if settings.hinge_marker_prior_frames == 0:
        elbow_rule = {"elbow_rule": "off (calibration.hinge_marker_prior_frames is 0)"}
    result = _core.calibrate(body.model, np.ascontiguousarray(positions, dtype=np.float64), settings, ik, standing,
                             landmarks, landmark_frames, foot_markers(body) if foot_frames else [], hinges)
    links = body.model.link_names
    scales = {links[k]: float(s) for k, s in enumerate(result.link_scales) if s != 1.0}
    # The joints the fit placed rather than scaled (a hip centre's): written to the URDF as they are.
    scaled_origin = [result.link_scales[body.model.parent_link(k)] * np.asarray(body.model.origin_in_parent(k))
                     for k in range(1, len(links))]
    placed = {links[k]: [float(v) for v in result.link_origins[:, k]] for k in range(1, len(links))
              if np.linalg.norm(result.link_origins[:, k] - scaled_origin[k - 1]) > 1e-9}
    model = _core.calibrated_model(body.model, result)
    given = zip(body.model.joint_names, body.model.lower_limits, body.model.upper_limits, result.lower_limits,
                result.upper_limits)
    limits = {name: (low, high) for name, was_low, was_high, low, high in given if (low, high) != (was_low, was_high)}
    urdf = scaled_urdf(body.urdf, scales, {link: np.array(xyz) for link, xyz in placed.items()}, limits)
    summary = {**rule, **{m.name: {"fit_mm": round(float(e), 2) if np.isfinite(e) else None}
                          for m, e in zip(landmarks, result.landmark_error_after_mm)}}
    return Calibration(body=Body(model=model, source=body.source, urdf=urdf, marker_set=body.marker_set), result=result,
                       link_scales=scales, placed=placed, landmarks=summary, feet=foot_summary(result.feet),
                       elbows={**elbow_rule, **hinge_summary(result.hinge_markers)})


def subject_files(folder) -> list[str]:
    """The files of a subject folder (inputs of a command that takes --subject, outputs of calibrate -o)."""
    folder = os.fspath(folder)
    return [os.path.join(folder, name) for name in (MODEL_FILE, MARKERS_FILE, SUMMARY_FILE)]


def write_subject(folder, calibration: Calibration, summary: dict) -> None:
    """Writes the subject folder (made if needed): its three files are all written before any replaces the old one,
    so that a write that fails (a disk full) leaves the old three together, never a new model with old markers."""
    folder = os.fspath(folder)
    os.makedirs(folder, exist_ok=True)
    markers = marker_set_text(calibration.result.markers,
                              f"Calibrated on {summary['trial']} frames {summary['frames'][0]}:{summary['frames'][1]} "
                              f"(primctl calibrate). Offsets in link frames, metres.")
    with contextlib.ExitStack() as files:
        model, marker_file, summary_file = (files.enter_context(atomic_output(os.path.join(folder, name)))
                                            for name in (MODEL_FILE, MARKERS_FILE, SUMMARY_FILE))
        model.write(calibration.body.urdf)
        marker_file.write(markers)
        _dump_summary(summary, summary_file)


def _dump_summary(summary: dict, handle) -> None:
    json.dump(summary, handle, indent=1)
    handle.write("\n")


def write_summary(folder, summary: dict) -> None:
    """Writes (replaces) the subject folder's calibration.json."""
    with atomic_output(os.path.join(os.fspath(folder), SUMMARY_FILE)) as handle:
        _dump_summary(summary, handle)


def load_subject(folder) -> Body:
    """The calibrated subject in `folder` (written by primctl calibrate)."""
    folder = os.fspath(folder)
    missing = [name for name in (MODEL_FILE, MARKERS_FILE) if not os.path.isfile(os.path.join(folder, name))]
    if missing:
        raise MarkerSetError(f"{folder}: not a calibrated subject (no {' or '.join(missing)}; primctl calibrate "
                             f"writes one)")
    return load_body(os.path.join(folder, MODEL_FILE), os.path.join(folder, MARKERS_FILE))
