"""A researcher's own recordings and label files are named as they were named, not as the bundled ones: a trial
86_1.amc for the labels' block `86 1` (which names 86_01), a per-12-frame label file called 13_29.LABELS12.TXT or
13_29.txt, a file name in another case than the labels'. Each is matched with its labels, and a label file in
either format is told by its content (evaluation/labels.py)."""

from __future__ import annotations

import shutil

import pytest

from amc_pieces import first_frames
from conftest import run_primctl
from primctl import data
from primctl.evaluation.evaluate import load_truths
from primctl.evaluation.labels import read_ground_truth, recording_name


@pytest.fixture()
def take(tmp_path):
    """The first 1200 frames of 86_01, as the trial file 86_1.amc with 86.asf beside it."""
    path = tmp_path / "86_1.amc"
    path.write_text(first_frames(data.recording("86_01"), 1200))
    shutil.copy(data.CMU / "86.asf", tmp_path / "86.asf")
    return path


def test_a_trial_named_without_the_leading_zero_is_scored_against_its_labels(take, tmp_path):
    # recording_name("86_1.amc") was "86_1", the labels' block "86 1" is "86_01": "no labels for 86_1.amc".
    labels = tmp_path / "86.segments.txt"
    labels.write_text("86 1\nwalk 500 550 600\njump 1100 1150 1200\n")
    report = tmp_path / "r.json"
    run_primctl("learn", take, "--report", report)
    result = run_primctl("eval", report, "--labels", labels, check=False)
    assert result.returncode == 0, result.stderr
    assert "no labels" not in result.stderr
    assert any(line.startswith("86_01 ") for line in result.stdout.splitlines()), result.stdout


def test_cmu_trial_names_are_one_name_whatever_their_zeros():
    assert recording_name("/x/86_1.amc") == recording_name("86_01.amc.gz") == "86_01"
    assert recording_name("/x/135_002.AMC") == "135_02"
    assert recording_name("walk_A.amc") == "walk_A"  # (not a CMU trial name: as it is)


@pytest.mark.parametrize("name", ["13_29.LABELS12.TXT", "13_29.txt", "13_29 labels.txt"])
def test_a_per_12_frame_label_file_is_told_by_its_content_whatever_its_name(tmp_path, name):
    # A labels12 file was told by its name (…labels12.txt, lower case only): 13_29.LABELS12.TXT was read as a
    # segment file ("a block starts with 'subject trial', got '1 1 1 1 ...'", the whole line), and "13_29
    # labels.txt" labelled a recording "13_29 labels".
    path = tmp_path / name
    shutil.copy(data.CMU / "13_29.labels12.txt", path)
    (truth,) = read_ground_truth(path)
    assert truth.recording == "13_29"
    assert truth.labels[:2] == ["JumpJack", "Twist"]
    assert truth.frame_count == 12 * len((data.CMU / "13_29.labels12.txt").read_text().split())


def test_a_segment_file_with_numbers_for_labels_is_still_a_segment_file(tmp_path):
    path = tmp_path / "mine.txt"
    path.write_text("86 9\n1 880 1020 1045\n2 2060 2160 2170\n")
    (truth,) = read_ground_truth(path)
    assert truth.recording == "86_09" and truth.labels == ["1", "2"] and truth.frame_count == 2160


def test_a_recording_named_in_another_case_than_its_labels_finds_them(tmp_path):
    path = tmp_path / "walk_a.labels12.txt"
    path.write_text("1 1 1 2 2 2\n")
    truths = load_truths([path])
    assert recording_name("/data/WALK_A.amc") in truths
    assert truths[recording_name("/data/WALK_A.amc")].frame_count == 72
    assert truths.get(recording_name("Walk_A.bvh")) is truths["walk_a"]


def test_a_recording_labelled_by_two_label_files_is_refused_naming_both(tmp_path, take):
    # The later file's labels replaced the earlier's without a word: eval scored 86_01 against whichever came last.
    first, second = tmp_path / "a.segments.txt", tmp_path / "b.segments.txt"
    first.write_text("86 1\nwalk 500 550 600\njump 1100 1150 1200\n")
    second.write_text("86 01\nrun 500 550 600\nhop 1100 1150 1200\n")
    report = tmp_path / "r.json"
    run_primctl("learn", take, "--report", report)
    result = run_primctl("eval", report, "--labels", first, second, check=False)
    assert result.returncode == 3, result.stderr
    assert "a.segments.txt" in result.stderr and "b.segments.txt" in result.stderr and "86_01" in result.stderr
    twice = tmp_path / "twice.segments.txt"
    twice.write_text("86 1\nwalk 500 550 600\n\n86 1\nrun 500 550 600\n")
    result = run_primctl("eval", report, "--labels", twice, check=False)
    assert result.returncode == 3 and "twice.segments.txt:4:" in result.stderr, result.stderr
    # The same file given twice is read once.
    assert run_primctl("eval", report, "--labels", first, first).returncode == 0


def test_a_refused_label_line_is_quoted_short(tmp_path):
    # The whole line was quoted: a per-12-frame file named .segments.txt gave a message of thousands of characters.
    path = tmp_path / "13_29.segments.txt"
    path.write_text("1 2 " * 2000 + "\n86 1\n")
    with pytest.raises(ValueError) as refused:
        read_ground_truth(path)
    assert "13_29.segments.txt:1:" in str(refused.value) and len(str(refused.value)) < 300 + len(str(path))
