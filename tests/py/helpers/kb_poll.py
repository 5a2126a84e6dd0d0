"""Watching a knowledge base that another process is writing, without touching it (read-only SQLite)."""

import os
import sqlite3
import time
import urllib.parse


def wait_for_count(path, query: str, at_least: int, running, timeout: float = 60.0, every: float = 0.05) -> int:
    """Polls `query` (a COUNT) until it reaches at_least, running() turns false or the timeout passes; returns the
    last count read. A locked or half-written file is read again at the next poll."""
    deadline = time.time() + timeout
    count = 0
    while time.time() < deadline and running():
        time.sleep(every)
        try:
            db = sqlite3.connect(f"file:{urllib.parse.quote(os.path.abspath(path))}?mode=ro", uri=True, timeout=every)
            count = db.execute(query).fetchone()[0]
            db.close()
        except sqlite3.Error:
            continue
        if count >= at_least:
            break
    return count


def poll_restores(path, running, at_most: int = 400, every: float = 0.0) -> tuple[int, list[str]]:
    """Restores the knowledge base another process is writing, over and over (as `primctl kb info` would), until
    running() turns false or at_most restores were done; returns (restores done, the errors they gave). A file
    not created yet, or one whose creation is under way, is polled again."""
    from primctl.kb.store import KnowledgeBaseError, open_knowledge_base

    done, errors = 0, []
    while running() and done < at_most:
        time.sleep(every)
        try:
            kb = open_knowledge_base(path)
        except KnowledgeBaseError:
            continue  # not there yet, or its schema is being written
        try:
            restored = kb.restore()
            if restored is not None:
                done += 1
        except KnowledgeBaseError as error:
            done += 1
            errors.append(str(error))
        finally:
            kb.close()
    return done, errors
