#include "primctl/clustering/primitive_tree.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>
#include <unordered_set>

#include "primctl/common/error.hpp"
#include "primctl/common/statistics.hpp"

namespace primctl::clustering {

namespace {

std::vector<hmm::ConstSequence> data_of(const std::vector<ExemplarPtr>& exemplars) {
    std::vector<hmm::ConstSequence> out;
    out.reserve(exemplars.size());
    for (const auto& e : exemplars) out.emplace_back(e->data);
    return out;
}

double per_frame_log_likelihood(const hmm::GaussianHmm& model, const RowMatrix& data, hmm::Workspace& workspace) {
    return hmm::log_likelihood(model, data, workspace) / double(data.rows());
}

void erase_index(Matrix& m, Index i) {
    const Index n = m.rows();
    Matrix out(n - 1, n - 1);
    for (Index r = 0, rr = 0; r < n; ++r) {
        if (r == i) continue;
        for (Index c = 0, cc = 0; c < n; ++c) {
            if (c == i) continue;
            out(rr, cc++) = m(r, c);
        }
        ++rr;
    }
    m = std::move(out);
}

// The median of the distances above the diagonal of a symmetric matrix (0 without any).
double median_pairwise(const Matrix& distances) {
    std::vector<double> values;
    for (Index i = 0; i < distances.rows(); ++i)
        for (Index j = i + 1; j < distances.cols(); ++j) values.push_back(distances(i, j));
    return median(std::move(values));
}

}  // namespace

PrimitiveTree::PrimitiveTree(const TreeSettings& settings) : settings_(validate(settings)) {
    const auto& of = settings_.mirror_of;
    require(settings_.mirror_sign.size() == of.size(), "tree.mirror_of has ", of.size(), " entries, tree.mirror_sign ",
            settings_.mirror_sign.size());
    std::vector<int> sorted = of;
    std::sort(sorted.begin(), sorted.end());
    for (size_t i = 0; i < sorted.size(); ++i)
        require(sorted[i] == static_cast<int>(i), "tree.mirror_of must list each segment value once (0 to ",
                of.size() - 1, ")");
    for (double sign : settings_.mirror_sign)
        require(sign == 1.0 || sign == -1.0, "tree.mirror_sign entries are 1 or -1, got ", sign);
    Node root;
    root.id = 0;
    nodes_.push_back(std::move(root));
}

const Node& PrimitiveTree::node(int id) const {
    require(id >= 0 && id < static_cast<int>(nodes_.size()), "no node ", id, " (the tree has ", nodes_.size(), ")");
    return nodes_[id];
}

hmm::TrainingSettings PrimitiveTree::training(int states, int iterations) const {
    hmm::TrainingSettings t;
    t.states = states;
    t.topology = hmm::Topology::kLeftToRight;
    t.max_iterations = iterations;
    t.variance_floor = settings_.variance_floor;
    return t;
}

ExemplarPtr PrimitiveTree::encode(Index segment, const RowMatrix& data) const {
    const Index T = data.rows();
    const int states = static_cast<int>(
        std::clamp<Index>(T / settings_.min_frames_per_state, 1, settings_.segment_states));
    auto exemplar = std::make_shared<Exemplar>();
    exemplar->segment = segment;
    exemplar->data = data;
    exemplar->model = hmm::fit({exemplar->data}, training(states, settings_.max_iterations)).model;
    hmm::Workspace w;
    exemplar->own_log_likelihood = per_frame_log_likelihood(exemplar->model, exemplar->data, w);
    return exemplar;
}

double PrimitiveTree::distance_between(const Exemplar& a, const Exemplar& b) const {
    return hmm::distance(a.model, {a.data}, b.model, {b.data});
}

double PrimitiveTree::distance_to_group(const Exemplar& e, const Node& group) const {
    require(group.has_model, "node ", group.id, " has no group model");
    hmm::Workspace w;
    const double towards_group = e.own_log_likelihood - per_frame_log_likelihood(group.model, e.data, w);
    double towards_segment = 0.0;
    for (size_t m = 0; m < group.members.size(); ++m)
        towards_segment += group.member_fit[m] - per_frame_log_likelihood(e.model, group.members[m]->data, w);
    towards_segment /= double(std::max<size_t>(1, group.members.size()));
    return 0.5 * (towards_group + towards_segment);
}

double PrimitiveTree::group_cutoff(const Node& parent) const {
    return settings_.tightness * median(parent.distance_history);
}

double PrimitiveTree::reach(const Node& group) const {
    // The cutoff the group was formed with, or the one a group would be formed with below its parent now: a group
    // formed while the tree had seen little (few, close distances in its parent's history) is judged on the scale
    // of what has been seen since. Not the largest distance between two members (member_reach 0): a member is
    // admitted by its distance to the group model, and two single-segment models may be several times farther
    // apart than either is from the group's, so a member admitted near the edge raised the radius and with it the
    // reach, which admitted the next one farther out (a group taking whole runs of other motions). Admissions into
    // a group do not move its parent's history, so nothing the group admits widens what it accepts.
    const double cutoff = std::max(group.formation_cutoff, group_cutoff(nodes_[static_cast<size_t>(group.parent)]));
    return settings_.accept_factor * (settings_.member_reach ? std::max(group.radius, cutoff) : cutoff);
}

void PrimitiveTree::grow(Matrix& distances, const std::vector<double>& to_new) {
    const Index n = distances.rows();
    Matrix grown = Matrix::Zero(n + 1, n + 1);
    grown.topLeftCorner(n, n) = distances;
    for (Index i = 0; i < n; ++i) grown(i, n) = grown(n, i) = to_new[static_cast<size_t>(i)];
    distances = std::move(grown);
}

bool PrimitiveTree::holds(const Node& node, const Exemplar* exemplar) {
    return std::any_of(node.members.begin(), node.members.end(),
                       [exemplar](const ExemplarPtr& m) { return m.get() == exemplar; });
}

double PrimitiveTree::distance_to_new(const Exemplar& held, const ExemplarPtr& inserted, DistanceCache& cache) {
    const auto [it, fresh] = cache.try_emplace(&held, 0.0);
    if (fresh) it->second = distance_between(held, *inserted);
    return it->second;
}

PrimitiveTree::Neighbours PrimitiveTree::recognized_by_neighbours(const ExemplarPtr& exemplar,
                                                                   const ExemplarPtr& mirror) {
    const auto& history = nodes_[0].distance_history;
    if (settings_.nearest_factor <= 0 || history.empty() || kept_.size() < 2) return {};
    // The two kept segments nearest to the new one (or to its mirror image, whichever is nearer).
    const Exemplar* first = nullptr;
    const Exemplar* second = nullptr;
    bool first_mirrored = false;
    double d1 = std::numeric_limits<double>::infinity(), d2 = d1;
    for (const auto& e : kept_) {
        double d = distance_to_new(*e, exemplar, to_new_);
        bool mirrored = false;
        if (mirror) {
            const double m = distance_to_new(*e, mirror, to_mirror_);
            if (m < d) d = m, mirrored = true;
        }
        if (d < d1) {
            second = first, d2 = d1;
            first = e.get(), d1 = d, first_mirrored = mirrored;
        } else if (d < d2) {
            second = e.get(), d2 = d;
        }
    }
    if (!second || d1 > settings_.nearest_factor * group_cutoff(nodes_[0])) return {};
    int deepest = 0;  // the deepest group holding both
    for (size_t n = 1; n < nodes_.size(); ++n)
        if (nodes_[n].depth > nodes_[deepest].depth && holds(nodes_[n], first) && holds(nodes_[n], second))
            deepest = static_cast<int>(n);
    return {deepest, first, first_mirrored};
}

void PrimitiveTree::add_to_pool(Node& node, const ExemplarPtr& exemplar) {
    ++node.revision;
    std::vector<double> to_new;
    for (const auto& e : node.pool) to_new.push_back(distance_to_new(*e, exemplar, to_new_));
    grow(node.pool_distances, to_new);
    node.distance_history.insert(node.distance_history.end(), to_new.begin(), to_new.end());
    const auto excess = static_cast<long>(node.distance_history.size()) - settings_.distance_history;
    if (excess > 0) node.distance_history.erase(node.distance_history.begin(), node.distance_history.begin() + excess);
    node.pool.push_back(exemplar);
    if (static_cast<int>(node.pool.size()) > settings_.max_exemplars) {
        node.pool.erase(node.pool.begin());
        erase_index(node.pool_distances, 0);
    }
}

std::vector<double> PrimitiveTree::add_member(Node& node, const ExemplarPtr& exemplar) {
    ++node.revision;
    std::vector<double> to_new;
    for (const auto& e : node.members) to_new.push_back(distance_to_new(*e, exemplar, to_new_));
    grow(node.member_distances, to_new);
    node.members.push_back(exemplar);
    hmm::Workspace w;
    node.member_fit.push_back(node.has_model ? per_frame_log_likelihood(node.model, exemplar->data, w) : 0.0);
    if (static_cast<int>(node.members.size()) > settings_.max_exemplars) {
        node.members.erase(node.members.begin());
        node.member_fit.erase(node.member_fit.begin());
        erase_index(node.member_distances, 0);
    }
    node.radius = node.member_distances.size() ? node.member_distances.maxCoeff() : 0.0;
    return to_new;
}

void PrimitiveTree::recompute_caches(Node& node) {
    auto pairwise = [this](const std::vector<ExemplarPtr>& exemplars) {
        const Index n = static_cast<Index>(exemplars.size());
        Matrix d = Matrix::Zero(n, n);
        for (Index i = 0; i < n; ++i)
            for (Index j = i + 1; j < n; ++j) d(i, j) = d(j, i) = distance_between(*exemplars[i], *exemplars[j]);
        return d;
    };
    node.pool_distances = pairwise(node.pool);
    node.member_distances = pairwise(node.members);
    node.member_fit.clear();
    hmm::Workspace w;
    for (const auto& m : node.members)
        node.member_fit.push_back(node.has_model ? per_frame_log_likelihood(node.model, m->data, w) : 0.0);
}

void PrimitiveTree::retrain(Node& node) {
    const hmm::GaussianHmm* start = node.has_model ? &node.model : nullptr;
    const int iterations = start ? settings_.retrain_iterations : settings_.max_iterations;
    node.model = hmm::fit(data_of(node.members), training(settings_.group_states, iterations), start).model;
    node.has_model = true;
    // The model changed: only the members' fits need recomputing (their pairwise distances did not change).
    node.member_fit.clear();
    hmm::Workspace w;
    for (const auto& m : node.members) node.member_fit.push_back(per_frame_log_likelihood(node.model, m->data, w));
}

int PrimitiveTree::form_child(int parent_id) {
    if (static_cast<int>(nodes_.size()) >= settings_.max_nodes) return -1;
    const Node& parent = nodes_[parent_id];
    const int n = static_cast<int>(parent.pool.size());
    if (n < settings_.min_group_size) return -1;
    const double cutoff = group_cutoff(parent);
    // Complete linkage: merge the two clusters whose farthest members are closest, while that stays tight.
    std::vector<std::vector<int>> clusters;
    for (int i = 0; i < n; ++i) clusters.push_back({i});
    auto linkage = [&](const std::vector<int>& a, const std::vector<int>& b) {
        double worst = 0.0;
        for (int i : a)
            for (int j : b) worst = std::max(worst, parent.pool_distances(i, j));
        return worst;
    };
    while (clusters.size() > 1) {
        double best = std::numeric_limits<double>::infinity();
        size_t bi = 0, bj = 0;
        for (size_t i = 0; i < clusters.size(); ++i)
            for (size_t j = i + 1; j < clusters.size(); ++j) {
                const double d = linkage(clusters[i], clusters[j]);
                if (d < best) { best = d; bi = i; bj = j; }
            }
        if (best > cutoff) break;
        clusters[bi].insert(clusters[bi].end(), clusters[bj].begin(), clusters[bj].end());
        clusters.erase(clusters.begin() + static_cast<long>(bj));
    }
    int chosen = -1;
    for (size_t c = 0; c < clusters.size(); ++c) {
        if (static_cast<int>(clusters[c].size()) < settings_.min_group_size) continue;
        // Below a group, a child holding the whole pool would only repeat its parent.
        if (parent_id != 0 && static_cast<int>(clusters[c].size()) == n) continue;
        if (chosen < 0 || clusters[c].size() > clusters[chosen].size()) chosen = static_cast<int>(c);
    }
    if (chosen < 0) return -1;
    std::vector<int> picked = clusters[chosen];
    std::sort(picked.begin(), picked.end());  // keep arrival order

    Node child;
    child.id = static_cast<int>(nodes_.size());
    child.parent = parent_id;
    child.depth = parent.depth + 1;
    for (int i : picked) {
        child.pool.push_back(parent.pool[i]);
        child.members.push_back(parent.pool[i]);
    }
    const Index k = static_cast<Index>(picked.size());
    child.pool_distances = Matrix(k, k);
    for (Index a = 0; a < k; ++a)
        for (Index b = 0; b < k; ++b) child.pool_distances(a, b) = parent.pool_distances(picked[a], picked[b]);
    child.member_distances = child.pool_distances;
    for (Index a = 0; a < k; ++a)
        for (Index b = a + 1; b < k; ++b) child.distance_history.push_back(child.pool_distances(a, b));
    child.radius = child.member_distances.maxCoeff();
    child.formation_cutoff = cutoff;
    child.model = hmm::fit(data_of(child.members), training(settings_.group_states, settings_.max_iterations)).model;
    child.has_model = true;
    hmm::Workspace w;
    for (const auto& m : child.members) child.member_fit.push_back(per_frame_log_likelihood(child.model, m->data, w));

    Node& p = nodes_[parent_id];
    ++p.revision;
    for (auto it = picked.rbegin(); it != picked.rend(); ++it) {
        p.pool.erase(p.pool.begin() + *it);
        erase_index(p.pool_distances, *it);
    }
    p.children.push_back(child.id);
    nodes_.push_back(std::move(child));
    return nodes_.back().id;
}

PrimitiveTree::Recognition PrimitiveTree::recognize(const ExemplarPtr& exemplar, const ExemplarPtr& mirror) {
    // By neighbours first (the group whose members are the segment's two nearest segments, the nearest close
    // enough); else every group is a candidate, judged by its distance relative to what it accepts (its reach),
    // and the closest accepting group relative to its reach wins. Then the segment moves down into the closest
    // accepting child while one accepts (recognized by neighbours: the child holding the nearest, if it accepts):
    // the most specific primitive that knows it. With a mirror image, the segment or its mirror image is
    // compared, whichever is closer: a motion of the left side is its right side's.
    std::vector<double> distance(nodes_.size(), 0.0), ratio(nodes_.size(), std::numeric_limits<double>::infinity());
    std::vector<char> flipped(nodes_.size(), 0);
    for (size_t n = 1; n < nodes_.size(); ++n) {
        distance[n] = distance_to_group(*exemplar, nodes_[n]);
        if (mirror) {
            const double m = distance_to_group(*mirror, nodes_[n]);
            if (m < distance[n]) distance[n] = m, flipped[n] = 1;
        }
        const double reach = this->reach(nodes_[n]);
        if (reach > 0 && distance[n] <= reach) ratio[n] = distance[n] / reach;
    }
    to_new_.clear();
    to_mirror_.clear();
    auto [at, nearest, nearest_mirrored] = recognized_by_neighbours(exemplar, mirror);
    if (at == 0)  // the root's ratio is infinite: any accepting group wins over it
        for (size_t n = 1; n < nodes_.size(); ++n)
            if (ratio[n] < ratio[at]) at = static_cast<int>(n);
    while (at != 0) {  // recognized by neighbours, only towards the nearest one
        int next = -1;
        for (int c : nodes_[at].children)
            if (std::isfinite(ratio[c]) && (!nearest || holds(nodes_[c], nearest)) &&
                (next < 0 || distance[c] < distance[next]))
                next = c;
        if (next < 0) break;
        at = next;
    }
    return {at, distance[static_cast<size_t>(at)], at != 0 && (nearest ? nearest_mirrored : flipped[at] != 0)};
}

void PrimitiveTree::learn_at(int at, const ExemplarPtr& placed, Placement& placement) {
    Node& target = nodes_[at];
    ++target.placements;
    // A segment recognized as a near copy of one of the primitive's members (closer to it than redundancy x the
    // members' median distance) is absorbed: it trains the model as a member, but adds no evidence of a
    // variant, so it does not join the pool that new child groups are formed from. Repeating a known motion
    // thus refines its model without splitting it.
    bool absorbed = false;
    if (at != 0) {
        const double spread = median_pairwise(target.member_distances);
        const std::vector<double> to_members = add_member(target, placed);
        absorbed = !to_members.empty() &&
                   *std::min_element(to_members.begin(), to_members.end()) < settings_.redundancy * spread;
        retrain(target);
        for (int a = target.parent; a > 0; a = nodes_[a].parent) add_member(nodes_[a], placed);
    }
    if (absorbed) return;
    add_to_pool(nodes_[at], placed);
    // New groups from the pool; the segment's node is the deepest one it ends up in.
    for (int formed = form_child(at); formed >= 0; formed = form_child(at)) {
        placement.new_nodes.push_back(formed);
        const auto& pool = nodes_[formed].pool;
        if (std::find(pool.begin(), pool.end(), placed) != pool.end()) placement.node = formed;
    }
}

Placement PrimitiveTree::insert(Index segment, const RowMatrix& data) {
    require(data.allFinite(), "segment ", segment, " contains non-finite values");
    if (dimension_ < 0 && data.rows() > 0) dimension_ = static_cast<int>(data.cols());
    require(data.rows() == 0 || data.cols() == dimension_, "segment ", segment, " has ", data.cols(),
            " values per frame, the tree ", dimension_);
    Placement placement;
    placement.segment = segment;
    if (data.rows() < settings_.min_segment_frames) return placement;
    placement.learned = true;
    const ExemplarPtr exemplar = encode(segment, data);
    ExemplarPtr mirror;
    if (settings_.mirror && !settings_.mirror_of.empty()) {
        // (the constructor checked the map itself: one entry of each per value)
        require(static_cast<Index>(settings_.mirror_of.size()) == data.cols(), "tree.mirror_of has ",
                settings_.mirror_of.size(), " entries for segments of ", data.cols(), " values");
        mirror = mirror_image(*exemplar);
    }

    const Recognition recognized = recognize(exemplar, mirror);
    const int at = recognized.node;
    // The primitive learns the segment as it knows it: mirrored when its mirror image is what it recognized.
    const ExemplarPtr& placed = recognized.mirrored ? mirror : exemplar;
    if (recognized.mirrored) std::swap(to_new_, to_mirror_);
    keep(placed);
    placement.node = at;
    placement.distance = recognized.distance;
    placement.recognized = at != 0;
    learn_at(at, placed, placement);
    to_new_.clear();
    to_mirror_.clear();
    enforce_budget();
    return placement;
}

void PrimitiveTree::keep(const ExemplarPtr& exemplar) { kept_.push_back(exemplar); }

ExemplarPtr PrimitiveTree::mirror_image(const Exemplar& exemplar) const {
    // A diagonal Gaussian HMM of the mirrored values is the model with its columns moved and signed the same way:
    // the image and its model fit each other exactly as the segment and its own model do.
    auto image = std::make_shared<Exemplar>(exemplar);
    for (size_t i = 0; i < settings_.mirror_of.size(); ++i) {
        const auto from = static_cast<Index>(i), to = static_cast<Index>(settings_.mirror_of[i]);
        const double sign = settings_.mirror_sign[i];
        image->data.col(to) = sign * exemplar.data.col(from);
        image->model.means.col(to) = sign * exemplar.model.means.col(from);
        image->model.variances.col(to) = exemplar.model.variances.col(from);
    }
    return image;
}

void PrimitiveTree::remove_everywhere(const ExemplarPtr& exemplar) {
    for (Node& n : nodes_) {
        const auto in_pool = std::find(n.pool.begin(), n.pool.end(), exemplar);
        if (in_pool != n.pool.end()) {
            erase_index(n.pool_distances, in_pool - n.pool.begin());
            n.pool.erase(in_pool);
            ++n.revision;
        }
        const auto in_members = std::find(n.members.begin(), n.members.end(), exemplar);
        if (in_members != n.members.end()) {
            const auto i = in_members - n.members.begin();
            erase_index(n.member_distances, i);
            n.member_fit.erase(n.member_fit.begin() + i);
            n.members.erase(in_members);
            n.radius = n.member_distances.size() ? n.member_distances.maxCoeff() : 0.0;
            ++n.revision;
        }
    }
}

void PrimitiveTree::enforce_budget() {
    // Forget exemplars the per-node caps dropped from every list.
    std::unordered_set<const Exemplar*> held;
    for (const Node& n : nodes_)
        for (const auto* list : {&n.pool, &n.members})
            for (const auto& e : *list) held.insert(e.get());
    kept_.erase(std::remove_if(kept_.begin(), kept_.end(), [&](const ExemplarPtr& e) { return !held.count(e.get()); }),
                kept_.end());
    while (static_cast<int>(kept_.size()) > settings_.max_kept_exemplars) {
        // Take from the best-populated groups: the exemplar whose smallest member list is largest (the oldest
        // among equals), never one a group of min_group_size members needs.
        std::unordered_map<const Exemplar*, size_t> smallest_list;
        for (const Node& n : nodes_)
            for (const auto& e : n.members) {
                auto [it, fresh] = smallest_list.try_emplace(e.get(), n.members.size());
                if (!fresh) it->second = std::min(it->second, n.members.size());
            }
        auto chosen = kept_.end();
        size_t chosen_size = 0;
        for (auto it = kept_.begin(); it != kept_.end(); ++it) {
            const auto found = smallest_list.find(it->get());
            const size_t size = found == smallest_list.end() ? std::numeric_limits<size_t>::max() : found->second;
            if (size <= static_cast<size_t>(settings_.min_group_size)) continue;
            if (chosen == kept_.end() || size > chosen_size) {
                chosen = it;
                chosen_size = size;
            }
        }
        if (chosen == kept_.end()) return;  // every kept segment is needed by a smallest group
        remove_everywhere(*chosen);
        kept_.erase(chosen);
    }
}

PrimitiveTree PrimitiveTree::restore(const TreeSettings& settings, int dimension, std::vector<Node> nodes) {
    PrimitiveTree tree(settings);
    // Everything the tree later indexes by is checked here: a saved tree may come from a damaged file.
    require(!nodes.empty() && nodes[0].parent == -1 && !nodes[0].has_model, "a saved tree starts with its root");
    require(dimension == -1 || dimension >= 1, "a saved tree has dimension ", dimension);
    require(nodes.size() <= static_cast<size_t>(std::numeric_limits<int>::max()), "a saved tree of ", nodes.size(),
            " nodes");
    const int count = static_cast<int>(nodes.size());
    for (int i = 0; i < count; ++i) {
        Node& node = nodes[static_cast<size_t>(i)];
        require(node.id == i, "saved node ", i, " has id ", node.id);
        if (i > 0) {
            require(node.parent >= 0 && node.parent < i, "saved node ", i, " has parent ", node.parent,
                    " (parents come first)");
            require(node.has_model, "saved node ", i, " has no group model");
            node.model.validate();
            require(node.model.dimension() == dimension, "saved node ", i, " has a model of dimension ",
                    node.model.dimension(), " in a tree of dimension ", dimension);
            const auto& siblings = nodes[static_cast<size_t>(node.parent)].children;
            require(std::count(siblings.begin(), siblings.end(), i) == 1, "saved node ", i,
                    " is not listed once among the children of its parent ", node.parent);
        }
        for (int c : node.children)
            require(c > i && c < count && nodes[static_cast<size_t>(c)].parent == i, "saved node ", i,
                    " lists child ", c, " which is not its child");
        for (auto* list : {&node.pool, &node.members}) {
            std::unordered_set<const Exemplar*> distinct;
            for (const auto& e : *list) {
                require(e && e->data.rows() >= 1 && e->data.cols() == dimension && e->model.dimension() == dimension,
                        "saved node ", i, " holds a segment that does not fit a tree of dimension ", dimension);
                require(distinct.insert(e.get()).second, "saved node ", i, " holds segment ", e->segment, " twice");
            }
            // Saved under larger caps than these settings: the newest ones are kept, as the tree's own caps do
            // (and the caches restore recomputes stay as small as the settings say).
            if (static_cast<int>(list->size()) > settings.max_exemplars) {
                list->erase(list->begin(), list->end() - settings.max_exemplars);
                ++node.revision;
            }
        }
        if (static_cast<int>(node.distance_history.size()) > settings.distance_history) {
            node.distance_history.erase(node.distance_history.begin(),
                                        node.distance_history.end() - settings.distance_history);
            ++node.revision;
        }
    }
    tree.dimension_ = dimension;
    tree.nodes_ = std::move(nodes);
    std::unordered_set<const Exemplar*> seen;
    for (Node& n : tree.nodes_) {
        tree.recompute_caches(n);
        for (const auto* list : {&n.pool, &n.members})
            for (const auto& e : *list)
                if (seen.insert(e.get()).second) tree.kept_.push_back(e);
    }
    std::sort(tree.kept_.begin(), tree.kept_.end(),
              [](const ExemplarPtr& a, const ExemplarPtr& b) { return a->segment < b->segment; });
    return tree;
}

}  // namespace primctl::clustering
