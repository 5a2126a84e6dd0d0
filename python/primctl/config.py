"""Configuration: defined once, read from TOML.

`SegmenterConfig`, `TreeConfig`, `LearnerConfig`, `IkConfig` and `CalibrationConfig` are made from the core's
settings structs: each has one field per field of the struct's table (PRIMCTL_SETTINGS_TABLE next to the struct in
cpp/include/primctl/...: name, type, default, allowed range and meaning), which the bindings expose (fields()), so
that a field the core gains reaches the configuration, its checks and primd without being written again.
`InputConfig` says how a recording becomes the segmenter's input: which channels, in which units, at which rate.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
from typing import Any

from primctl import _core
from primctl.tomlfile import read_toml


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


def _core_range(found) -> Range | None:
    return None if found is None else Range(found.min, found.max, found.min_open, found.max_open)


def _mirrors(settings_class):
    """Makes the decorated class a dataclass with the fields of a core settings struct (settings_class.fields():
    name, type, default, allowed range, choices and doc, in declaration order; nested tables are tables of their
    own here), and to_core(). The range (for a list, of each entry) goes in the field's metadata."""

    def make(cls):
        annotations = {}
        for f in settings_class.fields():
            if f["type"] == "table":
                continue
            annotations[f["name"]] = f["type"]
            metadata = {"doc": f["doc"]}
            if f["range"] is not None:
                metadata["range"] = _core_range(f["range"])
            if f["choices"] is not None:
                metadata["choices"] = dict(f["choices"])
            default = f["default"]
            if isinstance(default, list):
                setattr(cls, f["name"], dataclasses.field(default_factory=lambda v=default: list(v), metadata=metadata))
            else:
                setattr(cls, f["name"], dataclasses.field(default=default, metadata=metadata))
        cls.__annotations__ = annotations
        cls.core_settings = settings_class
        cls.to_core = _to_core
        return dataclasses.dataclass(cls)

    return make


def _to_core(self, **tables):
    """The core's settings struct of these values, after the range checks; `tables` gives the nested tables
    (LearnerConfig: segmentation=, tree=, recognition=), every one of them."""
    table = self.core_settings.table
    nested = {f["name"] for f in self.core_settings.fields() if f["type"] == "table"}
    if set(tables) != nested:
        raise TypeError(f"{type(self).__name__}.to_core() takes the tables {sorted(nested)}, got {sorted(tables)}")
    check_ranges(self, table)
    settings = self.core_settings()
    for field in dataclasses.fields(self):
        value = getattr(self, field.name)
        choices = field.metadata.get("choices")
        if choices is not None:
            _check_choices(self, table)
            value = choices[value]
        setattr(settings, field.name, value)
    for name, value in tables.items():
        setattr(settings, name, value)
    return settings


# Frame rates of a stream or a recording (Hz), and the rate it is processed at.
STREAM_RATES = Range(1, 10000)


def _ranged(default, allowed: Range):
    return dataclasses.field(default=default, metadata={"range": allowed})


@_mirrors(_core.SegmenterSettings)
class SegmenterConfig:
    """The C++ segmentation::SegmenterSettings (cpp/include/primctl/segmentation/segmenter.hpp)."""


@_mirrors(_core.TreeSettings)
class TreeConfig:
    """The C++ clustering::TreeSettings (cpp/include/primctl/clustering/primitive_tree.hpp)."""


@_mirrors(_core.RecognitionSettings)
class RecognitionConfig:
    """The C++ engine::RecognitionSettings (cpp/include/primctl/engine/recognizer.hpp): recognition while moving."""


@_mirrors(_core.IkSettings)
class IkConfig:
    """The C++ kinematics::IkSettings (cpp/include/primctl/kinematics/marker_ik.hpp): the marker IK."""


@_mirrors(_core.CalibrationSettings)
class CalibrationConfig:
    """The C++ kinematics::CalibrationSettings (cpp/include/primctl/kinematics/calibration.hpp)."""


@_mirrors(_core.RetargetSettings)
class RetargetConfig:
    """The C++ kinematics::RetargetSettings (cpp/include/primctl/kinematics/retarget.hpp): retargeting to a robot
    (--robot); frame_rate is the recording's."""


@_mirrors(_core.LearnerSettings)
class LearnerConfig:
    """The C++ engine::LearnerSettings' own fields (cpp/include/primctl/engine/learner.hpp); its segmentation, tree
    and recognition are the tables above: to_core(segmentation=..., tree=..., recognition=...)."""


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


def check_rules(section, table: str, source: str | None = None) -> None:
    """ConfigError for the first rule between fields of `section` (a core table's dataclass) that it breaks: the
    core's rules (PRIMCTL_SETTINGS_RULES, through rules()), e.g. "tree.max_exemplars = 3 must be >=
    tree.min_group_size = 5"."""
    prefix = f"{source}: " if source else ""
    for rule in section.core_settings.rules():
        value, bound = getattr(section, rule["name"]), getattr(section, rule["at_least"])
        if not value >= bound:
            raise ConfigError(f"{prefix}{table}.{rule['name']} = {_value_text(value)} must be >= "
                              f"{table}.{rule['at_least']} = {_value_text(bound)}")


def check_config(config: "Config", source: str | None = None) -> None:
    """Every setting in its range, and the settings that bound each other in order (as the core requires)."""
    for table in _TABLES:  # the derived fields are filled (and checked) when a recording is known: to_core()
        check_ranges(getattr(config, table), table, source, skip=_DERIVED_FIELDS.get(table, ()))
    for table in _TABLES:
        if hasattr(getattr(config, table), "core_settings"):
            check_rules(getattr(config, table), table, source)
        _check_choices(getattr(config, table), table, source)


def _check_choices(values, table: str, source: str | None = None) -> None:
    """The settings with a list of choices (segmentation.invalid_frames) hold one of them."""
    for field in dataclasses.fields(values):
        choices = field.metadata.get("choices")
        if choices is not None and getattr(values, field.name) not in choices:
            raise ConfigError(f"{source + ': ' if source else ''}{table}.{field.name} must be one of "
                              f"{sorted(choices)}, got {getattr(values, field.name)!r}")


# Joints left out of the segmenter's input by default: the root (global position and heading say where the
# person is, not what they do) and the small end joints whose angles are mostly marker noise in CMU data.
DEFAULT_EXCLUDED_JOINTS = ["root", "rfingers", "rthumb", "lfingers", "lthumb", "rtoes", "ltoes", "rhand", "lhand"]


@dataclasses.dataclass
class InputConfig:
    exclude_joints: list[str] = dataclasses.field(default_factory=lambda: list(DEFAULT_EXCLUDED_JOINTS))
    exclude_channels: list[str] = dataclasses.field(default_factory=list)  # "<joint>.<dof>" names
    # AMC angles are degrees; the kernels see radians.
    angle_scale: float = _ranged(math.pi / 180.0, Range(0, 1000, low_open=True))
    # Hz after resampling, down or up (unless segmentation.downsample is set).
    processing_rate: float = _ranged(30.0, STREAM_RATES)


@dataclasses.dataclass
class Config:
    input: InputConfig = dataclasses.field(default_factory=InputConfig)
    segmentation: SegmenterConfig = dataclasses.field(default_factory=SegmenterConfig)
    tree: TreeConfig = dataclasses.field(default_factory=TreeConfig)
    recognition: RecognitionConfig = dataclasses.field(default_factory=RecognitionConfig)
    learner: LearnerConfig = dataclasses.field(default_factory=LearnerConfig)
    ik: IkConfig = dataclasses.field(default_factory=IkConfig)
    calibration: CalibrationConfig = dataclasses.field(default_factory=CalibrationConfig)
    retarget: RetargetConfig = dataclasses.field(default_factory=RetargetConfig)
    # Fields the file set explicitly, per table (a default is not an explicit choice).
    explicit: dict[str, set[str]] = dataclasses.field(default_factory=dict)


# Filled from the recording and the [input] table, never written by hand.
_DERIVED_SEGMENTER_FIELDS = {"input_width", "channels", "channel_scale"}
DERIVED_TREE_FIELDS = {"mirror_of", "mirror_sign"}  # (the skeleton's or names' map: pipeline.segmentation.with_mirror)
_DERIVED_FIELDS = {"segmentation": _DERIVED_SEGMENTER_FIELDS, "tree": DERIVED_TREE_FIELDS, "retarget": {"frame_rate"}}
_TABLES = {"input": InputConfig, "segmentation": SegmenterConfig, "tree": TreeConfig,
           "recognition": RecognitionConfig, "learner": LearnerConfig, "ik": IkConfig,
           "calibration": CalibrationConfig, "retarget": RetargetConfig}


def _check_type(where: str, value: Any, annotation: str) -> Any:
    """The value as the setting's type: an int for "int" (a Python or numpy integer, as a dict built in Python may
    hold), a float for "float" (any real number), a list of them; a bool is no number."""
    kinds = {"int": (numbers.Integral, int), "float": (numbers.Real, float), "str": (str, str)}
    if annotation.startswith("list["):
        if not isinstance(value, list):
            raise ConfigError(f"{where} must be {annotation}, got {value!r}")
        kind, convert = kinds[annotation[5:-1]]
        for k, entry in enumerate(value):
            if isinstance(entry, bool) or not isinstance(entry, kind):
                raise ConfigError(f"{where}[{k}] must be {annotation[5:-1]}, got {entry!r}")
        return [convert(entry) for entry in value]
    kind, convert = kinds[annotation]
    if isinstance(value, bool) or not isinstance(value, kind):
        raise ConfigError(f"{where} must be {annotation}, got {value!r}")
    return convert(value)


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
            if key in _DERIVED_FIELDS.get(table, ()):
                raise ConfigError(f"{where} is derived from the recording's channels; tree.mirror = 0 compares "
                                  f"segments as they are only" if table == "tree" else
                                  f"{where} is derived from the recording and [input]; set [input] instead")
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
