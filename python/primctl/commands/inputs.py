"""The inputs as the command line asks for them."""

from __future__ import annotations

import dataclasses

from primctl.sources import MarkerOptions


def body_options(args) -> MarkerOptions:
    """The C3D input cli.py's body options (show pose; and every command with marker options) ask for."""
    return MarkerOptions(model=args.model, marker_set=args.marker_set, label_map=args.label_map,
                         up_axis=args.up_axis, subject=getattr(args, "subject", None))


def marker_options(args) -> MarkerOptions:
    """The marker input cli.py's marker options (learn, start, replay) ask for."""
    return dataclasses.replace(body_options(args), virtual=args.virtual_markers, noise_mm=args.noise_mm,
                               dropout=args.dropout, seed=args.seed)
