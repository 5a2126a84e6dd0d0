"""The commands about the body and pictures of it: `model from-asf` (an ASF skeleton as a URDF body model and its
marker set) and `show` (the tree, the graph, a primitive's motion or a recording's pose, drawn)."""

from __future__ import annotations

import os

import numpy as np

from primctl.commands.common import progress, refuse_overwriting_inputs
from primctl.commands.errors import CommandError
from primctl.commands.inputs import body_options, option_inputs
from primctl.kinematics.asf_urdf import REDUCED_EXCLUDED_BONES, count_dofs, skeleton_to_urdf
from primctl.kinematics.body import load_body
from primctl.kinematics.robots import load_robot
from primctl.kinematics.markerset import default_marker_set, write_marker_set
from primctl.kinematics.subject import load_subject
from primctl.mocap import read_asf
from primctl.outputs import atomic_output
from primctl.view import show


def cmd_model(args) -> int:
    if args.action != "from-asf":
        raise CommandError(f"unknown model action '{args.action}' (known: from-asf)")
    refuse_overwriting_inputs([("skeleton", args.skeleton)], [("-o", args.output), ("--markers", args.markers)])
    skeleton = read_asf(args.skeleton)
    excluded = () if args.full else REDUCED_EXCLUDED_BONES
    urdf = skeleton_to_urdf(skeleton, excluded, name=args.name)  # whole before anything is written
    markers = default_marker_set(skeleton) if args.markers else None
    with atomic_output(args.output) as handle:
        handle.write(urdf)
    dofs = count_dofs(skeleton, excluded)
    progress(f"wrote {args.output}: {len(skeleton.bones)} bones, {dofs} joints + a 6-DoF floating base = {dofs + 6} DoF"
             + ("" if args.full else f" (fixed: {', '.join(excluded)}; --full keeps them)"))
    if args.markers:
        write_marker_set(markers, args.markers,
                         f"34 markers for {os.path.basename(args.output)}, placed like a standard full-body set.\n"
                         "Offsets in link frames, metres.")
        progress(f"wrote {args.markers}: 34 markers")
    return 0


def cmd_show(args) -> int:
    pose_file = args.target.rpartition("@")[0] or args.target if args.what == "pose" and args.target else None
    refuse_overwriting_inputs([("--kb", args.kb), ("recording", pose_file)] + option_inputs(args),
                              [("-o", args.output)])
    if args.subject and (args.model or args.marker_set):
        raise CommandError("show: give --subject or --model/--marker-set, not both")
    markers = body_options(args)
    # A model without markers draws primitives; a C3D pose without a model, set or subject named takes the shipped
    # set its labels match.
    body = (load_subject(args.subject) if args.subject else load_body(args.model, args.marker_set) if args.model
            else markers.body() if args.marker_set else None)
    robot = load_robot(args.robot) if args.robot else None
    try:
        if args.what in ("tree", "graph", "primitive") and not args.kb:
            raise CommandError(f"show {args.what} needs --kb kb.sqlite")
        if args.what == "tree":
            progress(f"wrote {show.show_tree(args.kb, args.output)}")
        elif args.what == "graph":
            progress(f"wrote {show.show_graph(args.kb, args.output)}")
        elif args.what == "primitive":
            if args.target is None:
                raise CommandError("show primitive needs the primitive's number: primctl show primitive N --kb ...")
            try:
                number = int(args.target)
            except ValueError:
                raise CommandError(f"show primitive: {args.target!r} is not a primitive number") from None
            path, figures = show.show_primitive(args.kb, number, args.output, body)
            progress(f"wrote {path}: {figures['frames']} frames ({figures['seconds']:.2f} s of motion), rendered at "
                     f"{figures['render_fps']:.0f} frames/s")
        else:
            if args.target is None:
                raise CommandError("show pose needs FILE@FRAME, e.g. primctl show pose 86_01.amc@120 -o pose.png")
            path, poses = show.show_pose(args.target, args.output, body, markers, robot)
            for line in poses.notes:
                progress(line)
            progress(f"wrote {path}" + _fit_summary(poses))
    except ValueError as error:
        # Bad numbers and formats asked for (the pictures' own checks raise a plain ValueError); the errors of a
        # kind of their own (input, settings, knowledge base, core: subclasses) keep their exit status.
        if type(error) is not ValueError:
            raise
        raise CommandError(str(error)) from None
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
