"""The lesser findings of a hostile run, each with its test: `record -o` wrote an MCAP over whatever file it was
given (an AMC recording), `record --duration` took -1 and nan, `calibrate --frames 99999:100000` named the range
"99999:240" (the trial's length, not what was asked), and a marker set's marker named "" was taken."""

from __future__ import annotations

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
