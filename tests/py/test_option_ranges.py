"""Numbers on the command line are checked where they are parsed (cli.py's argparse types): out of range, not a
number, or in a combination that would be ignored, each is a usage error (exit status 2) naming the option,
before anything is read or written. A hostile run found seeds, steps and primitive numbers that ended in
internal errors (exit status 70), a negative walk length taken as another, and options silently ignored."""

from __future__ import annotations

import pytest

from conftest import run_primctl
from primctl import data
from primctl.cli import MAX_SAMPLE_STEPS

AMC = data.recording("86_01")


def _usage_error(result, *words):
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr and "internal error" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    for word in words:
        assert word in result.stderr, result.stderr


@pytest.mark.parametrize("options, named", [
    (["--from", "1", "--sample", "3", "--seed", "-1"], "--seed"),
    (["--from", "1", "--sample", "3", "--seed", "18446744073709551616"], "--seed"),
    (["--from", "1", "--to", "99999999999999999999"], "--to"),
    (["--from", "99999999999999999999", "--to", "2"], "--from"),
    (["--from", "0", "--to", "2"], "--from"),
    (["--from", "1", "--sample", "99999999999999999999"], "--sample"),
    (["--from", "1", "--sample", "-1"], "--sample"),
    (["--from", "1", "--sample", str(MAX_SAMPLE_STEPS + 1)], "--sample"),
    (["--from", "1", "--sample", "2.5"], "--sample"),
    (["--from", "1", "--to", "2", "--sample", "3"], "not allowed with"),
    # int() reads these as 10 and 5: not what anyone types a number as.
    (["--from", "1_0", "--to", "2"], "--from"),
    (["--from", "\u0665", "--to", "2"], "--from"),
])
def test_sequence_numbers_out_of_range_are_usage_errors(tmp_path, options, named):
    # (the knowledge base need not exist: the options are refused before it is opened)
    _usage_error(run_primctl("sequence", "--kb", tmp_path / "base.db", *options, check=False), named)


def test_generate_s_primitive_number_is_checked(tmp_path):
    for number in ("0", "-3", "99999999999999999999"):
        _usage_error(run_primctl("generate", "--kb", tmp_path / "base.db", "--primitive", number, "-o",
                                 tmp_path / "m.csv", check=False), "--primitive")


def test_the_virtual_markers_seed_is_checked_before_anything_is_written(tmp_path):
    kb = tmp_path / "v.db"
    for value in ("-1", "18446744073709551616", "x"):
        _usage_error(run_primctl("learn", AMC, "--virtual-markers", "--seed", value, "--kb", kb, check=False),
                     "--seed")
        assert not kb.exists()  # (it used to be left empty)
        _usage_error(run_primctl("retarget", AMC, "--robot", "g1", "--virtual-markers", "--seed", value, "-o",
                                 tmp_path / "r.csv", check=False), "--seed")
        _usage_error(run_primctl("start", "--source", AMC, "--virtual-markers", "--seed", value, "--no-view",
                                 check=False), "--seed")


@pytest.mark.parametrize("options, named", [
    (["--frame-rate", "0"], "--frame-rate"),       # ZeroDivisionError, exit 70
    (["--frame-rate", "nan"], "--frame-rate"),     # ValueError
    (["--frame-rate", "inf"], "--frame-rate"),     # OverflowError
    (["--frame-rate", "-5"], "--frame-rate"),      # scored as if time ran backwards, exit 0
    (["segments", "--kernel-cpd-penalty", "0"], "--kernel-cpd-penalty"),    # ruptures' AssertionError, exit 70
    (["segments", "--kernel-cpd-penalty", "nan"], "--kernel-cpd-penalty"),
    (["segments", "--kernel-cpd-penalty", "-1"], "--kernel-cpd-penalty"),
    (["segments", "--kernel-cpd-penalty", "inf"], "--kernel-cpd-penalty"),  # a table of nan, exit 0
])
def test_eval_numbers_out_of_range_are_usage_errors(tmp_path, options, named):
    report = tmp_path / "r.json"
    report.write_text('{"segments": [{"source": "86_01.amc", "start": 0, "end": 100, "node": 0}], "nodes": []}')
    words = options[:1] if options[0] == "segments" else []
    result = run_primctl("eval", *words, report, "--labels", data.CMU / "86.segments.txt",
                         *options[len(words):], check=False)
    _usage_error(result, named)



@pytest.mark.parametrize("setting, named", [("tree.accept_factor=abc", "'abc' is not a number or a list"),
                                            ("tree.accept_factor=0.5=1", "'0.5=1' is not a number or a list"),
                                            ("tree.accept_factor=[1,2", "'[1,2' is not a number or a list"),
                                            ("input.exclude_joints=['lfemurr']", "lfemurr")])
def test_the_learning_benchmark_refuses_a_bad_setting_in_one_line(setting, named):
    # `benchmarks/learning_quality.py --set` ended in a Python traceback for a value that is not a number or a
    # list, and for a joint to leave out that the recordings do not have.
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "benchmarks" / "learning_quality.py"
    result = subprocess.run([sys.executable, str(script), "--quick", "--set", setting], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 1 and "Traceback" not in result.stderr, result.stderr
    assert named in result.stderr.strip().splitlines()[-1]
