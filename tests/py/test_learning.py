"""Learning through the bindings and the labelling metrics."""

import numpy as np
import pytest

from primctl import _core, data
from primctl.config import Config, TreeConfig
from primctl.evaluation.labelling import score_labelling
from primctl.pipeline.learning import LearningRun
from primctl.mocap import read_amc

sklearn_metrics = pytest.importorskip("sklearn.metrics")


def test_tree_config_mirrors_the_cpp_settings():
    import dataclasses
    assert [f.name for f in dataclasses.fields(TreeConfig)] == [f["name"] for f in _core.TreeSettings.fields()]
    core = _core.TreeSettings()
    for name in (f["name"] for f in _core.TreeSettings.fields()):
        assert getattr(TreeConfig(), name) == getattr(core, name)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_homogeneity_completeness_v_measure_match_scikit_learn(seed):
    rng = np.random.default_rng(seed)
    truth = rng.choice(["walk", "jump", "kick"], size=500)
    predicted = np.where(rng.random(500) < 0.7, np.searchsorted(["jump", "kick", "walk"], truth),
                         rng.integers(0, 6, 500))
    score = score_labelling(list(truth), list(predicted), excluded_nodes=())
    h, c, v = sklearn_metrics.homogeneity_completeness_v_measure(truth, predicted)
    assert score.homogeneity == pytest.approx(h, abs=1e-12)
    assert score.completeness == pytest.approx(c, abs=1e-12)
    assert score.v_measure == pytest.approx(v, abs=1e-12)


def test_types_learned_needs_purity_and_coverage():
    # walk: nodes 1 and 2, pure, cover all of it; jump: node 3 is 70 % jump (not pure enough); kick in the root
    truth = ["walk"] * 50 + ["walk"] * 50 + ["jump"] * 70 + ["kick"] * 30 + ["kick"] * 40
    nodes = [1] * 50 + [2] * 50 + [3] * 70 + [3] * 30 + [0] * 40
    score = score_labelling(truth, nodes)
    assert score.types_learned == ["walk"]
    assert score.purity == pytest.approx((100 + 70 + 40) / 240)


def test_learning_run_events_are_consistent_with_the_tree_and_graph():
    run = LearningRun(Config())
    motion = read_amc(data.recording("13_29"))
    events = run.learn(motion, "13_29")
    segments = [e for e in events if e["kind"] == "segment"]
    assert segments[0]["start"] == 0 and segments[-1]["end"] == len(motion)
    formed = [e["node"] for e in events if e["kind"] == "primitive_formed"]
    assert formed and sorted(formed) == list(range(1, len(run.tree.nodes)))
    transitions = [e for e in events if e["kind"] == "transition"]
    assert sum(edge.count for edge in run.graph.edges) == len(transitions)
    for e in events:
        if e["kind"] == "recognized":
            assert e["node"] > 0
    # A segment recorded as moved into a new group is one of that group's members.
    for s in run.segments:
        if s.final_node > 0:
            assert s.number in [m.segment for m in run.tree.node(s.final_node).members]


def test_recognition_while_moving_and_predictions_reach_the_segments_and_the_report():
    from primctl.kb.reports import learning_report

    run = LearningRun(Config())
    events = run.learn(read_amc(data.recording("86_01")), "86_01")
    told = [e for e in events if e["kind"] == "recognizing"]
    assert told, "nothing recognized while moving"
    node_ids = {n.id for n in run.tree.nodes}
    for e in told:
        assert e["start"] <= e["frame"] and 0.5 < e["probability"] <= 1.0
        assert e["node"] == -1 or e["node"] in node_ids
    # Each report is kept by the segment it was told in, in order, none lost.
    kept = [entry for s in run.segments for entry in s.recognizing]
    assert kept == [[e["frame"], e["node"], e["probability"], e["start"]] for e in told]
    for s in run.segments:
        assert all(s.start <= entry[0] < s.end for entry in s.recognizing)
    # A prediction after every segment placed in a primitive, from that primitive.
    predictions = {e["segment"]: e for e in events if e["kind"] == "prediction"}
    placed = [s for s in run.segments if s.learned and s.node > 0]
    assert placed and sorted(predictions) == [s.number for s in placed]
    for s in placed:
        assert predictions[s.number]["node"] == s.node
        assert s.predicted == predictions[s.number]["next"] and len(s.predicted) <= 3
        probabilities = [p for _, p in s.predicted]
        assert probabilities == sorted(probabilities, reverse=True) and all(0 < p <= 1 for p in probabilities)
        assert all(node in node_ids and node > 0 for node, _ in s.predicted)
    assert sum(bool(s.predicted) for s in placed) >= len(placed) / 2  # empty only with nothing to go by yet
    report = learning_report(run, run.segments)
    assert [r["recognizing"] for r in report["segments"]] == [s.recognizing for s in run.segments]
    assert [r["predicted"] for r in report["segments"]] == [s.predicted for s in run.segments]


def test_a_recording_s_first_primitive_follows_no_other_recording_s_last():
    # Each recording is a demonstration of its own: its first segment placed in a primitive makes no transition
    # from the primitive the recording before ended in. Before, the run chained them (86_01's last walk to 86_09's
    # first segment, an edge of probability 1 that `sequence` walked through), and a knowledge base continued the
    # chain into the next session.
    run = LearningRun(Config())
    first = run.learn(read_amc(data.recording("86_01")), "86_01")
    assert run.last_primitive > 0  # the first recording ends in a primitive: there is a chain to break
    second = run.learn(read_amc(data.recording("86_09")), "86_09")
    placed = [e["segment"] for e in second if e["kind"] == "segment" and e["node"] > 0]
    transitions = [e for e in second if e["kind"] == "transition"]
    assert placed and transitions  # the second recording has transitions of its own
    assert all(e["segment"] != placed[0] for e in transitions), "the first placed segment made a transition"
    assert sum(edge.count for edge in run.graph.edges) == sum(
        1 for events in (first, second) for e in events if e["kind"] == "transition")


def test_a_live_session_continuing_a_knowledge_base_follows_no_primitive_of_the_session_before(tmp_path):
    # The state the live engine starts from (the controller's start.state): the tree and graph learned, and no last
    # primitive, so that its first segment placed in a primitive makes no transition from where the knowledge base's
    # last session or recording ended (before, the start state carried that primitive on).
    from primctl.live.controller import Session
    from primctl.pipeline.runs import learn_files
    from primctl.sources import open_source

    kb = tmp_path / "kb.sqlite"
    _, _, handle = learn_files([data.recording("86_01")], Config(), kb_path=str(kb), quiet=True)
    learned = handle.restore()
    handle.close()
    assert learned.last_primitive > 0  # the knowledge base ends in a primitive: there is a chain to break
    session = Session("memq://", Config(), recording=open_source(data.recording("86_09")), kb_path=str(kb))
    session._fit_knowledge_base()
    try:
        session._open_knowledge_base(str(tmp_path))
        state = _core.SnapshotReader().read(session.start_state)
    finally:
        session.kb.close()
    assert state["last_primitive"] == -1
    assert state["next_segment"] == learned.next_segment and len(state["nodes"]) == len(learned.tree.nodes)
