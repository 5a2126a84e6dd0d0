#pragma once
// The learned state as bytes, for the engine process to hand to the controller (which persists it) and to be
// started from: the primitive tree's nodes (models, reach, pools, members, distance history), the exemplars
// they refer to, the graph's edges, and where the learner stands (last primitive, next segment number).
//
// A snapshot may be partial: `delta` keeps, between calls, which node revisions and exemplars were already
// written, so each call writes only what changed; applying the deltas in order gives the full state. Caches
// (pairwise distances, member fits) are not written: restoring recomputes them exactly.
//
// Layout (little-endian, the machine's doubles): magic "PRIMSNAP", int64 version, then records.
#include <cstdint>
#include <map>
#include <set>
#include <vector>

#include "primctl/clustering/primitive_tree.hpp"
#include "primctl/graph/primitive_graph.hpp"

namespace primctl::engine {

struct SnapshotDelta {
    std::map<int, Index> written_revisions;  // node -> revision last written
    std::set<Index> written_exemplars;       // segment numbers
};

struct State {
    int dimension = -1;
    int last_primitive = -1;
    Index next_segment = 0;
    std::vector<clustering::Node> nodes;     // changed (or all) nodes, pools/members filled
    std::vector<graph::Edge> edges;          // all edges
};

// Writes the nodes that changed since `delta` (all when delta is empty) and the exemplars not yet written.
std::vector<std::uint8_t> write_snapshot(const clustering::PrimitiveTree& tree, const graph::PrimitiveGraph& graph,
                                         int last_primitive, Index next_segment, SnapshotDelta& delta);

// Reads one snapshot. Exemplars are looked up in (and added to) `exemplars`, so the deltas of a stream share
// them as the live tree does. Throws primctl::Error on damaged input.
State read_snapshot(const std::uint8_t* data, size_t size, std::map<Index, clustering::ExemplarPtr>& exemplars);

// Follows the engine's stream of snapshots: exemplars are shared between them and forgotten once no node holds
// them any more (the tree never takes an exemplar back), so following an hour's stream stays bounded.
class SnapshotFollower {
public:
    State read(const std::uint8_t* data, size_t size);
    size_t exemplars_held() const { return exemplars_.size(); }

private:
    std::map<Index, clustering::ExemplarPtr> exemplars_;
    std::map<int, std::vector<Index>> held_;  // node -> the exemplars its pool and members hold
};

}  // namespace primctl::engine
