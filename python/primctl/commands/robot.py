"""`primctl retarget`: a whole recording retargeted to a robot, written as its joint trajectory (CSV or JSON),
with the checks of the result (limits, floor contact, planted-foot sliding, key-body errors)."""

from __future__ import annotations

import os
import time

from primctl.commands.common import check_robot_output, progress, refuse_overwriting_inputs
from primctl.commands.inputs import amc_frame_rate, marker_options, note_assumed_rate, option_inputs, \
    refuse_asf_without_amc, refuse_body_options_without_markers, refuse_up_axis_without_captures, \
    refuse_virtual_markers_of_markers
from primctl.config import load_config
from primctl.kinematics.fitting import fit_lines
from primctl.kinematics.retargeting import quality, write_robot_trajectory
from primctl.kinematics.robots import load_robot
from primctl.printable import shown
from primctl.pipeline.retarget import retarget_recording
from primctl.sources import open_source

def cmd_retarget(args) -> int:
    refuse_virtual_markers_of_markers(args, [args.source])
    refuse_up_axis_without_captures(args, [args.source])
    refuse_asf_without_amc(args, [args.source])
    check_robot_output(args.output)
    refuse_overwriting_inputs(option_inputs(args, [("recording", args.source)]), [("-o", args.output)])
    config = load_config(args.config)
    robot = load_robot(args.robot)
    recording = open_source(args.source, marker_options(args), asf=args.asf, bus=False,
                            frame_rate=amc_frame_rate(args, [args.source]))
    # A joint-angle recording is retargeted from the body of its own skeleton: these would change nothing.
    refuse_body_options_without_markers(args, recording.markers is not None,
                                        f"{shown(args.source)} is retargeted from its joint angles on the body of "
                                        f"its own skeleton")
    if recording.markers is not None:
        for line in recording.marker_lines():
            progress(line)
    started = time.perf_counter()
    motion = retarget_recording(recording, robot, config)
    elapsed = time.perf_counter() - started
    write_robot_trajectory(args.output, robot, motion.frame_rate, motion.joints, motion.base_positions,
                       motion.base_rotations, source=os.fspath(args.source))
    checked = quality(motion)
    progress(f"wrote {args.output}: {recording.name} on {robot.name}, {len(motion.joints)} frames at "
             f"{motion.frame_rate:g} Hz, {len(robot.joint_names)} joints "
             f"({len(motion.joints) / max(elapsed, 1e-9):,.0f} frames/s with the human model)")
    if motion.ik_fit is not None:  # (the robot's checks are against the human body the IK fitted: how well it did)
        for line in fit_lines(os.path.basename(os.fspath(args.source)), motion.ik_fit):
            progress(line)
    progress(f"checks: {checked.line()}")
    note_assumed_rate(args, [args.source])
    return 0
