"""Recordings of the bus as inputs: MCAP files (`primctl record`, live/recorder.py has their layout) and LCM
logs (lcm-logger). Only the raw LCM payloads are read (an MCAP's `lcm`-encoded channels); log times are the
receive times."""

from __future__ import annotations

import collections
import os

import lcm
import numpy as np
from mcap.reader import SeekingReader
from mcap.records import Channel, Header, Message, Schema
from mcap.stream_reader import StreamReader

import primctl_msgs
from primctl.config import STREAM_RATES
from primctl.live.names import DEFAULT_PREFIX, JOINTS_IN, MARKERS
from primctl.live.lcm_messages import decoded_or_none
from primctl.mocap import BUS_RECORDING_SUFFIXES, MocapFormatError
from primctl.mocap.errors import warn_input

# How every MCAP file begins and a complete one ends (after its summary and footer).
MCAP_MAGIC = b"\x89MCAP0\r\n"
# How every event of an LCM log begins (its sync word), the first one at the file's start.
LCM_LOG_MAGIC = b"\xed\xa1\xda\x01"


def is_bus_recording(path, *, any_log_name: bool = False) -> bool:
    """Whether `path` is a recording of the bus: named .mcap or .lcmlog, or, whatever its name, a file that
    begins as an MCAP file or an LCM log does (lcm-logger names its logs lcmlog-YYYY-MM-DD.NN when given no
    name, FILE.00 with -i, FILE.0 with --rotate). any_log_name: also the other names LCM logs go by (.log,
    x.lcmlog.00, lcmlog-YYYY-MM-DD.NN) before the file is read, for `primctl replay`, which publishes any log as
    it is, and for a report's sources, whose file may be gone."""
    lower = os.fspath(path).lower()
    if lower.endswith(BUS_RECORDING_SUFFIXES):
        return True
    if any_log_name and (lower.endswith(".log") or ".lcmlog" in lower
                         or os.path.basename(lower).startswith("lcmlog-")):
        return True
    return _begins_as_bus_recording(path) is not None


def _begins_as_bus_recording(path) -> str | None:
    """"mcap" or "lcm" for a file that begins as one (None: another file, or one that cannot be read)."""
    try:
        with open(path, "rb") as handle:
            start = handle.read(len(MCAP_MAGIC))
    except OSError:
        return None
    if start == MCAP_MAGIC:
        return "mcap"
    return "lcm" if start[:len(LCM_LOG_MAGIC)] == LCM_LOG_MAGIC else None


def _is_mcap(path) -> bool:
    """Whether the bus recording at `path` is read as MCAP: named so, or beginning as one (else an LCM log)."""
    return os.fspath(path).lower().endswith(".mcap") or _begins_as_bus_recording(path) == "mcap"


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
    if _is_mcap(path):
        with open(path, "rb") as handle:
            # No record can be longer than the file: a damaged length is refused before anything is allocated.
            size = os.fstat(handle.fileno()).st_size
            limit = max(size, 1 << 16)
            handle.seek(max(0, size - len(MCAP_MAGIC)))
            if handle.read() != MCAP_MAGIC:
                handle.seek(0)
                yield from _mcap_cut_short(path, handle, size, limit)
                return
            handle.seek(0)
            reader = SeekingReader(handle, record_size_limit=limit)
            for schema, channel, message in reader.iter_messages():
                if channel.message_encoding == "lcm":
                    yield channel.topic, message.data, message.log_time / 1e9
        return
    log = lcm.EventLog(path, "r")
    complete, count = 0, 0  # where the last whole event ended, and how many
    foreign: list[bytes] = []  # the names of the channels, not UTF-8, whose messages are left out
    while True:
        start = log.tell()
        try:
            event = log.read_next_event()
        except UnicodeDecodeError:  # (lcm decodes a name as UTF-8; the event is read past, the next one follows)
            foreign.append(_channel_name_at(path, start))
            complete, count = log.tell(), count + 1
            continue
        if event is None:
            break
        complete, count = log.tell(), count + 1
        yield event.channel, event.data, event.timestamp / 1e6
    if foreign:
        names = ", ".join(repr(name) for name in dict.fromkeys(foreign))
        warn_input(path, None, f"{len(foreign)} message{'s' if len(foreign) > 1 else ''} on a channel whose name is "
                               f"not UTF-8 ({names}) left out")
    if complete < log.size():  # an event cut short (a logger that was killed): its bytes are left over
        warn_input(path, None, f"cut short: {log.size() - complete} bytes after its last complete message "
                               f"(message {count}); read the {count} before them")


def _channel_name_at(path: str, offset: int) -> bytes:
    """The raw channel name of the LCM log event at `offset` (its header: sync word, number, time, the name's
    and the data's lengths, then the name)."""
    with open(path, "rb") as handle:
        handle.seek(offset)
        header = handle.read(28)
        length = int.from_bytes(header[20:24], "big") if len(header) == 28 else 0
        return handle.read(min(length, 256))


def _mcap_cut_short(path: str, handle, size: int, limit: int):
    """The raw LCM messages of an MCAP file without its end (no summary, no footer: its recorder was killed, as
    `kill -9` leaves primctl record's temporary file, or the copy stopped short), read in file order up to the
    last record that is whole, with a warning saying so. A file whose first record cannot be read is no MCAP
    recording: its parser's error goes on (log_events names the file)."""
    records, complete, count = 0, len(MCAP_MAGIC), 0
    channels = {}
    try:
        for record in StreamReader(handle, record_size_limit=limit).records:
            if records == 0 and not isinstance(record, Header):
                break
            records += 1
            complete = handle.tell()  # (a chunk's messages come once the whole chunk is read)
            if isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is not None and channel.message_encoding == "lcm":
                    count += 1
                    yield channel.topic, record.data, record.log_time / 1e9
    except Exception:  # where the file stops: a record cut short (its length, a chunk that does not decompress)
        if records == 0:
            raise
    if records == 0:
        raise MocapFormatError(path, None, "not a readable bus recording (no MCAP header after its magic)")
    warn_input(path, None, f"cut short: {size - complete} bytes after its last complete record and no summary or "
                           f"footer (its recorder was killed?); read the {count} messages before them")


class OtherTypesError(MocapFormatError):
    """A recording whose input frames are all of another definition of their type (another fingerprint): what
    it says, without the file's name, is `reason`."""

    def __init__(self, path, line, reason: str):
        super().__init__(path, line, reason)
        self.reason = reason


def _steps_forward(stamps) -> bool:
    """Whether times (seconds) step forward in the median (capture times that are all 0 do not)."""
    steps = np.diff(np.asarray(stamps, dtype=float))
    return bool(len(steps)) and bool(np.median(steps) > 0)


def capture_rate(stamps) -> float:
    """Frames per second from capture times (seconds): the mean of the steps within 1 % of the median step, so
    that times stamped in whole microseconds (steps of 8333 and 8334 us at 120 Hz) give 120, not the median
    step's 120.0048, and gaps (dropped frames, pauses) do not count; 120 when there is no step."""
    steps = np.diff(np.asarray(stamps, dtype=float))
    median = np.median(steps) if len(steps) else 0.0
    if not median > 0:
        return 120.0
    return float(1.0 / np.mean(steps[np.abs(steps - median) <= 0.01 * median]))

class LogSource:
    """A recording of the bus (MCAP or LCM log) as the engine's input: which input channel it carries (markers
    or joint frames), how many frames, at what rate. Its frames may have been recorded under another prefix than
    the session's (a lab's LAB_MARKERS replayed into a session of PRIMCTL_): `channel` is the one recorded,
    `input` the input channel's name after the prefix (MARKERS or JOINTS_IN), which the session publishes them
    on under its own prefix. A channel may carry the frames of several sessions (streams sent at once: two
    sessions on one bus, a replay beside a lab's bridge): `session` is the one whose frames are the source, the
    first one recorded, and `other_sessions` the others, (session, frames) each: a session replaying the source
    leaves their frames out (interleaved with its own, they made one stream of two motions) and says so."""

    def __init__(self, path, prefix: str = DEFAULT_PREFIX, body=None):
        self.path, self.body = str(path), body
        self.name = self.path.rsplit("/", 1)[-1].split(".")[0]
        # The rate is the source's (from the messages' capture times), not the one the log was recorded at.
        found = {}  # every channel of input frames: [capture times of those that decode, the first that does]
        sessions = {}  # every channel of input frames: {session: [capture times, the first frame]}, in order
        self.channel_counts = collections.Counter()  # every LCM channel recorded: its messages
        other_types = {}  # every channel of input frames: {fingerprint not the type's: messages}
        logged = {}  # (channel, session): the times the frames were logged at (received), in seconds
        for channel, data, stamp in log_events(self.path):
            self.channel_counts[channel] += 1
            kind = _input_kind(channel)
            if kind is None:
                continue
            entry = found.setdefault(channel, [[], None])
            decoded = decoded_or_none(kind, data)
            if decoded is None:
                if data[:8] != kind._get_packed_fingerprint():
                    fingerprints = other_types.setdefault(channel, collections.Counter())
                    fingerprints[data[:8]] += 1
                continue
            entry[0].append(decoded.utime / 1e6)
            if entry[1] is None:
                entry[1] = data
            sessions.setdefault(channel, {}).setdefault(decoded.session, [[], data])[0].append(decoded.utime / 1e6)
            logged.setdefault((channel, decoded.session), []).append(stamp)
        self.channel = self._input_channel(found, prefix)
        self.input = MARKERS if self.channel.endswith(MARKERS) else JOINTS_IN
        stamps, first = found[self.channel]
        self.session, self.other_sessions = None, []  # (None: the frames of every session recorded, there is one)
        streams = sessions.get(self.channel, {})
        self.sessions = {session: len(times) for session, (times, _) in streams.items()}  # (0: no session's)
        if len(streams) > 1:
            (self.session, (stamps, first)), *others = streams.items()
            self.other_sessions = [(other, len(times)) for other, (times, _) in others]
        if first is None:
            count, theirs = self.channel_counts[self.channel], other_types.get(self.channel, {})
            if not theirs or sum(theirs.values()) < count:
                raise MocapFormatError(self.path, None, f"no {self.channel} message in it decodes (damaged?)")
            raise OtherTypesError(self.path, None, _other_types(self.channel, count, theirs))
        self.frames = len(stamps)
        if not _steps_forward(stamps):  # (a bridge leaving utime 0): the times the frames were received
            times = logged[(self.channel, self.session if self.session is not None else next(iter(streams)))]
            if _steps_forward(times):
                stamps = times
                warn_input(self.path, None, f"its {self.channel} frames carry no capture time (utime): their rate, "
                                            f"{capture_rate(times):.3g} Hz, is the one they were logged at")
        self.frame_rate = capture_rate(stamps)
        if self.frame_rate not in STREAM_RATES:
            raise MocapFormatError(self.path, None, f"its capture times give {self.frame_rate:.3g} frames per second "
                                                    f"(a stream's rate is in {STREAM_RATES} Hz)")
        self.root_joint = "root"
        if self.input == MARKERS:
            self.markers = True
            self.channel_names = None
        else:
            self.markers = None
            self.channel_names = list(primctl_msgs.joint_frame_t.decode(first).names)

    def _input_channel(self, found: dict, prefix: str) -> str:
        """The session's own input channel if the recording has it (one whose frames decode before one whose
        frames do not: another program's messages on the other), else the one other prefix's whose frames decode
        (several: which one is not guessed)."""
        own = [channel for channel in found if channel in (prefix + MARKERS, prefix + JOINTS_IN)]
        own.sort(key=lambda channel: found[channel][1] is None)  # (one whose frames decode first)
        if own:
            return own[0]
        others = [channel for channel, (_, first) in found.items() if first is not None]
        if len(others) == 1:
            return others[0]
        if others:
            raise MocapFormatError(self.path, None, f"input frames on {', '.join(others)} and none on "
                                                    f"{prefix}{MARKERS} or {prefix}{JOINTS_IN}: give the prefix of "
                                                    f"those to replay (--prefix)")
        if not self.channel_counts and _is_mcap(self.path):
            raise MocapFormatError(self.path, None, f"no LCM channel in it (primctl reads the raw LCM channels that "
                                                    f"primctl record and lcm-logger write); "
                                                    f"{_listed('its topics', _mcap_topics(self.path))}")
        held = [(channel, f"{_messages(count)}") for channel, count in self.channel_counts.items()]
        raise MocapFormatError(self.path, None, f"no {prefix}{MARKERS} or {prefix}{JOINTS_IN} messages to replay; "
                                                f"{_listed('its channels', held)}")


def _messages(count: int) -> str:
    return f"{count} message" + ("" if count == 1 else "s")


def _listed(what: str, items, most: int = 8) -> str:
    """'what: A (x), B (y) and N more' of (name, detail) pairs, or that there is none."""
    if not items:
        return f"{what}: none"
    shown_items = ", ".join(f"{name} ({detail})" for name, detail in items[:most])
    return f"{what}: {shown_items}" + (f" and {len(items) - most} more" if len(items) > most else "")


def _other_types(channel: str, count: int, other_types: dict) -> str:
    """Why none of a channel's input frames decodes when each has another type definition's fingerprint:
    recorded with another version of primctl's types, or a type of another program on a channel of that name."""
    kind = _input_kind(channel)
    theirs = ", ".join(fingerprint.hex() for fingerprint in other_types)
    return (f"its {count} {channel} messages are not primctl_msgs.{kind.__name__} as this primctl defines it "
            f"(fingerprint {theirs}, this version's {kind._get_packed_fingerprint().hex()}): recorded with another "
            f"version of lcmtypes/primctl_msgs_{kind.__name__}.lcm, or another program's type on that channel")


def _mcap_topics(path: str) -> list[tuple[str, str]]:
    """(topic, 'encoding, schema, N messages') of every channel of an MCAP file, read record by record (its
    summary may be missing), up to the first record that cannot be read."""
    schemas, channels, counts = {}, {}, collections.Counter()
    with open(path, "rb") as handle:
        limit = max(os.fstat(handle.fileno()).st_size, 1 << 16)
        try:
            for record in StreamReader(handle, record_size_limit=limit).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    channels.setdefault(record.id, record)
                elif isinstance(record, Message):
                    counts[record.channel_id] += 1
        except Exception:  # noqa: BLE001 - where the file stops being readable: what came before is listed
            pass
    listed = []
    for channel_id, channel in channels.items():
        schema = schemas.get(channel.schema_id, "no schema") if channel.schema_id else "no schema"
        listed.append((channel.topic, f"{channel.message_encoding or 'no encoding'}, {schema}, "
                                      f"{_messages(counts[channel_id])}"))
    return listed


def _input_kind(channel: str):
    """The message type of an input channel of any prefix (..MARKERS, ..JOINTS_IN), None for any other."""
    if channel.endswith(MARKERS):
        return primctl_msgs.marker_frame_t
    if channel.endswith(JOINTS_IN):
        return primctl_msgs.joint_frame_t
    return None
