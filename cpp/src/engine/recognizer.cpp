#include "primctl/engine/recognizer.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

#include "primctl/clustering/primitive_tree.hpp"
#include "primctl/common/error.hpp"
#include "primctl/common/statistics.hpp"
#include "primctl/engine/learner.hpp"

namespace primctl::engine {

namespace {

constexpr double kNegativeInfinity = -std::numeric_limits<double>::infinity();

// The leaves of_tree() takes, in its order.
std::vector<int> chosen_leaves(const clustering::PrimitiveTree& tree, const RecognitionSettings& settings,
                               int max_states) {
    struct Candidate {
        Index newest;  // the newest member's segment number
        Index placements;
        int node;
    };
    std::vector<Candidate> candidates;
    for (const clustering::Node& n : tree.nodes()) {
        if (n.id == 0 || !n.children.empty() || !n.has_model || n.members.empty()) continue;
        if (n.model.states() > max_states) continue;
        Index newest = -1;
        for (const auto& m : n.members) newest = std::max(newest, m->segment);
        candidates.push_back({newest, n.placements, n.id});
    }
    std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
        return std::tie(b.newest, b.placements, a.node) < std::tie(a.newest, a.placements, b.node);
    });
    std::vector<int> out;
    for (const Candidate& c : candidates) {
        if (static_cast<int>(out.size()) >= settings.max_leaves) break;
        out.push_back(c.node);
    }
    return out;
}

}  // namespace

std::shared_ptr<const RecognitionModels> RecognitionModels::of_tree(const clustering::PrimitiveTree& tree,
                                                                    const RecognitionSettings& settings,
                                                                    int max_states) {
    const std::vector<int> chosen = chosen_leaves(tree, settings, max_states);
    if (chosen.empty()) return nullptr;
    auto models = std::make_shared<RecognitionModels>();
    const double least = settings.min_spread * tree.dimension();
    std::vector<double> spreads, scores, deviations;
    for (int id : chosen) {
        const clustering::Node& n = tree.node(id);
        hmm::ForwardFilter filter(n.model);
        // Its members scored as the recognizer scores a motion from a start: log-likelihood per frame of the
        // frames so far, from min_frames on (a member shorter than that: all its frames).
        scores.clear();
        std::vector<double> alpha(static_cast<size_t>(filter.states())), scratch(2 * alpha.size());
        for (const auto& member : n.members) {
            const Index T = member->data.rows();
            double log_likelihood = 0.0;
            for (Index t = 0; t < T; ++t) {
                const double step = filter.step(member->data.row(t).data(), t == 0, alpha.data(), scratch.data());
                if (step == kNegativeInfinity) break;
                log_likelihood += step;
                if (t + 1 >= std::min<Index>(settings.min_frames, T)) scores.push_back(log_likelihood / double(t + 1));
            }
        }
        if (scores.empty()) continue;
        const double typical = median(scores);
        deviations.clear();
        for (double score : scores) deviations.push_back(std::abs(score - typical));
        const double spread = std::max(1.4826 * median(deviations), least);
        spreads.push_back(spread);
        std::vector<int> ancestors;
        for (int a = n.parent; a > 0; a = tree.node(a).parent) ancestors.push_back(a);
        models->leaves.push_back({id, std::move(filter), typical, spread, std::move(ancestors), n.revision});
    }
    if (models->leaves.empty()) return nullptr;
    const double unit = median(spreads);
    models->unit = unit > 0 ? unit : 1.0;  // (min_spread 0 and members that score alike)
    return models;
}

bool RecognitionModels::still_current(const RecognitionModels* models, const clustering::PrimitiveTree& tree,
                                      const RecognitionSettings& settings, int max_states) {
    const std::vector<int> chosen = chosen_leaves(tree, settings, max_states);
    if (models == nullptr) return chosen.empty();
    if (chosen.size() != models->leaves.size()) return false;
    for (size_t i = 0; i < chosen.size(); ++i) {
        const Leaf& leaf = models->leaves[i];
        if (leaf.node != chosen[i] || leaf.revision != tree.node(chosen[i]).revision) return false;
    }
    return true;
}

void SegmentRecognizer::Pairs::resize(size_t starts, size_t leaves, size_t max_states) {
    alpha.assign(starts * leaves * max_states, 0.0);
    log_likelihood.assign(starts * leaves, 0.0);
    frames.assign(starts * leaves, -1);  // -1: not followed from that start
    node.assign(leaves, 0);
    states.assign(leaves, 0);
}

SegmentRecognizer::SegmentRecognizer(const RecognitionSettings& settings, int max_states, int width)
    : settings_(validate(settings)),
      leaves_(static_cast<size_t>(settings.max_leaves)),
      states_(static_cast<size_t>(max_states)),
      width_(width) {
    require(max_states >= 1, "max_states must be >= 1, got ", max_states);
    const size_t starts = static_cast<size_t>(settings.starts);
    pairs_.resize(starts, leaves_, states_);
    spare_.resize(starts, leaves_, states_);
    score_.assign(starts * leaves_, 0.0);
    probability_.assign(leaves_, 0.0);
    scratch_.assign(2 * states_, 0.0);
}

bool SegmentRecognizer::step(const SegmentCutter& cutter, RecognitionModelsSource& source) {
    if (leaves_ == 0) return false;
    if (!started_ || cutter.segment_start() != segment_start_) {
        started_ = true;
        segment_start_ = cutter.segment_start();
        // A segment that began after the last report: the same primitive may be told again for it.
        if (segment_start_ > last_frame_) armed_ = true;
        adopt(source.acquire());
    }
    // The newest processed frame, when this step made one (one per step at most).
    const Index kept = cutter.kept();
    const bool fresh = kept > 0 && cutter.kept_source(kept - 1) >= next_;
    if (fresh) next_ = cutter.kept_source(kept - 1) + 1;
    if (!fresh || models_ == nullptr) return false;
    advance(cutter.kept_frame(kept - 1));
    decide();
    return report_due(cutter.frames() - 1);
}

void SegmentRecognizer::adopt(const RecognitionModels* models) {
    // A leaf the new snapshot still has (same node, as many states) goes on from every start where it was; a
    // new one is followed from the next start on. Snapshots are made for this recognizer's bounds; a leaf that
    // is not is not followed (not thrown: the real-time path goes on).
    // (The snapshot before may be gone: what is needed of it is in the pairs.)
    std::swap(pairs_, spare_);
    const size_t starts = static_cast<size_t>(settings_.starts);
    const size_t count = models == nullptr ? 0 : std::min(models->leaves.size(), leaves_);
    for (size_t i = 0; i < count; ++i) {
        const auto& leaf = models->leaves[i];
        const bool fits = leaf.model.states() <= static_cast<int>(states_) && leaf.model.dimension() == width_;
        pairs_.node[i] = fits ? leaf.node : 0;
        pairs_.states[i] = leaf.model.states();
        size_t from = leaves_;
        for (size_t j = 0; j < leaves_ && fits; ++j)
            if (spare_.node[j] == leaf.node && spare_.states[j] == leaf.model.states()) from = j;
        for (size_t s = 0; s < starts; ++s) {
            const size_t to = s * leaves_ + i;
            if (from == leaves_) {
                pairs_.frames[to] = -1;
                continue;
            }
            const size_t was = s * leaves_ + from;
            std::copy_n(spare_.alpha.begin() + static_cast<long>(was * states_), states_,
                        pairs_.alpha.begin() + static_cast<long>(to * states_));
            pairs_.log_likelihood[to] = spare_.log_likelihood[was];
            pairs_.frames[to] = spare_.frames[was];
        }
    }
    for (size_t i = count; i < leaves_; ++i) pairs_.node[i] = pairs_.states[i] = 0;
    models_ = models;
}

void SegmentRecognizer::advance(const double* frame) {
    const size_t starts = static_cast<size_t>(settings_.starts);
    const auto every = static_cast<Index>(settings_.start_every);
    // A new candidate start every start_every frames, in place of the oldest.
    if (taken_ % every == 0) {
        const size_t s = static_cast<size_t>((taken_ / every) % static_cast<Index>(starts));
        for (size_t i = 0; i < leaves_; ++i) {
            pairs_.frames[s * leaves_ + i] = pairs_.node[i] != 0 ? 0 : -1;
            pairs_.log_likelihood[s * leaves_ + i] = 0.0;
        }
    }
    ++taken_;
    const auto& leaves = models_->leaves;
    for (size_t s = 0; s < starts; ++s)
        for (size_t i = 0; i < leaves_; ++i) {
            const size_t p = s * leaves_ + i;
            if (pairs_.node[i] == 0 || pairs_.frames[p] < 0) continue;
            double* alpha = pairs_.alpha.data() + p * states_;
            const double step = leaves[i].model.step(frame, pairs_.frames[p] == 0, alpha, scratch_.data());
            if (step == kNegativeInfinity) {
                pairs_.frames[p] = -1;  // the leaf cannot produce the motion from that start
                continue;
            }
            pairs_.log_likelihood[p] += step;
            ++pairs_.frames[p];
        }
}

void SegmentRecognizer::decide() {
    const auto& leaves = models_->leaves;
    const size_t count = std::min(leaves.size(), leaves_), pairs = static_cast<size_t>(settings_.starts) * leaves_;
    // The pairs that count: min_frames since their start.
    size_t best = pairs;
    for (size_t p = 0; p < pairs; ++p) {
        const size_t i = p % leaves_;
        score_[p] = kNegativeInfinity;
        if (i >= count || pairs_.node[i] == 0 || pairs_.frames[p] < settings_.min_frames) continue;
        score_[p] = pairs_.log_likelihood[p] / double(pairs_.frames[p]);
        if (best == pairs || score_[p] > score_[best]) best = p;
    }
    std::fill(probability_.begin(), probability_.end(), 0.0);
    unknown_ = 0.0;
    if (best == pairs) {  // nothing to say yet
        dominant_ = 0;
        held_ = 0;
        return;
    }

    // The posterior: softmax of sharpness x score / unit over the pairs and unknown; a leaf's, its pairs'.
    const size_t best_leaf = best % leaves_;
    const double sharpness = settings_.sharpness / models_->unit;
    const double unknown_score =
        sharpness * (leaves[best_leaf].typical - settings_.unknown_margin * leaves[best_leaf].spread);
    const double top = std::max(sharpness * score_[best], unknown_score);
    double total = unknown_ = std::exp(unknown_score - top);
    for (size_t p = 0; p < pairs; ++p) {
        if (score_[p] == kNegativeInfinity) continue;
        const double w = std::exp(sharpness * score_[p] - top);
        probability_[p % leaves_] += w;
        total += w;
    }
    unknown_ /= total;
    size_t likeliest = 0;
    for (size_t i = 0; i < count; ++i) {
        probability_[i] /= total;
        if (probability_[i] > probability_[likeliest]) likeliest = i;
    }

    // The posterior of a node: of the leaves it is or is above.
    auto probability_of = [&](int node) {
        double sum = 0.0;
        for (size_t i = 0; i < count; ++i) {
            const auto& a = leaves[i].ancestors;
            if (leaves[i].node == node || std::find(a.begin(), a.end(), node) != a.end()) sum += probability_[i];
        }
        return sum;
    };
    // What dominates: the likeliest leaf, else the nearest node above it whose leaves together are likely
    // enough; 0 when none does (unknown, or nothing clearly).
    int node = 0;
    double probability = probability_[likeliest];
    if (probability >= settings_.report_probability) {
        node = leaves[likeliest].node;
    } else {
        for (int ancestor : leaves[likeliest].ancestors) {
            const double sum = probability_of(ancestor);
            if (sum >= settings_.report_probability) {
                node = ancestor;
                probability = sum;
                break;
            }
        }
    }
    // The primitive told stays told, within the same segment, while its leaves keep keep_probability.
    if (!armed_ && last_node_ != 0 && node != last_node_) {
        const double kept = probability_of(last_node_);
        if (kept >= settings_.keep_probability) {
            node = last_node_;
            probability = kept;
        }
    }
    held_ = node == dominant_ ? held_ + 1 : 1;
    dominant_ = node;
    dominant_probability_ = probability;
}

bool SegmentRecognizer::report_due(Index frame) {
    if (dominant_ == 0 || held_ < settings_.hold_frames) return false;
    const bool due = dominant_ != last_node_ || armed_;
    if (!due) return false;
    last_node_ = dominant_;
    last_frame_ = frame;
    armed_ = false;
    report_ = Recognition{segment_start_, frame, dominant_, dominant_probability_};
    return true;
}

}  // namespace primctl::engine
