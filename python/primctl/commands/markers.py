"""The commands of the marker path on its own: `ik` (inverse kinematics of a capture and how well it fits) and
`calibrate` (a body model and marker set fitted to a subject)."""

from __future__ import annotations

import json
import os

from primctl import data
from primctl.commands.common import progress, refuse_overwriting_inputs
from primctl.commands.errors import CommandError
from primctl.commands.inputs import body_options
from primctl.config import load_config
from primctl.kinematics.fitting import fit_report, solve_markers
from primctl.kinematics.joint_files import write_amc, write_joint_csv
from primctl.kinematics.subject import SUMMARY_FILE, calibrate_body, write_subject
from primctl.mocap import read_asf
from primctl.outputs import atomic_output
from primctl.sources.files import Recording

JOINT_OUTPUTS = (".csv", ".amc")


def _worst(per_marker: dict, count: int = 3) -> str:
    ranked = sorted(((e, n) for n, e in per_marker.items() if e is not None), reverse=True)[:count]
    return ", ".join(f"{n} {e:.1f} mm" for e, n in ranked)


def _subject_scales(subject) -> dict[str, float]:
    """The segment scales a calibrated subject was made with (its summary), none for a plain model."""
    if subject is None:
        return {}
    try:
        with open(os.path.join(subject, SUMMARY_FILE), encoding="utf-8") as handle:
            return dict(json.load(handle).get("segment_scales", {}))
    except (OSError, ValueError):
        return {}


def _c3d_recording(path, markers) -> Recording:
    """A C3D capture in the model's frame, on the body the options name (or the shipped set its labels match);
    what was found of the set is said."""
    if not os.fspath(path).lower().endswith(".c3d"):
        raise CommandError(f"{path}: a marker capture (.c3d) is needed")
    recording = Recording(path, markers)
    for line in recording.marker_lines():
        progress(line)
    return recording


def cmd_ik(args) -> int:
    if args.output and not args.output.lower().endswith(JOINT_OUTPUTS):
        raise CommandError(f"-o {args.output}: joint angles are written as .csv or .amc")
    refuse_overwriting_inputs([("recording", args.file), ("--config", args.config), ("--model", args.model),
                               ("--marker-set", args.marker_set), ("--label-map", args.label_map),
                               ("--subject", args.subject), ("--asf", args.asf)],
                              [("--report", args.report), ("-o", args.output)])
    config = load_config(args.config)
    recording = _c3d_recording(args.file, body_options(args))
    body = recording.body
    skeleton = None
    if args.output and args.output.lower().endswith(".amc"):
        if args.asf is None and body.model.name != "cmu86":
            raise CommandError("-o .amc needs --asf, the skeleton the model was made from")
        skeleton = read_asf(args.asf or data.CMU / "86.asf")
    solved = solve_markers(body, recording.markers, config.ik.to_core())
    report = fit_report(body.marker_names, recording.markers, solved)
    summary = recording.marker_summary
    report.update({"marker_set": summary["marker_set"], "markers_found": summary["found"],
                   "markers_missing": summary["missing"], "up_axis": summary["up_axis"]})
    with atomic_output(args.report) as handle:
        json.dump(report, handle, indent=1)
        handle.write("\n")
    error = report["marker_error_mm"]
    progress(f"IK of {recording.name}: {report['frames']} frames, {100 * report['occluded_fraction']:.1f} % of "
             f"marker samples occluded, {100 * report['converged_fraction']:.1f} % of frames converged (every "
             f"marker within {config.ik.max_marker_error_mm:g} mm); marker error median {error['median']} mm, "
             f"95th percentile {error['p95']} mm; worst markers {_worst(report['per_marker_error_mm'])}; "
             f"report {args.report}")
    if args.output and skeleton is not None:
        asf = write_amc(args.output, skeleton, body.joint_names, solved, _subject_scales(args.subject))
        progress(f"wrote {args.output} with its skeleton {asf}")
    elif args.output:
        write_joint_csv(args.output, body.joint_names, solved, recording.frame_rate)
        progress(f"wrote {args.output}")
    return 0


def cmd_calibrate(args) -> int:
    refuse_overwriting_inputs([("trial", args.trial), ("--config", args.config), ("--model", args.model),
                               ("--marker-set", args.marker_set), ("--label-map", args.label_map)],
                              [("-o", args.output)])
    if args.model is not None and args.marker_set is None:
        raise CommandError("calibrate --model needs the model's --marker-set (the markers to fit)")
    config = load_config(args.config)
    recording = _c3d_recording(args.trial, body_options(args))
    body = recording.body
    start, end = args.frames or (0, None)
    end = recording.frames if end is None else min(end, recording.frames)
    if start >= end:
        raise CommandError(f"--frames {start}:{end}: {args.trial} has {recording.frames} frames")
    calibration = calibrate_body(body, recording.markers[start:end], config.calibration.to_core(),
                                 config.ik.to_core(), static=args.static)
    summary = calibration.summary(os.fspath(args.trial), (start, end), body)
    write_subject(args.output, calibration, summary)
    before, after = summary["marker_error_mm"]["before"], summary["marker_error_mm"]["after"]
    moved = sorted(((d, n) for n, d in summary["marker_moved_mm"].items()), reverse=True)[:4]
    scales = sorted(summary["segment_scales"].items(), key=lambda kv: abs(kv[1] - 1), reverse=True)[:4]
    progress(f"calibrated {args.output} on {recording.name} frames {start}:{end} ({len(calibration.result.fitted_frames)} "
             f"fitted, {len(summary['rounds_median_mm']) - 1} rounds): marker error median {before['median']:.1f} -> "
             f"{after['median']:.1f} mm, 95th percentile {before['p95']:.1f} -> {after['p95']:.1f} mm; markers moved "
             f"most: {', '.join(f'{n} {d:.0f} mm' for d, n in moved)}; segments scaled most: "
             f"{', '.join(f'{k} x{v:.2f}' for k, v in scales)}")
    return 0
