#include "primctl/clustering/primitive_tree.hpp"

#include <gtest/gtest.h>

#include <limits>

#include <cmath>
#include <map>
#include <memory>
#include <random>
#include <set>

#include "primctl/common/error.hpp"

using namespace primctl;
using namespace primctl::clustering;

namespace {

// Three kinds of movement in 3 channels, each a smooth trajectory with its own shape; every repetition has
// its own length, amplitude jitter and noise.
RowMatrix movement(int kind, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 0.03);
    std::uniform_int_distribution<int> length(36, 48);
    std::uniform_real_distribution<double> jitter(0.9, 1.1);
    const int T = length(rng);
    const double a = jitter(rng);
    RowMatrix x(T, 3);
    for (int t = 0; t < T; ++t) {
        const double u = double(t) / (T - 1);
        switch (kind) {
            case 0: x.row(t) << a * std::sin(M_PI * u), 0.2 * u, -0.5; break;           // raise and lower
            case 1: x.row(t) << -0.5, a * std::sin(2 * M_PI * u), a * std::cos(2 * M_PI * u); break;  // circle
            default: x.row(t) << a * (1 - 2 * u), a * (2 * u - 1), 0.8 * std::sin(4 * M_PI * u); break;
        }
        for (int d = 0; d < 3; ++d) x(t, d) += noise(rng);
    }
    return x;
}

TreeSettings settings() {
    TreeSettings s;
    s.segment_states = 6;
    s.group_states = 6;
    s.min_segment_frames = 10;
    s.variance_floor = 1e-3;
    return s;
}

// The nodes of a tree of settings `s` grown from twelve repetitions of movements 0 and 1, taken alternately.
std::vector<Node> nodes_of_two_movements(const TreeSettings& s, int& dimension) {
    PrimitiveTree grown(s);
    for (int i = 0; i < 12; ++i) grown.insert(i, movement(i % 2, 700 + i));
    dimension = grown.dimension();
    return grown.nodes();
}

// Four more repetitions of movements 0 and 1 are recognized, each by a group of its own movement's members, and
// movement 2, unlike both, is not.
void expect_both_movements_recognized_and_a_third_not(PrimitiveTree& tree) {
    for (int i = 12; i < 16; ++i) {
        const Placement p = tree.insert(i, movement(i % 2, 700 + i));
        ASSERT_TRUE(p.recognized) << "segment " << i;
        for (const auto& m : tree.node(p.node).members) EXPECT_EQ(m->segment % 2, i % 2) << "node " << p.node;
    }
    EXPECT_FALSE(tree.insert(16, movement(2, 716)).recognized);
}

}  // namespace

TEST(PrimitiveTree, FormsOnePureGroupPerKindAndRecognisesLaterRepetitions) {
    PrimitiveTree tree(settings());
    std::map<int, int> kind_of_segment;
    std::vector<Placement> placements;
    for (int i = 0; i < 24; ++i) {
        const int kind = i % 3;
        kind_of_segment[i] = kind;
        placements.push_back(tree.insert(i, movement(kind, 100 + i)));
    }
    // Every non-root node holds one kind only.
    std::set<int> kinds_with_group;
    for (const Node& n : tree.nodes()) {
        if (n.id == 0) continue;
        std::set<int> kinds;
        for (const auto& m : n.members) kinds.insert(kind_of_segment[m->segment]);
        EXPECT_EQ(kinds.size(), 1u) << "node " << n.id << " mixes kinds";
        kinds_with_group.insert(*kinds.begin());
    }
    EXPECT_EQ(kinds_with_group.size(), 3u);
    // Once groups exist, repetitions are recognised as the group of their kind.
    int recognised = 0, late = 0;
    for (int i = 12; i < 24; ++i) {
        ++late;
        if (!placements[i].recognized) continue;
        ++recognised;
        std::set<int> kinds;
        for (const auto& m : tree.node(placements[i].node).members) kinds.insert(kind_of_segment[m->segment]);
        EXPECT_EQ(kinds, std::set<int>{kind_of_segment[i]}) << "segment " << i;
    }
    EXPECT_GE(recognised, late * 3 / 4);
}

// The same 24 segments shown three times: the copies are recognized and absorbed, so the tree keeps the size
// the first showing gave it; without absorption (redundancy 0) each showing splits groups into children of
// copies.
TEST(PrimitiveTree, RepeatingWhatWasShownRefinesModelsWithoutGrowingTheTree) {
    auto nodes_after_three_showings = [](double redundancy, size_t& after_first, int& recognized_last) {
        TreeSettings s = settings();
        s.redundancy = redundancy;
        PrimitiveTree tree(s);
        recognized_last = 0;
        for (int pass = 0; pass < 3; ++pass) {
            for (int i = 0; i < 24; ++i) {
                const Placement p = tree.insert(pass * 24 + i, movement(i % 3, 100 + i));
                if (pass == 2) recognized_last += p.recognized;
            }
            if (pass == 0) after_first = tree.nodes().size();
        }
        return tree.nodes().size();
    };
    size_t first = 0;
    int recognized = 0;
    const size_t absorbed = nodes_after_three_showings(0.1, first, recognized);
    EXPECT_EQ(absorbed, first);
    EXPECT_EQ(recognized, 24);
    size_t first_without = 0;
    const size_t grown = nodes_after_three_showings(0.0, first_without, recognized);
    EXPECT_GT(grown, first_without);
}

// A segment is compared with every group, not only along the descent from the root: a group of one kind
// hung below a group of another kind (which never accepts that kind) still recognizes its repetitions.
TEST(PrimitiveTree, PlacementComparesEveryGroupNotOnlyTheDescent) {
    PrimitiveTree grown(settings());
    for (int i = 0; i < 12; ++i) grown.insert(i, movement(i % 2, 300 + i));
    std::vector<Node> nodes = grown.nodes();
    ASSERT_EQ(nodes[0].children.size(), 2u) << nodes.size() << " nodes";
    const int upper = nodes[0].children[0], lower = nodes[0].children[1];
    ASSERT_LT(upper, lower);
    const int lower_kind = static_cast<int>(nodes[lower].members.front()->segment % 2);
    nodes[0].children = {upper};
    nodes[upper].children.push_back(lower);
    nodes[lower].parent = upper;
    for (Node& n : nodes)  // the lower group's subtree moves one level down
        for (int a = n.id; a > 0; a = nodes[a].parent)
            if (a == lower) ++n.depth;
    PrimitiveTree tree = PrimitiveTree::restore(settings(), grown.dimension(), nodes);
    auto below_lower = [&](int node) {
        for (int a = node; a > 0; a = tree.node(a).parent)
            if (a == lower) return true;
        return false;
    };
    for (int i = 12; i < 16; ++i) {
        const Placement p = tree.insert(i, movement(lower_kind, 300 + 2 * i + lower_kind));
        EXPECT_TRUE(p.recognized) << "segment " << i;
        EXPECT_TRUE(below_lower(p.node)) << "segment " << i << " placed in " << p.node;
    }
}

// Group models that accept nothing (accept_factor next to 0): a repetition is still recognized when its two
// nearest segments are members of one group and the nearest is close enough; without that rule (nearest_factor
// 0) it is not, and a movement unlike anything shown is not recognized by its neighbours either.
TEST(PrimitiveTree, ASegmentWhoseTwoNearestSegmentsAreOneGroupsMembersIsRecognizedAsThatGroup) {
    auto late_placements = [](double nearest_factor) {
        TreeSettings s = settings();
        s.accept_factor = 1e-9;
        s.nearest_factor = nearest_factor;
        PrimitiveTree tree(s);
        for (int i = 0; i < 12; ++i) tree.insert(i, movement(i % 2, 500 + i));
        std::vector<Placement> late;
        for (int i = 12; i < 16; ++i) late.push_back(tree.insert(i, movement(i % 2, 500 + i)));
        late.push_back(tree.insert(16, movement(2, 516)));
        return std::make_pair(std::move(tree), std::move(late));
    };
    auto [tree, late] = late_placements(0.5);
    for (size_t k = 0; k + 1 < late.size(); ++k) {
        ASSERT_TRUE(late[k].recognized) << "segment " << late[k].segment;
        for (const auto& m : tree.node(late[k].node).members)
            if (m->segment != late[k].segment) EXPECT_EQ(m->segment % 2, late[k].segment % 2) << "node " << late[k].node;
    }
    EXPECT_FALSE(late.back().recognized) << "a third kind placed in " << late.back().node;
    auto [plain, unaided] = late_placements(0.0);
    for (const Placement& p : unaided) EXPECT_FALSE(p.recognized) << "segment " << p.segment;
}

// A group formed while the tree had seen little was formed with the cutoff of the few distances seen then, and
// its members may be closer than the repetitions to come. The groups here are given a radius and a formation
// cutoff far below what their members' spread shows (as such an early group would have): they still recognize
// their movement, judged on the cutoff a group would be formed with at the root now, and a third movement
// unlike both is still not recognized. (Group models alone: no recognition by neighbours.)
TEST(PrimitiveTree, AGroupFormedEarlyAcceptsOnTheScaleTheTreeHasSeenSince) {
    TreeSettings s = settings();
    s.nearest_factor = 0;
    int dimension = 0;
    std::vector<Node> nodes = nodes_of_two_movements(s, dimension);
    ASSERT_GE(nodes.size(), 3u);
    for (size_t n = 1; n < nodes.size(); ++n) nodes[n].radius = nodes[n].formation_cutoff = 1e-6;
    PrimitiveTree tree = PrimitiveTree::restore(s, dimension, nodes);
    expect_both_movements_recognized_and_a_third_not(tree);
}

// A group admits a segment by its distance to the group model; two members' own models may lie several times
// farther apart than either lies from the group's (short fragments most), so a member admitted near the group's
// edge gave it a radius far beyond its cutoffs. Were the radius part of the reach, the group would then accept
// farther out, and every later admission farther still (measured: a group on Romeo's joints went from radius 94 to
// 1408 and took 14 segments of other motions). The groups here are given such a radius: they still recognize
// their own movements, and a third movement unlike both stays at the root; with member_reach (the radius in
// the reach) a group takes it. (Group models alone: no recognition by neighbours.)
TEST(PrimitiveTree, AGroupsReachDoesNotGrowWithTheSpreadOfWhatItAdmitted) {
    TreeSettings s = settings();
    s.nearest_factor = 0;
    int dimension = 0;
    std::vector<Node> nodes = nodes_of_two_movements(s, dimension);
    ASSERT_GE(nodes.size(), 3u);
    for (size_t n = 1; n < nodes.size(); ++n) nodes[n].radius = 1e6;
    PrimitiveTree tree = PrimitiveTree::restore(s, dimension, nodes);
    expect_both_movements_recognized_and_a_third_not(tree);

    s.member_reach = 1;
    PrimitiveTree drifting = PrimitiveTree::restore(s, dimension, nodes);
    EXPECT_TRUE(drifting.insert(16, movement(2, 716)).recognized);
}

TEST(PrimitiveTree, ShortSegmentsAreNotLearned) {
    PrimitiveTree tree(settings());
    const Placement p = tree.insert(0, movement(0, 1).topRows(5));
    EXPECT_FALSE(p.learned);
    EXPECT_EQ(p.node, 0);
    EXPECT_TRUE(tree.node(0).pool.empty());
}

TEST(PrimitiveTree, PoolsAndMembersStayCapped) {
    TreeSettings s = settings();
    s.max_exemplars = 5;
    PrimitiveTree tree(s);
    for (int i = 0; i < 30; ++i) tree.insert(i, movement(i % 3, 200 + i));
    for (const Node& n : tree.nodes()) {
        EXPECT_LE(n.pool.size(), 5u);
        EXPECT_LE(n.members.size(), 5u);
        EXPECT_EQ(n.pool_distances.rows(), static_cast<Index>(n.pool.size()));
    }
}

TEST(PrimitiveTree, TheWholeTreeKeepsAtMostItsBudgetOfSegments) {
    TreeSettings s = settings();
    s.max_exemplars = 8;
    s.max_kept_exemplars = 10;
    PrimitiveTree tree(s);
    PrimitiveTree unbounded(settings());
    std::map<int, size_t> smallest_group;
    for (int i = 0; i < 45; ++i) {
        const RowMatrix x = movement(i % 3, 500 + i);
        tree.insert(i, x);
        unbounded.insert(i, x);
        EXPECT_LE(tree.kept_exemplars(), 10) << "after segment " << i;
    }
    EXPECT_GT(unbounded.kept_exemplars(), 30);
    std::set<const Exemplar*> distinct;
    for (const Node& n : tree.nodes()) {
        for (const auto& e : n.pool) distinct.insert(e.get());
        for (const auto& e : n.members) distinct.insert(e.get());
        EXPECT_EQ(n.member_distances.rows(), static_cast<Index>(n.members.size()));
        EXPECT_EQ(n.pool_distances.rows(), static_cast<Index>(n.pool.size()));
        EXPECT_EQ(n.member_fit.size(), n.members.size());
        if (n.id != 0) {
            EXPECT_GE(n.members.size(), static_cast<size_t>(s.min_group_size)) << "node " << n.id;
        }
    }
    EXPECT_EQ(static_cast<Index>(distinct.size()), tree.kept_exemplars());
    // Later repetitions are still recognised with the budget.
    int recognised = 0;
    for (int i = 45; i < 54; ++i) recognised += tree.insert(i, movement(i % 3, 500 + i)).recognized;
    EXPECT_GE(recognised, 6);
    // A restored tree counts the same segments.
    EXPECT_EQ(PrimitiveTree::restore(s, 3, tree.nodes()).kept_exemplars(), tree.kept_exemplars());
}

TEST(PrimitiveTree, NoGroupFormsBeyondMaxNodes) {
    TreeSettings s = settings();
    s.max_nodes = 2;
    PrimitiveTree tree(s);
    int recognised = 0;
    for (int i = 0; i < 30; ++i) recognised += tree.insert(i, movement(i % 3, 600 + i)).recognized;
    EXPECT_EQ(tree.nodes().size(), 2u);
    EXPECT_GT(recognised, 0);
}

TEST(PrimitiveTree, RestoredTreePlacesTheNextSegmentsIdentically) {
    PrimitiveTree tree(settings());
    for (int i = 0; i < 15; ++i) tree.insert(i, movement(i % 3, 300 + i));
    PrimitiveTree restored = PrimitiveTree::restore(settings(), tree.dimension(), tree.nodes());
    for (int i = 15; i < 24; ++i) {
        const RowMatrix x = movement((i * 7) % 3, 300 + i);
        const Placement a = tree.insert(i, x);
        const Placement b = restored.insert(i, x);
        EXPECT_EQ(a.node, b.node);
        EXPECT_EQ(a.distance, b.distance);  // bit for bit
        EXPECT_EQ(a.new_nodes, b.new_nodes);
    }
    ASSERT_EQ(tree.nodes().size(), restored.nodes().size());
    for (size_t n = 0; n < tree.nodes().size(); ++n)
        EXPECT_EQ(tree.nodes()[n].model.means, restored.nodes()[n].model.means);
}

TEST(PrimitiveTree, SegmentsOfTheWrongWidthAreRefused) {
    PrimitiveTree tree(settings());
    tree.insert(0, movement(0, 1));
    try {
        tree.insert(1, RowMatrix::Zero(40, 4));
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("segment 1 has 4 values per frame, the tree 3"), std::string::npos);
    }
}

TEST(PrimitiveTree, RestoreRefusesInconsistentNodes) {
    PrimitiveTree tree(settings());
    for (int i = 0; i < 9; ++i) tree.insert(i, movement(i % 3, 400 + i));
    std::vector<Node> nodes = tree.nodes();
    ASSERT_GT(nodes.size(), 1u);
    nodes[1].parent = 5;
    EXPECT_THROW(PrimitiveTree::restore(settings(), 3, nodes), Error);
}

TEST(PrimitiveTree, EverySettingHasARangeAndTheMessageNamesSettingValueAndRange) {
    TreeSettings s = settings();
    s.tightness = 1.0;
    try {
        PrimitiveTree{s};
        FAIL();
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "tightness = 1 is out of range (0, 1)");
    }
    s = settings();
    s.max_nodes = 2000000000;
    EXPECT_THROW(PrimitiveTree{s}, Error);
    s = settings();
    s.variance_floor = std::numeric_limits<double>::infinity();
    EXPECT_THROW(PrimitiveTree{s}, Error);
    for (const std::string& name : setting_names<TreeSettings>())
        EXPECT_NO_THROW(range_named(setting_ranges<TreeSettings>(), name)) << name;
}

namespace {

// The mirror image of movement(): values 0 and 1 exchanged (the two sides), value 2 negated.
const std::vector<int> kMirrorOf = {1, 0, 2};
const std::vector<double> kMirrorSign = {1.0, 1.0, -1.0};

RowMatrix mirror_image(const RowMatrix& x) {
    RowMatrix out(x.rows(), x.cols());
    for (Index i = 0; i < x.cols(); ++i) out.col(kMirrorOf[i]) = kMirrorSign[i] * x.col(i);
    return out;
}

}  // namespace

// Raising one side is known once the other side's raise is: with the mirror map, the mirror images of a learned
// movement are recognized as its group, which learns them as it knows them (as the image: the raise in value 0);
// compared as they are only (mirror 0), the same segments are not.
TEST(PrimitiveTree, AMovementsMirrorImageIsRecognizedAsItsGroupWhenTheTreeKnowsTheMirror) {
    struct Run {
        std::unique_ptr<PrimitiveTree> tree;
        int raise_group = -1;  // the leaf formed from the raises
        std::vector<Placement> mirrored;
    };
    auto run = [](int mirror) {
        TreeSettings s = settings();
        s.mirror = mirror;
        s.mirror_of = kMirrorOf;
        s.mirror_sign = kMirrorSign;
        Run r{std::make_unique<PrimitiveTree>(s)};
        for (int i = 0; i < 12; ++i) r.tree->insert(i, movement(i % 3, 300 + i));
        for (const Node& n : r.tree->nodes())
            if (n.id != 0 && n.children.empty() && n.members.front()->segment % 3 == 0) r.raise_group = n.id;
        for (int i = 0; i < 4; ++i) r.mirrored.push_back(r.tree->insert(20 + i, mirror_image(movement(0, 400 + i))));
        return r;
    };
    const Run without = run(0);
    ASSERT_GE(without.raise_group, 1);
    for (const auto& p : without.mirrored)
        EXPECT_FALSE(p.recognized && p.node == without.raise_group) << "segment " << p.segment;
    const Run with = run(1);
    ASSERT_GE(with.raise_group, 1);
    for (const auto& p : with.mirrored) {
        EXPECT_TRUE(p.recognized) << "segment " << p.segment;
        int n = p.node;
        while (n != 0 && n != with.raise_group) n = with.tree->node(n).parent;
        EXPECT_EQ(n, with.raise_group) << "segment " << p.segment << " placed in " << p.node;
    }
    const PrimitiveTree* tree = with.tree.get();
    const int group = with.raise_group;
    // The group learned the images: its newest member raises value 0, as the movement it was formed from does.
    const auto& newest = *tree->node(group).members.back();
    EXPECT_EQ(newest.segment, 23);
    EXPECT_GT(newest.data.col(0).maxCoeff(), 0.7);
    EXPECT_LT(newest.data.col(1).maxCoeff(), 0.4);
}

TEST(PrimitiveTree, AMirrorMapThatIsNotOneValueForEachIsRefused) {
    TreeSettings s = settings();
    s.mirror_of = {0, 0, 2};
    s.mirror_sign = {1.0, 1.0, 1.0};
    EXPECT_THROW(PrimitiveTree{s}, Error);
    s.mirror_of = {1, 0, 2};
    s.mirror_sign = {1.0, 1.0};
    EXPECT_THROW(PrimitiveTree{s}, Error);
    s.mirror_sign = {1.0, 0.5, 1.0};
    EXPECT_THROW(PrimitiveTree{s}, Error);
    s.mirror_sign = {1.0, 1.0, -1.0};
    s.mirror = 1;
    PrimitiveTree tree(s);
    RowMatrix wide = RowMatrix::Zero(20, 4);
    EXPECT_THROW(tree.insert(0, wide), Error);  // a map of 3 values for segments of 4
}
