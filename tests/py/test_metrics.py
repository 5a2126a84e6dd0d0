import json

import numpy as np
import pytest

from conftest import run_primctl
from primctl.evaluation.labels import read_ground_truth, read_labels12, read_segment_labels
from primctl.evaluation.metrics import boundary_score
from primctl.mocap import MocapFormatError


def test_segment_labels_of_subject_86(cmu):
    truths = {t.recording: t for t in read_segment_labels(cmu / "86.segments.txt")}
    first = truths["86_01"]
    assert first.labels == ["walk", "jump", "walk", "punch", "walk", "leg_kick", "punch"]
    assert list(first.boundaries) == [550, 1150, 1980, 2500, 3200, 4065]
    assert first.boundary_windows[0].tolist() == [500, 600]
    assert first.frame_count == 4579
    labels = first.frame_labels()
    assert labels[549] == "walk" and labels[550] == "jump"


def test_labels12_blocks(cmu):
    truth = read_labels12(cmu / "13_29.labels12.txt")
    assert truth.recording == "13_29"
    assert truth.labels[0] == "JumpJack"
    assert truth.starts[0] == 0 and all(b % 12 == 0 for b in truth.boundaries)
    assert truth.frame_labels()[truth.boundaries[0]] != truth.frame_labels()[truth.boundaries[0] - 1]


def test_read_ground_truth_picks_the_format(cmu):
    assert len(read_ground_truth(cmu / "86.segments.txt")) == 2
    assert read_ground_truth(cmu / "13_30.labels12.txt")[0].recording == "13_30"


def test_malformed_segment_file_names_line(tmp_path):
    path = tmp_path / "x.segments.txt"
    path.write_text("86 01\nwalk 500 550 600\njump 1100 1000 1200\n")
    with pytest.raises(MocapFormatError, match=r"x.segments.txt:3: needs a <= b <= c"):
        read_segment_labels(path)


@pytest.mark.parametrize("line", ["walk -10 -5 -1", "walk -5 550 600", "walk 0 0 10"])
def test_segment_frames_before_the_first_are_refused_naming_the_line(tmp_path, cmu, line):
    # The frames of a segment file are 1-based: "walk -10 -5 -1" was read as a segment ending at -5, which eval
    # stopped on with an internal error (negative dimensions), and before a second line it labelled all of
    # 86_01 "walk" (the jump lost); a window reaching before the first frame was taken as it was.
    path = tmp_path / "x.segments.txt"
    path.write_text(f"86 01\n{line}\njump 1100 1150 1200\n")
    with pytest.raises(MocapFormatError, match=r"x.segments.txt:2: frames are counted from 1"):
        read_segment_labels(path)
    report = tmp_path / "r.json"
    report.write_text(json.dumps({"segments": [{"source": "86_01.amc.gz", "start": 0, "end": 4579, "node": 1}],
                                  "nodes": [{"id": 0}, {"id": 1}]}))
    result = run_primctl("eval", report, "--labels", path, "--no-baselines", check=False)
    assert result.returncode == 3 and "x.segments.txt:2: frames are counted from 1" in result.stderr, result.stderr


@pytest.mark.parametrize("text", ["", "\n\n  \n"])
def test_a_segment_file_without_labels_is_refused_naming_it(tmp_path, text):
    # An empty file was read as no recordings: eval said "no labels for 86_01 (labels know )" and "no recording of
    # the reports has labels (the labels know )", naming neither the file nor what was wrong with it.
    path = tmp_path / "x.segments.txt"
    path.write_text(text)
    with pytest.raises(MocapFormatError, match=r"x.segments.txt: no labels in it"):
        read_segment_labels(path)


def test_boundary_score_counts_hits_in_widened_windows(cmu):
    truth = {t.recording: t for t in read_segment_labels(cmu / "86.segments.txt")}["86_01"]
    # windows [500,600] [1100,1200] [1980-50..] ...; widened by 60 frames at 120 fps
    predicted = [445, 1270, 1500, 2500, 4579]
    score = boundary_score(predicted, truth, frame_rate=120)
    assert score.true_boundaries == 6
    assert score.predicted == 4            # 4579 is the end of the labels, not a boundary
    assert score.recalled == 2             # 550 (445 within 440..660) and 2500
    assert score.precise == 2
    assert score.recall == pytest.approx(2 / 6) and score.precision == pytest.approx(0.5)
    empty = boundary_score([], truth, frame_rate=120)
    assert empty.recalled == 0 and np.isnan(empty.precision)
