"""The primctl command line."""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import threading
import time

import numpy as np

from primctl import __version__
from primctl.printable import shown


# Exit statuses (the --help epilog and the README list them): one per kind of failure.
EXIT_OK = 0
EXIT_NOTHING = 1           # the command ran but found nothing (sequence: no path; start: the engine failed)
EXIT_USAGE = 2             # bad arguments or options (argparse's own errors too)
EXIT_INPUT = 3             # an input file is malformed: recording, skeleton, labels, report, marker set, log
EXIT_SETTINGS = 4          # a settings (TOML) file or value is wrong
EXIT_KNOWLEDGE_BASE = 5    # the knowledge base cannot be used or written
EXIT_ENGINE = 6            # the C++ core refused its input, or the live engine failed
EXIT_FILE = 7              # the operating system refused a file: missing, unreadable, read-only, disk full
EXIT_INTERNAL = 70         # a bug: the traceback is in the log file the message names
EXIT_INTERRUPTED = 130     # Ctrl-C
EXIT_BROKEN_PIPE = 141     # the output's reader left (as a shell reports SIGPIPE: `primctl kb info KB | head`)

EXIT_CODES_TEXT = """exit status:
  0 done   1 nothing found (sequence) or the engine ended badly (start)   2 bad arguments
  3 malformed or missing input file (a missing settings file: 4)   4 bad settings   5 knowledge base
  (start: saving failed)   6 engine (core or live; start: the engine or the bus failed)   7 file system
  (an output or folder unreadable, read-only, disk full)   70 internal error (traceback in
  $XDG_STATE_HOME/primctl/, default ~/.local/state/primctl/)   130 interrupted (Ctrl-C; start ends its
  session cleanly on Ctrl-C and exits 0)   141 the output's reader left (`| head`)"""


class CommandError(Exception):
    """A user-facing failure of the command's arguments: printed as 'primctl: <message>', exit status 2."""


class Interrupted(Exception):
    """Ctrl-C ended a command; the message says what was saved. Exit status 130."""


class LiveError(Exception):
    """The LCM bus cannot be used (a URL LCM refuses, a server that does not answer). Exit status 6."""


# The transports LCM (1.5) knows, as URL schemes.
LCM_SCHEMES = ("udpm", "mpudpm", "tcpq", "memq", "file")


def lcm_url(text: str) -> str:
    """argparse type of --url: empty (LCM's default) or '<scheme>://...' with a scheme LCM knows and, where the
    URL has one, a port in 1..65535. Refused before anything starts."""
    if text == "":
        return text
    scheme, sep, rest = text.partition("://")
    if not sep or not scheme:
        raise argparse.ArgumentTypeError(f"{shown(text)!s} is not an LCM URL (like udpm://239.255.76.67:7667?ttl=0, "
                                         f"tcpq://host:port, memq://, file:///path.log?mode=r)")
    if scheme not in LCM_SCHEMES:
        raise argparse.ArgumentTypeError(f"LCM knows no transport '{shown(scheme)}' (known: {', '.join(LCM_SCHEMES)})")
    address = rest.split("?", 1)[0]
    if scheme in ("udpm", "mpudpm", "tcpq") and ":" in address:
        port = address.rsplit(":", 1)[1]
        if not (port.isascii() and port.isdigit() and 1 <= int(port) <= 65535):
            raise argparse.ArgumentTypeError(f"{shown(text)}: the port must be a number in 1..65535, got "
                                             f"'{shown(port)}'")
    if scheme == "file" and not address:
        raise argparse.ArgumentTypeError(f"{shown(text)}: a file:// URL needs the log's path")
    return text


def _integer_in(low: int, high: int, what: str = "a whole number", name: str = "", note: str = ""):
    """argparse type: a whole number in [low, high] ("'x' is not <what>", "<name>N is out of range [..]<note>")."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{shown(text)}' is not {what}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{name}{value} is out of range [{low}, {high}]{note}")
        return value
    return parse


def replay_speed(text: str) -> float:
    """argparse type of --speed: 0 (as fast as the bus takes them) or a factor of real time in [0.001, 1000]."""
    value = _number_in(0.0, 1000.0)(text)
    if 0 < value < 0.001:
        raise argparse.ArgumentTypeError(f"{shown(text)} is too slow: 0 (as fast as possible) or [0.001, 1000]")
    return value


def frame_rate(text: str) -> float:
    """argparse type of a stream's frame rate in Hz, the range of input.processing_rate."""
    from primctl.config import STREAM_RATES

    return _number_in(STREAM_RATES.low, STREAM_RATES.high)(text)


# LCM refuses channel names over 63 bytes ("channel name too long"); the longest name a prefix is put before is
# TRANSITION (10 characters).
MAX_PREFIX = 63 - len("TRANSITION")


def channel_prefix(text: str) -> str:
    """argparse type of --prefix: letters, digits and _ . - / only, at most MAX_PREFIX characters."""
    if not text or len(text) > MAX_PREFIX or not all(c.isascii() and (c.isalnum() or c in "_.-/") for c in text):
        raise argparse.ArgumentTypeError(f"'{shown(text)}' is not a channel prefix: 1 to {MAX_PREFIX} letters, "
                                         f"digits or _ . - /")
    return text


# argparse type of --view-port: 0 (any free port) to 65535.
port_number = _integer_in(0, 65535, what="a port number", name="port ", note=" (0: any free port)")


def _number_in(low: float, high: float):
    """argparse type: a finite number in [low, high]."""
    import math

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{shown(text)}' is not a number") from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(f"{shown(text)} is out of range [{low:g}, {high:g}]")
        return value
    return parse


def _lcm_bus(url: str):
    import lcm

    try:
        return lcm.LCM(url)
    except RuntimeError as error:
        raise LiveError(f"LCM cannot use {shown(url) or 'its default URL'} ({error}; LCM says why above)") from None


_handler_before_interrupt = None  # SIGINT's handler while a Ctrl-C is being reported (None: not ignoring)


def _ignore_further_interrupts() -> None:
    """A second Ctrl-C while the first is being reported would end in a traceback (it lands in whatever the
    report runs): the user has said it, once is enough. main() restores the handler when it returns."""
    global _handler_before_interrupt
    import signal

    if _handler_before_interrupt is None:
        _handler_before_interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)


def _restore_interrupts() -> None:
    global _handler_before_interrupt
    import signal

    if _handler_before_interrupt is not None:
        signal.signal(signal.SIGINT, _handler_before_interrupt)
        _handler_before_interrupt = None


def _saved_note(kb_path) -> str:
    """What an interrupted learning run left in its knowledge base (read without touching it)."""
    if not kb_path:
        return "nothing was saved (no --kb)"
    import sqlite3

    try:
        db = sqlite3.connect(f"file:{os.path.abspath(kb_path)}?mode=ro", uri=True, timeout=5)
        try:
            count = db.execute("SELECT COUNT(*) FROM segments").fetchone()[0]
        finally:
            db.close()
    except sqlite3.Error:
        return f"{shown(kb_path)} is as it was before (nothing learned was saved yet)"
    return (f"{shown(kb_path)} keeps what was learned up to the last finished segment ({count} segments in all); "
            f"the segment in progress was not saved, and no report was written")


def _refuse_overwriting_inputs(inputs, outputs) -> None:
    """Before any work: an output that is one of the inputs (or another output), named in any way (links, `..`,
    not made yet), is refused; writing it would destroy that file. inputs, outputs: (option, path) pairs."""
    from primctl.outputs import overlapping

    clash = overlapping(inputs, outputs)
    if clash is not None:
        label, output, other_label, other, kind = clash
        same = "" if output == other else f" ({other})"
        raise CommandError(f"{output} is both the output {label} and the {kind} {other_label}{same}; choose "
                           f"another file for {label}")


def _progress(message: str) -> None:
    print(shown(message), file=sys.stderr, flush=True)  # it quotes file names and names read from files


def _segment_files(paths, config, asf=None):
    from primctl.mocap import read_motion
    from primctl.pipeline.segmentation import segment_motion

    results = []
    for index, path in enumerate(paths, start=1):
        started = time.perf_counter()
        motion = read_motion(path, skeleton=asf)
        result = segment_motion(motion, config)
        elapsed = time.perf_counter() - started
        _progress(f"[{index}/{len(paths)}] {motion.name}: {len(motion)} frames -> {len(result.segments())} segments "
                  f"in {elapsed:.2f} s ({len(motion) / max(elapsed, 1e-9):,.0f} frames/s, "
                  f"sigma {result.kernel_width:.3f})")
        results.append(result)
    return results


def cmd_segment(args) -> int:
    from primctl.config import load_config
    from primctl.kb.reports import segmentation_report, write_report

    _refuse_overwriting_inputs([("recording", f) for f in args.files] + [("--config", args.config), ("--asf", args.asf)],
                               [("--report", args.report)])
    config = load_config(args.config)
    results = _segment_files(args.files, config, asf=args.asf)
    report = segmentation_report(results, [os.fspath(p) for p in args.files])
    write_report(report, args.report)
    _progress(f"wrote {args.report} ({len(report['segments'])} segments)")
    return 0


def _command_line(name: str) -> str:
    """This command line as the knowledge base records it: escaped (an argument that is not UTF-8, such as a
    file name in another encoding, cannot be stored as text)."""
    return shown(f"primctl {name} " + " ".join(shlex.quote(a) for a in sys.argv[2:]))


def _refuse_unrecordable_names(paths) -> None:
    for path in paths:
        if shown(path) != path:
            raise CommandError(f"{shown(path)}: a file learned into a knowledge base is recorded by its name, "
                               f"which must be printable UTF-8 text; rename the file")


def cmd_learn(args) -> int:
    from primctl.config import load_config
    from primctl.pipeline.runs import learn_files
    from primctl.kb.reports import learning_report
    from primctl.kb.reports import write_report

    _refuse_overwriting_inputs([("recording", f) for f in args.files] + [
        ("--config", args.config), ("--asf", args.asf), ("--model", args.model), ("--marker-set", args.marker_set),
        ("--label-map", args.label_map)], [("--report", args.report), ("--kb", args.kb)])
    config = load_config(args.config)
    command = _command_line("learn")
    markers = _marker_options(args, label_map=args.label_map)
    started = time.perf_counter()
    if args.kb:
        _refuse_unrecordable_names(args.files)
    try:
        run, segments, kb = learn_files(args.files, config, kb_path=args.kb, command=command, asf=args.asf,
                                        markers=markers)
    except KeyboardInterrupt:
        _ignore_further_interrupts()
        raise Interrupted(f"interrupted: {_saved_note(args.kb)}") from None
    elapsed = time.perf_counter() - started
    report = learning_report(run, segments)
    if args.report:
        write_report(report, args.report)
    frames = sum(s.end - s.start for s in segments)
    primitives = sum(1 for n in report["nodes"] if n["primitive"])
    _progress(f"learned {len(segments)} segments ({frames} frames in {elapsed:.1f} s, {frames / max(elapsed, 1e-9):,.0f} "
              f"frames/s): {len(report['nodes']) - 1} groups, {primitives} primitives, {len(report['edges'])} "
              f"transitions" + (f"; saved in {args.kb}" if kb else "") + (f"; report {args.report}" if args.report else ""))
    for source, rms in run.ik_rms.items():
        _progress(f"IK on {os.path.basename(source)}: marker RMS median {1e3 * float(np.median(rms)):.2f} mm, "
                  f"95th percentile {1e3 * float(np.percentile(rms, 95)):.2f} mm")
    if kb is not None:
        kb.close()
    return 0


def _print_segment_table(predicted, truths, config, baselines, penalty, frame_rate):
    from primctl.evaluation.evaluate import evaluate_segmentations

    table = evaluate_segmentations(predicted, truths, config, frame_rate, baselines=baselines,
                                   kernel_cpd_penalty=penalty)
    print(f"boundary recall / precision (ground-truth windows widened by 0.5 s; {frame_rate:g} fps)")
    print(table.format(), flush=True)
    return table


def _collect(reports, truths):
    from primctl.evaluation.labels import recording_name
    from primctl.kb.reports import read_report_segments
    from primctl.evaluation.evaluate import resolve_source

    by_recording, sources, node_ids = {}, {}, set()
    for report_path in reports:
        segments, whole = read_report_segments(report_path)
        node_ids |= {n["id"] for n in whole.get("nodes", []) if isinstance(n, dict) and "id" in n}
        for source, spans in segments.items():
            name = recording_name(source)
            if name not in truths:
                _progress(f"note: no labels for {source} (labels know {', '.join(sorted(truths))}); skipped")
                continue
            by_recording[name] = spans
            sources[name] = resolve_source(source, report_path)
    if not by_recording:
        raise CommandError("no recording of the reports has labels")
    return by_recording, sources, node_ids


def cmd_eval(args) -> int:
    from primctl.config import load_config
    from primctl.evaluation.evaluate import evaluate_learning, load_truths

    reports = list(args.reports)
    segments_only = reports and reports[0] == "segments"
    if segments_only:
        reports = reports[1:]
    if not reports:
        raise CommandError("eval needs at least one report")
    truths = load_truths(args.labels)
    by_recording, sources, node_ids = _collect(reports, truths)
    if segments_only:
        predicted = {name: (sources[name], [s["start"] for s in spans[1:]]) for name, spans in by_recording.items()}
        _print_segment_table(predicted, truths, load_config(args.config), not args.no_baselines,
                             args.kernel_cpd_penalty, args.frame_rate)
        return 0
    has_nodes = all("node" in s for spans in by_recording.values() for s in spans)
    if not has_nodes:
        raise CommandError("the reports have no nodes (written by primctl segment?): use 'primctl eval segments'")
    evaluation = evaluate_learning(by_recording, truths, args.frame_rate, node_count=max(1, len(node_ids)))
    print(f"learned primitives against labels (frames labelled by the tree node of their segment; {len(node_ids)} "
          f"nodes; baseline: fixed {2:g} s segments, random nodes)")
    print(evaluation.format(), flush=True)
    return 0


def cmd_kb(args) -> int:
    from primctl.kb.view import describe, report_of
    from primctl.kb.reports import write_report

    if args.action == "info":
        print(describe(args.kb))
        return 0
    if args.output is None:
        raise CommandError("kb report needs -o FILE.json")
    _refuse_overwriting_inputs([("knowledge base", args.kb)], [("-o", args.output)])
    report = report_of(args.kb)
    write_report(report, args.output)
    _progress(f"wrote {args.output}: {len(report['segments'])} segments of every session, {len(report['nodes'])} nodes")
    return 0


def cmd_generate(args) -> int:
    from primctl.kb.generation import generate_primitive, write_motion_csv

    _refuse_overwriting_inputs([("--kb", args.kb)], [("-o", args.output)])
    motion = generate_primitive(args.kb, args.primitive, smoothing=args.smoothing)
    write_motion_csv(motion, args.output)
    _progress(f"wrote {args.output}: primitive {args.primitive}, {len(motion.frames)} frames "
              f"({len(motion.frames) / motion.rate:.2f} s at {motion.rate:g} Hz), {len(motion.channels)} joints channels")
    return 0


def cmd_sequence(args) -> int:
    from primctl.kb.generation import format_sequence, primitive_sequence

    if args.to is None and args.sample is None:
        raise CommandError("sequence needs --to B (most likely path) or --sample K (random walk of K steps)")
    path = primitive_sequence(args.kb, args.from_, to=args.to, sample=args.sample, seed=args.seed)
    print(format_sequence(args.kb, path))
    return 0 if path else 1


def _stop_on_signals():
    """A function telling whether SIGINT or SIGTERM arrived since the call: long-running commands stop cleanly."""
    import signal

    stopping = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stopping.set())
    return stopping.is_set


def _start_isolated(args) -> int:
    """primctl start --isolated: the same session inside a private network namespace (LCM's multicast stays on
    this machine), its live view served on this machine's 127.0.0.1 through a socket made before entering it."""
    import shutil
    import subprocess

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        raise CommandError("--isolated makes a private network namespace: it needs root (run it with sudo) and "
                           "unshare (util-linux)")
    argv = [a for a in sys.argv[1:] if a != "--isolated"]
    from primctl.live.netns import in_namespace
    command = in_namespace([sys.executable, "-m", "primctl.cli", *argv])
    sock = None
    if not args.no_view:
        from primctl.view.live import listening_socket, open_in_browser
        sock = listening_socket(args.view_port)
        host, port = sock.getsockname()[:2]
        url = f"http://{host}:{port}/"
        command += ["--view-fd", str(sock.fileno())]
        opened = open_in_browser(url)
        print(f"live view: {url}" + (" (opened in the browser)" if opened else ""), flush=True)
    import signal

    try:
        session = subprocess.Popen(command, pass_fds=(sock.fileno(),) if sock else ())
        # Ctrl-C or a kill ends the session inside the namespace cleanly (it saves what it learned), not this
        # process alone.
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda number, _: session.send_signal(number))
        return session.wait()
    finally:
        if sock is not None:
            sock.close()


# The transports two processes can share both ways (the engine runs in a process of its own): memq stays inside
# one process, and a file:// log only plays back or records.
SHARED_BUS_SCHEMES = ("udpm", "mpudpm", "tcpq")


def cmd_start(args) -> int:
    _refuse_overwriting_inputs([("--source", args.source if args.source != "lcm" else None),
                                ("--config", args.config), ("--model", args.model), ("--marker-set", args.marker_set),
                                ("--joints-like", args.joints_like)], [("--kb", args.kb)])
    if args.isolated:
        return _start_isolated(args)
    from primctl import data
    from primctl.config import load_config
    from primctl.sources import MarkerOptions, Recording
    from primctl.live.controller import Console, SaveError, SessionFailed, run_session, session_report

    config = load_config(args.config)
    markers = _marker_options(args)
    stop = _stop_on_signals()
    from primctl.sources import LogSource

    source = args.source or str(data.recording("86_01"))
    is_log = source.lower().endswith((".mcap", ".lcmlog"))
    body = markers.body() if (source == "lcm" or markers.virtual or source.lower().endswith(".c3d") or is_log) else None
    template = None
    if source == "lcm":
        recording = None
        if args.joints_like:
            template = Recording(args.joints_like, MarkerOptions())
            body = None
    elif is_log:
        recording = LogSource(source, body=body)  # a damaged recording: MocapFormatError naming it
    else:
        recording = Recording(source, markers, body=body)
    scheme = args.url.partition("://")[0] if args.url else "udpm"
    if scheme not in SHARED_BUS_SCHEMES:  # (after the source is read: what is wrong with it is said first)
        raise CommandError(f"start runs the engine as a process of its own, so it needs a bus both share "
                           f"({', '.join(SHARED_BUS_SCHEMES)}), not {scheme}://")
    if args.kb and source != "lcm":
        _refuse_unrecordable_names([source])
    command = _command_line("start")
    console = Console(quiet=args.quiet)
    view = None
    if not args.no_view:
        from primctl.kinematics.body import default_body
        from primctl.view.live import LiveView, open_in_browser
        view = LiveView(body or default_body(), port=args.view_port, listening_fd=args.view_fd)
        if args.view_fd is None:  # with a socket handed over, the command that made it told the address
            opened = open_in_browser(view.url)
            print(f"live view: {view.url}" + (" (opened in the browser)" if opened else ""), flush=True)
    try:
        summary = run_session(args.url, config, recording=recording, body=body, speed=args.speed,
                              prefix=args.prefix, console=console, stop=stop, rate=args.rate,
                              kb_path=args.kb, command=command, template=template, view=view,
                              realtime_priority=args.realtime_priority)
        if view is not None and args.linger:
            print(f"live view: still at {view.url} (click a node to play its primitive back); Ctrl-C to stop",
                  flush=True)
            while not stop():
                time.sleep(0.2)
    finally:
        if view is not None:
            rates = view.rates()
            view.close()
    if view is not None:
        print(f"live view: drew {rates['frames_drawn']} of {rates['frames_in']} poses ({rates['skeleton_ms']:.1f} ms "
              f"each), the tree and graph {rates['graph_draws']} times ({rates['graph_ms']:.0f} ms each)"
              + (f"; {rates['disconnects']} requests of pages closed early" if rates.get("disconnects") else ""))
    print(session_report(summary, args.kb))
    if summary.failure is not None:  # exit status 5 when saving failed, 6 when the engine or the bus did
        held = (f"; {args.kb} holds {summary.saved_segments} of the session's {summary.segments} segments and the "
                f"engine's state up to message {summary.saved_state} of {summary.published_state}" if args.kb else "")
        raise (SaveError if summary.save_failed else SessionFailed)(summary.failure + held)
    return 0 if summary.engine_exit == 0 else 1


def cmd_replay(args) -> int:
    from primctl.config import load_config
    from primctl.sources import Recording
    from primctl.live.replay import replay, replay_log

    bus = _lcm_bus(args.url)
    started = time.perf_counter()
    if args.file.lower().endswith((".mcap", ".lcmlog", ".log")) or ".lcmlog" in args.file.lower():
        sent = replay_log(bus, args.file, args.speed)
        if sent == 0:  # an LCM log reader skips what it cannot read: a file of junk replays nothing
            from primctl.mocap import MocapFormatError
            raise MocapFormatError(args.file, None, "no LCM message in it (not a bus recording?); nothing published")
    else:
        config = load_config(args.config)
        markers = _marker_options(args)
        body = markers.body() if (markers.virtual or args.file.lower().endswith(".c3d")) else None
        sent = replay(bus, Recording(args.file, markers, body=body), args.prefix, args.speed,
                      angle_scale=config.input.angle_scale)
    _progress(f"published {sent} messages in {time.perf_counter() - started:.1f} s on {args.url or 'the default LCM URL'}")
    return 0


def cmd_record(args) -> int:
    from primctl.live.recorder import McapRecorder

    from primctl.outputs import atomic_output

    bus = _lcm_bus(args.url)
    stop = _stop_on_signals()
    # The recording is written under a temporary name beside args.output and takes its name when it ends: by
    # --duration, Ctrl-C or a kill (the normal ends, so what was recorded is kept), or by an error, after which
    # what was recorded until then is kept too (it is the user's data) unless nothing was; a kill -9 leaves the
    # hidden temporary file.
    failure = None
    with atomic_output(args.output, None) as temporary:
        recorder = McapRecorder(bus, temporary)
        _progress(f"recording every channel of {args.url or 'the default LCM URL'} to {args.output}; Ctrl-C to stop")
        started = time.monotonic()
        try:
            while not stop() and (args.duration is None or time.monotonic() - started < args.duration):
                bus.handle_timeout(100)
        except Exception as error:
            if not stop():  # (Ctrl-C interrupts LCM's wait, which then fails: that is the normal end)
                failure = error
        recorder.close()
        if failure is not None and recorder.count == 0:
            raise failure
    if failure is not None:
        _progress(f"kept {args.output}: the {recorder.count} messages recorded before the error")
        raise failure
    _progress(f"wrote {args.output}: {recorder.count} messages on {len(recorder.raw_channels)} channels")
    return 0


def cmd_spy(args) -> int:
    from primctl.live.engine_config import lcm_types_jar

    jar = lcm_types_jar()
    environment = dict(os.environ)
    environment["CLASSPATH"] = jar + (os.pathsep + environment["CLASSPATH"] if environment.get("CLASSPATH") else "")
    spy = os.path.join(os.path.dirname(sys.executable), "lcm-spy")
    command = [spy] + (["--lcm-url", args.url] if args.url else [])
    _progress(f"lcm-spy with {jar} on its classpath")
    return subprocess_call(command, environment)


def subprocess_call(command, environment) -> int:
    import subprocess

    return subprocess.call(command, env=environment)


def cmd_model(args) -> int:
    from primctl.kinematics.asf_urdf import REDUCED_EXCLUDED_BONES, count_dofs, skeleton_to_urdf
    from primctl.kinematics.markerset import default_marker_set, write_marker_set
    from primctl.mocap import read_asf

    from primctl.outputs import atomic_output

    if args.action != "from-asf":
        raise CommandError(f"unknown model action '{args.action}' (known: from-asf)")
    _refuse_overwriting_inputs([("skeleton", args.skeleton)], [("-o", args.output), ("--markers", args.markers)])
    skeleton = read_asf(args.skeleton)
    excluded = () if args.full else REDUCED_EXCLUDED_BONES
    urdf = skeleton_to_urdf(skeleton, excluded, name=args.name)  # whole before anything is written
    markers = default_marker_set(skeleton) if args.markers else None
    with atomic_output(args.output) as handle:
        handle.write(urdf)
    dofs = count_dofs(skeleton, excluded)
    _progress(f"wrote {args.output}: {len(skeleton.bones)} bones, {dofs} joints + a 6-DoF floating base = {dofs + 6} DoF"
              + ("" if args.full else f" (fixed: {', '.join(excluded)}; --full keeps them)"))
    if args.markers:
        write_marker_set(markers, args.markers,
                         f"34 markers for {os.path.basename(args.output)}, placed like a standard full-body set.\n"
                         "Offsets in link frames, metres.")
        _progress(f"wrote {args.markers}: 34 markers")
    return 0


def cmd_show(args) -> int:
    from primctl.view import show

    pose_file = args.target.rpartition("@")[0] or args.target if args.what == "pose" and args.target else None
    _refuse_overwriting_inputs([("--kb", args.kb), ("--model", args.model), ("--marker-set", args.marker_set),
                                ("recording", pose_file)], [("-o", args.output)])
    body = None
    if args.model:
        from primctl.kinematics.body import load_body
        body = load_body(args.model, args.marker_set)
    try:
        if args.what in ("tree", "graph", "primitive") and not args.kb:
            raise CommandError(f"show {args.what} needs --kb kb.sqlite")
        if args.what == "tree":
            _progress(f"wrote {show.show_tree(args.kb, args.output)}")
        elif args.what == "graph":
            _progress(f"wrote {show.show_graph(args.kb, args.output)}")
        elif args.what == "primitive":
            if args.target is None:
                raise CommandError("show primitive needs the primitive's number: primctl show primitive N --kb ...")
            try:
                number = int(args.target)
            except ValueError:
                raise CommandError(f"show primitive: {args.target!r} is not a primitive number") from None
            path, figures = show.show_primitive(args.kb, number, args.output, body)
            _progress(f"wrote {path}: {figures['frames']} frames ({figures['seconds']:.2f} s of motion), rendered at "
                      f"{figures['render_fps']:.0f} frames/s")
        else:
            if args.target is None:
                raise CommandError("show pose needs FILE@FRAME, e.g. primctl show pose 86_01.amc@120 -o pose.png")
            _progress(f"wrote {show.show_pose(args.target, args.output, body)}")
    except ValueError as error:  # bad numbers and formats asked for; known errors keep their own exit status
        if _error_kind(error) is not None:
            raise
        raise CommandError(str(error)) from None
    return 0


def cmd_demo(args) -> int:
    """Learns the bundled CMU recordings and evaluates what was learned: the README's main job."""
    from primctl import data
    from primctl.config import load_config
    from primctl.evaluation.evaluate import evaluate_learning, load_truths
    from primctl.pipeline.runs import learn_files
    from primctl.kb.reports import learning_report
    from primctl.evaluation.labels import recording_name
    from primctl.kb.reports import write_report

    kb_path = os.path.join(args.output, "kb.sqlite")
    _refuse_overwriting_inputs([("--config", args.config)],
                               [("knowledge base", kb_path), ("report", os.path.join(args.output, "report.json"))])
    config = load_config(args.config)
    paths = [str(data.recording(name)) for name in data.DEMO_RECORDINGS]
    os.makedirs(args.output, exist_ok=True)
    _progress(f"primctl {__version__}: learning {len(paths)} bundled CMU recordings into {kb_path}")
    # Without --keep the old knowledge base is emptied once its lock is held (not under another writer's feet).
    try:
        run, segments, kb = learn_files(paths, config, kb_path=kb_path, command="primctl demo", fresh=not args.keep)
    except KeyboardInterrupt:
        _ignore_further_interrupts()
        raise Interrupted(f"interrupted: {_saved_note(kb_path)}") from None
    kb.close()
    report = learning_report(run, segments)
    report_path = os.path.join(args.output, "report.json")
    write_report(report, report_path)
    truths = load_truths(data.label_files())
    by_recording = {}
    for s in report["segments"]:
        by_recording.setdefault(recording_name(s["source"]), []).append(s)
    evaluation = evaluate_learning(by_recording, truths, 120.0, node_count=len(report["nodes"]))
    primitives = sum(1 for n in report["nodes"] if n["primitive"])
    print(f"learned {len(segments)} segments into {len(report['nodes']) - 1} groups ({primitives} primitives) and "
          f"{len(report['edges'])} transitions; report {report_path}, knowledge base {kb_path}")
    print(evaluation.format(), flush=True)
    print(f"next: primctl kb info {kb_path}; primctl show tree --kb {kb_path} -o out/tree.svg; "
          f"primctl show primitive 1 --kb {kb_path} -o out/p1.gif")
    return 0


def _add_marker_options(parser, virtual_help: str) -> None:
    """The options of marker input (learn, start, replay): the body model and virtual markers."""
    parser.add_argument("--virtual-markers", action="store_true", help=virtual_help)
    parser.add_argument("--noise-mm", type=float, default=0.0, help="virtual markers: Gaussian noise (mm)")
    parser.add_argument("--dropout", type=float, default=0.0, help="virtual markers: share of occluded markers")
    parser.add_argument("--seed", type=int, default=0, help="virtual markers: random seed")
    parser.add_argument("--model", help="URDF body model for markers (default: shipped CMU subject 86)")
    parser.add_argument("--marker-set", help="marker set (TOML) of the model")


def _marker_options(args, label_map=None):
    from primctl.sources import MarkerOptions

    return MarkerOptions(model=args.model, marker_set=args.marker_set, virtual=args.virtual_markers,
                         noise_mm=args.noise_mm, dropout=args.dropout, seed=args.seed, label_map=label_map)


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line, like every other failure (exit status 2)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{shown(self.prog)}: {shown(message)} (see {shown(self.prog)} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from primctl.kb.generation import SMOOTHING_RANGE

    parser = _Parser(prog="primctl", description="Online acquisition of motion primitives.",
                                     epilog=EXIT_CODES_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"primctl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    segment = sub.add_parser("segment", help="segment recordings with the streaming segmenter")
    segment.add_argument("files", nargs="+", help="AMC files (.amc or .amc.gz)")
    segment.add_argument("--config", help="TOML configuration ([input], [segmentation])")
    segment.add_argument("--asf", help="ASF skeleton (default: one found beside each AMC, if any)")
    segment.add_argument("--report", required=True, help="JSON report to write")
    segment.set_defaults(handler=cmd_segment)

    learn = sub.add_parser("learn", help="segment recordings and learn primitives, their tree and graph")
    learn.add_argument("files", nargs="+", help="recordings, learned in this order: AMC (.amc, .amc.gz) or BVH joint "
                                                "angles, C3D markers (through IK)")
    learn.add_argument("--kb", help="knowledge base (SQLite) to resume from and save to")
    learn.add_argument("--config", help="TOML configuration ([input], [segmentation], [tree], [learner])")
    learn.add_argument("--asf", help="ASF skeleton (default: one found beside each AMC, if any)")
    learn.add_argument("--report", help="JSON report to write")
    _add_marker_options(learn, "turn joint-angle files into markers of the body model first and learn through IK")
    learn.add_argument("--label-map", help="TOML [labels] table mapping C3D labels to marker names")
    learn.set_defaults(handler=cmd_learn)

    evaluate = sub.add_parser("eval", help="evaluate reports against human labels",
                              description="primctl eval [segments] REPORT... --labels FILE...: boundaries and "
                                          "learned labelling; with 'segments', boundaries only (with KernelCPD)")
    evaluate.add_argument("reports", nargs="+", help="[segments] then JSON reports of primctl segment / learn")
    evaluate.add_argument("--labels", nargs="+", required=True, help="label files (*.segments.txt, *.labels12.txt)")
    evaluate.add_argument("--config", help="configuration the baselines preprocess with (default: defaults)")
    evaluate.add_argument("--frame-rate", type=float, default=120.0, help="frame rate of the recordings (CMU: 120)")
    evaluate.add_argument("--no-baselines", action="store_true", help="skip the fixed-length and KernelCPD baselines")
    evaluate.add_argument("--kernel-cpd-penalty", type=float, default=None, help="KernelCPD penalty (default: 10)")
    evaluate.set_defaults(handler=cmd_eval)

    kb = sub.add_parser("kb", help="inspect a knowledge base")
    kb.add_argument("action", choices=["info", "report"],
                    help="info: the tree, graph and sessions as text; report: the learn report of every session")
    kb.add_argument("kb", help="knowledge base file")
    kb.add_argument("-o", "--output", help="report: the JSON file to write")
    kb.set_defaults(handler=cmd_kb)

    generate = sub.add_parser("generate", help="generate the motion of a learned primitive")
    generate.add_argument("--kb", required=True)
    generate.add_argument("--primitive", type=int, required=True, help="node id of the primitive")
    generate.add_argument("-o", "--output", required=True, help="CSV file: time, then one column per joint channel")
    generate.add_argument("--smoothing", type=_number_in(*SMOOTHING_RANGE), default=None,
                          help="low-pass width in frames, 0 to 1000 (default 2)")
    generate.set_defaults(handler=cmd_generate)

    sequence = sub.add_parser("sequence", help="sequences of primitives from the learned graph")
    sequence.add_argument("--kb", required=True)
    sequence.add_argument("--from", dest="from_", type=int, required=True, help="start primitive")
    sequence.add_argument("--to", type=int, help="target primitive: print the most likely path")
    sequence.add_argument("--sample", type=int, help="print a random walk of this many transitions")
    sequence.add_argument("--seed", type=int, default=0)
    sequence.set_defaults(handler=cmd_sequence)

    start = sub.add_parser("start", help="run the live engine on LCM: replay a file into it, or listen to the lab")
    start.add_argument("--source", help="'lcm' (listen to marker frames on the bus), or a file to replay (AMC, "
                                        "BVH, C3D); default: the bundled CMU recording 86_01")
    start.add_argument("--url", default="", type=lcm_url, help="LCM URL (default: LCM's own, UDP multicast on the lab network)")
    start.add_argument("--prefix", default="PRIMCTL_", type=channel_prefix,
                       help="channel name prefix: sessions with different prefixes share a bus without seeing "
                            "each other's messages (default PRIMCTL_)")
    start.add_argument("--config", help="TOML configuration")
    start.add_argument("--kb", help="knowledge base to continue from and to save every change in")
    start.add_argument("--speed", type=replay_speed, default=1.0,
                       help="replay speed (1: real time, 0: as fast as possible; up to 1000)")
    start.add_argument("--rate", type=frame_rate, default=120.0, help="--source lcm: the marker frame rate (Hz)")
    start.add_argument("--realtime-priority", type=_integer_in(0, 99), default=0,
                       help="run the engine's receiving thread at this SCHED_FIFO priority (1-99; needs root or "
                            "CAP_SYS_NICE): no frame lost on a busy machine (docs/live.md); default 0, off")
    start.add_argument("--joints-like", help="--source lcm: listen to joint frames laid out (and timed) like this "
                                             "recording (AMC, BVH) instead of marker frames")
    _add_marker_options(start, "replay a joint-angle file as markers")
    start.add_argument("--quiet", action="store_true", help="only the closing summary")
    start.add_argument("--no-view", action="store_true", help="do not serve the live view")
    start.add_argument("--view-port", type=port_number, default=8765,
                       help="port of the live view on 127.0.0.1 (default 8765; a free one if it is taken)")
    start.add_argument("--linger", action="store_true",
                       help="keep serving the live view after the session, until Ctrl-C (to look at what was "
                            "learned and play primitives back)")
    start.add_argument("--view-fd", type=int, help=argparse.SUPPRESS)  # a listening socket made by --isolated
    start.add_argument("--isolated", action="store_true",
                       help="run inside a private network namespace (needs root), so that LCM's multicast stays "
                            "on this machine; the live view is still served here")
    start.set_defaults(handler=cmd_start)

    replay_cmd = sub.add_parser("replay", help="publish a recording on LCM (AMC, BVH, C3D, MCAP, LCM log)")
    replay_cmd.add_argument("file")
    replay_cmd.add_argument("--url", default="", type=lcm_url, help="LCM URL")
    replay_cmd.add_argument("--speed", type=replay_speed, default=1.0,
                            help="1: real time, 0: as fast as possible (up to 1000)")
    replay_cmd.add_argument("--prefix", default="PRIMCTL_", type=channel_prefix, help="channel name prefix")
    replay_cmd.add_argument("--config", help="TOML configuration ([input].angle_scale)")
    _add_marker_options(replay_cmd, "publish a joint-angle file as markers")
    replay_cmd.set_defaults(handler=cmd_replay)

    record = sub.add_parser("record", help="record every LCM channel to MCAP (raw payloads + JSON for Foxglove)")
    record.add_argument("-o", "--output", required=True, help="MCAP file")
    record.add_argument("--url", default="", type=lcm_url, help="LCM URL")
    record.add_argument("--duration", type=float, help="seconds (default: until Ctrl-C)")
    record.set_defaults(handler=cmd_record)

    spy = sub.add_parser("spy", help="lcm-spy with primctl's message types, so every channel decodes")
    spy.add_argument("--url", default="", type=lcm_url, help="LCM URL")
    spy.set_defaults(handler=cmd_spy)

    model = sub.add_parser("model", help="body models: convert an ASF skeleton to URDF")
    model.add_argument("action", choices=["from-asf"])
    model.add_argument("skeleton", help="ASF file")
    model.add_argument("-o", "--output", required=True, help="URDF file to write")
    model.add_argument("--full", action="store_true", help="keep every DoF (62 with the base) instead of the "
                                                           "reduced default (54: fingers, thumbs, toes fixed)")
    model.add_argument("--markers", help="also write the default 34-marker set (TOML) for the model here")
    model.add_argument("--name", help="robot name in the URDF (default: the file name)")
    model.set_defaults(handler=cmd_model)

    show_cmd = sub.add_parser("show", help="draw the tree, the graph, a primitive's motion or a recording's pose",
                              description="tree/graph: GraphViz drawing (.svg or .png) of a knowledge base; "
                                          "primitive N: its generated motion on the body (.gif, or .png strip); "
                                          "pose FILE@FRAME: one frame of an AMC or C3D file (.png)")
    show_cmd.add_argument("what", choices=["tree", "graph", "primitive", "pose"])
    show_cmd.add_argument("target", nargs="?", help="primitive number, or FILE@FRAME for pose")
    show_cmd.add_argument("--kb", help="knowledge base")
    show_cmd.add_argument("-o", "--output", required=True, help="picture to write (.svg, .png, .gif)")
    show_cmd.add_argument("--model", help="URDF body model (default: shipped CMU subject 86)")
    show_cmd.add_argument("--marker-set", help="marker set (TOML) of the model, for C3D poses")
    show_cmd.set_defaults(handler=cmd_show)

    demo = sub.add_parser("demo", help="learn and evaluate the bundled CMU recordings")
    demo.add_argument("--config", help="TOML configuration")
    demo.add_argument("--output", default="out/demo", help="folder for the report and knowledge base")
    demo.add_argument("--keep", action="store_true", help="continue the demo knowledge base instead of a new one")
    demo.set_defaults(handler=cmd_demo)
    return parser


def _error_kind(error: BaseException) -> int | None:
    """The exit status of a known error, None for an unexpected one (a bug)."""
    from primctl.config import ConfigError
    from primctl.kb.store import KnowledgeBaseError
    from primctl.mocap import MocapFormatError
    from primctl import _core
    from primctl.kinematics.markerset import MarkerSetError
    from primctl.kb.reports import ReportError

    if isinstance(error, (KeyboardInterrupt, Interrupted)):
        return EXIT_INTERRUPTED
    if isinstance(error, CommandError):
        return EXIT_USAGE
    if isinstance(error, (MocapFormatError, ReportError, MarkerSetError)):
        return EXIT_INPUT
    if isinstance(error, ConfigError):
        return EXIT_SETTINGS
    if isinstance(error, KnowledgeBaseError):
        return EXIT_KNOWLEDGE_BASE
    controller = sys.modules.get("primctl.live.controller")  # only imported by the live commands
    if controller is not None and isinstance(error, getattr(controller, "SaveError", ())):
        return EXIT_KNOWLEDGE_BASE
    if isinstance(error, (_core.CoreError, LiveError)) or (
            controller is not None and isinstance(error, getattr(controller, "EngineError", ()))):
        return EXIT_ENGINE
    if isinstance(error, OSError):
        return EXIT_FILE
    return None


def _os_error_text(error: OSError) -> str:
    """'<file>: <reason>' for an operating system error, whichever way it was made."""
    import errno

    if error.strerror is None:
        return str(error)
    reason = error.strerror
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        reason += " (the disk is full: free some space and run the command again)"
    if error.filename is None:
        return reason
    text = f"{shown(error.filename)}: {reason}"
    return text + (f" (and {shown(error.filename2)})" if error.filename2 is not None else "")


def _error_message(error: BaseException) -> str:
    if isinstance(error, KeyboardInterrupt):
        return "interrupted"
    if isinstance(error, OSError):
        return _os_error_text(error)
    return str(error)


def internal_error_log_folder() -> str:
    """Where the tracebacks of internal errors go: $XDG_STATE_HOME/primctl (default ~/.local/state/primctl)."""
    state = os.environ.get("XDG_STATE_HOME") or os.path.join(os.path.expanduser("~"), ".local", "state")
    return os.path.join(state, "primctl")


def _write_internal_error_log(error: BaseException, argv) -> str | None:
    """Writes the traceback of an unexpected error to a new log file; its path, or None if none could be written."""
    import datetime
    import platform
    import tempfile
    import traceback

    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    text = (f"primctl {__version__}, Python {platform.python_version()}, {platform.platform()}\n"
            f"command: primctl {' '.join(shlex.quote(shown(a)) for a in argv)}\n\n"
            + "".join(traceback.format_exception(type(error), error, error.__traceback__)))
    for folder in (internal_error_log_folder(), tempfile.gettempdir()):
        try:
            os.makedirs(folder, exist_ok=True)
            path = os.path.join(folder, f"internal-error-{stamp}-{os.getpid()}.log")
            with open(path, "w", encoding="utf-8", errors="backslashreplace") as handle:
                handle.write(text)
            return path
        except OSError:
            continue
    return None


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line each: 'primctl: warning: ...' (input warnings say the file and what was left out)."""
    from primctl.mocap.errors import InputWarning

    text = str(message) if issubclass(category, InputWarning) else f"{category.__name__}: {message}"
    try:
        print(f"primctl: warning: {shown(text)}", file=file or sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def _report(line: str) -> None:
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr closed: the exit status still says it
        pass


def main(argv=None) -> int:
    """Runs one command. Every failure ends with one line on stderr, 'primctl: <what went wrong>', and the exit
    status of its kind (EXIT_*); an unexpected one also writes its traceback to a log file and says where.
    Called with `argv` (in the same process: tests) it leaves SIGINT's handler as it found it; the command line
    (argv None) exits with a reported Ctrl-C's further ones still ignored, so that a second one arriving as it
    exits does not end it by the signal instead of with status 130."""
    import warnings

    command_line = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    warnings.showwarning = _show_warning
    try:
        return _run(argv)
    finally:
        if not command_line:
            _restore_interrupts()


def _run(argv) -> int:
    try:
        args = build_parser().parse_args(argv)
        if getattr(args, "kernel_cpd_penalty", 0) is None:
            from primctl.evaluation.baselines import KERNEL_CPD_PENALTY
            args.kernel_cpd_penalty = KERNEL_CPD_PENALTY
        return args.handler(args)
    except SystemExit:
        raise
    except BaseException as error:  # noqa: BLE001 - the one place every failure ends up
        if isinstance(error, (KeyboardInterrupt, Interrupted)):
            _ignore_further_interrupts()
        if isinstance(error, BrokenPipeError):  # `primctl kb info KB | head`: the reader has left, say nothing
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return EXIT_BROKEN_PIPE
        try:
            status = _error_kind(error)
        except Exception:  # noqa: BLE001 - a module that cannot even be imported: reported as internal below
            status = None
        if status is not None:
            _report(f"primctl: {shown(_error_message(error))}")
            return status
        if not isinstance(error, Exception):  # GeneratorExit and the like: not ours to swallow
            raise
        log = _write_internal_error_log(error, argv)
        where = f"details in {log}" if log else "the details could not be written to a log file"
        _report(f"primctl: internal error ({type(error).__name__}); {where}")
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
