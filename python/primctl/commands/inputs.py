"""The inputs as the command line asks for them."""

from __future__ import annotations

import dataclasses

from primctl.sources import MarkerOptions


def option_inputs(args) -> list[tuple[str, str]]:
    """The files the settings, body and marker options of a command name, as (option, path) pairs for
    refuse_overwriting_inputs: --config, --asf, --model, --marker-set, --label-map, --joints-like and each file of
    the --subject folder (options the command does not have are left out)."""
    pairs = [(option, getattr(args, option[2:].replace("-", "_"), None))
             for option in ("--config", "--asf", "--model", "--marker-set", "--label-map", "--joints-like")]
    subject = getattr(args, "subject", None)
    if subject:
        from primctl.kinematics.subject import subject_files
        pairs += [("--subject", path) for path in subject_files(subject)]
    return [(option, path) for option, path in pairs if path is not None]


def body_options(args) -> MarkerOptions:
    """The C3D input cli.py's body options (show pose; and every command with marker options) ask for."""
    return MarkerOptions(model=args.model, marker_set=args.marker_set, label_map=args.label_map,
                         up_axis=args.up_axis, subject=getattr(args, "subject", None))


def marker_options(args) -> MarkerOptions:
    """The marker input cli.py's marker options (learn, start, replay) ask for."""
    return dataclasses.replace(body_options(args), virtual=args.virtual_markers, noise_mm=args.noise_mm,
                               dropout=args.dropout, seed=args.seed)
