"""The live view `primctl start` serves on 127.0.0.1: the current primitive large (its name or number, as it is
recognized while moving), a timeline of the last minute's segments coloured by primitive, the current pose on
the body (OSMesa; left limbs and right limbs in their own colours), the tree and the graph (GraphViz, SVG inline
so the highlighted node can be seen and checked; a click plays a primitive back, its progress shown while it is
drawn), the stream of notices (those of segments that went to no primitive yet folded into one counted line),
the engine's counters. The page is updated by server-sent events, without reloading.

Nothing here is on the engine's path: the engine is its own process; the controller's LCM thread only hands
messages over (the latest frame replaces the one before: the view drops frames rather than lag), and drawing
happens in two worker threads of their own."""

from __future__ import annotations

import collections
import copy
import json
import os
import queue
import socket
import struct
import sys
import threading
import time
import webbrowser
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources

import numpy as np

import primctl_msgs
from primctl.live.lcm_messages import marker_positions
from primctl.kb.names import called
from primctl.live.notices import (after_text, new_primitive_text, new_transition_text, next_text, recognized_text,
                                  recognizing_text, segment_text)
from primctl.view import graphs
from primctl.view.palette import primitive_colour
from primctl.view.poses import JointFramePoser, node_poses
from primctl.view.robot_poses import LIVE_MERGE_DIGITS, RobotFramePoser, link_pose_data, robot_node_poses, \
    robot_renderer
from primctl.view.show import animate

NOTICE_BACKLOG = 200
TIMELINE_SECONDS = 60.0  # the timeline of segments shows the last minute of the stream

# A browser that closes its page (or reloads it) while an answer is on its way: nothing to report.
_DISCONNECTS = (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, TimeoutError)


class _ViewServer(ThreadingHTTPServer):
    """The HTTP server of the view: a client gone before its answer was written is counted, not printed (the
    standard server prints a traceback for each: 93 of them in one run); any other failure of a request is one
    warning line."""

    daemon_threads = True

    def __init__(self, *args, **kwargs):
        self.disconnects = 0
        self.request_errors = 0
        super().__init__(*args, **kwargs)

    def handle_error(self, request, client_address):
        error = sys.exc_info()[1]
        if isinstance(error, _DISCONNECTS):
            self.disconnects += 1
            return
        self.request_errors += 1
        try:
            print(f"primctl: warning: live view: a request failed ({type(error).__name__}: {error})", file=sys.stderr,
                  flush=True)
        except (OSError, ValueError):
            pass


class LiveView:
    def __init__(self, body, port: int = 8765, host: str = "127.0.0.1", skeleton_fps: float = 12.0,
                 width: int = 480, height: int = 360, listening_fd: int | None = None, robot=None,
                 lab_to_model=None):
        """Serves on host:port (a free port if it is taken), or on an already listening socket (listening_fd:
        made by `primctl start --isolated` outside the network namespace the session runs in). With `robot`
        (kinematics.robots.Robot; an engine learning on it), the poses are the robot's (its joint frames, on
        ROBOT), drawn on its meshes, their link frames served as /robot.json, and primitives play on it. With
        `lab_to_model` (a rotation (3, 3), kinematics.lab_frame.lab_to_model), the markers are a lab's in its own
        axes (start --up-axis), drawn turned into the body's frame as the engine fits them."""
        self.body, self.skeleton_fps, self.size = body, skeleton_fps, (width, height)
        self.lab_to_model = None if lab_to_model is None else np.asarray(lab_to_model, float)
        self.robot = robot
        self.robot_pose = None    # the newest robot pose drawn (robot_poses.link_pose_data)
        self.learned = graphs.LearnedState()
        self.lock = threading.Lock()
        self.notices = collections.deque(maxlen=NOTICE_BACKLOG)
        self.clients: list[queue.Queue] = []
        self.status_fields: dict = {}
        # What is going on, shown large: the primitive recognized while moving ("node", its "name" or null), the
        # last segment's, the next ones.
        # "primitive" is the one shown largest: {"node", "name", "colour", "how": "recognizing" (told while the
        # motion goes on) or "placed" (its segment ended in it)}.
        self.current: dict = {"recognizing": None, "node": None, "name": None, "probability": None, "frame": None,
                              "placed": None, "next": None, "primitive": None}
        # The segments of the last TIMELINE_SECONDS of the stream, oldest first, and the notices folded into one
        # line: segments that went to no primitive yet (counted, the latest one said).
        # Stream time, which goes on when the stream starts again (a restarted bridge, another replay: frame
        # numbers from 0 again): the timeline's segments are placed on it (_stream_times).
        self.timeline: collections.deque = collections.deque()
        self._clock = {"offset": 0.0, "last_end_frame": None, "newest": 0.0}
        self.folded: dict = {"count": 0, "latest": None}
        self.input_rate = 120.0   # input frames per second (segment frames are input frames)
        self.playback_progress: dict = {}  # node -> {"state", "done", "total", "error"} (playback())
        self._recognized_from = None  # the input frame the segment of the latest recognition started at
        self.drawings = {"tree.svg": b"", "graph.svg": b"", "skeleton.jpg": b""}
        self.versions = {"drawings": 0, "skeleton": 0}
        self.counters = {"frames_in": 0, "frames_drawn": 0, "draw_seconds": 0.0, "graph_draws": 0,
                         "graph_seconds": 0.0}
        self.nodes = {}           # node id -> the node as the engine's state gives it: its HMM and exemplars
        self.last_picture = None  # the newest pose drawn (numpy RGB)
        self.channels, self.rate = [], 30.0
        self._playback_lock = threading.Lock()
        self._playbacks = {}      # node id -> (the node drawn, GIF bytes)
        self._frame = None        # latest joint frame payload (bytes)
        self._markers = None      # latest marker frame payload (bytes)
        self._frame_ready = threading.Event()
        self._dirty = threading.Event()
        # Nothing is drawn while no page is open (drawing a pose takes 50-90 ms of a core, which the engine beside
        # it would miss): a page that opens, or a request for a picture, has the newest drawn first.
        self._skeleton_wanted = threading.Event()
        self._graphs_wanted = threading.Event()
        self._graphs_stale = True    # the learned state changed since the tree and graph were drawn
        self._skeleton_drawn_at = 0  # frames_in when the pose drawn last came
        self._drawn = threading.Condition()
        self._attempts = {"skeleton": 0, "drawings": 0}  # drawings tried, failed ones too (fresh() waits for one)
        self._running = True
        self.error = None
        if listening_fd is not None:
            self.server = _ViewServer((host, port), _handler(self), bind_and_activate=False)
            self.server.socket.close()
            self.server.socket = socket.socket(fileno=listening_fd)
            self.server.server_address = self.server.socket.getsockname()
        else:
            try:
                self.server = _ViewServer((host, port), _handler(self))
            except OSError:
                self.server = _ViewServer((host, 0), _handler(self))  # the port is taken: any free one
        self.server.daemon_threads = True
        self.threads = [threading.Thread(target=self.server.serve_forever, name="view-http", daemon=True),
                        threading.Thread(target=self._draw_skeletons, name="view-skeleton", daemon=True),
                        threading.Thread(target=self._draw_graphs, name="view-graphs", daemon=True)]
        for t in self.threads:
            t.start()
        self._dirty.set()

    @property
    def url(self) -> str:
        host, port = self.server.server_address[:2]
        return f"http://{host}:{port}/"

    # -- input, from the controller's LCM thread: cheap, never waits for drawing
    def joint_frame(self, payload: bytes) -> None:
        self._frame = payload
        self.counters["frames_in"] += 1
        self._frame_ready.set()

    def marker_frame(self, payload: bytes) -> None:
        self._markers = payload

    def drawn_markers(self) -> np.ndarray | None:
        """The newest marker frame's positions (M, 3) in the body's frame, NaN where hidden; None before one."""
        if self._markers is None:
            return None
        try:
            markers = marker_positions(primctl_msgs.marker_frame_t.decode(self._markers))
        except (ValueError, struct.error) as error:  # (not a marker frame, one cut short: the pose without them)
            self._say_once(f"the skeleton view dropped a marker message that does not decode ({error})")
            return None
        return markers if self.lab_to_model is None else markers @ self.lab_to_model.T

    def segment(self, m) -> None:
        text = segment_text(m, self.learned.names)
        self._add_to_timeline(m)
        if m.node:
            self._notice("segment", text, m.node)
        else:  # folded: one line counting them, not one notice each
            with self.lock:
                self.folded = {"count": self.folded["count"] + 1, "latest": text}
                folded = dict(self.folded)
            self._broadcast("folded", folded)
        if m.learned:
            where = f"primitive {called(m.node, self.learned.names)}" if m.node else "no primitive yet"
            changes = {"placed": f"last segment: {where}"}
            with self.lock:
                # A segment's placement is decided a little after it ends: by then the next one may be recognized
                # already, and that one (the motion going on) stays the current primitive.
                later = self._recognized_from is not None and self._recognized_from >= m.end_frame
            if m.node and not later:
                changes["primitive"] = self._primitive(m.node, "placed")
            self._show(**changes)

    def recognizing(self, m) -> None:
        text = recognizing_text(m, self.learned.names)
        with self.lock:
            self._recognized_from = m.start_frame
        self._notice("recognizing", f"{text} at frame {m.frame}", m.node)
        self._show(recognizing=text, node=m.node, probability=m.probability, frame=m.frame,
                   primitive=self._primitive(m.node, "recognizing", m.probability))

    def prediction(self, m) -> None:
        if not m.num_next:
            return
        text = next_text(m, self.learned.names)
        self._notice("prediction", f"{text} {after_text(m, self.learned.names)}", m.from_node)
        self._show(next=text)

    def _primitive(self, node: int, how: str, probability=None) -> dict:
        """The current primitive as the page shows it large."""
        return {"node": node, "name": self.learned.names.get(node), "colour": primitive_colour(node), "how": how,
                "probability": probability}

    def _stream_times(self, m) -> tuple[float, float]:
        """The segment's start and end in stream time (seconds), which never goes back: a segment starting before
        the last one ended comes from a new stream (its frames numbered from 0 again), placed after the last
        one; one whose end is numbered before its start (it spans a restart) ends where it starts. Called with
        the lock held."""
        clock, rate = self._clock, self.input_rate
        if clock["last_end_frame"] is not None and m.start_frame < clock["last_end_frame"]:
            clock["offset"] = clock["newest"] - m.start_frame / rate
        start = clock["offset"] + m.start_frame / rate
        if m.end_frame < m.start_frame:
            clock["offset"] = start - m.end_frame / rate
        end = clock["offset"] + m.end_frame / rate
        clock["last_end_frame"] = m.end_frame
        clock["newest"] = max(clock["newest"], end)
        return start, end

    def _add_to_timeline(self, m) -> None:
        """Keeps the segment for the timeline; those ended more than TIMELINE_SECONDS before it go."""
        with self.lock:
            start, end = self._stream_times(m)
            entry = {"segment": m.segment, "start": start, "end": end, "node": m.node,
                     "name": self.learned.names.get(m.node) if m.node else None,
                     "colour": primitive_colour(m.node), "learned": bool(m.learned)}
            self.timeline.append(entry)
            while self.timeline and self.timeline[0]["end"] < self._clock["newest"] - TIMELINE_SECONDS:
                self.timeline.popleft()
            shown = self._timeline_event()
        self._broadcast("timeline", shown)

    def _timeline_event(self) -> dict:
        """What the page draws: the segments kept and the span of stream time they are drawn over, the last
        TIMELINE_SECONDS up to the newest segment's end (drawn at the right edge; in the first minute the span
        starts before the stream). Called with the lock held."""
        end = self._clock["newest"] if self.timeline else 0.0
        return {"from": end - TIMELINE_SECONDS, "to": end, "segments": list(self.timeline)}

    def formed(self, m) -> None:
        with self.lock:
            if self.learned.formed_by != m.segment:
                self.learned.formed, self.learned.formed_by = set(), m.segment
            self.learned.formed.add(m.node)
            self.learned.recognized = None
            self.learned.nodes.setdefault(m.node, graphs.NodeView(m.node, m.parent, [], m.num_members, 0, 0))
            parent = self.learned.nodes.get(m.parent)
            if parent is not None and m.node not in parent.children:
                parent.children.append(m.node)
        self._notice("new-primitive", new_primitive_text(m, self.learned.names), m.node)
        self._dirty.set()

    def recognized(self, m) -> None:
        with self.lock:
            self.learned.recognized, self.learned.formed = m.node, set()
        self._notice("recognized", recognized_text(m, self.learned.names), m.node)
        self._dirty.set()

    def transition(self, m) -> None:
        with self.lock:
            self.learned.edges[(m.from_node, m.to_node)] = m.count
            self.learned.transition = (m.from_node, m.to_node)
        if m.count == 1:
            self._notice("new-transition", new_transition_text(m, self.learned.names), m.to_node)
        self._dirty.set()

    def configure(self, channels, rate: float, input_rate: float | None = None) -> None:
        """What the engine learns from: its channels (radians) and their rate, to play primitives back; the input
        stream's frame rate (the segments' frames are its), for the timeline."""
        self.channels, self.rate = list(channels), float(rate)
        if input_rate:
            self.input_rate = float(input_rate)

    def start_from(self, restored) -> None:
        """The state a session continues from (a knowledge base's, with the names of its primitives): the engine
        sends only what changes."""
        with self.lock:
            self.learned.names = dict(restored.names)
        self._broadcast("names", self.learned.names)
        self.state({"nodes": restored.tree.nodes, "edges": restored.graph.edges})

    def state(self, decoded) -> None:
        with self.lock:
            self.learned.apply(decoded["nodes"], decoded["edges"])
            for n in decoded["nodes"]:
                if n.has_model:  # (its primitive played back: generated from its exemplars)
                    self.nodes[n.id] = n
        self._dirty.set()

    def primitive_gif(self, node: int) -> bytes | None:
        """The node's generated motion on the body as a GIF (drawn on request, one at a time, kept until the
        node changes); None when the node has no model yet. Generated as `generate` does (kb.generation.node_motion),
        without root motion (the engine's stream does not keep it). Drawn without supersampling: a playback is
        waited for (about 3 times faster to draw; benchmarks/bench_view.py)."""
        from primctl.view.skeleton import SkeletonRenderer, gif_bytes  # OpenGL (OSMesa): where drawing happens only

        with self.lock:
            learned = self.nodes.get(node)
        if learned is None or not self.channels:
            return None
        with self._playback_lock:
            cached = self._playbacks.get(node)
            if cached is not None and cached[0] is learned:
                return cached[1]
            label = f"primitive {called(node, self.learned.names)}"
            if self.robot is not None:
                poses = robot_node_poses(self.robot, learned, self.channels, self.rate, f"{self.robot.name} {label}")
            else:
                poses = node_poses(learned, self.channels, self.rate, label, self.body)
            total = len(poses.link_frames)
            self.playback_progress[node] = {"state": "drawing", "done": 0, "total": total, "error": None}
            try:
                renderer = (robot_renderer(self.robot, LIVE_MERGE_DIGITS) if self.robot is not None
                            else SkeletonRenderer(self.body, *self.size, supersample=1))
                try:
                    pictures, figures = animate(poses, self.body, renderer,
                                                progress=lambda done: self.playback_progress[node].update(done=done))
                finally:
                    renderer.close()
                self.playback_progress[node]["state"] = "encoding"
                self._playbacks[node] = (learned, gif_bytes(pictures, figures["rate"]))
            except Exception as error:
                self.playback_progress[node] = {"state": "failed", "done": 0, "total": total, "error": str(error)}
                raise
            self.playback_progress[node] = {"state": "ready", "done": total, "total": total, "error": None}
            return self._playbacks[node][1]

    def playback(self, node: int) -> dict:
        """How far the playback of `node` is: {"state": "none" (not asked for), "unknown" (no such primitive
        learned), "drawing", "encoding" (every frame drawn, the GIF being written), "ready" or "failed", "done" and
        "total" frames drawn, "error"}; the page shows it while the GIF is made."""
        with self.lock:
            has_model = node in self.nodes
        progress = self.playback_progress.get(node)
        if progress is None:
            return {"state": "none" if has_model else "unknown", "done": 0, "total": 0, "error": None}
        return dict(progress)

    def status(self, m, rate: float) -> None:
        fields = {"state": m.state, "robot": m.robot, "frames": m.frames, "rate": round(rate), "segments": m.segments,
                  "groups": max(0, m.nodes - 1), "transitions": m.transitions, "lost": m.missing_frames,
                  "dropped": m.dropped_messages, "ms_per_frame": round(m.mean_step_ms, 3),
                  "view_frames_in": self.counters["frames_in"], "view_frames_drawn": self.counters["frames_drawn"]}
        if self._markers is not None:  # (marker input: how the IK fits them, as the console's status line says)
            fields["ik"] = {"not_fitted": m.ik_failures, "poor_fits": m.ik_poor_fits,
                            "last_worst_marker": m.ik_worst_marker or None,
                            "last_max_error_mm": round(m.ik_max_error_mm, 1) if m.ik_worst_marker else None}
        self.status_fields = fields
        self._broadcast("status", fields)

    def close(self) -> None:
        self._running = False
        self._frame_ready.set()
        self._dirty.set()
        with self._drawn:  # (a request waiting for a drawing is answered with what there is)
            self._drawn.notify_all()
        self.server.shutdown()
        self.server.server_close()

    def rates(self) -> dict:
        c = self.counters
        return {"frames_in": c["frames_in"], "frames_drawn": c["frames_drawn"],
                "skeleton_ms": 1e3 * c["draw_seconds"] / max(1, c["frames_drawn"]),
                "graph_draws": c["graph_draws"], "graph_ms": 1e3 * c["graph_seconds"] / max(1, c["graph_draws"]),
                "disconnects": self.server.disconnects, "request_errors": self.server.request_errors}

    # -- events to the pages
    def _show(self, **changes) -> None:
        with self.lock:
            if "node" in changes:  # the primitive recognized: its name beside its number (null: none)
                changes["name"] = self.learned.names.get(changes["node"]) if changes["node"] else None
            self.current.update(changes)
            current = dict(self.current)
        self._broadcast("current", current)

    def _notice(self, kind: str, text: str, node) -> None:
        with self.lock:  # the primitive's name beside its number, as in the timeline (null: none)
            notice = {"kind": kind, "text": text, "node": node, "name": self.learned.names.get(node) if node else None,
                      "time": time.time()}
            self.notices.append(notice)
        self._broadcast("notice", notice)

    def _broadcast(self, event: str, data) -> None:
        message = _event(event, data)
        with self.lock:
            clients = list(self.clients)
        for q in clients:
            try:
                q.put_nowait(message)
            except queue.Full:
                pass  # a page that stopped reading misses events rather than holding anything up

    def _subscribe(self) -> queue.Queue:
        q = queue.Queue(maxsize=1000)
        with self.lock:
            backlog = list(self.notices)
            self.clients.append(q)
        self._frame_ready.set()  # what came while no page was open is drawn now
        if self._graphs_stale:
            self._dirty.set()
        for notice in backlog:
            q.put_nowait(_event("notice", notice))
        for event in ("drawings", "skeleton"):
            if self.versions[event]:
                q.put_nowait(_event(event, {"version": self.versions[event]}))
        if self.status_fields:
            q.put_nowait(_event("status", self.status_fields))
        with self.lock:
            current, folded, timeline = dict(self.current), dict(self.folded), self._timeline_event()
        q.put_nowait(_event("names", self.learned.names))
        q.put_nowait(_event("current", current))
        if folded["count"]:
            q.put_nowait(_event("folded", folded))
        if timeline["segments"]:
            q.put_nowait(_event("timeline", timeline))
        return q

    def _unsubscribe(self, q) -> None:
        with self.lock:
            if q in self.clients:
                self.clients.remove(q)

    def fresh(self, what: str, timeout: float = 10.0) -> None:
        """Before "skeleton" (the pose: skeleton.jpg, skeleton.png, robot.json) or "drawings" (tree.svg,
        graph.svg) is served: draws what no open page kept up to date, waiting for it up to `timeout` s."""
        with self._drawn:
            if what == "skeleton":
                if (self._frame is None or self._skeleton_drawn_at == self.counters["frames_in"]
                        or not self.threads[1].is_alive()):  # (no renderer: the skeleton view is off)
                    return
                self._skeleton_wanted.set()
                self._frame_ready.set()
            else:
                if not self._graphs_stale:
                    return
                self._graphs_wanted.set()
                self._dirty.set()
            tried = self._attempts[what]
            self._drawn.wait_for(lambda: self._attempts[what] != tried or not self._running, timeout)

    def _watched(self) -> bool:
        with self.lock:
            return bool(self.clients)

    def _say_once(self, text: str) -> None:
        """The view's error, said as a notice: the first one only (a stream of bad frames says it once)."""
        if self.error is None:
            self.error = text
            self._notice("error", text, None)

    def _not_drawn(self, came: int, text: str) -> None:
        """The newest pose (the frames_in count `came`) cannot be drawn: said once, and a request waiting for it
        answered with what there is."""
        self._say_once(text)
        self._skeleton_drawn_at = came
        self._tried("skeleton", drawn=False)

    def _tried(self, what: str, drawn: bool = True) -> None:
        with self._drawn:
            self.versions[what] += drawn
            self._attempts[what] += 1
            self._drawn.notify_all()

    # -- workers
    def _draw_graphs(self) -> None:
        while self._running:
            self._dirty.wait()
            self._dirty.clear()
            if not self._running:
                return
            if not (self._watched() or self._graphs_wanted.is_set()):
                self._graphs_stale = True
                continue
            self._graphs_wanted.clear()
            self._graphs_stale = False
            with self.lock:
                snapshot = copy.deepcopy(self.learned)
            started = time.perf_counter()
            try:
                tree = graphs.render(graphs.tree_dot(snapshot), "svg")
                graph = graphs.render(graphs.graph_dot(snapshot), "svg")
            except Exception as error:  # dot failing must not end the session; the page says so
                self.error = f"drawing the tree and graph failed: {error}"
                self._notice("error", self.error, None)
                self._tried("drawings", drawn=False)
                continue
            self.counters["graph_seconds"] += time.perf_counter() - started
            self.counters["graph_draws"] += 1
            self.drawings["tree.svg"], self.drawings["graph.svg"] = tree, graph
            self._tried("drawings")
            self._broadcast("drawings", {"version": self.versions["drawings"]})

    def _draw_skeletons(self) -> None:
        from primctl.view.skeleton import SkeletonRenderer, jpeg_bytes  # OpenGL (OSMesa): on the drawing thread

        try:
            renderer = (robot_renderer(self.robot, LIVE_MERGE_DIGITS, width=self.size[0],
                                       height=self.size[1], supersample=1) if self.robot is not None
                        else SkeletonRenderer(self.body, *self.size))
        except Exception as error:
            self.error = f"the skeleton view is off: {error}"
            self._notice("error", self.error, None)
            return
        poser = RobotFramePoser(self.robot) if self.robot is not None else JointFramePoser(self.body)
        try:
            while self._running:
                if not self._frame_ready.wait(timeout=0.5):
                    continue
                self._frame_ready.clear()
                if not self._running:
                    return
                if self._frame is None or not (self._watched() or self._skeleton_wanted.is_set()):
                    continue
                self._skeleton_wanted.clear()
                started = time.perf_counter()
                came = self.counters["frames_in"]
                try:
                    m = primctl_msgs.joint_frame_t.decode(self._frame)
                except (ValueError, struct.error) as error:  # (another program's message, a cut one: said once)
                    self._not_drawn(came, f"the skeleton view dropped a pose message that does not decode ({error})")
                    continue
                base = (m.base_position, m.base_orientation) if m.base_valid else (None, None)
                try:
                    frames = poser.link_frames(m.names, m.positions, *base)
                except ValueError as error:  # (joints the body does not have: said once, not drawn)
                    self._not_drawn(came, f"the skeleton view cannot pose the joint frames: {error}")
                    continue
                markers = None
                if self.robot is not None:
                    self.robot_pose = link_pose_data(self.robot, frames, m.frame)
                else:
                    markers = self.drawn_markers()
                picture = renderer.render(frames, markers, caption=f"frame {m.frame}"
                                          + (f" on {self.robot.name}" if self.robot is not None else ""))
                self.drawings["skeleton.jpg"] = jpeg_bytes(picture)
                self.last_picture = picture  # /skeleton.png encodes it on request (a lossless snapshot)
                self.counters["draw_seconds"] += time.perf_counter() - started
                self.counters["frames_drawn"] += 1
                self._skeleton_drawn_at = came
                self._tried("skeleton")
                self._broadcast("skeleton", {"version": self.versions["skeleton"], "frame": m.frame,
                                             "robot": self.robot.name if self.robot is not None else None})
                pause = 1.0 / self.skeleton_fps - (time.perf_counter() - started)
                if pause > 0:
                    time.sleep(pause)
        finally:
            renderer.close()


def _event(event: str, data) -> bytes:
    """One server-sent event."""
    return f"event: {event}\ndata: {json.dumps(data)}\n\n".encode()


def _handler(view: LiveView):
    page = resources.files("primctl.view").joinpath("live.html").read_bytes()

    class Handler(BaseHTTPRequestHandler):
        def log_message(self, *args):  # the console belongs to the notices
            pass

        def send_error(self, code, message=None, explain=None):
            # (the status line is Latin-1: a message naming a joint or a file in another script, a robot's 左肘,
            # failed to encode and the request was dropped without an answer; its text is kept whole in the body)
            line = None if message is None else message.encode("latin-1", "backslashreplace").decode("latin-1")
            super().send_error(code, line, explain if explain is not None or message == line else message)

        def _send(self, body: bytes, content_type: str) -> None:
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def do_GET(self):
            path = self.path.split("?", 1)[0]
            if path in ("/", "/index.html"):
                return self._send(page, "text/html; charset=utf-8")
            if path == "/events":
                return self._events()
            if path in ("/robot.json", "/skeleton.png", "/skeleton.jpg"):
                view.fresh("skeleton")
            elif path in ("/tree.svg", "/graph.svg"):
                view.fresh("drawings")
            if path == "/robot.json":
                if view.robot_pose is None:
                    return self.send_error(HTTPStatus.NOT_FOUND, "no robot pose drawn yet (the engine is not on a "
                                                                 "robot, or no frame came yet)")
                return self._send(json.dumps(view.robot_pose).encode(), "application/json")
            if path == "/status.json":
                return self._send(json.dumps({**view.status_fields, **view.rates(), "error": view.error}).encode(),
                                  "application/json")
            name = path.lstrip("/")
            if name == "skeleton.png":
                if view.last_picture is None:
                    return self.send_error(HTTPStatus.NOT_FOUND, "no pose drawn yet")
                from primctl.view.skeleton import png_bytes  # OpenGL (OSMesa): where drawing happens only
                return self._send(png_bytes(view.last_picture), "image/png")
            if name.startswith("primitive/") and name.endswith(".gif"):
                return self._primitive(name[len("primitive/"):-len(".gif")])
            if name.startswith("primitive/") and name.endswith(".json"):  # the playback's progress
                try:
                    node = int(name[len("primitive/"):-len(".json")])
                except ValueError:
                    return self.send_error(HTTPStatus.BAD_REQUEST, "not a primitive number")
                return self._send(json.dumps(view.playback(node)).encode(), "application/json")
            if name in view.drawings:
                kind = "image/svg+xml" if name.endswith(".svg") else "image/jpeg"
                return self._send(view.drawings[name], kind)
            self.send_error(HTTPStatus.NOT_FOUND)

        def _primitive(self, number: str):
            try:
                gif = view.primitive_gif(int(number))
            except ValueError as error:  # not a number, or channels the body model does not have
                return self.send_error(HTTPStatus.BAD_REQUEST, str(error))
            if gif is None:
                return self.send_error(HTTPStatus.NOT_FOUND, f"no primitive {number} learned yet")
            return self._send(gif, "image/gif")

        def _events(self):
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            q = view._subscribe()
            try:
                while view._running:
                    try:
                        message = q.get(timeout=1.0)
                    except queue.Empty:
                        message = b": keep-alive\n\n"
                    self.wfile.write(message)
                    self.wfile.flush()
            except _DISCONNECTS:
                self.server.disconnects += 1
            finally:
                view._unsubscribe(q)

    return Handler


def listening_socket(port: int, host: str = "127.0.0.1"):
    """A listening TCP socket for the view (port taken: any free one)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError:
        sock.bind((host, 0))
    sock.listen(16)
    return sock


def open_in_browser(url: str) -> bool:
    """Opens the page when there is a display to show it on; never waits for the browser."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    threading.Thread(target=webbrowser.open, args=(url,), daemon=True).start()
    return True
