"""primctl's LCM messages as they arrive: decoded safely, recognised by their fingerprint."""

from __future__ import annotations

import numpy as np

import primctl_msgs


def decoded_or_none(kind, data: bytes):
    """The message, or None for a damaged one (LCM's generated decoders raise ValueError, struct.error, ...)."""
    try:
        return kind.decode(data)
    except Exception:  # noqa: BLE001 - whatever damaged bytes make the generated decoder raise
        return None


def message_types() -> dict[bytes, type]:
    """primctl's LCM types by their packed fingerprint (the first 8 bytes of every encoded message)."""
    types = {}
    for name in dir(primctl_msgs):
        cls = getattr(primctl_msgs, name)
        if isinstance(cls, type) and hasattr(cls, "_get_packed_fingerprint"):
            types[cls._get_packed_fingerprint()] = cls
    return types


def marker_positions(m) -> np.ndarray:
    """A marker_frame_t's positions (M, 3), NaN where the engine takes a marker as hidden: flagged not valid, not a
    number, or at exactly (0, 0, 0) (how Vicon DataStream and NatNet give an occluded marker, which a bridge may
    leave flagged valid; primd's markers_frame reads it so)."""
    positions = np.array(m.positions, dtype=float).reshape(-1, 3)
    hidden = ~np.array(m.valid, dtype=bool).reshape(-1) | ~np.isfinite(positions).all(axis=1) \
        | (positions == 0.0).all(axis=1)
    positions[hidden] = np.nan
    return positions
