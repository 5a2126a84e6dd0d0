import dataclasses

import pytest

from primctl import _core
from primctl.config import ConfigError, SegmenterConfig, load_config


def test_segmenter_config_mirrors_the_cpp_settings_field_by_field():
    assert [f.name for f in dataclasses.fields(SegmenterConfig)] == list(_core.segmenter_setting_names())


def test_defaults_come_from_the_cpp_struct():
    core = _core.SegmenterSettings()
    config = SegmenterConfig()
    for name in _core.segmenter_setting_names():
        value = getattr(core, name)
        expected = value.name if name == "invalid_frames" else value
        assert getattr(config, name) == expected, name


def test_to_core_round_trips_every_field():
    config = SegmenterConfig(input_width=7, channels=[1, 3], channel_scale=[2.0, 0.5], downsample=3,
                             embedding_dimension=3, embedding_delay=2, window_length=11, kept_windows=50,
                             kernel_width=0.7, kernel_width_scale=1.5, kernel_width_neighbours=4,
                             kernel_width_warmup=90, switch_cost=3.25, max_decision_lag=77, invalid_frames="hold")
    core = config.to_core()
    for field in dataclasses.fields(config):
        got = getattr(core, field.name)
        assert (got.name if field.name == "invalid_frames" else got) == getattr(config, field.name)


def test_toml_values_are_applied(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[segmentation]\nwindow_length = 45\nswitch_cost = 2\n[input]\nprocessing_rate = 40\n")
    config = load_config(path)
    assert config.segmentation.window_length == 45
    assert config.segmentation.switch_cost == 2.0
    assert config.input.processing_rate == 40.0
    assert config.explicit == {"segmentation": {"window_length", "switch_cost"}, "input": {"processing_rate"}}


@pytest.mark.parametrize("text, needle", [
    ("[segmentation]\nwindow_lenght = 3\n", "segmentation.window_lenght is not a setting"),
    ("[segmentation]\nwindow_length = 'long'\n", "segmentation.window_length must be int, got 'long'"),
    ("[segmentation]\nchannels = [1, 2]\n", "segmentation.channels is derived from the recording"),
    ("[segmentaton]\n", "unknown table [segmentaton]"),
    ("[input]\nexclude_joints = ['root', 3]\n", "input.exclude_joints[1] must be str, got 3"),
    ("[segmentation\n", "not valid TOML"),
])
def test_bad_configuration_names_file_and_field(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as error:
        load_config(path)
    assert str(path) in str(error.value)
    assert needle in str(error.value)


def test_invalid_value_is_reported_by_the_core_with_the_number():
    settings = _core.SegmenterSettings()  # built directly: SegmenterConfig.to_core() refuses it first
    settings.input_width, settings.window_length = 3, 1
    with pytest.raises(ValueError, match=r"window_length = 1 is out of range \[2, 3000\]"):
        _core.Segmenter(settings)


def test_to_core_refuses_a_value_out_of_range_before_the_core_sees_it():
    with pytest.raises(ConfigError, match=r"segmentation.window_length = 1 is out of range \[2, 3000\]"):
        SegmenterConfig(input_width=3, window_length=1).to_core()


def test_every_numeric_setting_mirrored_from_the_core_has_the_core_s_range():
    # One definition: a field the C++ struct gains reaches the Python checks with its range, or this fails.
    from primctl.config import LearnerConfig, TreeConfig

    ranges = _core.setting_ranges()
    for table, section in (("segmentation", SegmenterConfig), ("tree", TreeConfig), ("learner", LearnerConfig)):
        for field in dataclasses.fields(section):
            core = ranges[table].get(field.name)
            if field.name in ("channels", "invalid_frames"):
                assert core is None
                continue
            assert core is not None, f"{table}.{field.name} has no range in the core"
            allowed = field.metadata["range"]
            assert (allowed.low, allowed.high, allowed.low_open, allowed.high_open) == \
                (core.min, core.max, core.min_open, core.max_open)
