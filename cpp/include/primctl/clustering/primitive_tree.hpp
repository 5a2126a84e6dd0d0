#pragma once
// Incremental hierarchical clustering of motion segments into a tree of HMM-encoded primitives
// (Kulic, Takano & Nakamura, "Incremental learning, clustering and hierarchy formation of whole body motion
// patterns using adaptive hidden Markov chains", IJRR 2008).
//
// Every segment is encoded as a left-to-right HMM. A new segment descends the tree from the root: at each node
// it moves to the closest child whose distance is within accept_factor x that child's intra-node distance (the
// largest distance between two of its members, but no less than the cutoff the group was formed with, which a
// group of three similar members would otherwise undercut), and stops where no child accepts it; it is then
// placed there. Placement in a non-root node is recognition of that primitive
// (the node's group model is retrained with it). After each insertion the node's pool of unassigned
// exemplars is clustered agglomeratively (complete linkage); a sub-cluster with at least min_group_size members
// whose diameter is below tightness x the median distance between exemplars that have been in the pool (the
// node's distance history) becomes a child group, with a group HMM trained on its members' raw sequences. Leaf
// groups are the motion primitives.
//
// Distances are the symmetric per-frame log-likelihood distance of hmm::distance, a model's data being its
// segment (for a segment) or its member segments (for a group). Cost and memory are bounded: pools and member
// lists are capped at max_exemplars per node (oldest dropped first), the whole tree keeps at most
// max_kept_exemplars distinct segments (taken from the best-populated groups, oldest first, never below
// min_group_size members), and no group is formed once the tree has max_nodes nodes (segments are still placed).
#include <cstdint>
#include <map>
#include <memory>
#include <vector>

#include "primctl/common/setting_range.hpp"
#include "primctl/common/types.hpp"
#include "primctl/hmm/gaussian_hmm.hpp"

namespace primctl::clustering {

struct TreeSettings {
    int segment_states = 8;          // HMM states per segment (fewer for short segments: one per min_frames_per_state)
    int group_states = 8;            // HMM states per group model
    int min_frames_per_state = 4;
    int min_segment_frames = 12;     // shorter segments are not learned from
    int max_iterations = 20;         // Baum-Welch iterations for new models (segments and new groups)
    int retrain_iterations = 5;      // for a group model retrained after a placement, from its previous model
    double variance_floor = 0.01;    // of every state's variance, data units squared
    double accept_factor = 0.5;      // a child accepts a segment within accept_factor x its intra-node distance
    double tightness = 0.5;          // a new group's diameter must be below tightness x the pool's median distance
    int min_group_size = 3;
    int max_exemplars = 20;          // pool and member list of a node
    int distance_history = 400;      // distances a node remembers for its median
    int max_kept_exemplars = 1000;   // distinct segments kept by the whole tree (pools and member lists)
    int max_nodes = 500;             // nodes, root included: no group forms beyond it
};

// Field names of TreeSettings in declaration order (mirrored by the Python configuration).
const std::vector<std::string>& tree_setting_names();
// The allowed range of each numeric setting; the tree refuses others (and max_exemplars < min_group_size,
// max_kept_exemplars < max_exemplars).
const std::vector<SettingRange>& tree_setting_ranges();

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
    double formation_cutoff = 0;    // the tightness the group was formed with: it accepts at least as far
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

private:
    hmm::TrainingSettings training(int states, int iterations) const;
    void retrain(Node& node);
    void add_to_pool(Node& node, const ExemplarPtr& exemplar);
    void add_member(Node& node, const ExemplarPtr& exemplar);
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
};

}  // namespace primctl::clustering
