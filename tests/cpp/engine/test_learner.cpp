#include "primctl/engine/learner.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "primctl/common/error.hpp"
#include "synthetic_stream.hpp"

using namespace primctl;
using namespace primctl::engine;

using primctl::test_streams::alternating_stream;

namespace {
LearnerSettings settings() { return primctl::test_streams::small_learner_settings(); }

// Every event of the stream, its end included.
std::vector<Event> learn_all(Learner& learner, const RowMatrix& x) {
    std::vector<Event> events;
    LearnerOutput out;
    for (Index i = 0; i < x.rows(); ++i) {
        learner.step(x.row(i).data(), 3, out);
        events.insert(events.end(), out.events.begin(), out.events.end());
    }
    learner.finish(out);
    events.insert(events.end(), out.events.begin(), out.events.end());
    return events;
}
}  // namespace

TEST(Learner, SegmentsCoverTheStreamAndRepeatedMovementsBecomePrimitives) {
    const RowMatrix x = alternating_stream(18, 240, 1);
    Learner learner(settings());
    const std::vector<Event> events = learn_all(learner, x);

    Index expected_start = 0;
    int segments = 0, formed = 0, recognized = 0, transitions = 0;
    for (const Event& e : events) {
        switch (e.kind) {
            case EventKind::kSegment:
                EXPECT_EQ(e.start, expected_start);
                EXPECT_GT(e.end, e.start);
                expected_start = e.end;
                ++segments;
                break;
            case EventKind::kPrimitiveFormed:
                EXPECT_GE(e.members.size(), static_cast<size_t>(settings().tree.min_group_size));
                ++formed;
                break;
            case EventKind::kRecognized:
                EXPECT_GT(e.node, 0);
                ++recognized;
                break;
            case EventKind::kTransition:
                EXPECT_EQ(e.count, learner.graph().count(e.from, e.to) > 0 ? e.count : -1);
                ++transitions;
                break;
            case EventKind::kRecognizing:
            case EventKind::kPrediction:
                break;  // their own tests below
        }
    }
    EXPECT_EQ(expected_start, x.rows());
    EXPECT_GE(segments, 12);
    EXPECT_GE(formed, 3);
    EXPECT_GE(recognized, 3);
    EXPECT_GE(transitions, 2);
    EXPECT_EQ(static_cast<int>(learner.graph().nodes().size()), formed);
    Index counted = 0;
    for (const auto& edge : learner.graph().edges()) counted += edge.count;
    EXPECT_EQ(counted, transitions);
}

TEST(Learner, ContinuesFromASavedTreeWithItsSegmentNumbers) {
    const RowMatrix x = alternating_stream(9, 240, 2);
    Learner first(settings());
    LearnerOutput out;
    for (Index i = 0; i < x.rows(); ++i) first.step(x.row(i).data(), 3, out);
    first.finish(out);
    const Index next = first.next_segment();
    Learner second(settings(), first.tree(), first.graph(), first.last_primitive(), next);
    for (Index i = 0; i < 1000; ++i) {
        second.step(x.row(i).data(), 3, out);
        for (const Event& e : out.events)
            if (e.kind != EventKind::kRecognizing) EXPECT_GE(e.segment, next);
    }
}

TEST(Learner, APlacementThatThrowsLeavesTheSegmentOpenAndTheNumberingIntact) {
    // Finite but absurd values (primd refuses them now; the learner must still not be left half-updated):
    // the tree throws on the segment that holds them.
    RowMatrix x = alternating_stream(9, 240, 3);
    x.middleRows(1000, 60) *= 1e300;
    Learner learner(settings());
    std::vector<Event> events;
    LearnerOutput out;
    int throws = 0;
    for (Index i = 0; i < x.rows(); ++i) {
        try {
            learner.step(x.row(i).data(), 3, out);
        } catch (const Error&) {
            ++throws;
            continue;
        }
        events.insert(events.end(), out.events.begin(), out.events.end());
    }
    learner.finish(out);
    events.insert(events.end(), out.events.begin(), out.events.end());
    ASSERT_GT(throws, 0);
    Index expected_start = 0, expected_number = 0;
    for (const Event& e : events) {
        if (e.kind != EventKind::kSegment) continue;
        EXPECT_EQ(e.segment, expected_number++);  // no number lost to a failed placement
        EXPECT_EQ(e.start, expected_start);       // the failed segment's frames went into the next one
        expected_start = e.end;
    }
    EXPECT_EQ(learner.next_segment(), expected_number);
    EXPECT_EQ(expected_start, x.rows());
}

TEST(Learner, IsItsTwoHalvesRunTogether) {
    // The live engine runs SegmentCutter and SegmentPlacer on two threads; driven by hand in one they give the
    // Learner's events exactly, and break_chain() (a segment the engine could not learn) only drops the
    // transition into the next segment.
    const RowMatrix x = alternating_stream(12, 240, 1);
    Learner learner(settings());
    const std::vector<Event> expected = learn_all(learner, x);

    Index first_transition = -1;
    for (const Event& e : expected)
        if (e.kind == EventKind::kTransition && first_transition < 0) first_transition = e.segment;
    ASSERT_GE(first_transition, 0);
    for (const Index broken : {Index(-1), first_transition}) {
        SegmentCutter cutter(settings());
        SegmentPlacer placer(settings(), clustering::PrimitiveTree(settings().tree), graph::PrimitiveGraph(), -1, 0);
        std::vector<Event> events;
        auto close = [&](Index end) {
            RowMatrix data(cutter.frames_before(end), cutter.width());
            cutter.collect(end, data);
            if (placer.next_segment() == broken) placer.break_chain();
            LearnerOutput o;
            placer.place(cutter.segment_start(), end, data, o);
            cutter.close(end);
            events.insert(events.end(), o.events.begin(), o.events.end());
        };
        for (Index i = 0; i < x.rows(); ++i) {
            cutter.step(x.row(i).data(), 3);
            for (Index b : cutter.boundaries()) close(b);
        }
        cutter.finish();
        for (Index b : cutter.boundaries()) close(b);
        if (cutter.segmenter().counters().frames > cutter.segment_start()) close(cutter.segmenter().counters().frames);

        size_t k = 0, dropped = 0;
        for (const Event& e : expected) {
            if (e.kind == EventKind::kRecognizing) continue;  // the Learner's recognizer, not run here
            if (e.kind == EventKind::kTransition && e.segment == broken) {
                ++dropped;
                continue;
            }
            ASSERT_LT(k, events.size());
            EXPECT_EQ(events[k].kind, e.kind);
            EXPECT_EQ(events[k].segment, e.segment);
            EXPECT_EQ(events[k].start, e.start);
            EXPECT_EQ(events[k].end, e.end);
            EXPECT_EQ(events[k].node, e.node);
            EXPECT_EQ(events[k].distance, e.distance);
            if (e.kind == EventKind::kTransition && !(broken >= 0 && e.segment > broken)) EXPECT_EQ(events[k].count, e.count);
            ++k;
        }
        EXPECT_EQ(k, events.size());
        EXPECT_EQ(dropped, broken >= 0 ? 1u : 0u);
    }
}

namespace {

using primctl::test_streams::distinct_stream;
using primctl::test_streams::movement_at;

// Each node's movement: the one most of its members' frames are.
std::map<int, int> node_movements(const Learner& learner, const std::vector<Event>& events, int block) {
    std::map<Index, std::pair<Index, Index>> spans;
    for (const Event& e : events)
        if (e.kind == EventKind::kSegment) spans[e.segment] = {e.start, e.end};
    std::map<int, int> out;
    for (const auto& node : learner.tree().nodes()) {
        if (node.id == 0) continue;
        Index frames[3] = {0, 0, 0};
        for (const auto& m : node.members) {
            const auto [start, end] = spans.at(m->segment);
            for (Index f = start; f < end; ++f) ++frames[movement_at(f, block)];
        }
        out[node.id] = static_cast<int>(std::max_element(frames, frames + 3) - frames);
    }
    return out;
}

}  // namespace

TEST(Learner, RecognitionWhileMovingOnlyObserves) {
    // The recognizer reads the open segment and the placer's snapshots; it changes nothing the learner decides.
    const RowMatrix x = alternating_stream(15, 240, 4);
    Learner with(settings());
    LearnerSettings off = settings();
    off.recognition.max_leaves = 0;
    Learner without(off);
    std::vector<Event> a = learn_all(with, x), b = learn_all(without, x);
    size_t recognizing = 0;
    a.erase(std::remove_if(a.begin(), a.end(), [&](const Event& e) {
                return e.kind == EventKind::kRecognizing && ++recognizing;
            }),
            a.end());
    EXPECT_GT(recognizing, 5u);
    for (const Event& e : b) EXPECT_NE(e.kind, EventKind::kRecognizing);
    ASSERT_EQ(a.size(), b.size());
    for (size_t k = 0; k < a.size(); ++k) {
        EXPECT_EQ(a[k].kind, b[k].kind);
        EXPECT_EQ(a[k].segment, b[k].segment);
        EXPECT_EQ(a[k].start, b[k].start);
        EXPECT_EQ(a[k].end, b[k].end);
        EXPECT_EQ(a[k].node, b[k].node);
        EXPECT_EQ(a[k].distance, b[k].distance);
    }
    EXPECT_EQ(with.tree().nodes().size(), without.tree().nodes().size());
}

TEST(Learner, KnownMovementsAreRecognizedWhileTheyGoOn) {
    // Three movements taking turns every 240 frames: once primitives exist, most later blocks are told while
    // they go on (not a movement the tree keeps in no leaf of its own), mostly as a node of their own
    // movement, a few reports per segment at most when a repetition is told only in a later segment (each
    // movement repeats its period all through its block: RepetitionsAreToldAgainAtMostOncePerGap).
    const int block = 240;
    const RowMatrix x = distinct_stream(24, block, 5);
    LearnerSettings once = settings();
    once.recognition.again_after = 0;
    Learner learner(once);
    const std::vector<Event> events = learn_all(learner, x);
    const std::map<int, int> movement = node_movements(learner, events, block);
    std::map<Index, Index> segment_of;  // a segment's end -> its start
    for (const Event& e : events)
        if (e.kind == EventKind::kSegment) segment_of[e.end] = e.start;
    std::map<Index, int> per_segment;
    int known = 0, right = 0;
    std::set<Index> told;
    for (const Event& e : events) {
        if (e.kind != EventKind::kRecognizing) continue;
        EXPECT_LE(e.start, e.frame);
        EXPECT_GE(e.probability, settings().recognition.report_probability);
        EXPECT_LE(e.probability, 1.0 + 1e-12);
        ++per_segment[segment_of.upper_bound(e.frame)->second];
        told.insert(e.frame / block);
        ASSERT_TRUE(movement.count(e.node)) << e.node;
        ++known;
        right += movement.at(e.node) == movement_at(e.frame, block);
    }
    EXPECT_GE(known, 12);
    EXPECT_GE(right, 0.8 * known) << right << " of " << known;
    for (const auto& [start, count] : per_segment) EXPECT_LE(count, 3) << "the segment from " << start;
    // The later blocks (every movement seen four times by then) of the movements the tree has a leaf of.
    std::set<int> in_leaves;
    for (const auto& n : learner.tree().nodes())
        if (n.id != 0 && n.children.empty()) in_leaves.insert(movement.at(n.id));
    EXPECT_GE(in_leaves.size(), 2u);
    int blocks = 0, later = 0;
    for (Index b = 12; b < 24; ++b) {
        if (!in_leaves.count(movement_at(b * block, block))) continue;
        ++blocks;
        later += told.count(b) > 0;
    }
    EXPECT_GE(later, blocks - 1) << later << " of " << blocks;
}

TEST(Learner, RepetitionsAreToldAgainAtMostOncePerGap) {
    // The same stream with the default settings: each movement is a period repeated all through its block,
    // and is told again as it repeats, right as often as when told once per segment, never twice of one
    // primitive within again_gap frames (the stream is not downsampled: processed frames are input frames).
    const int block = 240;
    const RowMatrix x = distinct_stream(24, block, 5);
    auto told = [&](const LearnerSettings& s) {
        Learner learner(s);
        const std::vector<Event> events = learn_all(learner, x);
        const std::map<int, int> movement = node_movements(learner, events, block);
        std::vector<Event> out;
        int right = 0;
        for (const Event& e : events) {
            if (e.kind != EventKind::kRecognizing) continue;
            out.push_back(e);
            right += movement.at(e.node) == movement_at(e.frame, block);
        }
        EXPECT_GE(right, 0.8 * double(out.size())) << right << " of " << out.size();
        return out;
    };
    LearnerSettings once = settings();
    once.recognition.again_after = 0;
    const std::vector<Event> per_segment = told(once), again = told(settings());
    EXPECT_GT(again.size(), per_segment.size() + 12) << "repetitions told again: " << again.size() << " against "
                                                      << per_segment.size();
    for (size_t k = 1; k < again.size(); ++k)
        if (again[k].node == again[k - 1].node && again[k].start == again[k - 1].start)
            EXPECT_GE(again[k].frame - again[k - 1].frame, settings().recognition.again_gap) << again[k].frame;
}

TEST(Learner, ASegmentPlacedInAPrimitiveIsFollowedByThePredictionOfTheNext) {
    const RowMatrix x = alternating_stream(18, 240, 1);
    Learner learner(settings());
    const std::vector<Event> events = learn_all(learner, x);
    int predictions = 0, named = 0;
    for (size_t k = 0; k < events.size(); ++k) {
        const Event& e = events[k];
        if (e.kind != EventKind::kPrediction) continue;
        ++predictions;
        // After its segment's events, from the node the segment was placed in.
        Index segment_at = -1;
        for (size_t j = k; j-- > 0;)
            if (events[j].kind == EventKind::kSegment) { segment_at = static_cast<Index>(j); break; }
        ASSERT_GE(segment_at, 0);
        EXPECT_EQ(events[segment_at].segment, e.segment);
        EXPECT_EQ(events[segment_at].node, e.node);
        EXPECT_GT(e.node, 0);
        EXPECT_LE(e.next.size(), size_t(kPredictedPrimitives));
        for (size_t i = 1; i < e.next.size(); ++i) EXPECT_GE(e.next[i - 1].probability, e.next[i].probability);
        named += !e.next.empty();
    }
    EXPECT_GE(predictions, 8);
    EXPECT_GE(named, 4);
    // The last prediction is what the final graph says.
    for (auto it = events.rbegin(); it != events.rend(); ++it) {
        if (it->kind != EventKind::kPrediction) continue;
        const auto expected = learner.graph().most_likely_next(it->node, kPredictedPrimitives);
        ASSERT_EQ(it->next.size(), expected.size());
        for (size_t i = 0; i < expected.size(); ++i) EXPECT_EQ(it->next[i].node, expected[i].node);
        break;
    }
}

TEST(Learner, ASegmentDecidedAfterTheStillStartIsHeldKeepsItsFrames) {
    // A short movement between a still start and a long stand (more than max_segment_frames points, held by
    // the kernel width's rule until it runs): its segments are decided only then, and keep their frames.
    LearnerSettings s = settings();
    s.segmentation.kernel_width_warmup = 200;
    const RowMatrix motion = alternating_stream(2, 45, 3);
    const RowMatrix later = alternating_stream(6, 100, 4);
    RowMatrix x = RowMatrix::Zero(60 + motion.rows() + 2400 + later.rows(), 3);
    x.middleRows(60, motion.rows()) = motion;
    for (Index i = 60 + motion.rows(); i < x.rows(); ++i) x.row(i) = motion.row(motion.rows() - 1);
    x.bottomRows(later.rows()) = later;
    SegmentCutter cutter(s);
    int early = 0;
    for (Index i = 0; i < x.rows(); ++i) {
        cutter.step(x.row(i).data(), 3);
        for (Index end : cutter.boundaries()) {
            // (one processed frame per input frame: a short segment's frames, every one)
            if (end - cutter.segment_start() < 300)
                EXPECT_EQ(cutter.frames_before(end), end - cutter.segment_start())
                    << "segment " << cutter.segment_start() << "-" << end << " decided at frame " << i;
            RowMatrix rows(cutter.frames_before(end), cutter.width());
            cutter.collect(end, rows);
            if (rows.rows() > 0) {
                EXPECT_EQ(rows.row(rows.rows() - 1), x.row(end - 1));
            }
            early += end < 200 && i > s.max_segment_frames + end;
            cutter.close(end);
        }
    }
    EXPECT_GE(early, 1);  // a boundary of the movement decided more than max_segment_frames frames later
}
