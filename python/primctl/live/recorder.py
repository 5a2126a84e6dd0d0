"""Recording the bus to MCAP (`primctl record`), decoding what it can; primctl.sources.logs reads the
recordings back.

MCAP layout: every LCM channel is stored twice, as its raw LCM payload (channel `<name>`, message encoding
`lcm`, no schema: what a replay publishes again, byte for byte) and, for primctl's own types, as JSON with a
jsonschema (channel `<name>/json`), which Foxglove and other MCAP tools can show. Log times are the receive
times in nanoseconds.
"""

from __future__ import annotations

import base64
import json
import threading
import time

from mcap.writer import Writer

import primctl_msgs

_JSON_TYPES = {"int8_t": "integer", "int16_t": "integer", "int32_t": "integer", "int64_t": "integer",
               "float": "number", "double": "number", "boolean": "boolean", "string": "string"}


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


def json_schema(cls) -> dict:
    properties = {}
    for field, kind, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        if kind == "byte":  # opaque blobs (the engine's state) are shown as base64
            properties[field] = {"type": "string", "contentEncoding": "base64"}
            continue
        item = {"type": _JSON_TYPES.get(kind, "object")}
        for _ in dims or []:
            item = {"type": "array", "items": item}
        properties[field] = item
    return {"title": f"primctl_msgs.{cls.__name__}", "type": "object", "properties": properties}


def to_json(message) -> dict:
    out = {}
    for field in message.__slots__:
        value = getattr(message, field)
        if isinstance(value, (bytes, bytearray)):
            value = base64.b64encode(bytes(value)).decode("ascii")
        out[field] = value
    return out


class McapRecorder:
    """Subscribes to every channel of a bus and writes what arrives to an MCAP file until stopped."""

    def __init__(self, bus, path):
        self.bus, self.path = bus, path
        self.handle = open(path, "wb")
        self.writer = Writer(self.handle)
        self.writer.start(profile="", library="primctl")
        self.types = message_types()
        self.raw_channels: dict[str, int] = {}
        self.json_channels: dict[tuple[str, bytes], int] = {}
        self.schemas: dict[bytes, int] = {}
        self.count = 0
        self.lock = threading.Lock()
        self.subscription = bus.subscribe(".*", self._on_message)

    def _on_message(self, channel: str, data: bytes) -> None:
        now = time.time_ns()
        with self.lock:
            if channel not in self.raw_channels:
                self.raw_channels[channel] = self.writer.register_channel(topic=channel, message_encoding="lcm",
                                                                          schema_id=0)
            self.writer.add_message(channel_id=self.raw_channels[channel], log_time=now, data=data, publish_time=now)
            cls = self.types.get(bytes(data[:8]))
            if cls is not None:
                decoded = decoded_or_none(cls, data)
                if decoded is not None:
                    fingerprint = bytes(data[:8])
                    if fingerprint not in self.schemas:
                        self.schemas[fingerprint] = self.writer.register_schema(
                            name=f"primctl_msgs.{cls.__name__}", encoding="jsonschema",
                            data=json.dumps(json_schema(cls)).encode())
                    key = (channel, fingerprint)
                    if key not in self.json_channels:
                        self.json_channels[key] = self.writer.register_channel(
                            topic=f"{channel}/json", message_encoding="json", schema_id=self.schemas[fingerprint])
                    self.writer.add_message(channel_id=self.json_channels[key], log_time=now,
                                            data=json.dumps(to_json(decoded)).encode(), publish_time=now)
            self.count += 1

    def close(self) -> None:
        self.bus.unsubscribe(self.subscription)
        with self.lock:
            self.writer.finish()
            self.handle.close()
