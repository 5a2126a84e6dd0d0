"""The commands about the body and pictures of it: `model from-asf` (an ASF skeleton as a URDF body model and its
marker set) and `show` (the tree, the graph, a primitive's motion or a recording's pose, drawn; a report's
segments as a timeline)."""

from __future__ import annotations

import os

import numpy as np

from primctl.commands.common import progress, refuse_overwriting_inputs
from primctl.commands.errors import CommandError
from primctl.commands.inputs import body_options, option_inputs, refuse_unused_options
from primctl.kinematics.asf_urdf import count_dofs, fixed_bones, skeleton_to_urdf
from primctl.kinematics.body import body_from_bvh, bvh_configurations, forward, load_body
from primctl.kinematics.bvh_urdf import LENGTH_WORDS, hierarchy_to_urdf, length_unit
from primctl.kb.generation import robot_of
from primctl.kb.reports import read_report_segments
from primctl.kinematics.robots import load_robot
from primctl.kinematics.markerset import DEFAULT_MARKER_SET, marker_set, write_marker_set
from primctl.kinematics.subject import load_subject
from primctl.mocap.captures import is_marker_capture
from primctl.mocap import read_asf, read_bvh
from primctl.outputs import atomic_output
from primctl.printable import shown
from primctl.tomlfile import is_finite_number
from primctl.view import show, timeline


def cmd_model_from_asf(args) -> int:
    refuse_overwriting_inputs([("skeleton", args.skeleton)], [("-o", args.output), ("--markers", args.markers)])
    if args.marker_set and not args.markers:
        raise CommandError("model from-asf: --marker-set names the set --markers writes; give --markers FILE.toml")
    skeleton = read_asf(args.skeleton)
    excluded = [] if args.full else fixed_bones(skeleton)
    urdf = skeleton_to_urdf(skeleton, excluded, name=args.name)  # whole before anything is written
    set_name = args.marker_set or DEFAULT_MARKER_SET
    markers = marker_set(skeleton, set_name) if args.markers else None
    with atomic_output(args.output) as handle:
        handle.write(urdf)
    dofs = count_dofs(skeleton, excluded)
    progress(f"wrote {args.output}: {len(skeleton.bones)} bones, {dofs} joints + a 6-DoF floating base = {dofs + 6} DoF"
             + (f" (fixed: {', '.join(excluded)}; --full keeps them)" if excluded else ""))
    if args.markers:
        write_marker_set(markers, args.markers,
                         f"{len(markers)} markers of the {set_name} set for {os.path.basename(args.output)}, placed "
                         "generically (a subject calibration fits them to a person).\nOffsets in link frames, metres.")
        progress(f"wrote {args.markers}: {len(markers)} markers ({set_name})")
    return 0


def cmd_model_from_bvh(args) -> int:
    refuse_overwriting_inputs([("recording", args.recording)], [("-o", args.output)])
    if not args.recording.lower().endswith(".bvh"):
        raise CommandError(f"model from-bvh: {shown(args.recording)} is not a BVH file (.bvh); an ASF skeleton is "
                           f"model from-asf's")
    hierarchy = read_bvh(args.recording).hierarchy
    urdf = hierarchy_to_urdf(hierarchy, name=args.name)  # whole before anything is written
    unit = length_unit(hierarchy)[0]
    body = body_from_bvh(hierarchy)  # the core reads it as every command will
    with atomic_output(args.output) as handle:
        handle.write(urdf)
    height = max(float(np.ptp(forward(body, bvh_configurations([], np.zeros((1, 0)), body))[0][0, :, 1, 3])), 0.0)
    dofs = len(body.joint_names)
    progress(f"wrote {args.output}: {len(hierarchy.joints)} joints of the file, {dofs} joints + a 6-DoF floating base "
             f"= {dofs + 6} DoF; lengths read as {LENGTH_WORDS[unit]} (the unit BVH does not state that makes the "
             f"skeleton {height:.2f} m tall at rest)"
             + ("; its axes are Z up (it is tallest along z, flat along y), read stood up in Y up"
                if hierarchy.stood_up_from == "z" else ""))
    return 0


def _body(args):
    """The body the pictures are drawn on (None: the shipped one) and the marker options of the recording: a model
    without markers draws primitives; a C3D pose without a model, set or subject named takes the shipped set its
    labels match."""
    if args.subject and (args.model or args.marker_set):
        raise CommandError(f"{args.command}: give --subject or --model/--marker-set, not both")
    markers = body_options(args)
    body = (load_subject(args.subject) if args.subject else load_body(args.model, args.marker_set) if args.model
            else markers.body() if args.marker_set else None)
    return body, markers


def _refuse_unused_body_options(args, drawn: str, names=("--marker-set", "--label-map", "--up-axis")) -> None:
    """The options of C3D input a picture would not use (drawn: what it is drawn from) are refused, not ignored."""
    refuse_unused_options(args, names, drawn, leave_out=True)


def _refuse_overwriting(args, recording=None) -> None:
    inputs = [(name, path) for name, path in (("--kb", getattr(args, "kb", None)), ("recording", recording))
              if path is not None]
    refuse_overwriting_inputs(option_inputs(args, inputs), [("-o", args.output)])


def _drawing(draw):
    """A picture's own checks of the numbers and formats asked for raise a plain ValueError: a usage error. The
    errors of a kind of their own (input, settings, knowledge base, core: subclasses) keep their exit status."""
    try:
        return draw()
    except ValueError as error:
        if type(error) is not ValueError:
            raise
        raise CommandError(str(error)) from None


def cmd_show_tree(args) -> int:
    _refuse_overwriting(args)
    progress(f"wrote {_drawing(lambda: show.show_tree(args.kb, args.output))}")
    return 0


def cmd_show_graph(args) -> int:
    _refuse_overwriting(args)
    progress(f"wrote {_drawing(lambda: show.show_graph(args.kb, args.output))}")
    return 0


def cmd_show_primitive(args) -> int:
    _refuse_overwriting(args)
    _refuse_unused_body_options(args, f"for C3D input (show pose FILE.c3d@N); primitive {args.primitive} is drawn "
                                      f"from its generated joint angles, on the body of --model or --subject")
    robot = robot_of(args.kb)
    if robot is not None:
        _refuse_unused_body_options(args, f"{shown(args.kb)} learned in robot {robot.name}'s joint space: its "
                                          f"primitives are drawn on the robot's meshes", names=("--model", "--subject"))
    body, _ = _body(args)
    path, figures = _drawing(lambda: show.show_primitive(args.kb, args.primitive, args.output, body))
    progress(f"wrote {path}: {figures['frames']} frames ({figures['seconds']:.2f} s of motion), rendered at "
             f"{figures['render_fps']:.0f} frames/s")
    return 0


def cmd_show_pose(args) -> int:
    recording = args.target.rpartition("@")[0] or args.target
    _refuse_overwriting(args, recording)
    if not is_marker_capture(recording):
        _refuse_unused_body_options(args, f"for C3D input; {shown(recording)} is drawn from its joint angles (on the "
                                          f"body of --model or --subject)")
    body, markers = _body(args)
    robot = load_robot(args.robot) if args.robot else None
    path, poses = _drawing(lambda: show.show_pose(args.target, args.output, body, markers, robot))
    for line in poses.notes:
        progress(line)
    progress(f"wrote {path}" + _fit_summary(poses))
    return 0


def cmd_show_segments(args) -> int:
    """The timeline of a learn report's segments coloured by primitive, against the labels (.png or .svg)."""
    labels = args.labels or []
    refuse_overwriting_inputs([("report", args.report)] + [("--labels", f) for f in labels], [("-o", args.output)])
    try:
        timeline.output_format(args.output)
    except ValueError as error:
        raise CommandError(str(error)) from None
    rate = args.frame_rate
    if rate is None:  # each recording at the rate the report says (learn and segment write it), else 120
        said = read_report_segments(args.report)[1].get("frame_rates")
        rate = {str(source): float(r) for source, r in said.items()
                if is_finite_number(r) and r > 0} if isinstance(said, dict) else {}
    picture = timeline.timeline(args.report, labels, rate, labels_rate=args.labels_rate)
    path = timeline.write(picture, args.output)
    labelled = sum(1 for band in picture.bands if "labels" in band.rows)
    for band in picture.bands:
        if labels and "labels" not in band.rows:
            progress(f"note: no labels for {shown(band.source)} (labels know {', '.join(picture.label_names)}): "
                     f"drawn without")
    progress(f"wrote {path}: {len(picture.bands)} recordings ({labelled} with labels)")
    return 0


def _fit_summary(poses) -> str:
    """': marker error median M mm, largest L mm (NAME)' of a pose fitted to markers ('' for joint angles)."""
    errors = poses.marker_errors()
    if errors is None or not np.isfinite(errors[0]).any():
        return ""
    names = poses.body.marker_names
    worst = int(np.nanargmax(errors[0]))
    seen = int(np.isfinite(errors[0]).sum())
    return (f": {seen} markers, error median {1e3 * float(np.nanmedian(errors[0])):.1f} mm, largest "
            f"{1e3 * float(errors[0, worst]):.1f} mm ({names[worst]})")
