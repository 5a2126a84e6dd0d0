"""The segmenter through the bindings: fast distances against a numpy reference, stream handling, files."""

import copy

import numpy as np
import pytest

from primctl import _core
from primctl.config import Config
from primctl.mocap import read_amc
from primctl.pipeline.segmentation import segment_motion, segmenter_settings


def naive_distance(points, a, b, window, sigma):
    """[S_aa - 2 S_ab + S_bb] / W^2 straight from the definition (points: (n, D))."""
    def block(x, y):
        diff = points[x - window + 1:x + 1, None, :] - points[None, y - window + 1:y + 1, :]
        return np.exp(-(diff ** 2).sum(-1) / (4 * sigma ** 2)).sum()
    return (block(a, a) - 2 * block(a, b) + block(b, b)) / window ** 2


def test_window_distances_match_naive_reference():
    rng = np.random.default_rng(7)
    points = np.cumsum(rng.normal(0, 0.3, size=(120, 4)), axis=0)
    settings = _core.WindowDistancesSettings()
    settings.dimension, settings.window_length, settings.kept_windows, settings.kernel_width = 4, 6, 10, 0.9
    distances = _core.WindowDistances(settings)
    for t, point in enumerate(points):
        distances.push(point)
        got = distances.distances()
        expected = [naive_distance(points, t, t - lag, 6, 0.9) for lag in range(len(got))]
        np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-13)
    assert distances.windows_seen == 115


def test_log_density_scale_is_the_papers_normalisation():
    settings = _core.WindowDistancesSettings()
    settings.dimension, settings.window_length, settings.kept_windows, settings.kernel_width = 3, 4, 2, 0.5
    distances = _core.WindowDistances(settings)
    assert distances.log_density_scale == pytest.approx(-1.5 * np.log(4 * np.pi * 0.25))


def _piecewise(n=1600, length=400, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None]
    freq = np.array([0.35, 0.8, 0.5, 1.2])[(t // length) % 4]
    return np.sin(freq * t * np.arange(1, 4)) + rng.normal(0, 0.02, size=(n, 3))


def _settings(width=3):
    s = _core.SegmenterSettings()
    s.input_width, s.window_length, s.kept_windows, s.kernel_width_warmup, s.switch_cost = width, 30, 150, 80, 2.0
    return s


def test_run_equals_frame_by_frame_steps():
    frames = _piecewise()
    batch = _core.Segmenter(_settings())
    together = list(batch.run(frames)) + list(batch.finish())
    single = _core.Segmenter(_settings())
    one_by_one = []
    for frame in frames:
        decided, _ = single.step(frame)
        one_by_one.extend(decided)
    one_by_one.extend(single.finish())
    assert together == one_by_one
    assert len(together) >= 3


def test_changes_of_motion_are_found():
    boundaries = np.array(list(_core.Segmenter(_settings()).run(_piecewise())) + [])
    segmenter = _core.Segmenter(_settings())
    boundaries = np.concatenate([segmenter.run(_piecewise()), segmenter.finish()])
    for change in (400, 800, 1200):
        assert np.min(np.abs(boundaries - change)) <= 30, (change, boundaries)


def test_wrong_frame_width_names_both_sizes():
    segmenter = _core.Segmenter(_settings())
    with pytest.raises(ValueError, match="frame has 4 values, the segmenter expects 3"):
        segmenter.step(np.zeros(4))
    with pytest.raises(ValueError, match="frame has 5 values, the segmenter expects 3"):
        segmenter.run(np.zeros((10, 5)))


def test_nan_frames_are_skipped_and_counted_without_changing_boundaries():
    clean = _piecewise()
    dirty = clean.copy()
    dirty[::37, 1] = np.nan
    dirty[5::41, 2] = np.inf
    bad = ~np.isfinite(dirty).all(axis=1)
    a, b = _core.Segmenter(_settings()), _core.Segmenter(_settings())
    kept = np.flatnonzero(~bad)
    expected = np.concatenate([a.run(clean[kept]), a.finish()])
    got = np.concatenate([b.run(dirty), b.finish()])
    np.testing.assert_array_equal(got, kept[expected])
    assert b.counters.invalid_frames == bad.sum()


def test_stream_shorter_than_a_window_has_no_boundary():
    segmenter = _core.Segmenter(_settings())
    assert len(segmenter.run(_piecewise(20))) == 0
    assert len(segmenter.finish()) == 0


def test_real_recording_is_covered_by_segments(cmu):
    motion = read_amc(cmu / "86_01.amc.gz")
    result = segment_motion(motion, Config())
    segments = result.segments()
    assert segments[0][0] == 0 and segments[-1][1] == len(motion)
    assert all(end == start for (_, end), (start, _) in zip(segments[:-1], segments[1:]))
    assert 3 <= len(segments) <= len(motion) // 30  # something between no segmentation and noise
    assert result.counters["frames"] == len(motion)
    assert result.kernel_width > 0


def test_a_recording_that_starts_standing_still_is_segmented_as_the_recording(cmu):
    # 86_01 after 7 s of its first pose held with 0.1 degree of noise, as a demonstrator standing before moving
    # or a capture's calibration pose: the rule of thumb over the first points measured that noise (a width of
    # 0.011 against 1.5) and not one boundary was found in the 38 s of motion that followed.
    motion = read_amc(cmu / "86_01.amc.gz")
    alone = segment_motion(motion, Config())
    still = int(7 * motion.frame_rate)
    held = copy.copy(motion)
    noise = np.random.default_rng(0).normal(0.0, 0.1, (still, motion.frames.shape[1]))
    held.frames = np.concatenate([np.repeat(motion.frames[:1], still, axis=0) + noise, motion.frames])
    result = segment_motion(held, Config())
    assert result.kernel_width == pytest.approx(alone.kernel_width, rel=0.3)
    inside = [b for b in result.boundaries if b > still + motion.frame_rate // 2]
    assert 0.7 * len(alone.boundaries) <= len(inside) <= 1.5 * len(alone.boundaries)


def test_a_recording_that_starts_standing_still_longer_than_the_held_points_is_segmented_as_the_recording(cmu):
    # 86_01 after 80 s of its first pose (0.1 degree of noise): more than the segmenter holds while it waits for
    # motion (2000 points more than the 200 of the rule, 67 s at 30 Hz). The rule then took the held points,
    # all still: a width of 0.010 against 1.5, and no boundary in the 38 s of motion.
    motion = read_amc(cmu / "86_01.amc.gz")
    still = int(80 * motion.frame_rate)
    held = copy.copy(motion)
    noise = np.random.default_rng(0).normal(0.0, 0.1, (still, motion.frames.shape[1]))
    held.frames = np.concatenate([np.repeat(motion.frames[:1], still, axis=0) + noise, motion.frames])
    seven = copy.copy(motion)
    seven.frames = held.frames[still - int(7 * motion.frame_rate):]
    shorter = segment_motion(seven, Config())
    result = segment_motion(held, Config())
    assert result.kernel_width == pytest.approx(shorter.kernel_width, rel=1e-9)
    # The same boundaries in the motion as after 7 s of standing, at the same places in it.
    moved = still - int(7 * motion.frame_rate)
    assert [b - moved for b in result.boundaries] == list(shorter.boundaries)
    segmenter = _core.Segmenter(segmenter_settings(held, Config()))
    segmenter.run(np.ascontiguousarray(held.frames))
    assert segmenter.still_points_passed > 0 and segmenter.kernel_width_points == 200


def test_mocap_settings_select_channels_and_rate(cmu):
    motion = read_amc(cmu / "86_01.amc.gz")
    settings = segmenter_settings(motion, Config())
    names = [motion.channel_names[k] for k in settings.channels]
    assert not any(name.startswith(("root.", "lfingers.", "rtoes.")) for name in names)
    assert "lfemur.rx" in names
    assert settings.downsample == 4  # 120 fps -> 30 Hz
    assert settings.channel_scale[0] == pytest.approx(np.pi / 180)


def test_preprocess_is_what_the_segmenter_sees():
    frames = np.arange(24, dtype=float).reshape(8, 3)
    frames[2, 0] = np.nan
    s = _settings()
    s.downsample, s.channels = 2, [0, 2]
    processed, sources = _core.preprocess(frames, s)
    np.testing.assert_array_equal(sources, [0, 2, 4, 6])
    np.testing.assert_allclose(processed[0], [1.5, 3.5])
    np.testing.assert_allclose(processed[1], [9.0, 11.0])  # frame 2 skipped, frame 3 alone
