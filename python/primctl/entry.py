"""The `primctl` command's entry point ([project.scripts] in pyproject.toml). It imports nothing but the standard
library before it stands guard: the command line's modules (numpy, the C++ core, ...) take a few tenths of a
second to import, and a Ctrl-C arriving meanwhile (which, raised inside an extension module's initialisation,
would surface as an ImportError with its traceback) is held until they are imported, then ends the command
quietly, "primctl: interrupted" and exit status 130, as one arriving while the command runs does (cli.main
handles those)."""

from __future__ import annotations

import signal
import sys

EXIT_INTERRUPTED = 130  # (cli.EXIT_INTERRUPTED: cli cannot be imported before the guard is up)


def _interrupted() -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C while this is said: once is enough
    try:
        print("primctl: interrupted", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass
    return EXIT_INTERRUPTED


def main() -> int:
    held = []
    previous = signal.signal(signal.SIGINT, lambda *_: held.append(True))
    try:
        from primctl.cli import main as run_command
    finally:
        signal.signal(signal.SIGINT, previous)
    if held:
        return _interrupted()
    try:
        return run_command()
    except KeyboardInterrupt:  # one arriving before cli.main has its own guard up
        return _interrupted()
