"""`primctl learn`: the whole offline pipeline over recordings, resuming from and saving to a knowledge base."""

from __future__ import annotations

import dataclasses
import os
import sys
import time

from primctl.config import Config
from primctl.kb.store import KnowledgeBase, KnowledgeBaseError, check_compatible, config_dict, open_knowledge_base
from primctl.pipeline.learning import LearningRun
from primctl.mocap import read_motion
from primctl.kb.reports import learning_report
from primctl.pipeline.segmentation import ik_channel_names, select_channel_indices, settings_for_channels, segmenter_settings

class Progress:
    """A one-line progress bar on stderr (a plain line per file when stderr is not a terminal)."""

    def __init__(self, label: str, total: int, stream=sys.stderr):
        self.label, self.total, self.stream = label, max(1, total), stream
        self.tty = stream.isatty()
        self.started = time.perf_counter()
        self.last = 0.0

    def update(self, done: int, note: str = "") -> None:
        now = time.perf_counter()
        if not self.tty and done < self.total:
            if now - self.last < 5.0:
                return
        self.last = now
        width = 30
        filled = int(width * done / self.total)
        bar = "#" * filled + "-" * (width - filled)
        rate = done / max(now - self.started, 1e-9)
        line = f"{self.label} [{bar}] {100 * done / self.total:5.1f}% {done}/{self.total} frames {rate:,.0f}/s {note}"
        if self.tty:
            self.stream.write("\r" + line[:200])
            if done >= self.total:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


@dataclasses.dataclass
class MarkerOptions:
    """How marker input is made and solved: C3D files always are markers; with virtual=True joint-angle files
    become virtual markers of the body first (with noise, occlusion), to exercise the IK path."""

    model: str | None = None        # URDF (default: the shipped CMU subject 86 model)
    marker_set: str | None = None   # TOML (default: the model's shipped 34 markers)
    virtual: bool = False
    noise_mm: float = 0.0
    dropout: float = 0.0
    occlusion_frames: int = 10
    seed: int = 0
    label_map: str | None = None    # TOML with a [labels] table {"C3D label" = "marker name"}

    def labels(self) -> dict[str, str]:
        if self.label_map is None:
            return {}
        from primctl.config import ConfigError
        from primctl.tomlfile import read_toml
        table = read_toml(self.label_map, ConfigError).get("labels")
        if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
            raise ConfigError(f"{self.label_map}: a label map is a [labels] table of \"C3D label\" = \"marker\"")
        return table

    def body(self):
        from primctl.kinematics.body import default_body, load_body
        if self.model is None and self.marker_set is None:
            return default_body()
        if self.model is None or self.marker_set is None:
            raise KnowledgeBaseError("marker input needs both --model and --marker-set (or neither: the shipped "
                                     "CMU model)")
        return load_body(self.model, self.marker_set)


class Recording:
    """One input file, as the learner will see it: joint angles, or markers (for IK)."""

    def __init__(self, path, markers: MarkerOptions, asf=None, body=None):
        self.path = os.fspath(path)
        self.markers = None
        lower = self.path.lower()
        if lower.endswith(".c3d"):
            from primctl.mocap.c3d_file import read_c3d
            self.body = body
            recording = read_c3d(self.path, self.body.marker_names, markers.labels())
            self.markers, self.frame_rate, self.frames = recording.positions, recording.frame_rate, len(recording)
            self.name = recording.name
            self.channel_names = ik_channel_names(self.body.joint_names)
            return
        motion = read_motion(self.path, skeleton=asf)
        self.name, self.frame_rate, self.frames = motion.name, motion.frame_rate, len(motion)
        if markers.virtual:
            from primctl.data import CMU
            from primctl.kinematics.body import motion_configurations
            from primctl.kinematics.virtual import Imperfections, virtual_markers
            from primctl.mocap import read_asf
            self.body = body
            skeleton = motion.skeleton or read_asf(CMU / "86.asf")
            configurations = motion_configurations(motion, self.body, skeleton)
            stream = virtual_markers(self.body, configurations, motion.frame_rate,
                                     Imperfections(noise_mm=markers.noise_mm, dropout=markers.dropout,
                                                   occlusion_frames=markers.occlusion_frames, seed=markers.seed))
            self.markers = stream.positions
            self.channel_names = ik_channel_names(self.body.joint_names)
        else:
            self.motion = motion
            self.channel_names = list(motion.channel_names)
        self.root_joint = getattr(motion, "root_joint", "root")

    def segmenter_settings(self, config: Config):
        if self.markers is not None:
            return settings_for_channels(self.channel_names, self.frame_rate, config, 1.0, self.name)
        return segmenter_settings(self.motion, config)

    def kept_channels(self, config: Config) -> list[str]:
        root = "root" if self.markers is not None else self.root_joint
        return [self.channel_names[k] for k in select_channel_indices(self.channel_names, config, self.name, root)]


def learn_files(paths, config: Config, kb_path: str | None = None, command: str = "primctl learn",
                asf=None, quiet: bool = False, markers: MarkerOptions | None = None, fresh: bool = False):
    """Learns the recordings in order; returns (run, segments of this run, kb or None). With kb_path, the
    knowledge base is open for writing (its one writer) until the caller closes it, or until a failure, which
    closes it (what was saved before stays). fresh: it is emptied first (under its lock)."""
    markers = markers or MarkerOptions()
    body = None
    if markers.virtual or any(os.fspath(p).lower().endswith(".c3d") for p in paths):
        body = markers.body()
    kb = None
    if kb_path is not None:
        kb = open_knowledge_base(kb_path, create=True, fresh=fresh)
    try:
        return _learn_files(paths, config, kb, command, asf, quiet, markers, body)
    except BaseException:
        if kb is not None:
            kb.close()
        raise


def _learn_files(paths, config: Config, kb: KnowledgeBase | None, command: str, asf, quiet: bool,
                 markers: MarkerOptions, body):
    run = None
    if kb is not None:
        check_compatible(kb, config)
        restored = kb.restore(config.tree.to_core())
        if restored is not None:
            run = LearningRun(config, tree=restored.tree, graph=restored.graph,
                              last_primitive=restored.last_primitive, first_segment=restored.next_segment)
        kb.begin_session(command)
    if run is None:
        run = LearningRun(config)
    first_new = len(run.segments)
    for index, path in enumerate(paths, start=1):
        recording = Recording(path, markers, asf=asf, body=body)
        source = os.fspath(path)
        settings = recording.segmenter_settings(config)
        names = recording.kept_channels(config)
        if kb is not None:
            kb.record_input(source, names, 1.0 if recording.markers is not None else config.input.angle_scale,
                            recording.frame_rate / settings.downsample)
            kb.begin_file(source + (" (markers)" if recording.markers is not None else ""), recording.frames)
        label = f"[{index}/{len(paths)}] {recording.name}" + (" (IK)" if recording.markers is not None else "")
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
        if recording.markers is not None:
            _, rms = run.learn_markers(recording.body, recording.markers, recording.frame_rate, source,
                                       on_step=on_step, on_progress=on_progress)
            run.ik_rms[source] = rms
        else:
            run.learn(recording.motion, source, on_step=on_step, on_progress=on_progress)
        if progress is not None:
            progress.update(recording.frames, f"{len(run.segments) - before} segments, {len(run.tree.nodes) - 1} groups")
        if kb is not None:
            kb.end_file(len(run.segments) - before)
    if kb is not None:
        kb.end_session()
    return run, run.segments[first_new:], kb
