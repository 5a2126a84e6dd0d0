"""The streaming segmenter in ruptures' idiom:

    boundaries = primctl.Segmenter(frame_rate=120).fit(X).predict()

X is a (frames, channels) array; predict() gives the segments' ends as ruptures does (the frame where each
segment ends, exclusive, the last one len(X)), so ruptures.display(X, truth, predicted) draws them. The settings
are the [segmentation] table's (docs/segmentation.md), checked as a settings file's are."""

from __future__ import annotations

import numpy as np

from primctl import _core
from primctl.api import arguments
from primctl.api.hmm import NotFittedError
from primctl.config import SegmenterConfig, config_from_dict
from primctl.pipeline.segmentation import settings_for_channels

# What the segmenter takes from the data itself (the width of X, all its channels, unscaled).
_DERIVED = ("input_width", "channels", "channel_scale")
_FITTED = ("boundaries_", "n_samples_", "kernel_width_", "counters_")
SETTING_NAMES = tuple(f["name"] for f in _core.SegmenterSettings.fields() if f["name"] not in _DERIVED)


class Segmenter:
    """Kohlmorgen-Lemm segmentation of a multichannel signal (the C++ core's streaming segmenter, run over X).

    frame_rate: the rate of X in Hz; frames are averaged down to the [input] processing rate (30 Hz) unless
    downsample is given. settings: any of SETTING_NAMES (window_length, switch_cost, embedding_dimension, ...),
    checked as the [segmentation] table's. X: (frames, channels), or (frames,) for one channel; a frame with a
    value that is not finite is skipped or held as segmentation.invalid_frames says."""

    def __init__(self, frame_rate: float = 30.0, **settings):
        self._configure(frame_rate, settings)

    def _configure(self, frame_rate, settings: dict) -> None:
        if settings.get("downsample", 0) is None:  # None: as not given, frame_rate over the processing rate
            settings = {name: value for name, value in settings.items() if name != "downsample"}
        unknown = sorted(set(settings) - set(SETTING_NAMES))
        if unknown:
            raise ValueError(f"unknown segmenter settings {unknown} (known: {', '.join(SETTING_NAMES)})")
        arguments.frame_rate(frame_rate, "Segmenter()")
        # the columns of X have no joints' names: every one is used
        config = config_from_dict({"segmentation": settings, "input": {"exclude_joints": []}}, source="Segmenter()")
        # (each setting as the table holds it: a numpy number given is a Python one there)
        self.settings = {name: getattr(config.segmentation, name) for name in settings}
        self.frame_rate, self._config = frame_rate, config

    def get_params(self, deep: bool = True) -> dict:
        """frame_rate and every setting by name (deep: no estimator is nested here), as scikit-learn's; downsample
        is None unless given (frames are then averaged by frame_rate over the processing rate), so that
        Segmenter(**get_params()) and sklearn.base.clone() segment alike."""
        defaults = SegmenterConfig()
        return {"frame_rate": self.frame_rate,
                **{name: self.settings.get(name, None if name == "downsample" else getattr(defaults, name))
                   for name in SETTING_NAMES}}

    def set_params(self, **params) -> "Segmenter":
        """Changes frame_rate or settings, checked as the constructor's (a refused one changes nothing); the
        boundaries of an earlier fit() stay until the next."""
        frame_rate = params.pop("frame_rate", self.frame_rate)
        self._configure(frame_rate, {**self.settings, **params})
        return self

    def __repr__(self) -> str:
        """The parameters that differ from the defaults, as scikit-learn shows an estimator."""
        defaults = Segmenter().get_params()
        changed = [f"{name}={value!r}" for name, value in self.get_params().items() if value != defaults[name]]
        return f"Segmenter({', '.join(changed)})"

    def _core_settings(self, width: int) -> _core.SegmenterSettings:
        names = [f"x{k}" for k in range(width)]
        return settings_for_channels(names, float(self.frame_rate), self._config, 1.0, "X")

    def fit(self, X) -> "Segmenter":
        """Segments X (frames, channels); the boundaries are then boundaries_ (frames where a new segment
        starts) and predict()'s segment ends. A fit that fails leaves nothing of an earlier one."""
        for name in _FITTED:
            self.__dict__.pop(name, None)
        X = arguments.frames(X)
        segmenter = _core.Segmenter(self._core_settings(X.shape[1]))
        decided = segmenter.run(X)
        rest = segmenter.finish()
        self.boundaries_ = np.concatenate([decided, rest]).astype(np.int64)
        self.n_samples_ = len(X)
        self.kernel_width_ = segmenter.kernel_width
        self.counters_ = segmenter.counters
        return self

    def predict(self) -> list[int]:
        """The ends of the segments, ruptures' convention: increasing frame numbers, the last one len(X)."""
        if not hasattr(self, "boundaries_"):
            raise NotFittedError("this Segmenter has not segmented anything yet: call fit(X) first")
        return [int(b) for b in self.boundaries_] + [self.n_samples_]

    def fit_predict(self, X) -> list[int]:
        """fit(X).predict(): the ends of X's segments."""
        return self.fit(X).predict()
