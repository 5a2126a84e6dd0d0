"""The knowledge base: what primctl has learned, persisted in SQLite (stdlib sqlite3).

One file holds the primitive tree (nodes with their group HMMs, pools and members), the exemplar segments
(their data and HMMs), the primitive graph, the history of segments and the sessions and files that built it.
Every change is written in one transaction, so an interrupted run loses at most the segment in flight. Loading
restores the learner exactly: the same next input gives the same placements. A file that is not a primctl
knowledge base, is damaged, or was written by a newer schema is refused with a clear message and never
written to.

One writer at a time: a writer (open_knowledge_base(..., create=True)) holds an exclusive lock on the sidecar
file `<kb>.lock` (flock; it records the holder's pid and command) from opening to close(); a second writer is
refused at once, naming the holder. The kernel releases the lock when the holder dies, so a killed run leaves no
stale lock (only, possibly, the sidecar file, which the next writer reuses). Readers take no lock and write
nothing; they read in one transaction (`reading()`), so they see one committed state however a writer goes on.
Segments and exemplars are history: they are inserted, and a segment number that is saved already is an error,
never a replacement; nodes, edges, meta and a segment's current group are state, updated in place.
A write that fails (full disk, I/O error, read-only file) is a KnowledgeBaseError naming the file; its
transaction is rolled back and everything committed before stays.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import errno
import fcntl
import json
import math
import os
import pwd
import resource
import shlex
import sqlite3
import struct
import sys
import time
import urllib.parse

import numpy as np

from primctl import __version__, _core
from primctl.config import DERIVED_TREE_FIELDS, Config, config_from_dict
from primctl.kb.names import check_name
from primctl.outputs import special_file
from primctl.printable import shown
from primctl.tomlfile import is_finite_number, is_integer

SCHEMA_VERSION = 2
APPLICATION_ID = 0x7072696D  # "prim": marks the file as a primctl knowledge base

# Schema 1: what the learner learns. A knowledge base of schema 1 is read as it is (it has no names) and brought
# to the current schema by its next writer, in one transaction, by the steps of _MIGRATIONS: nothing is dropped
# or rewritten, tables are only added.
_SCHEMA_1 = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE sessions (id INTEGER PRIMARY KEY, started TEXT NOT NULL, finished TEXT, command TEXT NOT NULL,
                       primctl_version TEXT NOT NULL);
CREATE TABLE session_files (session INTEGER NOT NULL REFERENCES sessions(id), position INTEGER NOT NULL,
                            source TEXT NOT NULL, frames INTEGER, segments INTEGER, finished INTEGER NOT NULL DEFAULT 0,
                            PRIMARY KEY (session, position));
CREATE TABLE exemplars (segment INTEGER PRIMARY KEY, frames INTEGER NOT NULL, dimension INTEGER NOT NULL,
                        data BLOB NOT NULL, model BLOB NOT NULL, own_log_likelihood REAL NOT NULL);
CREATE TABLE nodes (id INTEGER PRIMARY KEY, parent INTEGER NOT NULL, depth INTEGER NOT NULL,
                    has_model INTEGER NOT NULL, model BLOB, radius REAL NOT NULL, formation_cutoff REAL NOT NULL,
                    placements INTEGER NOT NULL, revision INTEGER NOT NULL, children TEXT NOT NULL,
                    pool TEXT NOT NULL, members TEXT NOT NULL, distance_history BLOB NOT NULL);
CREATE TABLE edges (source INTEGER NOT NULL, target INTEGER NOT NULL, count INTEGER NOT NULL,
                    PRIMARY KEY (source, target));
CREATE TABLE segments (number INTEGER PRIMARY KEY, session INTEGER NOT NULL, source TEXT NOT NULL,
                       start INTEGER NOT NULL, "end" INTEGER NOT NULL, node INTEGER NOT NULL,
                       final_node INTEGER NOT NULL, recognized INTEGER NOT NULL, learned INTEGER NOT NULL,
                       distance REAL NOT NULL);
"""
# Schema 2: the names people give primitives (`primctl kb name`, `primctl eval --apply-names`). A name belongs to
# the person, not to the learner: saving what the learner learned never writes this table, so a name outlives
# every later session (a node keeps its id for good).
_NAMES_TABLE = """
CREATE TABLE names (node INTEGER PRIMARY KEY, name TEXT NOT NULL, origin TEXT NOT NULL, named TEXT NOT NULL);
"""
# The schema of each version, and the step that brings version v - 1 to v.
_SCHEMAS = {1: _SCHEMA_1, 2: _SCHEMA_1 + _NAMES_TABLE}
_MIGRATIONS = {2: _NAMES_TABLE}
_SCHEMA = _SCHEMAS[SCHEMA_VERSION]
# Which save of the knowledge base the file and its journal (-wal) are at: one row, counted up by every write
# transaction, so that the row's page is in every commit the journal holds. A journal continues the file it was
# written over (SQLite starts a journal afresh only once the file holds every commit before it): the journal's
# first save is the file's next, or one the file already holds (a checkpoint copied it). A file older than that
# (a backup copy put back while the newer file's journal stayed) would have the journal's pages laid over pages
# they were not written with; _refuse_journal_of_another refuses it. Not part of the schema's version: a writer
# adds it to a knowledge base without one, and a primctl without it ignores it (its saves then tell nothing).
_MARK_TABLE = "journal_mark"
_MARK = (f"CREATE TABLE IF NOT EXISTS {_MARK_TABLE} (id INTEGER PRIMARY KEY CHECK (id = 1), "
         f"saves INTEGER NOT NULL); INSERT OR IGNORE INTO {_MARK_TABLE} VALUES (1, 0);")
_COUNT_SAVE = f"UPDATE {_MARK_TABLE} SET saves = saves + 1"


# Two streams learn into one knowledge base when their processed frame rates differ by at most this share: two
# performances of one motion differ more in tempo than that. Captures at any rate are processed at
# input.processing_rate (100 Hz by 3 1/3, 120 Hz by 4, 25 Hz upsampled by 5/6); one averaged in blocks set by
# hand (100 Hz with segmentation.downsample = 4: 25 Hz, or 25 Hz with downsample = 1) is off by more.
RATE_TOLERANCE = 0.1


def _same_rate(saved: float, rate: float) -> bool:
    return abs(rate - saved) <= RATE_TOLERANCE * saved


def check_stream_fits(holder: str, held: tuple, source: str, channels: list[str], angle_scale: float,
                      processing_rate: float, orders: dict | None = None,
                      refusal: str = "it cannot be learned into it") -> list[int]:
    """The stream's channels in the order `held` records them (channel_order), or KnowledgeBaseError when a stream
    (its kept channels, radians per unit of its angles, processed rate, its joints' rotation orders or None) does
    not fit what `held` (the same four) describes: another width, channels not the same by name, a joint turned in
    another order (check_rotation_orders), a rate more than RATE_TOLERANCE off, or another length unit (a
    translation among the channels in another angle unit). Angles in another unit are converted (each stream's
    angles are scaled to radians before anything is learned). holder begins the message ("<kb>: holds
    primitives"), `refusal` ends it."""
    saved_channels, saved_scale, saved_rate, saved_orders = held
    order = channel_order(holder, list(saved_channels), source, list(channels), refusal)
    check_rotation_orders(holder, saved_orders, source, orders, refusal)
    if saved_rate is not None and not _same_rate(saved_rate, processing_rate):
        raise KnowledgeBaseError(f"{holder} learned at {saved_rate:g} processed frames per second, {source} gives "
                                 f"{processing_rate:g} (its frame rate over segmentation.downsample, which is its "
                                 f"frame rate over input.processing_rate unless set): its motions "
                                 f"would be "
                                 f"{abs(processing_rate / saved_rate - 1):.0%} off in time; learn it into another "
                                 f"knowledge base, or set segmentation.downsample to its frame rate over "
                                 f"{saved_rate:g}")
    # input.angle_scale scales every kept channel, a translation too: in another angle unit its length unit is
    # another one as well, which nothing converts.
    moved = [name for name in saved_channels if _translation(name)]
    if saved_scale is not None and not math.isclose(saved_scale, angle_scale, rel_tol=1e-9) and moved:
        raise KnowledgeBaseError(f"{holder} in angles of {saved_scale:.6g} radians per unit, {source} gives "
                                 f"{angle_scale:.6g} (input.angle_scale, or radians for markers and robots), and "
                                 f"its translations {moved} would be scaled alike; {refusal}")
    return order


def channel_joint(name: str) -> str:
    """The joint of a channel `<joint>.<dof>`: all before the last dot (Blender's bones are named thigh.L,
    spine.001)."""
    return name.rpartition(".")[0] if "." in name else name


def _dof(name: str) -> str:
    return name.rpartition(".")[2] if "." in name else ""


def _translation(name: str) -> bool:
    """A channel that moves rather than turns: tx, ty, tz (or an AMC's root read without its ASF: root.0-2)."""
    return _dof(name) in ("tx", "ty", "tz") or (channel_joint(name) == "root" and _dof(name) in ("0", "1", "2"))


def channel_order(holder: str, held: list[str], source: str, channels: list[str],
                  refusal: str = "it cannot be learned into it") -> list[int]:
    """For each channel `held` lists (a knowledge base's, a tree's: `<joint>.<dof>`, in its order), the index of
    the same channel among a stream's `channels`: the same joint and degree of freedom by name, in whatever order
    the stream gives them (an AMC lists its skeleton's bones and their dofs rx ry rz, the IK its model's joints rz ry
    rx). Positional where both list the same joints in the same order and one numbers a joint's degrees of freedom
    (an AMC read without its skeleton: lfemur.0), and for a joint of one channel on both sides, one numbered.
    KnowledgeBaseError naming the channels where they differ: another width, a channel one side lacks."""
    theirs = "the stream's" if source.startswith("lcm ") else "the recording's"  # (start --source lcm)
    if len(held) != len(channels):
        where = _width_difference([channel_joint(n) for n in held], [channel_joint(n) for n in channels],
                                  theirs[:-2])
        raise KnowledgeBaseError(f"{holder} of {len(held)} channels, {source} gives {len(channels)} with "
                                 f"this [input]{where}; {refusal}")
    numbered = lambda a, b: _dof(a).isdigit() or _dof(b).isdigit()
    if [channel_joint(n) for n in held] == [channel_joint(n) for n in channels] and all(
            a == b or numbered(a, b) for a, b in zip(held, channels)):
        return list(range(len(held)))
    index = {name: k for k, name in enumerate(channels)}
    count = lambda names, joint: sum(1 for n in names if channel_joint(n) == joint)
    order, missing = [], []
    for name in held:
        k = index.get(name)
        if k is None and count(held, channel_joint(name)) == 1 and count(channels, channel_joint(name)) == 1:
            k = next(j for j, other in enumerate(channels) if channel_joint(other) == channel_joint(name))
            k = k if numbered(name, channels[k]) else None
        if k is None or k in order:
            missing.append(name)
        else:
            order.append(k)
    if missing or len(set(channels)) != len(channels):
        extra = [name for k, name in enumerate(channels) if k not in order]
        numbered_here, numbered_there = (any(_dof(n).isdigit() for n in names) for names in (missing, extra))
        hint = (" (a joint's degrees of freedom numbered, as lfemur.0, are those of an AMC file read without its "
                "skeleton, which are matched by position only: "
                + ("learn the AMC files with their ASF, --asf, into another knowledge base)" if numbered_here
                   else "give its ASF with --asf)") if numbered_here or numbered_there else "")
        raise KnowledgeBaseError(f"{holder} of the channels {_listed(missing)}, which {source} does not give "
                                 f"(the {theirs[4:-2]} has {_listed(extra)} instead){hint}; {refusal}")
    return order


def rotation_orders(channels: list[str], as_listed: bool) -> dict[str, str]:
    """The order each joint of two or three rotation channels among `channels` (`<joint>.<dof>`) turns its angles
    in, as the axes applied first to last (about fixed axes: CMU's `dof rx ry rz` is XYZ, R = Rz Ry Rx): the order
    the channels list them in if as_listed (an ASF's dof line, its root's order line), else the reverse (a BVH's
    CHANNELS, R = R_1 R_2 R_3; a body model's chain from its parent, which the IK's channels follow)."""
    listed: dict[str, str] = {}
    for name in channels:
        if _dof(name) in ("rx", "ry", "rz"):
            joint = channel_joint(name)
            listed[joint] = listed.get(joint, "") + _dof(name)[1].upper()
    return {joint: axes if as_listed else axes[::-1] for joint, axes in listed.items() if len(axes) > 1}


def check_rotation_orders(holder: str, held: dict | None, source: str, orders: dict | None,
                          refusal: str = "it cannot be learned into it") -> None:
    """KnowledgeBaseError when a joint of both `held` and `orders` (rotation_orders; None: not known) turns its
    angles in another order on each side: under the same channel names its values are other angles (the same
    motion written by an exporter of other rotation orders)."""
    differ = [(joint, axes, orders[joint]) for joint, axes in (held or {}).items()
              if joint in (orders or {}) and orders[joint] != axes]
    if differ:
        theirs = "the stream" if source.startswith("lcm ") else "the recording"
        pairs: dict[tuple, list[str]] = {}
        for joint, axes, other in differ:
            pairs.setdefault((axes, other), []).append(shown(joint, 40))
        said = "; ".join(f"{_listed(joints, 6)}: {axes} there, {other} in {theirs}"
                         for (axes, other), joints in pairs.items())
        raise KnowledgeBaseError(f"{holder} of joints turned in other rotation orders than {source} turns them "
                                 f"({said}; the axes in the order applied): under the same channel names its values "
                                 f"are other angles (write it in the same orders); {refusal}")


def _listed(names: list[str], count: int = 12) -> str:
    return ", ".join(names[:count]) + (f" and {len(names) - count} more" if len(names) > count else "")


def _width_difference(held: list[str], given: list[str], theirs: str) -> str:
    """Where two streams' joints (one per channel) first differ in their number of channels, for a refusal:
    " (lclavicle has 2 channels there, 1 in the recording)"."""
    count = lambda joints: {j: joints.count(j) for j in dict.fromkeys(joints)}
    mine, other = count(held), count(given)
    for joint in dict.fromkeys(held + given):
        if joint in mine and joint in other and mine[joint] != other[joint]:
            plural = "s" if mine[joint] > 1 else ""
            return f" ({joint} has {mine[joint]} channel{plural} there, {other[joint]} in {theirs})"
        if joint not in other or joint not in mine:
            return f" ({joint} is {'not ' if joint not in other else 'only '}in {theirs})"
    return ""


def _first(ids: list[int], count: int = 20) -> str:
    """Up to `count` node ids, listed ("none yet" for none)."""
    return ", ".join(map(str, ids[:count])) + (", ..." if len(ids) > count else "") if ids else "none yet"


class KnowledgeBaseError(ValueError):
    """The knowledge base file cannot be used; the message names it and says why."""


# Counts (transitions, placements) and segment numbers beyond this cannot come from learning, which adds one per
# segment (2^53 segments are centuries of capture): a saved one is damage, and refusing it keeps the core's int64
# counters (PrimitiveGraph::observe adds one without a check) far from overflowing. No count beyond it is saved.
MAX_COUNT = 2 ** 53


def _is_int(value, low: int, high: int) -> bool:
    return is_integer(value) and low <= value <= high


def _is_positive_number(value) -> bool:
    return is_finite_number(value) and value > 0


# What each meta value must be, checked wherever it is read (a file edited by hand is refused as damaged).
_META_CHECKS = {
    "created": (lambda v: isinstance(v, str), "a date"),
    "channels": (lambda v: isinstance(v, list) and all(isinstance(c, str) for c in v), "a list of channel names"),
    # -1: the tree has seen no frame yet (a first recording too short for a segment to be learned), as the core
    # restores it
    "dimension": (lambda v: v == -1 or _is_int(v, 1, 1_000_000), "-1 or a channel count"),
    "angle_scale": (_is_positive_number, "a positive number"),
    "processing_rate": (_is_positive_number, "a positive rate"),
    "config": (lambda v: isinstance(v, dict) and all(isinstance(t, dict) for t in v.values()),
               "an object of settings tables"),
    "last_primitive": (lambda v: _is_int(v, -1, 2 ** 31 - 1), "-1 or a primitive"),
    "next_segment": (lambda v: _is_int(v, 0, MAX_COUNT), "a segment number in 0..2^53"),
    "robot": (lambda v: isinstance(v, dict) and all(isinstance(v.get(k), str) for k in ("name", "spec")),
              "a robot ({\"name\", \"spec\"})"),
    # The tree's mirror map ({"of": [value it becomes], "sign": [its sign]}, {} for none), recorded with the
    # channels: the first stream's skeleton's (pipeline.segmentation.mirror_map).
    "mirror": (lambda v: isinstance(v, dict) and (not v or (
        set(v) == {"of", "sign"} and isinstance(v["of"], list) and isinstance(v["sign"], list)
        and len(v["of"]) == len(v["sign"]) and all(_is_int(k, 0, 1_000_000) for k in v["of"])
        and all(s in (1, -1) and not isinstance(s, bool) for s in v["sign"]))),
               "{} or a map {\"of\": [...], \"sign\": [...]}"),
    # Each joint of two or three rotations' order of turning its angles (rotation_orders: "XYZ", the axes in the
    # order applied), recorded with the channels when the first stream says them.
    "rotation_orders": (lambda v: isinstance(v, dict) and all(
        isinstance(axes, str) and sorted(axes) in (["X", "Y"], ["X", "Z"], ["Y", "Z"], ["X", "Y", "Z"])
        for axes in v.values()), "an object of each joint's axes (\"XYZ\")"),
    # The folder each session ran in (session id -> absolute path): its sources are kept as they were given.
    "session_folders": (lambda v: isinstance(v, dict) and all(isinstance(f, str) for f in v.values()),
                        "an object of folders by session"),
}


LOCK_SUFFIX = ".lock"
_READ_ONLY_ERRNOS = (errno.EACCES, errno.EPERM, errno.EROFS)


def _this_command() -> str:
    argv = list(sys.argv) or ["python"]
    name = os.path.basename(argv[0])
    # (python -m primctl.cli, or primctl.entry: the command run again in a network namespace by start --isolated)
    if name.startswith("primctl") or name in ("cli.py", "entry.py", "__main__.py"):
        name = "primctl"
    # Shown escaped: an argument that is not UTF-8 (a file name in another encoding) or holds terminal escapes
    # is written into the lock file and quoted in other writers' messages.
    command = shown(" ".join([name] + [shlex.quote(a) for a in argv[1:]]))
    return command if len(command) <= 200 else command[:197] + "..."


def _cause(error: sqlite3.Error) -> str:
    """What an SQLite write error means, for the message."""
    text = str(error)
    lower = text.lower()
    if "full" in lower:
        return f"the disk is full ({text})"
    if "readonly" in lower or "read-only" in lower:
        return f"the file is read-only ({text})"
    if "i/o" in lower:
        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        if limit != resource.RLIM_INFINITY:  # (SQLite says the same of a write past the limit: EFBIG)
            return (f"the file size limit ({limit} bytes, ulimit -f) was reached, or the disk failed "
                    f"({text})")
        return f"the disk failed ({text})"
    return text


class WriterLock:
    """The one-writer lock of a knowledge base: an exclusive flock on the sidecar `<kb>.lock`, which records the
    holder ("pid N: command"). Held from acquire() to release(), or until the holder dies (the kernel releases
    flocks of a dead process). release() removes the sidecar; a writer that locked a sidecar removed meanwhile
    locks the new one instead, so two writers never both hold the lock."""

    def __init__(self, kb_path: str):
        self.kb_path = kb_path
        self.path = os.path.realpath(kb_path) + LOCK_SUFFIX  # one lock whichever link or spelling names the file
        self.fd: int | None = None

    def _holder(self, fd: int) -> str:
        return _lock_holder(fd)

    def acquire(self) -> "WriterLock":
        folder = os.path.dirname(os.path.abspath(self.path))
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as error:
                if error.errno in _READ_ONLY_ERRNOS:
                    raise KnowledgeBaseError(f"{self.kb_path}: read-only ({folder}: {error.strerror}); primctl cannot "
                                             f"write to it (its folder must be writable: the journal and the "
                                             f"lock live beside it)") from None
                raise KnowledgeBaseError(f"{self.kb_path}: cannot be written ({self.path}: "
                                         f"{error.strerror or error})") from None
            try:
                _flock_soon(fd, fcntl.LOCK_EX)
            except BlockingIOError:
                holder = self._holder(fd)
                os.close(fd)
                raise KnowledgeBaseError(f"{self.kb_path}: in use by another writer ({holder}); one process at a "
                                         f"time learns into a knowledge base: wait for it to end or use another "
                                         f"file") from None
            except OSError as error:
                os.close(fd)
                raise KnowledgeBaseError(f"{self.kb_path}: cannot lock {self.path} ({error.strerror or error})") \
                    from None
            try:
                current = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                current = False
            if current:
                break
            os.close(fd)  # its holder removed it while we waited for it: lock the one there now
        self.fd = fd
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()}: {_this_command()}\n".encode(), 0)
        except OSError:
            pass  # a full disk: the lock holds all the same, only its holder goes unnamed
        return self

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            os.unlink(self.path)  # while still holding it: see acquire()
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None


def _lock_holder(fd: int) -> str:
    for _ in range(20):  # the holder writes its name just after locking
        text = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
        if text:
            return text
        time.sleep(0.01)
    return "a process that did not say which"


# A reader asking whether a writer holds the lock (writer_of) holds a shared lock for an instant; a writer that
# finds the lock taken tries again for this long before it takes it as held by another writer.
_READER_PROBE_GRACE = 0.05


def _flock_soon(fd: int, operation: int) -> None:
    """flock(operation | LOCK_NB), tried again for _READER_PROBE_GRACE seconds while it would block (a reader's
    probe); BlockingIOError if it still would."""
    deadline = time.monotonic() + _READER_PROBE_GRACE
    while True:
        try:
            fcntl.flock(fd, operation | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if time.monotonic() >= deadline:
                raise
            time.sleep(0.002)


@dataclasses.dataclass
class Writer:
    holder: str     # "pid N: command", as the writer recorded it
    since: float    # when it took the lock (epoch seconds, the sidecar's modification time)


def writer_of(kb_path) -> Writer | None:
    """The writer learning into the knowledge base now (holding its lock), or None. Asked without waiting: a
    shared flock on the sidecar tried at once and released at once (a writer starting in that instant waits
    for it, see _flock_soon); nothing is written."""
    path = os.path.realpath(os.fspath(kb_path)) + LOCK_SUFFIX
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None  # no sidecar (no writer), or one this reader cannot open: nobody is known to write
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return Writer(holder=shown(_lock_holder(fd), 200), since=os.fstat(fd).st_mtime)
        except OSError:
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None  # a sidecar left by a writer that was killed: nobody holds it
    finally:
        os.close(fd)


# -- HMM parameters as bytes: int64 K, D, then float64 start, transition, means, variances
def model_to_bytes(model: _core.GaussianHmmModel) -> bytes:
    K, D = model.states, model.dimension
    header = np.array([K, D], dtype="<i8").tobytes()
    body = np.concatenate([np.asarray(model.start).ravel(), np.asarray(model.transition).ravel(),
                           np.asarray(model.means).ravel(), np.asarray(model.variances).ravel()]).astype("<f8")
    return header + body.tobytes()


def model_from_bytes(blob: bytes, where: str) -> _core.GaussianHmmModel:
    try:
        K, D = (int(v) for v in np.frombuffer(blob[:16], dtype="<i8"))
        values = np.frombuffer(blob[16:], dtype="<f8")
        if K < 1 or D < 1 or len(values) != K + K * K + 2 * K * D:
            raise ValueError(f"{len(values)} values for K = {K}, D = {D}")
        start, rest = values[:K], values[K:]
        transition, rest = rest[:K * K].reshape(K, K), rest[K * K:]
        means, variances = rest[:K * D].reshape(K, D), rest[K * D:].reshape(K, D)
        return _core.GaussianHmmModel(start.copy(), transition.copy(), means.copy(), variances.copy())
    except ValueError as error:
        raise KnowledgeBaseError(f"{where}: damaged model ({error})") from None


@dataclasses.dataclass
class Restored:
    tree: _core.PrimitiveTree
    graph: _core.PrimitiveGraph
    last_primitive: int
    next_segment: int
    config: dict
    names: dict = dataclasses.field(default_factory=dict)  # node -> the name people gave it


# An exemplar's saved log-likelihood under its own model (per frame) is what its data and model give again, to
# the digits a change of the machine's vector instructions could move: values that are not the ones learned (a
# bit flipped on the disk, a value edited by hand) give another one, and are refused before learning from them.
OWN_FIT_TOLERANCE = 1e-6


def _check_own_fit(kb: "KnowledgeBase", segment: int, data: np.ndarray, model, own) -> None:
    if not is_finite_number(own):
        raise kb._damaged(f"exemplar {segment}: its log-likelihood {shown(own, 40)} is not a number")
    try:
        fit = _core.hmm_log_likelihood(model, data) / len(data) if len(data) else math.nan
    except ValueError:  # (the core refuses values that are not finite)
        fit = math.nan
    if not math.isclose(fit, own, rel_tol=OWN_FIT_TOLERANCE, abs_tol=OWN_FIT_TOLERANCE):
        raise kb._damaged(f"exemplar {segment}: its data and model give a log-likelihood of {fit:.6g} per frame, "
                          f"{own:.6g} was saved: its values are not those learned")


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


class KnowledgeBase:
    """An open knowledge base. Use `open_knowledge_base(path, create=...)`."""

    def __init__(self, path: str, connection: sqlite3.Connection, lock: WriterLock | None = None):
        self.path = path
        self.db = connection
        self.lock = lock  # None: a reader
        self.session: int | None = None
        self._saved_revisions: dict[int, int] = {}
        self._saved_exemplars: set[int] = set()
        self._saved_edges: dict[tuple[int, int], int] = {}
        self._saved_segments: set[int] = set()  # the segments this writer inserted (their group may change)
        # The exemplars each saved node holds (pool and members), read at this writer's first save: an exemplar
        # no node holds any more is deleted with the save that let it go (_held_after).
        self._held: dict[int, frozenset] | None = None
        self._segment_position = 0
        self._reading_part: str | None = None  # what a read is at (for the message if the file is damaged)

    @property
    def writable(self) -> bool:
        return self.lock is not None

    @property
    def version(self) -> int:
        """The file's schema version (a reader leaves an older one as it is; a writer has brought it to this)."""
        return int(self.db.execute("PRAGMA user_version").fetchone()[0])

    # -- names of primitives (the person's, kept apart from what the learner saves)
    def names(self) -> dict[int, str]:
        """node -> its name, for the nodes that have one (a knowledge base of schema 1 has none)."""
        return {node: row["name"] for node, row in self.name_rows().items()}

    def name_rows(self) -> dict[int, dict]:
        """node -> {"name", "origin" (what gave it: "kb name", "eval ..."), "named" (when)}."""
        if self.version < 2:
            return {}
        with self.reading():
            rows = self.db.execute("SELECT node, name, origin, named FROM names ORDER BY node").fetchall()
        out = {}
        for node, name, origin, named in rows:
            if not _is_int(node, 1, 2 ** 31 - 1) or not isinstance(name, str) or not isinstance(origin, str):
                raise self._damaged(f"name of node {shown(node, 40)}: {shown(name, 40)}")
            out[node] = {"name": name, "origin": origin, "named": named}
        return out

    def primitives_and_groups(self) -> tuple[list[int], list[int]]:
        """The tree's primitives (its leaves) and its groups (the nodes above them), the root left out, in order."""
        with self.reading():
            rows = list(self.db.execute("SELECT id, parent FROM nodes WHERE id != 0"))
        parents = {parent for _, parent in rows}
        return sorted(n for n, _ in rows if n not in parents), sorted(n for n, _ in rows if n in parents)

    def set_name(self, node: int, name: str | None, origin: str = "kb name") -> str | None:
        """Names a node of the tree (None: removes its name); returns the name it had. The node must exist
        (the root has no name: it is not a primitive). Nothing the learner saved is touched."""
        return self.set_names({node: (name, origin)})[node]

    def set_names(self, names: dict) -> dict:
        """set_name() for several nodes (node -> (name or None, origin)) in one transaction: all of them or, if
        one name or node is refused, none. Returns node -> the name it had."""
        names = {node: (None if name is None else check_name(name), origin) for node, (name, origin) in names.items()}
        primitives, groups = self.primitives_and_groups()
        for node in names:
            if node not in primitives and node not in groups:
                raise KnowledgeBaseError(f"{self.path}: no primitive {node} to name (its primitives: "
                                         f"{_first(primitives)}; its groups: {_first(groups)})")
        before = self.names()
        with self._writing("the names"):
            for node, (name, origin) in names.items():
                if name is None:
                    self.db.execute("DELETE FROM names WHERE node = ?", (node,))
                else:
                    self.db.execute("INSERT OR REPLACE INTO names VALUES (?, ?, ?, ?)",
                                    (node, name, origin, _now()))
        return {node: before.get(node) for node in names}

    @contextlib.contextmanager
    def reading(self):
        """Every read inside sees the same committed state of the file: one read transaction (WAL: a snapshot),
        whatever a writer commits meanwhile. Nests (the outermost one decides). Whatever fails inside that is not
        a KnowledgeBaseError (a table missing, a value of the wrong type, a blob of the wrong size: a file edited
        by hand) is one, "<kb>: damaged (<what>)"."""
        if self.db.in_transaction:
            yield self
            return
        self._reading_part = None
        try:
            self.db.execute("BEGIN")
            try:
                yield self
            finally:
                if self.db.in_transaction:
                    self.db.rollback()  # nothing was written: ends the read transaction
        except KnowledgeBaseError:
            raise
        except Exception as error:  # noqa: BLE001 - every other failure of a read is the file's
            raise self._damaged(error) from None
        finally:
            self._reading_part = None

    def _damaged(self, what) -> KnowledgeBaseError:
        """The error for a file that cannot be read as a knowledge base: `what` is a failure or a description."""
        if isinstance(what, sqlite3.OperationalError) and any(
                word in str(what).lower() for word in ("locked", "busy", "i/o", "full")):
            return KnowledgeBaseError(f"{self.path}: cannot be read now ({_cause(what)}); left as it was")
        if isinstance(what, BaseException):
            lines = str(what).strip().splitlines()
            what = f"{type(what).__name__}: {lines[0]}" if lines else type(what).__name__
            if self._reading_part:
                what = f"{self._reading_part}: {what}"
        return KnowledgeBaseError(f"{self.path}: damaged ({shown(what, 300)}); left untouched")

    @contextlib.contextmanager
    def _writing(self, what: str):
        """One write transaction; an SQLite failure (full disk, I/O error, read-only file) is a KnowledgeBaseError
        naming the file. The transaction is rolled back: everything committed before stays."""
        if self.lock is None:
            raise KnowledgeBaseError(f"{self.path}: opened for reading; {what} cannot be saved")
        try:
            with self.db:
                yield
                self.db.execute(_COUNT_SAVE)
        except sqlite3.Error as error:
            raise KnowledgeBaseError(f"{self.path}: could not save {what}: {_cause(error)}; everything saved before "
                                     f"is kept") from None

    # -- metadata
    def meta(self, key: str, default=None):
        """A meta value (JSON), checked: one that does not parse or is not what `key` holds (_META_CHECKS) is a
        KnowledgeBaseError saying the file is damaged."""
        with self.reading():
            row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        if row is None:
            return default
        try:
            value = json.loads(row[0])
        except (TypeError, ValueError, RecursionError):
            raise self._damaged(f"meta '{key}' = {shown(row[0], 40)!s} is not JSON") from None
        check = _META_CHECKS.get(key)
        if check is not None and not check[0](value):
            raise self._damaged(f"meta '{key}' = {shown(row[0], 40)} is not {check[1]}")
        return value

    def _required_meta(self, key: str):
        value = self.meta(key)
        if value is None:
            raise self._damaged(f"meta '{key}' is missing")
        return value

    def is_empty(self) -> bool:
        return self.db.execute("SELECT COUNT(*) FROM nodes").fetchone()[0] == 0

    def _set_meta(self, key: str, value) -> None:  # state: replaced
        self.db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, json.dumps(value)))

    # -- sessions
    def begin_session(self, command: str) -> int:
        with self._writing("the session"):
            cursor = self.db.execute("INSERT INTO sessions (started, command, primctl_version) VALUES (?, ?, ?)",
                                     (_now(), command, __version__))
            folders = dict(self.meta("session_folders") or {}, **{str(cursor.lastrowid): os.getcwd()})
            self._set_meta("session_folders", folders)
        self.session = cursor.lastrowid
        return self.session

    def source_path(self, segment: dict) -> str:
        """Where a segment row's source recording is from here: its source as given when that is a file from here
        (absolute, or the recordings moved with the knowledge base), else taken from the folder its session ran
        in (a knowledge base written before it kept folders: as given)."""
        return self.source_paths([segment])[0]

    def source_paths(self, segments) -> list[str]:
        """source_path() of each segment row, the sessions' folders read once and each (session, source) placed
        once: a knowledge base of months holds thousands of sessions and tens of thousands of segments."""
        folders = self.meta("session_folders") or {}
        placed = {}
        for key in dict.fromkeys((segment["session"], segment["source"]) for segment in segments):
            session, source = key
            folder = folders.get(str(session))
            placed[key] = (source if os.path.isabs(source) or folder is None or os.path.isfile(source)
                           else os.path.join(folder, source))
        return [placed[(segment["session"], segment["source"])] for segment in segments]

    def begin_file(self, source: str, frames: int) -> None:
        self._segment_position += 1
        with self._writing(f"the start of {source}"):
            self.db.execute("INSERT INTO session_files (session, position, source, frames) VALUES (?, ?, ?, ?)",
                            (self.session, self._segment_position, source, frames))

    def end_file(self, segments: int, frames: int | None = None) -> None:
        """The file's segments; `frames`, when given, the frames learned from (a live session's, which only the
        engine counts), in place of those begin_file was told."""
        with self._writing("the end of the file"):
            self.db.execute("UPDATE session_files SET segments = ?, frames = COALESCE(?, frames), finished = 1 "
                            "WHERE session = ? AND position = ?",
                            (segments, frames, self.session, self._segment_position))
        self._checkpoint()

    def _checkpoint(self) -> None:
        """Writes what the journal (-wal) holds into the file itself, as far as no reader needs it: a copy of the
        file alone (without its -wal) then holds every recording learned to its end. A checkpoint that fails (a
        full disk) loses nothing: the journal keeps it, and the next one, or the last close, writes it."""
        try:
            self.db.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
        except sqlite3.Error:
            pass

    def end_session(self) -> None:
        with self._writing("the end of the session"):
            self.db.execute("UPDATE sessions SET finished = ? WHERE id = ?", (_now(), self.session))
        self._checkpoint()

    # -- what the primitives are made of
    def record_robot(self, robot) -> None:
        """The robot whose joint space this knowledge base learns in (None: the human body's). The first input
        decides; a later run in another joint space is refused."""
        wanted = None if robot is None else {"name": robot.name, "spec": robot.spec}
        if self.meta("channels") is None:
            if wanted is not None:
                with self._writing("the robot"):
                    self._set_meta("robot", wanted)
            return
        saved = self.meta("robot")
        if (saved or {}).get("name") != (wanted or {}).get("name"):
            space = lambda r: f"robot {r['name']}'s" if r else "the human body's"
            raise KnowledgeBaseError(f"{self.path}: holds primitives in {space(saved)} joint space, this run learns in "
                                     f"{space(wanted)}; learn into another knowledge base")

    def record_input(self, source: str, channels: list[str], angle_scale: float, processing_rate: float,
                     orders: dict | None = None) -> list[int]:
        """Checks that a stream of these channels (`<joint>.<dof>`, the learner's input after [input]) fits what
        the knowledge base holds (check_input); the first stream sets it, with its joints' rotation orders
        (rotation_orders; None: not known, and none are recorded: a knowledge base that records none, or learned
        before they were recorded, takes any). Returns the stream's channels in the knowledge base's order
        (check_stream_fits): the knowledge base keeps the layout it recorded."""
        order = self.check_input(source, channels, angle_scale, processing_rate, orders)
        if self.meta("channels") is None:
            with self._writing("the input's channels"):
                self._set_meta("channels", list(channels))
                self._set_meta("angle_scale", angle_scale)
                self._set_meta("processing_rate", processing_rate)
                if orders is not None:
                    self._set_meta("rotation_orders", dict(orders))
        return order

    def mirror(self) -> tuple | None:
        """The tree's mirror map this knowledge base records ((of, sign), or () for none); None when it records
        none (learned before maps were recorded: the channels' names give it, pipeline.segmentation.with_mirror)."""
        saved = self.meta("mirror")
        if saved is None:
            return None
        if not saved:
            return ()
        width = len(self.meta("channels") or [])
        if sorted(saved["of"]) != list(range(width)):
            raise self._damaged(f"meta 'mirror' does not exchange the {width} channels among themselves")
        return list(saved["of"]), [float(s) for s in saved["sign"]]

    def record_mirror(self, mirror) -> tuple:
        """Records `mirror` ((of, sign) or None / () for none) unless a map is recorded already; returns the one
        recorded."""
        if self.meta("mirror") is None:
            with self._writing("the mirror map"):
                self._set_meta("mirror", {"of": [int(k) for k in mirror[0]], "sign": [int(s) for s in mirror[1]]}
                               if mirror else {})
        return self.mirror()

    def check_input(self, source: str, channels: list[str], angle_scale: float, processing_rate: float,
                    orders: dict | None = None) -> list[int]:
        """Refuses a stream of another width, other channels (by name), rotation orders, processed rate or length
        unit than the knowledge base holds (check_stream_fits); writes nothing. Returns the stream's channels in
        the knowledge base's order (all of them in their own order while it holds none)."""
        saved = self.meta("channels")
        if saved is None:
            return list(range(len(channels)))
        return check_stream_fits(f"{self.path}: holds primitives", (saved, self.meta("angle_scale"),
                                                                    self.meta("processing_rate"),
                                                                    self.meta("rotation_orders")),
                                 source, channels, angle_scale, processing_rate, orders)

    # -- learning state
    def save(self, tree: _core.PrimitiveTree, graph: _core.PrimitiveGraph, last_primitive: int, next_segment: int,
             segments=(), config: dict | None = None, formed=()) -> None:
        """Writes what changed since the last save, in one transaction. `segments` are SegmentRecords to
        insert or update; `formed` are (node, member segment numbers) of new groups, whose members (of this
        or earlier sessions) now belong to them."""
        self.save_state(tree.nodes, graph.edges, tree.dimension, last_primitive, next_segment, segments, config,
                        formed)

    def save_state(self, nodes, edges, dimension: int, last_primitive: int, next_segment: int, segments=(),
                   config: dict | None = None, formed=()) -> None:
        """save() for nodes and edges as they come (from a live tree, or from the engine's state snapshots):
        nodes whose revision was saved already are skipped. Segments are history, inserted once (a number saved
        already, not by this writer, is an error, as is an exemplar's); nodes, edges, a segment's group and the
        exemplars the nodes hold are state (an exemplar no node holds any more is deleted)."""
        segments = list(segments)
        revisions, exemplars, edge_counts, inserted = {}, set(), {}, set()
        what = f"segment {segments[-1].number}" if segments else "the learned state"
        held, orphans = (self._held, set()) if self._held is not None else self._held_now()
        held = dict(held)
        with self._writing(what):
            if config is not None:
                self._set_meta("config", config)
                self._set_meta("dimension", dimension)
            for node in nodes:
                if self._saved_revisions.get(node.id) == node.revision:
                    continue
                for exemplar in list(node.pool) + list(node.members):
                    if exemplar.segment in self._saved_exemplars or exemplar.segment in exemplars:
                        continue
                    data = np.ascontiguousarray(exemplar.data, dtype="<f8")
                    try:
                        self.db.execute(
                            "INSERT INTO exemplars VALUES (?, ?, ?, ?, ?, ?)",
                            (exemplar.segment, data.shape[0], data.shape[1], data.tobytes(),
                             model_to_bytes(exemplar.model), exemplar.own_log_likelihood))
                    except sqlite3.IntegrityError:
                        raise KnowledgeBaseError(f"{self.path}: the exemplar of segment {exemplar.segment} is saved "
                                                 f"already (by another run?); it is not overwritten") from None
                    exemplars.add(exemplar.segment)
                self.db.execute(
                    "INSERT OR REPLACE INTO nodes VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (node.id, node.parent, node.depth, int(node.has_model),
                     model_to_bytes(node.model) if node.has_model else None, node.radius, node.formation_cutoff,
                     node.placements, node.revision, json.dumps(list(node.children)),
                     json.dumps([e.segment for e in node.pool]), json.dumps([e.segment for e in node.members]),
                     np.asarray(node.distance_history, dtype="<f8").tobytes()))
                revisions[node.id] = node.revision
                let_go = held.get(node.id, frozenset())
                held[node.id] = frozenset(e.segment for e in list(node.pool) + list(node.members))
                orphans |= let_go - held[node.id]
            for edge in edges:
                key = (edge.from_, edge.to)
                if not _is_int(edge.count, 1, MAX_COUNT):
                    raise KnowledgeBaseError(f"{self.path}: transition {edge.from_} -> {edge.to} has count "
                                             f"{edge.count}, out of range 1..2^53 (an overflowing counter?); "
                                             f"not saved, everything saved before is kept")
                if self._saved_edges.get(key) != edge.count:
                    self.db.execute("INSERT OR REPLACE INTO edges VALUES (?, ?, ?)", (edge.from_, edge.to, edge.count))
                    edge_counts[key] = edge.count
            for s in segments:
                if s.number in self._saved_segments or s.number in inserted:  # its group changed since
                    self.db.execute("UPDATE segments SET final_node = ? WHERE number = ?", (s.final_node, s.number))
                    continue
                try:
                    self.db.execute(
                        "INSERT INTO segments VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (s.number, self.session or 0, s.source, s.start, s.end, s.node, s.final_node,
                         int(s.recognized), int(s.learned), float(s.distance)))
                except sqlite3.IntegrityError:
                    raise KnowledgeBaseError(self._segment_taken(s.number)) from None
                inserted.add(s.number)
            for node_id, members in formed:
                self.db.executemany("UPDATE segments SET final_node = ? WHERE number = ?",
                                    [(node_id, m) for m in members])
            # The tree dropped them (tree.max_kept_exemplars, a node's caps): nothing reads them again, and kept
            # they grew the file by every segment ever learned (30 MB per 1000; opening one of 1.2 GB took 4 s
            # more than one of 32 MB holding the same tree, PRAGMA quick_check reading every page).
            orphans -= {s for kept in held.values() for s in kept}
            ordered = sorted(orphans)
            for first in range(0, len(ordered), 500):  # (within SQLite's limit on a statement's parameters)
                part = ordered[first:first + 500]
                self.db.execute(f"DELETE FROM exemplars WHERE segment IN ({', '.join('?' * len(part))})", part)
            self._set_meta("last_primitive", last_primitive)
            self._set_meta("next_segment", next_segment)
        # Only what was committed counts as saved (a failed transaction is written again next time).
        self._held = held
        self._saved_revisions.update(revisions)
        self._saved_exemplars |= exemplars
        self._saved_edges.update(edge_counts)
        self._saved_segments |= inserted

    def _held_now(self) -> tuple[dict[int, frozenset], set[int]]:
        """The exemplars each saved node holds, and those saved that none holds (left by an earlier primctl,
        which kept every exemplar ever saved)."""
        held = {}
        for node_id, pool, members in self.db.execute("SELECT id, pool, members FROM nodes"):
            try:
                held[node_id] = frozenset(json.loads(pool)) | frozenset(json.loads(members))
            except (TypeError, ValueError):
                raise self._damaged(f"node {node_id}: its pool or members are not lists of segments") from None
        kept = {s for segments in held.values() for s in segments}
        saved = {row[0] for row in self.db.execute("SELECT segment FROM exemplars")}
        return held, saved - kept

    def _segment_taken(self, number: int) -> str:
        row = self.db.execute("SELECT session, source, start, \"end\" FROM segments WHERE number = ?",
                              (number,)).fetchone()
        where = f" (session {row[0]}, {row[1]} frames {row[2]}-{row[3]})" if row else ""
        return (f"{self.path}: segment {number} is saved already{where}; it is not overwritten (was the knowledge "
                f"base changed by another run?)")

    def restore(self, tree_settings: _core.TreeSettings | None = None) -> Restored | None:
        """The saved learner state, or None for a knowledge base with nothing learned yet: one consistent state,
        read in one transaction while a writer may go on."""
        with self.reading():
            return self._restore(tree_settings)

    def _restore(self, tree_settings: _core.TreeSettings | None) -> Restored | None:
        # No node saved but segments numbered (a live session whose segments were all too short to learn: the
        # engine's deltas name changed nodes only) is restored as the root alone, so that numbering goes on.
        # The next segment is numbered past every one saved, whatever meta says: from at or below one (a meta
        # value lost or behind), learn numbered a segment as one saved and stopped at its save, a session begun
        # and the file changed.
        self._reading_part = "segments"
        newest = max((n for (n,) in self.db.execute("SELECT MAX(number) FROM segments UNION ALL "
                                                    "SELECT MAX(segment) FROM exemplars") if n is not None),
                     default=-1)
        if not _is_int(newest, -1, MAX_COUNT - 1):
            raise self._damaged(f"segment {shown(newest, 40)} is not numbered in 0..2^53")
        self._reading_part = None
        next_segment = max(int(self.meta("next_segment", 0)), newest + 1)
        if self.is_empty() and not next_segment:
            return None
        where = self.path
        for key in _META_CHECKS:  # every meta value checked, whichever this command goes on to use
            self.meta(key)
        dimension_saved = int(self._required_meta("dimension"))
        channels = self._required_meta("channels")  # what generate, show and the exports name the values by
        if dimension_saved != -1 and len(channels) != dimension_saved:
            raise self._damaged(f"meta 'channels' names {len(channels)} channels, its primitives have "
                                f"{dimension_saved}")
        rows = self.db.execute("SELECT * FROM nodes ORDER BY id").fetchall()
        lists = {}  # node -> the segments of its pool and of its members
        for row in rows:
            self._reading_part = f"node {row[0]}"
            lists[row[0]] = (json.loads(row[10]), json.loads(row[11]))
        # Only the exemplars the tree holds: a file an earlier primctl wrote keeps every exemplar ever saved
        # (history), the tree at most tree.max_kept_exemplars, so reading them all grew with every session.
        held = sorted({s for pool, members in lists.values() for s in pool + members if _is_int(s, 0, MAX_COUNT)})
        exemplars = {}
        for first in range(0, len(held), 500):  # (within SQLite's limit on the parameters of one statement)
            part = held[first:first + 500]
            for segment, frames, dimension, blob, model, own in self.db.execute(
                    f"SELECT * FROM exemplars WHERE segment IN ({', '.join('?' * len(part))})", part):
                self._reading_part = f"exemplar {segment}"
                values = np.frombuffer(blob, dtype="<f8")
                if values.size != frames * dimension:
                    raise KnowledgeBaseError(f"{where}: exemplar {segment} is damaged ({values.size} values for "
                                             f"{frames} x {dimension})")
                values = values.reshape(frames, dimension).copy()
                model = model_from_bytes(model, f"{where}: exemplar {segment}")
                _check_own_fit(self, segment, values, model, own)
                exemplars[segment] = _core.Exemplar(segment, values, model, own)
        nodes = []
        for (node_id, parent, depth, has_model, model, radius, cutoff, placements, revision, children, pool,
             members, history) in rows:
            self._reading_part = f"node {node_id}"
            if not (_is_int(placements, 0, MAX_COUNT) and _is_int(revision, 0, MAX_COUNT)):
                raise self._damaged(f"node {node_id}: placements {shown(placements, 40)}, revision "
                                    f"{shown(revision, 40)} are not counts in 0..2^53")
            node = _core.TreeNode()
            node.id, node.parent, node.depth, node.has_model = node_id, parent, depth, bool(has_model)
            if has_model:
                node.model = model_from_bytes(model, f"{where}: node {node_id}")
            node.radius, node.formation_cutoff = radius, cutoff
            node.placements, node.revision = placements, revision
            node.distance_history = list(np.frombuffer(history, dtype="<f8"))
            node.children = json.loads(children)
            try:
                node.pool = [exemplars[s] for s in lists[node_id][0]]
                node.members = [exemplars[s] for s in lists[node_id][1]]
            except KeyError as missing:
                raise KnowledgeBaseError(f"{where}: node {node_id} refers to missing exemplar {missing}") from None
            nodes.append(node)
        if not nodes:
            nodes.append(_core.TreeNode())  # the root (id 0, no parent, no model)
        self._reading_part = "meta 'config'"
        config = self.meta("config", {})
        if tree_settings is None:
            tree_settings = config_from_dict({"tree": config.get("tree", {})}).tree.to_core()
        self._reading_part = "edges"
        edges, totals = [], {}
        for a, b, c in self.db.execute("SELECT * FROM edges"):
            totals[a] = totals.get(a, 0) + c if _is_int(c, 1, MAX_COUNT) else None
            if totals[a] is None or totals[a] > MAX_COUNT:
                raise self._damaged(f"transition {a} -> {b}: count {shown(c, 40)} is out of range 1..2^53 (with "
                                    f"the other transitions from {a})")
            edges.append(_core.GraphEdge(a, b, c))
        self._reading_part = None
        try:
            tree = _core.PrimitiveTree.restore(tree_settings, dimension_saved, nodes)
            graph = _core.PrimitiveGraph.restore([n.id for n in nodes if n.id != 0], edges)
        except ValueError as error:
            raise KnowledgeBaseError(f"{where}: inconsistent ({error})") from None
        last_primitive = int(self.meta("last_primitive", -1))
        if last_primitive != -1 and last_primitive not in set(graph.nodes):
            raise self._damaged(f"meta 'last_primitive' = {last_primitive} is not a primitive of the graph")
        self._saved_exemplars |= set(exemplars)
        self._saved_revisions.update({node.id: node.revision for node in nodes})
        self._saved_edges = {(e.from_, e.to): e.count for e in edges}
        return Restored(tree=tree, graph=graph, last_primitive=last_primitive,
                        next_segment=next_segment, config=config, names=self.names())

    # -- reading for people
    def sessions(self) -> list[dict]:
        with self.reading():
            return self._sessions()

    def _sessions(self) -> list[dict]:
        out = []
        for sid, started, finished, command, version in self.db.execute("SELECT * FROM sessions ORDER BY id"):
            files = [dict(source=s, frames=f, segments=n, finished=bool(done)) for s, f, n, done in self.db.execute(
                "SELECT source, frames, segments, finished FROM session_files WHERE session = ? ORDER BY position",
                (sid,))]
            out.append(dict(id=sid, started=started, finished=finished, command=command, version=version,
                            files=files))
        return out

    def segment_rows(self) -> list[dict]:
        columns = ["number", "session", "source", "start", "end", "node", "final_node", "recognized", "learned",
                   "distance"]
        with self.reading():
            rows = [dict(zip(columns, row)) for row in self.db.execute('SELECT * FROM segments ORDER BY number')]
        for row in rows:  # checked: a value of another type (a file edited by hand) would go into reports as is
            counts = [row[k] for k in ("number", "session", "node", "final_node")]
            # (frame numbers are the source's own: any 64-bit number, as the engine takes them)
            frames = [row[k] for k in ("start", "end")]
            if not (all(_is_int(v, 0, MAX_COUNT) for v in counts) and all(_is_int(v, -2 ** 63, 2 ** 63 - 1)
                                                                            for v in frames)
                    and row["start"] <= row["end"]
                    and row["recognized"] in (0, 1) and row["learned"] in (0, 1) and isinstance(row["source"], str)
                    and isinstance(row["distance"], (int, float))):
                raise self._damaged(f"segment {shown(row['number'], 40)}: "
                                    f"{shown({k: v for k, v in row.items() if k != 'source'}, 200)}")
        return rows

    def close(self) -> None:
        """Closes the file; a writer lets go of its lock (after the connection, so that the next writer finds
        the file complete)."""
        try:
            self.db.close()
        finally:
            if self.lock is not None:
                self.lock.release()


def _plain_name(path: str) -> str:
    """The file's name for sqlite3.connect: absolute, since SQLite takes a name beginning with "file:" for a URI
    (another file: file:x.sqlite opened x.sqlite)."""
    return os.path.abspath(path)


def _read_only_uri(path: str, immutable: bool = False) -> str:
    # (quoted as the bytes the file system names it by: a name in another encoding is not UTF-8 text)
    return ("file:" + urllib.parse.quote(os.fsencode(os.path.abspath(path))) + "?mode=ro"
            + ("&immutable=1" if immutable else ""))


def _connect_reader(path: str, shared: bool) -> sqlite3.Connection:
    """A connection for reading. Nothing is written through it (KnowledgeBase refuses to), but where the file
    and its folder can be written it is an ordinary one, so that the last connection to close tidies the
    journal files away as usual. Otherwise it is read-only; and in a folder that cannot be written (so no -shm
    can be made there) with no journal left beside the file, the file is read as immutable: nobody can be
    writing it there. A file this reader cannot write, with no journal beside it and no writer holding its lock,
    is read as immutable too: all it holds is in the file, and a read-only connection would leave a -wal and a
    -shm of this reader's beside it (SQLite makes them and only a writer removes them), through which the
    file's owner could not write it afterwards."""
    if os.access(path, os.W_OK) and os.access(os.path.dirname(os.path.abspath(path)), os.W_OK):
        return sqlite3.connect(_plain_name(path), check_same_thread=not shared)
    if not any(os.path.exists(path + suffix) for suffix in ("-wal", "-shm")) and writer_of(path) is None:
        return sqlite3.connect(_read_only_uri(path, immutable=True), uri=True, check_same_thread=not shared)
    db = sqlite3.connect(_read_only_uri(path), uri=True, check_same_thread=not shared)
    try:
        db.execute("PRAGMA schema_version").fetchone()
        return db
    except sqlite3.OperationalError:
        db.close()
        folder = os.path.dirname(os.path.abspath(path))
        if os.access(folder, os.W_OK):
            raise
        if os.path.exists(path + "-wal"):
            # What its last writer saved is (also) in the -wal, which SQLite reads through an index it keeps in
            # the -shm beside it, and makes if it is missing: it cannot, here. (Read as immutable, the file
            # alone would show an older state, or nothing learned.)
            if not os.path.exists(path + "-shm"):
                raise KnowledgeBaseError(
                    f"{path}: what it holds is partly in {path}-wal, which cannot be read without "
                    f"{os.path.basename(path)}-shm beside it, and the folder {folder} is read-only (SQLite "
                    f"makes that file there; a copy left it out?): copy {os.path.basename(path)} and its -wal "
                    f"into a folder that can be written and read it there; left untouched") from None
            raise
    return sqlite3.connect(_read_only_uri(path, immutable=True), uri=True, check_same_thread=not shared)


def _check_writable(path: str) -> None:
    try:
        os.close(os.open(path, os.O_WRONLY | os.O_CLOEXEC))
    except OSError as error:
        if error.errno in _READ_ONLY_ERRNOS:
            raise KnowledgeBaseError(f"{path}: read-only ({error.strerror}); primctl cannot write to it") from None
        raise KnowledgeBaseError(f"{path}: cannot be written ({error.strerror or error})") from None
    names = os.stat(path).st_nlink
    if names > 1:
        # SQLite keeps the journal beside the file by the name it was opened by, and the writer lock is by name:
        # writers through two names would write two journals of one file, which damages it.
        raise KnowledgeBaseError(f"{path}: a file of {names} names (hard links: ln, cp -l, a snapshot tool's), "
                                 f"which SQLite cannot write safely (it keeps the journal by name: writers through "
                                 f"two names damage it); learn into a copy of it (cp), or remove its other "
                                 f"names; left untouched")
    # SQLite writes the file through its -wal and -shm: ones this user cannot write (left by another user's
    # read-only connection: an older primctl's reader, the sqlite3 shell) make it read-only.
    for suffix in ("-wal", "-shm"):
        try:
            status = os.stat(path + suffix)
        except OSError:
            continue
        if not os.access(path + suffix, os.W_OK):
            name = os.path.basename(path)
            empty = os.path.getsize(path + "-wal") == 0 if os.path.exists(path + "-wal") else True
            advice = (f"with nobody reading or writing it, remove {name}-wal (it is empty: nothing is lost) and "
                      f"{name}-shm" if empty else
                      f"{name}-wal holds saves not yet in the file: open it as that user first (primctl kb info), "
                      f"which writes them into it")
            raise KnowledgeBaseError(f"{path}: read-only for this user through {name}{suffix} beside it, which "
                                     f"user {_user(status.st_uid)} made and this one cannot write (SQLite writes the "
                                     f"knowledge base through it); {advice}; left untouched")


def _user(uid: int) -> str:
    try:
        return f"{pwd.getpwuid(uid).pw_name} (uid {uid})"
    except KeyError:
        return f"uid {uid}"


def open_knowledge_base(path: str | os.PathLike, create: bool = False, shared: bool = False,
                        fresh: str | None = None) -> KnowledgeBase:
    """create=True opens it for writing (making it if needed): the one writer, holding the lock until close();
    otherwise a reader (read-only, no lock). shared: the connection may be used from another thread (the caller
    serialises the use). fresh (a writer), a command ("primctl demo"): what the file held is removed first, under
    the lock, if only sessions of that command made it (anything else, or a file that is no knowledge base, is
    refused and left as it was)."""
    path = os.fspath(path)
    special = special_file(path)
    if special is not None:
        raise KnowledgeBaseError(f"{path}: {special}, not a knowledge base file; left untouched")
    if path.endswith(os.sep) and not os.path.isdir(path):
        # (SQLite opens "kb.sqlite/" as kb.sqlite, which the checks here would take for missing: a writer made its
        # tables again over a knowledge base, "table meta already exists", or made a file named as the folder)
        there = path.rstrip(os.sep)
        raise KnowledgeBaseError(f"{path}: a folder's name (it ends with '{os.sep}'), but a knowledge base is a file"
                                 + (f": {there} is one, name it without the '{os.sep}'" if os.path.isfile(there)
                                    else f" (such as {path}kb.sqlite)") + "; nothing was written")
    lock = None
    if create:
        folder = os.path.dirname(os.path.abspath(path))
        try:
            os.makedirs(folder, exist_ok=True)
        except OSError as error:
            raise KnowledgeBaseError(f"{path}: cannot make its folder ({error.strerror or error})") from None
        lock = WriterLock(path).acquire()
    try:
        if fresh and lock is not None:
            _check_replaceable(path, fresh)
            for suffix in ("", "-wal", "-shm"):
                if os.path.exists(path + suffix):
                    os.remove(path + suffix)
        return _open(path, create, shared, lock)
    except BaseException:
        if lock is not None:
            lock.release()
        raise


def _check_replaceable(path: str, command: str) -> None:
    """KnowledgeBaseError unless the file at `path` (if any) is a knowledge base that only sessions of `command`
    made, which may be emptied to start anew: another command's sessions are somebody's learning."""
    if not os.path.exists(path) or (os.path.isfile(path) and os.path.getsize(path) == 0):
        return
    try:
        kb = open_knowledge_base(path)
    except KnowledgeBaseError as error:
        said = str(error).removesuffix("; left untouched")
        raise KnowledgeBaseError(f"{said}; {command} would have replaced it with a new knowledge base: move it or "
                                 f"give another folder; left untouched") from None
    advice = f"{command} --keep continues it, or give another folder; left untouched"
    try:
        others = [s for s in kb.sessions() if s["command"] != command]
    finally:
        kb.close()
    if others:
        commands = sorted({shown(s["command"].split(" --")[0].split(" /")[0], 40) for s in others})
        raise KnowledgeBaseError(f"{path}: holds {len(others)} session{'s' if len(others) > 1 else ''} of other "
                                 f"commands than {command} ({', '.join(commands)}), which a new one would erase: "
                                 f"{advice}")


def _open(path: str, create: bool, shared: bool, lock: WriterLock | None) -> KnowledgeBase:
    exists = os.path.exists(path)
    if not exists and not create:
        raise KnowledgeBaseError(f"{path}: no such knowledge base")
    if exists:
        try:
            with open(path, "rb") as handle:
                head = handle.read(16)
        except OSError as error:
            raise KnowledgeBaseError(f"{path}: cannot be read ({error.strerror or error})") from None
        if head and head != b"SQLite format 3\x00":
            raise KnowledgeBaseError(f"{path}: not a primctl knowledge base (not an SQLite file); left untouched")
        if not head and not create:
            raise KnowledgeBaseError(f"{path}: empty, nothing learned yet (its first writer has not written it)")
        if create:
            _check_writable(path)
        if head:
            _refuse_journal_of_another(path, writing=lock is not None)
    db = None
    try:
        db = (sqlite3.connect(_plain_name(path), check_same_thread=not shared) if create
              else _connect_reader(path, shared))
        db.execute("PRAGMA foreign_keys = ON")
        if exists and os.path.getsize(path) > 0:
            app = db.execute("PRAGMA application_id").fetchone()[0]
            if app != APPLICATION_ID:
                db.close()
                raise KnowledgeBaseError(f"{path}: an SQLite file but not a primctl knowledge base; left untouched")
            check = db.execute("PRAGMA quick_check").fetchone()[0]
            if check != "ok":
                db.close()
                raise KnowledgeBaseError(f"{path}: damaged ({check}); left untouched")
            version = int(db.execute("PRAGMA user_version").fetchone()[0])
            if version > SCHEMA_VERSION:
                db.close()
                raise KnowledgeBaseError(f"{path}: written by a newer primctl (schema {version}, this one reads "
                                         f"up to {SCHEMA_VERSION}); left untouched")
            if version < 1:
                db.close()
                raise KnowledgeBaseError(f"{path}: schema version {version} is unknown; left untouched")
            missing = _missing_schema(db, version)
            if missing:
                db.close()
                raise KnowledgeBaseError(f"{path}: damaged ({missing}); left untouched")
            if create and version < SCHEMA_VERSION:
                _migrate(db, version)
            if create:
                db.executescript(f"BEGIN; {_MARK} COMMIT;")
        else:  # one transaction: a reader meanwhile sees an empty file or a whole new knowledge base
            created = json.dumps(_now()).replace("'", "''")
            db.executescript(f"BEGIN; {_SCHEMA} PRAGMA application_id = {APPLICATION_ID}; "
                             f"PRAGMA user_version = {SCHEMA_VERSION}; "
                             f"INSERT INTO meta (key, value) VALUES ('created', '{created}'); {_MARK} COMMIT;")
        if create:
            db.execute("PRAGMA journal_mode = WAL")
            db.execute("PRAGMA synchronous = NORMAL")
    except sqlite3.DatabaseError as error:
        if db is not None:
            db.close()
        if create and not exists:  # (under the writer's lock: nobody else made it meanwhile)
            _remove_unmade(path)
            raise KnowledgeBaseError(f"{path}: cannot be made: {_cause(error)}; nothing was left there") from None
        raise _explained(path, error, create) from None
    except BaseException:
        if db is not None:
            db.close()
        if create and not exists:
            _remove_unmade(path)
        raise
    return KnowledgeBase(path, db, lock)


_MALFORMED = "malformed"  # (what _created says of a file that SQLite finds damaged)


def _created(uri: str):
    """The meta 'created' of the knowledge base a read-only URI opens; _MALFORMED if SQLite finds it damaged;
    None if it cannot be read otherwise."""
    try:
        db = sqlite3.connect(uri, uri=True)
    except sqlite3.Error:
        return None
    try:
        row = db.execute("SELECT value FROM meta WHERE key = 'created'").fetchone()
        return row[0] if row else None
    except sqlite3.DatabaseError as error:
        text = str(error).lower()
        return _MALFORMED if "malformed" in text or "not a database" in text else None
    finally:
        db.close()


def _refuse_journal_of_another(path: str, writing: bool = False) -> None:
    """KnowledgeBaseError when <path>-wal was written to another knowledge base: SQLite ties a journal to its file
    by name only, and would apply it (a killed writer's journal, the file then replaced by another one: mv) and
    write it into the file when the last connection closes. The file alone and the file with its journal must
    be the same knowledge base (made at the same time, meta 'created'), and the journal must fit the file (a
    journal of another file's pages makes it read as damaged). Read-only connections only: they never write
    the journal into the file."""
    try:
        if os.path.getsize(path + "-wal") == 0:
            return
    except OSError:
        return  # no journal (or one that cannot be looked at: SQLite says what is wrong)
    alone = _created(_read_only_uri(path, immutable=True))  # (immutable: the journal is not read)
    if alone is None or alone == _MALFORMED:
        return  # (the file itself is damaged, or is being made: the checks that follow say so)
    joined = _created(_read_only_uri(path))
    if joined is None or joined == alone:
        _refuse_journal_of_another_save(path, writing)
        return
    name = os.path.basename(path)
    made = lambda value: shown(value.strip('"'), 40)
    if joined == _MALFORMED:
        raise KnowledgeBaseError(f"{path}: {path}-wal beside it does not fit it (read with it, the file is damaged; "
                                 f"alone it is whole): what a killed writer of another knowledge base left, or a "
                                 f"journal of this one at another state than the file (an older copy of the file or "
                                 f"of the journal put back), which SQLite would write into this file; move "
                                 f"{name}-wal away (beside the file it was written over, named as its -wal, it "
                                 f"completes that one); left untouched")
    raise KnowledgeBaseError(f"{path}: {path}-wal beside it belongs to another knowledge base (made {made(joined)}, "
                             f"this one {made(alone)}): what a killed writer of another knowledge base left, which "
                             f"SQLite would write into this file; move {name}-wal away (beside the knowledge base "
                             f"it belongs to, named as its -wal, it completes that one); left untouched")


def _files_state(path: str) -> tuple:
    """What changes when the file or its journal is written (sizes, modification times, inodes)."""
    state = []
    for suffix in ("", "-wal"):
        try:
            status = os.stat(path + suffix)
            state.append((status.st_ino, status.st_size, status.st_mtime_ns))
        except OSError:
            state.append(None)
    return tuple(state)


def _refuse_journal_of_another_save(path: str, writing: bool = False) -> None:
    """KnowledgeBaseError when <path>-wal is of this knowledge base but was not written over the file as it is:
    the file is older than the state the journal continues (a backup copy put back beside the newer file's
    journal), or newer than the journal's last save (an old journal put back). SQLite would lay the journal's
    pages over the file's, and the two would mix without a word: a session's files without the session, say.
    A reader beside a live writer (it holds the lock) does not look: the journal is the writer's own, and its
    checkpoints move the file on while it is read; one that finds a mismatch refuses only if no writer started
    meanwhile and neither file changed while it looked. writing: the caller is the writer, holding the lock."""
    if not writing and writer_of(path) is not None:
        return
    before = _files_state(path)
    page, at = _file_mark(path)
    saves = _journal_saves(path, page)
    if saves is None:
        return  # (no mark in the journal: written by a primctl without it, or not to be told)
    first, last = saves
    if first - 1 <= at <= last:
        return
    if not writing and (writer_of(path) is not None or _files_state(path) != before):
        return
    name = os.path.basename(path)
    said = "never saved with a mark" if at < 0 else f"at save {at}"
    if at < first - 1:
        why = (f"was written over a newer state of this knowledge base than the file holds (it continues from save "
               f"{first - 1}, the file is {said}): the file is an older copy of it (a backup put back while the "
               f"newer file's journal stayed?)")
    else:
        why = (f"is older than the file (its saves end at {last}, the file is {said}): a journal of an earlier "
               f"state of it put back?")
    raise KnowledgeBaseError(f"{path}: {path}-wal beside it {why}; SQLite would lay the journal over the file and "
                             f"mix the two. Left untouched: to use the file as it is, move {name}-wal away; to go "
                             f"on from what the journal holds, put back the file it was written over")


def _file_mark(path: str) -> tuple[int | None, int]:
    """(the page of the mark's table, its one page, or None; the saves it is at, -1 where it has none) of the file
    alone (its journal not read)."""
    try:
        db = sqlite3.connect(_read_only_uri(path, immutable=True), uri=True)
    except sqlite3.Error:
        return None, -1
    try:
        row = db.execute("SELECT rootpage FROM sqlite_master WHERE type = 'table' AND name = ?",
                         (_MARK_TABLE,)).fetchone()
        page = int(row[0]) if row and isinstance(row[0], int) and row[0] > 1 else None
    except sqlite3.DatabaseError:
        page = None
    try:
        row = db.execute(f"SELECT saves FROM {_MARK_TABLE} WHERE id = 1").fetchone()
        return page, int(row[0]) if row and isinstance(row[0], int) else -1
    except sqlite3.DatabaseError:
        return page, -1
    finally:
        db.close()


_WAL_MAGIC = (0x377F0682, 0x377F0683)  # (the low bit: the checksums' words are big-endian)
_WAL_READ_LIMIT = 1 << 30              # a journal larger than this is not looked into


def _journal_saves(path: str, page_number: int | None) -> tuple[int, int] | None:
    """(first, last) saves the mark has in the journal's committed frames (those SQLite would replay: the
    header's salts, checksums that hold, up to the last commit), or None where it cannot tell: no frame of the
    mark's page, or a journal that does not read as one. The page is the one the file alone names; where the
    file has no mark yet (made before it), the one frame whose page is a mark's row (no other table's row is
    an integer key and one integer)."""
    wal = path + "-wal"
    try:
        size = os.path.getsize(wal)
        if size < 32 or size > _WAL_READ_LIMIT:
            return None
        with open(wal, "rb") as handle:
            header = handle.read(32)
            magic, _, page_size, _, salt1, salt2, check1, check2 = struct.unpack(">8I", header)
            if magic not in _WAL_MAGIC or page_size < 512 or page_size & (page_size - 1):
                return None
            order = ">" if magic & 1 else "<"
            if _wal_checksum(header[:24], order, 0, 0) != (check1, check2):
                return None
            sums, pending, committed = (check1, check2), [], []
            while True:
                frame = handle.read(24 + page_size)
                if len(frame) < 24 + page_size:
                    break
                number, commit, s1, s2, c1, c2 = struct.unpack(">6I", frame[:24])
                if (s1, s2) != (salt1, salt2):
                    break
                sums = _wal_checksum(frame[:8] + frame[24:], order, *sums)
                if sums != (c1, c2):
                    break
                if page_number is None or number == page_number:
                    value = _mark_saves(frame[24:])
                    if value is None and page_number is not None:
                        return None
                    if value is not None:
                        page_number = number
                        pending.append(value)
                if commit:
                    committed += pending
                    pending = []
    except (OSError, struct.error):
        return None
    return (committed[0], committed[-1]) if committed else None


_CHECKSUM_POWERS: dict[int, np.ndarray] = {}


def _checksum_powers(pairs: int) -> np.ndarray:
    """M^(pairs - 1 - k) for k < pairs, then M^pairs (uint64, wrapping: exact modulo 2^32), M = [[1, 1], [1, 2]]:
    the matrix of one step of the journal checksum (s0 += a + s1; s1 += b + s0)."""
    if pairs not in _CHECKSUM_POWERS:
        powers = np.empty((pairs + 1, 2, 2), dtype=np.uint64)
        power = np.eye(2, dtype=np.uint64)
        step = np.array([[1, 1], [1, 2]], dtype=np.uint64)
        for j in range(pairs + 1):
            powers[pairs - 1 - j if j < pairs else pairs] = power
            power = step @ power
        _CHECKSUM_POWERS[pairs] = np.ascontiguousarray(powers)
    return _CHECKSUM_POWERS[pairs]


def _wal_checksum(data: bytes, order: str, s0: int, s1: int) -> tuple[int, int]:
    """SQLite's journal checksum, continued from (s0, s1), over data (a multiple of 8 bytes): each pair of words
    (a, b) does s0 += a + s1, s1 += b + s0 (modulo 2^32), a linear step, summed here at once over the pairs."""
    words = np.frombuffer(data, dtype=np.dtype(np.uint32).newbyteorder(order)).astype(np.uint64)
    pairs = len(words) // 2
    powers = _checksum_powers(pairs)
    a = words[0::2]
    both = a + words[1::2]  # each pair's own part: (a, a + b) added to (s0, s1)
    last = powers[pairs]
    with np.errstate(over="ignore"):
        t0 = int(np.dot(powers[:pairs, 0, 0], a)) + int(np.dot(powers[:pairs, 0, 1], both))
        t1 = int(np.dot(powers[:pairs, 1, 0], a)) + int(np.dot(powers[:pairs, 1, 1], both))
    t0 += int(last[0, 0]) * s0 + int(last[0, 1]) * s1
    t1 += int(last[1, 0]) * s0 + int(last[1, 1]) * s1
    return t0 & 0xFFFFFFFF, t1 & 0xFFFFFFFF


def _varint(data: bytes, at: int) -> tuple[int, int]:
    """SQLite's variable-length integer at `at`: (value, the offset after it)."""
    value = 0
    for k in range(8):
        byte = data[at + k]
        value = (value << 7) | (byte & 0x7F)
        if not byte & 0x80:
            return value, at + k + 1
    return (value << 8) | data[at + 8], at + 9


def _mark_saves(page: bytes) -> int | None:
    """The saves of the mark's row in an image of its table's page (a table leaf of one row: id, saves), or
    None where the page is not that."""
    try:
        if page[0] != 13 or struct.unpack(">H", page[3:5])[0] != 1:
            return None
        at = struct.unpack(">H", page[8:10])[0]
        _, at = _varint(page, at)  # the payload's size
        rowid, at = _varint(page, at)
        header_size, body = _varint(page, at)
        body_start = at + header_size
        types = []
        while body < body_start:
            kind, body = _varint(page, body)
            types.append(kind)
        if rowid != 1 or len(types) != 2 or types[0] != 0:
            return None
        kind = types[1]
        if kind in (8, 9):
            return kind - 8
        width = {1: 1, 2: 2, 3: 3, 4: 4, 5: 6, 6: 8}.get(kind)
        if width is None:
            return None
        return int.from_bytes(page[body_start:body_start + width], "big", signed=True)
    except (IndexError, struct.error):
        return None


def _remove_unmade(path: str) -> None:
    """Removes what a failed making of a new knowledge base left (an empty file, SQLite's side files)."""
    for suffix in ("", "-journal", "-wal", "-shm"):
        try:
            os.remove(path + suffix)
        except OSError:  # not there; or what cannot be removed, which the next writer finds empty and fills
            pass


def _migrate(db: sqlite3.Connection, version: int) -> None:
    """Brings a knowledge base of an older schema to this one, in one transaction (a reader meanwhile sees the
    old schema or the new one, whole): tables are added, none is changed."""
    steps = " ".join(_MIGRATIONS[v] for v in range(version + 1, SCHEMA_VERSION + 1))
    db.executescript(f"BEGIN; {steps} PRAGMA user_version = {SCHEMA_VERSION}; COMMIT;")


def _schema_columns(schema: str) -> dict[str, list[str]]:
    """The columns of every table of a schema, as SQLite lists them."""
    db = sqlite3.connect(":memory:")
    try:
        db.executescript(schema)
        tables = [row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        return {table: [row[1] for row in db.execute(f'PRAGMA table_info("{table}")')] for table in tables}
    finally:
        db.close()


_SCHEMA_COLUMNS = {version: _schema_columns(schema) for version, schema in _SCHEMAS.items()}


def _missing_schema(db: sqlite3.Connection, version: int = SCHEMA_VERSION) -> str | None:
    """What of its version's schema a knowledge base lacks (a table dropped or changed by hand), or None."""
    for table, columns in _SCHEMA_COLUMNS[version].items():
        found = [row[1] for row in db.execute(f'PRAGMA table_info("{table}")')]
        if not found:
            return f"table {table} is missing"
        if found != columns:
            return f"table {table} has the columns {', '.join(found)}, not {', '.join(columns)}"
    return None


def _explained(path: str, error: sqlite3.DatabaseError, writing: bool) -> KnowledgeBaseError:
    text = str(error)
    if isinstance(error, sqlite3.OperationalError):
        if "readonly" in text or "read-only" in text:
            return KnowledgeBaseError(f"{path}: read-only ({text}); primctl cannot write to it")
        if "full" in text or "i/o" in text.lower():
            return KnowledgeBaseError(f"{path}: cannot be {'written' if writing else 'read'}: {_cause(error)}; left "
                                      f"as it was")
        if "locked" in text or "busy" in text:  # (primctl's own writers are told by the lock, WriterLock)
            return KnowledgeBaseError(f"{path}: in use by another program ({text}: one that is not primctl, such as "
                                      f"the sqlite3 shell or a backup, holds it); run the command again when it has "
                                      f"done; left untouched")
    return KnowledgeBaseError(f"{path}: not a usable knowledge base ({text}); left untouched")


# Tables whose settings must not change while a knowledge base grows: they decide what the learned models mean.
FROZEN_TABLES = ("input", "tree")


def config_dict(config: Config) -> dict:
    """The settings a knowledge base records (meta `config`): those a configuration file sets (the tree's mirror
    map is not one: it follows from the channels the knowledge base records)."""
    out = {table: dataclasses.asdict(getattr(config, table))
           for table in ("input", "segmentation", "tree", "recognition", "learner")}
    for derived in DERIVED_TREE_FIELDS:
        out["tree"].pop(derived, None)
    return out


def check_compatible(kb: KnowledgeBase, config: Config) -> None:
    """KnowledgeBaseError when `config` changes a frozen setting the knowledge base was built with."""
    saved = kb.meta("config") or {}
    current = config_dict(config)
    for table in FROZEN_TABLES:
        for key, value in current[table].items():
            if table in saved and key in saved[table] and saved[table][key] != value:
                raise KnowledgeBaseError(
                    f"{kb.path}: was built with {table}.{key} = {saved[table][key]!r}, the configuration says "
                    f"{value!r}; learn into a new knowledge base to change it")
