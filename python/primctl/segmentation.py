"""Streaming segmentation of recordings, through the C++ segmenter."""

from __future__ import annotations

import dataclasses

import numpy as np

from primctl import _core
from primctl.config import Config, ConfigError
from primctl.mocap import Motion


@dataclasses.dataclass
class Segmentation:
    source: str
    frame_count: int
    boundaries: np.ndarray  # int64 input frame numbers where a new segment starts, increasing, in (0, n)
    kernel_width: float
    counters: dict

    def segments(self) -> list[tuple[int, int]]:
        """[start, end) pairs covering every frame of the recording."""
        edges = [0, *(int(b) for b in self.boundaries), self.frame_count]
        return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def select_channels(motion: Motion, config: Config) -> list[int]:
    joint_of = motion.joint_of_channel()
    unknown = [name for name in config.input.exclude_channels if name not in motion.channel_names]
    if unknown:
        raise ConfigError(f"input.exclude_channels names channels {motion.name} does not have: {unknown} "
                          f"(it has e.g. {motion.channel_names[:4]})")
    chosen = [k for k, name in enumerate(motion.channel_names)
              if joint_of[k] not in config.input.exclude_joints and name not in config.input.exclude_channels]
    if not chosen:
        raise ConfigError(f"input.exclude_joints / exclude_channels leave no channel of {motion.name}")
    return chosen


def segmenter_settings(motion: Motion, config: Config) -> _core.SegmenterSettings:
    """The C++ settings for one recording: configured values plus what the recording itself decides."""
    segmentation = dataclasses.replace(config.segmentation)
    segmentation.input_width = motion.frames.shape[1]
    segmentation.channels = select_channels(motion, config)
    segmentation.channel_scale = [config.input.angle_scale] * len(segmentation.channels)
    if "downsample" not in config.explicit.get("segmentation", set()):
        segmentation.downsample = max(1, int(round(motion.frame_rate / config.input.processing_rate)))
    return segmentation.to_core()


def segment_motion(motion: Motion, config: Config) -> Segmentation:
    segmenter = _core.Segmenter(segmenter_settings(motion, config))
    decided = segmenter.run(np.ascontiguousarray(motion.frames, dtype=np.float64))
    rest = segmenter.finish()
    counters = segmenter.counters
    return Segmentation(
        source=motion.path, frame_count=len(motion), boundaries=np.concatenate([decided, rest]).astype(np.int64),
        kernel_width=segmenter.kernel_width,
        counters={name: getattr(counters, name) for name in
                  ("frames", "invalid_frames", "processed_frames", "points", "windows", "boundaries",
                   "forced_decisions")})
