"""The commands on the LCM bus besides the engine: `replay` (publish a recording), `record` (the bus to MCAP)
and `spy` (lcm-spy with primctl's types)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import lcm

from primctl.commands.common import progress, stop_on_signals
from primctl.commands.errors import CommandError, LiveError
from primctl.commands.inputs import amc_frame_rate, marker_options, note_assumed_rate, \
    refuse_body_options_without_markers, refuse_unused_options, refuse_up_axis_without_captures, \
    refuse_virtual_markers_of_markers
from primctl.config import load_config
from primctl.kinematics.body import body_from_bvh, default_body, load_body
from primctl.kinematics.lab_frame import lab_to_model
from primctl.live.engine_config import lcm_types_jar
from primctl.live.recorder import McapRecorder
from primctl.kinematics.robots import load_robot, missing_meshes_note
from primctl.live.replay import replay, replay_log
from primctl.pipeline.retarget import human_motion
from primctl.mocap import MocapFormatError, read_bvh
from primctl.outputs import atomic_output
from primctl.mocap.errors import warn_input
from primctl.printable import shown
from primctl.live.names import DEFAULT_PREFIX
from primctl.sources import LogSource, is_bus_recording, open_source
from primctl.sources.logs import OtherTypesError
from primctl.live.receive_buffer import receiving_url


def _lcm_bus(url: str):
    try:
        return lcm.LCM(receiving_url(url))
    except RuntimeError as error:
        raise LiveError(f"LCM cannot use {shown(url) or 'its default URL'} ({error}; LCM says why above)") from None


def cmd_replay(args) -> int:
    refuse_virtual_markers_of_markers(args, [args.file])
    refuse_up_axis_without_captures(args, [args.file])
    rate = amc_frame_rate(args, [args.file])
    log = is_bus_recording(args.file, any_log_name=True)
    if log and args.robot:
        raise CommandError(f"--robot: {shown(args.file)} is a recording of the bus, replayed as it was recorded "
                           f"(--robot is for joint-angle files: they go out as the human body's configurations)")
    bus = _lcm_bus(args.url)
    started = time.perf_counter()
    if log:
        renamed = None
        try:
            source = LogSource(args.file, prefix=args.prefix or DEFAULT_PREFIX)
        except OtherTypesError as error:  # (they go out as they are: a consumer of that version may read them)
            if args.prefix is not None:
                raise
            warn_input(args.file, None, f"{error.reason}; they go out as recorded, and an engine drops them as "
                                        f"malformed")
            source = None
        except MocapFormatError:
            if args.prefix is not None:  # (without it, a log without input frames is replayed as it is)
                raise
            source = None
        if source is not None and any(source.sessions):
            # A listening engine learns from frames of no session only: the frames of a session recorded (a
            # `primctl start`) go out as they were, as that session's, and it counts them as another's.
            sent_by = ", ".join(f"session {session}" for session in source.sessions if session)
            frames = sum(count for session, count in source.sessions.items() if session)
            warn_input(args.file, None, f"its {frames} {source.channel} frames were sent by {sent_by}: they go out as "
                                        f"recorded, and an engine listening (start --source lcm) learns from none "
                                        f"of them (another session's); to learn from them: primctl start --source "
                                        f"{args.file}")
        if args.prefix is not None:  # the input frames under the prefix asked for, whatever they were recorded on
            renamed = {source.channel: args.prefix + source.input}
            if source.channel != args.prefix + source.input:
                progress(f"note: {shown(args.file)}'s frames were recorded on {source.channel}: published on "
                         f"{args.prefix}{source.input}")
        sent = replay_log(bus, args.file, args.speed, renamed=renamed)
        if sent == 0:  # an LCM log reader skips what it cannot read: a file of junk replays nothing
            raise MocapFormatError(args.file, None, "no LCM message in it (not a bus recording?); nothing published")
    else:
        config = load_config(args.config)
        recording = open_source(args.file, marker_options(args), frame_rate=rate)
        refuse_body_options_without_markers(args, recording.markers is not None,
                                            f"{shown(args.file)} is sent as joint angles (as markers with "
                                            f"--virtual-markers)")
        for line in recording.marker_lines():
            progress(line)
        human = None
        if args.robot:
            robot = load_robot(args.robot)  # (a robot that cannot be used is said before anything is sent)
            if recording.markers is None:
                human = human_motion(recording)
                progress(f"{recording.name}: the human body's configurations ({len(human.body.joint_names)} joints "
                         f"and the base pose), for an engine retargeting to {robot.name} (primctl start --source lcm "
                         f"--robot {args.robot} --joints-like {args.file})")
        sent = replay(bus, recording, args.prefix or DEFAULT_PREFIX, args.speed, angle_scale=config.input.angle_scale,
                      human=human)
    progress(f"published {sent} messages in {time.perf_counter() - started:.1f} s on "
             f"{args.url or 'the default LCM URL'}")
    note_assumed_rate(args, [args.file])
    return 0


def cmd_record(args) -> int:
    # A recording is what was shown once: an existing one (an earlier take under the same name) is not replaced
    # unless asked.
    if os.path.lexists(args.output) and not args.force:
        raise CommandError(f"{args.output} exists: primctl record does not replace a recording; choose another "
                           f"name, or --force to replace it")
    model = getattr(args, "model", None)
    if model and args.robot:
        raise CommandError("record: --model poses the human's joint frames, --robot the robot's configurations "
                           "instead: give one of them")
    if args.robot:
        refuse_unused_options(args, ("--up-axis",), "turns a lab's markers, which a session on a robot records raw "
                              "only (its configurations are what is posed)", leave_out=True)
    robot = load_robot(args.robot) if args.robot else None
    body = (default_body() if not model else body_from_bvh(read_bvh(model).hierarchy) if model.lower().endswith(".bvh")
            else load_body(model))
    bus = _lcm_bus(args.url)
    # The conversion thread (live/foxglove_bridge.py) holds the GIL most of the time during a burst; LCM's thread,
    # woken by a packet, waits for it up to the switch interval (5 ms by default: at most ~200 messages a second
    # taken off the socket, whose buffer then overflows). 0.5 ms lets it keep up with a full-speed replay.
    sys.setswitchinterval(0.0005)
    stop = stop_on_signals()
    # The recording is written under a temporary name beside args.output and takes its name when it ends: by
    # --duration, Ctrl-C or a kill (the normal ends, so what was recorded is kept), or by an error, after which
    # what was recorded until then is kept too (it is the user's data) unless nothing was; a kill -9 leaves the
    # hidden temporary file.
    failure = None
    with atomic_output(args.output, None) as temporary:
        recorder = McapRecorder(bus, temporary, body, robot=robot,
                                lab_to_model=lab_to_model(args.up_axis) if args.up_axis != "auto" else None)
        if recorder.missing_meshes:
            progress(missing_meshes_note(robot, recorder.missing_meshes))
        progress(f"recording every channel of {args.url or 'the default LCM URL'} to {args.output}; Ctrl-C to stop")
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
        progress(f"kept {args.output}: the {recorder.count} messages recorded before the error")
        raise failure
    progress(f"wrote {args.output}: {recorder.count} messages on {len(recorder.raw_channels)} channels"
             + (f" ({recorder.unconverted} kept raw only: the conversion for Foxglove fell behind)"
                if recorder.unconverted else "") + _file_counts(args.output))
    if recorder.unposed:
        posed_on = (f"robot {robot.name} ({shown(robot.urdf_path)}; --robot names another)" if robot is not None
                    else f"the body they are posed on ({shown(body.source)}; --model names another)")
        progress(f"note: {recorder.unposed} joint frames are recorded raw only, without transforms: their joints are "
                 f"not those of {posed_on}")
    holes = recorder.lost_segments
    if holes:
        lost = sum(last - first + 1 for _, first, last in holes)
        progress(f"warning: {lost} segment event{' was' if lost == 1 else 's were'} lost on the bus before "
                 f"{'it was' if lost == 1 else 'they were'} recorded (the engine numbers them without holes): "
                 + ", ".join(f"session {session} segment{'s' if last > first else ''} "
                             f"{first if last == first else f'{first} to {last}'}"
                             for session, first, last in holes[:5])
                 + (f" and {len(holes) - 5} more holes" if len(holes) > 5 else ""))
    return 0


def _file_counts(path) -> str:
    """What a reader of the MCAP file counts in it (its summary's statistics, as `mcap info` shows them): the raw
    LCM channels and the Foxglove topics converted from them: "; N messages on T topics in the file"."""
    from mcap.reader import make_reader

    with open(path, "rb") as handle:
        summary = make_reader(handle).get_summary()
    if summary is None or summary.statistics is None:
        return ""
    messages, topics = summary.statistics.message_count, len(summary.channels)
    return (f"; {messages} message{'' if messages == 1 else 's'} on {topics} topic{'' if topics == 1 else 's'} "
            f"in the file")


def cmd_spy(args) -> int:
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):  # (Java's AWT would die in a trace)
        raise CommandError("spy: lcm-spy is a window and there is no display here (DISPLAY is not set): run it on "
                           "a desktop, over ssh -X, or under xvfb-run; to keep the bus headless, record it: primctl "
                           "record -o FILE.mcap (or lcm-logger FILE) and read that")
    jar = lcm_types_jar()
    environment = dict(os.environ)
    environment["CLASSPATH"] = jar + (os.pathsep + environment["CLASSPATH"] if environment.get("CLASSPATH") else "")
    spy = os.path.join(os.path.dirname(sys.executable), "lcm-spy")
    command = [spy] + (["--lcm-url", args.url] if args.url else [])
    progress(f"lcm-spy with {jar} on its classpath")
    return subprocess.call(command, env=environment)
