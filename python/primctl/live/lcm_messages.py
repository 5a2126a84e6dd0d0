"""primctl's LCM messages as they arrive: decoded safely, recognised by their fingerprint."""

from __future__ import annotations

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
