"""No output replaces a file the command reads, whichever way that file was found: named by an option, found
beside a recording (an AMC's ASF), beside a URDF (its retarget map), named inside a map (its URDF), or shipped
with primctl (the body model and marker sets marker input is solved on). A hostile run overwrote each of these
with a report; every one is refused (exit status 2) before any work, the file left as it was."""

from __future__ import annotations

import shutil

import pytest

from amc_pieces import first_frames
from conftest import run_primctl
from primctl import data
from primctl.kinematics.body import MODELS
from primctl.kinematics.robots import RobotError, load_robot, map_path_of


@pytest.fixture()
def take(tmp_path):
    """s.amc (the first 600 frames of 86_01) with its skeleton s.asf beside it."""
    (tmp_path / "s.amc").write_text(first_frames(data.recording("86_01"), 600))
    shutil.copy(data.CMU / "86.asf", tmp_path / "s.asf")
    return tmp_path / "s.amc"


def _refused(result, *words):
    assert result.returncode == 2, result.stderr
    assert "is both the output" in result.stderr and "Traceback" not in result.stderr
    for word in words:
        assert word in result.stderr, result.stderr


@pytest.mark.parametrize("command", ["learn", "segment"])
def test_the_asf_found_beside_an_amc_is_not_overwritten_by_the_report(take, command):
    asf = take.with_suffix(".asf")
    before = asf.read_bytes()
    extra = ["--kb", take.parent / "k1.db"] if command == "learn" else []
    result = run_primctl(command, take, "--report", asf, *extra, check=False)
    _refused(result, "s.asf", "found beside")
    assert asf.read_bytes() == before and not (take.parent / "k1.db").exists()


@pytest.fixture()
def robot_folder(tmp_path):
    """rob/g1.urdf with its map rob/g1.toml beside it, and rob/map.toml naming g1.urdf."""
    try:
        urdf = load_robot("g1").urdf_path
    except RobotError:
        pytest.skip("example-robot-data (G1's URDF) is not installed")
    folder = tmp_path / "rob"
    folder.mkdir()
    shutil.copy(urdf, folder / "g1.urdf")
    text = open(map_path_of("g1")).read()
    text = "\n".join('urdf = "g1.urdf"' if line.startswith("urdf = ") else line for line in text.splitlines())
    (folder / "g1.toml").write_text(text + "\n")
    (folder / "map.toml").write_text(text + "\n")
    return folder


@pytest.mark.parametrize("robot, report, what", [("map.toml", "map.toml", "retarget map"),
                                                 ("g1.urdf", "g1.toml", "retarget map (beside"),
                                                 ("map.toml", "g1.urdf", "URDF (named by")])
def test_the_robot_s_map_and_urdf_are_not_overwritten(take, robot_folder, robot, report, what):
    files = {p.name: p.read_bytes() for p in robot_folder.iterdir()}
    result = run_primctl("learn", take, "--robot", robot_folder / robot, "--kb", robot_folder / "a.db",
                         "--report", robot_folder / report, check=False)
    _refused(result, report, what)
    assert {p.name: p.read_bytes() for p in robot_folder.iterdir()} == files


def test_the_shipped_model_and_marker_sets_marker_input_uses_are_not_overwritten(tmp_path):
    # A C3D capture without --model or --marker-set is solved on the shipped model with the set its labels match.
    for shipped in ("cmu86_markers.toml", "cmu86.urdf"):
        target = MODELS + "/" + shipped
        before = open(target, "rb").read()
        try:
            result = run_primctl("ik", data.CMU.parent / "c3d" / "pig_movement.c3d", "--report", target, check=False)
            _refused(result, shipped, "shipped")
            assert open(target, "rb").read() == before
        finally:  # (were it overwritten, the other tests would not find the shipped file as it is)
            if open(target, "rb").read() != before:
                open(target, "wb").write(before)


@pytest.mark.parametrize("suffix", [".lock", "-wal", "-shm", "-journal"])
def test_an_output_on_a_knowledge_base_s_side_files_is_refused(tmp_path, suffix):
    # learn --report k.sqlite.lock replaced the writer's lock by the report (then lost it), kb report -o k.sqlite-wal
    # left a JSON file where SQLite looks for the knowledge base's log.

    kb = tmp_path / "k.sqlite"
    run_primctl("learn", data.recording("13_30"), "--kb", kb)
    before = kb.read_bytes()
    learned = run_primctl("learn", data.recording("13_30"), "--kb", kb, "--report", f"{kb}{suffix}", check=False)
    assert learned.returncode == 2 and f"the output --kb (its {suffix.strip('.-')} file)" in learned.stderr
    reported = run_primctl("kb", "report", kb, "-o", f"{kb}{suffix}", check=False)
    assert reported.returncode == 2 and "knowledge base (its" in reported.stderr
    assert kb.read_bytes() == before
