"""A knowledge base many sessions learned into: its file size and the time to open it (and restore its tree)
after the first session and after the last, as ratios to the first, measured in this process.

    .venv/bin/python benchmarks/bench_kb_growth.py [--sessions 8] [--kept 40] [--history 0]

Each session learns the bundled 13_30 into the same file with tree.max_kept_exemplars = --kept (the tree then
holds at most that many segments, as a lab's knowledge base of months holds its 1000). With --history N, N
exemplars no node holds are first added to the file, as a primctl that kept every exemplar ever saved left
them (the next writer lets them go). The tree is the same whatever the file's size: what grows beyond it is
what nothing reads again.
"""

from __future__ import annotations

import argparse
import os
import sqlite3
import sys
import tempfile
import time


def opened(path: str) -> tuple[float, float]:
    """Seconds to open the knowledge base (checks included), and to restore its tree."""
    from primctl.kb.store import open_knowledge_base

    begin = time.perf_counter()
    kb = open_knowledge_base(path)
    after_open = time.perf_counter()
    try:
        kb.restore()
    finally:
        kb.close()
    return after_open - begin, time.perf_counter() - after_open


def rows(path: str) -> int:
    db = sqlite3.connect(path)
    try:
        return db.execute("SELECT COUNT(*) FROM exemplars").fetchone()[0]
    finally:
        db.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--sessions", type=int, default=8, help="sessions learned into the file")
    parser.add_argument("--kept", type=int, default=40, help="tree.max_kept_exemplars")
    parser.add_argument("--history", type=int, default=0, help="exemplars of history added before session 2")
    args = parser.parse_args(argv)

    from primctl import data
    from primctl.config import config_from_dict
    from primctl.pipeline.runs import learn_files

    config = config_from_dict({"tree": {"max_kept_exemplars": args.kept}})
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "kb.sqlite")
        figures, learned = [], 0
        for session in range(1, args.sessions + 1):
            if session == 2 and args.history:
                db = sqlite3.connect(path)
                with db:
                    row = db.execute("SELECT frames, dimension, data, model, own_log_likelihood FROM exemplars "
                                     "LIMIT 1").fetchone()
                    db.executemany("INSERT INTO exemplars VALUES (?, ?, ?, ?, ?, ?)",
                                   [(10 ** 9 + k, *row) for k in range(args.history)])
                db.close()
            _, segments, kb = learn_files([data.recording("13_30")], config, kb_path=path, quiet=True)
            kb.close()
            learned += sum(1 for s in segments if s.learned)
            opening, restoring = opened(path)
            figures.append((session, learned, rows(path), os.path.getsize(path), opening, restoring))
        first = figures[0]
        print(f"{args.sessions} sessions of 13_30 into one knowledge base, tree.max_kept_exemplars {args.kept}"
              + (f", {args.history} exemplars of history added before session 2" if args.history else ""))
        print("session  segments learned  exemplar rows  file MB  open s  restore s   (size, open: x session 1)")
        for session, total, kept, size, opening, restoring in figures:
            print(f"{session:7d}  {total:16d}  {kept:13d}  {size / 1e6:7.2f}  {opening:6.3f}  {restoring:9.3f}   "
                  f"({size / first[3]:.2f}, {opening / max(first[4], 1e-9):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
