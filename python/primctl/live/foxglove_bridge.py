"""The bus as Foxglove sees it: primctl's LCM messages turned into Foxglove's well-known schemas and logged on a
foxglove-sdk Context, to which an MCAP file (live/recorder.py) or a Foxglove WebSocket server (`primctl start
--foxglove`) is attached. docs/live.md, "MCAP and Foxglove", has the layout.

One clock: every message is logged at its receive time (nanoseconds since the Unix epoch, from a monotonic clock
anchored to the wall clock once, so it never goes back), and the timestamps inside the Foxglove messages are that
same time. The messages' own `utime` fields (capture times for frames, send times for events) stay as they were
sent in the raw LCM channels.
"""

from __future__ import annotations

import json
import math
import os
import queue
import threading
import time

import foxglove
import lcm
import numpy as np
from foxglove import Schema
from foxglove.channels import FrameTransformsChannel, LogChannel, SceneUpdateChannel
from foxglove.websocket import ServerListener
from foxglove.messages import (Color, FrameTransform, FrameTransforms, Log, LogLevel, Pose, Quaternion, SceneEntity,
                               SceneUpdate, SpherePrimitive, Timestamp, Vector3)

import primctl_msgs
from primctl.live import names
from primctl.live.lcm_messages import decoded_or_none, marker_positions, message_types
from primctl.live.notices import new_primitive_text, new_transition_text, recognized_text, recognizing_text
from primctl.kinematics.robots import urdf_of_model, urdf_with_file_uris
from primctl.view.poses import JointFramePoser
from primctl.view.robot_poses import RobotFramePoser
from primctl.live.receive_buffer import receiving_url

# Topics of the Foxglove channels (the raw LCM channels keep their LCM names).
TRANSFORMS = "/tf"                       # foxglove.FrameTransforms: every link of the body, each frame
ROBOT_DESCRIPTION = "/robot_description"  # the URDF, once (std_msgs/String layout: {"data": urdf})
MARKERS = "/markers"                     # foxglove.SceneUpdate: a sphere per seen marker
EVENTS = "/events"                       # foxglove.Log: new primitive, recognized, new transition, ...
JSON_PREFIX = "/primctl/"                # + status, segment, primitive, ...: the events' fields, enums as strings

# The model's frame ("body": y up, as the CMU skeleton and its URDF) under Foxglove's z-up "world".
WORLD, BODY = "world", "body"


def frame_apart(name: str, links) -> str:
    """`name` for a frame of the recording's own, made apart from the body's links (primctl_ before it, as often
    as a link has it)."""
    while name in links:
        name = "primctl_" + name
    return name


_Y_UP_TO_Z_UP = Quaternion(x=float(np.sqrt(0.5)), y=0.0, z=0.0, w=float(np.sqrt(0.5)))

MARKER_DIAMETER = 0.03  # metres
# Messages waiting for conversion (about a minute of a 120 Hz stream with its events): beyond, a message is kept
# raw only and counted in FoxgloveBridge.unconverted.
MAX_PENDING = 10000
_MARKER_COLOR = Color(r=1.0, g=0.55, b=0.1, a=1.0)

# JSON has no NaN or infinity (a value the bus may carry: null in their place), and its readers (Foxglove's
# JavaScript) hold integers exactly up to 2^53 only: an int64 beyond (the sessions' 62-bit ids, frame numbers near
# 2^63) goes as its decimal string, as protobuf's JSON mapping writes every int64.
EXACT_JSON_INTEGER = 2 ** 53
_JSON_TYPES = {"int8_t": "integer", "int16_t": "integer", "int32_t": "integer", "int64_t": ["integer", "string"],
               "float": ["number", "null"], "double": ["number", "null"], "boolean": "boolean", "string": "string"}
# Integer codes shown as their names (primitive_event_t's constants).
_ENUMS = {("primitive_event_t", "kind"): {primctl_msgs.primitive_event_t.FORMED: "formed",
                                          primctl_msgs.primitive_event_t.RECOGNIZED: "recognized"}}
# The event and status types that also get a JSON channel (plottable in Foxglove); frames, markers and state
# snapshots do not: the transforms and the scene show them, and the state is an opaque blob.
_JSON_KINDS = {names.STATUS: primctl_msgs.engine_status_t, names.SEGMENT: primctl_msgs.segment_event_t,
               names.PRIMITIVE: primctl_msgs.primitive_event_t, names.TRANSITION: primctl_msgs.transition_event_t,
               names.RECOGNITION: primctl_msgs.recognition_event_t, names.PREDICTION: primctl_msgs.prediction_event_t}


def lcm_definition(cls) -> str:
    """The LCM type as an .lcm struct (its fields; the constants are left out): what lcm-gen makes a decoder of."""
    lines = [f"package primctl_msgs;", f"struct {cls.__name__}", "{"]
    for field, kind, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        lines.append(f"    {kind} {field}" + "".join(f"[{d}]" for d in dims or []) + ";")
    return "\n".join(lines + ["}", ""])


def lcm_schema(cls) -> Schema:
    """The schema of a raw LCM channel: name primctl_msgs.<type>, encoding `lcm` (MCAP's registry has no LCM
    entry; the name LCM goes by), data the .lcm definition."""
    return Schema(name=f"primctl_msgs.{cls.__name__}", encoding="lcm", data=lcm_definition(cls).encode())


def json_schema(cls) -> dict:
    properties = {"timestamp": {"type": "object", "properties": {"sec": {"type": "integer"},
                                                                 "nsec": {"type": "integer"}}}}
    for field, kind, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__):
        if field == "utime":
            continue
        enum = _ENUMS.get((cls.__name__, field))
        item = {"type": "string", "enum": sorted(enum.values())} if enum else {"type": _JSON_TYPES.get(kind, "object")}
        for _ in dims or []:
            item = {"type": "array", "items": item}
        properties[field] = item
    return {"title": f"primctl_msgs.{cls.__name__}", "type": "object", "properties": properties}


def json_value(value):
    """A field's value as strict JSON holds it exactly (lists item by item): NaN and infinities as null, integers
    beyond 2^53 as their decimal strings."""
    if isinstance(value, (list, tuple)):
        return [json_value(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > EXACT_JSON_INTEGER:
        return str(value)
    return value


def to_json(message, stamp: Timestamp) -> dict:
    out = {"timestamp": {"sec": stamp.sec, "nsec": stamp.nsec}}
    kind = type(message).__name__
    for field in message.__slots__:
        if field == "utime":
            continue
        value = getattr(message, field)
        enum = _ENUMS.get((kind, field))
        out[field] = enum.get(value, str(value)) if enum else json_value(value)
    return out


def quaternion_of(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method: the largest of w, x, y, z first)."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    return float(w), float(x), float(y), float(z)


def _quaternion(w, x, y, z) -> Quaternion:
    return Quaternion(x=x, y=y, z=z, w=w)


def _vector(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


class Clock:
    """Receive times in nanoseconds since the epoch that never go back: the wall clock read once, then a
    monotonic clock."""

    def __init__(self):
        self.epoch_ns, self.monotonic_ns = time.time_ns(), time.monotonic_ns()

    def now(self) -> int:
        return self.epoch_ns + (time.monotonic_ns() - self.monotonic_ns)


def timestamp_of(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


class FoxgloveBridge:
    """Subscribes to every channel of a bus and logs each message on `context`: raw (LCM encoding, with its
    schema) under its LCM channel name, and as Foxglove messages: the body's link transforms (forward kinematics
    of `body` in the core, from joint frames), the markers, the notices and the events' fields.

    Transforms come from the engine's joint solution (JOINTS, for marker input) or, on a bus without one, from the
    joint-angle input (JOINTS_IN). With `robot` (kinematics.robots.Robot: a session learning on a robot), they are
    the robot's links, from the configurations the engine publishes on ROBOT, and the URDF is the robot's (its
    meshes as file:// URIs of the files found here); the human's joint frames are recorded raw."""

    def __init__(self, bus, context: foxglove.Context, body, prefix: str = names.DEFAULT_PREFIX, clock=None,
                 robot=None, lab_to_model=None):
        self.bus, self.context, self.body, self.prefix, self.robot = bus, context, body, prefix, robot
        # A lab's markers streamed in its own axes (start --up-axis): turned into the body's frame, where the
        # engine fits them (kinematics.lab_frame.lab_to_model); None: they come in it.
        self.lab_to_model = None if lab_to_model is None else np.asarray(lab_to_model, float)
        self.clock = clock or Clock()
        self.poser = JointFramePoser(body) if robot is None else RobotFramePoser(robot)
        model = body.model if robot is None else robot.model
        self.missing_meshes: list[str] = []  # a robot's meshes not found here (Foxglove draws their links without)
        self.urdf = body.urdf if robot is None else urdf_with_file_uris(
            urdf_of_model(robot.urdf, robot.model), os.path.dirname(robot.urdf_path), self.missing_meshes)
        self.links = list(model.link_names)
        # The recording's own frames are named apart from every link (a robot's root may be "body", a simulator's
        # URDF has a "world" link): a link of that name became its own parent, or a loop.
        self.world, self.body_frame = (frame_apart(name, self.links) for name in (WORLD, BODY))
        parents = [model.parent_link(k) for k in range(len(self.links))]  # (-1: the root link)
        self.parents = {link: self.links[p] if p >= 0 else "" for link, p in zip(self.links, parents)}
        self.types = message_types()
        self.raw: dict = {}  # LCM channel -> the foxglove BaseChannel of its raw messages
        self.json: dict[str, foxglove.Channel] = {}
        self.transforms = FrameTransformsChannel(TRANSFORMS, context=context)
        self.markers = SceneUpdateChannel(MARKERS, context=context)
        self.events = LogChannel(EVENTS, context=context)
        self.description = foxglove.Channel(
            ROBOT_DESCRIPTION, context=context, message_encoding="json",
            schema=Schema(name="std_msgs/String", encoding="jsonschema", data=json.dumps(
                {"type": "object", "properties": {"data": {"type": "string"}}}).encode()))
        self.joint_source = None  # the channel transforms are taken from
        self.last_error = ""  # the engine's, told once when it changes
        self.count = 0
        self.unposed = 0  # joint frames whose joints are not the body's
        self.unconverted = 0  # messages not converted because the converter was MAX_PENDING behind (kept raw)
        # The engine numbers each session's segments without holes: a hole between two segment events recorded is
        # events lost on the bus before they reached the recording.
        self.next_segment: dict[int, int] = {}  # session -> the number of its next segment event
        self.lost_segments: list[tuple[int, int, int]] = []  # (session, first, last) of each hole
        self.ended_at: dict[int, int] = {}  # session -> its segments by its engine's last status once the stream ended
        self.lock = threading.Lock()
        self.started_ns = self.clock.now()
        self.description.log({"data": self.urdf}, log_time=self.started_ns)
        # LCM's thread only stamps and writes the raw message: the conversion (forward kinematics, encoding) runs
        # on a thread of its own, so that a burst (a replay at full speed) does not overflow the socket's buffer.
        self.pending: queue.Queue = queue.Queue(maxsize=MAX_PENDING)
        self.converter = threading.Thread(target=self._convert_pending, name="foxglove-convert", daemon=True)
        self.converter.start()
        self.subscription = bus.subscribe(".*", self._on_message)

    def close(self) -> None:
        """Stops listening and converts what is still waiting."""
        self.bus.unsubscribe(self.subscription)
        self.pending.put(None)
        self.converter.join()
        with self.lock:  # the last segments of a session whose stream ended: no later event shows their hole
            for session, segments in self.ended_at.items():
                expected = self.next_segment.get(session)
                if expected is not None and segments > expected:
                    self.lost_segments.append((session, expected, segments - 1))
                    self.next_segment[session] = segments

    def _convert_pending(self) -> None:
        while (item := self.pending.get()) is not None:
            name, cls, data, now = item
            message = decoded_or_none(cls, data)
            if message is not None:
                self._convert(name, message, now)

    def _on_message(self, channel: str, data: bytes) -> None:
        with self.lock:
            now = self.clock.now()
            cls = self.types.get(bytes(data[:8]))
            if channel not in self.raw:
                # Another program's type has no schema here (foxglove.Channel wants one for any encoding but
                # JSON: the context's channel, as Channel makes it, without).
                self.raw[channel] = foxglove.Channel(channel, message_encoding="lcm", schema=lcm_schema(cls),
                                                     context=self.context).base if cls is not None else \
                    self.context._create_channel(channel, message_encoding="lcm", schema=None)
            self.raw[channel].log(bytes(data), now)
            self.count += 1
            if cls is None or not channel.startswith(self.prefix):
                return
            if channel == self.prefix + names.SEGMENT and cls is primctl_msgs.segment_event_t:
                self._count_segment(decoded_or_none(cls, data))
            elif channel == self.prefix + names.STATUS and cls is primctl_msgs.engine_status_t:
                status = decoded_or_none(cls, data)
                if status is not None and status.state in ("finished", "stopped"):  # (every segment published)
                    self.ended_at[status.session] = status.segments
            try:
                self.pending.put_nowait((channel[len(self.prefix):], cls, bytes(data), now))
            except queue.Full:
                self.unconverted += 1

    def _count_segment(self, m) -> None:
        if m is None:
            return
        expected = self.next_segment.get(m.session)
        if expected is not None and m.segment > expected:
            self.lost_segments.append((m.session, expected, m.segment - 1))
        self.next_segment[m.session] = max(m.segment + 1, expected or 0)

    def _convert(self, name: str, message, now: int) -> None:
        stamp = timestamp_of(now)
        if self.robot is not None:
            if name == names.ROBOT and isinstance(message, primctl_msgs.joint_frame_t):
                self._log_transforms(message, stamp, now)
        elif name in (names.JOINTS, names.JOINTS_IN) and isinstance(message, primctl_msgs.joint_frame_t):
            if self.joint_source is None or (name == names.JOINTS and self.joint_source == names.JOINTS_IN):
                self.joint_source = name
            if name == self.joint_source:
                self._log_transforms(message, stamp, now)
        elif name == names.MARKERS and isinstance(message, primctl_msgs.marker_frame_t):
            self._log_markers(message, stamp, now)
        kind = _JSON_KINDS.get(name)
        if kind is not None and isinstance(message, kind):
            if name not in self.json:
                self.json[name] = foxglove.Channel(JSON_PREFIX + name.lower(), schema=json_schema(kind),
                                                   context=self.context)
            self.json[name].log(to_json(message, stamp), log_time=now)
            notice = notice_of(message)
            if isinstance(message, primctl_msgs.engine_status_t) and message.last_error != self.last_error:
                self.last_error = message.last_error
                notice = (LogLevel.Warning, f"engine: {message.last_error}") if message.last_error else None
            if notice is not None:
                level, text = notice
                self.events.log(Log(timestamp=stamp, level=level, message=text, name="primctl"), log_time=now)

    def _log_transforms(self, m, stamp: Timestamp, now: int) -> None:
        base = (m.base_position, m.base_orientation) if m.base_valid else (None, None)
        if self.robot is not None and not m.base_valid:  # (a robot frame without its base: at the origin)
            base = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
        try:
            frames = self.poser.link_frames(list(m.names), list(m.positions), *base)
        except (ValueError, KeyError):
            self.unposed += 1
            return
        world = {link: frames[k] for k, link in enumerate(self.links)}
        # (the human body's world is y-up, a robot's z-up as Foxglove's)
        up = _Y_UP_TO_Z_UP if self.robot is None else Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        transforms = [FrameTransform(timestamp=stamp, parent_frame_id=self.world, child_frame_id=self.body_frame,
                                     translation=Vector3(x=0.0, y=0.0, z=0.0), rotation=up)]
        for link in self.links:
            parent = self.parents[link]
            relative = world[link] if not parent else np.linalg.solve(world[parent], world[link])
            transforms.append(FrameTransform(timestamp=stamp, parent_frame_id=parent or self.body_frame,
                                             child_frame_id=link,
                                             translation=_vector(relative[:3, 3]),
                                             rotation=_quaternion(*quaternion_of(relative[:3, :3]))))
        self.transforms.log(FrameTransforms(transforms=transforms), log_time=now)

    def _log_markers(self, m, stamp: Timestamp, now: int) -> None:
        positions = marker_positions(m)
        if self.lab_to_model is not None:
            positions = positions @ self.lab_to_model.T
        identity = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        spheres = [SpherePrimitive(pose=Pose(position=_vector(p), orientation=identity),
                                   size=Vector3(x=MARKER_DIAMETER, y=MARKER_DIAMETER, z=MARKER_DIAMETER),
                                   color=_MARKER_COLOR)
                   for p in positions if np.all(np.isfinite(p))]
        entity = SceneEntity(timestamp=stamp, frame_id=self.body_frame, id="markers", spheres=spheres)
        self.markers.log(SceneUpdate(entities=[entity]), log_time=now)


def notice_of(message) -> tuple[LogLevel, str] | None:
    """The console's notice for an event, as a Log level and text; None for what the console does not say."""
    if isinstance(message, primctl_msgs.primitive_event_t):
        formed = message.kind == primctl_msgs.primitive_event_t.FORMED
        return LogLevel.Info, new_primitive_text(message) if formed else recognized_text(message)
    if isinstance(message, primctl_msgs.transition_event_t) and message.count == 1:
        return LogLevel.Info, new_transition_text(message)
    if isinstance(message, primctl_msgs.recognition_event_t):
        return LogLevel.Debug, recognizing_text(message)
    return None


class _DescriptionOnSubscribe(ServerListener):
    """Sends the URDF again when a client subscribes to /robot_description (to every subscriber of it: the
    server is one sink)."""

    def __init__(self, bridge):
        self.bridge = bridge  # () -> the FoxgloveBridge, or None before it is made

    def on_subscribe(self, client, channel) -> None:
        bridge = self.bridge()
        if bridge is not None and channel.topic == ROBOT_DESCRIPTION:
            bridge.description.log({"data": bridge.urdf}, log_time=bridge.clock.now())


class FoxgloveServer:
    """A Foxglove WebSocket server on 127.0.0.1 only, fed by a bridge on a bus of its own (an LCM instance on
    `url`, handled by a thread of its own), for `primctl start --foxglove`."""

    def __init__(self, url: str, body, port: int, prefix: str = names.DEFAULT_PREFIX, robot=None,
                 lab_to_model=None):
        self.context = foxglove.Context()
        self.bridge = None
        # The URDF is logged once, before any client is connected: each client subscribing to its topic gets it
        # then (Foxglove's URDF layer reads it from there), as a latched topic.
        listener = _DescriptionOnSubscribe(lambda: self.bridge)
        try:
            self.server = foxglove.start_server(name="primctl", host="127.0.0.1", port=port, context=self.context,
                                                server_listener=listener)
        except RuntimeError:  # the port is taken (foxglove says "Failed to bind port"): any free one, as the view
            self.server = foxglove.start_server(name="primctl", host="127.0.0.1", port=0, context=self.context,
                                                server_listener=listener)
        self.port = self.server.port
        self.bus = lcm.LCM(receiving_url(url))
        self.bridge = FoxgloveBridge(self.bus, self.context, body, prefix, robot=robot, lab_to_model=lab_to_model)
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._handle, name="foxglove-bus", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def _handle(self) -> None:
        while not self._stopping.is_set():
            try:
                self.bus.handle_timeout(100)
            except OSError:  # (a signal interrupting LCM's wait: look at _stopping again)
                continue

    def close(self) -> None:
        self._stopping.set()
        self._thread.join(timeout=2.0)
        self.bridge.close()
        self.server.stop()
