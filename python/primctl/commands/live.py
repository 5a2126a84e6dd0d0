"""`primctl start`: the live engine on LCM, fed a recording or listening to the lab, with its live view (the
session itself is primctl.live.controller's)."""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import subprocess
import sys
import time

from primctl import data
from primctl.commands.common import command_line, progress, refuse_overwriting_inputs, \
    refuse_unrecordable_names, stop_on_signals
from primctl.commands.errors import CommandError
from primctl.commands.inputs import amc_frame_rate, marker_options, option_inputs, \
    refuse_body_options_without_markers, refuse_unused_options, refuse_up_axis_without_captures, \
    refuse_virtual_markers_of_markers
from primctl.config import load_config
from primctl.kinematics.body import default_body
from primctl.kinematics.lab_frame import lab_to_model
from primctl.kinematics.robots import load_robot, missing_meshes_note
from primctl.live.controller import Console, SaveError, SessionFailed, run_session, session_report
from primctl.live.foxglove_bridge import FoxgloveServer
from primctl.live.netns import in_namespace
from primctl.mocap.errors import warn_input
from primctl.printable import shown
from primctl.sources import LogSource, MarkerOptions, Recording, open_source
from primctl.view.live import LiveView, listening_socket, open_in_browser
from primctl.view.poses import drawn_body

# The transports two processes can share both ways (the engine runs in a process of its own): memq stays inside
# one process, and a file:// log only plays back or records.
SHARED_BUS_SCHEMES = ("udpm", "mpudpm", "tcpq")
DEFAULT_VIEW_PORT = 8765


def _start_isolated(args) -> int:
    """primctl start --isolated: the same session inside a private network namespace (LCM's multicast stays on
    this machine), its live view served on this machine's 127.0.0.1 through a socket made before entering it."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        raise CommandError("--isolated makes a private network namespace: it needs root (run it with sudo) and "
                           "unshare (util-linux)")
    argv = [a for a in sys.argv[1:] if a != "--isolated"]
    command = in_namespace([sys.executable, "-m", "primctl.entry", *argv])
    sock = None
    if not args.no_view:
        sock = listening_socket(args.view_port)
        host, port = sock.getsockname()[:2]
        url = f"http://{host}:{port}/"
        command += ["--view-fd", str(sock.fileno())]
        open_in_browser(url)  # (the session tells the address once it serves it: not before refusing its input)
    # Ctrl-C or a kill ends the session inside the namespace cleanly (it saves what it learned), not this process
    # alone; one arriving while it is being started is passed on once it is (the handlers were put in place after
    # it started: a signal in between ended this process and left the session running).
    session, arrived = None, []

    def pass_on(number, _):
        if session is None:
            arrived.append(number)
        else:
            session.send_signal(number)
    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, pass_on)
        session = subprocess.Popen(command, pass_fds=(sock.fileno(),) if sock else (),
                                   env=dict(os.environ, **{ISOLATED_ENV: "1"}))
        for number in arrived:  # (while it was being started)
            session.send_signal(number)
        return session.wait()
    finally:
        if sock is not None:
            sock.close()


# Set for the session `start --isolated` runs inside its network namespace.
ISOLATED_ENV = "PRIMCTL_ISOLATED"


def _say_how_to_record(url) -> None:
    """Inside `start --isolated`'s network namespace, once the session has taken its input: names the namespace
    (nothing outside hears its bus, as it must not), so that a recorder entered into it records the session."""
    enter = f"nsenter --net=/proc/{os.getpid()}/ns/net"
    logger_url, record_url = (f" --lcm-url={shlex.quote(url)}", f" --url {shlex.quote(url)}") if url else ("", "")
    print(f"isolated: the session's bus is in the network namespace of process {os.getpid()}; record it: {enter} "
          f"lcm-logger FILE{logger_url} (or {enter} primctl record -o FILE.mcap{record_url})", flush=True)


def _refuse_options_of_other_sources(args, source: str) -> None:
    """Options for one kind of source only (a file replayed, the bus listened to), or for the live view only,
    given where they would be ignored without a word."""
    if args.joints_like and source != "lcm":
        raise CommandError(f"--joints-like {shown(args.joints_like)}: for --source lcm only (the layout of the joint "
                           f"frames to listen to); the joint frames of {shown(source)} are its own")
    if source == "lcm" and args.virtual_markers:
        raise CommandError("--virtual-markers: for a joint-angle file replayed as markers, not with --source lcm "
                           "(the markers come from the bus)")
    if source != "lcm":
        refuse_virtual_markers_of_markers(args, [source])
    if args.rate is not None and args.source is None:
        raise CommandError(f"--rate {args.rate:g}: the bundled recording replayed without --source is CMU's, at "
                           f"120 Hz; --rate says the rate of marker frames listened to (--source lcm) or of an AMC "
                           f"file given")
    if args.rate is not None and source != "lcm":  # (an AMC file does not say its rate: --rate says it)
        amc_frame_rate(args, [source], "--rate")
    if args.rate is not None and args.joints_like:
        amc_frame_rate(args, [args.joints_like], "--rate")
    if args.speed is not None and source == "lcm":
        raise CommandError(f"--speed {args.speed:g}: for a file replayed, not with --source lcm (the frames come "
                           f"as the bus brings them)")
    if args.no_view:  # (--linger would end with the session, --view-port serve nothing)
        named = [option for option, given in (("--linger", args.linger), ("--view-port", args.view_port is not None))
                 if given]
        if named:
            raise CommandError(f"{' and '.join(named)}: for the live view, not with --no-view")


def _listened_inputs(args, markers):
    """--source lcm: the body the markers listened to are fitted to, the recording whose joint-frame layout is
    listened to (--joints-like; then no body), and the markers' names on the bus (None for joint frames)."""
    refuse_body_options_without_markers(args, args.joints_like is None,
                                        "the joint frames listened to (--joints-like) are joint angles")
    if args.joints_like is not None:
        refuse_unused_options(args, ("--up-axis",), "for marker input; the joint frames listened to "
                              "(--joints-like) are joint angles")
    if not args.joints_like:  # a lab's markers: the label map names them as the stream does
        body = markers.body()
        return body, None, markers.stream_names(body)
    template = Recording(args.joints_like, MarkerOptions(), frame_rate=args.rate)
    if template.markers is not None:  # (a C3D capture: the session listened to markers, not joint frames)
        raise CommandError(f"--joints-like {shown(args.joints_like)}: a marker capture; the layout of joint "
                           f"frames is a joint-angle recording's (AMC, BVH); to listen to markers, leave "
                           f"--joints-like out")
    return None, template, None


def _replayed_recording(args, source: str, markers):
    """The file `start` replays, what is known of it said (the channel and sessions of a bus log, the markers of a
    capture); a damaged recording raises MocapFormatError."""
    refuse_up_axis_without_captures(args, [source])
    recording = open_source(source, markers, prefix=args.prefix, frame_rate=args.rate)
    refuse_body_options_without_markers(args, recording.markers is not None,
                                        f"{shown(source)} is replayed as joint angles"
                                        + ("" if isinstance(recording, LogSource) else
                                           " (replay it as markers with --virtual-markers)"))
    if isinstance(recording, LogSource) and recording.channel != args.prefix + recording.input:
        progress(f"note: {shown(source)}'s frames were recorded on {recording.channel}: replayed on "
                 f"{args.prefix}{recording.input}, this session's")
    if isinstance(recording, LogSource) and recording.other_sessions:
        others = recording.other_sessions
        warn_input(source, None, f"its {recording.channel} frames are of {len(others) + 1} sessions (streams "
                                 f"sent at once): those of the first, session {recording.session} "
                                 f"({recording.frames} frames), are replayed, not those of "
                                 + ", ".join(f"session {other} ({frames})" for other, frames in others[:3])
                                 + (f" and {len(others) - 3} more sessions" if len(others) > 3 else ""))
    for line in recording.marker_lines() if isinstance(recording, Recording) else ():  # (not a bus log)
        progress(line)
    return recording


def cmd_start(args) -> int:
    source = args.source or str(data.recording("86_01"))
    _refuse_options_of_other_sources(args, source)
    if args.view_port is None:
        args.view_port = DEFAULT_VIEW_PORT
    speed = 1.0 if args.speed is None else args.speed
    rate = 120.0 if args.rate is None else args.rate
    refuse_overwriting_inputs(option_inputs(args, [("--source", source if source != "lcm" else None)]),
                              [("--kb", args.kb)])
    if args.isolated:
        if args.foxglove is not None:  # (its server would listen inside the namespace, out of Foxglove's reach)
            raise CommandError("--foxglove: its server would listen inside --isolated's private network namespace, "
                               "out of Foxglove's reach on this machine (the live view is handed out, Foxglove's "
                               "server is not); leave one of them out")
        return _start_isolated(args)
    config = load_config(args.config)
    robot = load_robot(args.robot) if args.robot else None
    markers = marker_options(args)
    stop = stop_on_signals()
    if source == "lcm":
        recording = None
        body, template, streamed = _listened_inputs(args, markers)
    else:
        recording, template, streamed = _replayed_recording(args, source, markers), None, None
        body = recording.body
    scheme = args.url.partition("://")[0] if args.url else "udpm"
    if scheme not in SHARED_BUS_SCHEMES:  # (after the source is read: what is wrong with it is said first)
        raise CommandError(f"start runs the engine as a process of its own, so it needs a bus both share "
                           f"({', '.join(SHARED_BUS_SCHEMES)}), not {scheme}://")
    if args.kb and source != "lcm":
        refuse_unrecordable_names([source])
    command = command_line("start")
    console = Console(quiet=args.quiet)
    # What the view and Foxglove pose the joint frames on: a BVH file's own skeleton, else the session's body.
    posed = (drawn_body(recording) if isinstance(recording, Recording) else None) or body or default_body()
    # A lab's markers in its own axes: the view and Foxglove turn them as the engine does (markers.lab_to_model).
    turned = lab_to_model(args.up_axis) if source == "lcm" and args.up_axis != "auto" else None
    view = None
    if not args.no_view:
        view = LiveView(posed, port=args.view_port, listening_fd=args.view_fd, robot=robot, lab_to_model=turned)
        opened = args.view_fd is None and open_in_browser(view.url)  # (a socket handed over: its maker opened it)
        print(f"live view: {view.url}" + (" (opened in the browser)" if opened else ""), flush=True)
    if os.environ.get(ISOLATED_ENV) == "1":
        _say_how_to_record(args.url)
    server = None
    if args.foxglove is not None:
        sys.setswitchinterval(0.0005)  # (the controller's LCM thread and the converter's share the GIL: cmd_record)
        server = FoxgloveServer(args.url, posed, args.foxglove, args.prefix, robot=robot, lab_to_model=turned)
        print(f"foxglove: {server.url} (127.0.0.1 only)", flush=True)
        if server.bridge.missing_meshes:
            progress(missing_meshes_note(robot, server.bridge.missing_meshes))
    try:
        summary = run_session(args.url, config, recording=recording, body=body, speed=speed,
                              prefix=args.prefix, console=console, stop=stop, rate=rate,
                              kb_path=args.kb, command=command, template=template, view=view,
                              realtime_priority=args.realtime_priority, robot=robot,
                              up_axis=args.up_axis if source == "lcm" else "auto",
                              marker_names=streamed)
        if view is not None and args.linger:
            print(f"live view: still at {view.url} (click a node to play its primitive back); Ctrl-C to stop",
                  flush=True)
            while not stop():
                time.sleep(0.2)
    finally:
        if server is not None:
            server.close()
        if view is not None:
            rates, view_error = view.rates(), view.error
            view.close()
    if view is not None:
        print(f"live view: drew {rates['frames_drawn']} of {rates['frames_in']} poses ({rates['skeleton_ms']:.1f} ms "
              f"each), the tree and graph {rates['graph_draws']} times ({rates['graph_ms']:.0f} ms each), while a "
              f"page was open or asked"
              + (f"; {rates['disconnects']} requests of pages closed early" if rates.get("disconnects") else "")
              + (f"; {view_error}" if view_error else ""))
    print(session_report(summary, args.kb))
    if summary.failure is not None:  # exit status 5 when saving failed, 6 when the engine or the bus did
        held = (f"; {args.kb} holds {summary.saved_segments} of the session's {summary.segments} segments and the "
                f"engine's state up to message {summary.saved_state} of {summary.published_state}" if args.kb else "")
        raise (SaveError if summary.save_failed else SessionFailed)(summary.failure + held)
    return 0 if summary.engine_exit == 0 else 1
