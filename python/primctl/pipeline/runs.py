"""`primctl learn`: the whole offline pipeline over recordings (opened by primctl.sources), resuming from and
saving to a knowledge base."""

from __future__ import annotations

import os
import sys
import time

from tqdm import tqdm

from primctl.config import Config
from primctl.kb.store import KnowledgeBase, KnowledgeBaseError, check_compatible, check_stream_fits, config_dict, \
    open_knowledge_base
from primctl.pipeline.learning import LearningRun
from primctl.mocap import MocapFormatError
from primctl.printable import shown
from primctl.pipeline.retarget import learned_joints, retarget_recording
from primctl.pipeline.segmentation import (mirror_map, processed_rate, segmenter_settings, select_channel_indices,
                                           settings_for_channels, skeleton_of, stream_rotation_orders, with_mirror)
from primctl.sources import MarkerOptions, check_readable, needs_body, open_source


class Progress:
    """Progress over a recording's frames on stderr: tqdm's bar on a terminal; elsewhere (a log, CI) tqdm's
    same line as plain text, at most every 5 s and once at the end, so that a log reads line by line."""

    LOG_INTERVAL = 5.0  # seconds between the lines written to a log

    def __init__(self, label: str, total: int, stream=sys.stderr):
        self.label, self.total, self.stream = label, max(1, total), stream
        self.tty = stream.isatty()
        self.started = time.perf_counter()
        self.last = None
        self.bar = tqdm(total=self.total, desc=label, unit="frames", unit_scale=False, file=stream,
                        dynamic_ncols=True, leave=True) if self.tty else None

    def update(self, done: int, note: str = "") -> None:
        finished = done >= self.total
        if self.bar is not None:
            self.bar.set_postfix_str(note, refresh=False)
            self.bar.update(min(done, self.total) - self.bar.n)
            if finished:
                self.bar.close()
            return
        now = time.perf_counter()
        if not finished and self.last is not None and now - self.last < self.LOG_INTERVAL:
            return
        self.last = now
        line = tqdm.format_meter(min(done, self.total), self.total, now - self.started, prefix=self.label,
                                 unit="frames", ncols=0, postfix=note or None)
        self.stream.write(line + "\n")
        self.stream.flush()


def _segmenter_settings(recording, config: Config):
    """The segmenter's settings for a recording: its channels at its rate (markers: the IK's joint channels)."""
    if recording.markers is not None:
        return settings_for_channels(recording.channel_names, recording.frame_rate, config, 1.0, recording.name)
    return segmenter_settings(recording.motion, config)


def _input_of(recording, config: Config, stream=None) -> tuple[list[str], float, float, dict | None]:
    """What a knowledge base records of a stream (KnowledgeBase.record_input): its kept channels, radians per unit
    of their angles, its processed frame rate and its joints' rotation orders (None: not known; a robot's joints
    turn about one axis each)."""
    settings = stream.settings if stream else _segmenter_settings(recording, config)
    names = stream.kept if stream else _kept_channels(recording, config)
    radians = recording.markers is not None or stream is not None
    orders = None if stream else stream_rotation_orders(recording, names)
    return names, 1.0 if radians else config.input.angle_scale, processed_rate(recording.frame_rate, settings), orders


def _others(paths, config: Config, markers, asf, body, frame_rate=None):
    """(source, what the knowledge base would record of it) of every recording after the first, each read once
    (and again when its turn comes: a long list is not held in memory)."""
    return [(os.fspath(path), _input_of(open_source(path, markers, asf=asf, body=body, bus=False,
                                                    frame_rate=frame_rate), config))
            for path in paths[1:]]


def _kept_channels(recording, config: Config) -> list[str]:
    """The channels of a recording the segmenter keeps (as the knowledge base records its input)."""
    root = "root" if recording.markers is not None else recording.root_joint
    indices = select_channel_indices(recording.channel_names, config, recording.name, root)
    return [recording.channel_names[k] for k in indices]


def learn_files(paths, config: Config, kb_path: str | None = None, command: str = "primctl learn",
                asf=None, quiet: bool = False, markers: MarkerOptions | None = None, fresh: bool = False,
                robot=None, frame_rate: float | None = None):
    """Learns the recordings in order; returns (run, segments of this run, kb or None). With kb_path, the
    knowledge base is open for writing (its one writer) until the caller closes it, or until a failure, which
    closes it (what was saved before stays). fresh: it is emptied first (under its lock), if only sessions of
    `command` made it. robot (a kinematics.robots.Robot): each recording is retargeted to it first and learned in
    its joint space.
    frame_rate: that of the AMC files (which do not say it; default CMU's 120 Hz)."""
    markers = markers or MarkerOptions()
    # One body for all the files, unless each C3D file gets the marker set its labels match
    body = markers.body() if any(needs_body(p, markers) for p in paths) and not markers.chooses_marker_set else None
    # Every file is checked before anything is learned, and the first one is read before the knowledge base is
    # opened: a file missing at the end of the list, or a first one that cannot be read, leaves it as it was.
    for path in paths:
        check_readable(path)
    first = open_source(paths[0], markers, asf=asf, body=body, bus=False, frame_rate=frame_rate) if paths else None
    # The recordings after the first are read and checked against it, and against the knowledge base, before
    # anything is learned: a later file that cannot be parsed, or that the knowledge base would refuse, leaves it
    # as it was; without a knowledge base, recordings that cannot share one tree are refused before the first is
    # learned. (A robot's streams, retargeted first, are checked as they come.)
    others = _others(paths, config, markers, asf, body, frame_rate) if robot is None else []
    if others:
        like = (*_input_of(first, config), os.fspath(paths[0]))
        for source, spec in others:
            if kb_path is not None:
                check_stream_fits(f"{shown(kb_path)}: would hold primitives of {shown(like[4])}", like[:4], source,
                                  *spec)
                continue
            try:
                check_stream_fits("one tree would hold primitives", like[:4], source, *spec,
                                  refusal="the two cannot be learned together (learn each into its own knowledge base)")
            except KnowledgeBaseError as error:
                raise MocapFormatError(like[4], None, str(error)) from None
    kb = None
    if kb_path is not None:
        kb = open_knowledge_base(kb_path, create=True, fresh=command if fresh else None)
    try:
        for source, spec in others if kb is not None else []:
            kb.check_input(source, *spec)
        return _learn_files(paths, config, kb, command, asf, quiet, markers, body, robot, first, frame_rate)
    except BaseException:
        if kb is not None:
            kb.close()
        raise


class _RobotStream:
    """A recording retargeted to a robot, as the learner's input: the joints the retargeter moves, radians."""

    def __init__(self, recording, robot, config: Config, joints: list[int]):
        motion = retarget_recording(recording, robot, config)
        self.ik_fit = motion.ik_fit
        self.channel_names = [robot.joint_names[j] for j in joints]
        self.frames = motion.joints[:, joints]
        self.frame_rate = motion.frame_rate
        self.settings = settings_for_channels(self.channel_names, self.frame_rate, config, 1.0, recording.name)
        self.kept = [self.channel_names[k] for k in
                     select_channel_indices(self.channel_names, config, recording.name)]


def _learn_files(paths, config: Config, kb: KnowledgeBase | None, command: str, asf, quiet: bool,
                 markers: MarkerOptions, body, robot, first, frame_rate=None):
    run = None
    joints = learned_joints(robot) if robot is not None else None
    if kb is not None:
        kb.record_robot(robot)
        check_compatible(kb, config)
        restored = kb.restore(with_mirror(config.tree.to_core(), list(kb.meta("channels") or []), kb.mirror()))
        if restored is not None:
            run = LearningRun(config, tree=restored.tree, graph=restored.graph,
                              last_primitive=restored.last_primitive, first_segment=restored.next_segment)
    if run is None:
        run = LearningRun(config)
    first_new = len(run.segments)
    for index, path in enumerate(paths, start=1):
        recording = first if index == 1 else open_source(path, markers, asf=asf, body=body, bus=False,
                                                         frame_rate=frame_rate)
        source = os.fspath(path)
        run.frame_rates[source] = float(recording.frame_rate)
        if recording.marker_summary is not None:
            run.marker_sets[source] = recording.marker_summary
            if not quiet:
                for line in recording.marker_lines():
                    print(line, file=sys.stderr, flush=True)
        stream = _RobotStream(recording, robot, config, joints) if robot is not None else None
        if kb is not None:
            fresh = kb.meta("channels") is None
            kb.record_input(source, *_input_of(recording, config, stream))
            run.channel_order = list(kb.meta("channels"))  # (the layout it recorded: each stream is taken in it)
            # Its mirror map: the one it records, else (recorded now) the first stream's skeleton's (a robot's: its
            # own), or, for what it learned before maps were recorded, the channels' names'.
            first_body = (robot if stream is not None else skeleton_of(recording)) if fresh else None
            run.mirror = kb.record_mirror(mirror_map(run.channel_order, first_body))
            if kb.session is None:  # (once the first file fits: a knowledge base that refuses it is left as it was)
                kb.begin_session(command)
            kb.begin_file(source + (" (markers)" if recording.markers is not None else ""), recording.frames)
        label = (f"[{index}/{len(paths)}] {recording.name}" + (" (IK)" if recording.markers is not None else "")
                 + (f" on {robot.name}" if robot is not None else ""))
        progress = None if quiet else Progress(label, recording.frames)

        def on_step(events, changed, learner):
            if kb is not None:
                formed = [(e["node"], e["members"]) for e in events if e["kind"] == "primitive_formed"]
                kb.save(learner.tree, learner.graph, learner.last_primitive, learner.next_segment, changed,
                        config=config_dict(config), formed=formed)

        def on_progress(done):
            if progress is not None:
                count = sum(1 for s in run.segments if s.source == source)
                progress.update(done, f"{count} segments, {len(run.tree.nodes) - 1 if run.tree else 0} groups")

        before = len(run.segments)
        if stream is not None:
            if stream.ik_fit is not None:
                run.ik_fit[source] = stream.ik_fit
            run.learn_channels(stream.frames, stream.channel_names, stream.frame_rate, source, on_step=on_step,
                               on_progress=on_progress, robot=robot)
        elif recording.markers is not None:
            run.learn_markers(recording.body, recording.markers, recording.frame_rate, source, on_step=on_step,
                              on_progress=on_progress)
        else:
            run.learn(recording.motion, source, on_step=on_step, on_progress=on_progress)
        if progress is not None:
            progress.update(recording.frames,
                            f"{len(run.segments) - before} segments, {len(run.tree.nodes) - 1} groups")
        if kb is not None:
            kb.end_file(len(run.segments) - before)
    if kb is not None and kb.session is not None:
        kb.end_session()
    return run, run.segments[first_new:], kb
