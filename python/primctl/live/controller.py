"""`primctl start`: runs the engine process (primd) on LCM, feeds it a file (or listens to the lab's stream),
and shows the demonstrator what is learned as it happens."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
import threading
import time

import primctl_msgs
from primctl import _core
from primctl.config import Config
from primctl.engine_config import DEFAULT_PREFIX, engine_config_text, primd_executable
from primctl.learning import SegmentRecord, learner_settings
from primctl.live.replay import command_message, replay
from primctl.segmentation import ik_channel_names, settings_for_channels


@dataclasses.dataclass
class SessionSummary:
    frames_sent: int = 0
    frames: int = 0
    missing: int = 0
    dropped: int = 0
    segments: int = 0
    formed: list = dataclasses.field(default_factory=list)
    recognized: list = dataclasses.field(default_factory=list)
    transitions: list = dataclasses.field(default_factory=list)
    engine_exit: int | None = None
    mean_step_ms: float = 0.0
    max_step_ms: float = 0.0
    saved_segments: int = 0


class Console:
    """The live console view: one line per notice, a status line every few seconds."""

    def __init__(self, stream=sys.stdout, quiet: bool = False):
        self.stream, self.quiet = stream, quiet

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text, file=self.stream, flush=True)


def engine_settings(recording, config: Config, body=None, rate: float = 120.0):
    """(learner settings, input kind, body) for a recording or, with recording None, a live marker stream of
    `body` at `rate` Hz."""
    if recording is None or recording.markers is not None:
        body = body if recording is None or recording.body is None else recording.body
        rate = recording.frame_rate if recording is not None else rate
        segmentation = settings_for_channels(ik_channel_names(body.joint_names), rate, config, 1.0, "markers")
        return learner_settings(None, config, segmentation), "markers", body
    # Joint frames travel in radians (replay() converts the file's degrees), so the engine scales by 1.
    segmentation = settings_for_channels(recording.channel_names, recording.frame_rate, config, 1.0,
                                         recording.name, recording.root_joint)
    return learner_settings(None, config, segmentation), "joints", None


class Persistence:
    """Writes what the engine learns into the knowledge base: the segments it reports and its state deltas,
    one transaction per delta, in order. A gap in the deltas' numbering (a message lost on the bus) asks the
    engine to send them again from the first missing one (it keeps the last ones, or answers with a full
    snapshot); deltas already saved are skipped."""

    RETRY_SECONDS = 1.0

    def __init__(self, kb, config: Config, source: str, ask_for_states):
        """kb None: only follows the engine's state (for the live view), saving nothing."""
        from primctl.learn_command import config_dict
        self.kb, self.config, self.source = kb, config_dict(config), source
        self.reader = _core.SnapshotReader()
        self.pending_segments, self.pending_formed = [], []
        self.sequence = 0
        self.ask_for_states = ask_for_states
        self.asked = (None, 0.0)  # (first sequence asked for, when)
        self.lock = threading.Lock()
        self.saved = 0

    def segment(self, m) -> None:
        if self.kb is None:  # following the state only: nothing to save them with (they would pile up)
            return
        with self.lock:
            self.pending_segments.append(SegmentRecord(self.source, m.segment, m.start_frame, m.end_frame, m.node,
                                                       m.recognized, m.learned, m.node, m.distance))

    def formed(self, m) -> None:
        if self.kb is None:
            return
        with self.lock:
            self.pending_formed.append((m.node, list(m.members)))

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
        """Saves one state message; returns the decoded state (None when it was skipped)."""
        with self.lock:
            if not m.full and m.sequence <= self.sequence:
                return None  # saved already (sent again)
            if not m.full and m.sequence != self.sequence + 1:
                self._ask(self.sequence + 1)
                return None
            try:
                state = self.reader.read(bytes(m.data))
            except ValueError:
                self._ask(self.sequence + 1)  # a delta referring to what a lost one carried
                return None
            self.sequence = m.sequence
            if self.kb is None:  # following the state for the live view only
                return state
            for node, members in self.pending_formed:
                for s in self.pending_segments:
                    if s.number in members:
                        s.final_node = node
            self.kb.save_state(state["nodes"], state["edges"], state["dimension"], state["last_primitive"],
                               state["next_segment"], self.pending_segments, config=self.config,
                               formed=self.pending_formed)
            self.saved += len(self.pending_segments)
            self.pending_segments, self.pending_formed = [], []
            return state


def _finish_engine(bus, prefix, engine, last_status, persistence, console, timeout: float = 20.0) -> None:
    """Ends the stream in the engine and waits until every state message it published is saved (asking again
    for lost ones), so that shutting it down loses nothing."""
    deadline = time.monotonic() + timeout
    asked = 0.0
    while time.monotonic() < deadline and engine.poll() is None and last_status.get("state") != "finished":
        if time.monotonic() - asked > 1.0:
            bus.publish(prefix + "COMMAND", command_message("finish"))
            asked = time.monotonic()
        time.sleep(0.02)
    if persistence is None or last_status.get("state") != "finished":
        return
    last = last_status["state_sequence"]
    while time.monotonic() < deadline and not persistence.catch_up(last):
        time.sleep(0.05)
    if persistence.sequence < last:
        console.say(f"warning: the engine's state messages {persistence.sequence + 1}..{last} did not arrive; "
                    f"the knowledge base holds the state up to message {persistence.sequence}")


def run_session(bus_url: str, config: Config, recording=None, body=None, speed: float = 1.0,
                prefix: str = DEFAULT_PREFIX, console: Console | None = None, stop=None,
                rate: float = 120.0, kb_path: str | None = None, command: str = "primctl start",
                template=None, view=None) -> SessionSummary:
    """Starts primd (from the knowledge base's state, if given), replays `recording` into it (or, without one,
    lets it listen until stop() is true), shows the notices, persists every change, shuts the engine down and
    returns what happened. Listening to joint frames needs a `template`: a recording with the stream's channel
    layout and rate. `view` (a primctl.view.live.LiveView) is shown everything as it happens."""
    import lcm

    console = console or Console()
    settings, kind, body = engine_settings(recording if recording is not None else template, config, body, rate)
    summary = SessionSummary()
    with tempfile.TemporaryDirectory() as folder:
        config_path = os.path.join(folder, "primd.conf")
        text = engine_config_text(settings, kind, bus_url, prefix, body=body)
        kb = None
        start_state = None  # the snapshot the engine starts from, when it continues a knowledge base
        source_label = recording.path if recording is not None else f"lcm {bus_url or 'default'}"
        layout = recording if recording is not None else template
        names = ik_channel_names(body.joint_names) if kind == "markers" else list(layout.channel_names)
        learned_channels = [names[k] for k in settings.segmentation.channels]
        learned_rate = (layout.frame_rate if layout is not None else rate) / settings.segmentation.downsample
        if view is not None:
            view.configure(learned_channels, learned_rate)
        if kb_path is not None:
            from primctl.learn_command import check_compatible
            from primctl.knowledge import open_knowledge_base
            kb = open_knowledge_base(kb_path, create=True, shared=True)
            check_compatible(kb, config)
            restored = kb.restore(settings.tree)
            if restored is not None:
                state_path = os.path.join(folder, "start.state")
                start_state = _core.write_snapshot(restored.tree, restored.graph, restored.last_primitive,
                                                   restored.next_segment)
                with open(state_path, "wb") as handle:
                    handle.write(start_state)
                text += f"state_file = {state_path}\n"
                if view is not None:
                    view.start_from(restored)
                console.say(f"continuing from {kb_path}: {len(restored.tree.nodes) - 1} groups, "
                            f"{restored.next_segment} segments learned before")
            kb.record_input(source_label, learned_channels, 1.0 if kind == "markers" else config.input.angle_scale,
                            learned_rate)
            kb.begin_session(command)
            kb.begin_file(source_label,
                          recording.frames if recording is not None else 0)
        with open(config_path, "w") as handle:
            handle.write(text)
        bus = lcm.LCM(bus_url)

        def ask_for_states(first):
            bus.publish(prefix + "COMMAND", command_message("resend", str(first)))

        source_name = recording.path if recording is not None else "lcm"
        persistence = Persistence(kb, config, source_name, ask_for_states) \
            if kb is not None or view is not None else None
        if persistence is not None and start_state is not None:
            persistence.reader.read(start_state)  # the engine's deltas build on it
        listening = threading.Event()
        listening.set()

        def on_segment(channel, data):
            m = primctl_msgs.segment_event_t.decode(data)
            summary.segments += 1
            if persistence is not None:
                persistence.segment(m)
            if view is not None:
                view.segment(m)
            where = f"primitive {m.node}" if m.node else "no primitive yet"
            console.say(f"segment {m.segment}: frames {m.start_frame}-{m.end_frame} -> {where}"
                        + ("" if m.learned else " (too short to learn)"))

        def on_primitive(channel, data):
            m = primctl_msgs.primitive_event_t.decode(data)
            if m.kind == primctl_msgs.primitive_event_t.FORMED:
                summary.formed.append(m.node)
                if persistence is not None:
                    persistence.formed(m)
                if view is not None:
                    view.formed(m)
                console.say(f"*** new primitive {m.node} (under {m.parent}, from {m.num_members} segments)")
            else:
                summary.recognized.append(m.node)
                if view is not None:
                    view.recognized(m)
                console.say(f"*** recognized primitive {m.node} (distance {m.distance:.1f})")

        def on_transition(channel, data):
            m = primctl_msgs.transition_event_t.decode(data)
            summary.transitions.append((m.from_node, m.to_node, m.count))
            if view is not None:
                view.transition(m)
            if m.count == 1:
                console.say(f"*** new transition {m.from_node} -> {m.to_node}")

        last_status = {"frames": 0, "time": time.monotonic()}

        def on_status(channel, data):
            m = primctl_msgs.engine_status_t.decode(data)
            now = time.monotonic()
            rate_now = (m.frames - last_status["frames"]) / max(now - last_status["time"], 1e-9)
            last_status.update(frames=m.frames, time=now, state=m.state, state_sequence=m.state_sequence)
            summary.frames, summary.missing, summary.dropped = m.frames, m.missing_frames, m.dropped_messages
            summary.mean_step_ms, summary.max_step_ms = m.mean_step_ms, m.max_step_ms
            if view is not None:
                view.status(m, rate_now)
            if m.state == "running":
                console.say(f"[engine] {m.frames} frames ({rate_now:,.0f}/s), {m.segments} segments, {m.nodes - 1} groups, "
                            f"{m.transitions} transitions; {m.mean_step_ms:.3f} ms/frame; dropped {m.dropped_messages}, "
                            f"lost {m.missing_frames}, IK failures {m.ik_failures}")

        def on_state(channel, data):
            if persistence is not None:
                state = persistence.state(primctl_msgs.state_t.decode(data))
                if state is not None and view is not None:
                    view.state(state)

        handlers = [("SEGMENT", on_segment), ("PRIMITIVE", on_primitive), ("TRANSITION", on_transition),
                    ("STATUS", on_status), ("STATE", on_state)]
        if view is not None:  # the pose: the engine's IK output for markers, the input itself for joint frames
            handlers.append(("JOINTS" if kind == "markers" else "JOINTS_IN", lambda c, d: view.joint_frame(d)))
            if kind == "markers":
                handlers.append(("MARKERS", lambda c, d: view.marker_frame(d)))
        for name, handler in handlers:
            bus.subscribe(prefix + name, handler)

        def listen():
            while listening.is_set():
                bus.handle_timeout(50)

        listener = threading.Thread(target=listen, daemon=True)
        listener.start()
        engine = subprocess.Popen([primd_executable(), config_path], stderr=subprocess.PIPE, text=True)
        try:
            time.sleep(0.3)
            if engine.poll() is not None:
                raise RuntimeError(f"the engine stopped at once: {engine.stderr.read().strip()}")
            if recording is not None:
                console.say(f"replaying {recording.name} ({recording.frames} frames at {recording.frame_rate:g} Hz, "
                            f"speed {speed:g}) as {kind} on {bus_url or 'the default LCM URL'}")
                from primctl.live.logs import LogSource, replay_log
                if isinstance(recording, LogSource):
                    summary.frames_sent = replay_log(bus, recording.path, speed, stop, channels={recording.channel})
                else:
                    summary.frames_sent = replay(bus, recording, prefix, speed, stop=stop,
                                                 angle_scale=config.input.angle_scale)
                time.sleep(0.5)
            else:
                console.say(f"listening for {kind} on {prefix}{'MARKERS' if kind == 'markers' else 'JOINTS_IN'} "
                            f"({bus_url or 'the default LCM URL'}); Ctrl-C to stop")
                while stop is None or not stop():
                    time.sleep(0.1)
        finally:
            _finish_engine(bus, prefix, engine, last_status, persistence, console)
            bus.publish(prefix + "COMMAND", command_message("shutdown"))
            try:
                summary.engine_exit = engine.wait(timeout=30)
            except subprocess.TimeoutExpired:
                engine.kill()
                summary.engine_exit = engine.wait()
            time.sleep(0.5)
            listening.clear()
            listener.join(timeout=2)
            if kb is not None:
                kb.end_file(summary.segments)
                kb.end_session()
                summary.saved_segments = persistence.saved
                kb.close()
    return summary
