"""The knowledge base: exact restoration, refusal of bad files without touching them, survival of a kill."""

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys

import pytest
from conftest import REPO, run_primctl
from kb_poll import poll_restores, wait_for_count

from primctl import data
from primctl.config import Config, config_from_dict
from primctl.kb.store import KnowledgeBaseError, SCHEMA_VERSION, open_knowledge_base
from primctl.pipeline.runs import learn_files
from primctl.kb.reports import learning_report
from primctl.pipeline.learning import SegmentRecord

PRIMCTL = str(REPO / ".venv" / "bin" / "primctl")
LONG_LEARN = [str(data.recording(n)) for n in ("86_01", "86_09", "13_29", "13_30")]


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
    from primctl.kb.view import report_of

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


# -- one writer at a time


def test_a_second_writer_is_refused_at_once_naming_the_holder_and_readers_are_not(tmp_path):
    path = tmp_path / "kb.sqlite"
    writer = open_knowledge_base(path, create=True)
    try:
        with pytest.raises(KnowledgeBaseError) as refused:
            open_knowledge_base(path, create=True)
        message = str(refused.value)
        assert str(path) in message and f"pid {os.getpid()}" in message and "\n" not in message
        reader = open_knowledge_base(path)  # readers need no lock
        assert reader.restore() is None
        reader.close()
    finally:
        writer.close()
    open_knowledge_base(path, create=True).close()  # released on close
    assert not os.path.exists(f"{path}.lock")  # and the sidecar is gone with it
    (tmp_path / "link.sqlite").symlink_to(path)
    writer = open_knowledge_base(path, create=True)
    try:
        with pytest.raises(KnowledgeBaseError, match="in use by another writer"):
            open_knowledge_base(tmp_path / "sub" / ".." / "link.sqlite", create=True)  # the same file
    finally:
        writer.close()


def test_two_learns_into_one_knowledge_base_the_second_is_refused_and_the_first_keeps_every_segment(tmp_path):
    path, report = tmp_path / "kb.sqlite", tmp_path / "first.json"
    first = subprocess.Popen([PRIMCTL, "learn", *LONG_LEARN, "--kb", str(path), "--report", str(report)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    committed = wait_for_count(path, "SELECT COUNT(*) FROM segments", 3, lambda: first.poll() is None)
    first.send_signal(signal.SIGSTOP)  # the first stays in the middle of its run while the second tries
    try:
        second = subprocess.run([PRIMCTL, "learn", str(data.recording("13_30")), "--kb", str(path)],
                                capture_output=True, text=True, timeout=300)
    finally:
        first.send_signal(signal.SIGCONT)
    _, first_errors = first.communicate(timeout=600)
    assert committed >= 3, "the first run finished or committed nothing before the second started"
    assert first.returncode == 0, first_errors
    assert second.returncode not in (0, 1), second.stderr  # refused (a known error), not a crash
    message = second.stderr.strip()
    assert message.count("\n") == 0 and str(path) in message
    assert f"pid {first.pid}" in message and "primctl learn" in message
    learned = json.loads(report.read_text())["segments"]
    kb = open_knowledge_base(path)
    rows, sessions = kb.segment_rows(), kb.sessions()
    kb.close()
    assert len(sessions) == 1 and sessions[0]["finished"] is not None
    assert [(r["source"], r["start"], r["end"]) for r in rows] == [(s["source"], s["start"], s["end"])
                                                                   for s in learned]


def test_a_writer_started_with_arguments_that_are_not_utf8_names_itself_escaped(tmp_path, monkeypatch):
    # The lock file records the holder's command line: a non-UTF-8 argument (demo --output in another
    # encoding) crashed there as an internal error.
    monkeypatch.setattr(sys, "argv", ["primctl", "demo", "--output", "out/\udcff\x1b[31m"])
    path = tmp_path / "kb.sqlite"
    writer = open_knowledge_base(path, create=True)
    try:
        with pytest.raises(KnowledgeBaseError) as refused:
            open_knowledge_base(path, create=True)
        assert "out/\\xff\\x1b[31m" in str(refused.value) and "\x1b" not in str(refused.value)
    finally:
        writer.close()


def test_a_live_session_in_its_own_network_namespace_names_itself_primctl(tmp_path, monkeypatch):
    # start --isolated runs the command again as `python -m primctl.entry`: a learn refused meanwhile was told the
    # knowledge base is in use by "pid N: entry.py start --source ...".
    import primctl.entry

    monkeypatch.setattr(sys, "argv", [primctl.entry.__file__, "start", "--source", "a.amc", "--kb", "kb.sqlite"])
    path = tmp_path / "kb.sqlite"
    writer = open_knowledge_base(path, create=True)
    try:
        with pytest.raises(KnowledgeBaseError) as refused:
            open_knowledge_base(path, create=True)
    finally:
        writer.close()
    assert f"(pid {os.getpid()}: primctl start --source a.amc --kb kb.sqlite)" in str(refused.value), refused.value


def test_a_killed_learn_leaves_no_stale_lock(tmp_path):
    path = tmp_path / "kb.sqlite"
    process = subprocess.Popen([PRIMCTL, "learn", *LONG_LEARN, "--kb", str(path)], stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    committed = wait_for_count(path, "SELECT COUNT(*) FROM segments", 3, lambda: process.poll() is None)
    with open(f"{path}.lock") as lock:  # the run holds the lock: its sidecar names it
        holder = lock.read()
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert committed >= 3
    assert f"pid {process.pid}" in holder
    assert os.path.exists(f"{path}.lock")  # the killed run could not remove it, but the kernel released the lock
    result = run_primctl("learn", data.recording("13_30"), "--kb", path)
    assert "saved in" in result.stderr


# -- segments are history


def test_a_segment_number_already_saved_is_refused_not_replaced(tmp_path):
    path = tmp_path / "kb.sqlite"
    _, _, kb = learn_files([data.recording("13_30")], Config(), kb_path=str(path), quiet=True)
    kb.close()
    kb = open_knowledge_base(path, create=True)
    try:
        restored = kb.restore()
        before = kb.segment_rows()
        kb.begin_session("test")
        taken = before[3]["number"]
        clash = SegmentRecord("other.amc", taken, 0, 10, 1, False, True, 1, 0.0)
        with pytest.raises(KnowledgeBaseError, match=f"{path}: segment {taken} is saved already"):
            kb.save(restored.tree, restored.graph, restored.last_primitive, restored.next_segment, [clash])
    finally:
        kb.close()
    kb = open_knowledge_base(path)
    assert kb.segment_rows() == before
    kb.close()


def test_a_continued_knowledge_base_updates_the_groups_of_older_segments(tmp_path):
    """Nodes, edges and the group a segment belongs to now are state, updated as learning goes on; learning
    into a continued knowledge base moves segments of the first session into groups formed in the second."""
    path = tmp_path / "kb.sqlite"
    for f in (data.recording("86_01"), data.recording("86_09")):
        _, _, kb = learn_files([f], Config(), kb_path=str(path), quiet=True)
        kb.close()
    kb = open_knowledge_base(path)
    rows = kb.segment_rows()
    kb.close()
    first = [r for r in rows if r["session"] == 1]
    assert any(r["final_node"] != r["node"] for r in first)


# -- reads see one state


class _CommitsBetweenReads:
    """A connection that lets another connection commit just before the first query that names `table`."""

    def __init__(self, db, table, commit):
        self.db, self.table, self.commit = db, table, commit

    def execute(self, sql, *args):
        if self.commit is not None and f"FROM {self.table}" in sql:
            self.commit, commit = None, self.commit
            commit()
        return self.db.execute(sql, *args)

    def __getattr__(self, name):
        return getattr(self.db, name)


def test_restore_reads_one_snapshot_while_a_writer_commits(tmp_path):
    path = tmp_path / "kb.sqlite"
    _, _, kb = learn_files([data.recording("13_30")], Config(), kb_path=str(path), quiet=True)
    nodes = len(kb.restore().tree.nodes)
    kb.close()

    def a_learner_commits():  # a new group of a new exemplar, as a learn writes them: both in one transaction
        other = sqlite3.connect(path)
        with other:
            other.execute("INSERT INTO exemplars SELECT 100000, frames, dimension, data, model, own_log_likelihood "
                          "FROM exemplars LIMIT 1")
            other.execute("INSERT INTO nodes SELECT 1000, 0, 1, has_model, model, radius, formation_cutoff, 1, 1, "
                          "'[]', '[]', '[100000]', distance_history FROM nodes WHERE id = 1")
        other.close()

    reader = open_knowledge_base(path)
    reader.db = _CommitsBetweenReads(reader.db, "nodes ORDER BY id", a_learner_commits)
    try:
        restored = reader.restore()  # read exemplars, then nodes: the commit came between them
    finally:
        reader.close()
    assert reader.db.commit is None  # the commit happened
    assert len(restored.tree.nodes) == nodes


def test_kb_info_while_a_learn_writes_always_sees_a_consistent_state(tmp_path):
    path = tmp_path / "kb.sqlite"
    writer = subprocess.Popen([PRIMCTL, "learn", *LONG_LEARN, "--kb", str(path)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        polls, errors = poll_restores(path, lambda: writer.poll() is None)
    finally:
        writer.wait(timeout=600)
    assert writer.returncode == 0
    assert polls >= 5, "the learn finished before the reader could look"
    assert errors == []


# -- a knowledge base that cannot be written


def _knowledge_base_with_one_recording(folder):
    path = folder / "kb.sqlite"
    _, _, kb = learn_files([data.recording("13_30")], Config(), kb_path=str(path), quiet=True)
    kb.close()
    return path


def _files_of(path):
    return {p.name: p.read_bytes() for p in path.parent.iterdir() if p.name.startswith(path.name)}


def _can_unshare_mounts() -> bool:
    return os.geteuid() == 0 and shutil.which("unshare") is not None and \
        subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode == 0


def _read_only(folder, command):
    """command run with `folder` read-only: a read-only bind mount in a private mount namespace for root (whom
    file permissions do not stop), the folder's and its files' permissions for anybody else."""
    if os.geteuid() == 0:
        script = 'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" "$0" && exec "$@"'
        return subprocess.run(["unshare", "-m", "sh", "-c", script, str(folder), *map(str, command)],
                              capture_output=True, text=True)
    modes = {p: p.stat().st_mode for p in [folder, *folder.iterdir()]}
    for p in modes:
        p.chmod(0o555 if p.is_dir() else 0o444)
    try:
        return subprocess.run(list(map(str, command)), capture_output=True, text=True)
    finally:
        for p, mode in modes.items():
            p.chmod(mode)


@pytest.mark.skipif(os.geteuid() == 0 and not _can_unshare_mounts(), reason="root needs a mount namespace")
def test_learning_into_a_read_only_knowledge_base_is_refused_with_one_clear_line(tmp_path):
    path = _knowledge_base_with_one_recording(tmp_path)
    before = _files_of(path)
    result = _read_only(tmp_path, [PRIMCTL, "learn", data.recording("86_09"), "--kb", path])
    assert result.returncode not in (0, 1), result.stderr
    message = result.stderr.strip()
    assert message.count("\n") == 0 and str(path) in message and "read-only" in message, message
    assert _files_of(path) == before
    info = _read_only(tmp_path, [PRIMCTL, "kb", "info", path])  # reading it still works
    assert info.returncode == 0 and "13_30" in info.stdout, info.stderr


@pytest.mark.skipif(os.geteuid() == 0 and not _can_unshare_mounts(), reason="root needs a mount namespace")
def test_naming_a_primitive_in_a_read_only_knowledge_base_is_refused_as_writing_not_learning(tmp_path):
    # kb name said "primctl cannot learn into it", which it was not asked to.
    path = _knowledge_base_with_one_recording(tmp_path)
    before = _files_of(path)
    result = _read_only(tmp_path, [PRIMCTL, "kb", "name", path, "1", "wave"])
    assert result.returncode not in (0, 1), result.stderr
    message = result.stderr.strip()
    assert str(path) in message and "read-only" in message and "cannot write to it" in message, message
    assert "learn" not in message, message
    assert _files_of(path) == before


def test_a_full_knowledge_base_is_a_clear_error_and_keeps_what_was_saved(tmp_path, monkeypatch):
    import primctl.pipeline.runs

    path = _knowledge_base_with_one_recording(tmp_path)
    kb = open_knowledge_base(path)
    saved = kb.segment_rows()
    kb.close()

    def with_little_room(where, **options):
        kb = open_knowledge_base(where, **options)
        pages = kb.db.execute("PRAGMA page_count").fetchone()[0]
        kb.db.execute(f"PRAGMA max_page_count = {pages + 4}")  # then SQLite's "database or disk is full"
        return kb

    monkeypatch.setattr(primctl.pipeline.runs, "open_knowledge_base", with_little_room)
    with pytest.raises(KnowledgeBaseError) as full:
        learn_files([data.recording("86_09")], Config(), kb_path=str(path), quiet=True)
    message = str(full.value)
    assert message.startswith(f"{path}: ") and "full" in message and "\n" not in message
    kb = open_knowledge_base(path, create=True)  # the failed run let go of it
    try:
        assert kb.restore() is not None
        rows = kb.segment_rows()
    finally:
        kb.close()
    assert rows[:len(saved)] == saved and len(rows) < len(saved) + 20


@pytest.mark.skipif(not _can_unshare_mounts(), reason="needs root and a mount namespace for a small file system")
def test_learning_onto_a_full_disk_stops_with_one_clear_line_and_keeps_what_was_saved(tmp_path):
    disk, kept = tmp_path / "disk", tmp_path / "kept"
    disk.mkdir()
    kept.mkdir()
    script = ('mount -t tmpfs -o size=320k tmpfs "$0" && "$1" learn "$2" --kb "$0/kb.sqlite" 2> "$3/stderr"; '
              'echo $? > "$3/rc"; cp "$0"/kb.sqlite* "$3"/')
    subprocess.run(["unshare", "-m", "sh", "-c", script, str(disk), PRIMCTL, str(data.recording("86_01")),
                    str(kept)], check=True)
    message = (kept / "stderr").read_text().strip()
    assert (kept / "rc").read_text().strip() not in ("0", "1"), message
    assert message.count("\n") == 0 and f"{disk}/kb.sqlite" in message and "full" in message, message
    path = kept / "kb.sqlite"
    kb = open_knowledge_base(path)
    assert kb.restore() is not None
    rows = kb.segment_rows()
    session = kb.sessions()[0]
    kb.close()
    assert rows and session["finished"] is None
    run, segments, _ = learn_files([data.recording("86_01")], Config(), quiet=True)
    assert [(r["start"], r["end"]) for r in rows] == [(s.start, s.end) for s in segments[:len(rows)]]
    _, more, kb = learn_files([data.recording("86_09")], Config(), kb_path=str(path), quiet=True)  # resumes
    kb.close()
    assert more and more[0].number >= len(rows)


def test_a_knowledge_base_that_turns_read_only_while_learning_is_a_clear_error(tmp_path, monkeypatch):
    import primctl.pipeline.runs

    path = _knowledge_base_with_one_recording(tmp_path)
    kb = open_knowledge_base(path)
    saved = kb.segment_rows()
    kb.close()

    def turning_read_only(where, **options):
        kb = open_knowledge_base(where, **options)
        kb.db.execute("PRAGMA query_only = ON")  # every write now fails: "attempt to write a readonly database"
        return kb

    monkeypatch.setattr(primctl.pipeline.runs, "open_knowledge_base", turning_read_only)
    with pytest.raises(KnowledgeBaseError) as refused:
        learn_files([data.recording("86_09")], Config(), kb_path=str(path), quiet=True)
    message = str(refused.value)
    assert message.startswith(f"{path}: could not save") and "read-only" in message
    kb = open_knowledge_base(path)
    assert kb.segment_rows() == saved and kb.restore() is not None
    kb.close()


# -- F11: a knowledge base edited by hand is refused as damaged, by every command that reads it

HAND_EDITS = {
    "exemplar data cut": "UPDATE exemplars SET data = substr(data, 1, length(data) - 3) "
                         "WHERE segment = (SELECT MIN(segment) FROM exemplars)",
    "distance history": "UPDATE nodes SET distance_history = randomblob(7)",
    "meta emptied": "DELETE FROM meta",
    "edges dropped": "DROP TABLE edges",
    "segments dropped": "DROP TABLE segments",
    "sessions changed": "ALTER TABLE sessions DROP COLUMN command",
    "placements text": "UPDATE nodes SET placements = 'many'",
    "channels not json": "UPDATE meta SET value = 'not json' WHERE key = 'channels'",
    # generate stopped with an internal error (exit 70) on these; kb info and sequence went on.
    "channels missing": "DELETE FROM meta WHERE key = 'channels'",
    "channels of another count": "UPDATE meta SET value = '[\"a.rx\"]' WHERE key = 'channels'",
    "processing rate 0": "UPDATE meta SET value = '0' WHERE key = 'processing_rate'",
    "angle scale negative": "UPDATE meta SET value = '-1' WHERE key = 'angle_scale'",
    # An integer past any float (JSON has no bound): its check overflowed (exit 70).
    "angle scale past any float": "UPDATE meta SET value = '1' || printf('%.400c', '0') WHERE key = 'angle_scale'",
    "last primitive huge": "UPDATE meta SET value = '9223372036854775807' WHERE key = 'last_primitive'",
    "next segment negative": "UPDATE meta SET value = '-5' WHERE key = 'next_segment'",
    "edge count near 2^63": "UPDATE edges SET count = 9223372036854775807",
    # Values of the right size that are not those learned: read as they were (learn then stopped with "a
    # training sequence is impossible under the current model", exit 6, naming no file).
    "exemplar data zeroed": "UPDATE exemplars SET data = zeroblob(length(data)) "
                            "WHERE segment = (SELECT MIN(segment) FROM exemplars)",
}


def _knowledge_base_with_transitions(folder):
    path = folder / "kb.sqlite"
    _, _, kb = learn_files([data.recording("86_01")], Config(), kb_path=str(path), quiet=True)
    kb.close()
    assert sqlite3.connect(path).execute("SELECT COUNT(*) FROM edges").fetchone()[0] > 0
    return path


@pytest.fixture(scope="module")
def learned_kb(tmp_path_factory):
    return _knowledge_base_with_transitions(tmp_path_factory.mktemp("learned"))


@pytest.mark.parametrize("edit", HAND_EDITS)
def test_a_knowledge_base_edited_by_hand_is_refused_as_damaged_by_every_command(tmp_path, learned_kb, edit,
                                                                                capsys, monkeypatch):
    from primctl import cli

    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))  # an internal error's log, if there is one
    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    db = sqlite3.connect(path)
    db.execute(HAND_EDITS[edit])
    db.commit()
    db.close()
    before = _files_of(path)
    commands = [["kb", "info", path], ["kb", "report", path, "-o", tmp_path / "r.json"],
                ["generate", "--kb", path, "--primitive", "1", "-o", tmp_path / "g.csv"],
                ["sequence", "--kb", path, "--from", "1", "--sample", "3"],
                ["learn", data.recording("86_09"), "--kb", path]]
    for command in commands:
        capsys.readouterr()
        status = cli.main([str(a) for a in command])
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if line.startswith("primctl:")]
        assert status == cli.EXIT_KNOWLEDGE_BASE, (command[:2], err)
        assert len(lines) == 1 and lines[0].startswith(f"primctl: {path}: damaged ("), (command[:2], err)
        assert _files_of(path) == before, command[:2]
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "g.csv").exists()


@pytest.mark.parametrize("value", ['{"of": [0], "sign": [2]}', "[1, 2]", '{"of": [0, 0], "sign": [1, 1]}'])
def test_a_mirror_map_edited_by_hand_is_refused_by_the_commands_that_learn(tmp_path, learned_kb, value, capsys):
    """The tree's mirror map a knowledge base records (meta 'mirror'): one that is not signs of +-1, not a map,
    or does not exchange the channels among themselves, is refused as damaged by learn and the file left as it
    was."""
    from primctl import cli

    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    db = sqlite3.connect(path)
    assert db.execute("SELECT value FROM meta WHERE key = 'mirror'").fetchone() is not None
    db.execute("UPDATE meta SET value = ? WHERE key = 'mirror'", (value,))
    db.commit()
    db.close()
    before = _files_of(path)
    capsys.readouterr()
    status = cli.main(["learn", str(data.recording("86_09")), "--kb", str(path)])
    err = capsys.readouterr().err
    assert status == cli.EXIT_KNOWLEDGE_BASE, err
    assert f"primctl: {path}: damaged (meta 'mirror'" in err, err
    assert _files_of(path) == before


@pytest.mark.parametrize("edit", ["DELETE FROM meta WHERE key = 'next_segment'",
                                  "UPDATE meta SET value = '0' WHERE key = 'next_segment'",
                                  "UPDATE meta SET value = (SELECT MAX(number) FROM segments) "
                                  "WHERE key = 'next_segment'"])
def test_learning_goes_on_numbering_past_every_saved_segment_whatever_meta_says(tmp_path, learned_kb, edit):
    # meta 'next_segment' lost or behind the saved segments: learn numbered its first segment as one saved, began a
    # session and saved its file, then stopped ("segment 0 is saved already", exit 5), the knowledge base changed.
    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    db = sqlite3.connect(path)
    saved = db.execute("SELECT * FROM segments ORDER BY number").fetchall()
    db.execute(edit)
    db.commit()
    db.close()
    result = run_primctl("learn", data.recording("86_09"), "--kb", path, check=False)
    assert result.returncode == 0, result.stderr
    db = sqlite3.connect(path)
    rows = db.execute("SELECT * FROM segments ORDER BY number").fetchall()
    assert rows[:len(saved)] == saved and len(rows) > len(saved)
    newest = saved[-1][0]
    assert [r[0] for r in rows[len(saved):]] == list(range(newest + 1, newest + 1 + len(rows) - len(saved)))
    assert json.loads(db.execute("SELECT value FROM meta WHERE key = 'next_segment'").fetchone()[0]) == rows[-1][0] + 1


def test_an_edge_count_that_would_overflow_is_never_saved(tmp_path):
    from primctl import _core
    from primctl.kb.store import MAX_COUNT

    path = _knowledge_base_with_transitions(tmp_path)
    writer = open_knowledge_base(path, create=True)
    try:
        restored = writer.restore(Config().tree.to_core())
        edge = restored.graph.edges[0]
        wrapped = _core.GraphEdge(edge.from_, edge.to, -2 ** 63)
        with pytest.raises(KnowledgeBaseError, match="count"):
            writer.save_state(restored.tree.nodes, [wrapped], restored.tree.dimension, restored.last_primitive,
                              restored.next_segment)
        with pytest.raises(KnowledgeBaseError, match="count"):
            writer.save_state(restored.tree.nodes, [_core.GraphEdge(edge.from_, edge.to, MAX_COUNT + 1)],
                              restored.tree.dimension, restored.last_primitive, restored.next_segment)
    finally:
        writer.close()
    assert sqlite3.connect(path).execute("SELECT count FROM edges WHERE source = ? AND target = ?",
                                         (edge.from_, edge.to)).fetchone()[0] == edge.count


def test_a_segment_row_edited_by_hand_is_refused_by_the_report(tmp_path, learned_kb):
    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    db = sqlite3.connect(path)
    db.execute("UPDATE segments SET start = 'x' WHERE number = 3")
    db.commit()
    db.close()
    result = run_primctl("kb", "report", path, "-o", tmp_path / "r.json", check=False)
    assert result.returncode == 5 and result.stderr.startswith(f"primctl: {path}: damaged (segment 3: "), \
        result.stderr
    assert len(result.stderr.splitlines()) == 1 and not (tmp_path / "r.json").exists()


def test_segments_of_a_stream_numbering_its_frames_beyond_2_53_are_reported_as_saved(tmp_path, learned_kb):
    # The engine takes any 64-bit frame number (a lab's bridge numbering frames by their time in nanoseconds:
    # 1.8e18, or one frame numbered 2^63 - 1), and a live session saves its segments by them; kb report, eval
    # and show segments then refused the knowledge base as damaged ("segment 1: start 9223372036854775807").
    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    kb = open_knowledge_base(path, create=True)
    first = len(kb.segment_rows())
    kb.begin_session("primctl start --source lcm")
    records = [SegmentRecord("lcm", first, 1_797_000_000_000_000_000, 1_797_000_000_033_000_000, 0, False, False, 0),
               SegmentRecord("lcm", first + 1, 2 ** 63 - 1, 2 ** 63 - 1, 0, False, False, 0),
               SegmentRecord("lcm", first + 2, -40, -2, 0, False, False, 0)]
    restored = kb.restore()
    kb.save(restored.tree, restored.graph, restored.last_primitive, first + 3, records)
    kb.close()
    report = json.loads(run_primctl("kb", "report", path).stdout)
    assert [(s["start"], s["end"]) for s in report["segments"][first:]] == [(r.start, r.end) for r in records]


# -- F15: kb info tells the session a writer is still writing from one that was interrupted

_HOLDING_WRITER = """
import sys
from primctl.kb.store import open_knowledge_base
kb = open_knowledge_base(sys.argv[1], create=True)
kb.begin_session("primctl learn still.amc --kb kb.sqlite")
kb.begin_file("still.amc", 100)
print("writing", flush=True)
sys.stdin.read()  # holds the lock until the test closes stdin or kills it
"""


def _session_lines(info: str) -> dict:
    """kb info's session lines by session number."""
    listed = info.split("\nsessions:\n", 1)[1].splitlines()
    return {line.split(":")[0].strip(): line for line in listed if line.startswith("  ") and line[2] != " "}


def test_kb_info_counts_the_segments_an_interrupted_session_saved(tmp_path, learned_kb):
    # A `start --kb` whose controller was killed (or a learn cut short) kept every segment it had saved, and kb
    # info listed its file with "? segments  (interrupted)".
    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    db = sqlite3.connect(path)
    session, source, saved = db.execute("SELECT session, source, COUNT(*) FROM segments GROUP BY session, source "
                                        "ORDER BY session LIMIT 1").fetchone()
    db.execute("UPDATE sessions SET finished = NULL WHERE id = ?", (session,))
    db.execute("UPDATE session_files SET finished = 0, segments = NULL WHERE session = ? AND source = ?",
               (session, source))
    db.commit()
    db.close()
    info = run_primctl("kb", "info", path).stdout
    assert f"{source}: " in info and f" frames, {saved} segments saved  (interrupted)" in info, info
    assert saved > 0


@pytest.mark.parametrize("marked", ["", " (markers)"])
def test_kb_info_counts_the_segments_an_interrupted_listening_session_saved(tmp_path, learned_kb, marked):
    # A `start --source lcm --kb` whose controller was killed (kill -9, a power cut) names its input "lcm URL"
    # (and " (markers)" for a marker stream) in its file line, its segments' source being "lcm": kb info said
    # "lcm udpm://...: 0 frames, 0 segments saved  (interrupted)" of a session that had saved 7 (and "0 segments
    # so far" while it ran). The knowledge base is written here as such a session writes it.
    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    db = sqlite3.connect(path)
    session, source, saved = db.execute("SELECT session, source, COUNT(*) FROM segments GROUP BY session, source "
                                        "ORDER BY session LIMIT 1").fetchone()
    live = "lcm udpm://239.255.76.67:7667?ttl=0" + marked
    db.execute("UPDATE sessions SET finished = NULL WHERE id = ?", (session,))
    db.execute("UPDATE session_files SET finished = 0, segments = NULL, frames = 0, source = ? WHERE session = ? "
               "AND source = ?", (live, session, source))
    db.execute("UPDATE segments SET source = 'lcm' WHERE session = ? AND source = ?", (session, source))
    db.commit()
    db.close()
    info = run_primctl("kb", "info", path).stdout
    assert saved > 0 and f"      {live}: 0 frames, {saved} segments saved  (interrupted)" in info, info


def test_kb_info_shows_the_session_being_written_in_progress_not_interrupted(tmp_path, learned_kb):
    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    db = sqlite3.connect(path)  # an earlier run that was killed: its session never finished
    db.execute("INSERT INTO sessions (started, command, primctl_version) VALUES "
               "('2020-01-01T00:00:00+00:00', 'primctl learn old.amc', '0')")
    db.execute("INSERT INTO session_files (session, position, source, frames) VALUES (2, 1, 'old.amc', 50)")
    db.commit()
    db.close()
    writer = subprocess.Popen([sys.executable, "-c", _HOLDING_WRITER, str(path)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout.readline() == "writing\n"
        info = run_primctl("kb", "info", path).stdout
        lines = _session_lines(info)
        assert "interrupted" in lines["2"] and "in progress" not in lines["2"], info
        assert f"in progress (pid {writer.pid}: " in lines["3"] and "interrupted" not in lines["3"], info
        assert "still.amc: 100 frames, 0 segments so far  (in progress)" in info, info
        assert "old.amc: 50 frames, 0 segments saved  (interrupted)" in info, info
        # a second writer is still refused while readers look, and readers leave the lock as it was
        with pytest.raises(KnowledgeBaseError, match=f"in use by another writer \\(pid {writer.pid}: "):
            open_knowledge_base(path, create=True)
    finally:
        writer.kill()
        writer.wait()
    info = run_primctl("kb", "info", path).stdout
    lines = _session_lines(info)
    assert "interrupted" in lines["3"] and "in progress" not in info, info  # killed: the lock went with it


def _takes_at(folder, rates, frames: int = 480):
    """The first `frames` frames of the bundled CMU capture written as take<rate>.c3d at each rate (every
    `120 / rate`-th frame for rates below 120, so that the motion keeps its speed), in `folder`."""
    import numpy as np

    from primctl.mocap.c3d_file import read_c3d_points, write_c3d

    points = read_c3d_points(data.capture("cmu_135_02"))
    for rate in rates:
        step = 120 // rate if rate < 120 and 120 % rate == 0 else 1
        write_c3d(folder / f"take{rate}.c3d", list(points.names), np.asarray(points.positions[:frames:step]),
                  float(rate), "+z")


def test_a_recording_processed_at_another_rate_is_refused_by_a_grown_knowledge_base(tmp_path):
    # A 100 Hz take went into a knowledge base learned at 120 Hz without a word: downsampled by the same 4, its
    # motions were 11 % off in time. Only the configured processing rate was compared, not the stream's. (A
    # 100 Hz take is now processed at 30 Hz like the rest; told to average blocks of 4 frames it is at 25 Hz.)
    _takes_at(tmp_path, (120, 100))
    kb = tmp_path / "kb.db"
    run_primctl("learn", tmp_path / "take120.c3d", "--kb", kb)
    before = run_primctl("kb", "info", kb).stdout
    blocks_of_4 = tmp_path / "blocks_of_4.toml"
    blocks_of_4.write_text("[segmentation]\ndownsample = 4\n")
    refused = run_primctl("learn", tmp_path / "take100.c3d", "--kb", kb, "--config", blocks_of_4, check=False)
    assert refused.returncode == 5, refused.stderr
    assert "learned at 30 processed frames per second" in refused.stderr and "gives 25" in refused.stderr
    assert "17% off in time" in refused.stderr
    assert run_primctl("kb", "info", kb).stdout.split("sessions")[0] == before.split("sessions")[0]
    # A stream slower than the processing rate was processed at its own (24 Hz, 20 % off, refused); it is
    # upsampled to 30 Hz, unless told to average blocks of one frame.
    _takes_at(tmp_path, (24,))
    own_rate = tmp_path / "own_rate.toml"
    own_rate.write_text("[segmentation]\ndownsample = 1\n")
    refused = run_primctl("learn", tmp_path / "take24.c3d", "--kb", kb, "--config", own_rate, check=False)
    assert refused.returncode == 5 and "gives 24" in refused.stderr and "20% off in time" in refused.stderr
    assert run_primctl("kb", "info", kb).stdout.split("sessions")[0] == before.split("sessions")[0]
    run_primctl("learn", tmp_path / "take24.c3d", "--kb", kb)
    # 60 Hz downsampled by 2 and 100 Hz by 10/3 are the same 30 Hz: accepted.
    _takes_at(tmp_path, (60,))
    run_primctl("learn", tmp_path / "take60.c3d", "--kb", kb)
    run_primctl("learn", tmp_path / "take100.c3d", "--kb", kb)


def test_a_stream_in_other_angle_units_is_taken_unless_translations_would_be_scaled_alike(tmp_path):
    # Each stream's angles reach the tree in radians (the segmenter scales them by input.angle_scale, markers and
    # robots by 1): degrees then radians learn into one knowledge base, which keeps the unit it recorded. A
    # translation is scaled by the same factor, so its length unit would differ: refused.
    kb = open_knowledge_base(str(tmp_path / "kb.db"), create=True)
    try:
        kb.record_input("a.amc", ["root.rx", "lfemur.rx"], 0.0174533, 30.0)
        assert kb.record_input("b.csv", ["lfemur.rx", "root.rx"], 1.0, 30.0) == [1, 0]
        kb.record_input("c.amc", ["root.rx", "lfemur.rx"], 0.0174533, 31.0)  # within the rate's tolerance
        assert kb.meta("angle_scale") == 0.0174533 and kb.meta("channels") == ["root.rx", "lfemur.rx"]
    finally:
        kb.close()
    kb = open_knowledge_base(str(tmp_path / "moved.db"), create=True)
    try:
        kb.record_input("a.amc", ["root.tx", "lfemur.rx"], 0.0174533, 30.0)
        with pytest.raises(KnowledgeBaseError, match=r"holds primitives in angles of 0.0174533 radians per unit, "
                                                     r"b.csv gives 1 .*its translations \['root.tx'\]"):
            kb.record_input("b.csv", ["root.tx", "lfemur.rx"], 1.0, 30.0)
    finally:
        kb.close()


def test_a_later_recording_the_knowledge_base_would_refuse_leaves_it_as_it_was(tmp_path):
    # learn A B with B at another rate, of another layout, or not parsable: A was learned and saved first, then B
    # refused (exit 5 or 3), its report lost; a knowledge base that did not exist was left holding A.
    import hashlib

    # (Another rate: blocks of 4 frames, 30 Hz for the 120 Hz take and 25 Hz for the 100 Hz one; a 24 Hz take,
    # processed at its own rate, was one until slower streams were upsampled.)
    _takes_at(tmp_path, (120, 100))
    blocks_of_4 = tmp_path / "blocks_of_4.toml"
    blocks_of_4.write_text("[segmentation]\ndownsample = 4\n")
    kb = tmp_path / "kb.db"
    run_primctl("learn", tmp_path / "take120.c3d", "--kb", kb)
    digest = hashlib.sha256(kb.read_bytes()).hexdigest()
    bad = tmp_path / "bad.amc"
    bad.write_text(":FULLY-SPECIFIED\n:DEGREES\n1\nroot garbage\n")
    for later, status in ((tmp_path / "take100.c3d", 5), (data.recording("13_30"), 5), (bad, 3)):
        refused = run_primctl("learn", tmp_path / "take120.c3d", later, "--kb", kb, "--report", tmp_path / "r.json",
                              "--config", blocks_of_4, check=False)
        assert refused.returncode == status, refused.stderr
        assert hashlib.sha256(kb.read_bytes()).hexdigest() == digest
    new = tmp_path / "new.db"
    refused = run_primctl("learn", tmp_path / "take120.c3d", tmp_path / "take100.c3d", "--kb", new,
                          "--config", blocks_of_4, check=False)
    assert refused.returncode == 5 and "would hold primitives of" in refused.stderr and not new.exists()


def test_a_knowledge_base_whose_first_recording_formed_no_exemplar_stays_usable_and_grows(tmp_path):
    # A first recording too short for a segment to be learned (one frame, or a capture no frame of which the IK
    # could solve) left meta 'dimension' = -1 (the tree had seen no frame), which every command then refused as
    # damage: learn had said it saved, and the knowledge base could not be used or learned into again.
    from amc_pieces import first_frames

    cmu = data.recording("86_01").parent
    (tmp_path / "86.asf").write_bytes((cmu / "86.asf").read_bytes())
    (tmp_path / "short.amc").write_text(first_frames(cmu / "86_01.amc.gz", 1))
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", tmp_path / "short.amc", "--kb", kb)
    info = run_primctl("kb", "info", kb, check=False)
    assert info.returncode == 0 and "1 segments seen" in info.stdout, info.stderr
    run_primctl("learn", data.recording("86_01"), "--kb", kb)
    handle = open_knowledge_base(kb)
    try:
        restored = handle.restore()
        rows = handle.segment_rows()
    finally:
        handle.close()
    assert restored.tree.dimension == 44 and len(restored.tree.nodes) > 3
    assert [r["number"] for r in rows] == list(range(len(rows))) and rows[0]["source"].endswith("short.amc")


def test_segments_saved_before_any_node_keep_their_numbers_for_the_next_run(tmp_path):
    # A live session saves the nodes the engine's state deltas name, the changed ones: one whose segments were
    # all too short to learn (a one-frame replay) saved its segments and no node, and was then restored as
    # "nothing learned yet", so the next session numbered its segments from 0 again and failed to save the
    # first ("segment 0 is saved already"), keeping nothing of it.
    from primctl.kb.store import config_dict
    from primctl.pipeline.runs import _input_of
    from primctl.sources import open_source

    path = str(tmp_path / "kb.sqlite")
    config = Config()
    kb = open_knowledge_base(path, create=True)
    kb.record_input("lcm", *_input_of(open_source(data.recording("86_09")), config))  # as the session does
    kb.begin_session("primctl start (a one-frame replay)")
    kb.save_state([], [], -1, -1, 1, [SegmentRecord("short.amc", 0, 0, 1, 0, False, False, 0, 0.0, 0)],
                  config=config_dict(config))
    kb.close()
    kb = open_knowledge_base(path)
    try:
        restored = kb.restore()
    finally:
        kb.close()
    assert restored is not None and restored.next_segment == 1 and len(restored.tree.nodes) == 1
    _, segments, kb = learn_files([data.recording("86_09")], config, kb_path=path, quiet=True)
    kb.close()
    assert segments and segments[0].number == 1


def test_a_knowledge_base_that_cannot_be_made_is_not_left_behind_as_an_empty_file(tmp_path):
    # On a full disk (here a file size limit below SQLite's first page) a new knowledge base could not be made:
    # learn left a 0-byte file behind and said it was "left as it was", of a file that had not been there.
    import resource

    path = tmp_path / "kb.sqlite"

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))

    result = subprocess.run([PRIMCTL, "learn", data.recording("86_09"), "--kb", path],
                            capture_output=True, text=True, preexec_fn=limited)
    message = result.stderr.strip().splitlines()[-1]
    assert result.returncode == 5, result.stderr
    assert str(path) in message and "cannot be made" in message and "ulimit -f" in message, message
    assert "left as it was" not in message, message
    assert sorted(p.name for p in tmp_path.iterdir()) == [], list(tmp_path.iterdir())
    # A knowledge base that was there is still left as it was by the same failure.
    learned = run_primctl("learn", data.recording("86_09"), "--kb", path)
    assert learned.returncode == 0
    size = path.stat().st_size
    again = subprocess.run([PRIMCTL, "learn", data.recording("86_01"), "--kb", path],
                           capture_output=True, text=True, preexec_fn=lambda: resource.setrlimit(
                               resource.RLIMIT_FSIZE, (size, size)))
    assert again.returncode == 5 and "cannot be made" not in again.stderr, again.stderr
    kb = open_knowledge_base(path)
    try:
        assert kb.restore() is not None
    finally:
        kb.close()


def test_a_file_size_limit_reached_while_learning_is_said_as_such_and_keeps_what_was_saved(tmp_path):
    # Under a file size limit (ulimit -f, as batch schedulers set) SQLite's write fails with "disk I/O error",
    # which was reported as "the disk failed": a hardware fault, where the limit was the cause.
    import resource

    path = tmp_path / "kb.sqlite"
    limit = 200 * 1024

    def limited():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    result = subprocess.run([PRIMCTL, "learn", data.recording("86_01"), data.recording("86_09"), "--kb", path],
                            capture_output=True, text=True, preexec_fn=limited)
    message = result.stderr.strip().splitlines()[-1]
    assert result.returncode == 5, result.stderr
    assert "file size limit" in message and f"{limit} bytes" in message and "ulimit -f" in message, message
    kb = open_knowledge_base(path)
    try:
        assert kb.restore() is not None and kb.segment_rows()
    finally:
        kb.close()


def _exemplars_saved_and_held(path):
    db = sqlite3.connect(path)
    saved = {row[0] for row in db.execute("SELECT segment FROM exemplars")}
    held = set()
    for pool, members in db.execute("SELECT pool, members FROM nodes"):
        held |= set(json.loads(pool)) | set(json.loads(members))
    db.close()
    return saved, held


def test_the_file_keeps_only_the_exemplars_the_tree_holds_session_after_session(tmp_path):
    # Every exemplar ever saved stayed in the file (as history nothing read again): 30 MB per 1000 segments, so a
    # listening session of 90 stream minutes left 1072 exemplars for a tree holding 780, and a file of months
    # (1.2 GB) took 4 s more to open than one of 32 MB with the same tree (quick_check reads every page).
    config = config_from_dict({"tree": {"max_exemplars": 4, "max_kept_exemplars": 8}})
    path = str(tmp_path / "kb.sqlite")
    learned = 0
    for _ in range(3):
        _, segments, kb = learn_files([data.recording("13_30")], config, kb_path=path, quiet=True)
        kb.close()
        learned += sum(1 for s in segments if s.learned)
        saved, held = _exemplars_saved_and_held(path)
        assert 0 < len(held) <= 8 and saved == held
    assert learned > 3 * 8  # far more segments learned than the file keeps exemplars of
    # Nothing learned is lost: learning on from the file places as one uninterrupted run does.
    run, segments, _ = learn_files([data.recording("13_30")] * 3 + [data.recording("86_09")], config, quiet=True)
    _, more, kb = learn_files([data.recording("86_09")], config, kb_path=path, quiet=True)
    kb.close()
    assert _placements(learning_report(run, segments))[-len(more):] == \
        [(s.start, s.end, s.node, s.recognized) for s in more]


def test_restoring_reads_only_the_exemplars_the_tree_still_holds(tmp_path, monkeypatch):
    # The tree keeps at most tree.max_kept_exemplars segments; a file written by an earlier primctl keeps every
    # exemplar ever saved (history). Restoring built every one of them: a lab's knowledge base of months (20 000
    # exemplars, 500 MB) took 2.9 s and 530 MB for `kb info` against 0.7 s and 50 MB with the same tree.
    from primctl.kb import store

    config = config_from_dict({"tree": {"max_exemplars": 4, "max_kept_exemplars": 8}})
    path = str(tmp_path / "kb.sqlite")
    _, _, kb = learn_files([data.recording("13_30"), data.recording("86_09")], config, kb_path=path, quiet=True)
    kb.close()
    db = sqlite3.connect(path)
    with db:  # the history an earlier primctl kept: exemplars of segments the tree no longer holds
        db.execute("INSERT INTO exemplars SELECT segment + 100000, frames, dimension, data, model, "
                   "own_log_likelihood FROM exemplars")
    db.close()
    saved, held = _exemplars_saved_and_held(path)
    assert 0 < len(held) <= 8 < len(saved)  # the history outgrew what the tree holds

    built = []
    real = store._core.Exemplar

    def counted(segment, *rest):
        built.append(segment)
        return real(segment, *rest)

    monkeypatch.setattr(store._core, "Exemplar", counted)
    kb = open_knowledge_base(path)
    try:
        restored = kb.restore(config.tree.to_core())
    finally:
        kb.close()
    assert sorted(built) == sorted(held)
    in_tree = {e.segment for n in restored.tree.nodes for e in list(n.pool) + list(n.members)}
    assert in_tree == held
    monkeypatch.setattr(store._core, "Exemplar", real)
    # Learning goes on from it as from one run, and saves the exemplars it forms next (none is refused as saved).
    run, segments, _ = learn_files([data.recording("13_30"), data.recording("86_09"), data.recording("86_01")],
                                   config, quiet=True)
    _, more, kb = learn_files([data.recording("86_01")], config, kb_path=path, quiet=True)
    kb.close()
    assert _placements(learning_report(run, segments))[-len(more):] == \
        [(s.start, s.end, s.node, s.recognized) for s in more]
    saved, held = _exemplars_saved_and_held(path)
    assert saved == held  # the next writer let the old history go


def _killed_while_writing(folder, then: str = ""):
    """A knowledge base whose writer died before closing it (kill -9): what it saved last is in <kb>-wal still.
    then: Python run with the knowledge base `kb` still open, before the writer dies."""
    path = folder / "kb.sqlite"
    script = ("import os, sys; from primctl.config import Config; from primctl.pipeline.runs import learn_files; "
              "_, _, kb = learn_files([sys.argv[1]], Config(), kb_path=sys.argv[2], quiet=True); "
              + (f"{then}; " if then else "") + "os._exit(0)")
    subprocess.run([sys.executable, "-c", script, str(data.recording("13_30")), str(path)], check=True)
    assert os.path.getsize(f"{path}-wal") > 0
    return path


@pytest.mark.skipif(os.geteuid() == 0 and not _can_unshare_mounts(), reason="root needs a mount namespace")
def test_a_knowledge_base_in_a_read_only_folder_whose_journal_lacks_its_index_is_said_as_such(tmp_path):
    # A writer killed, then its folder copied without the -shm file (a backup tool leaving it out) and kept
    # read-only: SQLite cannot make the -shm it needs to read the -wal, and every reader said "not a usable
    # knowledge base (unable to open database file)", as of a broken file.
    path = _killed_while_writing(tmp_path)
    copy = tmp_path / "archive"
    copy.mkdir()
    for suffix in ("", "-wal"):
        shutil.copy(f"{path}{suffix}", copy / f"kb.sqlite{suffix}")
    before = _files_of(copy / "kb.sqlite")
    result = _read_only(copy, [PRIMCTL, "kb", "info", copy / "kb.sqlite"])
    message = result.stderr.strip()
    assert result.returncode == 5 and message.count("\n") == 0, message
    assert f"{copy}/kb.sqlite-wal" in message and "read-only" in message and "kb.sqlite-shm" in message, message
    assert "not a usable" not in message, message
    assert _files_of(copy / "kb.sqlite") == before
    # Where the folder can be written it reads whole, the -wal's segments with it.
    info = run_primctl("kb", "info", copy / "kb.sqlite")
    assert "14 segments" in info.stdout, info.stdout


@pytest.mark.parametrize("held", ["a learn session", "not a knowledge base"])
def test_demo_does_not_empty_a_knowledge_base_it_did_not_make(tmp_path, held):
    # `primctl demo --output DIR` empties DIR/kb.sqlite to start anew (without --keep): given the folder of a
    # lab's knowledge base, it erased every session learned into it, and any file of that name, without a word.
    path = tmp_path / "kb.sqlite"
    if held == "a learn session":
        run_primctl("learn", data.recording("13_30"), "--kb", path)
    else:
        path.write_text("my notes\n")
    before = _files_of(path)
    result = run_primctl("demo", "--output", tmp_path, check=False)
    message = result.stderr.strip().splitlines()[-1]
    assert result.returncode == 5, result.stderr
    assert message.startswith(f"primctl: {path}: ") and "another folder" in message, message
    if held == "a learn session":
        assert "primctl learn" in message and "--keep" in message, message
    else:
        assert "not a primctl knowledge base" in message, message
    assert _files_of(path) == before and not (tmp_path / "report.json").exists()


def test_demo_starts_its_own_knowledge_base_anew(tmp_path):
    path = tmp_path / "kb.sqlite"
    _, _, kb = learn_files([data.recording("13_30")], Config(), kb_path=str(path), command="primctl demo",
                           quiet=True)
    kb.close()
    run_primctl("demo", "--output", tmp_path)
    kb = open_knowledge_base(path)
    try:
        sessions = kb.sessions()
    finally:
        kb.close()
    assert [s["command"] for s in sessions] == ["primctl demo"] and len(sessions[0]["files"]) == 4


def test_a_knowledge_base_given_where_a_report_is_read_is_named_as_one(tmp_path, learned_kb):
    # eval and show segments said "not JSON (not UTF-8 text: byte 102)" of a knowledge base given for a report.
    labels = data.label_files()[0]
    for command in (["eval", learned_kb, "--labels", labels], ["show", "segments", learned_kb, "-o",
                                                               tmp_path / "s.png"]):
        result = run_primctl(*command, check=False)
        message = result.stderr.strip().splitlines()[-1]
        assert result.returncode == 3, result.stderr
        assert message.startswith(f"primctl: {learned_kb}: a knowledge base, not a report"), message
        assert f"primctl kb report {learned_kb} -o" in message, message
    assert not (tmp_path / "s.png").exists()


def test_a_bit_flipped_in_an_exemplar_is_found_before_learning_from_it(tmp_path, learned_kb):
    # A single bit of the file flipped (found by flipping random bits): an exemplar's value -0.0084 became
    # -1.5e306, which every check let through; learn then stopped with "a training sequence is impossible
    # under the current model" (exit 6), naming no file, and kb info showed it as it was.
    import numpy as np

    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    db = sqlite3.connect(path)
    segment, blob = db.execute("SELECT segment, data FROM exemplars ORDER BY segment LIMIT 1").fetchone()
    values = np.frombuffer(blob, dtype="<u8").copy()
    values[len(values) // 2] ^= 1 << 62  # the exponent's highest bit
    db.execute("UPDATE exemplars SET data = ? WHERE segment = ?", (values.tobytes(), segment))
    db.commit()
    db.close()
    before = _files_of(path)
    for command in (["kb", "info", path], ["learn", data.recording("86_09"), "--kb", path]):
        result = run_primctl(*command, check=False)
        message = result.stderr.strip().splitlines()[-1]
        assert result.returncode == 5, result.stderr
        assert message.startswith(f"primctl: {path}: damaged (exemplar {segment}: "), message
    assert _files_of(path) == before


def test_the_skeleton_of_a_knowledge_base_of_many_sessions_is_found_reading_their_folders_once(tmp_path,
                                                                                                monkeypatch):
    # generate -o x.bvh and show primitive look for the skeleton beside the recordings: every segment's source
    # was placed by reading the folders of every session again (a JSON object of them), so a knowledge base of
    # 2000 sessions and 40 800 segments took 34 s to export a BVH (its CSV 1.6 s).
    from primctl.kb import generation, store

    path = tmp_path / "kb.sqlite"
    for recording in ("13_30", "86_09"):
        _, _, kb = learn_files([data.recording(recording)], Config(), kb_path=str(path), quiet=True)
        kb.close()
    reads = []
    real = store.KnowledgeBase.meta

    def counted(self, key, default=None):
        reads.append(key)
        return real(self, key, default)

    monkeypatch.setattr(store.KnowledgeBase, "meta", counted)
    skeleton = generation.knowledge_base_skeleton(path)
    body = generation.knowledge_base_body(path)  # (no BVH file: its AMC recordings' skeleton, found beside them)
    assert body is not None and body.hierarchy is None and os.path.samefile(body.source, skeleton.path)
    kb = open_knowledge_base(path)
    try:
        segments = len(kb.segment_rows())
    finally:
        kb.close()
    assert segments > 20 and reads.count("session_folders") <= 2, (segments, reads.count("session_folders"))
    assert os.path.samefile(skeleton.path, data.recording("86_01").parent / "86.asf")


@pytest.mark.skipif(os.geteuid() == 0 and not _can_unshare_mounts(), reason="root needs a mount namespace")
def test_a_knowledge_base_in_a_read_only_folder_whose_name_is_not_utf8_is_read(tmp_path):
    # Read-only, it is opened by a file: URI, which could not quote a name in another encoding: internal error
    # (UnicodeEncodeError, exit 70).
    folder = tmp_path / "caf\udce9"  # "café" in Latin-1
    folder.mkdir()
    path = _knowledge_base_with_one_recording(folder)
    result = _read_only(folder, [PRIMCTL, "kb", "info", path])
    assert result.returncode == 0 and "14 segments seen" in result.stdout, result.stderr
    assert "caf\\xe9" in result.stdout.splitlines()[0], result.stdout  # (the name shown escaped)


@pytest.mark.parametrize("then", ["", "kb.begin_session('primctl learn (killed)')"])
def test_a_journal_left_by_another_knowledge_base_is_not_applied_to_this_one(tmp_path, then):
    # A writer killed leaves its changes in <kb>-wal; a knowledge base moved into that name (mv other.sqlite
    # kb.sqlite) got them applied by SQLite, which ties the journal to the file by its name only: kb info showed
    # the killed run's 14 segments for one of 19, and closing wrote them into it, its own segments lost.
    killed = _killed_while_writing(tmp_path, then)
    other = tmp_path / "other"
    other.mkdir()
    path = other / "kb.sqlite"
    _, _, kb = learn_files([data.recording("86_09")], Config(), kb_path=str(path), quiet=True)
    kb.close()
    db = sqlite3.connect(path)
    db.execute("UPDATE meta SET value = '\"2026-01-01T00:00:00+00:00\"' WHERE key = 'created'")  # (made apart)
    db.commit()
    segments = db.execute("SELECT COUNT(*) FROM segments").fetchone()[0]
    db.close()
    shutil.copy(f"{killed}-wal", f"{path}-wal")
    before = path.read_bytes()
    for command in (["kb", "info", path], ["learn", data.recording("13_29"), "--kb", path]):
        result = run_primctl(*command, check=False)
        message = result.stderr.strip().splitlines()[-1]
        assert result.returncode == 5, result.stderr
        assert message.startswith(f"primctl: {path}: ") and f"{path}-wal" in message, message
        assert "another knowledge base" in message, message
        assert path.read_bytes() == before
    os.remove(f"{path}-wal")  # moved away, the file is read as it is
    assert f"{segments} segments seen" in run_primctl("kb", "info", path).stdout


def test_a_journal_left_beside_an_older_copy_of_the_same_knowledge_base_is_not_laid_over_it(tmp_path):
    # A backup copy of a knowledge base put back while the newer file's -wal stayed (its writer killed): SQLite
    # laid the journal's pages over the older file's, and kb info read the mix as whole: the killed session's
    # file rows without their session (session_files of session 2, sessions holding only 1), every check "ok".
    path = tmp_path / "kb.sqlite"
    run_primctl("learn", data.recording("13_30"), "--kb", path)
    backup = tmp_path / "backup.sqlite"
    shutil.copy(path, backup)
    script = ("import os, sys; from primctl.config import Config; from primctl.pipeline.runs import learn_files; "
              "_, _, kb = learn_files([sys.argv[1]], Config(), kb_path=sys.argv[2], quiet=True); "
              "kb.begin_session('primctl learn (killed)'); os._exit(0)")
    subprocess.run([sys.executable, "-c", script, str(data.recording("86_09")), str(path)], check=True)
    assert os.path.getsize(f"{path}-wal") > 0
    newer = tmp_path / "newer"
    newer.mkdir()
    for suffix in ("", "-wal"):
        shutil.copy(f"{path}{suffix}", newer / f"kb.sqlite{suffix}")
    shutil.copy(backup, path)  # the backup put back, the journal left
    before = {suffix: open(f"{path}{suffix}", "rb").read() for suffix in ("", "-wal")}
    for command in (["kb", "info", path], ["learn", data.recording("13_29"), "--kb", path]):
        result = run_primctl(*command, check=False)
        message = result.stderr.strip().splitlines()[-1] if result.stderr.strip() else ""
        assert result.returncode == 5, (result.stdout, result.stderr)
        assert message.startswith(f"primctl: {path}: ") and f"{path}-wal" in message, message
        assert "older copy" in message and "move kb.sqlite-wal away" in message, message
        assert {suffix: open(f"{path}{suffix}", "rb").read() for suffix in ("", "-wal")} == before
    # Nothing learned is lost: the newer file put back beside its journal reads whole, the killed session too.
    shutil.copy(newer / "kb.sqlite", path)
    info = run_primctl("kb", "info", path).stdout
    backup_info = run_primctl("kb", "info", backup).stdout
    assert "primctl learn (killed)" in info and "86_09" in info, info
    assert "86_09" not in backup_info
    # The journal moved away, the copy reads as it is.
    restored = tmp_path / "restored"
    restored.mkdir()
    shutil.copy(backup, restored / "kb.sqlite")
    shutil.copy(newer / "kb.sqlite-wal", restored / "kb.sqlite-wal")
    assert run_primctl("kb", "info", restored / "kb.sqlite", check=False).returncode == 5
    os.rename(restored / "kb.sqlite-wal", tmp_path / "moved-away.sqlite-wal")
    info = run_primctl("kb", "info", restored / "kb.sqlite").stdout
    assert info.splitlines()[1:] == backup_info.splitlines()[1:]


def test_an_older_journal_put_back_beside_a_newer_file_of_the_same_knowledge_base_is_refused(tmp_path):
    # The other way round: a killed writer's -wal kept aside, the knowledge base then read (the journal written
    # into it) and learned into, and the old -wal put back: its pages are older than the file's.
    path = _killed_while_writing(tmp_path)
    old = tmp_path / "old.sqlite-wal"
    shutil.copy(f"{path}-wal", old)
    run_primctl("learn", data.recording("86_09"), "--kb", path)
    assert not os.path.exists(f"{path}-wal")
    segments = run_primctl("kb", "info", path).stdout.splitlines()[1]
    shutil.copy(old, f"{path}-wal")
    before = path.read_bytes()
    result = run_primctl("kb", "info", path, check=False)
    message = result.stderr.strip().splitlines()[-1]
    assert result.returncode == 5 and f"{path}-wal" in message and "older" in message, result.stderr
    assert path.read_bytes() == before
    os.remove(f"{path}-wal")
    assert run_primctl("kb", "info", path).stdout.splitlines()[1] == segments


def test_kb_info_counts_the_segments_of_many_interrupted_sessions_in_one_pass(tmp_path, learned_kb, monkeypatch):
    # Each file of an interrupted session had its saved segments counted by a scan of every segment: 1600
    # interrupted sessions of 41 000 segments took 5.3 s (quadratic).
    from primctl.kb import view

    path = tmp_path / "kb.sqlite"
    shutil.copy(learned_kb, path)
    db = sqlite3.connect(path)
    rows = db.execute("SELECT * FROM segments").fetchall()
    number = max(r[0] for r in rows) + 1
    for session in range(2, 32):  # 30 more sessions, killed, each with its own segments
        db.execute("INSERT INTO sessions (id, started, command, primctl_version) VALUES "
                   "(?, '2020-01-01T00:00:00+00:00', 'primctl learn', '0')", (session,))
        db.execute("INSERT INTO session_files (session, position, source, frames) VALUES (?, 1, ?, 50)",
                   (session, f"take{session}.amc"))
        for k in range(session % 4):
            db.execute("INSERT INTO segments VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                       (number, session, f"take{session}.amc", *rows[k][3:]))
            number += 1
    db.execute("UPDATE meta SET value = ? WHERE key = 'next_segment'", (str(number),))
    db.commit()
    db.close()
    statements = []
    real = view.open_knowledge_base

    def traced(*args, **options):
        kb = real(*args, **options)
        kb.db.set_trace_callback(statements.append)
        return kb

    monkeypatch.setattr(view, "open_knowledge_base", traced)
    info = view.describe(path)
    for session in range(2, 32):
        assert f"take{session}.amc: 50 frames, {session % 4} segments saved  (interrupted)" in info, info
    assert sum("FROM segments" in s for s in statements) <= 2, [s for s in statements if "FROM segments" in s]


def test_a_copy_of_the_file_alone_holds_every_recording_learned_to_its_end(tmp_path):
    # What is saved goes to <kb>-wal first, into the file itself only at SQLite's checkpoints (every 4 MB): a
    # knowledge base copied without its -wal (cp kb.sqlite, while a learn went on or after one was killed) read
    # "nothing learned yet" of a recording learned to its end. Each finished recording is checkpointed.
    path = _killed_while_writing(tmp_path)
    copy = tmp_path / "copy"
    copy.mkdir()
    shutil.copy(path, copy / "kb.sqlite")
    info = run_primctl("kb", "info", copy / "kb.sqlite").stdout
    assert "14 segments seen" in info and "13_30.amc.gz: 2465 frames, 14 segments" in info, info
