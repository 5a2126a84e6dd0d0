"""primd, the engine, as a supervised child process: the one way primctl starts it (the live controller, the
benchmarks and the tests). Its configuration is written to a file of its own, its stderr read line by line
(handed to `on_line`, the last lines kept for a report when it fails), its death noticed by `alive()`."""

from __future__ import annotations

import collections
import os
import signal
import subprocess
import tempfile
import threading

from primctl.live.engine_config import primd_executable


class EngineError(RuntimeError):
    """The engine process could not be started or died."""


class EngineProcess:
    def __init__(self, config_text: str, on_line=None, kept_lines: int = 20):
        """Starts primd with the configuration `config_text` (primctl.live.engine_config.engine_config_text and any
        extra lines). on_line(text) is called from a reader thread for each line primd writes on stderr."""
        self.on_line = on_line
        self.lines = collections.deque(maxlen=kept_lines)
        self.folder = tempfile.TemporaryDirectory(prefix="primd-")
        self.config_path = os.path.join(self.folder.name, "primd.conf")
        with open(self.config_path, "w") as handle:
            handle.write(config_text)
        self.process = subprocess.Popen([primd_executable(), self.config_path], stdin=subprocess.DEVNULL,
                                        stderr=subprocess.PIPE, text=True, errors="replace")
        self.reader = threading.Thread(target=self._read, name="primd-stderr", daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.process.stderr:
            line = line.rstrip("\n")
            self.lines.append(line)
            if self.on_line is not None:
                self.on_line(line)

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process.poll() is None

    def how_it_ended(self) -> str:
        code = self.process.poll()
        if code is None:
            return "still running"
        if code < 0:
            try:
                return f"killed by signal {-code} ({signal.Signals(-code).name})"
            except ValueError:
                return f"killed by signal {-code}"
        return f"exit code {code}"

    def last_words(self) -> str:
        """The last lines primd wrote on stderr, on one line."""
        self.reader.join(timeout=1.0)
        return " | ".join(self.lines) if self.lines else "nothing on stderr"

    def stderr_text(self) -> str:
        """The lines kept, as primd wrote them (after it stopped: all of them, up to kept_lines)."""
        self.reader.join(timeout=2.0)
        return "".join(line + "\n" for line in self.lines)

    def stop(self, timeout: float = 30.0) -> int:
        """Waits for primd to stop (killing it after `timeout` seconds); returns its exit status."""
        try:
            code = self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            code = self.process.wait()
        self.reader.join(timeout=2.0)
        self.folder.cleanup()
        return code

    def terminate(self, timeout: float = 30.0) -> int:
        """SIGTERM (primd stops cleanly after its last segment), then stop()."""
        if self.alive():
            self.process.terminate()
        return self.stop(timeout)
