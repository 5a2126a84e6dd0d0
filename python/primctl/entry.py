"""The `primctl` command's entry point ([project.scripts] in pyproject.toml). It imports nothing but the standard
library before it stands guard: the command line's modules (numpy, the C++ core, ...) take a few tenths of a
second to import, and a Ctrl-C arriving meanwhile (which, raised inside an extension module's initialisation,
would surface as an ImportError with its traceback) is held until they are imported, then ends the command
quietly, "primctl: interrupted" and exit status 130, as one arriving while the command runs does (cli.main
handles those). The command's own modules, imported once the command line is parsed, are imported under the same
guard (interrupts_held): some libraries import theirs inside `except BaseException` (trimesh around scipy), which
would take a Ctrl-C for a missing module and go on. SIGTERM is held and ends the command the same way."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

EXIT_INTERRUPTED = 130  # (cli.EXIT_INTERRUPTED: cli cannot be imported before the guard is up)


def _interrupted() -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C while this is said: once is enough
    try:
        print("primctl: interrupted", file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass
    return EXIT_INTERRUPTED


@contextlib.contextmanager
def interrupts_held():
    """Holds a Ctrl-C (SIGINT) or a SIGTERM while the block runs (imports), then raises KeyboardInterrupt once it
    is done. A signal that is ignored (SIGINT in a job started in the background by a script) stays ignored; off
    the main thread it changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = []
    previous = {signum: signal.signal(signum, lambda *_: held.append(True))
                for signum in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(signum) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if held:
        raise KeyboardInterrupt


def main() -> int:
    # SIGTERM (`kill`, `timeout`, a batch scheduler) ends a command as Ctrl-C does, from the start: without a
    # handler until the command's own, it ended `primctl start` in its first second silently, status 143.
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        with interrupts_held():
            from primctl.cli import main as run_command
        return run_command()
    except KeyboardInterrupt:  # held during the imports, or arriving before cli.main has its own guard up
        return _interrupted()


if __name__ == "__main__":  # (python -m primctl.entry: the command line with the guard, as the console script)
    sys.exit(main())
