#include "primctl/graph/primitive_graph.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "primctl/common/error.hpp"

using namespace primctl;
using namespace primctl::graph;

namespace {

PrimitiveGraph sample_graph() {
    PrimitiveGraph g;
    for (int n : {1, 2, 3, 4, 5}) g.add_node(n);
    // 1 -> 2 (3x), 1 -> 3 (1x), 2 -> 4 (1x), 3 -> 4 (2x), 2 -> 5 (3x), 4 -> 1 (1x)
    for (int i = 0; i < 3; ++i) g.observe(1, 2);
    g.observe(1, 3);
    g.observe(2, 4);
    for (int i = 0; i < 2; ++i) g.observe(3, 4);
    for (int i = 0; i < 3; ++i) g.observe(2, 5);
    g.observe(4, 1);
    return g;
}

}  // namespace

TEST(PrimitiveGraph, CountsAndProbabilities) {
    const PrimitiveGraph g = sample_graph();
    EXPECT_EQ(g.count(1, 2), 3);
    EXPECT_DOUBLE_EQ(g.probability(1, 2), 0.75);
    EXPECT_DOUBLE_EQ(g.probability(2, 5), 0.75);
    EXPECT_DOUBLE_EQ(g.probability(5, 1), 0.0);
    EXPECT_EQ(g.edges().size(), 6u);
}

TEST(PrimitiveGraph, ObserveReturnsOneForANewTransition) {
    PrimitiveGraph g;
    g.add_node(1);
    g.add_node(2);
    EXPECT_EQ(g.observe(1, 2), 1);
    EXPECT_EQ(g.observe(1, 2), 2);
    EXPECT_THROW(g.observe(1, 9), Error);
}

TEST(PrimitiveGraph, MostLikelyPathMatchesEnumeration) {
    const PrimitiveGraph g = sample_graph();
    // 1 -> 4: via 2 (0.75 * 0.25 = 0.1875) or via 3 (0.25 * 1.0 = 0.25): via 3 wins.
    EXPECT_EQ(g.most_likely_path(1, 4), (std::vector<int>{1, 3, 4}));
    EXPECT_EQ(g.most_likely_path(1, 5), (std::vector<int>{1, 2, 5}));
    EXPECT_EQ(g.most_likely_path(3, 3), (std::vector<int>{3}));
    EXPECT_TRUE(g.most_likely_path(5, 1).empty());
}

TEST(PrimitiveGraph, RandomWalksFollowTheTransitionProbabilities) {
    const PrimitiveGraph g = sample_graph();
    std::map<int, int> second;
    const int walks = 4000;
    for (int s = 0; s < walks; ++s) {
        const auto walk = g.sample_walk(1, 3, static_cast<std::uint64_t>(s));
        ASSERT_GE(walk.size(), 2u);
        for (size_t i = 1; i < walk.size(); ++i) ASSERT_GT(g.count(walk[i - 1], walk[i]), 0);
        ++second[walk[1]];
    }
    EXPECT_NEAR(double(second[2]) / walks, 0.75, 0.03);
    EXPECT_NEAR(double(second[3]) / walks, 0.25, 0.03);
    EXPECT_EQ(g.sample_walk(5, 10, 1), (std::vector<int>{5}));  // no way out of 5
}

TEST(PrimitiveGraph, RestoreKeepsCounts) {
    const PrimitiveGraph g = sample_graph();
    const PrimitiveGraph r = PrimitiveGraph::restore(g.nodes(), g.edges());
    EXPECT_EQ(r.edges().size(), g.edges().size());
    EXPECT_DOUBLE_EQ(r.probability(3, 4), 1.0);
    EXPECT_THROW(PrimitiveGraph::restore({1}, {{1, 2, 1}}), Error);
}

TEST(PrimitiveGraph, TheMostLikelyNextPrimitivesComeInOrderOfTheirProbability) {
    PrimitiveGraph g = sample_graph();
    g.observe(1, 4);
    g.observe(1, 4);
    g.observe(1, 5);
    g.observe(1, 5);  // from 1: 2 (3x), 3 (1x), 4 (2x), 5 (2x); into: 1 (1), 2 (3), 3 (1), 4 (5), 5 (5) of 15
    const auto counted = g.most_likely_next(1, 3, 0.0);  // no prior: the counts alone
    ASSERT_EQ(counted.size(), 3u);
    EXPECT_EQ(counted[0].node, 2);
    EXPECT_DOUBLE_EQ(counted[0].probability, 3.0 / 8.0);
    EXPECT_EQ(counted[1].node, 4);  // 4 and 5 equally likely: by node number
    EXPECT_EQ(counted[2].node, 5);
    EXPECT_DOUBLE_EQ(counted[2].probability, 2.0 / 8.0);
    // With a prior of one transition: (count + q) / (8 + 1); the probabilities of every node add up to 1.
    const auto all = g.most_likely_next(1, 10);
    ASSERT_EQ(all.size(), 5u);
    EXPECT_DOUBLE_EQ(all[0].probability, (3.0 + 3.0 / 15.0) / 9.0);
    double sum = 0.0;
    for (const auto& s : all) sum += s.probability;
    EXPECT_NEAR(sum, 1.0, 1e-12);
    EXPECT_EQ(all[1].node, 4);  // 4 and 5 equal again: by node number
    // Nothing followed 5 yet: what follows anything, 4 and 5 first (5 each), then 2.
    const auto from_five = g.most_likely_next(5, 3);
    ASSERT_EQ(from_five.size(), 3u);
    EXPECT_EQ(from_five[0].node, 4);
    EXPECT_EQ(from_five[1].node, 5);
    EXPECT_EQ(from_five[2].node, 2);
    EXPECT_DOUBLE_EQ(from_five[0].probability, 5.0 / 15.0);
    EXPECT_TRUE(g.most_likely_next(5, 3, 0.0).empty());  // no prior, no transition from 5
    EXPECT_TRUE(g.most_likely_next(1, 0).empty());
    EXPECT_TRUE(PrimitiveGraph().most_likely_next(1, 3).empty());  // no transition at all
    EXPECT_THROW(g.most_likely_next(1, -1), Error);
    EXPECT_THROW(g.most_likely_next(1, 3, -1.0), Error);
    // Restored, the same.
    const PrimitiveGraph r = PrimitiveGraph::restore(g.nodes(), g.edges());
    const auto again = r.most_likely_next(5, 3);
    ASSERT_EQ(again.size(), 3u);
    EXPECT_DOUBLE_EQ(again[0].probability, from_five[0].probability);
}
