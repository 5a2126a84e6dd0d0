#include "primctl/engine/snapshot.hpp"

#include <gtest/gtest.h>

#include <chrono>
#include <cstring>
#include <limits>
#include <random>

#include "primctl/common/error.hpp"
#include "primctl/engine/learner.hpp"
#include "support/allocation_counter.hpp"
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

// ---------------------------------------------------------------------------------------------------------
// Damaged and made-up snapshots: the reader refuses them with primctl::Error, allocates no more than the bytes
// could hold, and changes nothing it was given (the follower's exemplars) when it refuses.

namespace {

using Bytes = std::vector<std::uint8_t>;

Bytes full_snapshot(Learner& live) {
    SnapshotDelta delta;
    return write_snapshot(live.tree(), live.graph(), live.last_primitive(), live.next_segment(), delta);
}

void put_i64(Bytes& b, size_t at, std::int64_t v) { std::memcpy(b.data() + at, &v, sizeof v); }

// Header: magic, version, dimension, last primitive, next segment; then the exemplar count.
constexpr size_t kDimensionAt = 16, kExemplarCountAt = 40, kFirstExemplarAt = 48;

}  // namespace

TEST(Snapshot, ARefusedSnapshotAddsNoExemplars) {
    Learner live(settings());
    feed(live, 6, 2);
    Bytes bytes = full_snapshot(live);
    bytes.push_back(0);  // damage found only at the end, after the exemplars were read
    std::map<Index, clustering::ExemplarPtr> exemplars;
    EXPECT_THROW(read_snapshot(bytes.data(), bytes.size(), exemplars), Error);
    EXPECT_TRUE(exemplars.empty());
}

TEST(Snapshot, AMatrixWhoseSizeOverflowsIsRefusedNotAllocated) {
    Learner live(settings());
    feed(live, 6, 2);
    Bytes bytes = full_snapshot(live);
    // The first exemplar's data: 2^32 x 2^32 (the product overflows int64 to 0).
    put_i64(bytes, kFirstExemplarAt + 8, std::int64_t(1) << 32);
    put_i64(bytes, kFirstExemplarAt + 16, std::int64_t(1) << 32);
    std::map<Index, clustering::ExemplarPtr> exemplars;
    primctl::test::AllocationCounter counter;
    EXPECT_THROW(read_snapshot(bytes.data(), bytes.size(), exemplars), Error);
    EXPECT_LT(counter.seen().largest, bytes.size());
}

TEST(Snapshot, ACountLargerThanTheBytesLeftIsRefusedAtOnce) {
    Learner live(settings());
    feed(live, 6, 2);
    Bytes bytes = full_snapshot(live);
    put_i64(bytes, kExemplarCountAt, std::int64_t(1) << 62);
    std::map<Index, clustering::ExemplarPtr> exemplars;
    try {
        read_snapshot(bytes.data(), bytes.size(), exemplars);
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("exemplar count 4611686018427387904"), std::string::npos) << e.what();
    }
    put_i64(bytes, kExemplarCountAt, -1);
    EXPECT_THROW(read_snapshot(bytes.data(), bytes.size(), exemplars), Error);
}

TEST(Snapshot, AStartVectorOfTwoColumnsAndADimensionMismatchAreRefused) {
    Learner live(settings());
    feed(live, 6, 2);
    Bytes bytes = full_snapshot(live);
    std::int64_t rows, cols;
    std::memcpy(&rows, bytes.data() + kFirstExemplarAt + 8, 8);
    std::memcpy(&cols, bytes.data() + kFirstExemplarAt + 16, 8);
    const size_t start_at = kFirstExemplarAt + 24 + size_t(rows * cols) * 8;  // the model's start vector
    Bytes two_columns = bytes;
    std::int64_t k;
    std::memcpy(&k, two_columns.data() + start_at, 8);
    ASSERT_EQ(k % 2, 0) << "the test wants an even number of states to split into two columns";
    put_i64(two_columns, start_at, k / 2);
    put_i64(two_columns, start_at + 8, 2);
    std::map<Index, clustering::ExemplarPtr> exemplars;
    EXPECT_THROW(read_snapshot(two_columns.data(), two_columns.size(), exemplars), Error);
    Bytes other_dimension = bytes;
    put_i64(other_dimension, kDimensionAt, 4);
    EXPECT_THROW(read_snapshot(other_dimension.data(), other_dimension.size(), exemplars), Error);
}

TEST(Snapshot, RestoreRefusesATreeWhoseChildrenDoNotMatchTheirParents) {
    Learner live(settings());
    feed(live, 12, 5);
    const Bytes bytes = full_snapshot(live);
    std::map<Index, clustering::ExemplarPtr> exemplars;
    State s = read_snapshot(bytes.data(), bytes.size(), exemplars);
    ASSERT_GT(s.nodes.size(), 2u);
    auto nodes = s.nodes;
    nodes[0].children.push_back(999);  // a child that is not there: the tree would index past its nodes
    EXPECT_THROW(clustering::PrimitiveTree::restore(settings().tree, s.dimension, nodes), Error);
    nodes = s.nodes;
    nodes[0].children.push_back(nodes[0].children.front());
    EXPECT_THROW(clustering::PrimitiveTree::restore(settings().tree, s.dimension, nodes), Error);
    nodes = s.nodes;
    nodes.back().pool.push_back(nodes.back().pool.empty() ? nodes[0].pool.front() : nodes.back().pool.front());
    EXPECT_THROW(clustering::PrimitiveTree::restore(settings().tree, s.dimension, nodes), Error);
    EXPECT_NO_THROW(clustering::PrimitiveTree::restore(settings().tree, s.dimension, s.nodes));
}

TEST(SnapshotFuzz, MutatedRealSnapshotsAreReadOrRefusedWithErrorWithinTheirSize) {
    Learner live(settings());
    feed(live, 12, 7);
    SnapshotDelta delta;
    const Bytes full = write_snapshot(live.tree(), live.graph(), live.last_primitive(), live.next_segment(), delta);
    feed(live, 4, 8);
    const Bytes next = write_snapshot(live.tree(), live.graph(), live.last_primitive(), live.next_segment(), delta);
    std::map<Index, clustering::ExemplarPtr> base;
    read_snapshot(full.data(), full.size(), base);

    std::mt19937_64 rng(20240610);
    static const std::int64_t specials[] = {0, 1, -1, 2, std::int64_t(1) << 31, (std::int64_t(1) << 31) - 1,
                                            std::int64_t(1) << 32, std::numeric_limits<std::int64_t>::max(),
                                            std::numeric_limits<std::int64_t>::min(), 1000000000};
    constexpr int kMutations = 3000;  // per snapshot
    int read = 0, refused = 0, restored = 0;
    double worst_ratio = 0;
    const auto begin = std::chrono::steady_clock::now();
    for (const Bytes* original : {&full, &next}) {
        for (int i = 0; i < kMutations; ++i) {
            Bytes b = *original;
            const int op = static_cast<int>(rng() % 5);
            if (op == 0) {
                for (int f = 0; f < 1 + static_cast<int>(rng() % 3); ++f) b[rng() % b.size()] ^= std::uint8_t(1u << (rng() % 8));
            } else if (op == 1) {
                b.resize(rng() % b.size());
            } else if (op == 2) {
                for (size_t n = 1 + rng() % 64; n > 0; --n) b.push_back(static_cast<std::uint8_t>(rng()));
            } else {  // an aligned 64-bit word (every field is one) replaced, mostly in the structure up front
                const size_t words = b.size() / 8;
                const size_t w = op == 3 ? rng() % std::min<size_t>(words, 64) : rng() % words;
                put_i64(b, w * 8, rng() % 4 == 0 ? static_cast<std::int64_t>(rng()) : specials[rng() % std::size(specials)]);
            }
            // Deltas refer to exemplars of the full snapshot: read them against a copy of what it held.
            std::map<Index, clustering::ExemplarPtr> exemplars = original == &next ? base
                                                                                   : std::map<Index, clustering::ExemplarPtr>{};
            const size_t before = exemplars.size();
            State s;
            bool ok = false;
            {
                primctl::test::AllocationCounter counter;
                try {
                    s = read_snapshot(b.data(), b.size(), exemplars);
                    ok = true;
                } catch (const Error&) {
                    // refused: what we want for damage (anything else escapes and fails the test)
                }
                const auto seen = counter.seen();
                worst_ratio = std::max(worst_ratio, double(seen.total) / double(b.size() + 1));
                ASSERT_LE(seen.total, 32 * b.size() + 65536) << "mutation " << i;
            }
            if (!ok) {
                EXPECT_EQ(exemplars.size(), before) << "a refused snapshot changed the exemplars";
                ++refused;
                continue;
            }
            ++read;
            // Some of the accepted ones (damaged values) all the way into a tree, as primd and the controller do.
            if (original == &full && restored < 60 && !s.nodes.empty()) {
                ++restored;
                try {
                    clustering::PrimitiveTree::restore(settings().tree, s.dimension, s.nodes);
                } catch (const Error&) {
                }
            }
        }
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
    std::printf("snapshot fuzz: %d read, %d refused in %.2f s (%.0f per second), allocation <= %.1f x size\n", read,
                refused, seconds, double(read + refused) / seconds, worst_ratio);
    EXPECT_GT(refused, kMutations / 2);
    EXPECT_GT(read, 10);
}
