"""`eval segments` reads each recording again for its baselines (fixed-length segments, KernelCPD): as the
recording it is (a BVH file too, not only AMC) and at the frame rate it is told (--frame-rate), the rate the
baseline's preprocessing and minimum segment length depend on."""

from __future__ import annotations


import numpy as np
import pytest

from amc_pieces import every_other_frame
from conftest import run_primctl
from primctl import data
from primctl.config import Config
from primctl.evaluation.baselines import kernel_cpd_boundaries
from primctl.evaluation.evaluate import evaluate_segmentations, load_truths
from primctl.evaluation.metrics import boundary_score
from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
from primctl.mocap import read_amc, read_asf
from primctl.mocap.bvh import write_bvh


@pytest.fixture()
def labels(tmp_path):
    path = tmp_path / "86.segments.txt"
    path.write_text("86 1\nwalk 500 550 600\njump 1100 1150 1200\nwalk 1930 1980 2030\npunch 2400 2400 2400\n")
    return path


def test_eval_segments_of_a_bvh_recording_computes_its_baselines(tmp_path, labels):
    # The baselines read every source as AMC: "86_01.bvh:1: 'HIERARCHY' before the first frame number", exit 3.
    skeleton = read_asf(data.CMU / "86.asf")
    motion = read_amc(data.recording("86_01"))
    hierarchy = asf_hierarchy(skeleton)
    names, values = asf_motion_as_bvh(skeleton, hierarchy, motion.channel_names, motion.frames[:2400])
    bvh = tmp_path / "86_01.bvh"
    write_bvh(bvh, hierarchy, names, values, 120.0)
    report = tmp_path / "s.json"
    run_primctl("segment", bvh, "--report", report)
    result = run_primctl("eval", "segments", report, "--labels", labels, check=False)
    assert result.returncode == 0, result.stderr
    assert "KernelCPD" in result.stdout and any(line.startswith("86_01 ") for line in result.stdout.splitlines())


def test_the_kernel_cpd_baseline_reads_an_amc_file_at_the_rate_given(tmp_path, labels):
    # A 60 Hz trial: the baseline read it at 120 Hz whatever --frame-rate said (downsampled by 4, not 2).
    path = tmp_path / "86_01.amc"
    path.write_text(every_other_frame(data.recording("86_01"), 4800))
    truths = load_truths([labels])
    table = evaluate_segmentations({"86_01": (str(path), [])}, truths, Config(), 60.0)
    expected = boundary_score(kernel_cpd_boundaries(read_amc(path, frame_rate=60.0), Config()), truths["86_01"],
                              60.0)
    assumed = kernel_cpd_boundaries(read_amc(path), Config())
    told = kernel_cpd_boundaries(read_amc(path, frame_rate=60.0), Config())
    assert not np.array_equal(assumed, told)  # (the test tells the two apart)
    assert table.rows["86_01"][table.methods[2]] == expected
