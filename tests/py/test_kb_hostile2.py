"""A researcher's knowledge bases, continued with what other tools write. Channels are matched into a knowledge base
by name (`lfemur.rx`), but the angles of a joint of two or three rotations are those of the order it turns them in:
the same motion written by an exporter of other rotation orders (an ASF of `dof rz ry rx`, a BVH of `CHANNELS 3
Xrotation Yrotation Zrotation`) gives other values under the same names. primctl learned such a take into a
knowledge base of CMU's orders without a word: its segments fell into new primitives instead of those of the same
motion (4 of 15 recognized, where the same take in the same orders has 15 of 16)."""

from __future__ import annotations

import hashlib

import pytest

from asf_orders import write_both
from conftest import run_primctl
from primctl.kb.store import open_knowledge_base


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    return write_both(tmp_path_factory.mktemp("orders"), frames=600)


def test_a_take_in_other_rotation_orders_is_refused_by_a_knowledge_base_of_cmu_s_naming_the_joint(tmp_path, both):
    xyz, zyx = both
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", xyz, "--kb", kb)
    before = _digest(kb)
    result = run_primctl("learn", zyx, "--kb", kb, check=False)
    assert result.returncode == 5, result.stderr
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith(f"primctl: {kb}: ") and str(zyx) in line, line
    assert "lowerback" in line and "XYZ there, ZYX in the recording" in line, line
    assert _digest(kb) == before
    # The other way round as well, and in one run without a knowledge base (one tree for both).
    other = tmp_path / "other.sqlite"
    run_primctl("learn", zyx, "--kb", other)
    result = run_primctl("learn", xyz, "--kb", other, check=False)
    assert result.returncode == 5 and "ZYX there, XYZ in the recording" in result.stderr, result.stderr
    result = run_primctl("learn", xyz, zyx, check=False)
    assert result.returncode == 3 and "lowerback" in result.stderr, result.stderr


def test_the_same_orders_continue_and_the_orders_are_recorded(tmp_path, both):
    xyz, zyx = both
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", zyx, "--kb", kb)
    run_primctl("learn", zyx, "--kb", kb)
    base = open_knowledge_base(kb)
    try:
        orders = base.meta("rotation_orders")
        assert len(base.sessions()) == 2
    finally:
        base.close()
    assert orders["lfemur"] == "ZYX" and orders["lowerback"] == "ZYX", orders


def _bvh(path, order: str) -> None:
    """A two-joint BVH whose joints list their rotations in `order` (e.g. "ZXY": CHANNELS Zrotation Xrotation
    Yrotation), moving enough to learn."""
    import math
    rotations = " ".join(f"{axis}rotation" for axis in order)
    rows = []
    for i in range(600):
        values = {"X": 30 * math.sin(i / 10), "Y": 20 * math.sin(i / 7), "Z": 10 * math.cos(i / 13)}
        turn = " ".join(f"{values[axis]:.3f}" for axis in order)
        rows.append(f"0 90 0 {turn} {turn}")
    path.write_text(f"""HIERARCHY
ROOT Hips
{{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition {rotations}
\tJOINT Spine
\t{{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 {rotations}
\t\tEnd Site
\t\t{{
\t\t\tOFFSET 0 10 0
\t\t}}
\t}}
}}
MOTION
Frames: 600
Frame Time: 0.0333333
""" + "\n".join(rows) + "\n")


def test_a_bvh_of_other_channel_orders_is_refused_by_a_knowledge_base_of_a_bvh(tmp_path):
    zxy, xyz = tmp_path / "zxy.bvh", tmp_path / "xyz.bvh"
    _bvh(zxy, "ZXY")
    _bvh(xyz, "XYZ")
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", zxy, "--kb", kb)
    before = _digest(kb)
    result = run_primctl("learn", xyz, "--kb", kb, check=False)
    assert result.returncode == 5, result.stderr
    assert "Spine" in result.stderr and "YXZ" in result.stderr and "ZYX" in result.stderr, result.stderr
    assert _digest(kb) == before
    run_primctl("learn", zxy, "--kb", kb)  # the same orders: continued


def test_a_damaged_record_of_the_rotation_orders_is_said_and_left_untouched(tmp_path, both):
    import sqlite3
    xyz, _ = both
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", xyz, "--kb", kb)
    with sqlite3.connect(kb) as db:
        db.execute("UPDATE meta SET value = '[1, 2]' WHERE key = 'rotation_orders'")
    db.close()
    before = _digest(kb)
    result = run_primctl("learn", xyz, "--kb", kb, check=False)
    assert result.returncode == 5, result.stderr
    assert "damaged" in result.stderr and "rotation_orders" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr and _digest(kb) == before


def _runnable_by_others() -> bool:
    """Whether another user can run this interpreter: every folder on its real path searchable by others (a venv
    made from an interpreter in root's home, pyenv's, is not)."""
    import os
    import sys
    path = os.path.realpath(sys.executable)
    if not os.stat(path).st_mode & 0o001:
        return False
    folder = os.path.dirname(path)
    while folder != os.path.dirname(folder):
        if not os.stat(folder).st_mode & 0o001:
            return False
        folder = os.path.dirname(folder)
    return True


OTHER_USERS = "runs primctl as two other users: as root, with an interpreter they can run"


def _as_user(uid: int, folder, *args):
    """primctl run as another user (uid, its own group), as a colleague in a shared lab folder would."""
    import os
    import subprocess
    import sys
    env = dict(os.environ, HOME=str(folder), XDG_STATE_HOME=str(folder / f"state{uid}"))
    return subprocess.run([sys.executable, "-m", "primctl.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=folder, env=env, user=uid, group=uid, extra_groups=[])


OWNER, COLLEAGUE = 1001, 65534


@pytest.fixture
def shared_folder(both):
    """(folder, take, kb): a folder every user may write (a shared lab folder) with a take of `both` copied into it
    and a knowledge base the owner (uid OWNER) learned it into."""
    import shutil
    import tempfile
    from pathlib import Path
    xyz, _ = both
    folder = Path(tempfile.mkdtemp(prefix="primctl-shared-"))
    try:
        folder.chmod(0o777)
        take = folder / "take"
        shutil.copytree(xyz.parent, take)
        kb = folder / "kb.sqlite"
        result = _as_user(OWNER, folder, "learn", take / xyz.name, "--kb", kb)
        assert result.returncode == 0, result.stderr
        yield folder, take / xyz.name, kb
    finally:
        shutil.rmtree(folder)


@pytest.mark.skipif(__import__("os").geteuid() != 0 or not _runnable_by_others(), reason=OTHER_USERS)
def test_a_colleague_reading_a_knowledge_base_leaves_nothing_that_stops_its_owner_learning(shared_folder):
    # Another user's `kb info` of a knowledge base they cannot write (in a folder they can: a shared lab folder)
    # left kb.sqlite-wal and kb.sqlite-shm beside it, theirs, which SQLite made for its read-only connection; the
    # owner's next learn was refused: "kb.sqlite: read-only (attempt to write a readonly database)".
    import os
    folder, take, kb = shared_folder
    listed = sorted(p.name for p in folder.iterdir())
    result = _as_user(COLLEAGUE, folder, "kb", "info", kb)
    assert result.returncode == 0 and "sessions:" in result.stdout, result.stderr
    assert sorted(p.name for p in folder.iterdir() if not p.name.startswith("state")) == listed
    result = _as_user(OWNER, folder, "learn", take, "--kb", kb)
    assert result.returncode == 0, result.stderr
    assert len(open_knowledge_base(kb).sessions()) == 2
    assert os.stat(kb).st_uid == OWNER


@pytest.mark.skipif(__import__("os").geteuid() != 0 or not _runnable_by_others(), reason=OTHER_USERS)
def test_journal_files_another_user_left_are_named_with_what_to_do(shared_folder):
    # What an older primctl's reader (or the sqlite3 shell) of another user leaves: the owner's learn said only
    # "kb.sqlite: read-only (attempt to write a readonly database)" of a file it can write.
    import subprocess
    import sys
    folder, take, kb = shared_folder
    read = (f"import sqlite3; db = sqlite3.connect('file:{kb}?mode=ro', uri=True); "
            f"db.execute('SELECT COUNT(*) FROM meta').fetchone(); db.close()")
    subprocess.run([sys.executable, "-c", read], check=True, user=COLLEAGUE, group=COLLEAGUE, extra_groups=[])
    assert (folder / "kb.sqlite-shm").exists() and (folder / "kb.sqlite-wal").stat().st_size == 0
    before = _digest(kb)
    result = _as_user(OWNER, folder, "learn", take, "--kb", kb)
    assert result.returncode == 5, result.stderr
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith(f"primctl: {kb}: ") and "kb.sqlite-wal" in line and "uid 65534" in line, line
    assert "remove" in line and "nothing is lost" in line, line
    assert _digest(kb) == before
    (folder / "kb.sqlite-wal").unlink()
    (folder / "kb.sqlite-shm").unlink()
    assert _as_user(OWNER, folder, "learn", take, "--kb", kb).returncode == 0


def test_show_primitive_draws_a_knowledge_base_first_learned_from_an_amc_without_its_asf(tmp_path):
    # The bundled 13_29 has no 13.asf beside it: read without its skeleton, its channels are numbered
    # (lowerback.0), and a knowledge base it began records them so. generate -o .bvh and the live view name them
    # as the CMU skeleton's dofs; show primitive refused: "its channels (lowerback.0, ...) are not joints of the
    # body model .../86.asf" (exit 3).
    from primctl import data
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", data.recording("13_29"), "--kb", kb)
    base = open_knowledge_base(kb)
    try:
        assert base.meta("channels")[0] == "lowerback.0"
    finally:
        base.close()
    info = run_primctl("kb", "info", kb).stdout
    leaf = next(int(line.split("*")[1].split(":")[0]) for line in info.splitlines() if line.strip().startswith("*"))
    picture = tmp_path / "primitive.png"
    result = run_primctl("show", "primitive", leaf, "--kb", kb, "-o", picture, check=False)
    assert result.returncode == 0, result.stderr
    assert picture.stat().st_size > 1000


@pytest.mark.skipif(not __import__("os").path.exists("/dev/full"), reason="needs /dev/full")
def test_an_output_device_that_is_full_is_named(tmp_path, both):
    # A device is written in place (not replaced by a file); a write to it that fails (a full disk behind
    # /dev/stdout, /dev/full) said only "primctl: No space left on device (the disk is full: ...)", naming no file.
    xyz, _ = both
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", xyz, "--kb", kb)
    for args in (("kb", "report", kb, "-o", "/dev/full"), ("learn", xyz, "--kb", kb, "--report", "/dev/full"),
                 ("segment", xyz, "--report", "/dev/full")):
        result = run_primctl(*args, check=False)
        assert result.returncode == 7, (args, result.stderr)
        line = result.stderr.strip().splitlines()[-1]
        assert line.startswith("primctl: /dev/full: cannot be written (No space left on device)"), (args, line)


def test_a_knowledge_base_named_with_a_trailing_slash_is_refused_as_a_folder_s_name(tmp_path, both):
    # `--kb kb.sqlite/` (a knowledge base there): the checks took it for missing, SQLite opened kb.sqlite, and the
    # writer's making of new tables failed: "kb.sqlite/: cannot be made: table meta already exists; nothing was
    # left there" (exit 5). `--kb new/` made a knowledge base file named new.
    xyz, _ = both
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", xyz, "--kb", kb)
    before = _digest(kb)
    for args in (("learn", xyz, "--kb", f"{kb}/"), ("kb", "info", f"{kb}/")):
        result = run_primctl(*args, check=False)
        assert result.returncode == 5, (args, result.stderr)
        assert f"{kb} is one, name it without the '/'" in result.stderr, (args, result.stderr)
    assert run_primctl("kb", "name", f"{kb}/", "1", "x", check=False).returncode == 5
    assert _digest(kb) == before
    result = run_primctl("learn", xyz, "--kb", f"{tmp_path}/new/", check=False)
    assert result.returncode == 5 and "a knowledge base is a file" in result.stderr, result.stderr
    assert not (tmp_path / "new").exists()


def test_a_knowledge_base_another_program_holds_locked_is_said_to_be_in_use_not_unusable(tmp_path, both):
    # A program that is not primctl (the sqlite3 shell in a transaction, a backup) holding the file's lock:
    # learn said "kb.sqlite: not a usable knowledge base (database is locked); left untouched", as of a damaged file.
    import subprocess
    import sys
    xyz, _ = both
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", xyz, "--kb", kb)
    before = _digest(kb)
    holder = subprocess.Popen([sys.executable, "-c", f"import sqlite3, sys, time; db = sqlite3.connect({str(kb)!r}, "
                               f"isolation_level=None); db.execute('BEGIN EXCLUSIVE'); print('held', flush=True); "
                               f"sys.stdin.read()"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        result = run_primctl("learn", xyz, "--kb", kb, check=False)
    finally:
        holder.communicate("")
    assert result.returncode == 5, result.stderr
    line = result.stderr.strip().splitlines()[-1]
    assert "in use by another program" in line and "locked" in line and "not a usable" not in line, line
    assert _digest(kb) == before
    run_primctl("learn", xyz, "--kb", kb)  # once it lets go


def test_asf_given_with_no_amc_file_is_refused_not_ignored(tmp_path):
    # `learn take.bvh --asf 86.asf` learned the BVH on its own skeleton and said nothing of --asf, where every
    # other option that would change nothing (--frame-rate with a BVH, --noise-mm without --virtual-markers, ...)
    # is refused.
    from primctl import data
    take = tmp_path / "take.bvh"
    _bvh(take, "ZXY")
    asf = data.CMU / "86.asf"
    for args in (("learn", take, "--asf", asf), ("segment", take, "--asf", asf, "--report", tmp_path / "s.json"),
                 ("retarget", take, "--asf", asf, "--robot", "g1", "-o", tmp_path / "g1.csv")):
        result = run_primctl(*args, check=False)
        assert result.returncode == 2, (args, result.stderr)
        assert result.stderr.startswith("primctl: --asf: the skeleton of AMC files") and "take.bvh" in result.stderr, \
            (args, result.stderr)
    assert not (tmp_path / "s.json").exists() and not (tmp_path / "g1.csv").exists()


def test_generate_bvh_of_a_bvh_knowledge_base_whose_file_is_gone_is_refused_not_written_on_cmu_s_skeleton(tmp_path):
    # The skeleton a BVH knowledge base's motion is written on is read from the BVH file it learned; with that file
    # moved away, generate -o .bvh (and sequence --export .bvh) fell back to CMU's 86.asf, none of whose bones the
    # motion turns: a file of CMU's skeleton standing still, "wrote x.bvh: primitive 1 ... on the skeleton of
    # 86.asf", exit 0 (show primitive refuses it, exit 3).
    take = tmp_path / "take.bvh"
    _bvh(take, "ZXY")
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", take, "--kb", kb)
    info = run_primctl("kb", "info", kb).stdout
    leaf = next(int(line.split("*")[1].split(":")[0]) for line in info.splitlines() if line.strip().startswith("*"))
    assert run_primctl("generate", "--kb", kb, "--primitive", leaf, "-o", tmp_path / "here.bvh").returncode == 0
    assert "JOINT Spine" in (tmp_path / "here.bvh").read_text()
    take.rename(tmp_path / "moved.bvh")
    out = tmp_path / "gone.bvh"
    for args in (("generate", "--kb", kb, "--primitive", leaf, "-o", out),
                 ("sequence", "--kb", kb, "--from", leaf, "--sample", "1", "--export", out)):
        result = run_primctl(*args, check=False)
        assert result.returncode == 3, (args, result.stderr)
        assert "Spine" in result.stderr and "86.asf" in result.stderr and str(take) in result.stderr, result.stderr
        assert not out.exists()
    assert run_primctl("generate", "--kb", kb, "--primitive", leaf, "-o", tmp_path / "gone.csv").returncode == 0


def test_a_knowledge_base_of_two_names_hard_links_is_not_written(tmp_path, both):
    # SQLite keeps a database's journal beside it by its name: through two names of one file (ln, cp -l) two
    # writers held two locks (the lock is by name too) and wrote two journals, and the knowledge base was damaged
    # ("On tree page 316 cell 0: 2nd reference to page 376"), everything it held unreadable. A writer now refuses a
    # knowledge base of more than one name; a reader reads it.
    import os
    xyz, zyx = both
    kb, other = tmp_path / "kb.sqlite", tmp_path / "other.sqlite"
    run_primctl("learn", xyz, "--kb", kb)
    os.link(kb, other)
    before = _digest(kb)
    for name in (kb, other):
        result = run_primctl("learn", xyz, "--kb", name, check=False)
        assert result.returncode == 5, result.stderr
        line = result.stderr.strip().splitlines()[-1]
        assert line.startswith(f"primctl: {name}: ") and "2 names" in line and "hard link" in line, line
        assert "sessions:" in run_primctl("kb", "info", name).stdout
    assert _digest(kb) == before
    other.unlink()
    run_primctl("learn", xyz, "--kb", kb)


def test_start_refuses_a_take_in_other_rotation_orders_before_the_engine_learns_it(tmp_path, both):
    # The live session checks the stream against the knowledge base as learn does (live/controller.py).
    import os
    import shutil
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        pytest.skip("needs root and unshare for a private network namespace (--isolated)")
    xyz, zyx = both
    kb = tmp_path / "kb.sqlite"
    run_primctl("learn", xyz, "--kb", kb)
    before = _digest(kb)
    result = run_primctl("start", "--isolated", "--no-view", "--quiet", "--speed", "0", "--source", zyx, "--kb", kb,
                         check=False)
    assert result.returncode == 5, result.stdout + result.stderr
    assert "lowerback" in result.stderr and "XYZ there, ZYX in the recording" in result.stderr, result.stderr
    assert _digest(kb) == before
    result = run_primctl("start", "--isolated", "--no-view", "--quiet", "--speed", "0", "--source", xyz, "--kb", kb)
    assert "segments saved in" in result.stdout + result.stderr
