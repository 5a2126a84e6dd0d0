"""The commands of the marker path on its own: `ik` (inverse kinematics of a capture and how well it fits) and
`calibrate` (a body model and marker set fitted to a subject)."""

from __future__ import annotations

import json
import os
import warnings

import numpy as np

from primctl import data
from primctl.commands.common import progress, refuse_overwriting_inputs
from primctl.commands.errors import CommandError
from primctl.commands.inputs import body_options, option_inputs
from primctl.config import load_config
from primctl.kinematics.fitting import check_solved, fit_report, solve_markers
from primctl.kinematics.joint_files import amc_skeleton_path, body_skeleton, write_amc, write_ik_bvh, write_joint_csv
from primctl.kinematics.subject import calibrate_body, load_subject, subject_files, write_subject, write_summary
from primctl.mocap.captures import is_marker_capture
from primctl.mocap import CMU_FRAME_RATE, read_asf
from primctl.mocap.c3d_file import read_subject_measurements
from primctl.mocap.errors import MocapFormatError, warn_input
from primctl.outputs import atomic_output
from primctl.printable import shown
from primctl.sources.files import Recording

JOINT_OUTPUTS = (".csv", ".amc", ".bvh")


def _mm(value) -> str:
    return "none" if value is None else f"{value:.1f}"


def _worst(per_marker: dict, count: int = 3) -> str:
    ranked = sorted(((e, n) for n, e in per_marker.items() if e is not None), reverse=True)[:count]
    return ", ".join(f"{n} {e:.1f} mm" for e, n in ranked)


def _scale_said(link: str, scale: float, at_bounds: dict[str, str]) -> str:
    return f"{link} x{scale:.2f}" + (f" (held at {at_bounds[link]})" if link in at_bounds else "")


def _c3d_recording(path, markers) -> Recording:
    """A C3D capture in the model's frame, on the body the options name (or the shipped set its labels match);
    what was found of the set is said."""
    if not is_marker_capture(path):
        raise CommandError(f"{path}: a marker capture (.c3d, .trc) is needed")
    recording = Recording(path, markers)
    for line in recording.marker_lines():
        progress(line)
    return recording


def cmd_ik(args) -> int:
    if args.output and not args.output.lower().endswith(JOINT_OUTPUTS):
        raise CommandError(f"-o {args.output}: joint angles are written as .csv, .amc or .bvh")
    amc = args.output is not None and args.output.lower().endswith(".amc")
    if args.asf is not None and not (args.output and args.output.lower().endswith((".amc", ".bvh"))):
        raise CommandError(f"--asf {args.asf}: the skeleton of -o .amc or .bvh, and "
                           f"{'-o ' + args.output + ' is neither' if args.output else 'no -o is given'}")
    refuse_overwriting_inputs(option_inputs(args, [("recording", args.file)]),
                              [("--report", args.report), ("-o", args.output),
                               ("-o's skeleton (the .asf beside the .amc)",
                                amc_skeleton_path(args.output) if amc else None)])
    config = load_config(args.config)
    recording = _c3d_recording(args.file, body_options(args))
    body = recording.body
    skeleton = None
    if args.output and args.output.lower().endswith((".amc", ".bvh")):
        if args.asf is None and body.model.name != "cmu86":
            raise CommandError(f"-o {os.path.splitext(args.output)[1]} needs --asf, the skeleton the model was made "
                               f"from")
        # The ASF's layout and axes with the bones the IK solves with (a subject's, placed joints too); before the
        # IK: a wrong --asf is said at once.
        skeleton = body_skeleton(read_asf(args.asf or data.CMU / "86.asf"), body)
    ik = config.ik.to_core()
    solved = solve_markers(body, recording.markers, ik)
    kind = os.path.splitext(args.output or "")[1][1:].upper()
    held = f"the {kind} holds the last solved pose there" if skeleton is not None else "left empty in the CSV"
    check_solved(args.file, solved, ik, "nothing could be solved, nothing was written",
                 f"{held} (the report counts them as too_few_marker_frames)")
    report = fit_report(body.marker_names, recording.markers, solved)
    summary = recording.marker_summary
    report.update({"marker_set": summary["marker_set"], "markers_found": summary["found"],
                   "markers_missing": summary["missing"], "up_axis": summary["up_axis"]})
    error = report["marker_error_mm"]
    absent = len(summary["missing"])
    progress(f"IK of {recording.name}: {report['frames']} frames, {100 * report['occluded_fraction']:.1f} % of "
             f"the set's marker samples without a position"
             f"{f' ({absent} of its markers not in the file)' if absent else ''}, "
             f"{100 * report['converged_fraction']:.1f} % of frames converged (every marker within "
             f"{config.ik.max_marker_error_mm:g} mm); marker error median {error['median']} mm, 95th percentile "
             f"{error['p95']} mm; worst markers {_worst(report['per_marker_error_mm'])}")
    # The joint angles first, the report last: a report on disk means the run is whole.
    if args.output and skeleton is not None and args.output.lower().endswith(".bvh"):
        write_ik_bvh(args.output, skeleton, body.joint_names, solved, recording.frame_rate)
        progress(f"wrote {args.output} (on {shown(skeleton.path)} with the subject's bone lengths)")
    elif args.output and skeleton is not None:
        asf = write_amc(args.output, skeleton, body.joint_names, solved)
        progress(f"wrote {args.output} with its skeleton {asf}")
        if recording.frame_rate != CMU_FRAME_RATE:
            rate = f"{recording.frame_rate:g}"
            progress(f"note: an AMC file does not say its frame rate: {args.output} holds {rate} Hz frames, which "
                     f"learn, segment, replay and retarget read at {CMU_FRAME_RATE:g} Hz, CMU's, unless given "
                     f"--frame-rate {rate} (start --rate {rate})")
    elif args.output:
        write_joint_csv(args.output, body.joint_names, solved, recording.frame_rate)
        progress(f"wrote {args.output}")
    with atomic_output(args.report) as handle:
        json.dump(report, handle, indent=1)
        handle.write("\n")
    progress(f"wrote {args.report}")
    return 0


# A static trial's markers stay within this of where they stand (pig_static's: 2 mm at the 95th percentile; the CMU
# take's first second of martial arts 78 mm, its first 10 s 1 m).
STILL_MM = 50.0


def _check_still(path, markers: np.ndarray, frames: tuple[int, int]) -> None:
    """A warning when a trial given as static moves: half its markers farther than STILL_MM from where they stand
    (their median place) in more than 5 % of the frames."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # (a marker never seen: all NaN)
        away = np.linalg.norm(markers - np.nanmedian(markers, axis=0), axis=2)
        moved = 1e3 * float(np.nanmedian(np.nanpercentile(away, 95, axis=0)))
    if np.isfinite(moved) and moved > STILL_MM:
        warn_input(path, None, f"--static, but the markers of frames {frames[0]}:{frames[1]} move: half of them "
                               f"leave where they stand by more than {moved:.0f} mm (a static trial's stay within "
                               f"{STILL_MM:g} mm); the standing prior holds the legs, spine and neck toward the "
                               f"standing pose through the motion: calibrate a movement without --static")


def cmd_calibrate(args) -> int:
    refuse_overwriting_inputs(option_inputs(args, [("trial", args.trial)]),
                              [("-o", path) for path in subject_files(args.output)])
    if args.model is not None and args.marker_set is None:
        raise CommandError("calibrate --model needs the model's --marker-set (the markers to fit)")
    config = load_config(args.config)
    recording = _c3d_recording(args.trial, body_options(args))
    body = recording.body
    start, asked = args.frames or (0, None)
    end = recording.frames if asked is None else min(asked, recording.frames)
    frames = f"--frames {start}:{'' if asked is None else asked}"
    if start >= end:
        raise CommandError(f"{frames}: {args.trial} has {recording.frames} frames ({recording.frames_said(start)})")
    if asked is not None and asked > end:
        warn_input(args.trial, None, f"{frames} goes beyond its {recording.frames} frames "
                                     f"({recording.frames_said()}): fitted on {start}:{end}")
    ik = config.ik.to_core()
    if args.static:
        _check_still(args.trial, recording.markers[start:end], (start, end))
    seen = np.isfinite(recording.markers[start:end]).all(axis=2).sum(axis=1)
    if not (seen >= ik.min_markers).any():
        raise MocapFormatError(args.trial, None, f"no frame of {start}:{end} has the {ik.min_markers} markers of the "
                                                 f"set the fit needs (ik.min_markers): nothing to calibrate on")
    calibration = calibrate_body(body, recording.markers[start:end], config.calibration.to_core(), ik,
                                 static=args.static,
                                 measurements=(read_subject_measurements(args.trial)
                                               if args.trial.lower().endswith(".c3d") else {}),  # (TRC: none)
                                 source=os.fspath(args.trial))
    summary = calibration.summary(os.fspath(args.trial), (start, end), body)
    # A scale the bounds held is not the segment's fitted length: the fit wanted it beyond.
    bounds = {"calibration.min_scale": config.calibration.min_scale,
              "calibration.max_scale": config.calibration.max_scale}
    summary["scales_at_bounds"] = {link: name for link, scale in calibration.link_scales.items()
                                   for name, bound in bounds.items() if abs(scale - bound) < 1e-6}
    write_subject(args.output, calibration, summary)
    # What the written subject gives with the IK every other command runs (tracking the trial from its first
    # frame), next to the fit's own figure (its poses refined with the model over the rounds): they differ when
    # the tracking settles in another pose than the fit found.
    written = load_subject(args.output)
    trial = recording.markers[start:end]
    checked = fit_report(written.marker_names, trial, solve_markers(written, trial, config.ik.to_core()))
    summary["ik_marker_error_mm"] = checked["marker_error_mm"]
    write_summary(args.output, summary)
    before, after = summary["marker_error_mm"]["before"], summary["marker_error_mm"]["after"]
    moved = sorted(((d, n) for n, d in summary["marker_moved_mm"].items()), reverse=True)[:4]
    scales = sorted(summary["segment_scales"].items(), key=lambda kv: abs(kv[1] - 1), reverse=True)[:4]
    progress(f"calibrated {args.output} on {recording.name} frames {start}:{end} "
             f"({len(calibration.result.fitted_frames)} fitted, {len(summary['rounds_median_mm']) - 1} rounds): "
             f"marker error median {before['median']:.1f} -> "
             f"{after['median']:.1f} mm, 95th percentile {before['p95']:.1f} -> {after['p95']:.1f} mm (the IK of the "
             f"subject over these frames: {_mm(checked['marker_error_mm']['median'])} / "
             f"{_mm(checked['marker_error_mm']['p95'])} mm); markers moved "
             f"most: {', '.join(f'{n} {d:.0f} mm' for d, n in moved)}; segments scaled most: "
             f"{', '.join(_scale_said(k, v, summary['scales_at_bounds']) for k, v in scales)}")
    return 0
