"""The shell examples of docs/*.md, as a reader copies them (the README's: test_readme.py; docs/api.md's Python:
test_api.py). Every doc's commands write distinct files (an example that writes over an earlier one's output
loses it for the reader who runs them in order), and the offline blocks run as written from a scratch folder that
sees the repository's data, build and environment, after what they read exists: the demo's knowledge base
(`primctl demo`, the README's main job) and the README's first example's report. Left out: a line marked
`# your capture` (the reader's own C3D file) and the live blocks (network namespaces, sudo)."""

import os
import re
import shlex
import subprocess

import pytest

from conftest import REPO

# Options whose value is a file the command writes.
OUTPUT_OPTIONS = ("-o", "--output", "--report", "--export", "--markers")


def sh_blocks(path) -> list[str]:
    return re.findall(r"```sh\n(.*?)```", path.read_text(), flags=re.S)


def commands(block: str) -> list[str]:
    """The block's commands: continued lines joined, comments and `# your capture` lines left out."""
    joined = block.replace("\\\n", " ")
    kept = []
    for line in joined.splitlines():
        if not line.strip() or line.lstrip().startswith("#") or "# your capture" in line:
            continue
        kept.append(line.split("  #", 1)[0].strip())
    return kept


def outputs(command: str) -> list[str]:
    words = shlex.split(command, comments=True)
    return [words[k + 1] for k, word in enumerate(words[:-1]) if word in OUTPUT_OPTIONS]


def documents():
    return [REPO / "README.md"] + sorted((REPO / "docs").glob("*.md"))


def offline(block: str) -> bool:
    return not any(word in block for word in ("sudo ", "unshare ", "--isolated", " &\n"))


@pytest.mark.parametrize("doc", documents(), ids=lambda p: p.name)
def test_no_example_writes_over_another_examples_output(doc):
    written = {}
    for block in sh_blocks(doc):
        for command in commands(block):
            for output in outputs(command):
                assert output not in written, (f"{doc.name}: `{command}` writes {output}, which "
                                               f"`{written[output]}` wrote before it")
                written[output] = command


def test_the_docs_offline_examples_run_as_written(tmp_path):
    for name in ("python", ".venv", "build"):
        os.symlink(REPO / name, tmp_path / name)
    # the README's first example: out/learn.json, out/kb.sqlite
    readme_first = commands(next(b for b in sh_blocks(REPO / "README.md") if "--report out/learn.json" in b))
    prepare = [".venv/bin/primctl demo"] + readme_first
    script, made = [], []
    for doc in ("visualization.md", "retargeting.md"):
        blocks = [b for b in sh_blocks(REPO / "docs" / doc) if offline(b)]
        assert blocks, doc
        for block in blocks:
            for command in commands(block):
                script.append(command)
                made += outputs(command)
    result = subprocess.run(["bash", "-euo", "pipefail", "-c", "\n".join(prepare + script)], cwd=tmp_path,
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, f"{script}\n--- stdout\n{result.stdout[-3000:]}\n--- stderr\n{result.stderr[-3000:]}"
    for output in made:
        assert (tmp_path / output).stat().st_size > 0, output
    # an example of a walk of N transitions walks them (it once started from a primitive nothing had followed)
    assert "the walk ends" not in result.stderr, result.stderr[-3000:]


# A setting named in prose as `<table>.<field>` (segmentation.window_length, recognition.wait_ms): the tables of a
# settings file (config.py), each a mirror of its C++ settings struct. File names that look alike are not settings.
FILE_SUFFIXES = {"json", "toml", "urdf", "py", "hpp", "cpp", "md", "sqlite", "mcap", "csv", "png", "svg", "gif"}


@pytest.mark.parametrize("doc", documents(), ids=lambda p: p.name)
def test_every_setting_the_docs_name_is_a_setting(doc):
    import dataclasses

    from primctl.config import _TABLES, Config

    config = Config()
    named = re.compile(r"(?<![\w./-])(" + "|".join(_TABLES) + r")\.([a-z_][a-z0-9_]*)")
    text = doc.read_text()
    unknown = []
    for match in named.finditer(text):
        table, field = match.groups()
        if field in FILE_SUFFIXES:
            continue
        if field not in {f.name for f in dataclasses.fields(getattr(config, table))}:
            unknown.append(f"{doc.name}:{text[:match.start()].count(chr(10)) + 1}: {table}.{field}")
    assert not unknown, unknown


@pytest.mark.parametrize("doc", documents(), ids=lambda p: p.name)
def test_every_settings_file_the_docs_show_is_read_as_written(doc):
    import tomllib

    from primctl.config import config_from_dict

    for block in re.findall(r"```toml\n(.*?)```", doc.read_text(), flags=re.S):
        tables = tomllib.loads(block)
        if "robot" in tables:  # a robot's retarget map (docs/retargeting.md), not a settings file
            continue
        config = config_from_dict(tables, doc.name)
        for table, values in tables.items():
            for field, value in values.items():
                assert getattr(getattr(config, table), field) == value, (table, field)


def test_every_test_the_docs_name_exists():
    # The docs cite tests as evidence (`EngineNode.WhatIsTold...`, `test_calibration.py::test_...`): a test renamed
    # or removed leaves a claim without its check.
    cpp = "\n".join(p.read_text(errors="replace") for p in (REPO / "tests" / "cpp").rglob("*.cpp"))
    py = "\n".join(p.read_text() for p in (REPO / "tests" / "py").rglob("*.py"))
    gtests = set(re.findall(r"TEST(?:_F|_P)?\(\s*(\w+)\s*,\s*(\w+)\s*\)", cpp))
    suites = {suite for suite, _ in gtests}
    pytests = set(re.findall(r"def (test_\w+)", py))
    missing, cited = [], 0
    for doc in documents():
        for quoted in re.findall(r"`([^`]*)`", doc.read_text(), flags=re.S):
            quoted = re.sub(r"\n\s*", "", quoted)  # a name wrapped onto the next line
            for suite, name in re.findall(r"\b([A-Z]\w+)\.([A-Z]\w+)\b", quoted):
                if suite in suites:
                    cited += 1
                    if (suite, name) not in gtests:
                        missing.append(f"{doc.name}: {suite}.{name}")
            for name in re.findall(r"(?<!\w)(test_[a-z0-9_]+)(?![\w.])", quoted):
                cited += 1
                if name not in pytests:
                    missing.append(f"{doc.name}: {name}")
    assert cited > 20, cited  # the citations were found
    assert not missing, missing


def test_the_names_the_docs_place_in_a_file_are_in_it():
    # "`live/recorder.py` `message_types`": a function moved to another module left the docs pointing at the old
    # one. A file named by its path (unambiguously) and followed by names of code: each name is in that file.
    import subprocess

    tracked = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
    wrong, checked = [], 0
    for doc in documents():
        text = doc.read_text()
        for match in re.finditer(r"`([\w/.-]+\.(?:py|hpp|cpp))`((?:,? `[\w:.()]+`)+)", text):
            files = [f for f in tracked if f == match.group(1) or f.endswith("/" + match.group(1))]
            if len(files) != 1:
                continue
            source = (REPO / files[0]).read_text(errors="replace")
            for name in re.findall(r"`([\w:.()]+)`", match.group(2)):
                if name.endswith((".py", ".hpp", ".cpp")):  # a list of files, not a name in the first
                    continue
                checked += 1
                word = name.split("::")[-1].split(".")[-1].replace("()", "")
                if not re.search(r"\b" + re.escape(word) + r"\b", source):
                    wrong.append(f"{doc.name}: {name} is not in {files[0]}")
    assert checked > 20, checked
    assert not wrong, wrong


def test_every_path_of_the_repository_the_docs_name_exists():
    # A file moved or renamed leaves a doc sending its reader nowhere (pictures included: images/... from docs/).
    roots = r"(?:cpp|python|tests|benchmarks|scripts|lcmtypes|docs|images)"
    missing, checked = [], 0
    for doc in documents():
        text = doc.read_text()
        for match in re.finditer(r"(?<![\w/.-])(" + roots + r"/[\w./-]*[\w])(?![\w<{*])", text):  # (not a pattern)
            path = match.group(1)
            checked += 1
            if not any((base / path).exists() for base in (REPO, doc.parent)):
                missing.append(f"{doc.name}:{text[:match.start()].count(chr(10)) + 1}: {path}")
    assert checked > 100, checked
    assert not missing, missing


def test_the_docs_live_examples_run_as_written_in_a_private_network_namespace(tmp_path):
    # docs/retargeting.md's live block (the README's and docs/live.md's are test_readme.py's): `sudo` is left out
    # (the suite runs as root), `D=` comes from the doc's first block, and the whole block runs in one private
    # network namespace, as the doc says of the listening pair; a command ending in & is ended by Ctrl-C once the
    # others are done, and must exit 0.
    import shutil
    import sys

    from primctl.live.netns import in_namespace

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    doc = REPO / "docs" / "retargeting.md"
    blocks = sh_blocks(doc)
    live = [b for b in blocks if not offline(b) and not b.startswith("unshare")]
    assert live, "docs/retargeting.md's live block was not found"
    definitions = [c for c in commands(blocks[0]) if re.match(r"^[A-Z]+=", c)]
    body = ["set -m", "background=()"] + definitions
    for block in live:
        for command in commands(block):
            command = command.removeprefix("sudo ")
            if command.endswith("&"):
                body += [command, "background+=($!)", "sleep 4"]  # listening before the next command sends
            else:
                body.append(command)
    body += ['kill -INT "${background[@]}"', 'for job in "${background[@]}"; do wait "$job"; done']
    for name in ("python", ".venv", "build"):
        os.symlink(REPO / name, tmp_path / name)
    script = "\n".join(body)
    result = subprocess.run(in_namespace(["bash", "-euo", "pipefail", "-c", script]), cwd=tmp_path,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"{script}\n--- stdout\n{result.stdout[-3000:]}\n--- stderr\n{result.stderr[-3000:]}"
    for kb in ("out/talos-live.sqlite", "out/g1-live.sqlite"):
        info = subprocess.run([sys.executable, "-m", "primctl.cli", "kb", "info", kb], cwd=tmp_path,
                              capture_output=True, text=True, check=True).stdout
        assert info.count("primctl start") == 1 and "nothing learned yet" not in info, info


def test_every_benchmark_says_what_it_does_on_help_and_runs_nothing():
    # The README lists the benchmarks to run; `sweep_learning.py --help` ran the whole sweep (a minute) instead.
    import sys

    scripts = sorted((REPO / "benchmarks").glob("*.py"))
    assert len(scripts) > 10, scripts
    for script in scripts:
        result = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120)
        assert result.returncode == 0 and result.stdout.startswith("usage:"), (script.name, result.stdout[:500],
                                                                               result.stderr[-500:])


def test_the_example_programs_say_what_they_do_on_help_in_whole_sentences():
    # examples/*.py (the README's programs of a lab's own) gave argparse their docstring's first line only: the
    # help stopped mid-sentence ("... the primitives it forms and").
    import sys

    programs = sorted((REPO / "examples").glob("*.py"))
    assert programs, "no examples/"
    for program in programs:
        result = subprocess.run([sys.executable, str(program), "--help"], capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, (program.name, result.stderr[-500:])
        first_paragraph = " ".join(re.search(r'"""(.*?)\n\n', program.read_text(), flags=re.S).group(1).split())
        assert first_paragraph in " ".join(result.stdout.split()), (program.name, first_paragraph, result.stdout)


def test_every_benchmark_says_what_it_does_on_help_in_whole_sentences():
    # The benchmarks gave argparse their docstring's first line only: learning_quality.py --help said "What the
    # demonstrator is told while learning, on the bundled recordings: recognition at segment end, how".
    import sys

    for script in sorted((REPO / "benchmarks").glob("*.py")):
        result = subprocess.run([sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, (script.name, result.stderr[-500:])
        first_paragraph = " ".join(re.search(r'"""(.*?)(\n\n|""")', script.read_text(), flags=re.S).group(1).split())
        assert first_paragraph in " ".join(result.stdout.split()), (script.name, first_paragraph, result.stdout)


def test_learning_quality_help_says_every_option_and_that_recordings_may_be_bvh():
    # The README names `learning_quality.py [--recordings A.amc ... --labels FILE...]` and the script reads BVH
    # files too, at their own rate; its --help called them AMC, said --frame-rate was theirs, and left --set and
    # --quick unexplained.
    import sys

    result = subprocess.run([sys.executable, str(REPO / "benchmarks" / "learning_quality.py"), "--help"],
                            capture_output=True, text=True, timeout=120, check=True)
    entries = re.findall(r"^  (-.*?)(?=^  -|\Z)", result.stdout.split("options:", 1)[1], flags=re.S | re.M)
    helps = {entry.split()[0].rstrip(","): " ".join(re.split(r"\s{2,}", entry.strip(), maxsplit=1)[1:])
             for entry in entries}
    assert set(helps) == {"-h", "--set", "--quick", "--noisy", "--tempo", "--recordings", "--labels", "--frame-rate"}, \
        helps
    assert all(helps.values()), helps  # every option says what it does
    assert "BVH" in helps["--recordings"] and "BVH" in helps["--frame-rate"], helps
    assert "--recordings AMC" not in result.stdout, result.stdout


def test_the_marker_sets_the_docs_list_are_the_shipped_ones():
    # docs/kinematics.md's `model from-asf --marker-set standard34|cmu41|plug-in-gait` named three of the seven
    # sets it writes (plug-in-gait-lower, the -sacr ones and body25 missing); its table is checked against them too.
    from primctl.kinematics.body import MARKER_SET_FILES

    text = (REPO / "docs" / "kinematics.md").read_text()
    table = re.search(r"\| name \| file \| markers \|\n\|[-|]+\|\n(.*?)\n\n", text, flags=re.S).group(1)
    rows = {}
    for row in table.splitlines():
        names, files = row.split("|")[1:3]
        rows.update(zip(re.findall(r"[\w-]+", names), re.findall(r"[\w.-]+\.toml", files)))
    assert rows == MARKER_SET_FILES, rows
    for listed in re.findall(r"--marker-set ((?:[\w-]+\|)+[\w-]+)", text + (REPO / "README.md").read_text()):
        names = [n for n in listed.split("|") if n not in ("NAME", "FILE")]
        assert not names or set(names) == set(MARKER_SET_FILES), listed
