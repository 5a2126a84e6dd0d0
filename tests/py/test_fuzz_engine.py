"""Seeded fuzzing of the live engine and the live controller over real LCM, each in a private network namespace:
thousands of mutated packets of every message type. The engine must stay up, count every input packet once,
and learn from a real stream afterwards; a session must save everything it reports while its bus is full of junk
and forged messages. `benchmarks/fuzz_engine.py` runs the same fuzzing longer."""

import sys
from pathlib import Path

import pytest

from test_engine import run_in_namespace

HELPERS = Path(__file__).parent / "helpers"


@pytest.mark.parametrize("input_kind,cases", [("joints", 1500), ("markers", 1000)])
def test_the_engine_survives_thousands_of_mutated_packets_of_every_type(input_kind, cases):
    result = run_in_namespace(sys.executable, HELPERS / "lcm_fuzz.py", "engine", "--cases", cases, "--seed", 3,
                              "--input", input_kind, timeout=600)
    assert result["alive_throughout"], result["stderr_tail"]
    assert result["exit"] == 0, result["stderr_tail"]
    assert all(sum(by_mutation.values()) == cases for by_mutation in result["sent"].values())
    after, final = result["after_fuzz"], result["final"]
    # Every packet on the input channel is counted exactly once: used, or dropped for a stated reason.
    assert result["accounted_after_fuzz"] == result["on_input"], (after, result["on_input"])
    # The mutations reached every check: malformed packets, other bodies or out-of-range values, stale frames.
    assert after["dropped_messages"] > 0 and after["rejected_frames"] > 0
    # Then a real stream is learned as if nothing had happened (a restarted numbering is a new stream): every
    # frame of it is learned or, lost on a busy machine's bus, counted as lost (all but the last few: a loss at
    # the very end has no later frame to show it).
    learned = final["frames"] - after["frames"]
    lost = final["missing_frames"] - after["missing_frames"]
    assert learned + lost >= result["streamed"] - 10 and learned >= 0.9 * result["streamed"], (after, final)
    assert final["segments"] - after["segments"] >= 3
