import subprocess
import sys
from pathlib import Path

import pytest

from primctl import data

REPO = Path(__file__).resolve().parents[2]
# The helpers (scripts the tests also run in their own processes) are importable from the tests too.
sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))


@pytest.fixture(scope="session")
def cmu():
    return data.CMU


def run_primctl(*args, cwd=None, check=True):
    """Runs the installed command line in a fresh process, as a user would."""
    result = subprocess.run([sys.executable, "-m", "primctl.cli", *(str(a) for a in args)], cwd=cwd,
                            capture_output=True, text=True)
    if check and result.returncode != 0:
        raise AssertionError(f"primctl {' '.join(map(str, args))} failed ({result.returncode}):\n"
                             f"{result.stdout}\n{result.stderr}")
    return result


def pytest_collection_modifyitems(config, items):
    """The slow tests first, so that with -n 2 the others run beside them instead of after them."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
