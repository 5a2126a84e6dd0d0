"""Configuration: defined once, read from TOML.

`SegmenterConfig` mirrors the C++ `SegmenterSettings` field by field (tests/py/test_config.py checks that the
two lists agree) and takes its defaults from the C++ struct, so the defaults live in one place
(cpp/include/primctl/segmentation/segmenter.hpp, where they are explained). `InputConfig` says how a
recording becomes the segmenter's input: which channels, in which units, at which rate.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

from primctl import _core
from primctl.tomlfile import read_toml

_SEGMENTER_DEFAULTS = _core.SegmenterSettings()
_TREE_DEFAULTS = _core.TreeSettings()
_LEARNER_DEFAULTS = _core.LearnerSettings()
_POLICIES = {"skip": _core.InvalidFramePolicy.skip, "hold": _core.InvalidFramePolicy.hold}


class ConfigError(ValueError):
    """A configuration file or value is wrong; the message names the file and the field."""


def _default(name, defaults=_SEGMENTER_DEFAULTS):
    value = getattr(defaults, name)
    if isinstance(value, list):
        return dataclasses.field(default_factory=lambda v=value: list(v))
    if name == "invalid_frames":
        return value.name
    return value


@dataclasses.dataclass
class SegmenterConfig:
    input_width: int = _default("input_width")
    channels: list[int] = _default("channels")
    channel_scale: list[float] = _default("channel_scale")
    downsample: int = _default("downsample")
    embedding_dimension: int = _default("embedding_dimension")
    embedding_delay: int = _default("embedding_delay")
    window_length: int = _default("window_length")
    kept_windows: int = _default("kept_windows")
    kernel_width: float = _default("kernel_width")
    kernel_width_scale: float = _default("kernel_width_scale")
    kernel_width_neighbours: int = _default("kernel_width_neighbours")
    kernel_width_warmup: int = _default("kernel_width_warmup")
    switch_cost: float = _default("switch_cost")
    max_decision_lag: int = _default("max_decision_lag")
    invalid_frames: str = _default("invalid_frames")

    def to_core(self) -> _core.SegmenterSettings:
        settings = _core.SegmenterSettings()
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name == "invalid_frames":
                if value not in _POLICIES:
                    raise ConfigError(f"segmentation.invalid_frames must be one of {sorted(_POLICIES)}, got {value!r}")
                value = _POLICIES[value]
            setattr(settings, field.name, value)
        return settings


def _copy_to(config, core):
    for field in dataclasses.fields(config):
        setattr(core, field.name, getattr(config, field.name))
    return core


@dataclasses.dataclass
class TreeConfig:
    """Mirrors the C++ clustering::TreeSettings (cpp/include/primctl/clustering/primitive_tree.hpp)."""

    segment_states: int = _default("segment_states", _TREE_DEFAULTS)
    group_states: int = _default("group_states", _TREE_DEFAULTS)
    min_frames_per_state: int = _default("min_frames_per_state", _TREE_DEFAULTS)
    min_segment_frames: int = _default("min_segment_frames", _TREE_DEFAULTS)
    max_iterations: int = _default("max_iterations", _TREE_DEFAULTS)
    retrain_iterations: int = _default("retrain_iterations", _TREE_DEFAULTS)
    variance_floor: float = _default("variance_floor", _TREE_DEFAULTS)
    accept_factor: float = _default("accept_factor", _TREE_DEFAULTS)
    tightness: float = _default("tightness", _TREE_DEFAULTS)
    min_group_size: int = _default("min_group_size", _TREE_DEFAULTS)
    max_exemplars: int = _default("max_exemplars", _TREE_DEFAULTS)
    distance_history: int = _default("distance_history", _TREE_DEFAULTS)
    max_kept_exemplars: int = _default("max_kept_exemplars", _TREE_DEFAULTS)
    max_nodes: int = _default("max_nodes", _TREE_DEFAULTS)

    def to_core(self) -> _core.TreeSettings:
        return _copy_to(self, _core.TreeSettings())


@dataclasses.dataclass
class LearnerConfig:
    """Mirrors the scalar fields of the C++ engine::LearnerSettings."""

    max_segment_frames: int = _default("max_segment_frames", _LEARNER_DEFAULTS)


# Joints left out of the segmenter's input by default: the root (global position and heading say where the
# person is, not what they do) and the small end joints whose angles are mostly marker noise in CMU data.
DEFAULT_EXCLUDED_JOINTS = ["root", "rfingers", "rthumb", "lfingers", "lthumb", "rtoes", "ltoes", "rhand", "lhand"]


@dataclasses.dataclass
class InputConfig:
    exclude_joints: list[str] = dataclasses.field(default_factory=lambda: list(DEFAULT_EXCLUDED_JOINTS))
    exclude_channels: list[str] = dataclasses.field(default_factory=list)  # "<joint>.<dof>" names
    angle_scale: float = math.pi / 180.0  # AMC angles are degrees; the kernels see radians
    processing_rate: float = 30.0         # Hz after downsampling (unless segmentation.downsample is set)


@dataclasses.dataclass
class Config:
    input: InputConfig = dataclasses.field(default_factory=InputConfig)
    segmentation: SegmenterConfig = dataclasses.field(default_factory=SegmenterConfig)
    tree: TreeConfig = dataclasses.field(default_factory=TreeConfig)
    learner: LearnerConfig = dataclasses.field(default_factory=LearnerConfig)
    # Fields the file set explicitly, per table (a default is not an explicit choice).
    explicit: dict[str, set[str]] = dataclasses.field(default_factory=dict)


# Filled from the recording and the [input] table, never written by hand.
_DERIVED_SEGMENTER_FIELDS = {"input_width", "channels", "channel_scale"}
_TABLES = {"input": InputConfig, "segmentation": SegmenterConfig, "tree": TreeConfig, "learner": LearnerConfig}


def _check_type(where: str, value: Any, annotation: str) -> Any:
    expected = {"int": int, "float": (int, float), "str": str, "list[str]": list, "list[int]": list,
                "list[float]": list}[annotation]
    if isinstance(value, bool) or not isinstance(value, expected):
        raise ConfigError(f"{where} must be {annotation}, got {value!r}")
    if annotation == "float":
        return float(value)
    if annotation.startswith("list["):
        item = {"list[str]": str, "list[int]": int, "list[float]": (int, float)}[annotation]
        for k, entry in enumerate(value):
            if isinstance(entry, bool) or not isinstance(entry, item):
                raise ConfigError(f"{where}[{k}] must be {annotation[5:-1]}, got {entry!r}")
    return value


def config_from_dict(data: dict, source: str = "<config>") -> Config:
    config = Config()
    for table, values in data.items():
        if table not in _TABLES:
            raise ConfigError(f"{source}: unknown table [{table}] (known: {', '.join(sorted(_TABLES))})")
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: {table} must be a table")
        target = getattr(config, table)
        fields = {f.name: f for f in dataclasses.fields(target)}
        for key, value in values.items():
            where = f"{source}: {table}.{key}"
            if key not in fields:
                raise ConfigError(f"{where} is not a setting (known: {', '.join(sorted(fields))})")
            if table == "segmentation" and key in _DERIVED_SEGMENTER_FIELDS:
                raise ConfigError(f"{where} is derived from the recording and [input]; set [input] instead")
            setattr(target, key, _check_type(where, value, fields[key].type))
            config.explicit.setdefault(table, set()).add(key)
    return config


def load_config(path: str | os.PathLike | None) -> Config:
    """Reads a TOML configuration; None gives the defaults."""
    if path is None:
        return Config()
    path = os.fspath(path)
    return config_from_dict(read_toml(path, ConfigError), source=path)
