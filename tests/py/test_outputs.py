"""Outputs appear whole or not at all, never over an input: atomic_output (a temporary file beside the
destination, renamed over it when complete) and the refusal of an output that is one of a command's inputs."""

import json
import os
import shutil
import signal
import stat
import subprocess

import pytest
from conftest import REPO, run_primctl

from primctl import data
from primctl.outputs import OutputError, atomic_output, overlapping, same_file

PRIMCTL = str(REPO / ".venv" / "bin" / "primctl")

TINY_ASF = """:units
  length 1
  angle deg
:root
  order TX TY TZ RX RY RZ
  axis XYZ
  position 0 0 0
  orientation 0 0 0
:bonedata
  begin
    id 1
    name lfemur
    direction 0 -1 0
    length 5
    axis 0 0 0 XYZ
    dof rx ry rz
  end
:hierarchy
  begin
    root lfemur
  end
"""


def _listing(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


# -- the helper


def test_an_output_appears_only_when_complete(tmp_path):
    out = tmp_path / "out.txt"
    with atomic_output(out) as handle:
        handle.write("first")
        handle.flush()
        assert not out.exists()  # not under its name while being written
        assert len(list(tmp_path.iterdir())) == 1
    assert out.read_text() == "first" and _listing(tmp_path) == ["out.txt"]
    out.chmod(0o640)
    with atomic_output(out, "wb") as handle:
        handle.write(b"second")
    assert out.read_bytes() == b"second" and _listing(tmp_path) == ["out.txt"]
    assert stat.S_IMODE(out.stat().st_mode) == 0o640  # the file it replaced kept its permissions


def test_a_failure_leaves_an_existing_output_untouched_and_nothing_else(tmp_path):
    out = tmp_path / "out.txt"
    out.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_output(out) as handle:
            handle.write("half of the new")
            raise RuntimeError("the work failed")
    assert out.read_text() == "old" and _listing(tmp_path) == ["out.txt"]
    with pytest.raises(KeyboardInterrupt):  # Ctrl-C too
        with atomic_output(tmp_path / "new" / "deeper" / "out.txt") as handle:
            raise KeyboardInterrupt
    assert _listing(tmp_path) == ["out.txt"]  # neither the file nor the folders made for it


def test_a_writer_that_opens_the_file_by_name_gets_a_temporary_name_with_the_extension(tmp_path):
    from PIL import Image

    out = tmp_path / "picture.png"
    with atomic_output(out, None) as temporary:
        assert os.path.dirname(temporary) == str(tmp_path) and temporary.endswith(".png")
        Image.new("RGB", (4, 4)).save(temporary)  # PIL picks the format from the name
    assert Image.open(out).size == (4, 4) and _listing(tmp_path) == ["picture.png"]


def test_a_symbolic_link_as_output_has_its_target_replaced(tmp_path):
    target, link = tmp_path / "target.txt", tmp_path / "link.txt"
    target.write_text("old")
    link.symlink_to(target)
    with atomic_output(link) as handle:
        handle.write("new")
    assert link.is_symlink() and target.read_text() == "new"


def test_a_device_or_a_fifo_as_output_is_written_to_not_replaced(tmp_path, cmu):
    # `--report /dev/null` as root replaced /dev/null by a regular file (and a FIFO by a file no reader saw).
    import threading

    fifo = tmp_path / "report.fifo"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()), daemon=True)
    reader.start()
    run_primctl("segment", cmu / "86_01.amc.gz", "--report", fifo)
    reader.join(timeout=60)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert received and json.loads(received[0])["segments"]
    if os.geteuid() == 0:  # a null device of this test's own (never the machine's /dev/null)
        null = tmp_path / "null"
        os.mknod(null, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        run_primctl("segment", cmu / "86_01.amc.gz", "--report", null)
        assert stat.S_ISCHR(os.stat(null).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == (["null", "report.fifo"] if os.geteuid() == 0
                                                           else ["report.fifo"])
    with pytest.raises(OutputError, match="it is a folder") as refused:
        with atomic_output(tmp_path) as handle:
            handle.write("x")
    assert "that file" not in str(refused.value)  # (a folder was called a file)


def test_dev_stdout_into_a_pipe_is_written(cmu):
    # `--report /dev/stdout | head` exited 7: the link was followed to /proc/<pid>/fd/pipe:[N], which is no path.
    result = subprocess.run([str(REPO / ".venv" / "bin" / "primctl"), "segment", str(cmu / "13_30.amc.gz"),
                             "--report", "/dev/stdout"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["segments"]


def test_an_output_that_cannot_be_written_is_an_error_naming_it(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match=f"{blocker / 'out.json'}: cannot be written"):
        with atomic_output(blocker / "out.json") as handle:
            handle.write("never")
    assert _listing(tmp_path) == ["a-file"]


def test_same_file_sees_through_links_and_spellings(tmp_path):
    a = tmp_path / "a.amc"
    a.write_text("x")
    (tmp_path / "sub").mkdir()
    os.link(a, tmp_path / "hard.amc")
    (tmp_path / "soft.amc").symlink_to(a)
    assert same_file(a, tmp_path / "sub" / ".." / "a.amc")
    assert same_file(a, tmp_path / "hard.amc") and same_file(tmp_path / "soft.amc", a)
    assert same_file(tmp_path / "new.json", tmp_path / "sub" / ".." / "new.json")  # neither exists yet
    assert not same_file(a, tmp_path / "b.amc")
    assert overlapping([("recording", a)], [("--report", tmp_path / "r.json")]) is None
    assert overlapping([("recording", a)], [("--report", tmp_path / "soft.amc")])[4] == "input"
    assert overlapping([], [("-o", tmp_path / "m"), ("--markers", tmp_path / "m")])[4] == "output"


# -- the commands


def test_an_output_that_is_an_input_is_refused_before_any_work(tmp_path):
    recording = tmp_path / "86_01.amc.gz"
    shutil.copy(data.recording("86_01"), recording)
    before = recording.read_bytes()
    os.symlink(recording, tmp_path / "alias.json")
    for output in (recording, tmp_path / "alias.json", tmp_path / "." / "86_01.amc.gz"):
        for command in (["learn", recording, "--report", output], ["segment", recording, "--report", output]):
            result = run_primctl(*command, check=False)
            assert result.returncode not in (0, 1), result.stderr  # refused, not a crash
            message = result.stderr.strip()
            assert message.count("\n") == 0 and "--report" in message and "input" in message, message
            assert recording.read_bytes() == before
    kb = tmp_path / "kb.sqlite"
    refused = run_primctl("learn", recording, "--kb", kb, "--report", kb, check=False)
    assert refused.returncode not in (0, 1) and "--kb" in refused.stderr and not kb.exists()
    run_primctl("learn", recording, "--kb", kb)
    kb_before = kb.read_bytes()
    for command in (["kb", "report", kb, "-o", kb], ["generate", "--kb", kb, "--primitive", 1, "-o", kb],
                    ["show", "tree", "--kb", kb, "-o", kb]):
        result = run_primctl(*command, check=False)
        assert result.returncode not in (0, 1) and str(kb) in result.stderr, result.stderr
    assert kb.read_bytes() == kb_before
    asf = tmp_path / "86.asf"
    shutil.copy(data.CMU / "86.asf", asf)
    for command in (["model", "from-asf", asf, "-o", asf], ["model", "from-asf", asf, "-o", tmp_path / "m.urdf",
                                                            "--markers", tmp_path / "m.urdf"]):
        result = run_primctl(*command, check=False)
        assert result.returncode not in (0, 1), result.stderr
    assert asf.read_text() == (data.CMU / "86.asf").read_text() and not (tmp_path / "m.urdf").exists()


def test_model_from_a_skeleton_it_cannot_convert_leaves_the_old_output_untouched(tmp_path):
    asf, urdf = tmp_path / "tiny.asf", tmp_path / "model.urdf"
    asf.write_text(TINY_ASF)  # reads fine, but has none of the bones the marker set is placed on
    urdf.write_text("<robot name='the old one'/>")
    result = run_primctl("model", "from-asf", asf, "-o", urdf, "--markers", tmp_path / "markers.toml", check=False)
    # An input error naming the file and the missing bone (a missing bone was an internal error, exit 70).
    assert result.returncode == 3, result.stderr
    assert f"{asf}: has no bone 'lhipjoint'" in result.stderr
    assert urdf.read_text() == "<robot name='the old one'/>"
    assert _listing(tmp_path) == ["model.urdf", "tiny.asf"]


def test_outputs_written_before_a_failure_are_whole_and_nothing_half_written_is_left(tmp_path, cmu):
    out = tmp_path / "out"
    run_primctl("segment", cmu / "13_30.amc.gz", "--report", out / "seg.json")
    run_primctl("model", "from-asf", cmu / "86.asf", "-o", out / "m.urdf", "--markers", out / "m.toml")
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", cmu / "13_30.amc.gz", "--kb", kb, "--report", out / "learn.json")
    run_primctl("generate", "--kb", kb, "--primitive", 1, "-o", out / "p1.csv")
    run_primctl("kb", "report", kb, "-o", out / "all.json")
    run_primctl("show", "tree", "--kb", kb, "-o", out / "tree.svg")
    assert _listing(out) == ["all.json", "learn.json", "m.toml", "m.urdf", "p1.csv", "seg.json", "tree.svg"]
    failed = run_primctl("generate", "--kb", kb, "--primitive", 999, "-o", out / "p999.csv", check=False)
    assert failed.returncode != 0 and "no primitive 999" in failed.stderr
    assert "p999.csv" not in _listing(out)


def _can_unshare_mounts() -> bool:
    return os.geteuid() == 0 and shutil.which("unshare") is not None and \
        subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _can_unshare_mounts(), reason="needs root and a mount namespace for a small file system")
def test_an_output_onto_a_full_disk_leaves_the_old_file_untouched_and_no_temporary_file(tmp_path, cmu):
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", cmu / "13_30.amc.gz", "--kb", kb)
    disk, kept = tmp_path / "disk", tmp_path / "kept"
    disk.mkdir()
    kept.mkdir()
    # A file system of two pages, full with an old CSV and an old report; a generated motion and a report are
    # written over them.
    script = ('mount -t tmpfs -o size=8k tmpfs "$0" && echo old > "$0/p1.csv" && echo old > "$0/r.json" && '
              '"$1" generate --kb "$2" --primitive 1 -o "$0/p1.csv" 2> "$3/generate.err"; echo $? > "$3/generate.rc"; '
              '"$1" kb report "$2" -o "$0/r.json" 2> "$3/report.err"; echo $? > "$3/report.rc"; '
              'ls -A "$0" > "$3/listing"; cp "$0/p1.csv" "$0/r.json" "$3/"')
    subprocess.run(["unshare", "-m", "sh", "-c", script, str(disk), PRIMCTL, str(kb), str(kept)], check=True)
    for name in ("generate", "report"):
        assert (kept / f"{name}.rc").read_text().strip() != "0", (kept / f"{name}.err").read_text()
        assert f"{disk}/{'p1.csv' if name == 'generate' else 'r.json'}: cannot be written" in \
            (kept / f"{name}.err").read_text()
    assert (kept / "listing").read_text().split() == ["p1.csv", "r.json"]
    assert (kept / "p1.csv").read_text() == "old\n" and (kept / "r.json").read_text() == "old\n"


def test_a_recording_stopped_by_ctrl_c_is_kept_under_its_name(tmp_path):
    if shutil.which("unshare") is None or os.geteuid() != 0:
        pytest.skip("LCM over UDP multicast is kept inside a private network namespace here (needs root)")
    mcap = tmp_path / "session.mcap"
    url = "udpm://239.255.76.67:7667?ttl=0"
    script = ("ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; "
              f"exec {PRIMCTL} record -o {mcap} --url '{url}'")
    recorder = subprocess.Popen(["unshare", "-n", "sh", "-c", script], stderr=subprocess.PIPE, text=True)
    try:
        line = recorder.stderr.readline()  # it says so once it records
        assert "recording every channel" in line, line
        assert not mcap.exists()  # being written under a temporary name
        recorder.send_signal(signal.SIGINT)
        _, rest = recorder.communicate(timeout=60)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    assert recorder.returncode == 0, rest
    assert f"wrote {mcap}" in rest and _listing(tmp_path) == ["session.mcap"]
    from mcap.reader import make_reader
    with open(mcap, "rb") as handle:
        assert make_reader(handle).get_summary() is not None  # a complete MCAP file
