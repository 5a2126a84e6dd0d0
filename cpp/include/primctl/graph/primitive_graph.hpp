#pragma once
// The primitive graph: which primitive follows which. A node per primitive (added when its group forms), an
// edge i -> j counted each time primitive j is observed right after primitive i; transition probabilities are
// the normalised counts of each node's outgoing edges.
#include <cstdint>
#include <map>
#include <vector>

#include "primctl/common/types.hpp"

namespace primctl::graph {

struct Edge {
    int from = 0;
    int to = 0;
    Index count = 0;
};

struct Successor {
    int node = 0;
    double probability = 0;
};

class PrimitiveGraph {
public:
    void add_node(int node);
    bool has_node(int node) const { return nodes_.count(node) > 0; }
    // Counts one observation of `to` right after `from`; returns the new count (1: a new transition).
    Index observe(int from, int to);

    std::vector<int> nodes() const;
    std::vector<Edge> edges() const;           // ordered by (from, to)
    Index count(int from, int to) const;
    double probability(int from, int to) const;

    // The primitives most likely to follow `from`, at most `count`, most likely first (equal ones by node
    // number): the prediction of what comes next. P(j | from) = (count(from, j) + prior x q(j)) /
    // (count(from) + prior): what followed `from`, backed off, while it has been followed only a few times, to
    // q, the share of `base` (node -> weight: how often each primitive was placed, say) or, without one, of
    // the transitions that went to each node (prior: in transitions). Empty when there is nothing to go by.
    std::vector<Successor> most_likely_next(int from, int count, double prior = 1.0,
                                            const std::map<int, double>& base = {}) const;
    // The most likely path from `from` to `to` (product of transition probabilities), both included; empty when
    // `to` cannot be reached. from == to gives the single node.
    std::vector<int> most_likely_path(int from, int to) const;
    // A random walk of up to `steps` transitions from `start` (stops early at a node without outgoing edges).
    std::vector<int> sample_walk(int start, int steps, std::uint64_t seed) const;

    // Restoring: nodes and edge counts as saved.
    static PrimitiveGraph restore(const std::vector<int>& nodes, const std::vector<Edge>& edges);

private:
    std::map<int, std::map<int, Index>> out_;  // from -> to -> count
    std::map<int, Index> out_total_;
    std::map<int, Index> in_total_;  // transitions into each node
    std::map<int, bool> nodes_;
};

}  // namespace primctl::graph
