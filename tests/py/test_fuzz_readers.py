"""Seeded, bounded mutation fuzzing of every file reader (the mutations: tests/py/helpers/fuzzing.py, shared with
benchmarks/fuzz_readers.py): each case parses, or raises the reader's documented error naming the file (and the
line, where the error says one). Never another exception type."""

import pytest

import fuzzing

SEED = 20240610
# Cases per reader: thousands in all (the AMC reader gets both the plain and the gzip file), about a minute on
# two cores for the whole file.
CASES = {"amc": 1500, "amc.gz": 1000, "asf": 1500, "bvh": 2500, "c3d": 2000, "trc": 2000, "settings": 2500,
         "segments labels": 2500, "labels12": 2500}
LOG_CASES = 1000


@pytest.fixture(scope="module")
def targets():
    return fuzzing.targets()


def _describe(findings):
    return "\n".join(f"case {case} ({outcome.mutation}): {outcome.error} {outcome.problem}"
                     for case, outcome in findings[:10])


@pytest.mark.parametrize("name", sorted(CASES))
def test_reader_parses_or_refuses_with_its_error(targets, tmp_path, name):
    counts, findings, done, _ = fuzzing.run(targets[name], CASES[name], SEED, tmp_path)
    assert done == CASES[name]
    assert not findings, f"{name}: {len(findings)} findings (seed {SEED}):\n{_describe(findings)}"
    # The mutations reach both sides of the reader.
    assert counts["parsed"] > 0 and counts["refused"] > CASES[name] // 10, counts


@pytest.mark.parametrize("name", ["mcap", "lcmlog", "mcap source"])
def test_bus_recordings_parse_or_are_refused_naming_the_file(targets, tmp_path, name):
    """The MCAP and LCM-log readers (primctl.sources.logs) turn whatever their parsers raise (mcap's EndOfFile,
    InvalidMagic, RecordLengthLimitExceeded, ZstdError, UnicodeDecodeError, KeyError, ... all escaped before) into
    one format error naming the file."""
    counts, findings, done, _ = fuzzing.run(targets[name], LOG_CASES, SEED, tmp_path)
    assert done == LOG_CASES
    assert not findings, f"{name}: {len(findings)} findings (seed {SEED}):\n{_describe(findings)}"
    # The mutations reach what the reader cannot take as it is: refused, or (an LCM log's message on a channel
    # whose name is not UTF-8) read without it, with a warning.
    assert counts["parsed"] > 0 and counts["refused"] + counts["parsed with a warning"] > 0, counts


def test_the_same_seed_gives_the_same_cases(tmp_path, targets):
    import random

    raw = targets["bvh"].seed_input
    first = [fuzzing.mutate(raw, random.Random(f"{SEED}/bvh/{k}")) for k in range(50)]
    again = [fuzzing.mutate(raw, random.Random(f"{SEED}/bvh/{k}")) for k in range(50)]
    assert first == again and len({m for _, m in first}) > 40


def test_the_cases_longer_runs_found_stay_fixed(targets, tmp_path):
    """`benchmarks/fuzz_readers.py --cases 3000 --seed 7` found these: an MCAP whose joint frames all fail to
    decode made LogSource raise LCM's bare ValueError('Decode error')."""
    target = targets["mcap source"]
    raw = fuzzing.seed_bytes(target, tmp_path)
    for case in (896, 1185, 1340, 1571, 2433):
        outcome = fuzzing.run_case(target, raw, case, 7, tmp_path)
        assert outcome.kind in ("parsed", "refused") and not outcome.problem, (case, outcome)


def test_the_trc_cases_longer_runs_found_stay_fixed(targets, tmp_path):
    """`benchmarks/fuzz_readers.py --cases 4000 --seed 2 --reader trc` found this: a header whose NumFrames is
    inf escaped as OverflowError (int of an infinite float)."""
    target = targets["trc"]
    raw = fuzzing.seed_bytes(target, tmp_path)
    outcome = fuzzing.run_case(target, raw, 3818, 2, tmp_path)
    assert outcome.kind in ("parsed", "refused") and not outcome.problem, outcome
