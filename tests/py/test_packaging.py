"""`pip install .` as a new user does it (pyproject.toml, cpp/CMakeLists.txt): every package the code imports is
declared, and the wheel, installed into a new venv, learns a bundled recording, draws and runs the live engine."""

import ast
import os
import shutil
import subprocess
import sys
import time
import tomllib
import venv
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

from primctl.live.netns import TEST_URL, in_namespace

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "python" / "primctl"
# Made by primctl's own build: the C++ extension and the LCM types lcm-gen writes.
BUILT_HERE = {"primctl", "primctl_msgs"}
# The wheel's build tree, kept between test runs (a rebuild is incremental: seconds instead of minutes).
WHEEL_BUILD_DIR = REPO / "build" / "wheel"


def pyproject():
    with open(REPO / "pyproject.toml", "rb") as handle:
        return tomllib.load(handle)["project"]


def imported_top_level_modules():
    """{module: first file importing it} over every import statement of python/primctl, wherever it stands."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split(".")[0], path.relative_to(REPO))
    return found


def normalized(name):
    return name.lower().replace("_", "-").replace(".", "-")


def test_every_package_the_code_imports_is_a_declared_dependency():
    declared = {normalized(Requirement(text).name) for text in pyproject()["dependencies"]}
    distributions = packages_distributions()
    third_party = {module: where for module, where in imported_top_level_modules().items()
                   if module not in sys.stdlib_module_names and module not in BUILT_HERE}
    assert {"numpy", "graphviz", "PIL", "OpenGL", "ruptures"} <= set(third_party)  # the scan sees them
    missing = []
    for module, where in sorted(third_party.items()):
        names = distributions.get(module)
        assert names, f"{module} (imported in {where}) is not installed in the test venv"
        if not declared & {normalized(n) for n in names}:
            missing.append(f"{module} ({'/'.join(names)}, imported in {where})")
    assert not missing, f"imported but not in pyproject's dependencies: {', '.join(missing)}"


def test_requires_python_excludes_versions_without_the_modules_the_code_imports():
    # tomllib is new in 3.11: an older Python must be refused by pip, not fail at the first import.
    assert "tomllib" in imported_top_level_modules()
    allowed = SpecifierSet(pyproject()["requires-python"])
    assert "3.10" not in allowed and "3.11" in allowed
    assert f"{sys.version_info.major}.{sys.version_info.minor}" in allowed


@pytest.fixture(scope="session")
def fresh_install(tmp_path_factory):
    """A new venv with only the wheel (built once per session, without build isolation: the build needs
    nothing fetched) and what pip installs for its declared dependencies. (bin folder, seconds to build,
    the wheel)."""
    folder = tmp_path_factory.mktemp("fresh-install")
    started = time.monotonic()
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-build-isolation", "--no-deps",
                            "-w", folder / "dist", REPO, f"-Cbuild-dir={WHEEL_BUILD_DIR}"],
                           capture_output=True, text=True, timeout=1800)
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    build_seconds = time.monotonic() - started
    wheel, = (folder / "dist").glob("primctl-*.whl")
    venv.EnvBuilder(with_pip=True).create(folder / "venv")
    bin_dir = folder / "venv" / "bin"
    installed = subprocess.run([bin_dir / "python", "-m", "pip", "install", "-q", wheel],
                               capture_output=True, text=True, timeout=1200)
    assert installed.returncode == 0, installed.stdout[-3000:] + installed.stderr[-3000:]
    return bin_dir, build_seconds, wheel


def fresh_environment():
    """The environment with nothing pointing into this checkout or the development venv."""
    environment = {k: v for k, v in os.environ.items()
                   if k not in ("PYTHONPATH", "PRIMCTL_PRIMD", "VIRTUAL_ENV", "PYTHONHOME")}
    dev_bin = str(Path(sys.executable).parent)
    environment["PATH"] = os.pathsep.join(p for p in environment.get("PATH", "").split(os.pathsep) if p != dev_bin)
    return environment


def run_fresh(bin_dir, *args, cwd, timeout=600):
    result = subprocess.run([str(a) for a in args], capture_output=True, text=True, cwd=cwd,
                            env=fresh_environment(), timeout=timeout)
    assert result.returncode == 0, f"{' '.join(map(str, args))} ({result.returncode}):\n" \
                                   f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return result


@pytest.mark.slow
def test_pip_install_gives_a_primctl_that_learns_draws_and_runs_the_engine(fresh_install, tmp_path):
    bin_dir, build_seconds, wheel = fresh_install
    print(f"wheel {wheel.name}: {wheel.stat().st_size / 1e6:.1f} MB, built in {build_seconds:.0f} s")
    assert not (WHEEL_BUILD_DIR / "benchmarks").exists(), "pip built the benchmarks"
    python = bin_dir / "python"
    run_fresh(bin_dir, python, "-m", "pip", "check", cwd=tmp_path)  # every dependency's own ones are met too
    site = run_fresh(bin_dir, python, "-c", "import primctl, sys; print(primctl.__file__)", cwd=tmp_path)
    assert site.stdout.strip().startswith(str(bin_dir.parent)), site.stdout  # the wheel's, not this checkout's
    # The package data: bundled recordings and their labels, real captures, the body model, the live view page.
    listing = run_fresh(bin_dir, python, "-c", "from primctl import data; import primctl.view as v, pathlib; "
                        "print(data.recording('13_29')); print(*data.label_files(), sep='\\n'); "
                        "print(*(data.capture(n) for n in data.REAL_CAPTURES), sep='\\n'); "
                        "print(*pathlib.Path(data.__file__).parent.glob('models/*'), sep='\\n'); "
                        "print(pathlib.Path(v.__file__).parent / 'live.html')", cwd=tmp_path).stdout.split()
    assert len(listing) >= 1 + 3 + 3 + 4
    for name in listing:
        assert name.startswith(str(bin_dir.parent)) and Path(name).is_file(), name
    recording = listing[0]

    # The README's main job, as a new user runs it first: the bundled recordings learned and evaluated.
    demo = run_fresh(bin_dir, bin_dir / "primctl", "demo", "--output", "demo", cwd=tmp_path)
    assert "primitives" in demo.stdout and "types learned" in demo.stdout, demo.stdout + demo.stderr
    assert (tmp_path / "demo" / "report.json").stat().st_size > 0
    learned = run_fresh(bin_dir, bin_dir / "primctl", "learn", recording, "--kb", "kb.sqlite", "--report", "r.json",
                        cwd=tmp_path)
    assert "primitives" in learned.stderr and (tmp_path / "r.json").stat().st_size > 0, learned.stderr
    run_fresh(bin_dir, bin_dir / "primctl", "show", "tree", "--kb", "demo/kb.sqlite", "-o", "tree.svg", cwd=tmp_path)
    assert "<svg" in (tmp_path / "tree.svg").read_text()
    run_fresh(bin_dir, bin_dir / "primctl", "show", "pose", f"{recording}@100", "-o", "pose.png", cwd=tmp_path)
    assert (tmp_path / "pose.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("start: needs root and unshare to keep LCM's multicast in a private network namespace")
    # The live engine (primd from the wheel) with the live view served, for a few seconds of the recording.
    started = subprocess.run(in_namespace(["timeout", "-s", "INT", "20", bin_dir / "primctl", "start", "--source",
                                           recording, "--url", TEST_URL, "--speed", "4", "--view-port", "0",
                                           "--quiet"]),
                             capture_output=True, text=True, cwd=tmp_path, env=fresh_environment(), timeout=120)
    assert started.returncode == 0, started.stdout[-3000:] + started.stderr[-3000:]
    session = [line for line in started.stdout.splitlines() if line.startswith("session:")]
    assert session and "engine exit 0" in session[0], started.stdout + started.stderr
