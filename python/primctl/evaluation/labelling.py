"""Scores of a frame labelling (each frame gets the tree node of its segment) against ground-truth labels:
homogeneity, completeness, V-measure (Rosenberg & Hirschberg 2007), purity, and motion types learned
(docs/architecture.md, "Judging results": a ground-truth type counts when the nodes whose majority is that type
are >= 75 % pure and cover >= 60 % of its frames)."""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np

TYPE_PURITY = 0.75
TYPE_COVERAGE = 0.60


@dataclasses.dataclass
class LabellingScore:
    frames: int
    homogeneity: float
    completeness: float
    v_measure: float
    purity: float
    types_learned: list[str]
    types: list[str]


def _entropy(counts) -> float:
    counts = np.asarray([c for c in counts if c > 0], dtype=float)
    if counts.sum() == 0:
        return 0.0
    p = counts / counts.sum()
    return float(-(p * np.log(p)).sum())


@dataclasses.dataclass
class Majority:
    label: str
    share: float    # of the node's labelled frames, those with its label
    frames: int     # the node's labelled frames


def _majorities(joint: Counter, node_counts: Counter) -> dict:
    """node -> (its most frequent truth label, that label's frames, the node's frames); ties go to the label
    that sorts last as text (any fixed rule: the same labels always give the same answer)."""
    out = {}
    for node, total in node_counts.items():
        count, label = max(((c, t) for (t, p), c in joint.items() if p == node), key=lambda x: (x[0], str(x[1])))
        out[node] = (label, count, total)
    return out


def majority_labels(truth, predicted, excluded_nodes=(0,)) -> dict:
    """node -> Majority: the human label most of the node's frames have (frames with truth None left out), as
    score_labelling counts them; the name a node's frames suggest for it."""
    pairs = [(t, p) for t, p in zip(truth, predicted) if t is not None and p not in excluded_nodes]
    majorities = _majorities(Counter(pairs), Counter(p for _, p in pairs))
    return {int(node): Majority(str(label), count / total, total)
            for node, (label, count, total) in sorted(majorities.items())}


def score_labelling(truth, predicted, excluded_nodes=(0,)) -> LabellingScore:
    """truth, predicted: one label per frame (frames with truth None are left out). excluded_nodes are not
    primitives (the root) and cannot learn a type."""
    pairs = [(t, p) for t, p in zip(truth, predicted) if t is not None]
    n = len(pairs)
    if n == 0:
        raise ValueError("no labelled frames to score")
    joint = Counter(pairs)
    truth_counts = Counter(t for t, _ in pairs)
    node_counts = Counter(p for _, p in pairs)
    h_truth, h_node = _entropy(truth_counts.values()), _entropy(node_counts.values())
    # conditional entropies H(truth | node) and H(node | truth)
    h_truth_given_node = -sum(c / n * np.log(c / node_counts[p]) for (t, p), c in joint.items())
    h_node_given_truth = -sum(c / n * np.log(c / truth_counts[t]) for (t, p), c in joint.items())
    homogeneity = 1.0 if h_truth == 0 else 1.0 - h_truth_given_node / h_truth
    completeness = 1.0 if h_node == 0 else 1.0 - h_node_given_truth / h_node
    v = 0.0 if homogeneity + completeness == 0 else 2 * homogeneity * completeness / (homogeneity + completeness)
    majority = {node: label for node, (label, _, _) in _majorities(joint, node_counts).items()}
    purity = sum(joint[(majority[node], node)] for node in node_counts) / n
    learned = []
    for label in sorted(truth_counts, key=str):
        nodes = [node for node, m in majority.items() if m == label and node not in excluded_nodes]
        inside = sum(node_counts[node] for node in nodes)
        hits = sum(joint[(label, node)] for node in nodes)
        if inside and hits / inside >= TYPE_PURITY and hits / truth_counts[label] >= TYPE_COVERAGE:
            learned.append(label)
    return LabellingScore(frames=n, homogeneity=float(homogeneity), completeness=float(completeness),
                          v_measure=float(v), purity=float(purity), types_learned=learned,
                          types=sorted(truth_counts, key=str))
