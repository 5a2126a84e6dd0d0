"""Publishing recordings on LCM as the engine's input: joint frames (AMC, BVH) or marker frames (C3D, or
virtual markers of a joint-angle recording), at the recording's rate times `speed` (0: as fast as the bus takes
them, paced so the kernel's socket buffers do not overflow); and recordings of the bus (MCAP, LCM logs) again,
as they were recorded. The recordings are opened by primctl.sources."""

from __future__ import annotations

import secrets
import time

import numpy as np

import primctl_msgs
from primctl.kinematics.retargeting import quaternions
from primctl.live.names import DEFAULT_PREFIX, JOINTS_IN, MARKERS
from primctl.live.lcm_messages import decoded_or_none
from primctl.mocap.errors import warn_input
from primctl.sources.logs import log_events

PACE_SECONDS = 0.001  # between frames when speed is 0
# Seconds between two messages of a log beyond which (or any step back) its clock jumped: a replay does not
# wait (a gap longer than this is no pause of the take worth replaying).
MAX_LOG_GAP = 10.0


def new_session_id() -> int:
    """A session id (never 0, which stands for sources outside any session), random so that sessions started
    on one bus at the same moment are told apart."""
    return secrets.randbits(62) | 1


def joint_message(frame: int, utime: int, names, values, session: int = 0, base_position=None,
                  base_orientation=None) -> bytes:
    """A joint frame; with a base pose (position (3,) metres, quaternion w, x, y, z), a body configuration."""
    msg = primctl_msgs.joint_frame_t()
    msg.utime, msg.session, msg.frame, msg.num_joints = utime, session, frame, len(names)
    msg.names = list(names)
    msg.positions = [float(v) for v in values]
    msg.base_valid = base_position is not None
    if base_position is not None:
        msg.base_position = [float(v) for v in base_position]
        msg.base_orientation = [float(v) for v in base_orientation]
    return msg.encode()


def marker_message(frame: int, utime: int, names, positions: np.ndarray, session: int = 0) -> bytes:
    msg = primctl_msgs.marker_frame_t()
    msg.utime, msg.session, msg.frame, msg.num_markers = utime, session, frame, len(names)
    msg.names = list(names)
    seen = np.isfinite(positions).all(axis=1)
    msg.valid = [bool(v) for v in seen]
    msg.positions = [[float(v) for v in row] for row in np.where(seen[:, None], positions, 0.0)]
    return msg.encode()


def command_message(command: str, argument: str = "", session: int = 0) -> bytes:
    msg = primctl_msgs.command_t()
    msg.utime, msg.session = int(time.time() * 1e6), session
    msg.command, msg.argument = command, argument
    return msg.encode()


def root_poses(recording):
    """For a joint-angle recording: frame -> (base position (3,) m, quaternion w, x, y, z) of its root where the
    recording puts it, as `show pose` draws it (view.poses.recording_configurations), or (None, None) where a
    frame's is not known (a value missing) or the recording's root cannot be placed. Its joint frames carry it
    for the live view and Foxglove, which drew a body without one at its first frame's height, at the origin (a
    jump that never left the ground, a crouch above it, a walk on the spot); the engine learns from the channels
    alone."""
    from primctl.kinematics.body import BodyModelError
    from primctl.view.poses import default_body, drawn_body, recording_configurations

    try:
        c = recording_configurations(recording, drawn_body(recording) or default_body())
    except (BodyModelError, ValueError, KeyError):
        return lambda i: (None, None)
    positions, orientations = c.base_positions, quaternions(c.base_rotations)
    known = np.isfinite(positions).all(axis=1) & np.isfinite(orientations).all(axis=1)
    return lambda i: (positions[i], orientations[i]) if known[i] else (None, None)


def replay(bus, recording, prefix: str = DEFAULT_PREFIX, speed: float = 1.0, stop=None, on_frame=None,
           angle_scale: float = 1.0, limit: int | None = None, session: int = 0, human=None) -> int:
    """Publishes every frame of a sources.Recording; returns the number of frames sent. Joint angles go
    out in radians (file values times angle_scale: pi/180 for AMC and BVH degrees), with the recording's root pose
    (root_poses). `stop()` ends it early;
    `on_frame(i)` is called after each frame; `limit` stops after that many frames; the frames carry
    `session` (0: outside any session). `human` (pipeline.retarget.HumanMotion of a joint-angle recording): its
    body's configurations go out instead, by URDF joint with the base pose (what an engine on a robot
    retargets)."""
    rate = recording.frame_rate
    start = time.monotonic()
    if recording.markers is not None:
        names, channel = recording.body.marker_names, prefix + MARKERS
        frames = recording.markers
        encode = lambda i: marker_message(i, int(i * 1e6 / rate), names, frames[i], session)
    elif human is not None:
        names, channel, c = human.body.joint_names, prefix + JOINTS_IN, human.configurations
        frames, orientations = c.joints, quaternions(c.base_rotations)
        encode = lambda i: joint_message(i, int(i * 1e6 / rate), names, frames[i], session, c.base_positions[i],
                                         orientations[i])
    else:
        names, channel = recording.channel_names, prefix + JOINTS_IN
        frames = recording.motion.frames * angle_scale
        base = root_poses(recording)
        encode = lambda i: joint_message(i, int(i * 1e6 / rate), names, frames[i], session, *base(i))
    sent = 0
    for i in range(len(frames) if limit is None else min(limit, len(frames))):
        if stop is not None and stop():
            break
        bus.publish(channel, encode(i))
        sent += 1
        if on_frame is not None:
            on_frame(i)
        if speed > 0:
            delay = start + (i + 1) / (rate * speed) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        else:
            time.sleep(PACE_SECONDS)
    return sent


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


def _session_of(data: bytes) -> int | None:
    """The session of an input frame (None for another message, or one that does not decode)."""
    for kind in (primctl_msgs.marker_frame_t, primctl_msgs.joint_frame_t):
        if data[:8] == kind._get_packed_fingerprint():
            msg = decoded_or_none(kind, data)
            return None if msg is None else msg.session
    return None


def replay_log(bus, path, speed: float = 1.0, stop=None, channels=None, session: int | None = None,
               renamed: dict | None = None, recorded_session: int | None = None) -> int:
    """Publishes a recording's raw messages again, with their original spacing divided by speed (0: paced as
    fast as the bus takes them). Returns the number of messages. With `session`, the input frames are sent as
    that session's (the session they were recorded in is over); `renamed`: recorded channel -> the channel it
    goes out on (frames recorded under another prefix, sent under the session's); `recorded_session`: only the
    input frames recorded in that session are sent (sources.LogSource.session)."""
    start_wall, start_log, sent, previous = time.monotonic(), None, 0, None
    for channel, data, stamp in log_events(path):
        if stop is not None and stop():
            break
        if channels is not None and channel not in channels:
            continue
        if recorded_session is not None and _session_of(data) != recorded_session:
            continue
        if previous is not None and not 0 <= stamp - previous <= MAX_LOG_GAP:
            # The clock that stamped the log jumped (a robot's clock set by NTP during the take): not waited
            # out, nor the rest sent at once; the spacing goes on from this message.
            if abs(stamp - previous) > 1.0:  # (a step back of microseconds is no jump worth a word)
                warn_input(path, None, f"its log times jump by {stamp - previous:+.0f} s before message {sent + 1} "
                                       f"(the logging clock was set?): replayed without that pause")
            start_wall, start_log = time.monotonic(), stamp
        previous = stamp
        if start_log is None:
            start_log = stamp
        if speed > 0:
            delay = start_wall + (stamp - start_log) / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        else:
            time.sleep(0.001)
        bus.publish((renamed or {}).get(channel, channel), data if session is None else _restamped(data, session))
        sent += 1
    return sent
