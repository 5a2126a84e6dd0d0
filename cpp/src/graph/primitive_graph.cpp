#include "primctl/graph/primitive_graph.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>
#include <random>

#include "primctl/common/error.hpp"

namespace primctl::graph {

void PrimitiveGraph::add_node(int node) { nodes_[node] = true; }

Index PrimitiveGraph::observe(int from, int to) {
    require(has_node(from) && has_node(to), "transition ", from, " -> ", to, " between unknown primitives");
    ++out_total_[from];
    ++in_total_[to];
    return ++out_[from][to];
}

std::vector<int> PrimitiveGraph::nodes() const {
    std::vector<int> out;
    for (const auto& [n, _] : nodes_) out.push_back(n);
    return out;
}

std::vector<Edge> PrimitiveGraph::edges() const {
    std::vector<Edge> out;
    for (const auto& [from, targets] : out_)
        for (const auto& [to, count] : targets) out.push_back({from, to, count});
    return out;
}

Index PrimitiveGraph::count(int from, int to) const {
    const auto f = out_.find(from);
    if (f == out_.end()) return 0;
    const auto t = f->second.find(to);
    return t == f->second.end() ? 0 : t->second;
}

double PrimitiveGraph::probability(int from, int to) const {
    const auto total = out_total_.find(from);
    if (total == out_total_.end() || total->second == 0) return 0.0;
    return double(count(from, to)) / double(total->second);
}

std::vector<Successor> PrimitiveGraph::most_likely_next(int from, int count, double prior,
                                                        const std::map<int, double>& base) const {
    require(count >= 0, "count must be >= 0, got ", count);
    require(prior >= 0 && std::isfinite(prior), "prior must be a finite number >= 0, got ", prior);
    // q: the base given, else the share of the transitions that went to each node.
    std::map<int, double> shares;
    for (const auto& [node, weight] : base.empty() ? std::map<int, double>() : base)
        if (has_node(node) && weight > 0 && std::isfinite(weight)) shares[node] = weight;
    if (shares.empty())
        for (const auto& [node, n] : in_total_) shares[node] = double(n);
    double all = 0.0;
    for (const auto& [_, weight] : shares) all += weight;
    const auto total = out_total_.find(from);
    const double from_count = total == out_total_.end() ? 0.0 : double(total->second);
    std::vector<Successor> out;
    if (from_count + prior * (all > 0) == 0.0) return out;
    const auto targets = out_.find(from);
    if (targets != out_.end())
        for (const auto& [to, _] : targets->second) shares.emplace(to, 0.0);
    for (const auto& [to, weight] : shares)  // by node number
        out.push_back({to, (double(this->count(from, to)) + (all > 0 ? prior * weight / all : 0.0)) /
                               (from_count + (all > 0 ? prior : 0.0))});
    // Stable: equally likely ones stay in node order.
    std::stable_sort(out.begin(), out.end(),
                     [](const Successor& a, const Successor& b) { return a.probability > b.probability; });
    if (static_cast<int>(out.size()) > count) out.resize(static_cast<size_t>(count));
    return out;
}

std::vector<int> PrimitiveGraph::most_likely_path(int from, int to) const {
    require(has_node(from), "unknown primitive ", from);
    require(has_node(to), "unknown primitive ", to);
    // Dijkstra on -log p: the most likely path is the shortest.
    std::map<int, double> cost;
    std::map<int, int> previous;
    using Item = std::pair<double, int>;
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
    cost[from] = 0.0;
    queue.push({0.0, from});
    while (!queue.empty()) {
        const auto [c, n] = queue.top();
        queue.pop();
        if (c > cost[n]) continue;
        if (n == to) break;
        const auto it = out_.find(n);
        if (it == out_.end()) continue;
        for (const auto& [next, count] : it->second) {
            const double step = -std::log(double(count) / double(out_total_.at(n)));
            const auto known = cost.find(next);
            if (known == cost.end() || c + step < known->second) {
                cost[next] = c + step;
                previous[next] = n;
                queue.push({c + step, next});
            }
        }
    }
    if (!cost.count(to)) return {};
    std::vector<int> path{to};
    while (path.back() != from) path.push_back(previous.at(path.back()));
    return {path.rbegin(), path.rend()};
}

std::vector<int> PrimitiveGraph::sample_walk(int start, int steps, std::uint64_t seed) const {
    require(has_node(start), "unknown primitive ", start);
    require(steps >= 0, "steps must be >= 0, got ", steps);
    std::mt19937_64 rng(seed);
    std::vector<int> walk{start};
    for (int s = 0; s < steps; ++s) {
        const auto it = out_.find(walk.back());
        if (it == out_.end() || it->second.empty()) break;
        std::uniform_int_distribution<Index> pick(0, out_total_.at(walk.back()) - 1);
        Index r = pick(rng);
        for (const auto& [next, count] : it->second) {
            if (r < count) { walk.push_back(next); break; }
            r -= count;
        }
    }
    return walk;
}

PrimitiveGraph PrimitiveGraph::restore(const std::vector<int>& nodes, const std::vector<Edge>& edges) {
    PrimitiveGraph g;
    for (int n : nodes) g.add_node(n);
    for (const Edge& e : edges) {
        require(g.has_node(e.from) && g.has_node(e.to), "saved edge ", e.from, " -> ", e.to, " names an unknown node");
        require(e.count >= 1, "saved edge ", e.from, " -> ", e.to, " has count ", e.count);
        g.out_[e.from][e.to] = e.count;
        g.out_total_[e.from] += e.count;
        g.in_total_[e.to] += e.count;
    }
    return g;
}

}  // namespace primctl::graph
