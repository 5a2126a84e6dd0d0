"""Longer fuzzing runs of primctl's file readers (the same mutations as tests/py/test_fuzz_readers.py, from
tests/py/helpers/fuzzing.py): cases per second and outcome counts per reader, and the first findings.

    .venv/bin/python benchmarks/fuzz_readers.py --cases 20000 --seed 7 [--reader bvh ...]

A finding is an exception other than the reader's documented error, or a refusal whose message does not name
the file (or its line). The bus recordings (mcap, lcmlog, 'mcap source') are read by primctl.sources.logs.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "py" / "helpers"))

import fuzzing  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", type=int, default=5000, help="cases per reader")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--reader", action="append", help="only these readers (default: all)")
    parser.add_argument("--budget", type=float, default=None, help="seconds per reader at most")
    args = parser.parse_args()
    targets = fuzzing.targets()
    chosen = args.reader or list(targets)
    unknown = [name for name in chosen if name not in targets]
    if unknown:
        parser.error(f"unknown readers {unknown} (known: {', '.join(targets)})")
    total_findings = 0
    with tempfile.TemporaryDirectory() as folder:
        for name in chosen:
            counts, findings, done, seconds = fuzzing.run(targets[name], args.cases, args.seed,
                                                          Path(folder) / name.replace(" ", "_"), args.budget)
            outcome = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
            print(f"{name:16s} {done:7d} cases {done / max(seconds, 1e-9):8.0f}/s  {outcome}", flush=True)
            for case, found in findings[:5]:
                print(f"    case {case} ({found.mutation}): {found.error[:200]} {found.problem}")
            total_findings += len(findings)
    print(f"seed {args.seed}: {total_findings} findings")
    return 1 if total_findings else 0


if __name__ == "__main__":
    sys.exit(main())
