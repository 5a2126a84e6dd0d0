"""`primctl start`: runs the engine process (primd) on LCM, feeds it a file (or listens to the lab's stream),
and shows the demonstrator what is learned as it happens."""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import threading
import time

import lcm
import numpy as np

import primctl_msgs
from primctl import _core
from primctl.config import Config
from primctl.live.engine_config import DEFAULT_PREFIX, engine_config_text
from primctl.live.lcm_messages import decoded_or_none, marker_positions
from primctl.kb.reports import LIVE_SOURCE
from primctl.kb.store import check_compatible, config_dict, open_knowledge_base
from primctl.pipeline.learning import NO_PRIMITIVE, SegmentRecord, learner_settings
from primctl.live import names
from primctl.live.engine_process import EngineError, EngineProcess
from primctl.live.receive_buffer import receiving_url, small_buffer_note
from primctl.live.notices import (after_text, new_primitive_text, new_transition_text, next_text, recognized_text,
                                  recognizing_text, segment_text)
from primctl.live.replay import command_message, new_session_id, replay, replay_log
from primctl.pipeline.retarget import human_motion, learned_channels, retarget_settings
from primctl.pipeline.segmentation import (ik_channel_names, in_order_of, kept_names, mirror_map, processed_rate,
                                           settings_for_channels, skeleton_of, stream_rotation_orders, with_mirror)
from primctl.kinematics.body import default_body
from primctl.kinematics.lab_frame import StreamUpAxis, lab_to_model
from primctl.mocap import MocapFormatError, is_amc
from primctl.sources import LogSource
from primctl.sources.markers import StreamMarkerCheck, StreamMarkerWatch, StreamRate

# Seconds an engine may take from its start to answering (reading its settings, body model and the state of the
# knowledge base it continues) before the session gives up on it.
ENGINE_START_TIMEOUT = 60.0


class SessionFailed(EngineError):
    """A live session ended early or did not save everything; the message says what was saved."""


@dataclasses.dataclass
class SessionSummary:
    frames_sent: int = 0
    segments: int = 0
    # Counted, not kept: a session may last hours.
    formed: int = 0               # primitives formed
    recognized: int = 0           # recognitions (a segment's end in a primitive)
    new_transitions: int = 0
    recognizing: int = 0          # primitives told while moving
    predictions: int = 0          # predictions of the next primitive
    engine_exit: int | None = None
    saved_segments: int = 0
    saved_state: int = 0          # last state message saved in the knowledge base
    published_state: int = 0      # last state message the engine said it published
    undecodable: int = 0          # messages on the engine's channels that did not decode (dropped)
    foreign: int = 0              # messages of another session (ignored)
    view_errors: int = 0          # messages the live view could not show
    lost_segments: int = 0        # segment events that never arrived (a hole in the engine's numbering)
    engine_status: object = None  # the engine's last status message
    failure: str | None = None    # why the session ended early or did not save everything
    save_failed: bool = False     # ... because the knowledge base could not be written
    listening: bool = False       # the engine listened to the bus (--source lcm): the session sent no frame

    # The engine's figures, from its last status (0 before the first).
    @property
    def frames(self) -> int:
        return self.engine_status.frames if self.engine_status else 0

    @property
    def missing(self) -> int:
        return self.engine_status.missing_frames if self.engine_status else 0

    @property
    def dropped(self) -> int:
        return self.engine_status.dropped_messages if self.engine_status else 0

    @property
    def mean_step_ms(self) -> float:
        return self.engine_status.mean_step_ms if self.engine_status else 0.0

    @property
    def max_step_ms(self) -> float:
        return self.engine_status.max_step_ms if self.engine_status else 0.0


def session_report(summary: SessionSummary, kb_path: str | None) -> str:
    """The closing line of a session: what was sent, processed, dropped, learned and saved."""
    status = summary.engine_status
    if status is None:
        engine = ("no input message received (no status from the engine)" if summary.listening
                  else f"{summary.frames_sent} frames sent, no status from the engine")
    else:
        # Listening, the session knows what the engine received only: each input message is counted once, by
        # its first outcome (docs/live.md, "Counting").
        received = (status.frames + status.dropped_messages + status.foreign_messages + status.rejected_frames
                    + status.out_of_order + status.handler_errors)
        engine = ((f"{received} input messages received, " if summary.listening
                   else f"{summary.frames_sent or summary.frames} frames sent, ")
                  + f"{status.frames} processed ({status.missing_frames} lost, {status.dropped_messages} malformed, "
                    f"{status.foreign_messages} of other sessions, {status.rejected_frames} rejected, "
                    f"{status.out_of_order} out of order, {status.stream_restarts} stream restarts, "
                    f"{status.handler_errors} failed)")
    return (f"session: {engine}, {summary.segments} segments, {summary.formed} primitives formed, "
            f"{summary.recognized} recognitions, {summary.recognizing} told while moving, "
            f"{summary.new_transitions} new transitions; engine {summary.mean_step_ms:.3f} ms per frame "
            f"(max {summary.max_step_ms:.2f}); engine exit {summary.engine_exit}"
            + (f"; {summary.undecodable} undecodable and {summary.foreign} foreign messages ignored"
               if summary.undecodable or summary.foreign else "")
            + (f"; {summary.lost_segments} segment events lost on the bus" if summary.lost_segments else "")
            + (f"; IK: {status.ik_failures} of {status.frames} marker frames not fitted (too few of the set's "
               f"markers seen), {status.ik_poor_fits} fitted with a marker beyond ik.max_marker_error_mm"
               if status is not None and (status.ik_failures or status.ik_poor_fits) else "")
            + (f"; {summary.saved_segments} segments saved in {kb_path}" if kb_path else "")
            + (f"; learned in robot {status.robot}'s joint space" if status is not None and status.robot else ""))


class Console:
    """The live console view: one line per notice, a status line every few seconds."""

    def __init__(self, stream=sys.stdout, quiet: bool = False):
        self.stream, self.quiet = stream, quiet

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text, file=self.stream, flush=True)


def engine_settings(recording, config: Config, body=None, rate: float = 120.0, robot=None):
    """(learner settings, input kind, body) for a recording or, with recording None, a live marker stream of
    `body` at `rate` Hz. With `robot`, the learner's input is the robot's learned joints (radians), as `learn
    --robot` makes them; a joint-angle recording's frames reach the engine as configurations of `body` (the
    human body model, pipeline.retarget.human_motion's)."""
    if robot is not None:
        kind = "joints" if recording is not None and recording.markers is None else "markers"
        if kind == "markers" and recording is not None and recording.body is not None:
            body = recording.body
        rate = recording.frame_rate if recording is not None else rate
        channels = learned_channels(robot)
        segmentation = settings_for_channels(channels, rate, config, 1.0,
                                             recording.name if recording is not None else kind)
        return _learner_settings(config, segmentation, channels, robot), kind, body
    if recording is None or recording.markers is not None:
        body = body if recording is None or recording.body is None else recording.body
        rate = recording.frame_rate if recording is not None else rate
        channels = ik_channel_names(body.joint_names)
        segmentation = settings_for_channels(channels, rate, config, 1.0, "markers")
        return _learner_settings(config, segmentation, channels), "markers", body
    # Joint frames travel in radians (replay() converts the file's degrees), so the engine scales by 1.
    segmentation = settings_for_channels(recording.channel_names, recording.frame_rate, config, 1.0,
                                         recording.name, recording.root_joint)
    return _learner_settings(config, segmentation, recording.channel_names, skeleton_of(recording)), "joints", None


def _learner_settings(config: Config, segmentation, channel_names, skeleton=None):
    """The engine's learner settings for a stream of `channel_names`, its tree's mirror map by the channels kept
    and the recording's skeleton or the robot whose joints they are (None: by their names; a knowledge base's
    order and map replace both: Controller._fit_knowledge_base)."""
    settings = learner_settings(None, config, segmentation)
    kept = kept_names(segmentation, list(channel_names))
    settings.tree = with_mirror(settings.tree, kept, mirror_map(kept, skeleton) or ())
    return settings


class Persistence:
    """Writes what the engine learns into the knowledge base: the segments it reports and its state deltas,
    one transaction per delta, in order. A gap in the deltas' numbering (a message lost on the bus) asks the
    engine to send them again from the first missing one (it keeps the last ones, or answers with a full
    snapshot); deltas already saved are skipped. A group whose "formed" event was lost (a delta brings a node
    never seen) takes its members from the delta, as the event would have given them."""

    RETRY_SECONDS = 1.0

    def __init__(self, kb, config: Config, source: str, ask_for_states):
        """kb None: only follows the engine's state (for the live view), saving nothing."""
        self.kb, self.config, self.source = kb, config_dict(config), source
        self.reader = _core.SnapshotReader()
        self.pending_segments, self.pending_formed = [], []
        self.sequence = 0
        self.ask_for_states = ask_for_states
        self.asked = (None, 0.0)  # (first sequence asked for, when)
        self.lock = threading.Lock()
        self.saved = 0
        self.failure = None  # why saving stopped
        self.nodes_seen = {0}  # the nodes of the state saved so far, and of the groups announced formed
        self.lost_formed = []  # the groups whose "formed" event did not arrive before their delta

    def start_from(self, state: bytes) -> None:
        """The state the engine starts from (its deltas build on it)."""
        self.nodes_seen |= {node.id for node in self.reader.read(state)["nodes"]}

    def segment(self, m) -> None:
        if self.kb is None:  # following the state only: nothing to save them with (they would pile up)
            return
        with self.lock:
            self.pending_segments.append(SegmentRecord(self.source, m.segment, m.start_frame, m.end_frame, m.node,
                                                       m.recognized, m.learned, m.node, m.distance,
                                                       m.decided_frame))

    def formed(self, m) -> None:
        if self.kb is None:
            return
        with self.lock:
            self.pending_formed.append((m.node, list(m.members)))
            self.nodes_seen.add(m.node)

    def _ask(self, first: int) -> None:
        now = time.monotonic()
        if self.asked[0] != first or now - self.asked[1] > self.RETRY_SECONDS:
            self.asked = (first, now)
            self.ask_for_states(first)

    def catch_up(self, last: int) -> bool:
        """True once every state message up to `last` is saved; otherwise asks for the missing ones again."""
        with self.lock:
            if self.sequence >= last:
                return True
            self._ask(self.sequence + 1)
            return False

    def state(self, m):
        """Saves one state message; returns the decoded state (None when it was skipped). Raises SaveError when
        the knowledge base cannot be written."""
        with self.lock:
            if self.failure is not None:
                return None  # saving stopped at the first failure: a later delta saved without it would not fit
            if m.sequence <= self.sequence:
                return None  # saved already (sent again)
            if not m.full and m.sequence != self.sequence + 1:
                self._ask(self.sequence + 1)
                return None
            try:
                state = self.reader.read(bytes(m.data))
            except ValueError:
                self._ask(self.sequence + 1)  # a delta referring to what a lost one carried
                return None
            if self.kb is None:  # following the state for the live view only
                self.sequence = m.sequence
                return state
            for node in state["nodes"]:
                if node.id not in self.nodes_seen:  # its "formed" event was lost on the bus
                    self.pending_formed.append((node.id, [e.segment for e in node.members]))
                    self.nodes_seen.add(node.id)
                    self.lost_formed.append(node.id)
            for node, members in self.pending_formed:
                for s in self.pending_segments:
                    if s.number in members:
                        s.final_node = node
            try:
                self.kb.save_state(state["nodes"], state["edges"], state["dimension"], state["last_primitive"],
                                   state["next_segment"], self.pending_segments, config=self.config,
                                   formed=self.pending_formed)
            except Exception as error:  # a full disk, a read-only file, a damaged knowledge base
                self.failure = f"saving the engine's state message {m.sequence} failed: {error}"
                raise SaveError(self.failure) from error
            self.sequence = m.sequence
            self.saved += len(self.pending_segments)
            self.pending_segments, self.pending_formed = [], []
            return state


class SaveError(Exception):
    """Writing to the knowledge base failed: the session cannot go on saving."""


def recorded_human_body(log: LogSource, robot):
    """The human body whose configurations a bus recording's joint frames are (a session on a robot records
    them: by URDF joint, with the base pose), for an engine retargeting them to `robot`; a recording of a file's
    own channels is refused."""
    body = default_body()
    if log.channel_names != list(body.joint_names):
        raise MocapFormatError(log.path, None, f"a bus recording of joint frames is retargeted to {robot.name} "
                                               f"only when they are the human body's configurations (a session "
                                               f"on a robot records them); its frames are a recording's "
                                               f"channels ({', '.join(log.channel_names[:3])}, ...): replay "
                                               f"markers, or the AMC file itself")
    return body


class FitWatch:
    """Whether a marker stream stopped being fitted: `status(m)` (engine_status_t, in order) returns a warning once
    when none of the frames since the last status (at least MIN_FRAMES) could be fitted, having fitted some
    before (a bridge renaming its markers mid-session, the subject gone); again after frames are fitted anew."""

    MIN_FRAMES = 60

    def __init__(self):
        self.frames, self.failures = 0, 0
        self.fitted, self.said = False, False

    def status(self, m) -> str | None:
        frames, failures = m.frames - self.frames, m.ik_failures - self.failures
        if frames < self.MIN_FRAMES:
            return None  # (too few to tell: counted with the next status)
        self.frames, self.failures = m.frames, m.ik_failures
        if failures < frames:
            self.fitted, self.said = True, False
            return None
        if not self.fitted or self.said:
            return None
        self.said = True
        return (f"the engine fitted none of the last {frames} marker frames: too few of the set's markers are seen "
                f"(did the stream's names change, or the subject leave the volume?)")


def engine_status_line(m, rate: float) -> str:
    """The console's line of a running engine's status (engine_status_t), its frames at `rate` a second."""
    on = f" on {m.robot}" if m.robot else ""
    # The worst marker of the last frame fitted; none when the last frame had too few markers to fit.
    last = (f"last frame: {m.ik_worst_marker} {m.ik_max_error_mm:.0f} mm off" if m.ik_worst_marker
            else "last frame not fitted: too few of the set's markers")
    return (f"[engine]{on} {m.frames} frames ({rate:,.0f}/s), {m.segments} segments, "
            f"{m.nodes - 1} nodes, {m.transitions} transitions; {m.mean_step_ms:.3f} ms/frame; "
            f"dropped {m.dropped_messages}, foreign {m.foreign_messages}, rejected "
            f"{m.rejected_frames}, lost {m.missing_frames}, restarts {m.stream_restarts}, "
            f"errors {m.handler_errors}, IK failures {m.ik_failures}"
            + (f", retargeting unconverged {m.retarget_unconverged}" if m.robot else "")
            + (f", IK poor fits {m.ik_poor_fits} ({last})" if m.ik_poor_fits else "")
            + (f", segments not learned {m.unlearned_segments + m.learning_errors} (learner behind "
               f"{m.unlearned_segments}, failed {m.learning_errors})"
               if m.unlearned_segments or m.learning_errors else ""))


class StatusLines:
    """Which of the engine's statuses (about one a second) the console prints: a line whenever it says something
    the last printed one did not (its rate aside), and the same line again only after `quiet_seconds` (that the
    session still runs). An idle listening session printed the same line every second, 3600 a hour, for as
    long as nothing came."""

    def __init__(self, quiet_seconds: float = 60.0):
        self.quiet_seconds = quiet_seconds
        self._said, self._when = None, None

    def line(self, m, rate: float, now: float) -> str | None:
        said = engine_status_line(m, 0.0)  # (what it says, but for the rate)
        if said == self._said and now - self._when < self.quiet_seconds:
            return None
        self._said, self._when = said, now
        return engine_status_line(m, rate)


class Session:
    """One live session: the engine process, the bus, what is shown and what is saved. `run()` replays the
    recording (or listens until stop() is true), then ends the stream, waits until everything the engine
    published is saved, and shuts the engine down.

    Nothing on the bus can end the session or stop saving silently: every message goes through one barrier
    (`_receiver`) that drops and counts what does not decode or belongs to another session; a failed write ends
    the session at once with what was and was not saved; the engine's death is noticed within a second."""

    def __init__(self, bus_url: str, config: Config, recording=None, body=None, speed: float = 1.0,
                 prefix: str = DEFAULT_PREFIX, console: Console | None = None, stop=None, rate: float = 120.0,
                 kb_path: str | None = None, command: str = "primctl start", template=None, view=None,
                 realtime_priority: int = 0, robot=None, up_axis: str = "auto", marker_names=None):
        self.bus_url, self.config, self.recording, self.speed = bus_url, config, recording, speed
        self.lcm_url = receiving_url(bus_url)  # what the engine and this session open: with a receive buffer
        # Listening to a lab's markers: its up axis ("auto": the stream is in the model's frame, Y up; its first
        # frames are checked).
        self.up_axis = up_axis
        self.marker_names = marker_names  # the body's markers by their names on a lab's stream (None: their own)
        self.robot = robot
        # An engine on a robot fed joint angles: they travel as the human body's configurations.
        layout = recording if recording is not None else template
        self.human = None
        if robot is not None and layout is not None and layout.markers is None:
            if isinstance(layout, LogSource):
                body = recorded_human_body(layout, robot)  # its frames go out as recorded
            else:
                self.human = human_motion(layout)
                body = self.human.body
        self.realtime_priority = realtime_priority
        self.prefix, self.stop_requested, self.kb_path, self.command, self.view = prefix, stop, kb_path, command, view
        self.console = console or Console()
        self.settings, self.kind, self.body = engine_settings(recording if recording is not None else template,
                                                              config, body, rate, robot)
        self.layout = recording if recording is not None else template
        self.rate = rate
        self.session_id = new_session_id()
        self.summary = SessionSummary(listening=recording is None)
        self.failed = threading.Event()
        self.engine_rate = 0.0  # input frames per second the engine processes, from its last two statuses
        self._rate_mark = (0, time.monotonic())
        self._fit_watch = FitWatch()  # (marker input: said when the stream stops being fitted)
        self._status_lines = StatusLines()
        self.kb = self.persistence = self.engine = self.bus = None
        self.primitive_names = {}  # node -> name, of the knowledge base continued (shown by the console, the view)
        self.start_state = None
        self._next_check = 0.0
        self._next_segment = 0  # the number of the next segment event (the engine numbers them without holes)
        self._segment_lock = threading.Lock()

    # -- what the engine learns from and how it is shown
    def _input_channels(self) -> list[str]:
        """The channels of the frames the engine is fed, in order (segmentation.channels picks from them)."""
        return (learned_channels(self.robot) if self.robot is not None
                else ik_channel_names(self.body.joint_names) if self.kind == "markers"
                else list(self.layout.channel_names))

    def _learned_channels(self):
        channels = kept_names(self.settings.segmentation, self._input_channels())
        rate = processed_rate(self.layout.frame_rate if self.layout is not None else self.rate,
                              self.settings.segmentation)
        return channels, rate

    def _joint_names(self):
        """The joints of the frames the engine is fed (joint input), in order: the human body model's on a robot,
        else the recording's channels (or, listening, those of the recording named by --joints-like)."""
        if self.kind != "joints":
            return None
        return list(self.body.joint_names) if self.robot is not None else list(self.layout.channel_names)

    def _source_label(self) -> str:
        return self.recording.path if self.recording is not None else f"lcm {self.bus_url or 'default'}"

    def _fit_knowledge_base(self) -> None:
        """Opens the knowledge base and checks the stream against what it holds, before anything is said about
        continuing it; the engine is then set to take the stream's channels in the knowledge base's order (by name,
        pipeline.segmentation.in_order_of, as the offline learner takes them: primd's segmenter reads its input
        columns in the order segmentation.channels lists)."""
        self.kb = open_knowledge_base(self.kb_path, create=True, shared=True)
        self.kb.record_robot(self.robot)
        check_compatible(self.kb, self.config)
        channels, rate = self._learned_channels()
        radians = self.kind == "markers" or self.robot is not None
        fresh = self.kb.meta("channels") is None
        orders = None if self.robot is not None else stream_rotation_orders(self.layout, channels,
                                                                             through_ik=self.kind == "markers")
        self.kb.record_input(self._source_label(), channels, 1.0 if radians else self.config.input.angle_scale, rate,
                             orders)
        self.settings.segmentation = in_order_of(self.settings.segmentation, self._input_channels(),
                                                 list(self.kb.meta("channels")), self._source_label())
        # Its mirror map, as learn takes it (pipeline.runs): the recorded one, else the stream's skeleton's.
        order = list(self.kb.meta("channels"))
        skeleton = None
        if fresh:
            skeleton = self.robot if self.robot is not None else (
                skeleton_of(self.layout) if self.kind == "joints" else None)
        self.settings.tree = with_mirror(self.settings.tree, order,
                                         self.kb.record_mirror(mirror_map(order, skeleton)))

    def _open_knowledge_base(self, folder: str) -> str:
        """Records this session in the knowledge base (_fit_knowledge_base opened it); returns the engine
        configuration lines for the state to start from."""
        restored = self.kb.restore(self.settings.tree)
        extra = ""
        if restored is not None:
            state_path = os.path.join(folder, "start.state")
            # a session is a demonstration of its own: its first primitive follows none (pipeline.learning)
            self.start_state = _core.write_snapshot(restored.tree, restored.graph, NO_PRIMITIVE, restored.next_segment)
            with open(state_path, "wb") as handle:
                handle.write(self.start_state)
            extra = f"state_file = {state_path}\n"
            self._next_segment = restored.next_segment
            self.primitive_names = dict(restored.names)
            if self.view is not None:
                self.view.start_from(restored)
            primitives = sum(1 for n in restored.tree.nodes if n.id != 0 and restored.tree.is_leaf(n.id))
            groups = len(restored.tree.nodes) - 1 - primitives
            self.console.say(f"continuing from {self.kb_path}: {primitives} primitives, {groups} groups, "
                             f"{restored.next_segment} segments learned before")
        self.kb.begin_session(self.command)
        # (a file of markers is named as `learn` names it: its frames went through the IK)
        marked = " (markers)" if self.recording is not None and self.kind == "markers" else ""
        self.kb.begin_file(self._source_label() + marked, self.recording.frames if self.recording is not None else 0)
        return extra

    def _command(self, command: str, argument: str = "") -> None:
        self.bus.publish(self.prefix + names.COMMAND, command_message(command, argument, self.session_id))

    # -- the barrier every message goes through
    def _receiver(self, kind, handlers):
        """An LCM handler for messages of `kind`: undecodable ones and other sessions' are counted and dropped;
        the others go to each (handler, fatal) in turn. An error in a fatal handler (saving) ends the session;
        in another (the view) it is shown once and counted."""
        def receive(channel, data):
            try:
                message = kind.decode(data)
            except Exception:  # whatever a damaged packet makes the generated decoder raise
                self.summary.undecodable += 1
                return
            if message.session != self.session_id:
                self.summary.foreign += 1
                return
            for handler, fatal in handlers:
                try:
                    handler(message)
                except Exception as error:  # the listener thread must outlive any message
                    self._handler_failed(channel, error, fatal)
                    if fatal:
                        return
        return receive

    def _handler_failed(self, channel: str, error: Exception, fatal: bool) -> None:
        if fatal:
            if isinstance(error, SaveError):
                self.summary.save_failed = True
                self.fail(str(error))
            else:
                self.fail(f"handling a {channel} message failed ({type(error).__name__}: {error})")
            return
        self.summary.view_errors += 1
        if self.summary.view_errors == 1:
            self.console.say(f"warning: showing a {channel} message failed ({type(error).__name__}: {error}); "
                             f"learning and saving go on")

    def fail(self, reason: str) -> None:
        if not self.failed.is_set():
            self.summary.failure = reason
            self.failed.set()
            self.console.say(f"error: {reason}")

    # -- handlers (run on the listener thread)
    def _segments_lost(self, upto: int) -> None:
        """The segment events before number `upto` that have not arrived are lost: said once, and counted."""
        with self._segment_lock:
            if upto <= self._next_segment:
                return
            first, last = self._next_segment, upto - 1
            self._next_segment = upto
        self.summary.lost_segments += upto - first
        numbers = f"{first}" if first == last else f"{first} to {last}"
        kept = (f"their frames and placements are not in {self.kb_path} (what was learned from them is)"
                if self.kb_path else "they were not shown")
        self.console.say(f"warning: the events of segment{'s' if last > first else ''} {numbers} were lost on the "
                         f"bus: {kept}")

    def on_segment(self, m) -> None:
        self._segments_lost(m.segment)  # a hole in the numbering: the events in between never came
        with self._segment_lock:
            self._next_segment = max(self._next_segment, m.segment + 1)
        self.summary.segments += 1
        if self.persistence is not None:
            self.persistence.segment(m)
        self.console.say(segment_text(m, self.primitive_names) + ("" if m.learned else " (too short to learn)"))

    def on_primitive(self, m) -> None:
        if m.kind == primctl_msgs.primitive_event_t.FORMED:
            self.summary.formed += 1
            if self.persistence is not None:
                self.persistence.formed(m)
            self.console.say(f"*** {new_primitive_text(m, self.primitive_names)}")
        else:
            self.summary.recognized += 1
            self.console.say(f"*** {recognized_text(m, self.primitive_names)}")

    def on_recognition(self, m) -> None:
        # The engine tells a primitive when it first holds during a segment and when it changes, not every frame.
        self.summary.recognizing += 1
        self.console.say(recognizing_text(m, self.primitive_names))

    def on_prediction(self, m) -> None:
        self.summary.predictions += 1
        if m.num_next:
            self.console.say(f"{next_text(m, self.primitive_names)} {after_text(m, self.primitive_names)}")

    def on_transition(self, m) -> None:
        if m.count == 1:
            self.summary.new_transitions += 1
            self.console.say(f"*** {new_transition_text(m, self.primitive_names)}")

    def on_status(self, m) -> None:
        now = time.monotonic()
        frames_before, then = self._rate_mark
        self.engine_rate = (m.frames - frames_before) / max(now - then, 1e-9)
        self._rate_mark = (m.frames, now)
        self.summary.engine_status = m
        if m.state == "running":
            line = self._status_lines.line(m, self.engine_rate, now)
            if line is not None:
                self.console.say(line)
            warning = self._fit_watch.status(m) if self.kind == "markers" else None
            if warning is not None:
                self.console.say(f"warning: {warning}")

    def on_state(self, m) -> None:
        lost = len(self.persistence.lost_formed) if self.persistence is not None else 0
        state = self.persistence.state(m) if self.persistence is not None else None
        for node in self.persistence.lost_formed[lost:] if self.persistence is not None else ():
            self.console.say(f"warning: the event of new primitive {node} was lost on the bus: its members were "
                             f"taken from the engine's state")
        if state is not None and self.view is not None:
            try:
                self.view.state(state)
            except Exception as error:
                self._handler_failed(names.STATE, error, fatal=False)

    def _subscribe(self) -> None:
        view = self.view
        formed = primctl_msgs.primitive_event_t.FORMED
        channels = {
            names.SEGMENT: (primctl_msgs.segment_event_t, [self.on_segment] + ([view.segment] if view else [])),
            names.PRIMITIVE: (primctl_msgs.primitive_event_t, [self.on_primitive] + (
                [lambda m: (view.formed if m.kind == formed else view.recognized)(m)] if view else [])),
            names.TRANSITION: (primctl_msgs.transition_event_t,
                               [self.on_transition] + ([view.transition] if view else [])),
            names.RECOGNITION: (primctl_msgs.recognition_event_t,
                                [self.on_recognition] + ([view.recognizing] if view else [])),
            names.PREDICTION: (primctl_msgs.prediction_event_t,
                               [self.on_prediction] + ([view.prediction] if view else [])),
            names.STATUS: (primctl_msgs.engine_status_t, [self.on_status] + (
                [lambda m: view.status(m, self.engine_rate)] if view else [])),
            names.STATE: (primctl_msgs.state_t, [self.on_state]),
        }
        for name, (kind, handlers) in channels.items():
            # The first handler of each channel saves or counts (fatal when it fails); the view's come after.
            self.bus.subscribe(self.prefix + name,
                               self._receiver(kind, [(h, k == 0) for k, h in enumerate(handlers)]))
        if self.kind == "markers" and self.recording is None:  # a lab's stream: its markers named, the body upright?
            watch = StreamUpAxis(self.body.model, self.up_axis)
            index = {name: k for k, name in enumerate(self.marker_names or self.body.marker_names)}
            told = StreamMarkerCheck(list(index), self.body.marker_set)
            gone, rate = StreamMarkerWatch(list(index), self.rate), StreamRate(self.rate)
            self.bus.subscribe(self.prefix + names.MARKERS, lambda c, d: self._guarded(
                c, lambda data: self._check_stream(watch, index, told, gone, rate, data), d))
        if self.kind == "joints" and self.recording is None:  # joint frames listened to: at the layout's rate?
            self._watch_joint_stream_rate()
        if view is None:
            return
        # The pose: the robot's on a robot, else the engine's IK output for markers, the input itself for joint
        # frames. These go to the view as raw bytes (it decodes the newest only).
        pose = names.ROBOT if self.robot is not None else names.JOINTS if self.kind == "markers" else names.JOINTS_IN
        self.bus.subscribe(self.prefix + pose, lambda c, d: self._guarded(c, view.joint_frame, d))
        if self.kind == "markers" and self.robot is None:
            self.bus.subscribe(self.prefix + names.MARKERS, lambda c, d: self._guarded(c, view.marker_frame, d))

    def _watch_joint_stream_rate(self) -> None:
        """Joint frames listened to (--joints-like REC) are taken at REC's rate, as marker frames at --rate: said
        when their capture times give another (a 60 Hz or 200 Hz bridge streaming a CMU skeleton's angles was
        segmented at 120 Hz's time scale without a word). Decodes frames only until that is told."""
        layout = self.layout
        again = ("start again with --rate {rate} (the rate of the joint frames listened to, which "
                 f"{os.path.basename(layout.path)} does not say)" if is_amc(layout.path) else
                 "start again with --joints-like a recording of the stream's layout at {rate} Hz ("
                 f"{os.path.basename(layout.path)} is at {layout.frame_rate:g} Hz)")
        rate = StreamRate(layout.frame_rate, again)

        def check(data: bytes) -> None:
            m = None if rate.done else decoded_or_none(primctl_msgs.joint_frame_t, data)
            if m is None:  # (a damaged packet: the engine counts it)
                return
            for line in rate.frame(m.frame, m.utime):
                self.console.say(line)
        self.bus.subscribe(self.prefix + names.JOINTS_IN, lambda c, d: self._guarded(c, check, d))

    def _check_stream(self, watch: StreamUpAxis, index: dict, told: StreamMarkerCheck, gone: StreamMarkerWatch,
                      rate: StreamRate, data: bytes) -> None:
        """A lab's marker frames: which of the set's markers the first that sees one names (and a better set),
        whether the body the first frames show stands up in the model's frame (and is in metres), whether they
        come at the session's rate, and which of the set's markers stop being seen mid-session."""
        m = decoded_or_none(primctl_msgs.marker_frame_t, data)
        if m is None:  # (a damaged packet: the engine counts it)
            return
        shown = marker_positions(m)
        seen = np.isfinite(shown).all(axis=1)
        for line in told.frame(m.names, m.valid) + rate.frame(m.frame, m.utime) + gone.frame(m.names, seen):
            self.console.say(line)
        if watch.done:
            return
        positions = np.full((len(index), 3), np.nan)
        for name, position in zip(m.names, shown):
            if name in index:
                positions[index[name]] = position
        warning = watch.frame(positions)
        if warning is not None:
            self.console.say(f"warning: {warning}")

    def _guarded(self, channel, handler, data) -> None:
        try:
            handler(data)
        except Exception as error:
            self._handler_failed(channel, error, fatal=False)

    # -- the session's course
    def should_stop(self) -> bool:
        """True when the user asked to stop, saving failed or the engine died (checked at most every 0.1 s)."""
        if self.failed.is_set() or (self.stop_requested is not None and self.stop_requested()):
            return True
        now = time.monotonic()
        if now >= self._next_check:
            self._next_check = now + 0.1
            if self.engine is not None and not self.engine.alive():
                self.fail(f"the engine stopped unexpectedly ({self.engine.how_it_ended()}): "
                          f"{self.engine.last_words()}")
                return True
        return False

    def _feed(self) -> None:
        recording = self.recording
        note = small_buffer_note() if self.lcm_url.startswith("udpm://") else None
        if note is not None:
            self.console.say(note)
        if recording is None:
            self.console.say(f"listening for {self.kind} on {self.prefix}"
                             f"{names.MARKERS if self.kind == 'markers' else names.JOINTS_IN} "
                             f"({self.bus_url or 'the default LCM URL'}){self._robot_text()}; Ctrl-C to stop")
            while not self.should_stop():
                time.sleep(0.05)
            return
        self.console.say(f"replaying {recording.name} ({recording.frames} frames at {recording.frame_rate:g} Hz, "
                         f"speed {self.speed:g}) as {self.kind} on {self.bus_url or 'the default LCM URL'}"
                         + self._robot_text())
        if isinstance(recording, LogSource):
            self.summary.frames_sent = replay_log(self.bus, recording.path, self.speed, self.should_stop,
                                                  channels={recording.channel}, session=self.session_id,
                                                  renamed={recording.channel: self.prefix + recording.input},
                                                  recorded_session=recording.session)
        else:
            self.summary.frames_sent = replay(self.bus, recording, self.prefix, self.speed, stop=self.should_stop,
                                              angle_scale=self.config.input.angle_scale, session=self.session_id,
                                              human=self.human)
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline and not self.should_stop():
            time.sleep(0.05)

    def _wait_for_engine(self) -> bool:
        """Until the engine answers a ping (its status): it listens to its input and its commands then, and
        frames sent before would be lost without being counted (an engine slow to start on a busy machine or
        from a large knowledge base missed a replay's first frames). False when the session is stopped first."""
        deadline = time.monotonic() + ENGINE_START_TIMEOUT
        asked = 0.0
        while self.summary.engine_status is None:
            if not self.engine.alive():
                raise EngineError(f"the engine stopped at once ({self.engine.how_it_ended()}): "
                                  f"{self.engine.last_words()}")
            if self.should_stop():
                return False
            now = time.monotonic()
            if now > deadline:
                raise EngineError(f"the engine did not answer within {ENGINE_START_TIMEOUT:g} s of starting: "
                                  f"{self.engine.last_words() or 'it said nothing'}")
            if now - asked > 0.2:
                self._command(names.PING)
                asked = now
            time.sleep(0.02)
        return True

    def _robot_text(self) -> str:
        if self.robot is None:
            return ""
        return (f", retargeted to {self.robot.name} in the engine, learning {self.settings.segmentation.input_width}"
                f" of its joints")

    def _finish_engine(self, timeout: float = 20.0) -> None:
        """Ends the stream in the engine and waits until every state message it published is saved (asking again
        for lost ones), so that shutting it down loses nothing."""
        deadline = time.monotonic() + timeout
        asked = 0.0
        while (time.monotonic() < deadline and self.engine.alive() and not self.failed.is_set()
               and self._engine_state() != "finished"):
            if time.monotonic() - asked > 1.0:
                self._command(names.FINISH)
                asked = time.monotonic()
            time.sleep(0.02)
        persistence = self.persistence
        if persistence is None or self._engine_state() != "finished":
            return
        last = self.summary.engine_status.state_sequence
        while time.monotonic() < deadline and not self.failed.is_set() and not persistence.catch_up(last):
            time.sleep(0.05)
        if persistence.sequence < last and not self.failed.is_set():
            self.fail(f"the engine's state messages {persistence.sequence + 1}..{last} did not arrive; the "
                      f"knowledge base holds the state up to message {persistence.sequence}")
        elif persistence.sequence >= last:
            # Every state message is in, and each segment's events were sent before its state: the last
            # segments' events that did not come are lost (no later one shows the hole).
            self._segments_lost(self.summary.engine_status.segments)

    def _engine_state(self) -> str | None:
        status = self.summary.engine_status
        return status.state if status is not None else None

    def _listen(self, listening: threading.Event) -> None:
        while listening.is_set():
            try:
                self.bus.handle_timeout(50)
            except Exception as error:  # handlers catch their own errors: this is LCM itself failing
                self.fail(f"receiving from LCM failed: {error}")
                return

    def run(self) -> SessionSummary:
        summary, view = self.summary, self.view
        with tempfile.TemporaryDirectory() as folder:  # the state file the engine starts from (a human model)
            body = self.body
            if self.robot is not None:
                body = model_file(body, folder)
            rate = self.layout.frame_rate if self.layout is not None else self.rate
            if self.kb_path is not None:
                self._fit_knowledge_base()
            text = engine_config_text(self.settings, self.kind, self.lcm_url, self.prefix, body=body,
                                      session=self.session_id,
                                      input_sessions="own" if self.recording is not None else "any",
                                      ik=self.config.ik.to_core(), robot=self.robot,
                                      retarget=retarget_settings(self.config, rate, self.human) if self.robot
                                      else None,
                                      joint_names=self._joint_names(),
                                      lab_to_model=lab_to_model(self.up_axis) if self.up_axis != "auto" else None,
                                      marker_names=self.marker_names,
                                      human_rest=self.human.rest if self.robot and self.human is not None else None)
            text += "exit_with_parent = true\n"
            if self.realtime_priority:
                text += f"realtime_priority = {int(self.realtime_priority)}\n"
            if view is not None:
                view.configure(*self._learned_channels(),
                               input_rate=self.layout.frame_rate if self.layout is not None else self.rate)
            if self.kb_path is not None:
                text += self._open_knowledge_base(folder)
            try:
                self.bus = lcm.LCM(self.lcm_url)
            except RuntimeError as error:  # an address LCM cannot use (LCM says why on stderr)
                raise EngineError(f"LCM cannot use {self.bus_url or 'its default URL'} ({error})") from None
            if self.kb is not None or view is not None:
                self.persistence = Persistence(self.kb, self.config, self.recording.path if self.recording is not None
                                               else LIVE_SOURCE, lambda first: self._command(names.RESEND, str(first)))
                if self.start_state is not None:
                    self.persistence.start_from(self.start_state)  # the engine's deltas build on it
            self._subscribe()
            listening = threading.Event()
            listening.set()
            listener = threading.Thread(target=self._listen, args=(listening,), name="lcm-listener", daemon=True)
            listener.start()
            self.engine = EngineProcess(text, on_line=lambda line: self.console.say(f"[engine] {line}"))
            try:
                if self._wait_for_engine():
                    self._feed()
            finally:
                if self.engine.alive():
                    self._finish_engine()
                    self._command(names.SHUTDOWN)
                summary.engine_exit = self.engine.stop()
                time.sleep(0.3)
                listening.clear()
                listener.join(timeout=2)
                self._close_knowledge_base()
        return summary

    def _close_knowledge_base(self) -> None:
        if self.kb is None:
            return
        summary = self.summary
        summary.saved_segments = self.persistence.saved
        summary.saved_state = self.persistence.sequence
        # The engine's last status can be older than its last state message.
        published = summary.engine_status.state_sequence if summary.engine_status is not None else 0
        summary.published_state = max(published, summary.saved_state)
        try:
            if summary.failure is None:  # a failed session stays marked unfinished, like an interrupted one
                self.kb.end_file(summary.segments, summary.frames)  # (the frames the engine processed)
                self.kb.end_session()
        except Exception as error:
            self.summary.save_failed = True
            self.fail(f"closing the session in {self.kb_path} failed: {error}")
        finally:
            self.kb.close()


def model_file(body, folder: str):
    """The body with a URDF file as its source (primd reads the model from a file): its own, or its URDF text
    written into `folder` (a body made from an ASF skeleton)."""
    if body.source.lower().endswith(".urdf") and os.path.exists(body.source):
        return body
    path = os.path.join(folder, "human.urdf")
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(body.urdf)
    return dataclasses.replace(body, source=path)


def run_session(bus_url: str, config: Config, recording=None, body=None, speed: float = 1.0,
                prefix: str = DEFAULT_PREFIX, console: Console | None = None, stop=None,
                rate: float = 120.0, kb_path: str | None = None, command: str = "primctl start",
                template=None, view=None, realtime_priority: int = 0, robot=None,
                up_axis: str = "auto", marker_names=None) -> SessionSummary:
    """Starts primd (from the knowledge base's state, if given), replays `recording` into it (or, without one,
    lets it listen until stop() is true), shows the notices, persists every change, shuts the engine down and
    returns what happened (`failure` says why it ended early). Listening to joint frames needs a `template`: a
    recording with the stream's channel layout and rate. `view` (a primctl.view.live.LiveView) is shown
    everything as it happens. `realtime_priority` (1-99, 0: off) runs the engine's receiving thread at that
    SCHED_FIFO priority (it needs root or CAP_SYS_NICE; primd says when it cannot). `robot`
    (kinematics.robots.Robot): the engine retargets every frame to it and learns in its joint space; the
    knowledge base is a robot knowledge base, as `learn --robot` writes. `up_axis`: listening to a lab's markers,
    its up axis (the engine turns every frame into the model's frame; "auto": taken as they come, and the first
    frames checked, a warning when the body lies on its side); `marker_names`: the body's markers by the names the
    lab's stream gives them (a label map's, MarkerOptions.stream_names; None: their own)."""
    return Session(bus_url, config, recording, body, speed, prefix, console, stop, rate, kb_path, command,
                   template, view, realtime_priority, robot, up_axis, marker_names).run()
