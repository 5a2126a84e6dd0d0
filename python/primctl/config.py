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


@dataclasses.dataclass(frozen=True)
class Range:
    """The values a numeric setting may take: generous for research, but excluding sizes that would exhaust
    memory or time (and NaN, infinities). An open end excludes the bound itself."""

    low: float
    high: float
    low_open: bool = False
    high_open: bool = False

    def __contains__(self, value) -> bool:
        if isinstance(value, float) and not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def __str__(self) -> str:
        return (f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}{')' if self.high_open else ']'}")


_CORE_RANGES = _core.setting_ranges()


def _core_range(table: str, name: str) -> Range | None:
    """The core's allowed range of a setting it defines (cpp/include/primctl/...: one definition, used by the
    C++ settings checks and here, so that a file's value is refused with its key before anything runs)."""
    found = _CORE_RANGES.get(table, {}).get(name)
    return None if found is None else Range(found.min, found.max, found.min_open, found.max_open)


def _default(name, defaults=_SEGMENTER_DEFAULTS, table: str = "segmentation"):
    """A field with the C++ struct's default and the core's allowed range for a numeric setting (for a list, of
    each entry)."""
    value = getattr(defaults, name)
    allowed = _core_range(table, name)
    metadata = {"range": allowed} if allowed is not None else {}
    if isinstance(value, list):
        return dataclasses.field(default_factory=lambda v=value: list(v), metadata=metadata)
    if name == "invalid_frames":
        return dataclasses.field(default=value.name, metadata=metadata)
    return dataclasses.field(default=value, metadata=metadata)


def _ranged(default, allowed: Range):
    return dataclasses.field(default=default, metadata={"range": allowed})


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
        check_ranges(self, "segmentation")
        settings = _core.SegmenterSettings()
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if field.name == "invalid_frames":
                if value not in _POLICIES:
                    raise ConfigError(f"segmentation.invalid_frames must be one of {sorted(_POLICIES)}, got {value!r}")
                value = _POLICIES[value]
            setattr(settings, field.name, value)
        return settings


def _value_text(value) -> str:
    return repr(value) if isinstance(value, (float, str)) else str(value)


def check_ranges(section, table: str, source: str | None = None, skip=()) -> None:
    """ConfigError for the first field of `section` (a table's dataclass) outside its allowed range, e.g.
    "segmentation.window_length = 1000000000 is out of range [2, 3000]"; the fields in `skip` are not checked."""
    prefix = f"{source}: " if source else ""
    for field in dataclasses.fields(section):
        allowed = field.metadata.get("range")
        if allowed is None or field.name in skip:
            continue
        value = getattr(section, field.name)
        entries = list(enumerate(value)) if isinstance(value, list) else [(None, value)]
        for k, entry in entries:
            if isinstance(entry, bool) or not isinstance(entry, (int, float)) or entry not in allowed:
                where = f"{table}.{field.name}" + (f"[{k}]" if k is not None else "")
                raise ConfigError(f"{prefix}{where} = {_value_text(entry)} is out of range {allowed}")


def check_config(config: "Config", source: str | None = None) -> None:
    """Every setting in its range, and the settings that bound each other in order (as the core requires)."""
    prefix = f"{source}: " if source else ""
    for table in _TABLES:  # the derived fields are filled (and checked) when a recording is known: to_core()
        check_ranges(getattr(config, table), table, source,
                     skip=_DERIVED_SEGMENTER_FIELDS if table == "segmentation" else ())
    tree = config.tree
    if tree.max_exemplars < tree.min_group_size:
        raise ConfigError(f"{prefix}tree.max_exemplars = {tree.max_exemplars} must be >= tree.min_group_size = "
                          f"{tree.min_group_size}")
    if tree.max_kept_exemplars < tree.max_exemplars:
        raise ConfigError(f"{prefix}tree.max_kept_exemplars = {tree.max_kept_exemplars} must be >= "
                          f"tree.max_exemplars = {tree.max_exemplars}")


def _copy_to(config, core):
    for field in dataclasses.fields(config):
        setattr(core, field.name, getattr(config, field.name))
    return core


@dataclasses.dataclass
class TreeConfig:
    """Mirrors the C++ clustering::TreeSettings (cpp/include/primctl/clustering/primitive_tree.hpp)."""

    segment_states: int = _default("segment_states", _TREE_DEFAULTS, "tree")
    group_states: int = _default("group_states", _TREE_DEFAULTS, "tree")
    min_frames_per_state: int = _default("min_frames_per_state", _TREE_DEFAULTS, "tree")
    min_segment_frames: int = _default("min_segment_frames", _TREE_DEFAULTS, "tree")
    max_iterations: int = _default("max_iterations", _TREE_DEFAULTS, "tree")
    retrain_iterations: int = _default("retrain_iterations", _TREE_DEFAULTS, "tree")
    variance_floor: float = _default("variance_floor", _TREE_DEFAULTS, "tree")
    accept_factor: float = _default("accept_factor", _TREE_DEFAULTS, "tree")
    tightness: float = _default("tightness", _TREE_DEFAULTS, "tree")
    min_group_size: int = _default("min_group_size", _TREE_DEFAULTS, "tree")
    max_exemplars: int = _default("max_exemplars", _TREE_DEFAULTS, "tree")
    distance_history: int = _default("distance_history", _TREE_DEFAULTS, "tree")
    max_kept_exemplars: int = _default("max_kept_exemplars", _TREE_DEFAULTS, "tree")
    max_nodes: int = _default("max_nodes", _TREE_DEFAULTS, "tree")

    def to_core(self) -> _core.TreeSettings:
        check_ranges(self, "tree")
        return _copy_to(self, _core.TreeSettings())


@dataclasses.dataclass
class LearnerConfig:
    """Mirrors the scalar fields of the C++ engine::LearnerSettings."""

    max_segment_frames: int = _default("max_segment_frames", _LEARNER_DEFAULTS, "learner")


# Joints left out of the segmenter's input by default: the root (global position and heading say where the
# person is, not what they do) and the small end joints whose angles are mostly marker noise in CMU data.
DEFAULT_EXCLUDED_JOINTS = ["root", "rfingers", "rthumb", "lfingers", "lthumb", "rtoes", "ltoes", "rhand", "lhand"]


@dataclasses.dataclass
class InputConfig:
    exclude_joints: list[str] = dataclasses.field(default_factory=lambda: list(DEFAULT_EXCLUDED_JOINTS))
    exclude_channels: list[str] = dataclasses.field(default_factory=list)  # "<joint>.<dof>" names
    # AMC angles are degrees; the kernels see radians.
    angle_scale: float = _ranged(math.pi / 180.0, Range(0, 1000, low_open=True))
    # Hz after downsampling (unless segmentation.downsample is set).
    processing_rate: float = _ranged(30.0, Range(1, 10000))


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
    check_config(config, source)
    return config


def load_config(path: str | os.PathLike | None) -> Config:
    """Reads a TOML configuration; None gives the defaults."""
    if path is None:
        return Config()
    path = os.fspath(path)
    return config_from_dict(read_toml(path, ConfigError), source=path)
