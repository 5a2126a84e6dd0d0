"""Captures at other frame rates than CMU's 120 Hz (a lab's 100, 150, 200 or 250 Hz, video keypoints at 25 Hz, a
film's 24 fps) are processed at the same 30 Hz, by a ratio that need not be whole, below 1 by interpolation
(cpp/include/primctl/segmentation/preprocessor.hpp): they learn into the knowledge bases of 120 Hz captures,
offline and live, and their segments are where the 120 Hz ones are in time, in the recording's own frames."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import primctl
from conftest import run_primctl
from primctl import data
from primctl.config import Config, ConfigError, config_from_dict
from primctl.kb.store import KnowledgeBaseError
from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
from primctl.mocap import read_amc, read_asf, read_bvh
from primctl.mocap.bvh import write_bvh
from primctl.pipeline.segmentation import processed_rate, segmenter_settings

RATES = (100, 200, 250, 50, 25, 24)


@pytest.fixture(scope="module")
def takes(tmp_path_factory):
    """86_01 as BVH files at 120 Hz and at each of RATES: its joint angles (each unwrapped) linearly interpolated
    at the other rate's instants over the same span of time, the same motion at the same speed."""
    folder = tmp_path_factory.mktemp("takes")
    skeleton = read_asf(data.CMU / "86.asf")
    motion = read_amc(data.recording("86_01"), skeleton=skeleton)
    hierarchy = asf_hierarchy(skeleton)
    names, frames = asf_motion_as_bvh(skeleton, hierarchy, motion.channel_names, motion.frames)
    at_120 = np.arange(len(frames)) / 120.0
    paths = {}
    for rate in (120, 30, *RATES):
        instants = np.arange(int((len(frames) - 1) * rate / 120) + 1) / rate
        values = np.empty((len(instants), frames.shape[1]))
        for c, name in enumerate(names):
            angles = np.unwrap(frames[:, c], period=360.0) if ".r" in name else frames[:, c]
            values[:, c] = np.interp(instants, at_120, angles)
        paths[rate] = folder / f"86_01_{rate}.bvh"
        write_bvh(paths[rate], hierarchy, names, values, float(rate))
    return paths


def _farthest(a: np.ndarray, b: np.ndarray) -> float:
    """The largest distance from a boundary in `a` to the nearest in `b` (seconds)."""
    return float(max(np.abs(b - x).min() for x in a))


@pytest.mark.parametrize("rate", RATES)
def test_a_capture_at_another_rate_learns_into_the_knowledge_base_of_its_120_hz_original(tmp_path, takes, rate):
    kb = tmp_path / "kb.db"
    original = primctl.learn([takes[120]], kb=kb)
    blocks = round(rate / 30)
    if abs(rate / blocks / 30 - 1) > 0.1:
        # Averaged in blocks of the nearest whole number of frames, as the rate was chosen before (100 Hz by 3:
        # 33.3 Hz; 50 Hz by 2: 25 Hz), or processed at its own rate as a slower stream was (25 Hz), it was refused.
        with pytest.raises(KnowledgeBaseError, match=f"gives {rate / blocks:g} "):
            primctl.learn([takes[rate]], config={"segmentation": {"downsample": blocks}}, kb=kb)
    other = primctl.learn([takes[rate]], kb=kb)
    frames = len(read_bvh(takes[rate]).frames)
    segments = [s for s in other.segments if s.source == str(takes[rate])]
    # In the recording's own frames: they cover it from its first frame to its last.
    assert segments[0].start == 0 and segments[-1].end == frames
    assert all(a.end == b.start for a, b in zip(segments, segments[1:]))
    ours = np.array(original.boundaries(takes[120])) / 120.0
    if rate < 30:
        # Interpolated, against the motion sampled at 30 Hz (which has one boundary more than the 120 Hz blocks'
        # averages: 13.6 s).
        ours = np.array(primctl.learn([takes[30]]).boundaries(takes[30])) / 30.0
    theirs = np.array(other.boundaries(takes[rate])) / rate
    assert len(ours) >= 10 and len(theirs) == len(ours)
    # Measured: at most 0.007 s (100, 200, 250 Hz) and 0.033 s (50 Hz) apart, a processed frame being 0.033 s;
    # 0.04 s (25 Hz, one input frame) and 0.058 s (24 Hz, 1.4) from the 30 Hz take's.
    assert max(_farthest(ours, theirs), _farthest(theirs, ours)) <= (0.05 if rate > 30 else 1 / rate + 1 / 30)
    with primctl.KnowledgeBase(kb) as learned:
        assert learned.frame_rate == 30.0 and len(learned.sessions()) == 2


def test_primctl_learn_segments_a_25_hz_capture_as_its_30_hz_one_and_learns_it_into_their_knowledge_base(tmp_path,
                                                                                                          takes):
    """A stream slower than input.processing_rate (video keypoints at 25 Hz, a BVH at 24 fps) was processed at its
    own rate: its windows 1.2 s instead of 1 s (86_01 at 25 Hz: 11 boundaries, at 30 Hz 15), and a knowledge base
    learned at 30 Hz refused it (exit 5, "gives 25 ... 17% off in time"). It is upsampled to 30 Hz: the same
    boundaries within a 25 Hz frame, in its own frames, and it learns into the 30 Hz knowledge base."""
    kb = tmp_path / "kb.db"
    reports = {rate: tmp_path / f"r{rate}.json" for rate in (30, 25)}
    run_primctl("learn", takes[30], "--kb", kb, "--report", reports[30])
    run_primctl("learn", takes[25], "--report", reports[25])
    starts = {}
    for rate, report in reports.items():
        segments = json.loads(report.read_text())["segments"]
        frames = len(read_bvh(takes[rate]).frames)
        assert segments[0]["start"] == 0 and segments[-1]["end"] == frames
        starts[rate] = np.array([s["start"] for s in segments[1:]]) / rate
    assert len(starts[30]) >= 10 and len(starts[25]) == len(starts[30])
    # Measured: at most 0.04 s apart, one 25 Hz frame.
    assert max(_farthest(starts[30], starts[25]), _farthest(starts[25], starts[30])) <= 1 / 25 + 1e-9
    result = run_primctl("learn", takes[25], "--kb", kb, check=False)
    assert result.returncode == 0, result.stderr
    with primctl.KnowledgeBase(kb) as learned:
        assert learned.frame_rate == 30.0 and len(learned.sessions()) == 2
    # Processed at its own rate by hand (segmentation.downsample = 1), it is refused as before, and told how.
    own_rate = tmp_path / "own_rate.toml"
    own_rate.write_text("[segmentation]\ndownsample = 1\n")
    refused = run_primctl("learn", takes[25], "--kb", kb, "--config", own_rate, check=False)
    assert refused.returncode == 5 and "gives 25" in refused.stderr and "17% off in time" in refused.stderr
    assert "set segmentation.downsample to its frame rate over 30" in refused.stderr, refused.stderr


def test_the_ratio_is_the_frame_rate_over_the_processing_rate_unless_set():
    motion = read_amc(data.recording("13_30"))
    # Slower than the processing rate, below 1: upsampled (it was 1, a 24 Hz stream processed at 24 Hz).
    for rate, ratio in ((120.0, 4.0), (100.0, 10 / 3), (250.0, 25 / 3), (30.0, 1.0), (25.0, 5 / 6), (24.0, 0.8),
                        (1.0, 1 / 30)):
        motion.frame_rate = rate
        settings = segmenter_settings(motion, Config())
        assert settings.downsample == pytest.approx(ratio, rel=1e-15), rate
        assert processed_rate(rate, settings) == 30.0, rate
    # Set, it is kept, whole or not: blocks of 4 frames at 100 Hz are 25 Hz.
    for downsample in (4, 2.5):
        config = config_from_dict({"segmentation": {"downsample": downsample}})
        settings = segmenter_settings(motion, config)
        assert settings.downsample == downsample
        assert processed_rate(100.0, settings) == 100.0 / downsample
    # Every ratio down to 0.01 (a stream a hundred times slower than it is processed), 0.5 too.
    assert config_from_dict({"segmentation": {"downsample": 0.5}}).segmentation.downsample == 0.5
    with pytest.raises(Exception, match=r"segmentation.downsample = 0.005 is out of range \[0.01, 1000\]"):
        config_from_dict({"segmentation": {"downsample": 0.005}})
    # A processing rate more than a hundred times the stream's is said, with both rates.
    fast = config_from_dict({"input": {"processing_rate": 3000}})
    motion.frame_rate = 25.0
    with pytest.raises(ConfigError, match=r"13_30 at 25 Hz cannot be processed at input.processing_rate = 3000 Hz"):
        segmenter_settings(motion, fast)


def test_primd_learns_a_100_hz_capture_into_the_knowledge_base_of_its_120_hz_original(tmp_path, takes):
    """The live path: primctl start replays the 100 Hz take through primd (its engine downsampling by 10/3) into
    the knowledge base learned offline from the 120 Hz one; before, refused as 33.3 Hz against 30."""
    from primctl.live.netns import TEST_URL, in_namespace

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    kb = tmp_path / "kb.db"
    original = primctl.learn([takes[120]], kb=kb)
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", takes[100], "--kb", kb, "--speed", "8",
               "--url", TEST_URL, "--quiet", "--view-port", "0"]
    result = subprocess.run(in_namespace([str(c) for c in command]), capture_output=True, text=True, timeout=300,
                            cwd=tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    frames = len(read_bvh(takes[100]).frames)
    assert f"{frames} frames sent, {frames} processed (0 lost" in result.stdout, result.stdout
    with primctl.KnowledgeBase(kb) as learned:
        assert learned.frame_rate == 30.0 and len(learned.sessions()) == 2
        live = [s for s in learned.report()["segments"] if s["source"] == str(takes[100])]
    assert live and live[0]["start"] == 0 and live[-1]["end"] == frames
    ours = np.array(original.boundaries(takes[120])) / 120.0
    theirs = np.array([s["start"] for s in live[1:]]) / 100.0
    assert len(theirs) == len(ours)
    assert max(_farthest(ours, theirs), _farthest(theirs, ours)) <= 0.05


def test_primd_is_configured_with_the_ratio_of_a_100_hz_stream_unchanged(tmp_path, takes):
    """primctl start's configuration lines give primd the ratio 10/3 as the double it is (not 3 or 3.33)."""
    from primctl.live.controller import engine_settings
    from primctl.live.engine_config import engine_config_text, primd_executable
    from primctl.sources import MarkerOptions, Recording

    program = os.path.join(os.path.dirname(primd_executable()), "primd-settings")
    if not os.path.exists(program):
        pytest.skip("primd-settings is not built (PRIMCTL_BUILD_ENGINE=OFF)")
    settings, kind, _ = engine_settings(Recording(str(takes[100]), MarkerOptions()), Config())
    assert kind == "joints" and settings.segmentation.downsample == 100 / 30
    path = tmp_path / "primd.conf"
    path.write_text(engine_config_text(settings, kind))
    result = subprocess.run([program, str(path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    printed = dict(line.split(" = ", 1) for line in result.stdout.splitlines())
    assert float(printed["segmentation.downsample"]) == 100 / 30
