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
