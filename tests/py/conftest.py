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


def listen_and_replay(cwd, listen, replay, timeout: float = 300.0):
    """Inside a private network namespace (the caller checks it can make one): `primctl start --source lcm
    LISTEN...` in the background, `primctl replay REPLAY...` once it says it listens (its engine is up: not
    with --quiet, which hides that), then Ctrl-C to the listener. The result's stdout is replay's, "listener exit N",
    then the listener's output (stdout and stderr)."""
    from primctl.live.netns import in_namespace

    primctl = f"{sys.executable} -m primctl.cli"
    script = f"""
{primctl} start --source lcm {' '.join(map(str, listen))} > listen.out 2>&1 &
LISTENER=$!
for i in $(seq 600); do grep -q "listening for" listen.out && break; sleep 0.1; done
{primctl} replay {' '.join(map(str, replay))}
sleep 2
kill -INT $LISTENER
wait $LISTENER
echo "listener exit $?"
cat listen.out
"""
    return subprocess.run(in_namespace(["sh", "-c", script]), capture_output=True, text=True, timeout=timeout,
                          cwd=cwd)


# A page watching a session, as the browser's: it opens the live view's event stream (the view draws only while one
# is open) and reads it until the session ends.
PAGE = """
import sys, time, urllib.request
deadline = time.time() + 120
while True:
    try:
        stream = urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/events", timeout=30)
        break
    except OSError:
        if time.time() > deadline:
            sys.exit("no live view came up")
        time.sleep(0.2)
try:
    while stream.readline():
        pass
except OSError:
    pass
"""


def start_with_a_page(cwd, arguments, port: int = 8765, timeout: float = 300.0):
    """Inside a private network namespace (the caller checks it can make one): `primctl start ARGUMENTS...
    --view-port PORT` with a page open on its live view the whole session. The result's stdout is start's."""
    import shlex

    from primctl.live.netns import in_namespace

    command = " ".join(shlex.quote(str(a)) for a in [sys.executable, "-m", "primctl.cli", "start", *arguments,
                                                      "--view-port", port])
    script = (f"{command} > start.out 2>&1 & START=$!; {shlex.quote(sys.executable)} -c {shlex.quote(PAGE)} {port}; "
              "wait $START; STATUS=$?; cat start.out; exit $STATUS")
    return subprocess.run(in_namespace(["sh", "-c", script]), capture_output=True, text=True, timeout=timeout,
                          cwd=cwd)


def written_z_up(text: str) -> str:
    """A Y-up BVH file written Z up as 3ds Max or Blender write theirs: offsets and positions (x, y, z) -> (x, -z, y);
    a rotation about y is one about z, one about z one about -y, so each channel is renamed and a z one negated,
    each value staying in its column (its joint's rotation in the file's axes, the same Euler sequence)."""
    out, kinds, motion = [], [], False
    for line in text.splitlines():
        words = line.split()
        pad = line[:len(line) - len(line.lstrip())]
        if words and words[0] == "OFFSET":
            x, y, z = (float(v) for v in words[1:])
            line = f"{pad}OFFSET {x:.6f} {-z:.6f} {y:.6f}"
        elif words and words[0] == "CHANNELS":
            kinds += words[2:]
            line = pad + " ".join(words[:2] + [{"Y": "Z", "Z": "Y"}.get(k[0], k[0]) + k[1:] for k in words[2:]])
        elif words and words[0] == "MOTION":
            motion = True
        elif motion and len(words) == len(kinds):
            line = " ".join(f"{-float(v) if k[0] == 'Z' else float(v):.6f}" for v, k in zip(words, kinds))
        out.append(line)
    return "\n".join(out) + "\n"


def pytest_collection_modifyitems(config, items):
    """The slow tests first, so that with -n 2 the others run beside them instead of after them."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
