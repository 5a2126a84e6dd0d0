"""The knowledge base: exact restoration, refusal of bad files without touching them, survival of a kill."""

import signal
import sqlite3
import subprocess
import sys

import pytest
from kb_poll import wait_for_count

from primctl import data
from primctl.config import Config, config_from_dict
from primctl.knowledge import KnowledgeBaseError, SCHEMA_VERSION, open_knowledge_base
from primctl.learn_command import learn_files, learning_report


def _placements(report):
    return [(s["start"], s["end"], s["node"], s["recognized"]) for s in report["segments"]]


def test_resuming_from_the_knowledge_base_places_like_one_uninterrupted_run(tmp_path):
    files = [data.recording("13_30"), data.recording("86_09")]
    run, segments, _ = learn_files(files, Config(), quiet=True)
    together = learning_report(run, segments)
    kb_path = tmp_path / "kb.sqlite"
    reports = []
    for f in files:
        run, segments, kb = learn_files([f], Config(), kb_path=str(kb_path), quiet=True)
        kb.close()
        reports.append(learning_report(run, segments))
    assert _placements(together) == _placements(reports[0]) + _placements(reports[1])
    assert together["nodes"] == reports[1]["nodes"]
    assert together["edges"] == reports[1]["edges"]
    assert len(together["nodes"]) > 3  # something was learned


def test_sessions_and_files_are_recorded(tmp_path):
    kb_path = tmp_path / "kb.sqlite"
    _, _, kb = learn_files([data.recording("13_30")], Config(), kb_path=str(kb_path), command="test one",
                           quiet=True)
    kb.close()
    kb = open_knowledge_base(kb_path)
    sessions = kb.sessions()
    assert [s["command"] for s in sessions] == ["test one"]
    assert sessions[0]["finished"] is not None
    assert sessions[0]["files"][0]["frames"] == 2465 and sessions[0]["files"][0]["finished"]
    assert len(kb.segment_rows()) == sessions[0]["files"][0]["segments"]
    kb.close()


def test_garbage_file_is_refused_and_left_untouched(tmp_path):
    path = tmp_path / "kb.sqlite"
    path.write_bytes(b"this is not a database at all" * 10)
    before = path.read_bytes()
    with pytest.raises(KnowledgeBaseError, match="not a primctl knowledge base"):
        open_knowledge_base(path, create=True)
    assert path.read_bytes() == before


def test_foreign_sqlite_file_is_refused_and_left_untouched(tmp_path):
    path = tmp_path / "other.sqlite"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE t (x)")
    db.commit()
    db.close()
    before = path.read_bytes()
    with pytest.raises(KnowledgeBaseError, match="an SQLite file but not a primctl knowledge base"):
        open_knowledge_base(path, create=True)
    assert path.read_bytes() == before


def test_damaged_knowledge_base_is_refused_and_left_untouched(tmp_path):
    path = tmp_path / "kb.sqlite"
    _, _, kb = learn_files([data.recording("13_30")], Config(), kb_path=str(path), quiet=True)
    kb.db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    kb.close()
    raw = bytearray(path.read_bytes())
    for offset in range(4096 + 100, len(raw), 4096):  # scribble over every page after the first
        raw[offset:offset + 64] = b"\xff" * 64
    path.write_bytes(bytes(raw))
    before = path.read_bytes()
    with pytest.raises(KnowledgeBaseError):
        kb = open_knowledge_base(path)
        kb.restore()
    assert path.read_bytes() == before


def test_newer_schema_is_refused(tmp_path):
    path = tmp_path / "kb.sqlite"
    open_knowledge_base(path, create=True).close()
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    db.commit()
    db.close()
    before = path.read_bytes()
    with pytest.raises(KnowledgeBaseError, match=f"newer primctl \\(schema {SCHEMA_VERSION + 1}"):
        open_knowledge_base(path)
    assert path.read_bytes() == before


def test_changing_the_tree_settings_of_a_grown_knowledge_base_is_refused(tmp_path):
    path = tmp_path / "kb.sqlite"
    _, _, kb = learn_files([data.recording("13_30")], Config(), kb_path=str(path), quiet=True)
    kb.close()
    other = config_from_dict({"tree": {"accept_factor": 3.0}})
    with pytest.raises(KnowledgeBaseError, match="was built with tree.accept_factor = 0.5"):
        learn_files([data.recording("13_30")], other, kb_path=str(path), quiet=True)


def test_killed_learning_run_leaves_a_knowledge_base_that_resumes(tmp_path):
    path = tmp_path / "kb.sqlite"
    files = [str(data.recording(n)) for n in ("86_01", "86_09", "13_29", "13_30")]
    process = subprocess.Popen([sys.executable, "-m", "primctl.cli", "learn", *files, "--kb", str(path)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # Wait until something has been committed, then kill without warning.
    committed = wait_for_count(path, "SELECT COUNT(*) FROM segments", 5, lambda: process.poll() is None)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert committed >= 5, "the run finished or committed nothing before it could be killed"
    kb = open_knowledge_base(path)
    restored = kb.restore()
    saved_segments = len(kb.segment_rows())
    assert restored is not None and saved_segments >= committed
    interrupted = kb.sessions()[0]
    kb.close()
    assert interrupted["finished"] is None
    # Learning resumes from what was committed.
    run, segments, kb = learn_files([data.recording("13_30")], Config(), kb_path=str(path), quiet=True)
    kb.close()
    assert segments and segments[0].number >= restored.next_segment
    kb = open_knowledge_base(path)
    assert len(kb.segment_rows()) == saved_segments + len(segments)
    kb.close()


def test_kb_report_after_learning_file_by_file_equals_one_run(tmp_path):
    from primctl.kb_view import report_of

    files = [data.recording("13_30"), data.recording("86_09")]
    run, segments, _ = learn_files(files, Config(), quiet=True)
    together = learning_report(run, segments)
    kb_path = tmp_path / "kb.sqlite"
    for f in files:
        _, _, kb = learn_files([f], Config(), kb_path=str(kb_path), quiet=True)
        kb.close()
    from_kb = report_of(kb_path)
    key = lambda r: [(s["source"], s["start"], s["end"], s["node"], s["final_node"]) for s in r["segments"]]
    assert key(from_kb) == key(together)
    assert from_kb["nodes"] == together["nodes"] and from_kb["edges"] == together["edges"]
