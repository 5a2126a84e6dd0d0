"""The README's numbered examples run as written (from a scratch folder that sees the repository's data, build
and environment), so they cannot drift from the code. Left out: a line marked `# your capture` (it needs the
reader's own C3D file). The live block runs on its own, inside the private network namespace its first line
makes (LCM's multicast never leaves it), its background commands ended by Ctrl-C as a user would; its last
line, lcm-spy, is a window (Java Swing) and is left out."""

import os
import re
import shutil
import subprocess
import sys

import pytest

from conftest import REPO
from primctl.live.netns import RECIPE, in_namespace


def example_blocks() -> list[str]:
    text = (REPO / "README.md").read_text()
    examples = text.split("## Examples", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.*?)```", examples, flags=re.S)


def _lines(block: str) -> list[str]:
    return [line.strip() for line in block.splitlines() if line.strip() and "# your capture" not in line]


def example_script() -> str:
    lines = []
    for block in example_blocks():
        if "unshare" in block:
            continue
        lines += _lines(block)
    return "\n".join(lines)


def live_script() -> str:
    """The live block as a script run inside the namespace: its first line (the namespace and a shell in it)
    is what in_namespace() does; each command ending in & is remembered, and ended by Ctrl-C (SIGINT) once the
    foreground commands are done, each of them having to exit 0."""
    block = next(b for b in example_blocks() if "unshare" in b)
    first, *lines = _lines(block)
    recipe = RECIPE.replace('exec "$@"', "exec bash")
    assert first == f"unshare -n sh -c '{recipe}'", first  # the README's namespace is the tests' own
    definitions = [line for line in _lines(example_blocks()[0]) if re.match(r"^[A-Z]+=", line)]
    body = ["set -m", "background=()"]  # (job control: a background job takes Ctrl-C, as in a terminal)
    for line in definitions + lines:
        command = line.split("  #", 1)[0].strip()
        if command.startswith(".venv/bin/primctl spy"):
            continue
        if command.endswith("&"):
            body += [command, "background+=($!)", "sleep 3"]  # listening before the next command sends
        else:
            body.append(command)
    body += ['kill -INT "${background[@]}" || true', 'for job in "${background[@]}"; do wait "$job"; done']
    return "\n".join(body)


def test_readme_examples_run_as_written(tmp_path):
    script = example_script()
    assert script.count(".venv/bin/primctl") >= 12, script  # the examples were found
    for name in ("python", ".venv", "build"):
        os.symlink(REPO / name, tmp_path / name)
    result = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=tmp_path, capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, f"{script}\n--- stdout\n{result.stdout[-3000:]}\n--- stderr\n{result.stderr[-3000:]}"
    for made in ("out/kb.sqlite", "out/learn.json", "out/seg.json", "out/all.json", "out/primitive4.csv",
                 "out/86.urdf", "out/86_markers.toml", "out/ik.json", "out/tree.svg", "out/graph.png",
                 "out/primitive4.gif", "out/pose.png", "out/cmu135.json", "out/pig_pose.png", "out/s135/model.urdf",
                 "out/cmu135_ik.json", "out/cmu135.amc", "out/cmu135.sqlite", "out/pig/markers.toml", "out/g1.csv",
                 "out/talos.sqlite", "out/talos2.json", "out/icub.png", "out/timeline.png"):
        assert (tmp_path / made).stat().st_size > 0, made


def test_readme_live_block_runs_in_a_private_network_namespace(tmp_path):
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    script = live_script()
    assert script.count(".venv/bin/primctl") == 4, script  # start, record, start --source lcm, replay
    for name in ("python", ".venv", "build"):
        os.symlink(REPO / name, tmp_path / name)
    result = subprocess.run(in_namespace(["bash", "-euo", "pipefail", "-c", script]), cwd=tmp_path,
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"{script}\n--- stdout\n{result.stdout[-3000:]}\n--- stderr\n{result.stderr[-3000:]}"
    from mcap.reader import make_reader

    with open(tmp_path / "out" / "session.mcap", "rb") as handle:
        summary = make_reader(handle).get_summary()
    channels = {c.topic for c in summary.channels.values()}
    assert summary.statistics.message_count > 1000 and any("SEGMENT" in t for t in channels), channels
    for kb in ("out/live.sqlite", "out/markers.sqlite"):  # the replayed file's session, the listening one's
        info = subprocess.run([sys.executable, "-m", "primctl.cli", "kb", "info", kb], cwd=tmp_path,
                              capture_output=True, text=True, check=True).stdout
        assert info.count("primctl start") == 1 and "nothing learned yet" not in info, info
