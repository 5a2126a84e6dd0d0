"""Ctrl-C at any moment ends `primctl` quietly: "primctl: interrupted" and exit status 130. A hostile run pressed
it in the first tenths of a second, while the command's modules (numpy, the C++ core) were being imported, and
got a traceback of 25 to 47 lines and exit status 1: the console script's entry point (pyproject.toml) now stands
guard before those imports. (Before it runs at all, the interpreter's own start-up, site-packages' .pth files,
is beyond its reach.)"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from conftest import REPO
from primctl.live.netns import TEST_URL

PRIMCTL = Path(sys.executable).parent / "primctl"
ENTRY = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]["primctl"]

# The console script's work, with a Ctrl-C (SIGINT to itself) the moment `module` starts to be imported: at a
# known point of the imports, where a user's Ctrl-C lands by chance.
CHILD = """
import importlib.abc, os, signal, sys
module, entry = sys.argv[1], sys.argv[2]
class Interrupt(importlib.abc.MetaPathFinder):
    pressed = False
    def find_spec(self, name, path, target=None):
        if name == module and not Interrupt.pressed:  # once, as a user presses it
            Interrupt.pressed = True
            os.kill(os.getpid(), signal.SIGINT)
        return None
sys.meta_path.insert(0, Interrupt())
sys.argv = ["primctl", *sys.argv[3:]]
where, function = entry.split(":")
sys.exit(getattr(__import__(where, fromlist=[function]), function)())
"""


def test_the_installed_console_script_runs_the_declared_entry_point():
    if not PRIMCTL.exists():
        pytest.skip("the primctl console script is not installed")
    assert f"from {ENTRY.split(':')[0]} import {ENTRY.split(':')[1]}" in PRIMCTL.read_text()


@pytest.mark.parametrize("module", ["numpy", "numpy._core._multiarray_umath", "primctl._core", "primctl.config",
                                    "primctl.kb.store", "primctl.commands.knowledge"])
def test_ctrl_c_while_the_modules_are_imported_ends_quietly_with_130(tmp_path, module):
    result = subprocess.run([sys.executable, "-c", CHILD, module, ENTRY, "kb", "info", str(tmp_path / "base.db")],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 130, (result.returncode, result.stderr)
    assert result.stderr.strip() == "primctl: interrupted", result.stderr


def test_ctrl_c_while_a_command_imports_a_library_that_catches_everything_ends_with_130():
    """The command's own modules are imported after the command line is parsed, under the same guard: trimesh
    (the robots' meshes, imported by the live view) imports scipy.spatial inside `except BaseException`, so a
    Ctrl-C landing there became a broken trimesh and the command went on (a hostile run pressed it 1.5 s into
    `primctl start --kb ...`: the whole recording was replayed and learned, exit status 0)."""
    result = subprocess.run([sys.executable, "-c", CHILD, "scipy.spatial", ENTRY, "start", "--url", "memq://",
                             "--no-view"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 130, (result.returncode, result.stderr)
    assert result.stderr.strip() == "primctl: interrupted", result.stderr


@pytest.mark.parametrize("module", ["numpy", "primctl._core", "primctl.commands.live", "scipy.spatial"])
def test_sigterm_while_the_modules_are_imported_ends_as_ctrl_c_does(module):
    """A kill, `timeout` or a batch scheduler's time limit in the first second of `primctl start` (its modules being
    imported) ended it by the signal, silently, status 143: SIGTERM is held as Ctrl-C is."""
    result = subprocess.run([sys.executable, "-c", CHILD.replace("signal.SIGINT", "signal.SIGTERM"), module, ENTRY,
                             "start", "--url", "memq://", "--no-view"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 130, (result.returncode, result.stderr)
    assert result.stderr.strip() == "primctl: interrupted", result.stderr


def test_sigterm_before_a_command_handles_it_ends_as_ctrl_c_does(tmp_path):
    """After the imports and before the command's own handling (start's is put in place once its settings and
    inputs are read): SIGTERM the moment start opens its settings file."""
    settings = tmp_path / "settings.toml"
    settings.write_text("[segmentation]\nswitch_cost = 5.0\n")
    child = f"""
import os, signal, sys
def hook(event, args):
    if event == "open" and str(args[0]) == {str(settings)!r}:
        os.kill(os.getpid(), signal.SIGTERM)
sys.addaudithook(hook)
sys.argv = ["primctl", "start", "--url", "memq://", "--no-view", "--config", {str(settings)!r}]
from {ENTRY.split(":")[0]} import {ENTRY.split(":")[1]} as main
sys.exit(main())
"""
    result = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=120)
    assert result.returncode == 130, (result.returncode, result.stderr)
    assert result.stderr.strip() == "primctl: interrupted", result.stderr


def test_a_signal_passed_to_an_isolated_session_still_starting_ends_it_as_ctrl_c_does(tmp_path):
    """`start --isolated` passes Ctrl-C and SIGTERM on to the session it runs in the namespace; that one ran without
    the console script's guard (python -m primctl.cli), so a signal passed on in its first second ended it by the
    signal, silently (and this process with status 241, -15's). Here the session inside sends itself SIGTERM as
    its modules are imported (a sitecustomize on its path: the parent's imports are left alone)."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare to make a private network namespace")
    (tmp_path / "sitecustomize.py").write_text("""
import importlib.abc, os, signal, sys
class Terminate(importlib.abc.MetaPathFinder):
    sent = False
    def find_spec(self, name, path, target=None):
        if name == "primctl._core" and not Terminate.sent and "--isolated" not in sys.argv:  # the session inside
            Terminate.sent = True
            os.kill(os.getpid(), signal.SIGTERM)
        return None
sys.meta_path.insert(0, Terminate())
""")
    environment = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path)] + sys.path))
    child = f"import sys; sys.argv = ['primctl', *sys.argv[1:]]; from {ENTRY.split(':')[0]} import " \
            f"{ENTRY.split(':')[1]} as main; sys.exit(main())"
    result = subprocess.run([sys.executable, "-c", child, "start", "--isolated", "--no-view", "--url", TEST_URL],
                            capture_output=True, text=True, timeout=120, env=environment)
    assert result.returncode == 130, (result.returncode, result.stderr)
    assert result.stderr.strip() == "primctl: interrupted", result.stderr
