"""The README's numbered examples run as written (from a scratch folder that sees the repository's data, build
and environment), so they cannot drift from the code. Left out: a line marked `# your capture` (it needs the
reader's own C3D file) and the live block (it opens a shell in a network namespace; tests/py/test_engine.py runs
the same commands)."""

import os
import re
import subprocess

from conftest import REPO


def example_script() -> str:
    text = (REPO / "README.md").read_text()
    examples = text.split("## Examples", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```sh\n(.*?)```", examples, flags=re.S)
    lines = []
    for block in blocks:
        if "unshare" in block:
            continue
        lines += [line.strip() for line in block.splitlines() if line.strip() and "# your capture" not in line]
    return "\n".join(lines)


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
                 "out/cmu135_ik.json", "out/cmu135.amc", "out/pig/markers.toml", "out/g1.csv", "out/talos.sqlite",
                 "out/talos2.json", "out/icub.png"):
        assert (tmp_path / made).stat().st_size > 0, made
