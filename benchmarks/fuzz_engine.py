"""A long fuzzing run of the live engine over LCM (the test suite runs a short one, tests/py/test_fuzz_engine.py):

    .venv/bin/python benchmarks/fuzz_engine.py [--cases 20000] [--seeds 1,2,3] [--input joints,markers]

Each run starts the real primd inside its own private network namespace (UDP multicast never leaves it), sends
--cases mutated packets of every message type (seeded: a failure is reproduced by its seed), then a real stream,
and prints packets per second, what the engine counted, and whether every input packet was accounted for and
the stream learned afterwards.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HELPER = Path(__file__).resolve().parents[1] / "tests" / "py" / "helpers" / "lcm_fuzz.py"


def run(cases: int, seed: int, input_kind: str) -> dict:
    from primctl.live.netns import in_namespace

    command = in_namespace([sys.executable, HELPER, "engine", "--cases", cases, "--seed", seed, "--input", input_kind])
    result = subprocess.run(command, capture_output=True, text=True, timeout=max(600, cases // 10))
    if result.returncode != 0:
        return {"error": (result.stdout + result.stderr)[-2000:]}
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=20000, help="mutated packets per message type and run")
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--input", default="joints,markers")
    args = parser.parse_args()
    failures = 0
    for input_kind in args.input.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            r = run(args.cases, seed, input_kind)
            if "error" in r:
                failures += 1
                print(f"{input_kind} seed {seed}: the run failed:\n{r['error']}")
                continue
            after, final = r["after_fuzz"], r["final"]
            accounted = r["accounted_after_fuzz"] == r["on_input"]
            learned = final["frames"] - after["frames"]
            lost = final["missing_frames"] - after["missing_frames"]
            ok = r["alive_throughout"] and r["exit"] == 0 and accounted and learned + lost >= r["streamed"] - 10
            failures += not ok
            print(f"{input_kind} seed {seed}: {'ok' if ok else 'FAILED'}; {r['cases_per_type'] * len(r['sent']):,} "
                  f"packets in {r['fuzz_seconds']:.1f} s ({r['packets_per_second']:,.0f}/s with flow control); "
                  f"engine up {r['alive_throughout']}, exit {r['exit']}; input packets {r['on_input']:,}, accounted "
                  f"{r['accounted_after_fuzz']:,} (frames {after['frames']:,}, malformed "
                  f"{after['dropped_messages']:,}, "
                  f"foreign {after['foreign_messages']:,}, rejected {after['rejected_frames']:,}, out of order "
                  f"{after['out_of_order']:,}, failed {after['handler_errors']:,}; stream restarts "
                  f"{after['stream_restarts']:,}); then {learned:,} of {r['streamed']:,} real frames learned "
                  f"({lost} lost), "
                  f"{final['segments'] - after['segments']} segments")
    print(f"{failures} failed runs")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
