"""Recording the bus to MCAP, and replaying recordings (MCAP written here, or LCM logs of lcm-logger) onto it.

MCAP layout: every LCM channel is stored twice, as its raw LCM payload (channel `<name>`, message encoding
`lcm`, no schema: what a replay publishes again, byte for byte) and, for primctl's own types, as JSON with a
jsonschema (channel `<name>/json`), which Foxglove and other MCAP tools can show. Log times are the receive
times in nanoseconds.
"""

from __future__ import annotations

import base64
import json
import os
import threading
import time

import primctl_msgs
from primctl.config import STREAM_RATES
from primctl.live.names import DEFAULT_PREFIX, JOINTS_IN, MARKERS
from primctl.mocap import MocapFormatError

_JSON_TYPES = {"int8_t": "integer", "int16_t": "integer", "int32_t": "integer", "int64_t": "integer",
               "float": "number", "double": "number", "boolean": "boolean", "string": "string"}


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
        from mcap.writer import Writer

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


def log_events(path):
    """(channel, payload, time in seconds) of every raw LCM message of an MCAP file or an LCM log, in order. A
    file that is not a readable bus recording raises MocapFormatError naming it (whatever its parser raised); a
    missing or unreadable one, OSError."""
    path = str(path)
    try:
        yield from _raw_events(path)
    except MocapFormatError:
        raise
    except OSError as error:
        if error.filename is not None:  # the file itself: missing, unreadable
            raise
        # A damaged offset inside the file (a seek before its start: EINVAL), not the file system.
        raise MocapFormatError(path, None, f"not a readable bus recording ({error.strerror or error})") from None
    except Exception as error:  # mcap's McapError family, zstd/lz4 errors, struct.error, UnicodeDecodeError, ...
        raise MocapFormatError(path, None, f"not a readable bus recording ({type(error).__name__}: {error})") \
            from None


def _raw_events(path: str):
    if path.lower().endswith(".mcap"):
        from mcap.reader import SeekingReader

        with open(path, "rb") as handle:
            # No record can be longer than the file: a damaged length is refused before anything is allocated.
            size = os.fstat(handle.fileno()).st_size
            reader = SeekingReader(handle, record_size_limit=max(size, 1 << 16))
            for schema, channel, message in reader.iter_messages():
                if channel.message_encoding == "lcm":
                    yield channel.topic, message.data, message.log_time / 1e9
        return
    import lcm

    for event in lcm.EventLog(path, "r"):
        yield event.channel, event.data, event.timestamp / 1e6


def decoded_or_none(kind, data: bytes):
    """The message, or None for a damaged one (LCM's generated decoders raise ValueError, struct.error, ...)."""
    try:
        return kind.decode(data)
    except Exception:  # noqa: BLE001 - whatever damaged bytes make the generated decoder raise
        return None


def _restamped(data: bytes, session: int) -> bytes:
    """An input frame of a recording as a frame of `session` (other messages, and undecodable ones, as they are)."""
    for kind in (primctl_msgs.marker_frame_t, primctl_msgs.joint_frame_t):
        if data[:8] == kind._get_packed_fingerprint():
            msg = decoded_or_none(kind, data)
            if msg is None:
                return data
            msg.session = session
            return msg.encode()
    return data


def replay_log(bus, path, speed: float = 1.0, stop=None, channels=None, session: int | None = None) -> int:
    """Publishes a recording's raw messages again, with their original spacing divided by speed (0: paced as
    fast as the bus takes them). Returns the number of messages. With `session`, the input frames are sent as
    that session's (the session they were recorded in is over)."""
    start_wall, start_log, sent = time.monotonic(), None, 0
    for channel, data, stamp in log_events(path):
        if stop is not None and stop():
            break
        if channels is not None and channel not in channels:
            continue
        if start_log is None:
            start_log = stamp
        if speed > 0:
            delay = start_wall + (stamp - start_log) / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        else:
            time.sleep(0.001)
        bus.publish(channel, data if session is None else _restamped(data, session))
        sent += 1
    return sent


class LogSource:
    """A recording of the bus (MCAP or LCM log) as the engine's input: which input channel it carries (markers
    or joint frames), how many frames, at what rate."""

    def __init__(self, path, prefix: str = DEFAULT_PREFIX, body=None):
        import numpy as np

        self.path, self.body = str(path), body
        self.name = self.path.rsplit("/", 1)[-1].split(".")[0]
        # The rate is the source's (from the messages' capture times), not the one the log was recorded at.
        self.channel, stamps, first = None, [], None
        for channel, data, stamp in log_events(self.path):
            if channel in (prefix + MARKERS, prefix + JOINTS_IN) and (self.channel in (None, channel)):
                self.channel = channel
                kind = primctl_msgs.marker_frame_t if channel == prefix + MARKERS else primctl_msgs.joint_frame_t
                decoded = decoded_or_none(kind, data)
                if decoded is None:
                    continue
                stamps.append(decoded.utime / 1e6)
                if first is None:
                    first = data
        if self.channel is None:
            raise MocapFormatError(self.path, None, f"no {prefix}{MARKERS} or {prefix}{JOINTS_IN} messages to replay")
        if first is None:
            raise MocapFormatError(self.path, None, f"no {self.channel} message in it decodes (damaged?)")
        self.frames = len(stamps)
        steps = np.diff(stamps)
        self.frame_rate = float(1.0 / np.median(steps)) if len(steps) and np.median(steps) > 0 else 120.0
        if self.frame_rate not in STREAM_RATES:
            raise MocapFormatError(self.path, None, f"its capture times give {self.frame_rate:.3g} frames per second "
                                                    f"(a stream's rate is in {STREAM_RATES} Hz)")
        self.root_joint = "root"
        if self.channel == prefix + MARKERS:
            self.markers = True
            self.channel_names = None
        else:
            self.markers = None
            self.channel_names = list(primctl_msgs.joint_frame_t.decode(first).names)
