import dataclasses
import os
import subprocess

import pytest

from primctl import _core
from primctl.config import ConfigError, SegmenterConfig, load_config

CORE_FIELDS = [f["name"] for f in _core.SegmenterSettings.fields()]


def test_segmenter_config_mirrors_the_cpp_settings_field_by_field():
    assert [f.name for f in dataclasses.fields(SegmenterConfig)] == CORE_FIELDS


def test_defaults_come_from_the_cpp_struct():
    core = _core.SegmenterSettings()
    config = SegmenterConfig()
    for name in CORE_FIELDS:
        value = getattr(core, name)
        expected = value.name if name == "invalid_frames" else value
        assert getattr(config, name) == expected, name


def test_to_core_round_trips_every_field():
    from primctl.config import TreeConfig

    for section in (SegmenterConfig, TreeConfig):
        config = section(**{f.name: _other_value(f) for f in dataclasses.fields(section) if "list" not in f.type})
        if section is SegmenterConfig:
            config.input_width, config.channels, config.channel_scale = 7, [1, 3], [2.0, 0.5]
        core = config.to_core()
        for field in dataclasses.fields(config):
            got = getattr(core, field.name)
            assert (got.name if "choices" in field.metadata else got) == getattr(config, field.name), field.name


def test_learner_config_to_core_takes_its_nested_tables():
    from primctl.config import LearnerConfig, RecognitionConfig, TreeConfig

    segmentation, tree = SegmenterConfig(input_width=3).to_core(), TreeConfig(tightness=0.3).to_core()
    recognition = RecognitionConfig(max_leaves=5).to_core()
    core = LearnerConfig(max_segment_frames=77).to_core(segmentation=segmentation, tree=tree, recognition=recognition)
    assert (core.max_segment_frames, core.segmentation.input_width, core.tree.tightness,
            core.recognition.max_leaves) == (77, 3, 0.3, 5)
    with pytest.raises(TypeError,
                       match=r"takes the tables \['recognition', 'segmentation', 'tree'\], got \['tree'\]"):
        LearnerConfig().to_core(tree=tree)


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
    from primctl.config import CalibrationConfig, IkConfig, LearnerConfig, RecognitionConfig, TreeConfig

    ranges = _core.setting_ranges()
    for table, section in (("segmentation", SegmenterConfig), ("tree", TreeConfig),
                           ("recognition", RecognitionConfig), ("learner", LearnerConfig), ("ik", IkConfig),
                           ("calibration", CalibrationConfig)):
        for field in dataclasses.fields(section):
            core = ranges[table].get(field.name)
            if field.name in ("channels", "invalid_frames"):
                assert core is None
                continue
            assert core is not None, f"{table}.{field.name} has no range in the core"
            allowed = field.metadata["range"]
            assert (allowed.low, allowed.high, allowed.low_open, allowed.high_open) == \
                (core.min, core.max, core.min_open, core.max_open)


# --- One field table per settings struct (PRIMCTL_SETTINGS_TABLE next to each C++ struct): everything below follows
# from it, and these tests check that it does, so that a field cannot reach one place and miss another.

SETTINGS_CLASSES = (_core.SegmenterSettings, _core.TreeSettings, _core.RecognitionSettings, _core.LearnerSettings,
                    _core.GenerationSettings, _core.IkSettings, _core.CalibrationSettings)


def _walk(settings_class):
    """(key "<table>.<name>", field) for every field of a core settings struct, nested tables under their own
    name, in the order primd's configuration lists them."""
    for field in settings_class.fields():
        if field["type"] == "table":
            yield from _walk(type(getattr(settings_class(), field["name"])))
        else:
            yield f"{settings_class.table}.{field['name']}", field


def test_the_bindings_expose_exactly_the_field_table():
    for settings_class in SETTINGS_CLASSES:
        properties = [name for name, value in vars(settings_class).items() if isinstance(value, property)]
        assert properties == [f["name"] for f in settings_class.fields()], settings_class.table
        defaults = settings_class()
        for f in settings_class.fields():
            value = getattr(defaults, f["name"])
            if f["choices"] is not None:
                assert f["choices"][f["default"]] == value
            elif f["type"] != "table":
                assert f["default"] == value, f["name"]
        ranges = _core.setting_ranges()[settings_class.table]
        assert sorted(ranges) == sorted(f["name"] for f in settings_class.fields() if f["range"] is not None)


def test_the_dataclasses_are_the_field_tables():
    from primctl.config import CalibrationConfig, IkConfig, LearnerConfig, RecognitionConfig, TreeConfig

    for section in (SegmenterConfig, TreeConfig, RecognitionConfig, LearnerConfig, IkConfig, CalibrationConfig):
        table = [f for f in section.core_settings.fields() if f["type"] != "table"]
        fields = dataclasses.fields(section)
        assert [f.name for f in fields] == [f["name"] for f in table]
        for field, core in zip(fields, table):
            assert field.type == core["type"]
            default = field.default_factory() if field.default is dataclasses.MISSING else field.default
            assert default == core["default"], field.name
            assert field.metadata["doc"] == core["doc"]
            assert ("range" in field.metadata) == (core["range"] is not None), field.name


def test_the_rules_between_fields_are_the_core_s_and_refused_at_load_time_naming_both_fields(tmp_path):
    # Written once, beside TreeSettings' table (PRIMCTL_SETTINGS_RULES): each rule broken in a TOML file is refused
    # naming both fields and their values, and the core refuses the same settings.
    from primctl.config import TreeConfig

    for settings_class in SETTINGS_CLASSES:
        names = {f["name"] for f in settings_class.fields()}
        for rule in settings_class.rules():
            assert {rule["name"], rule["at_least"]} <= names, (settings_class.table, rule)
    rules = [(rule["name"], rule["at_least"]) for rule in _core.TreeSettings.rules()]
    assert rules == [("max_exemplars", "min_group_size"), ("max_kept_exemplars", "max_exemplars")]
    for name, bound in rules:
        values = {name: 30, bound: 40}  # each within its range, in the wrong order
        path = tmp_path / f"{name}.toml"
        path.write_text("[tree]\n" + "".join(f"{key} = {value}\n" for key, value in values.items()))
        with pytest.raises(ConfigError) as error:
            load_config(path)
        assert str(error.value) == f"{path}: tree.{name} = 30 must be >= tree.{bound} = 40"
        with pytest.raises(ValueError, match=rf"^{name} \(30\) must be >= {bound} \(40\)$"):
            _core.PrimitiveTree(TreeConfig(**values).to_core())


def test_the_engine_configuration_spells_out_every_field_of_every_table():
    from primctl.live.engine_config import engine_config_text

    text = engine_config_text(_core.LearnerSettings(), "joints")
    tables = ("segmentation", "tree", "recognition", "learner")
    keys = [line.split(" = ")[0] for line in text.splitlines() if line.split(".")[0] in tables]
    assert keys == [key for key, _ in _walk(_core.LearnerSettings)]


def _other_value(field):
    """An allowed value other than the dataclass field's default (floats without a short binary form, so that
    they are seen to cross the files exactly)."""
    default = field.default_factory() if field.default is dataclasses.MISSING else field.default
    if "choices" in field.metadata:
        return next(name for name in sorted(field.metadata["choices"]) if name != default)
    allowed = field.metadata["range"]
    if field.type == "int":
        candidates = [default + 1, default - 1]
    else:
        candidates = [default * 1.1 + 0.1, (allowed.low + allowed.high) / 3, (allowed.low + default) / 2]
    return next(value for value in candidates if value in allowed)


def _primd_settings(config_text, tmp_path):
    from primctl.live.engine_config import primd_executable

    program = os.path.join(os.path.dirname(primd_executable()), "primd-settings")
    if not os.path.exists(program):
        pytest.skip("primd-settings is not built (PRIMCTL_BUILD_ENGINE=OFF)")
    path = tmp_path / "primd.conf"
    path.write_text(config_text)
    return subprocess.run([program, str(path)], capture_output=True, text=True, timeout=60)


def _parsed(text: str, kind: str):
    if kind.startswith("list["):
        return [_parsed(item, kind[5:-1]) for item in text.split(",") if item]
    return {"int": int, "float": float, "str": str}[kind](text)


def _non_default_config(tmp_path):
    """A TOML file that sets every settable field of every table to an allowed value other than its default,
    and the Config it reads as."""
    from primctl.config import _DERIVED_FIELDS, _TABLES

    lines, values = [], {}
    for table, section in _TABLES.items():
        if table == "retarget":
            continue  # not the engine's: recordings are retargeted before the learner (tests/py/test_retarget.py)
        lines.append(f"[{table}]")
        for field in dataclasses.fields(section):
            if table == "input":
                continue  # below: they decide the derived segmentation fields
            if field.name in _DERIVED_FIELDS.get(table, ()):
                continue
            value = _other_value(field)
            values[f"{table}.{field.name}"] = value
            lines.append(f"{field.name} = {value!r}" if not isinstance(value, str) else f"{field.name} = '{value}'")
        if table == "input":
            lines.append("exclude_joints = ['root', 'lhand', 'rhand']")
    path = tmp_path / "every.toml"
    path.write_text("\n".join(lines) + "\n")
    return load_config(path), values


def test_every_field_of_a_toml_file_arrives_unchanged_in_the_engine_primd_runs(tmp_path):
    # TOML -> Config -> the settings `primctl start` gives primd -> primd's configuration file -> primd's reader
    # -> its learner and IK -> printed back (primd-settings): every field, none left at its default (the
    # [calibration] table is primctl calibrate's, offline).
    from primctl import data
    from primctl.live.engine_config import engine_config_text
    from primctl.sources import MarkerOptions, Recording
    from primctl.live.controller import engine_settings

    config, values = _non_default_config(tmp_path)
    values = {key: value for key, value in values.items() if not key.startswith("calibration.")}
    markers = MarkerOptions(virtual=True)
    settings, kind, body = engine_settings(Recording(data.recording("86_01"), markers, body=markers.body()), config)
    assert kind == "markers"
    result = _primd_settings(engine_config_text(settings, kind, body=body, ik=config.ik.to_core()), tmp_path)
    assert result.returncode == 0, result.stderr
    printed = dict(line.split(" = ", 1) for line in result.stdout.splitlines())
    fields = dict(_walk(_core.LearnerSettings)) | dict(_walk(_core.IkSettings))
    assert list(printed) == list(fields)  # every field of every table, nothing else
    derived = {f"segmentation.{name}": getattr(settings.segmentation, name)
               for name in ("input_width", "channels", "channel_scale")}
    assert 0 < len(derived["segmentation.channels"]) < derived["segmentation.input_width"]
    # tree.mirror moved off its default (1) to 0: the tree is given no mirror map (test_mirror.py: with it, the one
    # of the channels kept).
    assert values["tree.mirror"] == 0
    for name in ("mirror_of", "mirror_sign"):
        assert list(getattr(settings.tree, name)) == [] and _parsed(printed[f"tree.{name}"], fields[f"tree.{name}"][
            "type"]) == [], printed[f"tree.{name}"]
        values.pop(f"tree.{name}", None)
    fields = {key: field for key, field in fields.items() if key not in ("tree.mirror_of", "tree.mirror_sign")}
    assert set(values) | set(derived) == set(fields)
    for key, expected in {**values, **derived}.items():
        got = _parsed(printed[key], fields[key]["type"])
        assert got == expected and type(got) is type(expected), (key, printed[key], expected)
        assert got != fields[key]["default"], key


def test_every_retarget_field_arrives_in_an_engine_on_a_robot(tmp_path):
    # TOML [retarget] -> Config -> the settings `primctl start --robot` gives primd -> primd's reader -> printed
    # back: every field, none left at its default, frame_rate the recording's.
    from primctl import data
    from primctl.config import _TABLES
    from primctl.kinematics.robots import load_robot
    from primctl.live.controller import engine_settings, model_file
    from primctl.live.engine_config import engine_config_text
    from primctl.pipeline.retarget import human_motion, learned_channels, retarget_settings
    from primctl.sources import MarkerOptions, Recording

    values = {f"retarget.{f.name}": _other_value(f) for f in dataclasses.fields(_TABLES["retarget"])
              if f.name != "frame_rate"}
    path = tmp_path / "retarget.toml"
    path.write_text("[retarget]\n" + "".join(f"{key.split('.')[1]} = {value!r}\n" for key, value in values.items()))
    config = load_config(path)
    g1 = load_robot("g1")
    recording = Recording(data.recording("86_01"), MarkerOptions())
    settings, kind, body = engine_settings(recording, config, human_motion(recording).body, robot=g1)
    assert kind == "joints" and settings.segmentation.input_width == len(learned_channels(g1))
    text = engine_config_text(settings, kind, body=model_file(body, str(tmp_path)), robot=g1,
                              retarget=retarget_settings(config, recording.frame_rate))
    result = _primd_settings(text, tmp_path)
    assert result.returncode == 0, result.stderr
    printed = dict(line.split(" = ", 1) for line in result.stdout.splitlines())
    fields = dict(_walk(_core.RetargetSettings))
    assert [key for key in printed if key.startswith("retarget.")] == list(fields)
    assert _parsed(printed["retarget.frame_rate"], "float") == recording.frame_rate
    for key, expected in values.items():
        got = _parsed(printed[key], fields[key]["type"])
        assert got == expected and type(got) is type(expected) and got != fields[key]["default"], key


def test_primd_reads_every_field_it_is_given(tmp_path):
    # Without one of its lines primd refuses the configuration, naming the setting (lists may be left out: empty).
    from primctl.live.engine_config import engine_config_text

    settings = _core.LearnerSettings()
    settings.segmentation.input_width = 4
    text = engine_config_text(settings, "joints")
    assert _primd_settings(text, tmp_path).returncode == 0
    for key, field in _walk(_core.LearnerSettings):
        if field["type"].startswith("list["):
            continue
        kept = "".join(line + "\n" for line in text.splitlines() if not line.startswith(key + " = "))
        result = _primd_settings(kept, tmp_path)
        assert result.returncode == 2 and f"the setting '{key}' is missing" in result.stderr, (key, result.stderr)


@pytest.mark.parametrize("line, message", [
    ("segmentation.window_length = 1", "window_length = 1 is out of range [2, 3000]"),
    ("segmentation.invalid_frames = sometimes",
     "segmentation.invalid_frames must be one of 'skip', 'hold', got 'sometimes'"),
    ("segmentation.channels = 0,x", "segmentation.channels = '0,x': 'x' is not an integer"),
    ("segmentation.channel_scale = 1.5,2e", "segmentation.channel_scale = '1.5,2e': '2e' is not a number"),
    ("tree.min_group_size = 25", "max_exemplars (20) must be >= min_group_size (25)"),
])
def test_primd_refuses_a_bad_setting_naming_it(tmp_path, line, message):
    from primctl.live.engine_config import engine_config_text

    settings = _core.LearnerSettings()
    settings.segmentation.input_width = 4
    result = _primd_settings(engine_config_text(settings, "joints") + line + "\n", tmp_path)
    assert result.returncode == 2 and message in result.stderr, result.stderr


def test_a_joint_to_exclude_the_recording_does_not_have_is_refused_naming_it(tmp_path):
    # exclude_joints = ["lhumerous"] (a typo) was accepted and excluded nothing, while the same typo in
    # exclude_channels is refused. The default list, CMU's hands and feet, stays allowed on other skeletons.
    from conftest import run_primctl

    from primctl import data

    config = tmp_path / "c.toml"
    config.write_text('[input]\nexclude_joints = ["root", "lhumerous"]\n')
    report = tmp_path / "r.json"
    result = run_primctl("segment", data.recording("13_30"), "--config", config, "--report", report, check=False)
    assert result.returncode == 4, result.stderr
    assert "input.exclude_joints names joints" in result.stderr and "'lhumerous'" in result.stderr
    config.write_text('[input]\nexclude_joints = ["root", "lhumerus"]\n')
    run_primctl("segment", data.recording("13_30"), "--config", config, "--report", report)


def test_a_setting_outside_its_choices_is_refused_naming_the_file(tmp_path):
    # Checked only when the core's settings were made, without the file's name, unlike every other setting.
    path = tmp_path / "c.toml"
    path.write_text('[segmentation]\ninvalid_frames = "bogus"\n')
    with pytest.raises(ConfigError, match=rf"^{path}: segmentation.invalid_frames must be one of \['hold', 'skip'\], "
                                          r"got 'bogus'$"):
        load_config(path)


def test_recognition_buffers_beyond_the_ranges_are_refused_before_a_knowledge_base_is_made(tmp_path):
    # max_leaves x exemplars x starts x exemplar_frames warping values are allocated twice when learning starts:
    # [recognition] max_leaves = 1000, exemplars = 100, starts = 1000 asked for 1.5e10 of them (120 GB); it
    # failed with exit 6 after the new knowledge base had been made.
    from conftest import run_primctl

    from primctl import data

    config = tmp_path / "c.toml"
    config.write_text("[recognition]\nmax_leaves = 1000\nexemplars = 100\nstarts = 1000\n")
    kb = tmp_path / "k.db"
    result = run_primctl("learn", "--config", str(config), "--kb", str(kb), str(data.recording("86_01")), check=False)
    assert result.returncode == 4, result.stderr
    assert f"{config}: recognition.max_leaves = 1000 is out of range [0, 100]" in result.stderr
    assert not kb.exists()


@pytest.mark.parametrize("value", ["1e-320", "5e-324", "1e-13"])
def test_a_variance_floor_too_small_for_a_density_is_refused_naming_the_setting(tmp_path, value):
    # tree.variance_floor = 1e-320 (a subnormal, inside (0, 1e6]) left a segment with no finite likelihood under
    # its own model: learn stopped with "a training sequence is impossible under the current model", exit 6,
    # naming neither file nor setting.
    from conftest import run_primctl

    from primctl import data

    config = tmp_path / "c.toml"
    config.write_text(f'[input]\nexclude_joints = ["root", "rfingers", "lthumb"]\n[tree]\nvariance_floor = {value}\n')
    result = run_primctl("learn", "--config", str(config), str(data.recording("86_01")), check=False)
    assert result.returncode == 4, result.stderr
    assert f"{config}: tree.variance_floor = {float(value)!r} is out of range [1e-12, 1e+06]" in result.stderr
    from primctl.config import TreeConfig

    assert TreeConfig(variance_floor=1e-12).to_core().variance_floor == 1e-12
