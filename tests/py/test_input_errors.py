"""Issue 10: no input kills the command line with a traceback, silences it or loses what was learned.

Every known failure ends with one line 'primctl: ...' and the exit status of its kind (cli.EXIT_*); anything
else says 'internal error' and leaves its traceback in a log file; file names and file contents are shown
escaped; partly unusable input gives one warning line and the command goes on."""

import errno
import gzip
import json
import os
import signal
import sqlite3
import subprocess
import sys
import warnings

import numpy as np
import pytest

from conftest import REPO, run_primctl

from primctl import cli
from primctl.commands import knowledge
from primctl.config import ConfigError, load_config
from primctl.mocap import MocapFormatError, read_amc, read_asf, read_bvh
from primctl.mocap.errors import InputWarning
from primctl.printable import shown

CMU = REPO / "python/primctl/data/cmu"

BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.01
1 2 3 0 0 0 10 20 30
1 2 3 0 0 0 11 21 31
1 2 3 0 0 0 12 22 32
"""


def _console_lines(result):
    return [line for line in result.stderr.splitlines() if line.strip()]


def _assert_one_error_line(result, status, *needles):
    assert result.returncode == status, result.stderr
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout, result.stderr
    errors = [line for line in _console_lines(result) if line.startswith("primctl") and "warning:" not in line]
    assert len(errors) == 1, result.stderr
    for needle in needles:
        assert needle in errors[0], errors[0]
    return errors[0]


def run_env(*args, env=None, cwd=None):
    """primctl in its own process with extra environment variables (bytes arguments are kept as bytes)."""
    environment = dict(os.environ, **(env or {}))
    command = [os.fsencode(sys.executable), b"-m", b"primctl.cli",
               *(a if isinstance(a, bytes) else os.fsencode(str(a)) for a in args)]
    result = subprocess.run(command, capture_output=True, env=environment, cwd=cwd)
    result.stdout = result.stdout.decode("utf-8", "replace")
    result.stderr = result.stderr.decode("utf-8", "replace")
    return result


# -- the escaping helper

def test_shown_escapes_controls_and_bytes_that_are_not_utf8():
    assert shown("86_01.amc.gz") == "86_01.amc.gz"
    assert shown("é ü 日本") == "é ü 日本"
    assert shown("\x1b[31mred\x07") == "\\x1b[31mred\\x07"
    assert shown(b"a\xffb") == "a\\xffb"
    assert shown(os.fsdecode(b"x\xff.amc")) == "x\\xff.amc"
    assert shown("a\u202eb\nc") == "a\\u202eb\\x0ac"
    assert shown(shown("\x1b")) == shown("\x1b")  # already shown text is left as it is
    assert shown("abcdef", limit=3) == "abc..."


# -- B: inputs that gave tracebacks

def test_gzip_stream_cut_short_is_a_format_error(tmp_path):
    whole = (CMU / "86_01.amc.gz").read_bytes()
    cut = tmp_path / "cut.amc.gz"
    cut.write_bytes(whole[: len(whole) // 3])
    with pytest.raises(MocapFormatError, match="cut.amc.gz: the gzip stream is cut short"):
        read_amc(cut, find_asf=False)
    result = run_primctl("segment", cut, "--report", tmp_path / "r.json", check=False)
    _assert_one_error_line(result, cli.EXIT_INPUT, f"{cut}: the gzip stream is cut short")


def test_damaged_gzip_data_is_a_format_error(tmp_path):
    whole = bytearray((CMU / "86_01.amc.gz").read_bytes())
    whole[5000:5100] = bytes(100)
    bad = tmp_path / "bad.amc.gz"
    bad.write_bytes(bytes(whole))
    with pytest.raises(MocapFormatError, match="bad.amc.gz: "):
        read_amc(bad, find_asf=False)


def test_asf_name_without_a_value_names_file_and_line(tmp_path):
    text = (CMU / "86.asf").read_text()
    bad = tmp_path / "noname.asf"
    bad.write_text(text.replace("name lfemur", "name", 1))
    line = text[: text.index("name lfemur")].count("\n") + 1
    with pytest.raises(MocapFormatError, match=f"noname.asf:{line}: a bone's name line is 'name <bone>'"):
        read_asf(bad)


@pytest.mark.parametrize("unit", ["dgr", "degs", "radd", "gradians", "", "deg rad"])
def test_asf_angle_unit_that_is_neither_degrees_nor_radians_is_refused(tmp_path, unit):
    # 'angle dgr' (any word but deg...) was read as radians: every angle of its AMC scaled by 57.3.
    text = (CMU / "86.asf").read_text()
    bad = tmp_path / "unit.asf"
    bad.write_text(text.replace("angle deg", f"angle {unit}", 1))
    line = text[: text.index("angle deg")].count("\n") + 1
    with pytest.raises(MocapFormatError, match=f"unit.asf:{line}: '{f'angle {unit}'.strip()}': the angle unit is 'angle deg' "
                                               f"or 'angle rad'"):
        read_asf(bad)


@pytest.mark.parametrize("unit, degrees", [("DEG", True), ("Degree", True), ("degrees", True), ("rad", False),
                                           ("Radian", False), ("RADIANS", False)])
def test_asf_angle_unit_spellings(tmp_path, unit, degrees):
    # 86.asf's angles are degrees: said to be radians, they are read as radians and warned of as degree values.
    path = tmp_path / "unit.asf"
    path.write_text((CMU / "86.asf").read_text().replace("angle deg", f"angle {unit}", 1))
    if degrees:
        assert read_asf(path).angles_in_degrees is True
    else:
        with pytest.warns(InputWarning, match=r"unit.asf:8: the skeleton says its angles are radians"):
            assert read_asf(path).angles_in_degrees is False


@pytest.mark.parametrize("frame_time", ["nan", "0", "-0.01", "inf", "1e-300"])
def test_bvh_frame_time_must_give_a_usable_rate(tmp_path, frame_time):
    path = tmp_path / "t.bvh"
    path.write_text(BVH.replace("Frame Time: 0.01", f"Frame Time: {frame_time}"))
    with pytest.raises(MocapFormatError, match="t.bvh:18: "):
        read_bvh(path)


def test_a_bvh_frame_time_beyond_the_rates_is_said_in_a_sentence(tmp_path):
    # It said "Frame Time gives a frame rate; it 1e+300 Hz is out of range [0.1, 100000] Hz".
    path = tmp_path / "t.bvh"
    path.write_text(BVH.replace("Frame Time: 0.01", "Frame Time: 1e-300"))
    with pytest.raises(MocapFormatError) as refused:
        read_bvh(path)
    assert str(refused.value) == (f"{path}:18: Frame Time 1e-300 s is a frame rate of 1e+300 Hz, out of range "
                                  f"[0.1, 100000] Hz")


@pytest.mark.parametrize("edit, line, needle", [
    # Accepted before: the channels of "Hips" twice, the generate CSV's columns duplicated.
    (lambda t: t.replace("JOINT Chest", "JOINT Hips"), 6, "joint 'Hips' is declared twice (first on line 2)"),
    (lambda t: t.replace("    }\n  }\n}", "    }\n}", 1), 15, "the hierarchy leaves 1 '{' open"),
    (lambda t: t.replace("  }\n}", "  }\n}\n}", 1), 16, "a '}' closes nothing"),
    # Accepted before, each: two CHANNELS lines for Chest (its columns twice in generate's CSV), CHANNELS of an End
    # Site credited to Chest, a channel kind listed twice (two columns 'Hips.rz').
    (lambda t: t.replace("    CHANNELS 3 Zrotation Xrotation Yrotation\n",
                         "    CHANNELS 3 Zrotation Xrotation Yrotation\n" * 2), 10,
     "a second CHANNELS for joint 'Chest' (the first on line 9)"),
    (lambda t: t.replace("      OFFSET 0 5 0\n", "      OFFSET 0 5 0\n      CHANNELS 1 Zrotation\n"), 13,
     "CHANNELS in the End Site of line 10"),
    (lambda t: t.replace("Zposition Zrotation Xrotation", "Zposition Zrotation Zrotation"), 5,
     "joint 'Hips' lists channel Zrotation twice"),
    # Chest on one line was dropped without a word (its values read as the next joint's).
    (lambda t: t[: t.index("  JOINT")] + "  JOINT Chest { OFFSET 0 5 0 CHANNELS 3 Zrotation Xrotation Yrotation "
     "End Site { OFFSET 0 5 0 } }\n" + t[t.index("}\nMOTION"):], 6, "nothing follows a '{'"),
    (lambda t: t.replace("  JOINT Chest\n  {\n", "  JOINT Chest {  OFFSET 0 5 0\n"), 6, "nothing follows a '{'"),
    (lambda t: t.replace("      OFFSET 0 5 0\n    }", "      OFFSET 0 5 0 }"), 12, "shares a line with a '}'"),
    # No braces at all, a JOINT after the root's closing brace, a second ROOT: read as one skeleton before.
    (lambda t: "".join(line for line in t.splitlines(True) if line.strip() not in "{}"), 3,
     "ROOT Hips on line 2 is not followed by '{'"),
    (lambda t: t.replace("}\nMOTION", "}\nJOINT Neck\n{\n  OFFSET 0 1 0\n}\nMOTION"), 16,
     "JOINT outside every block"),
    (lambda t: t.replace("}\nMOTION", "}\nROOT Other\n{\n  OFFSET 0 1 0\n}\nMOTION"), 16,
     "a second ROOT (the first on line 2)"),
    (lambda t: t.replace("    }\n  }\n}", "    }\n  }\n  CHANNELS 1 Yrotation\n}"), 15,
     "CHANNELS of ROOT Hips (line 2) after its child on line 6"),
    (lambda t: t.replace("    End Site", "    End Site\n    {\n      JOINT Toe\n      {\n      }\n    }\n    End Site"),
     12, "JOINT inside the End Site of line 10"),
    (lambda t: t.replace("  JOINT Chest", "  JIONT Chest"), 6, "'JIONT' is not a BVH hierarchy keyword"),
    (lambda t: t.replace("  OFFSET 0 0 0", "  {"), 4, "a '{' that opens no ROOT, JOINT or End Site"),
])
def test_a_bvh_hierarchy_that_does_not_hold_together_is_refused(tmp_path, edit, line, needle):
    path = tmp_path / "h.bvh"
    path.write_text(edit(BVH))
    with pytest.raises(MocapFormatError) as error:
        read_bvh(path)
    assert f"h.bvh:{line}: " in str(error.value) and needle in str(error.value)


def test_a_bvh_hierarchy_refused_is_an_input_error_of_the_command_line(tmp_path):
    path = tmp_path / "twice.bvh"
    path.write_text(BVH.replace("    CHANNELS 3 Zrotation Xrotation Yrotation\n",
                                "    CHANNELS 3 Zrotation Xrotation Yrotation\n" * 2))
    result = run_primctl("segment", path, "--report", tmp_path / "r.json", check=False)
    _assert_one_error_line(result, cli.EXIT_INPUT, f"{path}:10: a second CHANNELS for joint 'Chest'")


def test_bvh_joint_names_with_spaces_and_named_end_sites_read(tmp_path):
    # 3ds Max Biped ("Bip01 L Thigh") and Blender ("Left Leg") write names with spaces: they were refused ("JOINT
    # takes one name, got 2"), and before that cut to their first word; "End Site Head_end" was refused too.
    path = tmp_path / "spaces.bvh"
    path.write_text(BVH.replace("JOINT Chest", "JOINT Bip01 Spine").replace("End Site", "End Site Chest_end"))
    motion = read_bvh(path)
    assert motion.joints == ["Hips", "Bip01 Spine"]
    assert motion.channel_names[6:] == ["Bip01 Spine.rz", "Bip01 Spine.rx", "Bip01 Spine.ry"]


def test_a_bvh_block_may_open_on_its_keyword_line(tmp_path):
    """'JOINT Chest {' (the '{' ending the keyword's line, as some exporters write it) reads as the usual layout."""
    usual, inline = tmp_path / "usual.bvh", tmp_path / "inline.bvh"
    usual.write_text(BVH)
    inline.write_text(BVH.replace("ROOT Hips\n{", "ROOT Hips {").replace("JOINT Chest\n  {", "JOINT Chest {")
                      .replace("End Site\n    {", "End Site {"))
    a, b = read_bvh(usual), read_bvh(inline)
    assert b.channel_names == a.channel_names and b.joints == ["Hips", "Chest"]
    assert np.array_equal(b.frames, a.frames) and b.frame_rate == a.frame_rate


def _small_c3d(path, frames=40):
    from primctl.mocap.c3d_file import write_c3d

    names = [f"M{k}" for k in range(4)]
    positions = np.random.default_rng(1).normal(size=(frames, len(names), 3))
    write_c3d(path, names, positions, 120.0)
    return names


def _read_c3d_quietly(path, names):
    from primctl.mocap.c3d_file import read_c3d

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        recording = read_c3d(path, names)
    return recording, [str(w.message) for w in caught]


@pytest.mark.parametrize("mutation", ["labels renamed", "labels type", "rate nan"])
def test_corrupt_c3d_parameters_are_a_format_error(tmp_path, mutation):
    import struct

    path = tmp_path / "take.c3d"
    names = _small_c3d(path)
    data = bytearray(path.read_bytes())
    if mutation == "labels renamed":  # POINT:LABELS missing: the c3d package fails with AttributeError
        at = data.index(b"LABELS")
        data[at:at + 6] = b"LABELX"
    elif mutation == "labels type":  # the LABELS parameter's element size made absurd
        at = data.index(b"LABELS")
        data[at + 8] = 0x7F
    else:  # the header's frame rate (float at word 11) as NaN
        data[20:24] = struct.pack("<f", float("nan"))
    path.write_bytes(bytes(data))
    with pytest.raises(MocapFormatError, match="take.c3d: "):
        _read_c3d_quietly(path, names)


def test_settings_out_of_range_are_refused_with_key_value_and_range(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text("[segmentation]\nwindow_length = 1000000000\n")
    with pytest.raises(ConfigError) as error:
        load_config(path)
    assert f"{path}: segmentation.window_length = 1000000000 is out of range [2, 3000]" == str(error.value)
    result = run_primctl("segment", CMU / "86_01.amc.gz", "--config", path, "--report", tmp_path / "r.json",
                         check=False)
    _assert_one_error_line(result, cli.EXIT_SETTINGS, "segmentation.window_length = 1000000000 is out of range")


@pytest.mark.parametrize("text, needle", [
    ("[input]\nprocessing_rate = 0\n", "input.processing_rate = 0.0 is out of range [1, 10000]"),
    ("[input]\nprocessing_rate = -30\n", "input.processing_rate = -30.0 is out of range [1, 10000]"),
    ("[input]\nprocessing_rate = nan\n", "input.processing_rate = nan is out of range"),
    ("[input]\nangle_scale = inf\n", "input.angle_scale = inf is out of range (0, 1000]"),
    ("[segmentation]\nkept_windows = 4000000000\n", "segmentation.kept_windows = 4000000000 is out of range"),
    ("[segmentation]\nembedding_dimension = 0\n", "segmentation.embedding_dimension = 0 is out of range"),
    ("[segmentation]\nswitch_cost = 1e308\n", "segmentation.switch_cost = 1e+308 is out of range"),
    ("[tree]\ntightness = 1.0\n", "tree.tightness = 1.0 is out of range (0, 1)"),
    ("[tree]\nsegment_states = 1000000\n", "tree.segment_states = 1000000 is out of range [1, 100]"),
    ("[tree]\nmax_nodes = 0\n", "tree.max_nodes = 0 is out of range [1, 100000]"),
    ("[tree]\nmin_group_size = 30\n", "tree.max_exemplars = 20 must be >= tree.min_group_size = 30"),
    ("[learner]\nmax_segment_frames = -1\n", "learner.max_segment_frames = -1 is out of range"),
])
def test_absurd_settings_are_refused_at_load_time(tmp_path, text, needle):
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as error:
        load_config(path)
    assert str(path) in str(error.value) and needle in str(error.value)


def test_every_numeric_setting_has_a_range():
    import dataclasses

    from primctl.config import Config

    for table in ("input", "segmentation", "tree", "recognition", "learner"):
        for field in dataclasses.fields(getattr(Config(), table)):
            if (table, field.name) == ("segmentation", "channels"):
                continue  # indices chosen from the recording, never read from a file (the core checks each < width)
            if field.type in ("int", "float", "list[int]", "list[float]"):
                assert field.metadata.get("range") is not None, f"{table}.{field.name}"


def test_processing_rate_zero_used_to_divide_by_zero(tmp_path):
    path = tmp_path / "z.toml"
    path.write_text("[input]\nprocessing_rate = 0\n")
    result = run_primctl("segment", CMU / "86_01.amc.gz", "--config", path, "--report", tmp_path / "r.json",
                         check=False)
    _assert_one_error_line(result, cli.EXIT_SETTINGS, "input.processing_rate = 0.0 is out of range")


def test_binary_settings_file_is_a_settings_error(tmp_path):
    path = tmp_path / "bin.toml"
    path.write_bytes(b"\x88\x00\xff\xfe binary")
    with pytest.raises(ConfigError, match="bin.toml: not valid TOML \\(not UTF-8 text: byte 0x88 at offset 0\\)"):
        load_config(path)
    result = run_primctl("segment", CMU / "86_01.amc.gz", "--config", path, "--report", tmp_path / "r.json",
                         check=False)
    _assert_one_error_line(result, cli.EXIT_SETTINGS, "not UTF-8 text")


def test_settings_nested_too_deeply_are_a_settings_error(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError, match="nested too deeply"):
        load_config(path)


def test_file_names_that_are_not_utf8(tmp_path):
    name = os.fsencode(tmp_path) + b"/take\xff\x1b[2J.amc.gz"
    with open(name, "wb") as handle:
        handle.write((CMU / "86_01.amc.gz").read_bytes())
    report = tmp_path / "r.json"
    segmented = run_env("segment", name, "--report", report)
    assert segmented.returncode == 0, segmented.stderr
    assert "take\\xff\\x1b[2J" in segmented.stderr and "\x1b" not in segmented.stderr
    learned = run_env("learn", name, "--kb", tmp_path / "kb.sqlite")
    _assert_one_error_line(learned, cli.EXIT_USAGE, "take\\xff\\x1b[2J.amc.gz: a file learned into a knowledge base")
    missing = run_env("segment", os.fsencode(tmp_path) + b"/gone\xfe.amc", "--report", report)
    _assert_one_error_line(missing, cli.EXIT_INPUT, "gone\\xfe.amc: cannot read")


@pytest.mark.parametrize("args, needle", [
    (["start", "--view-port", "99999"], "port 99999 is out of range [0, 65535]"),
    (["start", "--view-port", "-1"], "port -1 is out of range"),
    (["start", "--url", "bogus://x"], "LCM knows no transport 'bogus'"),
    (["start", "--url", "239.255.76.67:7667"], "is not an LCM URL"),
    (["start", "--url", "udpm://239.255.76.67:99999"], "the port must be a number in 1..65535"),
    (["replay", "x.amc", "--url", "http://x"], "LCM knows no transport 'http'"),
    (["generate", "--kb", "kb.sqlite", "--primitive", "1", "-o", "m.csv", "--smoothing", "1e9"],
     "1e9 is out of range [0, 1000]"),
    (["generate", "--kb", "kb.sqlite", "--primitive", "1", "-o", "m.csv", "--smoothing", "inf"], "out of range"),
    (["generate", "--kb", "kb.sqlite", "--primitive", "1", "-o", "m.csv", "--smoothing", "nan"], "out of range"),
])
def test_bad_options_are_refused_before_anything_starts(tmp_path, args, needle):
    result = run_primctl(*args, cwd=tmp_path, check=False)
    _assert_one_error_line(result, cli.EXIT_USAGE, needle)
    assert os.listdir(tmp_path) == []


def test_generation_refuses_a_smoothing_the_core_cannot_take():
    from primctl.kb.generation import generate_primitive

    for value in (1e9, float("inf"), float("nan"), -1.0):
        with pytest.raises(ValueError, match="smoothing"):
            generate_primitive("does-not-matter.sqlite", 1, smoothing=value)


@pytest.mark.parametrize("junk", [b"", b"\x89MCAP0\r\n" + bytes(range(256)) * 4, os.urandom(3000)])
def test_junk_bus_recordings_are_format_errors(tmp_path, junk):
    for suffix in (".mcap", ".lcmlog"):
        path = tmp_path / f"junk{suffix}"
        path.write_bytes(junk)
        replayed = run_primctl("replay", path, "--url", "memq://", check=False)
        _assert_one_error_line(replayed, cli.EXIT_INPUT, str(path))
        started = run_primctl("start", "--source", path, "--url", "memq://", "--no-view", check=False)
        _assert_one_error_line(started, cli.EXIT_INPUT, str(path))


def test_segment_reads_bvh_and_shows_file_content_escaped(tmp_path):
    good = tmp_path / "take.bvh"
    good.write_text(BVH.replace("Frames: 3", "Frames: 240") + "1 2 3 0 0 0 12 22 32\n" * 237)
    run_primctl("segment", good, "--report", tmp_path / "r.json")
    assert json.loads((tmp_path / "r.json").read_text())["segments"][-1]["end"] == 240
    evil = tmp_path / "evil.bvh"
    evil.write_bytes(b"HIERARCHY\nROOT \x1b]0;pwned\x07\x1b[2J\xff\nMOTION\n")
    result = run_primctl("segment", evil, "--report", tmp_path / "e.json", check=False)
    line = _assert_one_error_line(result, cli.EXIT_INPUT, "evil.bvh:2:")
    assert "\x1b" not in result.stderr and "\x07" not in result.stderr
    assert "\\x1b]0;pwned\\x07\\x1b[2J\\xff" in line


def test_amc_content_in_messages_is_escaped(tmp_path):
    bad = tmp_path / "bad.amc"
    bad.write_bytes(b":FULLY-SPECIFIED\n\x1b[31mjunk\xff\n1\nroot 1 2 3\n")
    with pytest.raises(MocapFormatError) as error:
        read_amc(bad, find_asf=False)
    assert "\x1b" not in str(error.value) and "\\x1b[31mjunk\\xff" in str(error.value)


def test_asf_hierarchy_with_a_cycle_is_named(tmp_path):
    text = (CMU / "86.asf").read_text()
    bad = tmp_path / "cycle.asf"
    bad.write_text(text.replace(":hierarchy\n  begin\n", ":hierarchy\n  begin\n    ltibia lfemur\n"))
    with pytest.raises(MocapFormatError, match="cycle.asf: :hierarchy has a cycle: ltibia -> lfemur -> ltibia"):
        read_asf(bad)
    result = run_primctl("model", "from-asf", bad, "-o", tmp_path / "x.urdf", check=False)
    _assert_one_error_line(result, cli.EXIT_INPUT, f"{bad}: :hierarchy has a cycle: ltibia -> lfemur -> ltibia")


def test_asf_hierarchy_self_loop_and_second_parent(tmp_path):
    text = (CMU / "86.asf").read_text()
    for extra, needle in (("    lfemur lfemur\n", "cycle: lfemur -> lfemur"),
                          ("    rfemur ltibia\n", "gives bone 'ltibia' two parents"),
                          ("    lfemur root\n", "cycle: lfemur -> root -> lhipjoint -> lfemur")):
        bad = tmp_path / "h.asf"
        bad.write_text(text.replace(":hierarchy\n  begin\n", ":hierarchy\n  begin\n" + extra))
        with pytest.raises(MocapFormatError, match=needle):
            read_asf(bad)


def test_live_view_is_quiet_when_a_browser_leaves_early(capsys):
    from primctl.kinematics.body import default_body
    from primctl.view.live import LiveView

    view = LiveView(default_body(), port=0)
    try:
        for error in (BrokenPipeError(errno.EPIPE, "Broken pipe"), ConnectionResetError(errno.ECONNRESET, "reset")):
            try:
                raise error
            except OSError:
                view.server.handle_error(None, ("127.0.0.1", 1))
        assert view.rates()["disconnects"] == 2
    finally:
        view.close()
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "Broken pipe" not in captured.err, captured.err


# -- A: one error path, distinct statuses

@pytest.mark.parametrize("error, status, needle", [
    (OSError(errno.ENOSPC, "No space left on device", "out/learn.json"), cli.EXIT_FILE,
     "out/learn.json: No space left on device (the disk is full"),
    (PermissionError(errno.EACCES, "Permission denied", "/ro/r.json"), cli.EXIT_FILE, "/ro/r.json: Permission denied"),
    (OSError(errno.EROFS, "Read-only file system", "/mnt/x\udcff.json"), cli.EXIT_FILE,
     "/mnt/x\\xff.json: Read-only file system"),
    (KeyboardInterrupt(), cli.EXIT_INTERRUPTED, "primctl: interrupted"),
    (cli.CommandError("bad\x1b[2J"), cli.EXIT_USAGE, "primctl: bad\\x1b[2J"),
])
def test_known_errors_print_one_line_and_their_status(monkeypatch, capsys, error, status, needle):
    def failing(args):
        raise error

    monkeypatch.setattr(knowledge, "cmd_kb_info", failing)
    monkeypatch.setattr(sys, "argv", ["primctl", "kb", "info", "x.sqlite"])
    assert cli.main(["kb", "info", "x.sqlite"]) == status
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and needle in err, err


def test_distinct_statuses_per_kind():
    statuses = [cli.EXIT_USAGE, cli.EXIT_INPUT, cli.EXIT_SETTINGS, cli.EXIT_KNOWLEDGE_BASE, cli.EXIT_ENGINE,
                cli.EXIT_FILE, cli.EXIT_INTERNAL, cli.EXIT_INTERRUPTED]
    assert len(set(statuses)) == len(statuses)
    help_text = cli.build_parser().format_help()
    for status in statuses:
        assert f" {status} " in help_text.replace("\n", " ")


def test_an_unexpected_error_goes_to_a_log_file_not_the_console(monkeypatch, capsys, tmp_path):
    def buggy(args):
        return {}["missing"]

    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))
    monkeypatch.setattr(knowledge, "cmd_kb_info", buggy)
    assert cli.main(["kb", "info", "x.sqlite"]) == cli.EXIT_INTERNAL
    err = capsys.readouterr().err
    logs = list((tmp_path / "state" / "primctl").iterdir())
    assert len(logs) == 1
    assert err == f"primctl: internal error (KeyError); details in {logs[0]}\n"
    text = logs[0].read_text()
    assert "Traceback (most recent call last)" in text and "buggy" in text and "kb info x.sqlite" in text


def test_an_unexpected_error_in_a_process_leaves_the_console_one_line(tmp_path):
    code = ("import sys; from primctl import cli; from primctl.commands import knowledge\n"
            "def buggy(args):\n    raise RuntimeError('boom')\n"
            "knowledge.cmd_kb_info = buggy\nsys.exit(cli.main(['kb', 'info', 'x.sqlite']))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            env=dict(os.environ, XDG_STATE_HOME=str(tmp_path / "state")))
    line = _assert_one_error_line(result, cli.EXIT_INTERNAL, "primctl: internal error (RuntimeError); details in ")
    log = line.rsplit("details in ", 1)[1]
    assert log.startswith(str(tmp_path / "state" / "primctl")) and "RuntimeError: boom" in open(log).read()


# -- D: warnings for partly unusable input

def test_amc_cut_mid_frame_warns_and_goes_on(tmp_path):
    lines = gzip.decompress((CMU / "86_01.amc.gz").read_bytes()).decode().splitlines()
    end = lines.index("301") + 5  # frame 301 has its number and four joint lines
    path = tmp_path / "cut.amc"
    path.write_text("\n".join(lines[:end]) + "\n" + lines[end][:7] + "\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        motion = read_amc(path, skeleton=CMU / "86.asf")
    assert len(motion) == 300
    assert any("cut mid-frame" in str(w.message) and "300 complete frames" in str(w.message) for w in caught)
    result = run_primctl("segment", path, "--asf", CMU / "86.asf", "--report", tmp_path / "r.json")
    warned = [line for line in _console_lines(result) if line.startswith("primctl: warning:")]
    assert len(warned) == 1 and str(path) in warned[0] and "cut mid-frame" in warned[0], result.stderr


def test_bvh_cut_mid_frame_warns_and_goes_on(tmp_path):
    path = tmp_path / "cut.bvh"
    path.write_text(BVH[: BVH.rindex("22 32")])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        motion = read_bvh(path)
    assert len(motion) == 2
    assert [str(w.message) for w in caught] == [f"{path}:21: cut mid-frame: its last line has 7 of 9 values; read "
                                                "the 2 complete frames before it (Frames says 3)"]


def test_a_channel_without_numbers_is_named(tmp_path):
    path = tmp_path / "nan.bvh"
    path.write_text("\n".join(line if not line.startswith("1 2 3") else "1 2 3 0 nan 0 " + line[12:]
                              for line in BVH.splitlines()) + "\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        read_bvh(path)
    assert len(caught) == 1 and "1 channel without a number in any of the 3 frames: Hips.rx" in str(caught[0].message)


def test_c3d_cut_in_half_warns_with_frames_expected_and_read(tmp_path):
    path = tmp_path / "take.c3d"
    names = _small_c3d(path, frames=100)
    data = path.read_bytes()
    half = tmp_path / "half.c3d"
    half.write_bytes(data[: len(data) // 2])
    recording, messages = _read_c3d_quietly(half, names)
    assert 0 < len(recording) < 100
    assert messages == [f"{half}: cut short: the header announces 100 frames, the file holds {len(recording)}; "
                        f"read those {len(recording)}"]


# -- A: Ctrl-C during learn keeps everything up to the last finished segment

# A folder whose name holds '#' ("lab #2"): the message said "is as it was before (nothing learned was saved yet)"
# of a knowledge base that kept every finished segment (it read the file by a URI that '#' cut short).
@pytest.mark.parametrize("folder", ["", "lab #2"])
def test_ctrl_c_during_learn_saves_up_to_the_last_finished_segment(tmp_path, folder):
    from kb_poll import wait_for_count

    from primctl.config import Config
    from primctl.kb.store import open_knowledge_base

    (tmp_path / folder).mkdir(exist_ok=True)
    kb = tmp_path / folder / "kb.sqlite"
    process = subprocess.Popen([sys.executable, "-m", "primctl.cli", "learn", str(CMU / "86_01.amc.gz"),
                                str(CMU / "13_30.amc.gz"), "--kb", str(kb), "--report", str(tmp_path / "r.json")],
                               stderr=subprocess.PIPE, text=True)
    try:
        seen = wait_for_count(kb, "SELECT COUNT(*) FROM segments", 5, lambda: process.poll() is None)
        assert process.poll() is None, "learn ended before it could be interrupted"
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == cli.EXIT_INTERRUPTED, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"primctl: interrupted: {kb} keeps what was learned up to the last finished segment")
    assert not (tmp_path / "r.json").exists()
    saved = sqlite3.connect(kb).execute("SELECT COUNT(*) FROM segments").fetchone()[0]
    assert saved >= seen and f"({saved} segments in all)" in last
    base = open_knowledge_base(kb)
    try:
        restored = base.restore(Config().tree.to_core())
        assert restored is not None and restored.next_segment >= saved
    finally:
        base.close()
    # ... and learning goes on from it
    run_primctl("learn", CMU / "86_09.amc.gz", "--kb", kb)


def test_asf_length_unit_zero_is_refused_before_the_urdf_divides_by_it(tmp_path):
    # Found by benchmarks/fuzz_readers.py (seed 7): ':units length 0' reached skeleton_to_urdf's division.
    text = (CMU / "86.asf").read_text()
    bad = tmp_path / "zero.asf"
    bad.write_text(text.replace("length 0.45", "length 0", 1))
    with pytest.raises(MocapFormatError, match="zero.asf:[0-9]+: the length unit must be positive, got 0"):
        read_asf(bad)
    bad.write_text(text.replace("direction 0.561145 -0.797705 0.220866", "direction nan 0 1", 1))
    with pytest.raises(MocapFormatError, match="direction: nan 0 1 is not finite"):
        read_asf(bad)


# -- F8: absurd or infinite values are lost frames, as in the live engine

def _amc_with_value(tmp_path, frame, joint, value):
    lines = gzip.decompress((CMU / "86_01.amc.gz").read_bytes()).decode().splitlines()
    at = lines.index(str(frame))
    row = next(k for k in range(at + 1, len(lines)) if lines[k].split()[0] == joint)
    words = lines[row].split()
    words[1] = value
    lines[row] = " ".join(words)
    path = tmp_path / "big308.amc"
    path.write_text("\n".join(lines) + "\n")
    return path, row + 1


@pytest.mark.parametrize("value", ["1e308", "-inf", "2e6"])
def test_an_absurd_value_makes_its_frame_missing_with_one_warning(tmp_path, value):
    path, line = _amc_with_value(tmp_path, 2000, "lhumerus", value)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        motion = read_amc(path, skeleton=CMU / "86.asf")
    row = 2000 - motion.first_frame_number
    assert np.isnan(motion.frames[row]).all()
    assert np.isfinite(motion.frames[row - 1]).all() and np.isfinite(motion.frames[row + 1]).all()
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1, messages
    assert messages[0].startswith(f"{path}:{line}: 1 frame") and "frame 2000" in messages[0] \
        and "lhumerus.rx" in messages[0], messages[0]


def test_learn_takes_an_absurd_value_as_a_lost_frame(tmp_path):
    path, _ = _amc_with_value(tmp_path, 2000, "lhumerus", "1e308")
    clean = tmp_path / "clean.amc"
    clean.write_bytes(gzip.decompress((CMU / "86_01.amc.gz").read_bytes()))
    run_primctl("learn", clean, "--kb", tmp_path / "c.sqlite", "--report", tmp_path / "c.json")
    expected = json.loads((tmp_path / "c.json").read_text())
    result = run_primctl("learn", path, "--kb", tmp_path / "l.sqlite", "--report", tmp_path / "l.json",
                         check=False)
    assert result.returncode == 0, result.stderr
    warned = [line for line in _console_lines(result) if line.startswith("primctl: warning:")]
    assert len(warned) == 1 and str(path) in warned[0] and "frame 2000" in warned[0], result.stderr
    learned = json.loads((tmp_path / "l.json").read_text())
    assert len(learned["segments"]) == len(expected["segments"])


def test_bvh_absurd_values_are_missing_frames(tmp_path):
    path = tmp_path / "big.bvh"
    path.write_text(BVH.replace("1 2 3 0 0 0 11 21 31", "1 2 3 0 0 0 11 1e300 inf"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        motion = read_bvh(path)
    assert np.isnan(motion.frames[1]).all() and np.isfinite(motion.frames[[0, 2]]).all()
    assert [str(w.message) for w in caught] == [
        f"{path}:20: 1 frame with a value that is infinite or beyond ±1e+06 taken as missing (as a lost frame): "
        f"the first is frame 1, channel Chest.rx (1e+300)"]


def test_nan_values_keep_their_treatment(tmp_path):
    path = tmp_path / "nan.bvh"
    path.write_text(BVH.replace("1 2 3 0 0 0 11 21 31", "1 2 3 0 0 0 11 nan 31"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        motion = read_bvh(path)
    assert not caught
    assert np.isnan(motion.frames[1, 7]) and np.isfinite(np.delete(motion.frames[1], 7)).all()


@pytest.mark.parametrize("policy, treated", [(None, "left out"), ("hold", "held at the last whole frame")])
def test_learn_says_how_many_frames_had_a_value_missing(tmp_path, policy, treated):
    # An AMC with NaN for one channel in 500 frames: learn skipped them without a word (an infinite value is
    # warned about by the reader; NaN is a file's own way of saying missing, so the note comes from learn).
    out, frame = [], 0
    for line in gzip.open(CMU / "86_01.amc.gz", "rt").read().splitlines():
        if line.strip().isdigit():
            frame = int(line.strip())
        if 100 <= frame < 600 and line.startswith("lfemur "):
            words = line.split()
            line = " ".join([words[0], "nan"] + words[2:])
        out.append(line)
    path = tmp_path / "gaps.amc"
    path.write_text("\n".join(out) + "\n")
    options = []
    if policy is not None:
        (tmp_path / "c.toml").write_text(f'[segmentation]\ninvalid_frames = "{policy}"\n')
        options = ["--config", tmp_path / "c.toml"]
    result = run_primctl("learn", path, *options)
    assert (f"note: gaps.amc: 500 of its 4579 frames have a value missing in a learned channel: {treated} "
            f"(segmentation.invalid_frames = {policy or 'skip'})") in result.stderr, result.stderr
    clean = run_primctl("learn", CMU / "86_01.amc.gz")
    assert "value missing" not in clean.stderr


# -- F10: a report file that json cannot take (nested too deeply, a huge number, not UTF-8) is a ReportError

@pytest.mark.parametrize("content", [b"[" * 100000 + b"]" * 100000, b'{"segments": [{"start": ' + b"9" * 5000 + b"}]}",
                                     b'{"segments": "\xff\xfe"}'])
def test_a_report_json_cannot_read_is_a_report_error(tmp_path, content):
    path = tmp_path / "deep.json"
    path.write_bytes(content)
    result = run_primctl("eval", path, "--labels", CMU / "86.segments.txt", check=False)
    _assert_one_error_line(result, cli.EXIT_INPUT, f"primctl: {path}: not JSON")


# -- A report whose recognition fields are malformed is refused naming the segment and field (it used to be an
#    internal error when primctl eval scored them)

@pytest.mark.parametrize("field, value, message", [
    ("decided", "soon", "segments[1]: decided must be an integer, got soon"),
    ("recognized", 1, "segments[1]: recognized must be true or false, got 1"),
    ("final_node", "x", "segments[1]: final_node must be a node of the tree (an integer from 0 to 2147483647) or "
                        "null, got 'x'"),
    # a node id beyond int64 was an internal error (OverflowError), -1 scored as the frames of unlearned segments
    ("node", 10 ** 20, "segments[1]: node must be a node of the tree (an integer from 0 to 2147483647) or null, "
                       "got 100000000000000000000"),
    ("final_node", -1, "segments[1]: final_node must be a node of the tree (an integer from 0 to 2147483647) or "
                       "null, got -1"),
    ("recognizing", [[1]], "segments[1]: recognizing[0] must be [input frame, node, probability, ...], got [1]"),
    ("recognizing", "yes", "segments[1]: recognizing must be a list of [input frame, node, probability, ...]"),
    ("predicted", [[2, "high"]], "segments[1]: predicted[0] must be [node, probability], got [2, 'high']"),
    # a probability JSON writes as NaN or Infinity (Python's json does) was taken as one
    ("predicted", [[2, float("nan")]], "segments[1]: predicted[0] must be [node, probability], got [2, nan]"),
    ("recognizing", [[50, 1, float("inf"), 0]],
     "segments[1]: recognizing[0] must be [input frame, node, probability, ...], got [50, 1, inf, 0]"),
])
def test_a_report_with_malformed_recognition_fields_names_them(tmp_path, field, value, message):
    segments = [{"source": "86_01.amc", "start": 0, "end": 100, "node": 1, "recognized": False, "decided": 120,
                 "recognizing": [[50, 1, 0.95, 0]], "predicted": [[1, 1.0]]},
                {"source": "86_01.amc", "start": 100, "end": 200, "node": 1, "recognized": True, "decided": 230}]
    segments[1][field] = value
    path = tmp_path / "report.json"
    path.write_text(json.dumps({"segments": segments, "nodes": [{"id": 0, "parent": None}, {"id": 1, "parent": 0}]}))
    result = run_primctl("eval", path, "--labels", CMU / "86.segments.txt", check=False)
    _assert_one_error_line(result, cli.EXIT_INPUT, f"primctl: {path}: {message}")


@pytest.mark.parametrize("command", [["learn"], ["segment", "--report", "r.json"]])
def test_a_recording_with_an_unknown_extension_is_refused_not_read_as_amc(tmp_path, command):
    # Issue 15: a CSV (or any file) was parsed as AMC, failing somewhere inside with an AMC parser's complaint.
    take = tmp_path / "take.csv"
    take.write_text("time,x\n0,1\n")
    result = run_primctl(command[0], take, *command[1:], cwd=tmp_path, check=False)
    assert result.returncode == cli.EXIT_INPUT, result.stderr
    assert result.stderr.strip() == (f"primctl: {take}: primctl reads recordings by their extension: .amc, "
                                     f".amc.gz, .bvh, .c3d, .trc (and .mcap, .lcmlog for a recording of the bus); "
                                     f"'.csv' is none of them")


@pytest.mark.parametrize("command", [["segment", "--report", "r.json"], ["show", "pose", "-o", "p.png"]])
def test_a_bus_recording_given_to_a_command_of_files_says_what_it_is(tmp_path, command):
    # `segment x.mcap` and `show pose x.mcap@10` said "primctl reads recordings by their extension: ... (and
    # .mcap, .lcmlog for a recording of the bus); '.mcap' is none of them", which contradicts itself.
    for name in ("take.mcap", "take.lcmlog"):
        take = tmp_path / name
        take.write_bytes(b"")
        argument = f"{take}@10" if command[0] == "show" else str(take)
        result = run_primctl(*command[:len(command) - 2], argument, *command[-2:], cwd=tmp_path, check=False)
        _assert_one_error_line(result, cli.EXIT_INPUT, f"primctl: {take}: a recording of the bus (MCAP, LCM log), "
                                                       f"not a motion capture file: replay it into the engine with "
                                                       f"primctl start --source")


def test_an_lcm_log_cut_short_warns_and_gives_the_messages_before(tmp_path):
    # A log cut mid-message (lcm-logger killed) published what came before and said nothing, where AMC, BVH and
    # C3D files cut short warn.
    import lcm

    from primctl.mocap.errors import InputWarning
    from primctl.sources.logs import log_events

    whole = tmp_path / "whole.lcmlog"
    log = lcm.EventLog(str(whole), "w")
    for k in range(10):
        log.write_event(1000 * k, "PRIMCTL_MARKERS", bytes(100))
    log.close()
    cut = tmp_path / "cut.lcmlog"
    cut.write_bytes(whole.read_bytes()[:-50])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(list(log_events(whole))) == 10
    with pytest.warns(InputWarning, match=r"cut.lcmlog: cut short: \d+ bytes after its last complete message \(message 9\)"):
        assert len(list(log_events(cut))) == 9


def _chunked_mcap(path, messages: int) -> None:
    """An MCAP of raw LCM messages in chunks of about ten (as primctl record writes them, chunked)."""
    from mcap.writer import Writer

    with open(path, "wb") as handle:
        writer = Writer(handle, chunk_size=1000)
        writer.start("", "primctl")
        schema = writer.register_schema("primctl_msgs.marker_frame_t", "lcm", b"")
        channel = writer.register_channel("PRIMCTL_MARKERS", "lcm", schema)
        for k in range(messages):
            writer.add_message(channel, log_time=int(1e9 + k * 8.3e6), data=bytes([k % 256]) * 100,
                               publish_time=int(1e9 + k * 8.3e6))
        writer.finish()


def test_an_mcap_cut_short_warns_and_gives_the_messages_before(tmp_path):
    # An MCAP without its end (primctl record killed with kill -9 leaves its temporary file so; a copy stopped
    # short) was refused whole, "RecordLengthLimitExceeded: unknown (opcode 255) record has length ...": the
    # messages recorded before the cut were lost, where LCM logs, AMC, BVH and C3D files cut short warn.
    from primctl.mocap.errors import InputWarning
    from primctl.sources.logs import log_events

    whole = tmp_path / "whole.mcap"
    _chunked_mcap(whole, 100)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        events = list(log_events(whole))
    assert len(events) == 100
    raw = whole.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[:len(raw) // 2])
    with pytest.warns(InputWarning, match=r"cut.mcap: cut short: \d+ bytes after its last complete record .*; "
                                          r"read the (\d+) messages before them") as caught:
        read = list(log_events(cut))
    assert 0 < len(read) < 100 and read == events[:len(read)]
    assert f"read the {len(read)} messages" in str(caught[0].message)
    # Cut inside its header: nothing to read, refused naming the file as before.
    header_cut = tmp_path / "header.mcap"
    header_cut.write_bytes(raw[:12])
    with pytest.raises(MocapFormatError, match="header.mcap: not a readable bus recording"):
        list(log_events(header_cut))


@pytest.mark.parametrize("command", [["learn", "{bvh}", "--kb", "{tmp}/kb.sqlite"],
                                     ["learn", "{bvh}", "--virtual-markers", "--kb", "{tmp}/kb.sqlite"],
                                     ["start", "--source", "{bvh}", "--no-view", "--url", "file://{tmp}/bus.log"],
                                     ["replay", "{amc}", "--url", "file://{tmp}/bus.log"],
                                     ["retarget", "{amc}", "--robot", "g1", "-o", "{tmp}/g1.npz"]])
def test_a_lab_s_up_axis_is_refused_where_no_capture_is_read(tmp_path, command):
    # --up-axis z was taken and ignored by learn, start, replay and retarget of joint-angle files (their virtual
    # markers are in the model's frame): a user turning a Z-up BVH export saw nothing change and nothing said.
    from conftest import run_primctl
    from primctl import data

    bvh = tmp_path / "take.bvh"
    bvh.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 90 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
                   "  JOINT Leg\n  {\n    OFFSET 0 -45 0\n    CHANNELS 1 Xrotation\n    End Site\n    {\n"
                   "      OFFSET 0 -45 0\n    }\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.01\n0 0 0 5\n0 0 0 6\n")
    words = [w.format(bvh=bvh, amc=data.recording("86_01"), tmp=tmp_path) for w in command]
    result = run_primctl(*words, "--up-axis", "z", check=False)
    assert result.returncode == 2, result.stderr
    assert "--up-axis: the lab's up axis of C3D captures and marker streams" in result.stderr, result.stderr
    assert "not a C3D capture; leave it out" in result.stderr and sorted(p.name for p in tmp_path.iterdir()) == [
        "take.bvh"]
