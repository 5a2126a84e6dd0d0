"""The inputs as the command line asks for them."""

from __future__ import annotations

from primctl.sources import MarkerOptions


def marker_options(args, label_map=None) -> MarkerOptions:
    """The marker input cli.py's marker options (learn, start, replay) ask for."""
    return MarkerOptions(model=args.model, marker_set=args.marker_set, virtual=args.virtual_markers,
                         noise_mm=args.noise_mm, dropout=args.dropout, seed=args.seed, label_map=label_map,
                         subject=args.subject)
