#include "primctl/engine/learner.hpp"

#include <gtest/gtest.h>

#include "primctl/common/error.hpp"
#include "synthetic_stream.hpp"

using namespace primctl;
using namespace primctl::engine;

using primctl::test_streams::alternating_stream;

namespace {
LearnerSettings settings() { return primctl::test_streams::small_learner_settings(); }
}  // namespace

TEST(Learner, SegmentsCoverTheStreamAndRepeatedMovementsBecomePrimitives) {
    const RowMatrix x = alternating_stream(18, 240, 1);
    Learner learner(settings());
    std::vector<Event> events;
    LearnerOutput out;
    for (Index i = 0; i < x.rows(); ++i) {
        learner.step(x.row(i).data(), 3, out);
        events.insert(events.end(), out.events.begin(), out.events.end());
    }
    learner.finish(out);
    events.insert(events.end(), out.events.begin(), out.events.end());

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
        for (const Event& e : out.events) EXPECT_GE(e.segment, next);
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
    std::vector<Event> expected;
    LearnerOutput out;
    for (Index i = 0; i < x.rows(); ++i) {
        learner.step(x.row(i).data(), 3, out);
        expected.insert(expected.end(), out.events.begin(), out.events.end());
    }
    learner.finish(out);
    expected.insert(expected.end(), out.events.begin(), out.events.end());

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
