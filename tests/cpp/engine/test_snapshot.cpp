#include "primctl/engine/snapshot.hpp"

#include <gtest/gtest.h>

#include <random>

#include "primctl/common/error.hpp"
#include "primctl/engine/learner.hpp"
#include "synthetic_stream.hpp"

using namespace primctl;
using namespace primctl::engine;

namespace {

LearnerSettings settings() { return primctl::test_streams::small_learner_settings(); }

void feed(Learner& learner, int blocks, unsigned seed) {
    const RowMatrix x = primctl::test_streams::alternating_stream(blocks, 240, seed);
    LearnerOutput out;
    for (Index i = 0; i < x.rows(); ++i) learner.step(x.row(i).data(), 3, out);
}

}  // namespace

TEST(Snapshot, DeltasAppliedInOrderRestoreTheLearnerExactly) {
    Learner live(settings());
    SnapshotDelta delta;
    std::map<Index, clustering::ExemplarPtr> exemplars;
    std::map<int, clustering::Node> nodes;
    State last;
    for (int round = 0; round < 4; ++round) {
        feed(live, 5, 10 + round);
        const auto bytes = write_snapshot(live.tree(), live.graph(), live.last_primitive(), live.next_segment(), delta);
        last = read_snapshot(bytes.data(), bytes.size(), exemplars);
        for (auto& n : last.nodes) nodes[n.id] = n;
    }
    ASSERT_GT(live.tree().nodes().size(), 2u);
    std::vector<clustering::Node> all;
    for (auto& [id, n] : nodes) all.push_back(n);
    ASSERT_EQ(all.size(), live.tree().nodes().size());
    std::vector<int> graph_nodes;
    for (const auto& n : all)
        if (n.id) graph_nodes.push_back(n.id);
    // The learner rebuilt from the deltas and one continuing the live tree must agree event for event.
    Learner c(settings(), clustering::PrimitiveTree::restore(settings().tree, last.dimension, all),
              graph::PrimitiveGraph::restore(graph_nodes, last.edges), last.last_primitive, last.next_segment);
    Learner d(settings(), live.tree(), live.graph(), live.last_primitive(), live.next_segment());
    LearnerOutput oa, ob;
    std::mt19937 rng(99);
    std::normal_distribution<double> noise(0.0, 0.02);
    for (int i = 0; i < 2400; ++i) {
        double x[3];
        for (int k = 0; k < 3; ++k) x[k] = std::sin(0.9 * i * (k + 1) + k) * 0.5 + noise(rng);
        c.step(x, 3, oa);
        d.step(x, 3, ob);
        ASSERT_EQ(oa.events.size(), ob.events.size()) << "frame " << i;
        for (size_t e = 0; e < oa.events.size(); ++e) {
            EXPECT_EQ(oa.events[e].kind, ob.events[e].kind);
            EXPECT_EQ(oa.events[e].node, ob.events[e].node);
            EXPECT_EQ(oa.events[e].distance, ob.events[e].distance);
        }
    }
}

TEST(Snapshot, DamagedBytesAreRefused) {
    Learner live(settings());
    feed(live, 4, 1);
    SnapshotDelta delta;
    auto bytes = write_snapshot(live.tree(), live.graph(), live.last_primitive(), live.next_segment(), delta);
    std::map<Index, clustering::ExemplarPtr> exemplars;
    EXPECT_THROW(read_snapshot(bytes.data(), bytes.size() / 2, exemplars), Error);
    bytes[0] = 'X';
    EXPECT_THROW(read_snapshot(bytes.data(), bytes.size(), exemplars), Error);
}

TEST(Snapshot, AFollowerForgetsExemplarsTheTreeNoLongerHolds) {
    LearnerSettings s = settings();
    s.tree.max_exemplars = 4;
    s.tree.max_kept_exemplars = 8;
    Learner live(s);
    SnapshotDelta delta;
    SnapshotFollower follower;
    std::map<Index, clustering::ExemplarPtr> everything;  // a reader that never forgets, for comparison
    Index most = 0;
    for (int round = 0; round < 8; ++round) {
        feed(live, 4, 40 + round);
        const auto bytes = write_snapshot(live.tree(), live.graph(), live.last_primitive(), live.next_segment(), delta);
        follower.read(bytes.data(), bytes.size());
        read_snapshot(bytes.data(), bytes.size(), everything);
        EXPECT_EQ(static_cast<Index>(follower.exemplars_held()), live.tree().kept_exemplars()) << "round " << round;
        most = std::max<Index>(most, static_cast<Index>(follower.exemplars_held()));
    }
    EXPECT_LE(most, 8);
    EXPECT_GT(everything.size(), 12u);  // the stream did carry more than the budget
}
