"""The knowledge base: what primctl has learned, persisted in SQLite (stdlib sqlite3).

One file holds the primitive tree (nodes with their group HMMs, pools and members), the exemplar segments
(their data and HMMs), the primitive graph, the history of segments and the sessions and files that built it.
Every change is written in one transaction, so an interrupted run loses at most the segment in flight. Loading
restores the learner exactly: the same next input gives the same placements. A file that is not a primctl
knowledge base, is damaged, or was written by a newer schema is refused with a clear message and never
written to.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import sqlite3

import numpy as np

from primctl import __version__, _core

SCHEMA_VERSION = 1
APPLICATION_ID = 0x7072696D  # "prim": marks the file as a primctl knowledge base

_SCHEMA = """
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


class KnowledgeBaseError(ValueError):
    """The knowledge base file cannot be used; the message names it and says why."""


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


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


class KnowledgeBase:
    """An open knowledge base. Use `open_knowledge_base(path, create=...)`."""

    def __init__(self, path: str, connection: sqlite3.Connection):
        self.path = path
        self.db = connection
        self.session: int | None = None
        self._saved_revisions: dict[int, int] = {}
        self._saved_exemplars: set[int] = set()
        self._saved_edges: dict[tuple[int, int], int] = {}
        self._segment_position = 0

    # -- metadata
    def meta(self, key: str, default=None):
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return json.loads(row[0]) if row else default

    def is_empty(self) -> bool:
        return self.db.execute("SELECT COUNT(*) FROM nodes").fetchone()[0] == 0

    def _set_meta(self, key: str, value) -> None:
        self.db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)", (key, json.dumps(value)))

    # -- sessions
    def begin_session(self, command: str) -> int:
        with self.db:
            cursor = self.db.execute("INSERT INTO sessions (started, command, primctl_version) VALUES (?, ?, ?)",
                                     (_now(), command, __version__))
        self.session = cursor.lastrowid
        return self.session

    def begin_file(self, source: str, frames: int) -> None:
        self._segment_position += 1
        with self.db:
            self.db.execute("INSERT INTO session_files (session, position, source, frames) VALUES (?, ?, ?, ?)",
                            (self.session, self._segment_position, source, frames))

    def end_file(self, segments: int) -> None:
        with self.db:
            self.db.execute("UPDATE session_files SET segments = ?, finished = 1 WHERE session = ? AND position = ?",
                            (segments, self.session, self._segment_position))

    def end_session(self) -> None:
        with self.db:
            self.db.execute("UPDATE sessions SET finished = ? WHERE id = ?", (_now(), self.session))

    # -- what the primitives are made of
    def record_input(self, source: str, channels: list[str], angle_scale: float, processing_rate: float) -> None:
        """Checks that a stream of these channels (`<joint>.<dof>`, the learner's input after [input]) fits what
        the knowledge base holds; the first stream sets it. Refuses another width or joint layout."""
        saved_dimension = self.meta("dimension")
        if saved_dimension is not None and saved_dimension != len(channels):
            raise KnowledgeBaseError(f"{self.path}: holds primitives of {saved_dimension} channels, {source} gives "
                                     f"{len(channels)} with this [input]; it cannot be learned into it")
        saved = self.meta("channels")
        joints = lambda names: [n.split(".")[0] for n in names]
        if saved is not None and joints(saved) != joints(channels):
            raise KnowledgeBaseError(f"{self.path}: holds primitives of the joints {sorted(set(joints(saved)))} in "
                                     f"another order or layout than {source}; it cannot be learned into it")
        if saved is None:
            with self.db:
                self._set_meta("channels", list(channels))
                self._set_meta("angle_scale", angle_scale)
                self._set_meta("processing_rate", processing_rate)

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
        nodes whose revision was saved already are skipped."""
        with self.db:
            if config is not None:
                self._set_meta("config", config)
                self._set_meta("dimension", dimension)
            for node in nodes:
                if self._saved_revisions.get(node.id) == node.revision:
                    continue
                for exemplar in list(node.pool) + list(node.members):
                    if exemplar.segment in self._saved_exemplars:
                        continue
                    data = np.ascontiguousarray(exemplar.data, dtype="<f8")
                    self.db.execute(
                        "INSERT OR REPLACE INTO exemplars VALUES (?, ?, ?, ?, ?, ?)",
                        (exemplar.segment, data.shape[0], data.shape[1], data.tobytes(),
                         model_to_bytes(exemplar.model), exemplar.own_log_likelihood))
                    self._saved_exemplars.add(exemplar.segment)
                self.db.execute(
                    "INSERT OR REPLACE INTO nodes VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (node.id, node.parent, node.depth, int(node.has_model),
                     model_to_bytes(node.model) if node.has_model else None, node.radius, node.formation_cutoff,
                     node.placements, node.revision, json.dumps(list(node.children)),
                     json.dumps([e.segment for e in node.pool]), json.dumps([e.segment for e in node.members]),
                     np.asarray(node.distance_history, dtype="<f8").tobytes()))
                self._saved_revisions[node.id] = node.revision
            for edge in edges:
                key = (edge.from_, edge.to)
                if self._saved_edges.get(key) != edge.count:
                    self.db.execute("INSERT OR REPLACE INTO edges VALUES (?, ?, ?)", (edge.from_, edge.to, edge.count))
                    self._saved_edges[key] = edge.count
            for s in segments:
                self.db.execute(
                    "INSERT OR REPLACE INTO segments VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (s.number, self.session or 0, s.source, s.start, s.end, s.node, s.final_node, int(s.recognized),
                     int(s.learned), float(s.distance)))
            for node_id, members in formed:
                self.db.executemany("UPDATE segments SET final_node = ? WHERE number = ?",
                                    [(node_id, m) for m in members])
            self._set_meta("last_primitive", last_primitive)
            self._set_meta("next_segment", next_segment)

    def restore(self, tree_settings: _core.TreeSettings | None = None) -> Restored | None:
        """The saved learner state, or None for a knowledge base with nothing learned yet."""
        if self.is_empty():
            return None
        where = self.path
        exemplars = {}
        for segment, frames, dimension, blob, model, own in self.db.execute("SELECT * FROM exemplars"):
            values = np.frombuffer(blob, dtype="<f8")
            if values.size != frames * dimension:
                raise KnowledgeBaseError(f"{where}: exemplar {segment} is damaged ({values.size} values for "
                                         f"{frames} x {dimension})")
            exemplars[segment] = _core.Exemplar(segment, values.reshape(frames, dimension).copy(),
                                                model_from_bytes(model, f"{where}: exemplar {segment}"), own)
            self._saved_exemplars.add(segment)
        nodes = []
        rows = self.db.execute("SELECT * FROM nodes ORDER BY id").fetchall()
        for (node_id, parent, depth, has_model, model, radius, cutoff, placements, revision, children, pool,
             members, history) in rows:
            node = _core.TreeNode()
            node.id, node.parent, node.depth, node.has_model = node_id, parent, depth, bool(has_model)
            if has_model:
                node.model = model_from_bytes(model, f"{where}: node {node_id}")
            node.radius, node.formation_cutoff = radius, cutoff
            node.placements, node.revision = placements, revision
            node.distance_history = list(np.frombuffer(history, dtype="<f8"))
            node.children = json.loads(children)
            try:
                node.pool = [exemplars[s] for s in json.loads(pool)]
                node.members = [exemplars[s] for s in json.loads(members)]
            except KeyError as missing:
                raise KnowledgeBaseError(f"{where}: node {node_id} refers to missing exemplar {missing}") from None
            nodes.append(node)
            self._saved_revisions[node_id] = revision
        config = self.meta("config", {})
        if tree_settings is None:
            from primctl.config import config_from_dict
            tree_settings = config_from_dict({"tree": config.get("tree", {})}).tree.to_core()
        try:
            tree = _core.PrimitiveTree.restore(tree_settings, int(self.meta("dimension")), nodes)
            edges = [_core.GraphEdge(a, b, c) for a, b, c in self.db.execute("SELECT * FROM edges")]
            graph = _core.PrimitiveGraph.restore([n.id for n in nodes if n.id != 0], edges)
        except ValueError as error:
            raise KnowledgeBaseError(f"{where}: inconsistent ({error})") from None
        self._saved_edges = {(e.from_, e.to): e.count for e in edges}
        return Restored(tree=tree, graph=graph, last_primitive=int(self.meta("last_primitive", -1)),
                        next_segment=int(self.meta("next_segment", 0)), config=config)

    # -- reading for people
    def sessions(self) -> list[dict]:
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
        return [dict(zip(columns, row)) for row in self.db.execute('SELECT * FROM segments ORDER BY number')]

    def close(self) -> None:
        self.db.close()


def open_knowledge_base(path: str | os.PathLike, create: bool = False, shared: bool = False) -> KnowledgeBase:
    """shared: the connection may be used from another thread (the caller serialises the use)."""
    path = os.fspath(path)
    exists = os.path.exists(path)
    if not exists and not create:
        raise KnowledgeBaseError(f"{path}: no such knowledge base")
    if not exists:
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if exists:
        with open(path, "rb") as handle:
            head = handle.read(16)
        if head and head != b"SQLite format 3\x00":
            raise KnowledgeBaseError(f"{path}: not a primctl knowledge base (not an SQLite file); left untouched")
    try:
        db = sqlite3.connect(path, check_same_thread=not shared)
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
        else:
            with db:
                db.executescript(_SCHEMA)
                db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
                db.execute("INSERT INTO meta (key, value) VALUES ('created', ?)", (json.dumps(_now()),))
    except sqlite3.DatabaseError as error:
        raise KnowledgeBaseError(f"{path}: not a usable knowledge base ({error}); left untouched") from None
    db.execute("PRAGMA journal_mode = WAL")
    db.execute("PRAGMA synchronous = NORMAL")
    return KnowledgeBase(path, db)
