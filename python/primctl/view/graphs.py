"""The primitive tree and the primitive graph drawn with GraphViz (dot): node ids and names, exemplar counts,
primitive vs inner group, edge counts and transition probabilities; "just formed" and "recognized now" in their own
colours. The drawings are built from a LearnedState, which a saved knowledge base or the engine's state
deltas fill in."""

from __future__ import annotations

import dataclasses
import os

import graphviz

from primctl import _core
from primctl.outputs import atomic_output

FORMED = "#7bc96f"      # just formed
RECOGNIZED = "#ffa64d"  # recognized now
PRIMITIVE = "#cfe2f3"   # a leaf group: a motion primitive
GROUP = "#e6e6e6"       # an inner group
FORMATS = ("svg", "png", "pdf", "dot", "gv")
SOURCE_FORMATS = ("dot", "gv")  # the DOT source itself, for GraphViz's own tools (dot -Tpdf tree.dot)
DOT_EDGE_LIMIT = 60     # larger graphs are laid out by sfdp (force-directed) instead of dot


@dataclasses.dataclass
class NodeView:
    id: int
    parent: int
    children: list
    members: int
    pool: int
    placements: int

    @property
    def leaf(self) -> bool:
        return not self.children


@dataclasses.dataclass
class LearnedState:
    """What the drawings show: the tree's nodes, the graph's edge counts and what just happened."""

    nodes: dict = dataclasses.field(default_factory=dict)   # id -> NodeView
    edges: dict = dataclasses.field(default_factory=dict)   # (from, to) -> count
    formed: set = dataclasses.field(default_factory=set)    # nodes formed by the latest segment
    recognized: int | None = None                           # node the latest segment was recognized as
    transition: tuple | None = None                         # the latest transition
    formed_by: int | None = None                            # the segment whose placement formed `formed`
    names: dict = dataclasses.field(default_factory=dict)   # id -> the name people gave it (kb name)

    def apply(self, nodes, edges) -> None:
        """Takes in changed nodes (_core.TreeNode) and the edges (_core.GraphEdge) of a snapshot or delta."""
        for n in nodes:
            self.nodes[n.id] = NodeView(n.id, n.parent, list(n.children), len(n.members), len(n.pool),
                                        n.placements)
        for e in edges:
            self.edges[(e.from_, e.to)] = e.count

    @classmethod
    def from_restored(cls, restored) -> "LearnedState":
        state = cls(names=dict(restored.names))
        state.apply(restored.tree.nodes, restored.graph.edges)
        return state

    def graph(self) -> _core.PrimitiveGraph:
        """The primitive graph (the core's, for its probabilities)."""
        edges = [_core.GraphEdge(a, b, c) for (a, b), c in sorted(self.edges.items())]
        return _core.PrimitiveGraph.restore(sorted(n for n in self.nodes if n != 0), edges)


def _fill(state: LearnedState, node: NodeView) -> str:
    if node.id in state.formed:
        return FORMED
    if node.id == state.recognized:
        return RECOGNIZED
    return PRIMITIVE if node.leaf else GROUP


def _title(state: LearnedState, node: int) -> str:
    """A node's first line: its number, and its name below it when it has one."""
    name = state.names.get(node)
    return f"{node}\n{_label_text(name)}" if name else str(node)


def _label_text(text: str) -> str:
    """Text that dot draws as it is written: a backslash in a DOT label starts an escape (\\n, \\N, \\G, or at the
    end one that eats the closing quote), and dot reads HTML entities (&amp;, &#1234;) in every label."""
    return text.replace("\\", "\\\\").replace("&", "&amp;")


def _legend(dot: graphviz.Digraph, what: str) -> None:
    dot.attr(label=f"{what}   green: just formed   orange: recognized now   blue: primitive   grey: inner group",
             labelloc="b", fontsize="10", fontname="Helvetica")


def tree_dot(state: LearnedState) -> graphviz.Digraph:
    dot = graphviz.Digraph("tree", graph_attr={"rankdir": "TB", "bgcolor": "white", "nodesep": "0.15"},
                           node_attr={"fontname": "Helvetica", "fontsize": "10", "style": "filled"},
                           edge_attr={"arrowhead": "none", "color": "#777777"})
    root = state.nodes.get(0)
    dot.node("n0", f"root\n{root.pool if root else 0} unassigned", shape="box", fillcolor="white", id="tree-node-0")
    for node in sorted(state.nodes.values(), key=lambda n: n.id):
        if node.id == 0:
            continue
        kind = "primitive" if node.leaf else "group"
        dot.node(f"n{node.id}", f"{_title(state, node.id)}\n{kind}\n{node.members} ex. / {node.placements} placed",
                 shape="ellipse" if node.leaf else "box", fillcolor=_fill(state, node), id=f"tree-node-{node.id}",
                 penwidth="3" if node.id in state.formed or node.id == state.recognized else "1")
        dot.edge(f"n{node.parent}", f"n{node.id}")
    primitives = sum(1 for node in state.nodes.values() if node.id != 0 and node.leaf)
    groups = sum(1 for node in state.nodes.values() if node.id != 0 and not node.leaf)
    _legend(dot, f"primitive tree: {primitives} primitives, {groups} groups")
    return dot


def graph_dot(state: LearnedState) -> graphviz.Digraph:
    dot = graphviz.Digraph("graph", graph_attr={"rankdir": "LR", "bgcolor": "white"},
                           node_attr={"fontname": "Helvetica", "fontsize": "10", "style": "filled",
                                      "shape": "circle"},
                           edge_attr={"fontname": "Helvetica", "fontsize": "9"})
    graph = state.graph()
    in_graph = {n for edge in state.edges for n in edge}
    for node in sorted(state.nodes.values(), key=lambda n: n.id):
        if node.id != 0 and (node.leaf or node.id in in_graph):
            dot.node(f"p{node.id}", _title(state, node.id), fillcolor=_fill(state, node), id=f"graph-node-{node.id}",
                     shape="circle" if node.leaf else "box")
    for (a, b), count in sorted(state.edges.items()):
        p = graph.probability(a, b)
        latest = state.transition == (a, b)
        dot.edge(f"p{a}", f"p{b}", label=f"{count} ({p:.2f})", penwidth=f"{0.8 + 3 * p:.2f}",
                 color=RECOGNIZED if latest else "#555555", id=f"graph-edge-{a}-{b}")
    _legend(dot, f"primitive graph: {len(state.edges)} transitions (count (probability))")
    if len(state.edges) > DOT_EDGE_LIMIT:  # dot's layout of many labelled edges takes seconds to minutes
        dot.engine = "sfdp"
        dot.graph_attr.update(overlap="prism")
    return dot


def render(dot: graphviz.Digraph, fmt: str) -> bytes:
    """SVG, PNG or PDF bytes from dot, or the DOT source (.dot, .gv)."""
    if fmt not in FORMATS:
        raise ValueError(f"cannot draw a {fmt!r} file: use one of {', '.join(FORMATS)}")
    if fmt in SOURCE_FORMATS:
        return dot_source(dot).encode()
    return dot.pipe(format=fmt)


def dot_source(dot: graphviz.Digraph) -> str:
    """The DOT text of a drawing, laid out by the engine primctl uses when GraphViz's tools draw it (`dot -Tsvg`
    follows the graph's layout attribute: sfdp for a large graph)."""
    if dot.engine == "dot":
        return dot.source
    source = dot.copy()
    source.graph_attr["layout"] = dot.engine
    return source.source


def write(dot: graphviz.Digraph, output) -> str:
    fmt = os.path.splitext(os.fspath(output))[1].lstrip(".").lower()
    data = render(dot, fmt)
    with atomic_output(output, "wb") as handle:
        handle.write(data)
    return os.fspath(output)
