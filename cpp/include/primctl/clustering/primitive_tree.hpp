#pragma once
// Incremental hierarchical clustering of motion segments into a tree of HMM-encoded primitives
// (Kulic, Takano & Nakamura, "Incremental learning, clustering and hierarchy formation of whole body motion
// patterns using adaptive hidden Markov chains", IJRR 2008).
//
// Every segment is encoded as a left-to-right HMM. A new segment descends the tree from the root: at each node
// it moves to the closest child whose distance is within accept_factor x that child's reach (the cutoff the group
// was formed with, or the cutoff a group would be formed with below its parent now if larger, so that a group
// formed early, from the few distances seen then, takes the scale seen since; with member_reach, also the
// largest distance between two of its members, Kulic's intra-node distance, which grows with every member
// admitted far from another and so lets a group's acceptance drift), and stops where no child accepts it; it is
// then placed there. A segment is also recognized by its neighbours: when
// the kept segment nearest to it is within nearest_factor x the cutoff a new group at the root is formed with,
// and it and the second nearest are members of one group, the deepest such group takes the segment whatever its
// group model's distance (a group model averages its members; a variant close to two of them is still theirs).
// Placement in a non-root node is recognition of that primitive (the node's group model is retrained with it).
// After each insertion the node's pool of unassigned exemplars is clustered agglomeratively (complete linkage);
// a sub-cluster with at least min_group_size members whose diameter is below tightness x the median distance
// between exemplars that have been in the pool (the node's distance history) becomes a child group, with a group
// HMM trained on its members' raw sequences. Leaf groups are the motion primitives.
//
// A motion of one side is its mirror image's (a left knee raised is a right knee raised, seen in a mirror): with
// mirror set and a mirror map of the segment's values (mirror_of, mirror_sign), a segment is compared to the
// groups and to its neighbours as it is and as its mirror image, the closer one counting, and a primitive that
// recognizes its mirror image learns the image. Pools take segments as they are.
//
// Distances are the symmetric per-frame log-likelihood distance of hmm::distance, a model's data being its
// segment (for a segment) or its member segments (for a group). Cost and memory are bounded: pools and member
// lists are capped at max_exemplars per node (oldest dropped first), the whole tree keeps at most
// max_kept_exemplars distinct segments (taken from the best-populated groups, oldest first, never below
// min_group_size members), and no group is formed once the tree has max_nodes nodes (segments are still placed).
#include <cstdint>
#include <map>
#include <memory>
#include <unordered_map>
#include <vector>

#include "primctl/common/settings_table.hpp"
#include "primctl/common/types.hpp"
#include "primctl/hmm/gaussian_hmm.hpp"

namespace primctl::clustering {

struct TreeSettings {  // each field's meaning and range: its table below
    int segment_states = 8;
    int group_states = 8;
    int min_frames_per_state = 4;
    int min_segment_frames = 12;
    int max_iterations = 20;
    int retrain_iterations = 5;
    double variance_floor = 0.01;
    double accept_factor = 0.5;
    double nearest_factor = 0.5;
    double tightness = 0.5;
    double redundancy = 0.1;
    int min_group_size = 2;
    int max_exemplars = 20;
    int distance_history = 400;
    int max_kept_exemplars = 1000;
    int max_nodes = 500;
    int mirror = 1;
    int member_reach = 0;
    // The body's mirror image, per segment value: the value mirror_of[i] of the mirrored frame is mirror_sign[i]
    // x value i (left and right exchanged). Empty: segments are compared as they are only.
    std::vector<int> mirror_of;
    std::vector<double> mirror_sign;
};

PRIMCTL_SETTINGS_TABLE(TreeSettings, "tree",
    PRIMCTL_SETTING(segment_states, {1, 100},
                    "HMM states per segment (fewer for short segments: one per min_frames_per_state)"),
    PRIMCTL_SETTING(group_states, {1, 100}, "HMM states per group model"),
    PRIMCTL_SETTING(min_frames_per_state, {1, 10000}, "segment frames per HMM state, at least"),
    PRIMCTL_SETTING(min_segment_frames, {2, 1000000}, "shorter segments are not learned from"),
    PRIMCTL_SETTING(max_iterations, {0, 10000}, "Baum-Welch iterations for new models (segments and new groups)"),
    PRIMCTL_SETTING(retrain_iterations, {0, 10000},
                    "for a group model retrained after a placement, from its previous model"),
    PRIMCTL_SETTING(variance_floor, {1e-12, 1e6},
                    "of every state's variance, data units squared (a subnormal one leaves a segment no finite "
                    "likelihood)"),
    PRIMCTL_SETTING(accept_factor, {0, 100, true},
                    "a group accepts a segment within accept_factor x its reach (its formation cutoff, or its "
                    "parent's group cutoff now if larger)"),
    PRIMCTL_SETTING(nearest_factor, {0, 100},
                    "a group whose members are a segment's two nearest segments recognizes it when the nearest is "
                    "within nearest_factor x the root's group cutoff (0: only group models recognize)"),
    PRIMCTL_SETTING(tightness, {0, 1, true, true},
                    "a new group's diameter must be below tightness x the pool's median distance"),
    PRIMCTL_SETTING(redundancy, {0, 1},
                    "a recognized segment closer than redundancy x the members' median distance to one of them is "
                    "absorbed: it trains the model but forms no child group"),
    PRIMCTL_SETTING(min_group_size, {2, 10000}, "members a new group has at least"),
    // Pairwise distances grow as its square.
    PRIMCTL_SETTING(max_exemplars, {2, 10000}, "pool and member list of a node"),
    PRIMCTL_SETTING(distance_history, {1, 1000000}, "distances a node remembers for its median"),
    PRIMCTL_SETTING(max_kept_exemplars, {2, 1000000}, "distinct segments kept by the whole tree (pools and members)"),
    PRIMCTL_SETTING(max_nodes, {1, 100000}, "nodes, root included: no group forms beyond it"),
    PRIMCTL_SETTING(mirror, {0, 1},
                    "1: a segment is also compared as its mirror image (left and right exchanged, mirror_of), and a "
                    "primitive that knows the image recognizes it; 0: as it is only"),
    PRIMCTL_SETTING(member_reach, {0, 1},
                    "1: a group's reach also takes the largest distance between two of its members (it grows with "
                    "each member admitted far from another); 0: its cutoffs only"),
    PRIMCTL_SETTING(mirror_of, {0, 1000000},
                    "per segment value, the value it becomes in the body's mirror image (filled from the channels' "
                    "sides); empty: none"),
    PRIMCTL_SETTING(mirror_sign, {-1, 1}, "per segment value, its sign in the mirror image (1 or -1)"))
// Besides its range: a node's pool must be able to hold a group, and the tree what one node holds.
PRIMCTL_SETTINGS_RULES(TreeSettings,
    PRIMCTL_AT_LEAST(max_exemplars, min_group_size),
    PRIMCTL_AT_LEAST(max_kept_exemplars, max_exemplars))

// (The tree refuses values outside the table's ranges.)

struct Exemplar {
    Index segment = -1;       // caller's segment number
    RowMatrix data;           // T x D
    hmm::GaussianHmm model;
    double own_log_likelihood = 0;  // log P(data | model) / T
};
using ExemplarPtr = std::shared_ptr<Exemplar>;  // shared by pools and member lists, never modified once made

struct Node {
    int id = 0;
    int parent = -1;                // -1 for the root
    int depth = 0;
    std::vector<int> children;
    bool has_model = false;         // false only for the root
    hmm::GaussianHmm model;
    double radius = 0;              // intra-node distance: the largest distance between two members
    double formation_cutoff = 0;    // the tightness cutoff the group was formed with: it accepts at least as far
    Index placements = 0;           // segments ever placed here
    Index revision = 0;             // grows with every change (persistence writes changed nodes only)
    std::vector<ExemplarPtr> pool;      // placed here and not moved to a child: what clustering looks at
    std::vector<ExemplarPtr> members;   // what the group model is trained on (this node and those formed from it)
    Matrix pool_distances;              // symmetric distances between pool exemplars
    Matrix member_distances;            // symmetric distances between members
    // The last distances measured between exemplars arriving in the pool and those already there, including
    // exemplars since moved to children: the contrast a new group's tightness is judged against, which a pool
    // left with one kind of movement would otherwise lose.
    std::vector<double> distance_history;
    std::vector<double> member_fit;     // log P(member | group model) / T, per member
};

struct Placement {
    Index segment = -1;
    int node = 0;                   // deepest node the segment was placed in (0 = root)
    double distance = 0;            // to that node's group model (0 at the root)
    bool recognized = false;        // placed in an existing non-root node
    bool learned = false;           // false for segments too short to learn from
    std::vector<int> new_nodes;     // groups formed by this insertion (parent before child)
};

class PrimitiveTree {
public:
    explicit PrimitiveTree(const TreeSettings& settings);

    // Encodes the segment (T x D) and places it; segment is the caller's number for it.
    Placement insert(Index segment, const RowMatrix& data);

    const TreeSettings& settings() const { return settings_; }
    int dimension() const { return dimension_; }
    const std::vector<Node>& nodes() const { return nodes_; }
    const Node& node(int id) const;
    bool is_leaf(int id) const { return node(id).children.empty(); }
    // Distinct segments held by pools and member lists.
    Index kept_exemplars() const { return static_cast<Index>(kept_.size()); }

    // Restoring a saved tree: nodes with their models, pools and members (exemplars shared by pointer);
    // caches (pool distances, member fits) are recomputed exactly as insert() computes them.
    static PrimitiveTree restore(const TreeSettings& settings, int dimension, std::vector<Node> nodes);
    // Encodes a segment without placing it (also used by restore and by tests).
    ExemplarPtr encode(Index segment, const RowMatrix& data) const;
    // Distance between a segment and a group (node must have a model).
    double distance_to_group(const Exemplar& exemplar, const Node& group) const;
    double distance_between(const Exemplar& a, const Exemplar& b) const;
    // The segment's mirror image (settings' mirror_of, mirror_sign) with its model mirrored likewise.
    ExemplarPtr mirror_image(const Exemplar& exemplar) const;

private:
    hmm::TrainingSettings training(int states, int iterations) const;
    // tightness x the median of the parent's distance history: the diameter a new group below it stays under.
    double group_cutoff(const Node& parent) const;
    // How far a group accepts a segment: accept_factor x the larger of its formation cutoff and its parent's group
    // cutoff now (with member_reach, or its radius if larger).
    double reach(const Node& group) const;
    void retrain(Node& node);
    void add_to_pool(Node& node, const ExemplarPtr& exemplar);
    // The distance of a held exemplar to the segment being inserted (measured once per insertion).
    using DistanceCache = std::unordered_map<const Exemplar*, double>;
    double distance_to_new(const Exemplar& held, const ExemplarPtr& inserted, DistanceCache& cache);
    // The deepest group holding the two kept segments nearest to `exemplar` or to its mirror image (node 0: none,
    // or the nearest is not within nearest_factor x the root's group cutoff), the nearest, and whether the mirror
    // image was nearer to it.
    struct Neighbours {
        int node = 0;
        const Exemplar* nearest = nullptr;
        bool mirrored = false;
    };
    Neighbours recognized_by_neighbours(const ExemplarPtr& exemplar, const ExemplarPtr& mirror);
    // Where the segment is placed (0: the root; its mirror image when that is what was recognized) and its
    // distance to that node's group; fills the insertion's distance caches (to_new_, to_mirror_).
    struct Recognition {
        int node = 0;
        double distance = 0;
        bool mirrored = false;
    };
    Recognition recognize(const ExemplarPtr& exemplar, const ExemplarPtr& mirror);
    // The placed segment learned by the node it was placed in: a member of it and its ancestors (absorbed when
    // a near copy), else into its pool, and the groups that form there (placement.node: the deepest holding it).
    void learn_at(int at, const ExemplarPtr& placed, Placement& placement);
    static bool holds(const Node& node, const Exemplar* exemplar);  // among its members
    // Returns the new member's distances to the members before it.
    std::vector<double> add_member(Node& node, const ExemplarPtr& exemplar);
    int form_child(int parent);
    void recompute_caches(Node& node);
    static void grow(Matrix& distances, const std::vector<double>& to_new);
    void keep(const ExemplarPtr& exemplar);
    void enforce_budget();
    void remove_everywhere(const ExemplarPtr& exemplar);

    TreeSettings settings_;
    int dimension_ = -1;
    std::vector<Node> nodes_;
    std::vector<ExemplarPtr> kept_;  // every exemplar some node holds, oldest first
    DistanceCache to_new_;     // during insert(): distances to the new segment
    DistanceCache to_mirror_;  // ... and to its mirror image
};

}  // namespace primctl::clustering
