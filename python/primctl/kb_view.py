"""Text views of a knowledge base: the tree, the graph, and where they came from."""

from __future__ import annotations

from primctl.knowledge import open_knowledge_base


def describe(path) -> str:
    kb = open_knowledge_base(path)
    try:
        with kb.reading():  # one state of the file, however a writer goes on meanwhile
            return _describe(kb, path)
    finally:
        kb.close()


def _describe(kb, path) -> str:
    restored = kb.restore()
    lines = [f"knowledge base {path} (schema {kb.db.execute('PRAGMA user_version').fetchone()[0]}, created "
             f"{kb.meta('created')})"]
    if restored is None:
        lines.append("nothing learned yet")
        return "\n".join(lines)
    tree, graph = restored.tree, restored.graph
    channels = kb.meta("channels") or []
    lines.append(f"{len(channels)} channels at {kb.meta('processing_rate', 0):g} Hz; "
                 f"{kb.meta('next_segment', 0)} segments seen")
    lines.append("")
    lines.append("tree (id, exemplars, placements; * = primitive, i.e. a leaf group):")

    def walk(node_id, indent):
        node = tree.node(node_id)
        kind = "root" if node_id == 0 else ("*" if not node.children else " ")
        count = len(node.pool) if node_id == 0 else len(node.members)
        what = "unassigned" if node_id == 0 else "exemplars"
        radius = f", radius {node.radius:.1f}" if node_id else ""
        lines.append(f"{'  ' * indent}{kind} {node_id}: {count} {what}, {node.placements} placements{radius}")
        for child in node.children:
            walk(child, indent + 1)

    walk(0, 0)
    lines.append("")
    edges = graph.edges
    lines.append(f"graph: {len(graph.nodes)} primitives, {len(edges)} transitions (count, probability):")
    for edge in edges:
        lines.append(f"  {edge.from_} -> {edge.to}: {edge.count}, p = {graph.probability(edge.from_, edge.to):.2f}")
    lines.append("")
    lines.append("sessions:")
    for session in kb.sessions():
        lines.append(f"  {session['id']}: {session['started']} .. {session['finished'] or 'interrupted'}  "
                     f"{session['command']}  (primctl {session['version']})")
        for f in session["files"]:
            state = "" if f["finished"] else "  (interrupted)"
            lines.append(f"      {f['source']}: {f['frames']} frames, {f['segments'] if f['segments'] is not None else '?'}"
                         f" segments{state}")
    return "\n".join(lines)


def report_of(path) -> dict:
    """The learn report (segments of every session, nodes, edges) as the knowledge base holds it now: each
    segment with the node it was placed in and the node it belongs to today."""
    from primctl.learn_command import learning_report
    from primctl.learning import LearningRun, SegmentRecord
    from primctl.config import Config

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
        return learning_report(run, segments)
    finally:
        kb.close()
