"""The commands over a knowledge base: `kb info`, `kb report`, `kb name`, `generate` (a primitive's motion) and
`sequence` (paths and random walks over the primitive graph)."""

from __future__ import annotations

import os

from primctl.commands.common import check_robot_output, progress, refuse_overwriting_inputs
from primctl.commands.errors import CommandError
from primctl.kb.generation import (format_sequence, generate_primitive, primitive_sequence, robot_of, sequence_motion,
                                   write_motion_bvh, write_motion_csv)
from primctl.kinematics.retargeting import within_limits, write_robot_trajectory
from primctl.kb.reports import report_text, write_report
from primctl.kb.names import PrimitiveNameError, called
from primctl.kb.store import KnowledgeBaseError, open_knowledge_base
from primctl.printable import shown
from primctl.kb.view import describe, report_of


def cmd_kb_info(args) -> int:
    print(describe(args.kb))
    return 0


def cmd_kb_report(args) -> int:
    if args.output is None:  # on stdout, for `| jq` and the like
        print(report_text(report_of(args.kb)), end="")
        return 0
    refuse_overwriting_inputs([("knowledge base", args.kb)], [("-o", args.output)])
    report = report_of(args.kb)
    write_report(report, args.output)
    progress(f"wrote {args.output}: {len(report['segments'])} segments of every session, {len(report['nodes'])} nodes")
    return 0


def cmd_kb_name(args) -> int:
    """Names primitive N (or, --clear, removes its name). A knowledge base of schema 1 is brought to schema 2
    first (one table added)."""
    if args.clear == (args.name is not None):
        raise CommandError("kb name: give the name (primctl kb name KB N walk) or --clear, one of the two")
    if not os.path.exists(args.kb):
        raise KnowledgeBaseError(f"{shown(args.kb)}: no such knowledge base")
    if os.path.isfile(args.kb) and os.path.getsize(args.kb) == 0:  # (opened to write, it would become an empty one)
        raise KnowledgeBaseError(f"{shown(args.kb)}: empty, nothing learned yet (its first writer has not written "
                                 f"it): no primitive to name; left untouched")
    kb = open_knowledge_base(args.kb, create=True)
    try:
        try:
            before = kb.set_name(args.primitive, args.name)
        except PrimitiveNameError as error:
            raise CommandError(f"kb name: {error}") from None
        now = kb.names().get(args.primitive)
        kind = "group" if args.primitive in kb.primitives_and_groups()[1] else "primitive"
    finally:
        kb.close()
    was = f" (was \"{before}\")" if before else ""
    if now is None:
        progress(f"{args.kb}: {kind} {args.primitive} has no name now{was}")
    else:
        progress(f"{args.kb}: {kind} {called(args.primitive, {args.primitive: now})}{was}")
    return 0


def _motion_output(kb_path, output: str):
    """The robot of the knowledge base (None: the human body's), once the output is one its motion is written as:
    checked before anything is generated or printed."""
    robot = robot_of(kb_path)
    if robot is None:
        if not output.lower().endswith((".csv", ".bvh")):
            raise CommandError(f"{output}: the motion of a human-body knowledge base is written as CSV or BVH (JSON "
                               f"is for robot knowledge bases: primctl learn --robot)")
    else:
        check_robot_output(output)
    return robot


def _write_motion(kb_path, motion, output: str, robot) -> str:
    """Writes a generated motion: a robot knowledge base's as the robot's joint trajectory (every URDF joint,
    radians, within its position and velocity limits; CSV or JSON), a human one's as joint channels (CSV, the
    recording's units). Returns what was written, for the progress line."""
    if robot is None and output.lower().endswith(".bvh"):
        return write_motion_bvh(kb_path, motion, output)
    if robot is None:
        write_motion_csv(motion, output)
        return f"{len(motion.channels)} joint channels (degrees)"
    joints = within_limits(robot, motion.channels, motion.frames, motion.rate)
    write_robot_trajectory(output, robot, motion.rate, joints, source=f"{kb_path} primitive {motion.primitive}",
                           primitives=motion)
    return f"{len(robot.joint_names)} joints of {robot.name} (radians, within limits)"


def cmd_generate(args) -> int:
    refuse_overwriting_inputs([("--kb", args.kb)], [("-o", args.output)])
    robot = _motion_output(args.kb, args.output)
    motion = generate_primitive(args.kb, args.primitive, smoothing=args.smoothing)
    if motion.note:
        progress(motion.note)
    what = _write_motion(args.kb, motion, args.output, robot)
    progress(f"wrote {args.output}: primitive {args.primitive}, {len(motion.frames)} frames "
             f"({len(motion.frames) / motion.rate:.2f} s at {motion.rate:g} Hz), {what}")
    return 0


def _listed(path: list[int], head: int = 8, tail: int = 3) -> str:
    """A sequence's primitives for a status line: all of a short one, the first and last of a long one (stdout has
    them all)."""
    if len(path) <= head + tail + 1:
        return " ".join(map(str, path))
    return (f"{' '.join(map(str, path[:head]))} ... {' '.join(map(str, path[-tail:]))} "
            f"({len(path)} in all, listed on stdout)")


def cmd_sequence(args) -> int:
    if args.to is None and args.sample is None:
        raise CommandError("sequence needs --to B (most likely path) or --sample K (random walk of K steps)")
    robot = None
    if args.export:
        refuse_overwriting_inputs([("--kb", args.kb)], [("--export", args.export)])
        robot = _motion_output(args.kb, args.export)
    path = primitive_sequence(args.kb, args.from_, to=args.to, sample=args.sample, seed=args.seed)
    print(format_sequence(args.kb, path))
    if args.sample is not None and len(path) - 1 < args.sample:
        kb = open_knowledge_base(args.kb)
        try:
            names = kb.names()
        finally:
            kb.close()
        progress(f"note: the walk ends at {called(path[-1], names)} after {len(path) - 1} of the {args.sample} "
                 f"transitions asked for: no transition out of it has been learned")
    if path and args.export:
        motion = sequence_motion(args.kb, path)
        what = _write_motion(args.kb, motion, args.export, robot)
        progress(f"wrote {args.export}: primitives {_listed(path)}, {len(motion.frames)} frames "
                 f"({len(motion.frames) / motion.rate:.2f} s at {motion.rate:g} Hz), {what}")
    return 0 if path else 1
