#pragma once
// Online Viterbi over a sliding set of window-states (Kohlmorgen & Lemm 2001, as modified by Kulic et al.).
//
// Every window t becomes a state whose prototype is its own density. At time t the states are the kept
// windows s = t-N+1 .. t. The path cost is the sum over time of d(p_s, p_t) for the state s occupied at t, plus
// C for every switch of state, C = 2 varsigma^2 log k (eq. 3 of the paper: staying is k times likelier than
// any particular switch, emissions proportional to exp(-d / (2 varsigma^2))). A state entered at time t starts
// from the best path at t-1 plus C; an old state stays or is re-entered the same way. When the state a path
// sits in leaves the kept set (it is N windows old), the path may carry on in the next oldest state at no cost:
// with a bounded state set a long motion would otherwise be cut every N windows. Such a hand-over is no
// boundary; the prototype of a long segment thus slides along N windows behind the present.
//
// Each state's best path is a chain of path nodes (state, entry time) shared with the paths it branched from,
// so the paths of all states form a tree. The switch into a node is final once every surviving path passes
// through it: the oldest undecided node (the root) then has a single child and no state still sits in it. If
// paths have not met after max_decision_lag windows, the branches that left the current best path that long ago
// are pruned (counted as forced decisions), so latency and memory stay bounded.
#include <cstdint>
#include <vector>

#include "primctl/common/types.hpp"

namespace primctl::segmentation {

struct OnlineViterbiSettings {
    int kept_windows = 1;        // N
    double switch_cost = 1.0;    // C, in the units of the distances fed to step()
    int max_decision_lag = 1000; // windows an undecided branch may survive beside the best path
};

class OnlineViterbi {
public:
    explicit OnlineViterbi(const OnlineViterbiSettings& settings);

    // Advances by one window. distances[L] = d(p_{t-L}, p_t) for L = 0 .. count-1, count = min(N, windows so far).
    // Appends to `decided` the entry times (window indices) of switches that became final, oldest first.
    void step(const double* distances, int count, std::vector<Index>& decided);
    // End of stream: appends the remaining switches of the best path.
    void finish(std::vector<Index>& decided);

    Index windows_seen() const { return time_; }
    // Every switch before this window index is decided.
    Index decided_until() const;
    Index forced_decisions() const { return forced_decisions_; }
    int live_nodes() const { return live_nodes_; }
    // Cost of the best path so far relative to the cost it had when the stream started (for tests).
    double best_cost() const;

private:
    struct Node {
        Index state = -1;
        Index entry = -1;
        int parent = -1;
        int first_child = -1;
        int next_sibling = -1;
        int previous_sibling = -1;
        int children = 0;
        bool head = false;
        bool continuation = false;  // entered because the previous state left the kept set: no boundary
    };

    int allocate(Index state, Index entry, int parent);
    void release_head(int slot);
    void release_if_unused(int node);
    void advance_root(std::vector<Index>& decided);
    void force_decisions();
    void prune_stale_branches(std::vector<Index>& decided);
    int best_slot() const;
    int root_child_on_path(int node) const;

    OnlineViterbiSettings settings_;
    Index time_ = 0;             // windows seen
    double offset_ = 0.0;        // accumulated renormalisation of costs
    std::vector<double> cost_;   // [s % N]
    std::vector<int> head_;      // [s % N] node of the state's best path, or -1
    std::vector<Node> nodes_;
    std::vector<int> free_;
    int root_ = -1;
    int live_nodes_ = 0;
    Index forced_decisions_ = 0;
};

}  // namespace primctl::segmentation
