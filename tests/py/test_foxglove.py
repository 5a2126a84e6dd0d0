"""The MCAP that `primctl record` writes (live/recorder.py, live/foxglove_bridge.py), read back with the mcap reader
and its messages decoded with the schemas stored in the file: Foxglove's well-known ones (protobuf), the JSON ones,
the raw LCM ones. The bus is an in-process stand-in (the recorder subscribes and is handed messages as LCM hands
them), so nothing goes on the network; test_record.py runs the real command on UDP."""

import os
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import primctl_msgs
from primctl.kinematics.body import default_body
from primctl.live.foxglove_bridge import (EVENTS, MARKERS, ROBOT_DESCRIPTION, TRANSFORMS, lcm_definition,
                                          quaternion_of)
from primctl.live.recorder import URDF_ATTACHMENT, URDF_METADATA, McapRecorder
from primctl.sources.logs import log_events
from primctl.view.poses import JointFramePoser

FRAMES = 12


class FakeBus:
    """What the recorder uses of lcm.LCM: subscribe, unsubscribe; publish hands the message over at once."""

    def __init__(self):
        self.handlers = []

    def subscribe(self, pattern, handler):
        self.handlers.append(handler)
        return handler

    def unsubscribe(self, subscription):
        self.handlers.remove(subscription)

    def publish(self, channel, data):
        for handler in list(self.handlers):
            handler(channel, data)


def joint_frame(body, frame, rng):
    m = primctl_msgs.joint_frame_t()
    m.utime, m.session, m.frame = 1_000_000 + frame * 8333, 7, frame  # stream time: not the file's clock
    names = body.joint_names
    m.num_joints, m.names = len(names), list(names)
    m.positions = list(rng.uniform(-0.4, 0.4, len(names)))
    m.base_position = [0.1 * frame, 0.9, 0.2]
    angle = 0.1 * frame
    m.base_orientation = [np.cos(angle / 2), 0.0, np.sin(angle / 2), 0.0]
    m.base_valid = True
    return m


def marker_frame(frame):
    m = primctl_msgs.marker_frame_t()
    m.utime, m.session, m.frame, m.num_markers = 1_000_000 + frame * 8333, 7, frame, 3
    m.names = ["a", "b", "c"]
    m.positions = [[0.0, 1.0, 0.0], [0.1, 1.1, 0.0], [float("nan"), 0.0, 0.0]]
    m.valid = [True, frame % 2 == 0, False]
    return m


def events():
    formed = primctl_msgs.primitive_event_t()
    formed.kind, formed.node, formed.parent, formed.segment, formed.num_members, formed.members = 1, 3, 0, 4, 2, [2, 4]
    recognized = primctl_msgs.primitive_event_t()
    recognized.kind, recognized.node, recognized.segment, recognized.distance = 2, 3, 6, 1.25
    transition = primctl_msgs.transition_event_t()
    transition.from_node, transition.to_node, transition.count, transition.probability = 3, 5, 1, 0.5
    status = primctl_msgs.engine_status_t()
    status.state, status.frames = "running", 12
    return [("PRIMCTL_PRIMITIVE", formed), ("PRIMCTL_PRIMITIVE", recognized), ("PRIMCTL_TRANSITION", transition),
            ("PRIMCTL_STATUS", status)]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    body = default_body()
    path = tmp_path_factory.mktemp("foxglove") / "take.mcap"
    bus, rng = FakeBus(), np.random.default_rng(3)
    recorder = McapRecorder(bus, path, body)
    sent = []
    for frame in range(FRAMES):
        joints = joint_frame(body, frame, rng)
        sent += [("PRIMCTL_JOINTS", joints.encode()), ("PRIMCTL_MARKERS", marker_frame(frame).encode())]
        if frame == FRAMES // 2:
            sent += [(channel, m.encode()) for channel, m in events()]
    sent.append(("SOMEONE_ELSES", b"not an LCM type of primctl"))
    for channel, data in sent:
        bus.publish(channel, data)
    recorder.close()
    return path, body, sent


def read_all(path):
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        messages = list(reader.iter_messages(log_time_order=False))
        handle.seek(0)
        decoded = {}
        for schema, channel, message, value in reader.iter_decoded_messages(
                topics=[TRANSFORMS, MARKERS, EVENTS], log_time_order=False):
            decoded.setdefault(channel.topic, []).append((message, value))
        handle.seek(0)
        attachments = list(make_reader(handle).iter_attachments())
        handle.seek(0)
        metadata = list(make_reader(handle).iter_metadata())
    return summary, messages, decoded, attachments, metadata


def urdf_links(urdf: str) -> set[str]:
    return {link.get("name") for link in ET.fromstring(urdf).iter("link")}


def test_channels_use_foxglove_schemas_and_the_raw_lcm_ones_once(recording):
    path, body, sent = recording
    summary, _, _, _, _ = read_all(path)
    channels = {c.topic: (c.message_encoding, summary.schemas.get(c.schema_id)) for c in summary.channels.values()}
    expected = {TRANSFORMS: "foxglove.FrameTransforms", MARKERS: "foxglove.SceneUpdate", EVENTS: "foxglove.Log"}
    for topic, name in expected.items():
        encoding, schema = channels[topic]
        assert (encoding, schema.name, schema.encoding) == ("protobuf", name, "protobuf")
    # Each LCM channel once, raw, with its LCM type as schema; no /json duplicates any more.
    for channel in ("PRIMCTL_JOINTS", "PRIMCTL_MARKERS", "PRIMCTL_PRIMITIVE", "PRIMCTL_TRANSITION", "PRIMCTL_STATUS"):
        encoding, schema = channels[channel]
        assert encoding == "lcm" and schema.encoding == "lcm" and schema.name.startswith("primctl_msgs.")
        kind = getattr(primctl_msgs, schema.name.split(".")[1])
        assert schema.data.decode() == lcm_definition(kind) and "int64_t utime;" in schema.data.decode()
    assert channels["SOMEONE_ELSES"][0] == "lcm" and channels["SOMEONE_ELSES"][1] is None
    assert not [t for t in channels if t.endswith("/json")]
    assert channels[ROBOT_DESCRIPTION][1].name == "std_msgs/String"
    # A replay reads the raw channels back byte for byte.
    assert [(c, d) for c, d, _ in log_events(path)] == sent


def test_every_link_of_the_urdf_has_a_transform_in_every_frame_matching_the_cores_kinematics(recording):
    path, body, sent = recording
    _, _, decoded, attachments, metadata = read_all(path)
    links = urdf_links(body.urdf)
    frames = decoded[TRANSFORMS]
    assert len(frames) == FRAMES
    poser = JointFramePoser(body)
    joint_messages = [primctl_msgs.joint_frame_t.decode(d) for c, d in sent if c == "PRIMCTL_JOINTS"]
    for (message, value), joints in zip(frames, joint_messages):
        by_child = {t.child_frame_id: t for t in value.transforms}
        assert links <= set(by_child), links - set(by_child)
        assert len(by_child) == len(value.transforms)  # one parent per frame
        # Composing the parent-relative transforms up to the body frame gives the core's forward kinematics.
        expected = poser.link_frames(list(joints.names), list(joints.positions), joints.base_position,
                                     joints.base_orientation)
        for k, link in enumerate(body.model.link_names):
            pose, frame = np.eye(4), link
            while frame in by_child and by_child[frame].parent_frame_id != "world":
                t = by_child[frame]
                q, p = t.rotation, t.translation
                step = np.eye(4)
                step[:3, :3] = _matrix(q.w, q.x, q.y, q.z)
                step[:3, 3] = [p.x, p.y, p.z]
                pose = step @ pose
                frame = t.parent_frame_id
            assert frame == "body"
            np.testing.assert_allclose(pose, expected[k], atol=1e-9, err_msg=link)
        stamp = value.transforms[0].timestamp
        assert all(t.timestamp == stamp for t in value.transforms)
        assert stamp.seconds * 10**9 + stamp.nanos == message.log_time
    assert [a.name for a in attachments] == [URDF_ATTACHMENT] and attachments[0].data.decode() == body.urdf
    assert metadata[0].name == URDF_METADATA and metadata[0].metadata["urdf"] == body.urdf


def _matrix(w, x, y, z):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_one_clock_markers_as_spheres_events_as_logs_and_enums_as_strings(recording):
    import json

    path, _, _ = recording
    _, messages, decoded, _, _ = read_all(path)
    by_channel = {}
    for _, channel, message in messages:
        by_channel.setdefault(channel.topic, []).append(message.log_time)
    for topic, times in by_channel.items():  # one clock that never goes back, on every channel
        assert times == sorted(times), topic
    # The Foxglove messages are stamped with their raw message's receive time: the same instants.
    raw = {m.log_time for _, c, m in messages if c.message_encoding == "lcm"}
    assert {m.log_time for _, c, m in messages if c.topic in (TRANSFORMS, MARKERS, EVENTS)} <= raw
    times = sorted(m.log_time for _, _, m in messages)
    assert all(m.publish_time == m.log_time for _, _, m in messages)
    assert 1.6e18 < times[0] < 4e18  # nanoseconds since the epoch (not the frames' stream time, 1 s)
    spheres = [len(value.entities[0].spheres) for _, value in decoded[MARKERS]]
    assert spheres == [2 if k % 2 == 0 else 1 for k in range(FRAMES)]  # the seen markers only
    for message, value in decoded[MARKERS]:
        stamp = value.entities[0].timestamp
        assert stamp.seconds * 10**9 + stamp.nanos == message.log_time
    logs = [(value.level, value.message) for _, value in decoded[EVENTS]]
    assert logs == [(2, "new primitive 3 (under 0, from 2 segments)"), (2, "recognized primitive 3 (distance 1.2)"),
                    (2, "new transition 3 -> 5")]
    primitive = [(json.loads(m.data), m.log_time) for _, c, m in messages if c.topic == "/primctl/primitive"]
    assert [p["kind"] for p, _ in primitive] == ["formed", "recognized"]
    for p, log_time in primitive:
        assert "utime" not in p and p["timestamp"]["sec"] * 10**9 + p["timestamp"]["nsec"] == log_time


@pytest.mark.parametrize("seed", range(5))
def test_quaternion_of_a_rotation_gives_it_back(seed):
    rng = np.random.default_rng(seed)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        rotation = _matrix(*q)
        got = quaternion_of(rotation)
        assert abs(np.linalg.norm(got) - 1.0) < 1e-12
        np.testing.assert_allclose(_matrix(*got), rotation, atol=1e-12)


def test_the_live_server_listens_on_loopback_and_sends_the_notices_to_a_subscriber():
    """`primctl start --foxglove`'s server (FoxgloveServer), spoken to as Foxglove does (the foxglove.sdk.v1
    WebSocket protocol: serverInfo, advertise, subscribe, binary message data), on an in-process LCM bus."""
    import json

    import websocket

    from primctl.live.foxglove_bridge import FoxgloveServer

    server = FoxgloveServer("memq://", default_body(), 0)
    try:
        assert server.url.startswith("ws://127.0.0.1:")
        ws = websocket.create_connection(server.url, subprotocols=["foxglove.sdk.v1"], timeout=10)
        try:
            assert json.loads(ws.recv())["op"] == "serverInfo"
            advertised = json.loads(ws.recv())
            assert advertised["op"] == "advertise"
            channels = {c["topic"]: c for c in advertised["channels"]}
            assert channels[EVENTS]["schemaName"] == "foxglove.Log"
            assert channels[TRANSFORMS]["schemaName"] == "foxglove.FrameTransforms"
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 9, "channelId": channels[EVENTS]["id"]}]}))
            formed = events()[0][1]
            for _ in range(50):  # until the subscription is in place (the server takes it asynchronously)
                server.bus.publish("PRIMCTL_PRIMITIVE", formed.encode())
                ws.settimeout(0.2)
                try:
                    frame = ws.recv()
                except websocket.WebSocketTimeoutException:
                    continue
                if isinstance(frame, bytes):
                    break
            assert isinstance(frame, bytes) and frame[0] == 1  # message data
            assert int.from_bytes(frame[1:5], "little") == 9
            assert b"new primitive 3 (under 0, from 2 segments)" in frame[13:]
        finally:
            ws.close()
    finally:
        server.close()


def test_the_live_server_sends_the_urdf_to_every_client_that_subscribes_to_it():
    # `start --foxglove` logged /robot_description once, when the server started, before any client could be
    # connected: Foxglove's URDF layer on that topic never got the body (docs/live.md tells to use it), in a
    # session watched from its start as in one joined later. Each subscriber gets it, as a latched topic.
    import json

    import websocket

    from primctl.live.foxglove_bridge import FoxgloveServer

    server = FoxgloveServer("memq://", default_body(), 0)
    try:
        for client in range(2):  # one after the other: the second joins later
            ws = websocket.create_connection(server.url, subprotocols=["foxglove.sdk.v1"], timeout=10)
            try:
                assert json.loads(ws.recv())["op"] == "serverInfo"
                channels = {c["topic"]: c for c in json.loads(ws.recv())["channels"]}
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": 5 + client, "channelId": channels[ROBOT_DESCRIPTION]["id"]}]}))
                frame = ws.recv()
                while not isinstance(frame, bytes):
                    frame = ws.recv()
                assert frame[0] == 1 and int.from_bytes(frame[1:5], "little") == 5 + client
                assert json.loads(frame[13:])["data"] == server.bridge.urdf
            finally:
                ws.close()
    finally:
        server.close()


def test_a_foxglove_port_in_use_is_served_on_a_free_one_as_the_live_view_is():
    # `primctl start --foxglove` on a port another program (or the session's own live view, --view-port the
    # same) listens on ended in an internal error (foxglove's RuntimeError "Failed to bind port", exit 70).
    import socket

    from primctl.live.foxglove_bridge import FoxgloveServer

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen(1)
    port = taken.getsockname()[1]
    try:
        server = FoxgloveServer("memq://", default_body(), port)
        try:
            assert server.port not in (port, 0) and server.url == f"ws://127.0.0.1:{server.port}"
            with socket.create_connection(("127.0.0.1", server.port), timeout=5):
                pass
        finally:
            server.close()
    finally:
        taken.close()


def test_the_json_channels_are_strict_json_exact_in_javascript_too(tmp_path):
    """A NaN or an infinity on the bus (any program's event, a status) was written as the token NaN or Infinity,
    which is not JSON (Foxglove's and every strict parser refuse the message); the sessions' ids (62 bits) and
    frame numbers near 2^63 were JSON numbers that JavaScript rounds (2^62 + 1 read as 2^62): now null and
    decimal strings."""
    import json

    path = tmp_path / "odd.mcap"
    bus = FakeBus()
    recorder = McapRecorder(bus, path, default_body())
    session = 2 ** 62 + 1
    segment = primctl_msgs.segment_event_t()
    segment.session, segment.segment, segment.start_frame, segment.end_frame = session, 3, 2 ** 63 - 300, 2 ** 63 - 1
    segment.node, segment.distance, segment.learned = 2, float("nan"), True
    prediction = primctl_msgs.prediction_event_t()
    prediction.session, prediction.from_node, prediction.num_next = session, 2, 2
    prediction.next_nodes, prediction.probabilities = [5, 3], [float("inf"), 0.25]
    status = primctl_msgs.engine_status_t()
    status.session, status.state, status.frames, status.ik_rms_mm = 7, "running", 12, float("-inf")
    for channel, message in (("PRIMCTL_SEGMENT", segment), ("PRIMCTL_PREDICTION", prediction),
                             ("PRIMCTL_STATUS", status)):
        bus.publish(channel, message.encode())
    recorder.close()

    def strict(text):
        return json.loads(text, parse_constant=lambda token: pytest.fail(f"{token} is not JSON: {text}"))
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        shown = {c.topic: strict(m.data) for _, c, m in reader.iter_messages() if c.topic.startswith("/primctl/")}
        handle.seek(0)
        schemas = {c.topic: json.loads(s.data) for s, c, _ in make_reader(handle).iter_messages()
                   if c.topic.startswith("/primctl/")}
    assert shown["/primctl/segment"]["session"] == str(session)
    assert shown["/primctl/segment"]["start_frame"] == str(2 ** 63 - 300)
    assert shown["/primctl/segment"]["end_frame"] == str(2 ** 63 - 1)
    assert shown["/primctl/segment"]["distance"] is None and shown["/primctl/segment"]["segment"] == 3
    assert shown["/primctl/prediction"]["probabilities"] == [None, 0.25]
    assert shown["/primctl/status"]["ik_rms_mm"] is None and shown["/primctl/status"]["session"] == 7
    properties = schemas["/primctl/segment"]["properties"]
    assert "string" in properties["session"]["type"] and "null" in properties["distance"]["type"]


def test_holes_in_each_sessions_segment_numbering_are_counted_by_the_recording(tmp_path):
    bus = FakeBus()
    recorder = McapRecorder(bus, tmp_path / "holes.mcap", default_body())
    for session, numbers in ((9, [4, 5, 8, 9, 12]), (10, [0, 1, 2])):  # (9: recorded from the middle of a session)
        for number in numbers:
            segment = primctl_msgs.segment_event_t()
            segment.session, segment.segment = session, number
            bus.publish("PRIMCTL_SEGMENT", segment.encode())
    bus.publish("OTHER_SEGMENT", segment.encode())  # another prefix's: not this bus's engine
    for session, state, segments in ((9, "running", 20), (10, "running", 4), (10, "finished", 5)):
        status = primctl_msgs.engine_status_t()
        status.session, status.state, status.segments = session, state, segments
        bus.publish("PRIMCTL_STATUS", status.encode())
    recorder.close()
    # session 10's engine finished with 5 segments (0 to 4): the last two events never came
    assert recorder.lost_segments == [(9, 6, 7), (9, 10, 11), (10, 3, 4)]


def test_joint_frames_of_joints_the_body_does_not_have_get_no_transforms(tmp_path):
    # `record --model talos.urdf` of a session's human joint frames logged a transform of every TALOS link per
    # frame: the robot in its zero pose, carried along by the human's base pose (the frames' joints, none of them
    # TALOS's, were read as zeros), where docs/live.md says such frames are recorded raw and get no transforms.
    from primctl.kinematics.body import load_body
    from primctl.kinematics.robots import load_robot

    robot = load_body(load_robot("talos").urdf_path)
    path = tmp_path / "talos.mcap"
    bus, rng = FakeBus(), np.random.default_rng(4)
    recorder = McapRecorder(bus, path, robot)
    for frame in range(FRAMES):
        bus.publish("PRIMCTL_JOINTS", joint_frame(default_body(), frame, rng).encode())
    recorder.close()
    summary, messages, decoded, _, _ = read_all(path)
    assert TRANSFORMS not in decoded and recorder.unposed == FRAMES
    assert sum(1 for _, channel, _ in messages if channel.topic == "PRIMCTL_JOINTS") == FRAMES  # (raw, all)
    # The body's own joint frames are posed, as before.
    path = tmp_path / "own.mcap"
    bus = FakeBus()
    recorder = McapRecorder(bus, path, default_body())
    for frame in range(FRAMES):
        bus.publish("PRIMCTL_JOINTS", joint_frame(default_body(), frame, rng).encode())
    recorder.close()
    assert len(read_all(path)[2][TRANSFORMS]) == FRAMES and recorder.unposed == 0


def test_joint_frames_of_an_amc_without_its_skeleton_are_posed_as_offline():
    # 13_30.amc.gz has no ASF beside it: its channels are numbered (root.0, lowerback.0, ...) and offline they
    # are the CMU skeleton's degrees of freedom in AMC order. The live view and the recordings looked them up by
    # name and found none: every frame of `start --source 13_30.amc.gz` was drawn as the body at rest.
    from primctl import data
    from primctl.kinematics.body import forward, motion_configurations
    from primctl.sources import open_source
    from primctl.view.poses import default_skeleton

    body, recording = default_body(), open_source(data.recording("13_30"))
    assert recording.channel_names[:2] == ["root.0", "root.1"]
    c = motion_configurations(recording.motion, body, default_skeleton())
    offline, _ = forward(body, c)
    poser = JointFramePoser(body)
    for frame in (0, 700, 1800):
        live = poser.link_frames(recording.channel_names, np.deg2rad(recording.motion.frames[frame]))
        # (the base is placed on the floor live: the links relative to the root link are compared)
        relative = lambda frames: np.linalg.solve(frames[:1], frames)
        assert np.allclose(relative(live), relative(offline[frame]), atol=1e-9), frame


def test_a_robot_session_s_configurations_are_posed_on_the_robot_for_foxglove(tmp_path):
    # A session on a robot (`start --robot g1`) was recorded with the robot's configurations (ROBOT) raw only:
    # Foxglove showed the human or nothing. `record --robot g1` poses them on the robot's URDF, whose meshes it
    # attaches as file:// URIs of the files found here (package:// URIs need a ROS package path to load).
    from primctl import _core
    from primctl.kinematics.robots import load_robot
    from primctl.kinematics.rotations import quaternion_rotation

    robot = load_robot("g1")
    path, bus, rng = tmp_path / "g1.mcap", FakeBus(), np.random.default_rng(5)
    recorder = McapRecorder(bus, path, default_body(), robot=robot)
    sent = []
    for frame in range(FRAMES):
        m = primctl_msgs.joint_frame_t()
        m.utime, m.session, m.frame = 1_000_000 + frame * 8333, 7, frame
        m.num_joints, m.names = len(robot.joint_names), list(robot.joint_names)
        m.positions = list(np.clip(rng.uniform(-0.3, 0.3, len(robot.joint_names)), robot.lower_limits,
                                   robot.upper_limits))
        m.base_position, m.base_orientation, m.base_valid = [0.05 * frame, 0.0, 0.78], [1.0, 0.0, 0.0, 0.0], True
        sent.append(m)
        bus.publish("PRIMCTL_ROBOT", m.encode())
        bus.publish("PRIMCTL_JOINTS_IN", joint_frame(default_body(), frame, rng).encode())  # the human's: raw
    recorder.close()
    summary, messages, decoded, attachments, metadata = read_all(path)
    assert len(decoded[TRANSFORMS]) == FRAMES and recorder.unposed == 0
    assert sum(1 for _, channel, _ in messages if channel.topic == "PRIMCTL_JOINTS_IN") == FRAMES
    urdf = next(a.data.decode() for a in attachments if a.name == URDF_ATTACHMENT)
    assert urdf_links(urdf) == set(robot.model.link_names) and "package://" not in urdf
    meshes = [e.get("filename") for e in ET.fromstring(urdf).iter("mesh")]
    assert meshes and all(m.startswith("file://") and os.path.isfile(m[len("file://"):]) for m in meshes)
    # A link's world pose composed from the recorded transforms is the core's forward kinematics of the frame.
    m = sent[-1]
    frames, _ = _core.forward_kinematics(robot.model, np.array([m.base_position]),
                                         quaternion_rotation(m.base_orientation)[None],
                                         robot.with_mimics(np.array([m.positions])))
    recorded = {t.child_frame_id: t for t in decoded[TRANSFORMS][-1][1].transforms}
    link = robot.model.link_names[-1]
    pose, name = np.eye(4), link
    while name != "world":
        t = recorded[name]
        step = np.eye(4)
        step[:3, :3] = quaternion_rotation([t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z])
        step[:3, 3] = [t.translation.x, t.translation.y, t.translation.z]
        pose, name = step @ pose, t.parent_frame_id
    assert np.allclose(pose, frames[0][list(robot.model.link_names).index(link)], atol=1e-9)


def test_record_takes_a_robot_or_a_model_not_both(tmp_path):
    from conftest import run_primctl
    from primctl.kinematics.body import MODELS

    result = run_primctl("record", "-o", tmp_path / "r.mcap", "--robot", "g1", "--model",
                         os.path.join(MODELS, "cmu86.urdf"), check=False)
    assert result.returncode == 2 and "give one of them" in result.stderr and not (tmp_path / "r.mcap").exists()
    # A robot session's markers are recorded raw only: an up axis to turn them would change nothing.
    result = run_primctl("record", "-o", tmp_path / "r.mcap", "--robot", "g1", "--up-axis", "z", check=False)
    assert result.returncode == 2 and "--up-axis" in result.stderr and not (tmp_path / "r.mcap").exists()


def test_a_robot_s_mesh_uris_for_foxglove_are_uris_of_the_files_whatever_their_names(tmp_path):
    # "file://" + the path was written as it was: a folder named "robot #2" made the rest of the path a URI
    # fragment and "100%" an escape, so a viewer reading the URI (Foxglove's) loaded another file or none.
    from urllib.parse import unquote, urlparse

    from primctl.kinematics.robots import urdf_with_file_uris

    folder = tmp_path / "lab robot #2 100%"
    (folder / "meshes").mkdir(parents=True)
    (folder / "meshes" / "foot a&b.stl").write_bytes(b"solid x\nendsolid x\n")
    urdf = ('<robot name="r"><link name="foot"><visual><geometry><mesh filename="meshes/foot a&amp;b.stl"/>'
            '</geometry></visual></link></robot>')
    written = ET.fromstring(urdf_with_file_uris(urdf, str(folder))).find("link/visual/geometry/mesh").get("filename")
    uri = urlparse(written)
    assert uri.scheme == "file" and not uri.fragment and not uri.query, written
    assert unquote(uri.path) == str(folder / "meshes" / "foot a&b.stl"), written


def test_a_lab_s_markers_streamed_in_its_own_axes_are_recorded_turned_as_the_engine_fits_them(tmp_path):
    # `start --source lcm --up-axis z` has the engine turn a Z-up lab's markers into the body's Y-up frame, whose
    # poses go out on JOINTS; the markers, drawn as they came on the bus in the body's frame, lay on their side
    # beside the upright body in Foxglove (and the live view). Turned as the engine turns them; raw kept raw.
    from primctl.kinematics.lab_frame import lab_to_model
    from primctl.live.replay import marker_message

    turn = lab_to_model("z")
    lab = np.array([[0.1, 0.2, 1.7], [0.3, -0.1, 0.05], [0.0, 0.0, 0.0]])  # a head and a foot, Z up
    path, bus = tmp_path / "lab.mcap", FakeBus()
    recorder = McapRecorder(bus, path, default_body(), lab_to_model=turn)
    bus.publish("PRIMCTL_MARKERS", marker_message(0, 0, ["head", "toe", "hidden"],
                                                  np.where([[1], [1], [0]], lab, np.nan)))
    recorder.close()
    _, messages, decoded, _, _ = read_all(path)
    spheres = decoded[MARKERS][0][1].entities[0].spheres
    drawn = np.array([[s.pose.position.x, s.pose.position.y, s.pose.position.z] for s in spheres])
    assert np.allclose(drawn, lab[:2] @ turn.T) and drawn[0, 1] > 1.6  # the head up, along the body's y
    raw = next(m for _, c, m in messages if c.topic == "PRIMCTL_MARKERS")
    assert np.allclose(np.array(primctl_msgs.marker_frame_t.decode(raw.data).positions)[:2], lab[:2])


def test_the_live_view_draws_a_lab_s_markers_turned_as_the_engine_fits_them():
    from primctl.kinematics.lab_frame import lab_to_model
    from primctl.live.replay import marker_message
    from primctl.view.live import LiveView

    lab = np.array([[0.1, 0.2, 1.7], [0.3, -0.1, 0.05]])
    for axis, expected in (("z", lab @ lab_to_model("z").T), (None, lab)):
        view = LiveView(default_body(), port=0, lab_to_model=None if axis is None else lab_to_model(axis))
        try:
            assert view.drawn_markers() is None
            view.marker_frame(marker_message(0, 0, ["head", "toe"], lab))
            assert np.allclose(view.drawn_markers(), expected), axis
        finally:
            view.close()


def test_a_marker_a_bridge_sends_valid_at_the_origin_is_drawn_and_recorded_hidden_as_the_engine_takes_it(tmp_path):
    # Vicon DataStream and NatNet give an occluded marker as (0, 0, 0); a bridge passing it on flagged valid had
    # primd fit the body to the lab's origin, and the view and the recording drew a marker there. The engine now
    # takes it as hidden (as a C3D file's gap); the view and Foxglove draw it so, one rule (marker_positions).
    import primctl_msgs
    from primctl.live.lcm_messages import marker_positions
    from primctl.view.live import LiveView

    m = primctl_msgs.marker_frame_t()
    m.num_markers, m.names = 3, ["head", "knee", "toe"]
    m.positions, m.valid = [[0.1, 1.7, 0.2], [0.0, 0.0, 0.0], [0.3, 0.05, float("nan")]], [True, True, True]
    shown = marker_positions(m)
    assert np.allclose(shown[0], [0.1, 1.7, 0.2]) and np.isnan(shown[1:]).all()
    view = LiveView(default_body(), port=0)
    try:
        view.marker_frame(m.encode())
        assert np.isnan(view.drawn_markers()[1]).all() and np.isfinite(view.drawn_markers()[0]).all()
    finally:
        view.close()
    path, bus = tmp_path / "zero.mcap", FakeBus()
    recorder = McapRecorder(bus, path, default_body())
    bus.publish("PRIMCTL_MARKERS", m.encode())
    recorder.close()
    _, _, decoded, _, _ = read_all(path)
    spheres = decoded[MARKERS][0][1].entities[0].spheres
    assert [[s.pose.position.x, s.pose.position.y, s.pose.position.z] for s in spheres] == [
        pytest.approx([0.1, 1.7, 0.2])]


def test_a_robot_s_meshes_not_found_here_are_said_when_recorded_for_foxglove(tmp_path):
    # A mesh the URDF names that is not found here kept its package:// URI, which Foxglove cannot load outside
    # ROS: the links were drawn without it and nothing said so. The recording says which.
    import dataclasses

    from primctl.kinematics.robots import load_robot

    g1 = load_robot("g1")
    first = ET.fromstring(g1.urdf).find(".//mesh").get("filename")
    lost = dataclasses.replace(g1, urdf=g1.urdf.replace(first, "package://nowhere/meshes/lost.stl", 1))
    recorder = McapRecorder(FakeBus(), tmp_path / "g1.mcap", default_body(), robot=lost)
    recorder.close()
    assert recorder.missing_meshes == ["package://nowhere/meshes/lost.stl"]
    from primctl.kinematics.robots import missing_meshes_note
    note = missing_meshes_note(lost, recorder.missing_meshes)
    assert note.startswith("note: 1 of g1's meshes are not found here (package://nowhere/meshes/lost.stl)"), note
    assert McapRecorder(FakeBus(), tmp_path / "g1b.mcap", default_body(), robot=g1).missing_meshes == []


@pytest.mark.parametrize("renamed", ["body", "world"])
def test_a_robot_whose_link_is_named_as_a_frame_of_the_recording_is_posed_under_one_root(tmp_path, renamed):
    # A robot's root link named "body" (a common name) or a `world` link fixed to the pelvis (simulators'): the
    # recording's own frames are "world" and "body" above the robot's root, so its transforms made a link its own
    # parent ("body" under "body") or a loop (world -> body -> world), and Foxglove could not place the robot.
    from primctl import _core
    from primctl.kinematics.robots import load_robot
    from primctl.kinematics.rotations import quaternion_rotation
    from test_own_robot import urdf_text, write_robot

    urdf = urdf_text()
    if renamed == "body":
        urdf = re.sub(r'"pelvis"', '"body"', urdf)
    else:
        urdf = urdf.replace('<robot name="mine">\n', '<robot name="mine">\n<link name="world"/><joint name="fix" '
                            'type="fixed"><parent link="world"/><child link="pelvis"/></joint>\n')
    path = write_robot(tmp_path, "mine", urdf)
    if renamed == "body":
        (tmp_path / "mine.toml").write_text((tmp_path / "mine.toml").read_text().replace('robot = "pelvis"',
                                                                                          'robot = "body"'))
    robot = load_robot(str(path))
    assert renamed in robot.model.link_names
    bus, rng = FakeBus(), np.random.default_rng(3)
    recorder = McapRecorder(bus, tmp_path / "r.mcap", default_body(), robot=robot)
    m = primctl_msgs.joint_frame_t()
    m.utime, m.session, m.frame = 1_000_000, 7, 0
    m.num_joints, m.names = len(robot.joint_names), list(robot.joint_names)
    m.positions = list(np.clip(rng.uniform(-0.3, 0.3, len(robot.joint_names)), robot.lower_limits,
                               robot.upper_limits))
    m.base_position, m.base_orientation, m.base_valid = [0.2, 0.1, 0.8], [1.0, 0.0, 0.0, 0.0], True
    bus.publish("PRIMCTL_ROBOT", m.encode())
    recorder.close()
    _, _, decoded, _, _ = read_all(tmp_path / "r.mcap")
    transforms = decoded[TRANSFORMS][-1][1].transforms
    children = [t.child_frame_id for t in transforms]
    assert len(children) == len(set(children)), children  # one parent each
    parents = {t.child_frame_id: t for t in transforms}
    roots = {t.parent_frame_id for t in transforms} - set(children)
    assert len(roots) == 1, roots
    frames, _ = _core.forward_kinematics(robot.model, np.array([m.base_position]), np.eye(3)[None],
                                         np.array([m.positions]))
    for k, link in enumerate(robot.model.link_names):
        pose, name, seen = np.eye(4), link, set()
        while name in parents:
            assert name not in seen, f"{link}: its frames loop through {name}"
            seen.add(name)
            t = parents[name]
            step = np.eye(4)
            step[:3, :3] = quaternion_rotation([t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z])
            step[:3, 3] = [t.translation.x, t.translation.y, t.translation.z]
            pose, name = step @ pose, t.parent_frame_id
        assert np.allclose(pose, frames[0][k], atol=1e-9), link


def test_a_robot_floating_from_a_world_link_is_described_to_foxglove_as_the_body_posed(tmp_path):
    # The model leaves out a world link floating the body (its root is the pelvis): the URDF given to Foxglove kept
    # that link and its floating joint, a second parent of the pelvis beside the recorded transforms.
    from primctl.kinematics.robots import load_robot
    from test_own_robot import urdf_text, write_robot

    urdf = urdf_text().replace('<robot name="mine">\n', '<robot name="mine">\n<link name="world"/><joint '
                               'name="root_joint" type="floating"><parent link="world"/><child link="pelvis"/>'
                               '</joint>\n')
    robot = load_robot(str(write_robot(tmp_path, "mine", urdf)))
    recorder = McapRecorder(FakeBus(), tmp_path / "r.mcap", default_body(), robot=robot)
    recorder.close()
    _, _, _, attachments, _ = read_all(tmp_path / "r.mcap")
    described = next(a.data.decode() for a in attachments if a.name == URDF_ATTACHMENT)
    assert urdf_links(described) == set(robot.model.link_names)
    joints = {j.get("name"): j.get("type") for j in ET.fromstring(described).iter("joint")}
    assert "root_joint" not in joints and len(joints) == len(robot.joint_names)
    assert all(m.get("filename").startswith("package://") for m in ET.fromstring(described).iter("mesh"))
