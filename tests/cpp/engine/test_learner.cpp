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
                EXPECT_GE(e.members.size(), 3u);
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
