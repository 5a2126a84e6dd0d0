"""The lesser findings of a hostile run, each with its test: `record -o` wrote an MCAP over whatever file it was
given (an AMC recording), `record --duration` took -1 and nan, `calibrate --frames 99999:100000` named the range
"99999:240" (the trial's length, not what was asked), and a marker set's marker named "" was taken."""

from __future__ import annotations

import re
import shutil

import pytest

from conftest import run_primctl
from primctl import data
from primctl.kinematics.body import MODELS

STATIC = data.CMU.parent / "c3d" / "pig_static.c3d"


def test_record_writes_only_mcap_files(tmp_path):
    amc = tmp_path / "s.amc"
    shutil.copy(data.CMU / "86.asf", amc)  # (its content does not matter: it must stay)
    before = amc.read_bytes()
    # (memq://: the bus inside the process, whatever happens nothing goes to the network)
    result = run_primctl("record", "-o", amc, "--url", "memq://", "--duration", "0.1", check=False)
    assert result.returncode == 2 and "s.amc" in result.stderr and ".mcap" in result.stderr, result.stderr
    assert amc.read_bytes() == before


def test_record_does_not_replace_a_recording_unless_forced(tmp_path):
    # A take recorded under a name used before replaced the earlier take (15 MB became an empty recording).
    take = tmp_path / "take.mcap"
    take.write_bytes(b"an earlier take")
    result = run_primctl("record", "-o", take, "--url", "memq://", "--duration", "0.1", check=False)
    assert result.returncode == 2, result.stderr
    assert f"{take} exists" in result.stderr and "--force" in result.stderr, result.stderr
    assert take.read_bytes() == b"an earlier take"
    forced = run_primctl("record", "-o", take, "--url", "memq://", "--duration", "0.1", "--force", check=False)
    assert forced.returncode == 0, forced.stderr
    assert take.read_bytes().startswith(b"\x89MCAP")


@pytest.mark.parametrize("duration", ["-1", "0", "nan", "x"])
def test_record_s_duration_is_a_positive_number_of_seconds(tmp_path, duration):
    result = run_primctl("record", "-o", tmp_path / "r.mcap", "--url", "memq://", "--duration", duration, check=False)
    assert result.returncode == 2 and "--duration" in result.stderr, result.stderr
    assert not (tmp_path / "r.mcap").exists()


def test_calibrate_names_the_frames_asked_for(tmp_path):
    result = run_primctl("calibrate", STATIC, "--frames", "99999:100000", "-o", tmp_path / "subject", check=False)
    assert result.returncode == 2, result.stderr
    assert "--frames 99999:100000:" in result.stderr and "frames" in result.stderr, result.stderr


@pytest.mark.parametrize("name", ['""', '"   "', "3"])
def test_a_marker_without_a_name_is_refused_naming_the_file(tmp_path, name):
    text = open(f"{MODELS}/cmu86_plug-in-gait.toml").read().replace('name = "LFHD"', f"name = {name}", 1)
    markers = tmp_path / "set.toml"
    markers.write_text(text)
    result = run_primctl("ik", data.CMU.parent / "c3d" / "pig_movement.c3d", "--model", f"{MODELS}/cmu86.urdf",
                         "--marker-set", markers, "--report", tmp_path / "r.json", check=False)
    assert result.returncode == 3 and "set.toml: marker[0]" in result.stderr and "name" in result.stderr, \
        result.stderr
    assert not (tmp_path / "r.json").exists()


def test_calibrate_static_on_a_trial_that_moves_is_warned_of(tmp_path):
    # `calibrate --static` on a movement (the CMU take's first 10 s of martial arts) held the legs and spine toward
    # the standing pose through every kick without a word (11.6 mm against 9.7 without --static). A static trial's
    # markers stay within millimetres of where they stand (pig_static's: 2 mm), this one's move a metre.
    take = data.capture("cmu_135_02")
    moving = run_primctl("calibrate", take, "--static", "--frames", "0:1200", "-o", tmp_path / "moving")
    assert re.search(r"cmu_135_02\.c3d: --static, but the markers of frames 0:1200 move: half of them leave where "
                     r"they stand by more than \d+ mm \(a static trial's stay within 50 mm\)", moving.stderr), \
        moving.stderr
    still = run_primctl("calibrate", STATIC, "--static", "-o", tmp_path / "still")
    assert "--static, but" not in still.stderr, still.stderr
    unasked = run_primctl("calibrate", take, "--frames", "0:1200", "-o", tmp_path / "unasked")
    assert "--static, but" not in unasked.stderr


def test_a_subject_folder_a_calibration_fails_to_write_keeps_its_old_files_together(tmp_path, monkeypatch):
    # calibrate -o an existing subject wrote model.urdf, then markers.toml, then calibration.json, each whole: a
    # disk that filled up on the second left the new model with the old markers, a subject no calibration made,
    # which ik, learn and start then used without a word (exit 7 named the file left as it was, not the one replaced).
    import errno
    import json
    import types

    from primctl.kinematics import subject as subject_module
    from primctl.kinematics.subject import load_subject, subject_files, write_subject
    from primctl.outputs import OutputError

    folder = tmp_path / "subject"
    run_primctl("calibrate", STATIC, "-o", folder)
    before = {path: open(path, "rb").read() for path in subject_files(folder)}
    markers = [types.SimpleNamespace(name=m.name, link=m.link, offset=[v + 0.01 for v in m.offset], weight=m.weight,
                                     prior=m.prior) for m in load_subject(folder).model.markers]
    calibration = types.SimpleNamespace(body=types.SimpleNamespace(urdf="<robot name='new'/>\n"),
                                        result=types.SimpleNamespace(markers=markers))

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(subject_module.json, "dump", full)
    with pytest.raises(OutputError, match="calibration.json: cannot be written"):
        write_subject(folder, calibration, {"trial": "new.c3d", "frames": [0, 1]})
    assert {path: open(path, "rb").read() for path in subject_files(folder)} == before
    monkeypatch.undo()
    write_subject(folder, calibration, {"trial": "new.c3d", "frames": [0, 1]})  # (the same, written)
    assert (folder / "model.urdf").read_text() == "<robot name='new'/>\n"
    assert json.loads((folder / "calibration.json").read_text())["trial"] == "new.c3d"


def test_calibrate_frames_beyond_a_trial_say_the_file_s_own_numbering(tmp_path):
    # Vicon Nexus numbers pig_movement's frames 695 to 1017. `--frames 700:900` (Nexus' numbers) was refused as
    # "has 323 frames" without the numbering show pose says, and `--frames 100:900` fitted 100:323 without a word.
    movement = data.CMU.parent / "c3d" / "pig_movement.c3d"
    refused = run_primctl("calibrate", movement, "--frames", "700:900", "-o", tmp_path / "s", check=False)
    assert refused.returncode == 2, refused.stderr
    assert "--frames 700:900: " in refused.stderr and "has 323 frames (0..322; the file numbers them 695 to 1017: " \
        "its frame 700 is 5)" in refused.stderr, refused.stderr
    cut = run_primctl("calibrate", movement, "--frames", "100:900", "-o", tmp_path / "s")
    assert re.search(r"warning: .*pig_movement\.c3d: --frames 100:900 goes beyond its 323 frames \(0\.\.322; the "
                     r"file numbers them 695 to 1017\): fitted on 100:323", cut.stderr), cut.stderr
    whole = run_primctl("calibrate", STATIC, "--frames", "0:240", "-o", tmp_path / "t")
    assert "goes beyond" not in whole.stderr


def test_calibrate_says_which_segment_scales_sit_at_their_bounds(tmp_path):
    # CMU's skeleton of 135 calibrated on its take (with the sets' trunk markers placed as before): "segments scaled
    # most: thorax x0.70", the scale held at calibration.min_scale (the fit wanted it shorter still), said as if it
    # were the thorax's fitted length. Here bounds of +-5 % hold several of pig_static's segments.
    import json

    config = tmp_path / "bounds.toml"
    config.write_text("[calibration]\nmin_scale = 0.95\nmax_scale = 1.05\n")
    result = run_primctl("calibrate", STATIC, "--config", config, "-o", tmp_path / "s")
    summary = json.loads((tmp_path / "s" / "calibration.json").read_text())
    held = {link: "calibration.min_scale" if s < 1 else "calibration.max_scale"
            for link, s in summary["segment_scales"].items() if s in (0.95, 1.05)}
    assert len(held) >= 2 and summary["scales_at_bounds"] == held, (summary["segment_scales"], held)
    said = re.findall(r"(\w+) x(\d\.\d\d)( \(held at calibration\.(?:min|max)_scale\))?", result.stderr)
    assert said and all(bool(at) == (link in held) for link, _, at in said), said
