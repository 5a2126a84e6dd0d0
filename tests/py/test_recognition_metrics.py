"""The scores of what the demonstrator is told (primctl.evaluation.recognition), on hand-made runs."""

import numpy as np

from primctl.evaluation.labels import GroundTruth
from primctl.evaluation.recognition import decision_latency, node_types, recognition_score, segment_types


def truth(labels, length=100):
    return GroundTruth(recording="r", frame_count=length * len(labels), labels=labels,
                       starts=np.arange(len(labels)) * length, boundary_windows=np.zeros((len(labels) - 1, 2)))


def seg(k, node, recognized, final=None, decided=-1):
    return {"recording": "r", "start": 100 * k, "end": 100 * k + 100, "node": node, "recognized": recognized,
            "final_node": node if final is None else final, "decided": decided}


def test_a_segments_type_is_the_label_of_most_of_its_frames():
    t = {"r": GroundTruth("r", 200, ["a", "b"], np.array([0, 60]), np.zeros((1, 2)))}
    assert segment_types([{"recording": "r", "start": 0, "end": 100}], t) == ["a"]
    assert segment_types([{"recording": "r", "start": 40, "end": 200}], t) == ["b"]


def test_node_types_count_frames_of_segments_placed_or_ending_there():
    segments = [seg(0, 0, False, final=3), seg(1, 3, True), seg(2, 3, True)]
    assert node_types(segments, ["a", "a", "b"]) == {3: "a"}


def test_recognition_counts_only_segments_after_the_third_of_their_type():
    t = {"r": truth(["a"] * 6 + ["b"] * 2)}
    segments = [seg(0, 0, False, final=1), seg(1, 0, False, final=1), seg(2, 0, False, final=1),
                seg(3, 1, True), seg(4, 0, False), seg(5, 2, True), seg(6, 0, False), seg(7, 1, True)]
    # node 2 holds one "a" segment only: its majority is "a", so segment 5 is right; segment 7 ("b", third of
    # its type at most) is not scored; of the three "a" segments after the third, two are right, one missed.
    score = recognition_score(segments, t)
    assert (score.eligible, score.recognized, score.correct) == (3, 2, 2)
    assert abs(score.rate - 2 / 3) < 1e-12 and score.precision == 1.0


def test_a_recognition_into_another_types_node_lowers_precision():
    t = {"r": truth(["a"] * 5 + ["b"] * 5)}
    segments = [seg(k, 1, True) for k in range(5)] + [seg(5 + k, 1 if k == 4 else 0, k == 4) for k in range(5)]
    score = recognition_score(segments, t)
    # "a" segments 3 and 4 right; "b" segment 8 missed, 9 recognized into an "a" node
    assert (score.eligible, score.recognized, score.correct) == (4, 3, 2)
    assert score.precision == 2 / 3


def test_the_misses_are_told_apart_by_what_became_of_them():
    # "a" x 7: after the third, segment 3 recognized, 4 forms a new primitive 2 with "a" its majority (a variant),
    # 5 stays at the root, 6 recognized into "b"'s node 3; "b" segments form node 3.
    t = {"r": truth(["a"] * 7 + ["b"] * 3)}
    segments = [seg(0, 0, False, final=1), seg(1, 0, False, final=1), seg(2, 0, False, final=2),
                seg(3, 1, True), seg(4, 2, False), seg(5, 0, False), seg(6, 3, True),
                seg(7, 0, False, final=3), seg(8, 3, False), seg(9, 3, True)]
    score = recognition_score(segments, t)
    assert (score.eligible, score.correct, score.new_of_their_type, score.at_root) == (4, 1, 1, 1)
    assert score.misses_text() == ("of the 3 not recognized into their type's node: 1 formed a new primitive of "
                                   "their own type (with an earlier segment of it: a variant's second example), 1 "
                                   "stayed at the root, 1 were recognized into another type's node")


def test_unlearned_segments_are_counted_apart():
    t = {"r": truth(["a"] * 5)}
    segments = [seg(k, 1, True) for k in range(4)] + [seg(4, None, False)]
    score = recognition_score(segments, t)
    assert score.unlearned == 1 and score.eligible == 1


def test_counted_scores_a_later_part_with_the_earlier_ones_seen():
    t = {"r": truth(["a"] * 4)}
    segments = [seg(k, 1, True) for k in range(4)]
    assert recognition_score(segments, t, counted=slice(3, None)).eligible == 1
    assert recognition_score(segments, t, known_after=0, counted=slice(2, None)).eligible == 2


def test_decision_latency_runs_from_a_segments_end_to_the_frame_that_decided_it():
    segments = [seg(0, 1, True, decided=159), seg(1, 1, True, decided=-1), seg(2, 1, True, decided=419)]
    latency = decision_latency(segments, frame_rate=120.0)
    assert latency.seconds == [0.5, 1.0]
    assert latency.quantile(0.5) == 0.75


def test_node_types_with_parents_give_a_node_above_the_leaves_what_its_leaves_are():
    segments = [seg(0, 2, True), seg(1, 3, True), seg(2, 3, True)]
    parents = {1: 0, 2: 1, 3: 1}
    got = node_types(segments, ["a", "b", "b"], parents)
    assert got == {1: "b", 2: "a", 3: "b"}
    assert node_types(segments, ["a", "b", "b"], None) == {2: "a", 3: "b"}


def told(k, *entries):
    """A segment told `entries` ((offset into it in frames, node), ...) while it went on."""
    s = seg(k, 1, True)
    s["recognizing"] = [[100 * k + offset, node, 0.95, 100 * k] for offset, node in entries]
    return s


def test_in_progress_latency_runs_from_a_segments_start_to_its_first_correct_report():
    from primctl.evaluation.recognition import in_progress_latency

    t = {"r": truth(["a"] * 6 + ["b"] * 3)}
    # nodes 1 ("a") and 2 ("b"): segments 0-2 and 6-8 are the first of their type (not scored)
    segments = [told(0), told(1), told(2), told(3, (59, 1)), told(4, (10, 2), (29, 1)), told(5),
                told(6, (5, 1)), told(7), told(8)]
    for s in segments[6:]:
        s["node"] = s["final_node"] = 2
    got = in_progress_latency(segments, t, frame_rate=100.0)
    assert got.eligible == 3                  # segments 3, 4 and 5
    assert got.latencies.seconds == [0.6, 0.3]  # (59 + 1) / 100, then the second report of segment 4
    assert got.told == 2 and abs(got.share - 2 / 3) < 1e-12
    assert (got.reports, got.correct_reports) == (3, 2)
    assert got.shown == 3  # segment 5 told nothing: segment 4's last report ("a") still on show
    assert (got.new, got.new_forced) == (6, 1)  # segment 6 ("b", not known yet) was told "a"
    assert "median 0.45 s" in got.text()
    assert got.within(0.5) == 1 and got.within(0.6) == 2
    assert got.median_of_all() == 0.6  # 0.3, 0.6 and segment 5 never told
    assert "median over all 3, never told as never: 0.60 s" in got.text()


def test_a_report_of_no_known_primitive_is_no_recognition():
    from primctl.evaluation.recognition import in_progress_latency

    t = {"r": truth(["a"] * 5)}
    segments = [told(k) for k in range(4)] + [told(4, (20, -1))]
    got = in_progress_latency(segments, t, frame_rate=100.0)
    assert (got.eligible, got.told, got.reports, got.shown) == (2, 0, 0, 0)
    assert got.median_of_all() == float("inf") and "never told as never: never" in got.text()


def predicted(k, node, *next_nodes):
    s = seg(k, node, True)
    s["predicted"] = [[n, 0.5] for n in next_nodes]
    return s


def test_prediction_accuracy_compares_the_next_primitive_with_the_predicted_and_the_most_frequent():
    from primctl.evaluation.recognition import prediction_accuracy

    segments = [predicted(0, 1, 2), predicted(1, 2, 1, 3), predicted(2, 1, 3, 1), predicted(3, 1),
                predicted(4, 0), predicted(5, 2, 2), seg(6, None, False), predicted(7, 2)]
    got = prediction_accuracy(segments)
    # pairs: 1->2 (predicted first), 2->1 (first), 1->1 (second), 2->2 (first; the blip passed over); 1 -> root
    # ends a pair; the last segment has no next one
    assert (got.pairs, got.top1, got.top3) == (4, 3, 4)
    # most frequent so far (ties: the latest placed): [1] for 1->2 (missed), [2, 1] for 2->1, [1, 2] for 1->1 and
    # [1, 2] for 2->2
    assert (got.baseline_top1, got.baseline_top3) == (1, 3)
    assert got.rate(got.top1) == 0.75
    assert "top-1 0.75" in got.text() and "most frequent so far: 0.25" in got.text()
