"""Issue 15: an exit status per kind of failure (2 usage, 3 input, 4 settings, 5 knowledge base, 6 engine,
7 file system, 70 internal), and one meaning of "primitive": a leaf of the tree."""

import json
import re

import pytest

from conftest import run_primctl
from primctl import cli, data


def _one_line(result, status: int, needle: str) -> str:
    lines = [line for line in result.stderr.splitlines() if line.startswith("primctl")]
    assert result.returncode == status, result.stderr
    assert len(lines) == 1 and needle in lines[0], result.stderr
    return lines[0]


def test_a_bad_urdf_is_an_input_error_naming_the_file(tmp_path):
    """It exited 6 (the core refused it) as if the engine had failed."""
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="x"><link name="a"/><joint name="j" type="revolute"><parent link="a"/>'
                   '<child link="b"/></joint></robot>')
    result = run_primctl("show", "pose", f"{data.recording('86_01')}@10", "--model", bad, "-o", tmp_path / "p.png",
                         check=False)
    _one_line(result, cli.EXIT_INPUT, f"{bad}: not a valid URDF")
    # urdfdom's own complaint is in that line, not printed before it ("Error: ... at line 100 in
    # ./urdf_parser/src/model.cpp", two lines of its own on stderr).
    assert result.stderr.strip().splitlines() == [
        f"primctl: {bad}: not a valid URDF (urdfdom: Joint [j] is of type REVOLUTE but it does not specify limits)"]
    # A file that is not XML at all (an ASF skeleton given for the URDF): urdfdom said "Error document empty.".
    result = run_primctl("show", "pose", f"{data.recording('86_01')}@10", "--model", data.CMU / "86.asf", "-o",
                         tmp_path / "p.png", check=False)
    _one_line(result, cli.EXIT_INPUT, f"{data.CMU / '86.asf'}: not a URDF: not XML (it begins '# AST/ASF file "
                                      f"gener'; a URDF is an XML <robot> of links and joints)")
    missing = run_primctl("show", "pose", f"{data.recording('86_01')}@10", "--model", tmp_path / "none.urdf",
                          "-o", tmp_path / "p.png", check=False)
    _one_line(missing, cli.EXIT_INPUT, f"{tmp_path / 'none.urdf'}: cannot read the URDF")


def _declared_latin1(urdf: bytes, name: bytes) -> bytes:
    """A URDF declared ISO-8859-1 whose robot is named `name` (bytes as written)."""
    body = re.sub(rb"^<\?xml[^>]*\?>\s*", b"", urdf)
    return b'<?xml version="1.0" encoding="ISO-8859-1"?>\n' + re.sub(rb'<robot name="[^"]*"', b'<robot name="' + name
                                                                   + b'"', body, count=1)


@pytest.mark.parametrize("name", ["Jos\u00e9".encode("latin-1"), "Jos\u00c3\u00a9".encode("latin-1")])
def test_a_urdf_declared_in_another_encoding_than_utf8_is_refused_naming_the_file(tmp_path, name):
    # Declared ISO-8859-1 with a name in Latin-1: --model and --robot said "cannot read the URDF ('utf-8' codec
    # can't decode byte 0xe9 in position 160: invalid continuation byte)"; and where the Latin-1 bytes happen to be
    # UTF-8 ("Ã©" is UTF-8's "é"), the file was read as UTF-8 with another name than it declares, without a word.
    model = tmp_path / "model.urdf"
    model.write_bytes(_declared_latin1((data.CMU.parent / "models" / "cmu86.urdf").read_bytes(), b"cmu86_" + name))
    result = run_primctl("show", "pose", f"{data.recording('86_01')}@10", "--model", model, "-o",
                         tmp_path / "p.png", check=False)
    line = _one_line(result, cli.EXIT_INPUT, f"{model}:3: its XML declaration says encoding=\"ISO-8859-1\"")
    assert "UTF-8" in line and "iconv" in line, line
    assert not (tmp_path / "p.png").exists()
    from primctl.kinematics.robots import load_robot
    talos = load_robot("talos")
    robot = tmp_path / "robot.urdf"
    robot.write_bytes(_declared_latin1(open(talos.urdf_path, "rb").read(), b"talos_" + name))
    (tmp_path / "robot.toml").write_text(open(talos.map_path).read().replace(
        'urdf = "package://example-robot-data/robots/talos_data/robots/talos_reduced.urdf"', 'urdf = "robot.urdf"'))
    result = run_primctl("retarget", data.recording("13_30"), "--robot", robot, "-o", tmp_path / "r.csv",
                         check=False)
    named = next(k for k, line in enumerate(robot.read_bytes().split(b"\n"), start=1) if b"<robot name=" in line)
    _one_line(result, cli.EXIT_INPUT, f"{robot}:{named}: its XML declaration says encoding=\"ISO-8859-1\"")
    # Declared so but ASCII throughout, it reads as it means.
    model.write_bytes(_declared_latin1((data.CMU.parent / "models" / "cmu86.urdf").read_bytes(), b"cmu86_plain"))
    run_primctl("show", "pose", f"{data.recording('86_01')}@10", "--model", model, "-o", tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 0


def test_reports_that_do_not_hold_what_eval_needs_are_input_errors(tmp_path):
    """They exited 2, as if the command line were wrong."""
    report = tmp_path / "seg.json"
    run_primctl("segment", data.recording("13_30"), "--report", report)
    no_nodes = run_primctl("eval", report, "--labels", data.CMU / "13_30.labels12.txt", check=False)
    _one_line(no_nodes, cli.EXIT_INPUT, f"{report} has no nodes (written by primctl segment?)")
    unlabelled = run_primctl("eval", "segments", report, "--labels", data.CMU / "86.segments.txt", check=False)
    _one_line(unlabelled, cli.EXIT_INPUT, "no recording of the reports has labels (the labels know 86_")


def test_usage_errors_of_nested_commands_exit_2():
    missing = run_primctl("show", check=False)
    _one_line(missing, cli.EXIT_USAGE, "the following arguments are required: {tree,graph,primitive,pose,segments}")
    unknown = run_primctl("model", "to-asf", "x.urdf", check=False)
    _one_line(unknown, cli.EXIT_USAGE, "invalid choice: 'to-asf'")
    number = run_primctl("show", "primitive", "0", "--kb", "x.sqlite", "-o", "p.gif", check=False)
    _one_line(number, cli.EXIT_USAGE, "primitive 0 is out of range")


@pytest.fixture(scope="module")
def grouped_kb(tmp_path_factory):
    """A knowledge base whose tree has a group above primitives (the four bundled recordings make several)."""
    folder = tmp_path_factory.mktemp("grouped")
    kb = folder / "kb.sqlite"
    run_primctl("learn", *(data.recording(name) for name in data.DEMO_RECORDINGS), "--kb", kb, "--report",
                folder / "learn.json")
    nodes = json.loads((folder / "learn.json").read_text())["nodes"]
    groups = [n["id"] for n in nodes if n["id"] != 0 and not n["primitive"]]
    assert groups, "no group formed: the test needs one"
    return kb, nodes, groups


def _leaves_below(nodes, node):
    """The primitives (leaves) at or below `node`, from the report's parent links."""
    by_id = {n["id"]: n for n in nodes}
    if node != 0 and by_id[node]["primitive"]:
        return [node]
    return sorted(x for n in nodes if n["parent"] == node for x in _leaves_below(nodes, n["id"]))


def test_kb_info_counts_leaves_as_primitives_and_groups_apart(grouped_kb):
    kb, nodes, groups = grouped_kb
    info = run_primctl("kb", "info", kb).stdout
    leaves = _leaves_below(nodes, 0)
    assert f"tree: {len(leaves)} primitives (the leaves, marked *), {len(nodes) - 1 - len(leaves)} groups" in info
    starred = re.findall(r"^\s*\* (\d+):", info, flags=re.M)
    assert sorted(map(int, starred)) == leaves
    graph_line = next(line for line in info.splitlines() if line.startswith("graph:"))
    counts = re.match(r"graph: (\d+) nodes \((\d+) primitives, (\d+) groups\)", graph_line)
    assert counts and int(counts[1]) == int(counts[2]) + int(counts[3]), graph_line
    assert int(counts[2]) <= len(leaves)


def test_generate_and_show_refuse_a_group_naming_the_primitives_below_it(grouped_kb, tmp_path):
    """`generate --primitive 1` accepted an inner group: a primitive is a leaf."""
    kb, nodes, groups = grouped_kb
    group = groups[0]
    below = ", ".join(map(str, _leaves_below(nodes, group)))
    refused = run_primctl("generate", "--kb", kb, "--primitive", group, "-o", tmp_path / "g.csv", check=False)
    _one_line(refused, cli.EXIT_KNOWLEDGE_BASE,
              f"node {group} is a group of primitives, not a primitive; the primitives below it: {below}")
    assert not (tmp_path / "g.csv").exists()
    shown = run_primctl("show", "primitive", group, "--kb", kb, "-o", tmp_path / "g.png", check=False)
    _one_line(shown, cli.EXIT_KNOWLEDGE_BASE, f"node {group} is a group of primitives")
    leaf = _leaves_below(nodes, group)[0]
    run_primctl("generate", "--kb", kb, "--primitive", leaf, "-o", tmp_path / "p.csv")
    assert (tmp_path / "p.csv").stat().st_size > 0
    absent = run_primctl("generate", "--kb", kb, "--primitive", 9999, "-o", tmp_path / "n.csv", check=False)
    _one_line(absent, cli.EXIT_KNOWLEDGE_BASE, "no primitive 9999 (primitives: ")


def test_learn_and_the_tree_count_primitives_and_groups_as_kb_info_does(tmp_path):
    # `learn` said "15 groups, 8 primitives" and the tree's legend "15 groups" where `kb info` said "8 primitives,
    # 7 groups above them": the 15 were every node but the root, primitives included.
    kb, report = tmp_path / "kb.sqlite", tmp_path / "learn.json"
    learned = run_primctl("learn", data.recording("86_01"), data.recording("86_09"), "--kb", kb, "--report", report)
    nodes = json.loads(report.read_text())["nodes"]
    leaves = _leaves_below(nodes, 0)
    groups = len(nodes) - 1 - len(leaves)
    assert leaves and groups, "the test needs both"
    summary = next(line for line in learned.stderr.splitlines() if line.startswith("learned "))
    assert f"{len(leaves)} primitives, {groups} groups," in summary, summary
    run_primctl("show", "tree", "--kb", kb, "-o", tmp_path / "tree.svg")
    legend = (tmp_path / "tree.svg").read_text()
    assert f"primitive tree: {len(leaves)} primitives, {groups} groups" in legend
