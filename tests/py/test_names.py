"""Named primitives (issue 15): what a name may be, the knowledge base's schema 2 and the migration of schema 1
files, `primctl kb name`, the names the labels suggest through `primctl eval`, and the names in the texts,
pictures and exports; a name outlives later learning, offline and live."""

import csv
import hashlib
import json
import shutil
import sqlite3
import subprocess
import sys
import types
from collections import Counter

import pytest
from conftest import run_primctl

from primctl import data
from primctl.config import Config
from primctl.kb.names import PrimitiveNameError, called, check_name
from primctl.kb.store import SCHEMA_VERSION, KnowledgeBaseError, open_knowledge_base
from primctl.live import notices
from primctl.live.netns import TEST_URL, in_namespace
from primctl.pipeline.runs import learn_files

V1_TABLES = ("meta", "sessions", "session_files", "exemplars", "nodes", "edges", "segments")


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """A knowledge base learned from 86_01, with its report."""
    folder = tmp_path_factory.mktemp("names")
    kb, report = folder / "kb.sqlite", folder / "report.json"
    run_primctl("learn", data.recording("86_01"), "--kb", kb, "--report", report)
    return kb, json.loads(report.read_text())


def _copy(learned, tmp_path, name="kb.sqlite"):
    copy = tmp_path / name
    shutil.copy(learned[0], copy)
    return copy


def _primitives(report):
    return [n["id"] for n in report["nodes"] if n["primitive"]]


def _tables(path):
    """Every row of the tables of schema 1, as they are in the file."""
    db = sqlite3.connect(path)
    try:
        return {t: sorted(db.execute(f"SELECT * FROM {t}").fetchall(), key=repr) for t in V1_TABLES}
    finally:
        db.close()


def _as_schema_1(path):
    """The file as primctl before names wrote it: schema 1 is schema 2 without the names table."""
    db = sqlite3.connect(path)
    db.executescript("DROP TABLE names; PRAGMA user_version = 1;")
    db.close()


def test_a_name_is_a_word_not_a_number_nor_a_control_character():
    assert check_name("  walk fast ") == "walk fast"
    assert check_name("leg_kick") == "leg_kick" and check_name("5th walk") == "5th walk"
    for bad, why in [("", "empty"), ("   ", "empty"), ("5", "is a number"), ("-3", "is a number"),
                     ("a\tb", "printable"), ("walk\x1b[2J", "printable"), ("x" * 65, "at most 64"), (5, "is text")]:
        with pytest.raises(PrimitiveNameError, match=why):
            check_name(bad)
    assert called(4, {4: "walk"}) == '4 "walk"' and called(5, {4: "walk"}) == "5" and called(5, None) == "5"


def test_a_schema_1_knowledge_base_is_read_as_it_is_and_its_next_writer_adds_names_losing_nothing(learned, tmp_path):
    assert SCHEMA_VERSION == 2
    old = _copy(learned, tmp_path)
    _as_schema_1(old)
    before, digest = _tables(old), hashlib.sha256(old.read_bytes()).hexdigest()
    # A reader: everything restored, no names, the file left at schema 1, byte for byte.
    kb = open_knowledge_base(old)
    restored = kb.restore()
    assert kb.version == 1 and restored.names == {} and len(restored.tree.nodes) == len(learned[1]["nodes"])
    kb.close()
    assert hashlib.sha256(old.read_bytes()).hexdigest() == digest
    assert "walk" not in run_primctl("kb", "info", old).stdout
    # The next writer (kb name) brings it to schema 2 and names; every row of schema 1 is as it was.
    primitive = _primitives(learned[1])[0]
    run_primctl("kb", "name", old, primitive, "walk")
    db = sqlite3.connect(old)
    assert db.execute("PRAGMA user_version").fetchone()[0] == 2
    db.close()
    assert _tables(old) == before
    kb = open_knowledge_base(old)
    assert kb.names() == {primitive: "walk"} and kb.restore().names == {primitive: "walk"}
    kb.close()


def test_a_newer_schema_than_this_one_is_still_refused(learned, tmp_path):
    newer = _copy(learned, tmp_path)
    db = sqlite3.connect(newer)
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    db.close()
    result = run_primctl("kb", "name", newer, 1, "walk", check=False)
    assert result.returncode == 5 and f"schema {SCHEMA_VERSION + 1}" in result.stderr


def test_a_damaged_names_table_is_refused_as_damage(learned, tmp_path):
    damaged = _copy(learned, tmp_path)
    db = sqlite3.connect(damaged)
    db.executescript("DROP TABLE names; CREATE TABLE names (node INTEGER, name TEXT);")
    db.close()
    result = run_primctl("kb", "info", damaged, check=False)
    assert result.returncode == 5 and "table names has the columns node, name" in result.stderr


def test_kb_name_names_a_primitive_everywhere_people_read_it_and_clear_removes_it(learned, tmp_path):
    kb = _copy(learned, tmp_path)
    primitive, other = _primitives(learned[1])[:2]
    result = run_primctl("kb", "name", kb, primitive, "walk")
    assert f'primitive {primitive} "walk"' in result.stderr
    info = run_primctl("kb", "info", kb).stdout
    assert f'* {primitive} "walk": ' in info and f'* {other}: ' in info
    report = json.loads(run_primctl("kb", "report", kb).stdout)
    assert {n["id"]: n["name"] for n in report["nodes"]}[primitive] == "walk"
    assert all(n["name"] is None for n in report["nodes"] if n["id"] != primitive)
    for picture in ("tree", "graph"):
        run_primctl("show", picture, "--kb", kb, "-o", tmp_path / f"{picture}.svg")
        svg = (tmp_path / f"{picture}.svg").read_text()
        assert svg.count(">walk<") == 1, picture  # the node's second line
    # Renaming says what it was; --clear removes it.
    assert '(was "walk")' in run_primctl("kb", "name", kb, primitive, "slow walk").stderr
    run_primctl("kb", "name", kb, primitive, "--clear")
    assert '"' not in run_primctl("kb", "info", kb).stdout.split("\ntree: ")[1].split("\ngraph: ")[0]


@pytest.mark.parametrize("args, status, message", [
    (["1", "5"], 2, "'5' is a number"),
    (["1", ""], 2, "cannot be empty"),
    (["1"], 2, "give the name"),
    (["1", "walk", "--clear"], 2, "give the name"),
    (["0", "walk"], 2, "primitive 0 is out of range"),
    (["99999", "walk"], 5, "no primitive 99999 to name"),
])
def test_kb_name_refuses_bad_requests_clearly(learned, tmp_path, args, status, message):
    kb = _copy(learned, tmp_path)
    result = run_primctl("kb", "name", kb, *args, check=False)
    assert result.returncode == status and message in result.stderr, result.stderr
    assert _tables(kb) == _tables(learned[0])


def test_kb_name_of_a_missing_knowledge_base_creates_nothing(tmp_path):
    result = run_primctl("kb", "name", tmp_path / "none.sqlite", 1, "walk", check=False)
    assert result.returncode == 5 and "no such knowledge base" in result.stderr
    assert not (tmp_path / "none.sqlite").exists()


def test_kb_name_of_an_empty_file_leaves_it_empty(tmp_path):
    # An empty file (a knowledge base its first writer has not written yet, as kb info says) was turned into an
    # empty knowledge base by a `kb name` that then refused ("no primitive 1 to name").
    empty = tmp_path / "empty.sqlite"
    empty.write_bytes(b"")
    result = run_primctl("kb", "name", empty, 1, "walk", check=False)
    assert result.returncode == 5 and "empty, nothing learned yet" in result.stderr, result.stderr
    assert empty.read_bytes() == b"" and sorted(p.name for p in tmp_path.iterdir()) == ["empty.sqlite"]


def test_a_name_survives_learning_more_into_the_knowledge_base(learned, tmp_path):
    kb = _copy(learned, tmp_path)
    primitive = _primitives(learned[1])[0]
    run_primctl("kb", "name", kb, primitive, "walk")
    run_primctl("learn", data.recording("86_09"), "--kb", kb, "--report", tmp_path / "more.json")
    report = json.loads((tmp_path / "more.json").read_text())
    assert len(report["nodes"]) > len(learned[1]["nodes"])  # it learned more primitives
    assert {n["id"]: n["name"] for n in report["nodes"]}[primitive] == "walk"


def test_a_name_survives_a_live_session_that_adds_primitives_and_the_console_says_it(learned, tmp_path):
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare to make a private network namespace")
    kb = _copy(learned, tmp_path)
    primitives = _primitives(learned[1])
    names = {p: f"move {chr(ord('a') + k)}" for k, p in enumerate(primitives)}
    for p, name in names.items():
        run_primctl("kb", "name", kb, p, name)
    command = [sys.executable, "-m", "primctl.cli", "start", "--source", data.recording("86_09"), "--kb", kb,
               "--url", TEST_URL, "--speed", "0", "--no-view"]
    result = subprocess.run(in_namespace(command), capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    store = open_knowledge_base(kb)
    restored = store.restore()
    store.close()
    assert len(restored.tree.nodes) > len(learned[1]["nodes"])  # the session added primitives
    assert restored.names == names
    # The console calls the named primitives by their names wherever it names them.
    said = [line for line in result.stdout.splitlines() if "primitive" in line or "recogniz" in line]
    for p, name in names.items():
        for line in said:
            assert f"primitive {p} " not in line + " " or f'{p} "{name}"' in line, line
    assert any('"' in line for line in said), "no named primitive was told in the session"
    # It counts what it continues as `kb info` does ("8 groups" were 5 primitives and 3 groups above them).
    before = len(primitives), len(learned[1]["nodes"]) - 1 - len(primitives)
    assert f"continuing from {kb}: {before[0]} primitives, {before[1]} groups, " in result.stdout, result.stdout[:600]
    engine = [line for line in result.stdout.splitlines() if line.startswith("[engine] ") and "segments, " in line]
    assert engine and all(" groups," not in line and " nodes, " in line for line in engine), engine


def test_notices_put_the_name_beside_the_number():
    names = {4: "walk"}
    segment = types.SimpleNamespace(segment=12, start_frame=340, end_frame=460, node=4)
    assert notices.segment_text(segment, names) == 'segment 12: frames 340-460 -> primitive 4 "walk"'
    assert notices.segment_text(types.SimpleNamespace(segment=1, start_frame=0, end_frame=9, node=0), names) \
        == "segment 1: frames 0-9 -> no primitive yet"
    assert notices.recognizing_text(types.SimpleNamespace(node=4, probability=0.973), names) == \
        'recognizing 4 "walk" (0.97)'
    assert notices.next_text(types.SimpleNamespace(next_nodes=[5, 4], probabilities=[0.6, 0.3]), names) == \
        'next: 5 (0.60), 4 "walk" (0.30)'
    assert notices.new_transition_text(types.SimpleNamespace(from_node=4, to_node=5), names) == \
        'new transition 4 "walk" -> 5'


def _majority_by_hand(report, truths):
    """node -> (label, share) counted frame by frame (the slow way)."""
    counts = {}
    for s in report["segments"]:
        truth = truths.get(s["source"].split("/")[-1].split(".")[0])
        node = s["final_node"]
        if truth is None or not node:
            continue
        labels = truth.frame_labels(max(truth.frame_count, s["end"]))
        for frame in range(s["start"], s["end"]):
            if labels[frame] is not None:
                counts.setdefault(node, Counter())[labels[frame]] += 1
    out = {}
    for node, c in counts.items():
        label, n = max(c.items(), key=lambda item: (item[1], str(item[0])))
        out[node] = (label, n / sum(c.values()))
    return out


@pytest.fixture(scope="module")
def two_learned(tmp_path_factory):
    folder = tmp_path_factory.mktemp("eval-names")
    kb, report = folder / "kb.sqlite", folder / "report.json"
    run_primctl("learn", data.recording("86_01"), data.recording("86_09"), "--kb", kb, "--report", report)
    return kb, report


def test_eval_suggests_each_primitives_majority_label_and_applies_those_held_by_a_majority(two_learned, tmp_path):
    from primctl.evaluation.evaluate import load_truths

    kb = tmp_path / "kb.sqlite"
    shutil.copy(two_learned[0], kb)
    labels = data.CMU / "86.segments.txt"
    report = json.loads(two_learned[1].read_text())
    expected = _majority_by_hand(report, load_truths([labels]))
    assert expected
    hand = next(iter(expected))
    run_primctl("kb", "name", kb, hand, "my own")
    shown = run_primctl("eval", two_learned[1], "--labels", labels).stdout
    for node, (label, share) in expected.items():
        assert f"  {node}: {label}  {100 * share:.0f} % of " in shown
    applied = run_primctl("eval", two_learned[1], "--labels", labels, "--apply-names", "--kb", kb)
    assert f'kept as named by hand: {hand} "my own"' in applied.stderr
    store = open_knowledge_base(kb)
    names, rows = store.names(), store.name_rows()
    store.close()
    assert names == {hand: "my own"} | {n: label for n, (label, share) in expected.items()
                                        if share >= 0.5 and n != hand}
    assert all(rows[n]["origin"].startswith(f"eval: {names[n]} ") for n in names if n != hand)
    result = run_primctl("eval", two_learned[1], "--labels", labels, "--apply-names", check=False)
    assert result.returncode == 2 and "--apply-names needs --kb" in result.stderr


def test_eval_names_only_the_knowledge_base_the_report_was_learned_into(two_learned, tmp_path):
    # --apply-names wrote the labels of one knowledge base's report into another's unrelated primitives, where
    # they stayed (names are never overwritten by learning).
    other = tmp_path / "other.sqlite"
    run_primctl("learn", data.recording("13_29"), "--kb", other)
    before = other.read_bytes()
    result = run_primctl("eval", two_learned[1], "--labels", data.CMU / "86.segments.txt", "--apply-names", "--kb",
                         other, check=False)
    assert result.returncode == 5, result.stderr
    assert "did not learn the reports' segments" in result.stderr and "86_01.amc.gz frames 0-" in result.stderr
    store = open_knowledge_base(other)
    assert store.names() == {}
    store.close()
    assert other.read_bytes() == before


def test_generated_exports_carry_each_frames_primitive_and_its_name(learned, tmp_path):
    kb = _copy(learned, tmp_path)
    report = learned[1]
    edge = next(e for e in report["edges"] if e["from"] != e["to"] and e["from"] in _primitives(report))
    primitive = edge["from"]
    run_primctl("kb", "name", kb, primitive, "walk, slowly")
    run_primctl("generate", "--kb", kb, "--primitive", primitive, "-o", tmp_path / "p.csv")
    rows = list(csv.reader((tmp_path / "p.csv").open(newline="")))
    assert rows[0][0] == "time" and rows[0][-2:] == ["primitive", "name"]
    assert {tuple(r[-2:]) for r in rows[1:]} == {(str(primitive), "walk, slowly")}
    path = run_primctl("sequence", "--kb", kb, "--from", edge["from"], "--to", edge["to"], "--export",
                       tmp_path / "s.csv").stdout
    assert '"walk, slowly"' in path
    rows = list(csv.reader((tmp_path / "s.csv").open(newline="")))
    parts = [tuple(r[-2:]) for r in rows[1:]]
    assert [p for k, p in enumerate(parts) if k == 0 or parts[k - 1] != p] == [
        (str(n), "walk, slowly" if n == primitive else "") for n in (edge["from"], edge["to"])]


def test_the_report_of_a_run_into_a_named_knowledge_base_has_the_names(learned, tmp_path):
    kb = _copy(learned, tmp_path)
    primitive = _primitives(learned[1])[0]
    run_primctl("kb", "name", kb, primitive, "walk")
    _, _, handle = learn_files([data.recording("13_29")], Config(), kb_path=str(kb), quiet=True)
    try:
        assert handle.names()[primitive] == "walk"
        with pytest.raises(KnowledgeBaseError, match="no primitive 0 to name"):
            handle.set_name(0, "root")
    finally:
        handle.close()


def test_names_are_not_written_while_another_writer_learns_and_apply_is_all_or_nothing(learned, tmp_path):
    kb = _copy(learned, tmp_path)
    writer = open_knowledge_base(kb, create=True)
    try:
        result = run_primctl("kb", "name", kb, 1, "walk", check=False)
        assert result.returncode == 5 and "in use by another writer" in result.stderr
    finally:
        writer.close()
    store = open_knowledge_base(kb, create=True)
    try:
        with pytest.raises(KnowledgeBaseError, match="no primitive 99999 to name"):
            store.set_names({1: ("walk", "test"), 99999: ("jump", "test")})
        with pytest.raises(PrimitiveNameError):
            store.set_names({1: ("walk", "test"), 2: ("7", "test")})
        assert store.names() == {}
    finally:
        store.close()


def test_kb_name_calls_a_group_a_group_and_lists_primitives_and_groups_apart(learned, tmp_path):
    # `kb name KB 1 walk` on a group said 'primitive 1 "walk"', and a node it did not have was refused with
    # "(its groups: 1, 2, ...)", primitives among them.
    kb = _copy(learned, tmp_path)
    nodes = learned[1]["nodes"]
    group = next(n["id"] for n in nodes if n["id"] != 0 and not n["primitive"])
    primitive = _primitives(learned[1])[0]
    assert run_primctl("kb", "name", kb, group, "walks").stderr.strip() == f'{kb}: group {group} "walks"'
    assert run_primctl("kb", "name", kb, primitive, "step").stderr.strip() == f'{kb}: primitive {primitive} "step"'
    assert run_primctl("kb", "name", kb, group, "--clear").stderr.strip() == \
        f'{kb}: group {group} has no name now (was "walks")'
    refused = run_primctl("kb", "name", kb, 99999, "walk", check=False)
    groups = sorted(n["id"] for n in nodes if n["id"] != 0 and not n["primitive"])
    assert refused.returncode == 5 and f"(its primitives: {', '.join(map(str, _primitives(learned[1])))}; its " \
                                       f"groups: {', '.join(map(str, groups))})" in refused.stderr, refused.stderr
