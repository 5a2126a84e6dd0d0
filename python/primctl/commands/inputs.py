"""The inputs as the command line asks for them."""

from __future__ import annotations

import dataclasses
import os

from primctl.commands.common import progress
from primctl.commands.errors import CommandError
from primctl.data import CMU
from primctl.kinematics.body import MARKER_SET_FILES, MODELS, marker_set_path
from primctl.kinematics.robots import robot_files
from primctl.kinematics.subject import subject_files
from primctl.mocap import CMU_FRAME_RATE, is_amc
from primctl.mocap.amc import find_skeleton
from primctl.mocap.captures import is_marker_capture
from primctl.printable import shown
from primctl.sources import MarkerOptions, is_bus_recording, needs_body


def option_inputs(args, recordings=()) -> list[tuple[str, str]]:
    """Every file a command reads, however it was named, as (what, path) pairs for refuse_overwriting_inputs:
    the recordings (`recordings`: (what, path) pairs) and the skeleton an AMC file without --asf is read with
    (the ASF found beside it); the files the options name: --config, --asf, --model, --marker-set, --label-map,
    --joints-like (and its skeleton), each file of the --subject folder, --robot's retarget map and the URDF the
    map names; and the shipped body model and marker sets that marker input without a model named is solved on
    (options the command does not have are left out)."""
    option = lambda name: getattr(args, name[2:].replace("-", "_"), None)
    pairs = [(name, option(name)) for name in ("--config", "--asf", "--model", "--label-map")]
    marker_set = option("--marker-set")
    if marker_set is not None:
        pairs.append(("--marker-set", marker_set_path(marker_set)))
    recordings = [(what, os.fspath(path)) for what, path in recordings if path is not None]
    if option("--joints-like") is not None:
        recordings.append(("--joints-like", os.fspath(option("--joints-like"))))
    for what, path in recordings:
        pairs.append((what, path))
        if option("--asf") is None and path.lower().endswith((".amc", ".amc.gz")):
            pairs.append((f"skeleton of {path} (the ASF found beside it)", find_skeleton(path)))
    subject = option("--subject")
    if subject:
        pairs += [("--subject", path) for path in subject_files(subject)]
    if option("--robot"):
        pairs += robot_files(option("--robot"))
    if subject is None and option("--model") is None and (
            option("--virtual-markers") or any(is_marker_capture(path) for _, path in recordings)):
        pairs += [("shipped body model", os.path.join(MODELS, "cmu86.urdf")), ("shipped skeleton", CMU / "86.asf")]
        if marker_set is None:
            pairs += [("shipped marker set (chosen by the file's labels)", marker_set_path(name))
                      for name in MARKER_SET_FILES]
    return [(what, path) for what, path in pairs if path is not None]


def body_options(args) -> MarkerOptions:
    """The C3D input cli.py's body options (show pose; and every command with marker options) ask for."""
    return MarkerOptions(model=args.model, marker_set=args.marker_set, label_map=args.label_map,
                         up_axis=args.up_axis, subject=getattr(args, "subject", None))


def refuse_virtual_markers_of_markers(args, paths) -> None:
    """--virtual-markers (CommandError) where none of `paths` is a joint-angle file to make them from: a C3D
    capture is markers already, a recording of the bus is replayed as it was recorded (both were taken as they
    were, and the option with its noise and dropout ignored without a word)."""
    if not getattr(args, "virtual_markers", False) or not paths:
        return
    kinds = [("a marker capture" if is_marker_capture(path)
              else "a recording of the bus, replayed as recorded" if is_bus_recording(path, any_log_name=True)
              else None)
             for path in paths]
    if all(kinds):
        raise CommandError(f"--virtual-markers: for joint-angle files (AMC), from which markers are made; "
                           + "; ".join(f"{shown(path)} is {kind}" for path, kind in zip(paths, kinds)))


def marker_options(args) -> MarkerOptions:
    """The marker input cli.py's marker options (learn, start, replay, retarget) ask for. The options of virtual
    markers without --virtual-markers would change nothing: refused (CommandError)."""
    given = {"--noise-mm": args.noise_mm, "--dropout": args.dropout, "--seed": args.seed}
    if not args.virtual_markers:
        named = [option for option, value in given.items() if value is not None]
        if named:
            raise CommandError(f"{' and '.join(named)}: for virtual markers only; add --virtual-markers (or leave "
                               f"{'them' if len(named) > 1 else 'it'} out)")
    defaults = MarkerOptions()
    return dataclasses.replace(body_options(args), virtual=args.virtual_markers,
                               noise_mm=defaults.noise_mm if args.noise_mm is None else args.noise_mm,
                               dropout=defaults.dropout if args.dropout is None else args.dropout,
                               seed=defaults.seed if args.seed is None else args.seed)


def refuse_unused_options(args, options, why: str, leave_out: bool = False) -> None:
    """Options that were given (not None; --up-axis: not "auto") where they would change nothing are refused
    (CommandError naming them, then `why`, then "leave it out" when asked), not ignored."""
    def given(option: str):
        value = getattr(args, option[2:].replace("-", "_"), None)
        return None if option == "--up-axis" and value == "auto" else value

    named = [option for option in options if given(option) is not None]
    if named:
        advice = f"; leave {'them' if len(named) > 1 else 'it'} out" if leave_out else ""
        raise CommandError(f"{' and '.join(named)}: {why}{advice}")


def refuse_body_options_without_markers(args, reads_markers: bool, joint_input: str) -> None:
    """The body options (--subject, --model, --marker-set, --label-map) where no marker is read (`reads_markers`
    false) would change nothing: refused, saying what `joint_input` is read from instead."""
    if not reads_markers:
        refuse_unused_options(args, ("--subject", "--model", "--marker-set", "--label-map"),
                              f"for marker input (a C3D file, or --virtual-markers); {joint_input}")


def refuse_up_axis_without_captures(args, paths) -> None:
    """--up-axis (a lab's up axis) where none of the recordings is a C3D capture (joint angles, their virtual
    markers in the model's frame, a bus recording replayed as recorded) would change nothing: refused."""
    if not any(is_marker_capture(path) for path in paths):
        one = len(paths) == 1
        refuse_unused_options(args, ("--up-axis",), f"the lab's up axis of C3D captures and marker streams; "
                              f"{' and '.join(shown(p) for p in paths)} {'is' if one else 'are'} not a C3D capture",
                              leave_out=True)


def refuse_asf_without_amc(args, paths) -> None:
    """--asf (the skeleton of AMC files, which may not have theirs beside them) where none of the recordings is an
    AMC file would change nothing (a BVH file has its own skeleton, a capture the body model's): refused."""
    if not any(is_amc(path) for path in paths):
        one = len(paths) == 1
        refuse_unused_options(args, ("--asf",), f"the skeleton of AMC files; {' and '.join(shown(p) for p in paths)} "
                              f"{'is' if one else 'are'} not AMC (a BVH file has its own skeleton, markers the body "
                              f"model's)", leave_out=True)


def refuse_body_options_for_joint_files(args, paths) -> None:
    """refuse_body_options_without_markers for commands given recording files (AMC, BVH, C3D): the options are
    taken when one of them is marker input."""
    markers = MarkerOptions(virtual=bool(getattr(args, "virtual_markers", False)))
    one = len(paths) == 1
    refuse_body_options_without_markers(
        args, any(needs_body(path, markers) for path in paths),
        f"{' and '.join(shown(p) for p in paths)} {'is' if one else 'are'} read as joint angles, on the body of "
        f"{'its' if one else 'their'} own skeleton")


def amc_frame_rate(args, paths, option: str = "--frame-rate") -> float | None:
    """The frame rate of the AMC files among `paths` (`option`'s value, None for CMU's 120 Hz): an AMC file does not
    say its rate, every other recording does (BVH's Frame Time, C3D's header, a bus recording's timestamps), so
    the option given with one of those is refused (CommandError)."""
    rate = getattr(args, option[2:].replace("-", "_"), None)
    if rate is not None:
        others = [path for path in paths if not is_amc(path)]
        if others:
            raise CommandError(f"{option} {rate:g}: for AMC files, which do not say their frame rate; "
                               f"{' and '.join(shown(os.fspath(p)) for p in others)} "
                               f"{'says its' if len(others) == 1 else 'say their'} own")
    return rate


def note_assumed_rate(args, paths, option: str = "--frame-rate") -> None:
    """Names the AMC files among `paths` read at the assumed 120 Hz (`option` not given), once the command's work
    is said: a trial of another rate (some of CMU's are 60 Hz) is to be told."""
    if getattr(args, option[2:].replace("-", "_"), None) is not None:
        return
    assumed = [os.path.basename(os.fspath(path)) for path in paths if is_amc(path)]
    if assumed:
        names = ", ".join(assumed[:3]) + (f" and {len(assumed) - 3} more" if len(assumed) > 3 else "")
        progress(f"note: AMC files do not say their frame rate: {names} read at {CMU_FRAME_RATE:g} Hz, CMU's "
                 f"({option} HZ for another, e.g. 60 for CMU's 60 Hz trials)")
