"""A motion capture file as an input: joint angles (AMC, BVH), C3D markers, or the virtual markers of a
joint-angle file on a body model. The formats are read by primctl.mocap; this composes them."""

from __future__ import annotations

import os

import numpy as np

from primctl.data import CMU
from primctl.kinematics.body import MARKER_SET_FILES, marker_set_shown, motion_configurations
from primctl.kinematics.fitting import mirrored_fit
from primctl.kinematics.lab_frame import BODY_SPAN_RANGE_M, marker_span, resolve_up_axis, shown_span, to_model_frame
from primctl.kinematics.virtual import Imperfections, virtual_markers
from primctl.mocap import MocapFormatError, read_asf, read_motion
from primctl.mocap.c3d_file import BEYOND, MAX_COORDINATE_M, check_label_map, mapped_names, match_markers
from primctl.mocap.captures import is_marker_capture, read_marker_points, units_field
from primctl.mocap.errors import warn_input
from primctl.pipeline.segmentation import ik_channel_names
from primctl.sources.markers import MarkerOptions


def _check_body_size(path: str, recording, units: list[str]) -> None:
    """A warning naming the file and its unit (C3D's POINT:UNITS, TRC's Units) when its set's markers (a
    MarkerRecording, metres) span less than or more than a person can (lab_frame.marker_span, BODY_SPAN_RANGE_M),
    or when most of their samples lie beyond MAX_COORDINATE_M of the lab's origin (read as gaps: millimetres under
    "m" leave no frame to take a span of)."""
    stated = f"{units_field(path)} is '{', '.join(sorted(set(units))) or 'mm'}'"
    unit = "its positions are likely in another unit than the file says, and no fit of a body to them means anything"
    samples = len(recording) * len(recording.found)
    beyond = recording.gaps.get(BEYOND, 0)
    if 2 * beyond > samples - sum(recording.gaps.values()) + beyond:  # most of the samples the file gives
        warn_input(path, None, f"{beyond} of the set's {samples} marker samples lie beyond {MAX_COORDINATE_M:g} m of "
                               f"the lab's origin and are read as gaps ({stated}): {unit}")
        return
    span = marker_span(recording.positions)
    low, high = BODY_SPAN_RANGE_M
    if span is not None and not low <= span <= high:
        warn_input(path, None, f"the set's markers span {shown_span(span)} (the median over its frames; {stated}), a "
                               f"person's 1 to 2.5 m: {unit}")


class Recording:
    """One input file, as the learner and the replay see it: joint angles (`motion`), or markers (`markers`,
    frames x markers x 3 metres in the model's frame, NaN where occluded, solved on `body` by the IK). A C3D
    file without a body given gets the one `markers` makes for its labels; `marker_summary` says which set,
    which of its markers were found and missing, the lab's up axis and the gaps. frame_rate: an AMC file's (it
    does not say it; default CMU's 120 Hz)."""

    def __init__(self, path, markers: MarkerOptions, asf=None, body=None, frame_rate: float | None = None):
        self.path = os.fspath(path)
        self.first_frame = None  # a C3D file's number of its first frame (others: None, numbered from 0)
        self.markers = None
        self.marker_summary = None
        self.body = body
        lower = self.path.lower()
        if is_marker_capture(lower):
            self._read_c3d(markers)
            return
        if markers.virtual and lower.endswith(".bvh"):
            raise MocapFormatError(self.path, None, "virtual markers are placed on the URDF body model from AMC "
                                                    "joint angles; BVH has its own skeleton (give the AMC, or "
                                                    "the C3D or TRC markers)")
        motion = read_motion(self.path, skeleton=asf, frame_rate=frame_rate)
        self.name, self.frame_rate, self.frames = motion.name, motion.frame_rate, len(motion)
        if markers.virtual:
            skeleton = motion.skeleton or read_asf(CMU / "86.asf")
            configurations = motion_configurations(motion, self.body, skeleton)
            stream = virtual_markers(self.body, configurations, motion.frame_rate,
                                     Imperfections(noise_mm=markers.noise_mm, dropout=markers.dropout,
                                                   occlusion_frames=markers.occlusion_frames, seed=markers.seed))
            self.markers = stream.positions
            self.channel_names = ik_channel_names(self.body.joint_names)
        else:
            self.motion = motion
            self.channel_names = list(motion.channel_names)
        self.root_joint = getattr(motion, "root_joint", "root")

    def _read_c3d(self, markers: MarkerOptions) -> None:
        points = read_marker_points(self.path)
        label_map = markers.labels()
        chosen = self.body is None and markers.chooses_marker_set
        mapped = mapped_names(points, label_map)
        if self.body is None:
            self.body = markers.body(mapped)
        if label_map:  # (first: a label map's entry naming a label the file lacks is refused listing its labels)
            check_label_map(points, self.body.marker_names, label_map, markers.label_map)
        if chosen and not {name.casefold() for name in mapped} & {name.casefold() for name in self.body.marker_names}:
            # (the set chosen is then the smallest, which the file never asked for)
            names = ", ".join(points.names[:6]) + ("..." if len(points.names) > 6 else "")
            raise MocapFormatError(self.path, None, f"none of its {len(points.names)} labels ({names}) is a marker "
                                                    f"of a shipped marker set ({', '.join(MARKER_SET_FILES)}): give "
                                                    f"a label map naming a set's markers (--label-map), or a model "
                                                    f"and a marker set of your own (--model, --marker-set)")
        recording = match_markers(points, self.body.marker_names, label_map)
        _check_body_size(self.path, recording, points.units)
        up_axis, told_by = resolve_up_axis(markers.up_axis, recording.up_axis, self.body.model, recording.positions,
                                           self.path)
        self.markers = to_model_frame(recording.positions, up_axis)
        mirrored = mirrored_fit(self.body, self.markers)
        if mirrored is not None:
            warn_input(self.path, None, f"its markers fit the body far better with left and right swapped "
                                        f"({mirrored[1]:.0f} mm RMS against {mirrored[0]:.0f} mm): its L and R labels "
                                        f"name the other side (a label map swapping them, \"LASI\" = \"RASI\", ... "
                                        f"sets that right), or its lab frame is mirrored (left-handed, an axis "
                                        f"negated)")
        self.frame_rate, self.frames, self.name = recording.frame_rate, len(recording), recording.name
        self.first_frame = points.first_frame
        self.channel_names = ik_channel_names(self.body.joint_names)
        self.marker_summary = {
            "marker_set": marker_set_shown(self.body.marker_set), "chosen": "by its labels" if chosen else
            f"calibrated subject {markers.subject}" if markers.subject else "named",
            "found": recording.found, "missing": recording.missing, "not_in_set": recording.unmatched_labels,
            "prefix": recording.prefix, "extra_points": len(points.extra), "up_axis": up_axis, "up_axis_from": told_by,
            "gap_fraction": recording.gap_fraction(), "gaps": recording.gaps}

    def frames_said(self, frame: int | None = None, index: str = "") -> str:
        """Its frames as messages count them, "0..N-1", with a C3D file's own numbering where it has one ("; the
        file numbers them 695 to 1017"), and where `frame` of that numbering is (": its frame 700 is 5", the index
        written after `index`: "@" gives "@5", as show pose takes it)."""
        said = f"0..{self.frames - 1}"
        if self.first_frame is not None:
            last = self.first_frame + self.frames - 1
            where = (f": its frame {frame} is {index}{frame - self.first_frame}"
                     if frame is not None and self.first_frame <= frame <= last else "")
            said += f"; the file numbers them {self.first_frame} to {last}{where}"
        return said

    def marker_lines(self) -> list[str]:
        """What a run says of a C3D file's markers: the set and how it was chosen, the lab's up axis and the
        gaps; then the set's markers found, and missing, one line each ([] for other input)."""
        s = self.marker_summary
        if s is None:
            return []
        where = os.path.basename(self.path)
        total = len(s["found"]) + len(s["missing"])
        gaps = ", ".join(f"{count} {kind}" for kind, count in s["gaps"].items())
        extra = f"; {s['extra_points']} points that are not markers ignored" if s["extra_points"] else ""
        prefix = f"; label prefix '{s['prefix']}' stripped" if s["prefix"] else ""
        lines = [f"{where}: marker set {s['marker_set']} ({s['chosen']}): {len(s['found'])} of its {total} markers "
                 f"found; up axis {s['up_axis']} (from {s['up_axis_from']}); gaps {100 * s['gap_fraction']:.1f} % "
                 f"of the samples ({gaps}){prefix}{extra}",
                 f"{where}: found: {' '.join(s['found']) or 'none'}",
                 f"{where}: missing: {' '.join(s['missing']) or 'none'}"]
        if s["not_in_set"]:
            lines.append(f"{where}: markers not in the set (left out): {' '.join(s['not_in_set'])}")
        return lines
