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
from primctl.config import Config
from primctl.engine_config import DEFAULT_PREFIX, engine_config_text, primd_executable
from primctl.learning import learner_settings
from primctl.live.replay import replay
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
        body = body if recording is None else recording.body
        rate = recording.frame_rate if recording is not None else rate
        segmentation = settings_for_channels(ik_channel_names(body.joint_names), rate, config, 1.0, "markers")
        return learner_settings(None, config, segmentation), "markers", body
    return learner_settings(recording.motion, config), "joints", None


def run_session(bus_url: str, config: Config, recording=None, body=None, speed: float = 1.0,
                prefix: str = DEFAULT_PREFIX, console: Console | None = None, stop=None,
                rate: float = 120.0) -> SessionSummary:
    """Starts primd, replays `recording` into it (or, without one, lets it listen until stop() is true), shows
    the notices, shuts the engine down and returns what happened."""
    import lcm

    console = console or Console()
    settings, kind, body = engine_settings(recording, config, body, rate)
    summary = SessionSummary()
    with tempfile.TemporaryDirectory() as folder:
        config_path = os.path.join(folder, "primd.conf")
        with open(config_path, "w") as handle:
            handle.write(engine_config_text(settings, kind, bus_url, prefix, body=body))
        bus = lcm.LCM(bus_url)
        listening = threading.Event()
        listening.set()

        def on_segment(channel, data):
            m = primctl_msgs.segment_event_t.decode(data)
            summary.segments += 1
            where = f"primitive {m.node}" if m.node else "no primitive yet"
            console.say(f"segment {m.segment}: frames {m.start_frame}-{m.end_frame} -> {where}"
                        + ("" if m.learned else " (too short to learn)"))

        def on_primitive(channel, data):
            m = primctl_msgs.primitive_event_t.decode(data)
            if m.kind == primctl_msgs.primitive_event_t.FORMED:
                summary.formed.append(m.node)
                console.say(f"*** new primitive {m.node} (under {m.parent}, from {m.num_members} segments)")
            else:
                summary.recognized.append(m.node)
                console.say(f"*** recognized primitive {m.node} (distance {m.distance:.1f})")

        def on_transition(channel, data):
            m = primctl_msgs.transition_event_t.decode(data)
            summary.transitions.append((m.from_node, m.to_node, m.count))
            if m.count == 1:
                console.say(f"*** new transition {m.from_node} -> {m.to_node}")

        def on_status(channel, data):
            m = primctl_msgs.engine_status_t.decode(data)
            summary.frames, summary.missing, summary.dropped = m.frames, m.missing_frames, m.dropped_messages
            summary.mean_step_ms, summary.max_step_ms = m.mean_step_ms, m.max_step_ms
            if m.state == "running":
                console.say(f"[engine] {m.frames} frames, {m.segments} segments, {m.nodes - 1} groups, "
                            f"{m.transitions} transitions; {m.mean_step_ms:.3f} ms/frame; dropped {m.dropped_messages}, "
                            f"lost {m.missing_frames}, IK failures {m.ik_failures}")

        for name, handler in (("SEGMENT", on_segment), ("PRIMITIVE", on_primitive), ("TRANSITION", on_transition),
                              ("STATUS", on_status)):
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
                summary.frames_sent = replay(bus, recording, prefix, speed, stop=stop)
                time.sleep(0.5)
            else:
                console.say(f"listening for {kind} on {prefix}{'MARKERS' if kind == 'markers' else 'JOINTS_IN'} "
                            f"({bus_url or 'the default LCM URL'}); Ctrl-C to stop")
                while stop is None or not stop():
                    time.sleep(0.1)
        finally:
            command = primctl_msgs.command_t()
            command.command = "shutdown"
            bus.publish(prefix + "COMMAND", command.encode())
            try:
                summary.engine_exit = engine.wait(timeout=30)
            except subprocess.TimeoutExpired:
                engine.kill()
                summary.engine_exit = engine.wait()
            time.sleep(0.3)
            listening.clear()
            listener.join(timeout=2)
    return summary
