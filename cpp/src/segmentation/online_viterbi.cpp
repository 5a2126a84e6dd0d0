#include "primctl/segmentation/online_viterbi.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "primctl/common/error.hpp"

namespace primctl::segmentation {

namespace {
constexpr double kInfinity = std::numeric_limits<double>::infinity();
}

OnlineViterbi::OnlineViterbi(const OnlineViterbiSettings& settings) : settings_(settings) {
    require(settings.kept_windows >= 1, "kept_windows must be >= 1, got ", settings.kept_windows);
    require(std::isfinite(settings.switch_cost) && settings.switch_cost >= 0,
            "switch_cost must be a finite number >= 0, got ", settings.switch_cost);
    require(settings.max_decision_lag >= 1, "max_decision_lag must be >= 1, got ", settings.max_decision_lag);
    cost_.assign(settings.kept_windows, kInfinity);
    head_.assign(settings.kept_windows, -1);
    // Live nodes: at most one head per state plus the branch points and chains between them; pruning keeps
    // the tree within this pool (see force_decisions).
    const int pool = 8 * (settings.kept_windows + 1) + 16;
    nodes_.resize(pool);
    free_.reserve(pool);
    for (int i = pool - 1; i >= 0; --i) free_.push_back(i);
}

int OnlineViterbi::allocate(Index state, Index entry, int parent) {
    const int slot = free_.back();
    free_.pop_back();
    Node& node = nodes_[slot];
    node = Node{};
    node.state = state;
    node.entry = entry;
    node.parent = parent;
    node.head = true;
    if (parent >= 0) {
        Node& p = nodes_[parent];
        node.next_sibling = p.first_child;
        if (p.first_child >= 0) nodes_[p.first_child].previous_sibling = slot;
        p.first_child = slot;
        ++p.children;
    }
    ++live_nodes_;
    return slot;
}

void OnlineViterbi::release_if_unused(int node) {
    while (node >= 0 && !nodes_[node].head && nodes_[node].children == 0) {
        Node& n = nodes_[node];
        const int parent = n.parent;
        if (parent >= 0) {
            Node& p = nodes_[parent];
            if (n.previous_sibling >= 0) nodes_[n.previous_sibling].next_sibling = n.next_sibling;
            else p.first_child = n.next_sibling;
            if (n.next_sibling >= 0) nodes_[n.next_sibling].previous_sibling = n.previous_sibling;
            --p.children;
        }
        if (node == root_) root_ = -1;
        n.state = -1;
        free_.push_back(node);
        --live_nodes_;
        node = parent;
    }
}

void OnlineViterbi::release_head(int slot) {
    const int node = head_[slot];
    head_[slot] = -1;
    cost_[slot] = kInfinity;
    if (node < 0) return;
    nodes_[node].head = false;
    release_if_unused(node);
}

int OnlineViterbi::best_slot() const {
    // Newest state first, strict comparison: on equal cost the most recent window wins.
    const int N = settings_.kept_windows;
    const Index count = std::min<Index>(N, time_);
    int best = -1;
    double best_cost = kInfinity;
    for (Index L = 0; L < count; ++L) {
        const int slot = static_cast<int>((time_ - 1 - L) % N);
        if (cost_[slot] < best_cost) {
            best_cost = cost_[slot];
            best = slot;
        }
    }
    return best;
}

double OnlineViterbi::best_cost() const {
    const int best = best_slot();
    return best < 0 ? 0.0 : cost_[best] + offset_;
}

void OnlineViterbi::step(const double* distances, int count, std::vector<Index>& decided) {
    const int N = settings_.kept_windows;
    const Index t = time_;
    const Index expected = std::min<Index>(N, t + 1);
    require(count == expected, "OnlineViterbi::step at window ", t, " needs ", expected, " distances, got ", count);

    if (t == 0) {
        cost_[0] = distances[0];
        head_[0] = allocate(0, 0, -1);
        root_ = head_[0];
        time_ = 1;
        return;
    }
    // Pruning needs room for this step's new nodes.
    if (static_cast<int>(free_.size()) < N + 2) force_decisions();

    const int best = best_slot();
    const double best_previous = cost_[best];
    const int best_node = head_[best];
    const double switch_from_best = best_previous + settings_.switch_cost;
    // Keep costs bounded over endless streams: every path is measured relative to the previous best.
    offset_ += best_previous;

    // The state leaving the kept set (t-N) could still be the best predecessor, so it is released only after
    // the new nodes hang below it; the new state t reuses its slot. A path sitting in it carries on in the
    // next oldest state, t-N+1, without paying C: a prototype expiring is no change of motion, so that is no
    // boundary either.
    const int leaving = t >= N ? head_[t % N] : -1;
    const double leaving_cost = leaving >= 0 ? cost_[t % N] : kInfinity;
    const Index heir = t - N + 1;

    auto enter = [&](int slot, Index state, double distance) {
        const int previous_head = head_[slot];
        const double carry_on = state == heir ? leaving_cost : kInfinity;
        if (carry_on <= switch_from_best) {
            head_[slot] = allocate(state, t, leaving);
            nodes_[head_[slot]].continuation = true;
            cost_[slot] = carry_on - best_previous + distance;
        } else {
            head_[slot] = allocate(state, t, best_node);
            cost_[slot] = settings_.switch_cost + distance;
        }
        if (previous_head >= 0) {
            nodes_[previous_head].head = false;
            release_if_unused(previous_head);
        }
    };
    for (Index L = 1; L < count; ++L) {
        const int slot = static_cast<int>((t - L) % N);
        const double stay = cost_[slot];
        const double carry_on = t - L == heir ? leaving_cost : kInfinity;
        if (stay <= switch_from_best && stay <= carry_on) {
            cost_[slot] = stay - best_previous + distances[L];
        } else {
            enter(slot, t - L, distances[L]);
        }
    }
    const int new_slot = static_cast<int>(t % N);
    head_[new_slot] = -1;  // the leaving state's node stays alive through `leaving` until released below
    enter(new_slot, t, distances[0]);
    if (leaving >= 0) {
        nodes_[leaving].head = false;
        release_if_unused(leaving);
    }
    time_ = t + 1;

    advance_root(decided);
    prune_stale_branches(decided);
}

void OnlineViterbi::prune_stale_branches(std::vector<Index>& decided) {
    const Index limit = time_ - 1 - settings_.max_decision_lag;
    const int keep = root_child_on_path(head_[best_slot()]);
    if (keep >= 0) {
        // The best path left the root at keep's entry; if that is older than the lag, it becomes final.
        const bool open = nodes_[root_].head || nodes_[root_].children > 1;
        if (!open || nodes_[keep].entry >= limit) return;
        ++forced_decisions_;
        for (int slot = 0; slot < settings_.kept_windows; ++slot) {
            if (head_[slot] >= 0 && root_child_on_path(head_[slot]) != keep) release_head(slot);
        }
        advance_root(decided);
        return;
    }
    // The best path still sits in the root: alternatives that left it long ago without winning are dropped.
    bool pruned = false;
    for (int c = nodes_[root_].first_child; c >= 0;) {
        const int next = nodes_[c].next_sibling;
        if (nodes_[c].entry < limit) {
            pruned = true;
            for (int slot = 0; slot < settings_.kept_windows; ++slot) {
                if (head_[slot] >= 0 && root_child_on_path(head_[slot]) == c) release_head(slot);
            }
        }
        c = next;
    }
    if (pruned) ++forced_decisions_;
}

int OnlineViterbi::root_child_on_path(int node) const {
    // The child of the root that `node` descends from; -1 when `node` is the root itself.
    if (node < 0 || node == root_) return -1;
    while (nodes_[node].parent != root_) node = nodes_[node].parent;
    return node;
}

void OnlineViterbi::force_decisions() {
    ++forced_decisions_;
    // Pool nearly exhausted: keep only the best path.
    const int best = best_slot();
    const int keep = head_[best];
    for (int slot = 0; slot < settings_.kept_windows; ++slot) {
        if (slot != best && head_[slot] >= 0 && head_[slot] != keep) release_head(slot);
    }
}

void OnlineViterbi::advance_root(std::vector<Index>& decided) {
    while (root_ >= 0 && !nodes_[root_].head && nodes_[root_].children == 1) {
        const int child = nodes_[root_].first_child;
        if (!nodes_[child].continuation) decided.push_back(nodes_[child].entry);
        const int old_root = root_;
        // Detach the old root: the child becomes the oldest undecided node.
        nodes_[child].parent = -1;
        nodes_[child].previous_sibling = -1;
        nodes_[child].next_sibling = -1;
        Node& r = nodes_[old_root];
        r.children = 0;
        r.first_child = -1;
        root_ = child;
        r.state = -1;
        free_.push_back(old_root);
        --live_nodes_;
    }
}

Index OnlineViterbi::decided_until() const {
    if (root_ < 0) return time_;
    // The root's entry is final; anything after its earliest child may still change.
    Index earliest = time_;
    for (int c = nodes_[root_].first_child; c >= 0; c = nodes_[c].next_sibling)
        earliest = std::min(earliest, nodes_[c].entry);
    return earliest;
}

void OnlineViterbi::finish(std::vector<Index>& decided) {
    if (time_ == 0) return;
    const int best = best_slot();
    // Collect the best path's chain below the root, oldest switch first.
    std::vector<Index> chain;
    for (int node = head_[best]; node >= 0 && node != root_; node = nodes_[node].parent)
        if (!nodes_[node].continuation) chain.push_back(nodes_[node].entry);
    decided.insert(decided.end(), chain.rbegin(), chain.rend());
}

}  // namespace primctl::segmentation
