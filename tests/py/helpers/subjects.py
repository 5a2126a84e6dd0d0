"""Subjects for the marker path's tests and benchmarks: one unlike the shipped model, whose truth is known."""

from __future__ import annotations

import numpy as np

from primctl import _core
from primctl.kinematics.body import Body


def unlike_subject(body: Body, seed: int = 5, away_m: float = 0.02) -> Body:
    """A subject unlike `body`: every marker up to `away_m` from the set's place (each coordinate), thighs 7 %
    longer (the test and benchmark subject whose truth is known)."""
    rng = np.random.default_rng(seed)
    markers = [_core.Marker(m.name, m.link, np.asarray(m.offset) + rng.uniform(-away_m, away_m, 3), m.weight)
               for m in body.model.markers]
    links = list(body.model.link_names)
    scales = np.ones(len(links))
    for link in ("lfemur", "rfemur"):
        scales[links.index(link)] = 1.07
    model = body.model.scaled(scales)
    model.set_markers(markers)
    return Body(model=model, source="unlike subject", urdf=body.urdf)
