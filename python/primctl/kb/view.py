"""Text views of a knowledge base: the tree, the graph, and where they came from."""

from __future__ import annotations

import datetime

from primctl.config import Config
from primctl.kb.names import called
from primctl.kb.generation import leaves_below
from primctl.kb.store import channel_joint, open_knowledge_base, writer_of
from primctl.pipeline.learning import LearningRun, SegmentRecord
from primctl.kb.reports import LIVE_SOURCE, learning_report
from primctl.printable import shown


def describe(path) -> str:
    kb = open_knowledge_base(path)
    try:
        with kb.reading():  # one state of the file, however a writer goes on meanwhile
            return _describe(kb, path)
    finally:
        kb.close()


def _mirror_text(mirror, channels: list[str]) -> str:
    """What kb info says of the tree's mirror map (KnowledgeBase.mirror)."""
    if mirror is None:
        return "by the channels' names (recorded before maps were)"
    if not mirror:
        return "none (segments are compared as they are)"
    of, _ = mirror
    pairs = sorted({tuple(sorted((channel_joint(channels[k]), channel_joint(channels[j]))))
                    for k, j in enumerate(of) if channel_joint(channels[k]) != channel_joint(channels[j])})
    shown_pairs = ", ".join(f"{a} / {b}" for a, b in pairs[:4]) + (", ..." if len(pairs) > 4 else "")
    return f"{len(pairs)} pairs of joints exchanged ({shown_pairs}); segments are also compared as their image"


def _describe(kb, path) -> str:
    restored = kb.restore()
    lines = [f"knowledge base {shown(path)} (schema {kb.db.execute('PRAGMA user_version').fetchone()[0]}, created "
             f"{kb.meta('created')})"]
    if restored is None:
        lines.append("nothing learned yet")
        return "\n".join(lines)
    tree, graph = restored.tree, restored.graph
    channels = kb.meta("channels") or []
    robot = kb.meta("robot")
    space = f" of robot {robot['name']} (radians; primctl learn --robot)" if robot else ""
    lines.append(f"{len(channels)} channels{space} at {kb.meta('processing_rate', 0):g} Hz; "
                 f"{kb.meta('next_segment', 0)} segments seen")
    mirrored = ((kb.meta("config") or {}).get("tree") or {}).get("mirror", 1)
    lines.append(f"mirror image: {_mirror_text(kb.mirror(), channels)}"
                 + ("" if mirrored else " (not used: tree.mirror = 0)"))
    lines.append("")
    primitives = leaves_below(tree, 0)
    lines.append(f"tree: {len(primitives)} primitives (the leaves, marked *), {len(tree.nodes) - 1 - len(primitives)} "
                 f"groups above them (id, exemplars, placements):")

    def walk(node_id, indent):
        node = tree.node(node_id)
        kind = "root" if node_id == 0 else ("*" if not node.children else " ")
        count = len(node.pool) if node_id == 0 else len(node.members)
        what = "unassigned" if node_id == 0 else "exemplars"
        radius = f", radius {node.radius:.1f}" if node_id else ""
        lines.append(f"{'  ' * indent}{kind} {called(node_id, restored.names)}: {count} {what}, {node.placements} "
                     f"placements{radius}")
        for child in node.children:
            walk(child, indent + 1)

    walk(0, 0)
    lines.append("")
    edges = graph.edges
    leaves = sum(1 for n in graph.nodes if tree.is_leaf(n))
    lines.append(f"graph: {len(graph.nodes)} nodes ({leaves} primitives, {len(graph.nodes) - leaves} groups), "
                 f"{len(edges)} transitions (count, probability):")
    for edge in edges:
        lines.append(f"  {called(edge.from_, restored.names)} -> {called(edge.to, restored.names)}: {edge.count}, "
                     f"p = {graph.probability(edge.from_, edge.to):.2f}")
    lines.append("")
    lines.append("sessions:")
    sessions = kb.sessions()
    running = _session_being_written(sessions, writer_of(path))
    saved = _SavedSegments(kb)
    for session in sessions:
        if session["finished"]:
            end = session["finished"]
        elif running is not None and session["id"] == running[0]:
            end = f"in progress ({running[1]})"
        else:
            end = "interrupted"
        lines.append(f"  {session['id']}: {session['started']} .. {end}  {session['command']}  "
                     f"(primctl {session['version']})")
        for f in session["files"]:
            if f["finished"]:
                state, count = "", f["segments"]
            elif running is not None and session["id"] == running[0]:
                state, count = "  (in progress)", f"{saved.of(session['id'], f['source'])}"
                count += " segments so far"
            else:  # (what it saved until then is kept)
                state = "  (interrupted)"
                count = f"{saved.of(session['id'], f['source'])} segments saved"
            count = count if isinstance(count, str) else f"{count if count is not None else '?'} segments"
            lines.append(f"      {f['source']}: {f['frames']} frames, {count}{state}")
    return "\n".join(lines)


def _session_being_written(sessions, writer) -> tuple[int, str] | None:
    """(id, "pid N: command") of the session the writer holding the lock is writing: the last one, unfinished
    and started since the writer took the lock (an older unfinished one was interrupted), or None."""
    if writer is None or not sessions or sessions[-1]["finished"]:
        return None
    try:
        started = datetime.datetime.fromisoformat(str(sessions[-1]["started"])).timestamp()
    except (TypeError, ValueError, OverflowError):
        return None
    if started < int(writer.since):  # the session's start is saved to the second
        return None
    return sessions[-1]["id"], writer.holder


class _SavedSegments:
    """The segments a session has saved of a file (a marker file's name carries ' (markers)'), for the files of
    unfinished sessions: counted in one pass over the segments when the first is asked for (a knowledge base of
    months holds thousands of sessions, and a scan for each was quadratic)."""

    def __init__(self, kb):
        self.kb, self.counts = kb, None

    def of(self, session: int, source) -> int:
        if self.counts is None:
            self.counts = {(s, f): n for s, f, n in self.kb.db.execute(
                "SELECT session, source, COUNT(*) FROM segments GROUP BY session, source")}
        sources = {source, str(source).removesuffix(" (markers)")}
        # A listening session's file is "lcm URL" (start --source lcm), its segments' source "lcm".
        sources |= {LIVE_SOURCE for s in list(sources) if str(s).startswith(LIVE_SOURCE + " ")}
        return sum(self.counts.get((session, s), 0) for s in sources)


def report_of(path) -> dict:
    """The learn report (segments of every session, nodes, edges) as the knowledge base holds it now: each
    segment with the node it was placed in and the node it belongs to today."""

    kb = open_knowledge_base(path)
    try:
        with kb.reading():  # the segments and the tree of one state
            restored = kb.restore()
            rows = kb.segment_rows()
        run = LearningRun(Config())
        if restored is not None:
            run.tree, run.graph = restored.tree, restored.graph
        segments = [SegmentRecord(r["source"], r["number"], r["start"], r["end"], r["node"], bool(r["recognized"]),
                                  bool(r["learned"]), r["final_node"], r["distance"]) for r in rows]
        # The knowledge base keeps no decision frame, recognition while moving or prediction: a report with
        # them empty was scored by eval as if the engine had told nothing.
        return learning_report(run, segments, names=restored.names if restored is not None else None, told=False)
    finally:
        kb.close()
