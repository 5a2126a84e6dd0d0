"""benchmarks/learning_quality.py on recordings a researcher gives (--recordings, --labels): the issue's figures on
other labelled trials than the bundled ones."""

import subprocess
import sys
from pathlib import Path

import pytest

from primctl import data

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "learning_quality.py"


def quality(*arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), "--quick", *arguments], capture_output=True, text=True,
                          timeout=600)


def without_timing(output: str) -> list[str]:
    return [line for line in output.splitlines() if not line.startswith("(")]


def test_orders_of_any_number_of_recordings():
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        import learning_quality
    finally:
        sys.path.remove(str(SCRIPT.parent))
    assert learning_quality.ORDERS["interleaved"] == ["13_29", "86_01", "13_30", "86_09"]
    orders = learning_quality.orders_of(["a", "b", "c", "d", "e"])
    assert orders == {"default": ["a", "b", "c", "d", "e"], "reversed": ["e", "d", "c", "b", "a"],
                      "interleaved": ["c", "a", "d", "b", "e"]}
    assert learning_quality.orders_of(["a"])["interleaved"] == ["a"]


def test_recordings_given_by_path_measure_as_the_bundled_ones():
    paths = [str(data.recording(name)) for name in data.DEMO_RECORDINGS]
    given = quality("--recordings", *paths, "--labels", *map(str, data.label_files()))
    bundled = quality()
    assert given.returncode == 0 and bundled.returncode == 0, given.stderr + bundled.stderr
    assert "recognition " in given.stdout and "final V-measure" in given.stdout
    assert without_timing(given.stdout) == without_timing(bundled.stdout)


def test_recordings_in_another_order_are_learned_in_it():
    names = data.DEMO_RECORDINGS[::-1]
    given = quality("--recordings", *[str(data.recording(name)) for name in names], "--labels",
                    *map(str, data.label_files()))
    assert given.returncode == 0, given.stderr
    assert given.stdout.splitlines()[0].startswith(f"one pass, default order ({', '.join(names)}, 120 Hz)")


@pytest.mark.parametrize("arguments, said", [
    (["--recordings", "RECORDING"], "--recordings and --labels go together"),
    (["--labels", "LABELS"], "--recordings and --labels go together"),
    (["--recordings", "RECORDING", "--labels", "LABELS", "--frame-rate", "0"], "--frame-rate 0"),
])
def test_the_recordings_options_refuse_what_cannot_be_measured(arguments, said):
    swap = {"RECORDING": str(data.recording("86_01")), "LABELS": str(data.label_files()[0])}
    result = quality(*[swap.get(a, a) for a in arguments])
    assert result.returncode == 2 and said in result.stderr, result.stderr


def test_a_recording_without_labels_or_unreadable_is_named(tmp_path):
    labels_13 = str(data.label_files()[1])  # 13_29's only
    result = quality("--recordings", str(data.recording("86_01")), "--labels", labels_13)
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "86_01.amc.gz: no labels for 86_01 in --labels (they label 13_29)" in result.stderr

    broken = tmp_path / "13_29.amc"
    broken.write_text("garbage\n")
    result = quality("--recordings", str(broken), "--labels", labels_13)
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert f"{broken}:1:" in result.stderr

    bad_labels = tmp_path / "mine.segments.txt"
    bad_labels.write_text("not a block\n")
    result = quality("--recordings", str(data.recording("86_01")), "--labels", str(bad_labels))
    assert result.returncode == 1 and f"--labels: {bad_labels}:1:" in result.stderr, result.stderr

    twice = quality("--recordings", str(data.recording("13_29")), str(data.recording("13_29")), "--labels", labels_13)
    assert twice.returncode == 1 and "a second recording named 13_29" in twice.stderr, twice.stderr


def test_bvh_recordings_are_measured_and_rates_that_differ_refused(tmp_path):
    # A researcher's labelled trials as BVH (LAFAN1's, CMU's conversions): read at their own rate, which must be
    # one rate for all (the latencies are seconds).
    from primctl.kinematics.asf_bvh import asf_hierarchy, asf_motion_as_bvh
    from primctl.mocap import read_amc, read_asf
    from primctl.mocap.bvh import write_bvh

    skeleton = read_asf(data.CMU / "86.asf")
    hierarchy = asf_hierarchy(skeleton)
    for name, rate in (("13_29", 120.0), ("13_30", 60.0)):
        motion = read_amc(data.recording(name), skeleton=skeleton)
        frames = motion.frames if rate == 120.0 else motion.frames[::2]
        write_bvh(tmp_path / f"{name}.bvh", hierarchy, *asf_motion_as_bvh(skeleton, hierarchy, motion.channel_names,
                                                                          frames), rate)
    labels = [str(path) for path in data.label_files()[1:]]
    one = quality("--recordings", str(tmp_path / "13_29.bvh"), "--labels", *labels)
    assert one.returncode == 0 and one.stdout.startswith("one pass, default order (13_29, 120 Hz)"), one.stderr
    assert "final V-measure" in one.stdout
    both = quality("--recordings", str(tmp_path / "13_29.bvh"), str(tmp_path / "13_30.bvh"), "--labels", *labels)
    assert both.returncode == 1 and "recordings of different frame rates (13_29 120 Hz, 13_30 60 Hz)" in both.stderr


def test_recordings_of_subjects_whose_channels_differ_are_named_not_a_traceback(tmp_path):
    # Another subject's trial whose ASF lacks a dof (lclavicle without ry) was learned after the first into one
    # tree: a traceback, "CoreError: segment 16 has 44 values per frame, the tree 43".
    from test_other_subjects import write_subject

    other = write_subject(tmp_path, "87", drop_clavicle_ry=True, count=1200)
    labels = tmp_path / "87.segments.txt"
    labels.write_text("87 1\nwalk 500 550 600\njump 1100 1150 1200\n")
    result = quality("--recordings", str(data.recording("86_01")), str(other), "--labels", str(labels),
                     *map(str, data.label_files()))
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert "87_01.amc" in result.stderr and "86_01.amc.gz" in result.stderr and "lclavicle" in result.stderr
    reordered = write_subject(tmp_path, "88", dof_order="rz ry rx", count=1200)
    labels.write_text("88 1\nwalk 500 550 600\njump 1100 1150 1200\n")
    # A subject whose lfemur turns in other orders (dof rz ry rx): under the same channel names its values are other
    # angles, which one tree would learn as another motion (learn refuses it too); named, not measured together.
    result = quality("--recordings", str(data.recording("86_01")), str(reordered), "--labels", str(labels),
                     *map(str, data.label_files()))
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert "88_01.amc" in result.stderr and "lfemur" in result.stderr and "rotation orders" in result.stderr, \
        result.stderr
