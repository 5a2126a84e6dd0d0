"""What primctl writes through the libraries that are the convention for it (issue 15): marker sets as TOML
through tomli-w (an f-string writer wrote names with quotes or backslashes as broken TOML), learn's progress
through tqdm (a bar on a terminal; plain lines in a log)."""

import io

import numpy as np
import pytest

from primctl import _core
from primctl.kinematics.markerset import read_marker_set, write_marker_set
from primctl.pipeline.runs import Progress


def test_a_marker_set_with_any_names_reads_back_as_written(tmp_path):
    names = ['L"KNE', "R\\ANK", "tête", "tab\there", "a'b"]
    markers = [_core.Marker(name, f"link {k} \"quoted\"", np.array([0.012345678, -0.4, 1e-7 * k]), 0.5 + k, 1.0 + k)
               for k, name in enumerate(names)]
    path = tmp_path / "set.toml"
    write_marker_set(markers, path, "two lines\nof comment")
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# two lines\n# of comment\n")
    read = read_marker_set(path)
    assert [m.name for m in read] == names
    assert [m.link for m in read] == [m.link for m in markers]
    for written, back in zip(markers, read):
        np.testing.assert_allclose(back.offset, np.round(written.offset, 5), atol=0)
        assert back.weight == written.weight and back.prior == written.prior
    assert "prior" not in text.split("[[marker]]")[1]  # the first marker's prior is the default 1.0: left out


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_in_a_log_is_plain_lines_at_most_every_few_seconds(monkeypatch):
    stream = io.StringIO()
    clock = iter([0.0, 0.1, 1.0, 2.0, 6.0, 7.0])
    monkeypatch.setattr("primctl.pipeline.runs.time.perf_counter", lambda: next(clock))
    progress = Progress("[1/1] 86_01", 1000, stream=stream)  # (started at 0.0)
    for done in (100, 200, 300, 900, 1000):  # at 0.1 (the first: shown), 1.0, 2.0, 6.0 (5 s later), 7.0 (the end)
        progress.update(done, "3 segments")
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3 and "\r" not in stream.getvalue(), lines
    assert lines[0].startswith("[1/1] 86_01: ") and "100/1000" in lines[0] and "3 segments" in lines[0]
    assert "900/1000" in lines[1] and "1000/1000" in lines[2]


def test_progress_on_a_terminal_is_tqdm_s_bar_on_that_stream():
    pytest.importorskip("tqdm")
    stream = _Terminal()
    progress = Progress("[1/2] 13_30", 500, stream=stream)
    progress.update(250, "2 segments")
    progress.update(500, "4 segments")
    text = stream.getvalue()
    assert "\r" in text and "500/500" in text and "4 segments" in text and "100%" in text
    assert progress.bar.n == 500  # (closed at the end: tqdm leaves the finished bar on its line)
