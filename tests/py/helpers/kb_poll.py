"""Watching a knowledge base that another process is writing, without touching it (read-only SQLite)."""

import sqlite3
import time


def wait_for_count(path, query: str, at_least: int, running, timeout: float = 60.0, every: float = 0.05) -> int:
    """Polls `query` (a COUNT) until it reaches at_least, running() turns false or the timeout passes; returns the
    last count read. A locked or half-written file is read again at the next poll."""
    deadline = time.time() + timeout
    count = 0
    while time.time() < deadline and running():
        time.sleep(every)
        try:
            db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=every)
            count = db.execute(query).fetchone()[0]
            db.close()
        except sqlite3.Error:
            continue
        if count >= at_least:
            break
    return count
