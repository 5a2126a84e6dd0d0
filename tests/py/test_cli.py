import argparse
import json
import os
import re
import subprocess
import sys

from conftest import run_primctl
from primctl import data


def test_segment_writes_a_report_covering_the_file(tmp_path, cmu):
    report = tmp_path / "out.json"
    result = run_primctl("segment", cmu / "13_30.amc.gz", "--report", report)
    assert "13_30: 2465 frames" in result.stderr
    segments = json.loads(report.read_text())["segments"]
    assert segments[0]["start"] == 0 and segments[-1]["end"] == 2465
    assert all(a["end"] == b["start"] for a, b in zip(segments, segments[1:]))
    assert {s["source"] for s in segments} == {str(cmu / "13_30.amc.gz")}


def test_eval_segments_prints_the_table_with_baselines(tmp_path, cmu):
    report = tmp_path / "r.json"
    run_primctl("segment", cmu / "86_01.amc.gz", cmu / "13_30.amc.gz", "--report", report)
    result = run_primctl("eval", "segments", report, "--labels", cmu / "86.segments.txt",
                         cmu / "13_30.labels12.txt")
    lines = result.stdout.splitlines()
    assert "primctl" in lines[1] and "fixed 2 s" in lines[1] and "KernelCPD" in lines[1]
    rows = {line.split()[0]: line.split() for line in lines[3:]}
    assert set(rows) == {"86_01", "13_30", "total"}
    recall, precision = float(rows["86_01"][1]), float(rows["86_01"][2])
    assert 0.0 <= recall <= 1.0 and 0.0 < precision <= 1.0
    # fixed 2 s segments on 86_01: 19 boundaries
    assert rows["86_01"][6] == "(19)"


def test_eval_rejects_a_broken_report(tmp_path, cmu):
    report = tmp_path / "bad.json"
    report.write_text(json.dumps({"segments": [{"source": "a.amc", "start": 0, "end": 10},
                                               {"source": "a.amc", "start": 12, "end": 20}]}))
    result = run_primctl("eval", "segments", report, "--labels", cmu / "86.segments.txt", check=False)
    assert result.returncode == 3
    assert "segments[1]: starts at 12, the previous segment of a.amc ended at 10" in result.stderr


def test_segment_reports_a_malformed_file(tmp_path):
    bad = tmp_path / "bad.amc"
    bad.write_text(":FULLY-SPECIFIED\n1\nroot 1 2 x\n")
    result = run_primctl("segment", bad, "--report", tmp_path / "r.json", check=False)
    assert result.returncode == 3
    assert f"{bad}:3:" in result.stderr
    assert not (tmp_path / "r.json").exists()


def test_learn_then_inspect_generate_and_sequence(tmp_path, cmu):
    import csv

    kb = tmp_path / "kb.sqlite"
    report = tmp_path / "learn.json"
    result = run_primctl("learn", cmu / "13_30.amc.gz", cmu / "86_09.amc.gz", "--kb", kb, "--report", report)
    assert "[2/2] 86_09" in result.stderr and "saved in" in result.stderr
    data = json.loads(report.read_text())
    assert {"segments", "nodes", "edges"} <= set(data)
    segment = data["segments"][0]
    assert {"source", "start", "end", "node", "recognized"} <= set(segment)
    primitives = [n["id"] for n in data["nodes"] if n["primitive"]]
    assert primitives

    info = run_primctl("kb", "info", kb).stdout
    assert f"tree: {len(primitives)} primitives (the leaves, marked *)" in info and "graph:" in info
    assert "13_30.amc.gz: 2465 frames" in info

    out = tmp_path / "motion.csv"
    run_primctl("generate", "--kb", kb, "--primitive", primitives[0], "-o", out)
    rows = list(csv.reader(out.open()))
    assert rows[0][0] == "time" and ("lfemur.rx" in rows[0] or "lfemur.0" in rows[0])
    assert len(rows) > 10
    assert all(len(r) == len(rows[0]) for r in rows)

    if data["edges"]:
        edge = data["edges"][0]
        path = run_primctl("sequence", "--kb", kb, "--from", edge["from"], "--to", edge["to"]).stdout
        assert path.startswith(str(edge["from"])) and "probability" in path
        walk = run_primctl("sequence", "--kb", kb, "--from", edge["from"], "--sample", 3).stdout
        assert walk.startswith(str(edge["from"]))

    evaluation = run_primctl("eval", report, "--labels", cmu / "86.segments.txt", cmu / "13_30.labels12.txt")
    lines = evaluation.stdout.splitlines()
    assert "V" in lines[1] and "types learned" in lines[1]
    total = [l for l in lines if l.startswith("total")][0].split()
    # total, primctl, recall, precision, homogeneity, completeness, V, purity, types learned ...
    assert total[1] == "primctl" and 0.0 <= float(total[6]) <= 1.0
    # what the demonstrator was told, scored in learning order
    told = evaluation.stdout[evaluation.stdout.index("what the demonstrator is told"):]
    rate = re.search(r"recognition (\d\.\d\d) \((\d+) of (\d+) known-type segments\)", told)
    assert rate and int(rate.group(2)) <= int(rate.group(3)) and int(rate.group(3)) > 0
    assert re.search(r"decision latency \(segment end to decision\): median \d+\.\d\d s", told)
    assert "in-progress recognition" in told
    prediction = re.search(r"next-primitive prediction top-1 (\d\.\d\d), top-3 (\d\.\d\d)", told)
    assert prediction and float(prediction.group(1)) <= float(prediction.group(2))


def test_generate_refuses_an_unknown_primitive(tmp_path, cmu):
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", cmu / "13_30.amc.gz", "--kb", kb)
    result = run_primctl("generate", "--kb", kb, "--primitive", 999, "-o", tmp_path / "x.csv", check=False)
    assert result.returncode == 5 and "no primitive 999" in result.stderr


def test_learn_refuses_a_corrupt_knowledge_base_without_touching_it(tmp_path, cmu):
    kb = tmp_path / "kb.sqlite"
    kb.write_bytes(b"\x00" * 5000)
    result = run_primctl("learn", cmu / "13_30.amc.gz", "--kb", kb, check=False)
    assert result.returncode == 5 and "not a primctl knowledge base" in result.stderr
    assert kb.read_bytes() == b"\x00" * 5000


def test_model_from_asf_writes_a_urdf_check_urdf_accepts(tmp_path, cmu):
    import subprocess

    urdf, markers = tmp_path / "m.urdf", tmp_path / "m.toml"
    result = run_primctl("model", "from-asf", cmu / "86.asf", "-o", urdf, "--markers", markers)
    assert "48 joints + a 6-DoF floating base = 54 DoF" in result.stderr
    check = subprocess.run(["check_urdf", str(urdf)], capture_output=True, text=True)
    assert check.returncode == 0 and "Successfully Parsed XML" in check.stdout
    assert markers.read_text().count("[[marker]]") == 34
    full = run_primctl("model", "from-asf", cmu / "86.asf", "-o", tmp_path / "f.urdf", "--full")
    assert "= 62 DoF" in full.stderr
    bad = tmp_path / "bad.asf"
    bad.write_text(":bonedata\n  begin\n    id 1\n    name x\n    direction 1 0\n  end\n")
    failed = run_primctl("model", "from-asf", bad, "-o", tmp_path / "x.urdf", check=False)
    assert failed.returncode == 3 and f"{bad}:5: direction needs 3 numbers, got 2" in failed.stderr


def test_model_from_asf_writes_any_shipped_marker_set_for_the_subject_s_own_skeleton(tmp_path):
    """A lab with CMU's skeleton of its subject (the ASF) calibrates the take's set on that skeleton: from-asf writes
    the CMU 41 or Plug-in Gait set placed on it, which calibrate takes with the model."""
    captures = data.CAPTURES
    urdf, markers = tmp_path / "s135.urdf", tmp_path / "s135_cmu41.toml"
    result = run_primctl("model", "from-asf", captures / "cmu_135.asf", "-o", urdf, "--markers", markers,
                         "--marker-set", "cmu41")
    assert f"wrote {markers}: 41 markers (cmu41)" in result.stderr
    from primctl.kinematics.markerset import MARKER_SETS, read_marker_set
    assert [m.name for m in read_marker_set(markers)] == MARKER_SETS["cmu41"]
    calibrated = run_primctl("calibrate", captures / "cmu_135_02.c3d", "--frames", "0:240", "--model", urdf,
                             "--marker-set", markers, "-o", tmp_path / "S")
    assert "41 of its 41 markers found" in calibrated.stderr
    lone = run_primctl("model", "from-asf", captures / "cmu_135.asf", "-o", tmp_path / "x.urdf",
                       "--marker-set", "cmu41", check=False)
    assert lone.returncode == 2 and "--marker-set names the set --markers writes" in lone.stderr
    assert not (tmp_path / "x.urdf").exists()


def test_bad_marker_set_is_reported_with_its_name(tmp_path, cmu):
    bad = tmp_path / "markers.toml"
    bad.write_text('[[marker]]\nname = "A"\nlink = "root"\noffset = [1, 2]\n')
    result = run_primctl("learn", cmu / "13_30.amc.gz", "--virtual-markers", "--model",
                         cmu.parent / "models" / "cmu86.urdf", "--marker-set", bad, check=False)
    assert result.returncode == 3
    assert f"{bad}: marker[0] (A): offset must be three numbers" in result.stderr


def leaf_commands(parser, words=()):
    """(words, parser) of every command the parser runs: its subcommands' subcommands, down to those with no
    subcommands of their own ("kb info", "show tree", "learn")."""
    subparsers = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subparsers:
        return [(" ".join(words), parser)]
    return [leaf for name, child in subparsers[0].choices.items() for leaf in leaf_commands(child, words + (name,))]


def test_every_command_runs_a_body_in_primctl_commands_that_help_does_not_import():
    # cli.py parses and dispatches through COMMANDS; the commands' modules are imported only when they run.
    code = ("import sys\nfrom primctl import cli\nfrom test_cli import leaf_commands\n"
            "parser = cli.build_parser(); parser.format_help()\n"
            "loaded = sorted(m for m in sys.modules if m.startswith('primctl.commands.'))\n"
            "names = sorted(words for words, _ in leaf_commands(parser))\n"
            "print(loaded, names == sorted(cli.COMMANDS), all(callable(cli._handler(c)) for c in names))\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                            cwd=os.path.dirname(__file__))
    assert result.stdout.split() == ["['primctl.commands.errors']", "True", "True"], result.stdout + result.stderr


def test_commands_with_actions_are_nested_subcommands_each_with_its_own_options():
    """Issue 15: `kb info`, `eval segments`, `model from-asf`, `show tree` were one parser with a positional
    choice, so that every action took every other action's options (`kb info -o x` was accepted and ignored)."""
    from primctl.cli import build_parser

    commands = dict(leaf_commands(build_parser()))
    assert {"kb info", "kb report", "eval primitives", "eval segments", "model from-asf", "show tree", "show graph",
            "show primitive", "show pose"} <= set(commands)
    options = {words: {o for a in parser._actions for o in a.option_strings} for words, parser in commands.items()}
    assert "-o" in options["kb report"] and "-o" not in options["kb info"]
    assert "--kernel-cpd-penalty" in options["eval segments"] and "--kernel-cpd-penalty" not in options["eval primitives"]
    assert "--robot" in options["show pose"] and "--kb" not in options["show pose"]
    refused = run_primctl("kb", "info", "x.sqlite", "-o", "y.json", check=False)
    assert refused.returncode == 2 and "unrecognized arguments: -o y.json" in refused.stderr, refused.stderr
    missing = run_primctl("kb", check=False)
    assert missing.returncode == 2 and "the following arguments are required: {info,report,name}" in missing.stderr, missing.stderr
    # `primctl eval REPORT...` stays what it was: the primitives' evaluation (eval's default subcommand)
    from primctl.cli import _with_default_subcommand

    assert _with_default_subcommand(["eval", "r.json", "--labels", "l"]) == ["eval", "primitives", "r.json",
                                                                             "--labels", "l"]
    assert _with_default_subcommand(["eval", "segments", "r.json"]) == ["eval", "segments", "r.json"]
    assert _with_default_subcommand(["eval", "--help"]) == ["eval", "--help"]


def test_kb_report_without_output_prints_the_report_on_stdout(tmp_path, cmu):
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", cmu / "13_30.amc.gz", "--kb", kb)
    printed = run_primctl("kb", "report", kb, cwd=tmp_path)
    run_primctl("kb", "report", kb, "-o", tmp_path / "all.json")
    assert json.loads(printed.stdout) == json.loads((tmp_path / "all.json").read_text())
    assert json.loads(printed.stdout)["segments"][-1]["end"] == 2465
    assert sorted(p.name for p in tmp_path.iterdir()) == ["all.json", "kb.sqlite"]  # nothing else written


def test_help_shows_the_default_of_every_option_that_has_one():
    """Issue 15: defaults were shown in some options' help only (argparse convention: all of them)."""
    from primctl.cli import build_parser

    commands = dict(leaf_commands(build_parser()))
    missing = []
    for name, command in commands.items():
        text = " ".join(command.format_help().split())
        for action in command._actions:
            if action.default is None or action.default is False or action.default == argparse.SUPPRESS \
                    or not action.option_strings or action.help == argparse.SUPPRESS:
                continue  # (an empty default must be said in words: "LCM's own URL")
            shown_here = " ".join((action.help or "").split())
            if "default" not in shown_here and f"{shown_here} (default: {action.default})" not in text:
                missing.append(f"{name} {action.option_strings[-1]} (default {action.default!r})")
    assert not missing, "help without the default: " + ", ".join(missing)
    assert "--sample: random seed (0 to 2^64-1) (default: 0)" in " ".join(commands["sequence"].format_help().split())
    # The options of virtual markers have no default argparse could tell from one given (None: not given, so that
    # one given without --virtual-markers is refused); their help says it in words.
    assert "0 to 1000 mm (default 0)" in " ".join(commands["learn"].format_help().split())  # --noise-mm


def test_the_help_says_what_each_command_reads():
    # learn's --config named [input], [segmentation], [tree], [learner] only, while learn also reads [recognition]
    # (recognition while moving), [ik] (C3D and virtual markers) and [retarget] (--robot); retarget's named
    # [retarget] only, while markers reach it through the IK.
    from primctl.cli import build_parser

    commands = dict(leaf_commands(build_parser()))

    def config_help(name):
        action = next(a for a in commands[name]._actions if "--config" in a.option_strings)
        return action.help

    for table in ("[input]", "[segmentation]", "[tree]", "[recognition]", "[learner]", "[ik]", "[retarget]"):
        assert table in config_help("learn"), (table, config_help("learn"))
    for table in ("[retarget]", "[ik]"):
        assert table in config_help("retarget"), (table, config_help("retarget"))
    # segment reads BVH as learn does (test_input_errors.py), while its help said "AMC files" only
    files = next(a for a in commands["segment"]._actions if a.dest == "files")
    assert "BVH" in files.help, files.help


def test_the_commands_demo_suggests_next_run_as_printed_and_write_into_its_output_folder(tmp_path):
    # demo --output D suggested `show tree --kb D/kb.sqlite -o out/tree.svg`: the picture went to ./out of
    # wherever the user stood, not beside the demo's knowledge base and report; a folder with a space broke the
    # commands; and `show primitive 1` failed where node 1 was a group of primitives.
    import shlex

    output = tmp_path / "demo out"
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    demo = run_primctl("demo", "--output", output, cwd=elsewhere)
    suggested = [line for line in demo.stdout.splitlines() if line.startswith("next: ")]
    assert len(suggested) == 1, demo.stdout
    commands = [shlex.split(part) for part in suggested[0][len("next: "):].split("; ")]
    assert [c[:2] for c in commands] == [["primctl", "kb"], ["primctl", "show"], ["primctl", "show"]], commands
    for command in commands:
        run_primctl(*command[1:], cwd=elsewhere)
    assert (output / "tree.svg").read_text().lstrip().startswith(("<?xml", "<svg"))
    report = json.loads((output / "report.json").read_text())
    first = min(n["id"] for n in report["nodes"] if n["primitive"])
    assert commands[2][2:4] == ["primitive", str(first)], commands
    assert (output / f"p{first}.gif").read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert not any(elsewhere.iterdir()), list(elsewhere.iterdir())
