#include "primctl/engine/recognizer.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <tuple>

#include "primctl/clustering/primitive_tree.hpp"
#include "primctl/common/error.hpp"
#include "primctl/engine/learner.hpp"

namespace primctl::engine {

namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();
constexpr size_t kOpenings = 64;  // segment starts held back at most (more cut the wait short)

// The exemplar frames a match of m frames since its start may have reached: j + 1 <= tempo x m, within the
// exemplar's L.
Index band_top(Index L, Index m, double tempo) { return std::min<Index>(L, static_cast<Index>(tempo * double(m))); }

// Whether `node` is the leaf or one of the nodes above it.
bool is_or_above(const RecognitionModels::Leaf& leaf, int node) {
    return leaf.node == node || std::find(leaf.ancestors.begin(), leaf.ancestors.end(), node) != leaf.ancestors.end();
}

// The scale distances are measured in: the median of the first `count` values (the upper one of an even count),
// 1 when that is 0, which no scale measures. Reorders them.
double median_scale(std::vector<double>& values, size_t count) {
    const auto middle = values.begin() + static_cast<long>(count / 2);
    std::nth_element(values.begin(), middle, values.begin() + static_cast<long>(count));
    return *middle > 0 ? *middle : 1.0;
}

// The leaves of_tree() takes, in its order.
std::vector<int> chosen_leaves(const clustering::PrimitiveTree& tree, const RecognitionSettings& settings) {
    struct Candidate {
        Index newest;  // the newest member's segment number
        Index placements;
        int node;
    };
    std::vector<Candidate> candidates;
    for (const clustering::Node& n : tree.nodes()) {
        if (n.id == 0 || !n.children.empty() || !n.has_model || n.members.empty()) continue;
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

// A member as followed: exemplar_frames of its frames from each of `phases` places.
void add_exemplars(std::vector<RecognitionModels::Exemplar>& out, const clustering::Exemplar& member,
                   const RecognitionSettings& settings) {
    const Index length = member.data.rows();
    for (int p = 0; p < settings.phases; ++p) {
        const Index from = length * p / settings.phases;
        if (p > 0 && from == length * (p - 1) / settings.phases) continue;  // a member too short for so many
        const Index rows = std::min<Index>(length - from, settings.exemplar_frames);
        out.push_back({member.segment, member.data.middleRows(from, rows), from});
    }
}

// The root's pool segments of_tree() follows as references besides `leaves` leaves, the newest first: as many
// as make the leaves and references `references`.
std::vector<const clustering::Exemplar*> chosen_references(const clustering::PrimitiveTree& tree,
                                                           const RecognitionSettings& settings, size_t leaves) {
    const size_t wanted = static_cast<size_t>(settings.references);
    if (leaves >= wanted) return {};
    std::vector<const clustering::Exemplar*> out;
    for (const auto& e : tree.node(0).pool) out.push_back(e.get());
    std::sort(out.begin(), out.end(), [](const auto* a, const auto* b) { return a->segment > b->segment; });
    out.resize(std::min(out.size(), wanted - leaves));
    return out;
}

}  // namespace

std::shared_ptr<const RecognitionModels> RecognitionModels::of_tree(const clustering::PrimitiveTree& tree,
                                                                    const RecognitionSettings& settings) {
    const std::vector<int> chosen = chosen_leaves(tree, settings);
    if (chosen.empty()) return nullptr;
    auto models = std::make_shared<RecognitionModels>();
    for (int id : chosen) {
        const clustering::Node& n = tree.node(id);
        std::vector<const clustering::Exemplar*> newest;
        for (const auto& member : n.members) newest.push_back(member.get());
        std::sort(newest.begin(), newest.end(), [](const auto* a, const auto* b) { return a->segment > b->segment; });
        newest.resize(std::min(newest.size(), static_cast<size_t>(settings.exemplars)));
        Leaf leaf{id, {}, {}, n.revision};
        for (const clustering::Exemplar* member : newest) add_exemplars(leaf.exemplars, *member, settings);
        for (int a = n.parent; a > 0; a = tree.node(a).parent) leaf.ancestors.push_back(a);
        models->leaves.push_back(std::move(leaf));
    }
    for (const clustering::Exemplar* e : chosen_references(tree, settings, chosen.size())) {
        models->leaves.push_back({0, {}, {}, e->segment});
        add_exemplars(models->leaves.back().exemplars, *e, settings);
    }
    return models;
}

bool RecognitionModels::still_current(const RecognitionModels* models, const clustering::PrimitiveTree& tree,
                                      const RecognitionSettings& settings) {
    const std::vector<int> chosen = chosen_leaves(tree, settings);
    if (models == nullptr) return chosen.empty();
    const std::vector<const clustering::Exemplar*> references = chosen_references(tree, settings, chosen.size());
    if (chosen.size() + references.size() != models->leaves.size()) return false;
    for (size_t i = 0; i < chosen.size(); ++i) {
        const Leaf& leaf = models->leaves[i];
        if (leaf.node != chosen[i] || leaf.revision != tree.node(chosen[i]).revision) return false;
    }
    for (size_t i = 0; i < references.size(); ++i) {
        const Leaf& leaf = models->leaves[chosen.size() + i];
        if (leaf.node != 0 || leaf.revision != references[i]->segment) return false;
    }
    return true;
}

void SegmentRecognizer::Columns::resize(size_t slots, size_t starts, size_t length) {
    column.assign(slots * starts * length, kInfinity);
    frames.assign(slots * starts, -1);
    segment.assign(slots, -1);
    from.assign(slots, 0);
}

SegmentRecognizer::SegmentRecognizer(const RecognitionSettings& settings, int width)
    : settings_(validate(settings)),
      leaves_(static_cast<size_t>(settings.max_leaves + settings.references)),
      per_leaf_(static_cast<size_t>(settings.exemplars) * static_cast<size_t>(settings.phases)),
      length_(static_cast<size_t>(settings.exemplar_frames)),
      width_(width) {
    const size_t starts = static_cast<size_t>(settings.starts), slots = leaves_ * per_leaf_;
    columns_.resize(slots, starts, length_);
    spare_.resize(slots, starts, length_);
    cost_.assign(length_, 0.0);
    distance_.assign(leaves_, kInfinity);
    probability_.assign(leaves_, 0.0);
    scratch_.assign(leaves_, 0.0);
    best_begin_.assign(leaves_, 0);
    again_.assign(leaves_, kInfinity);
    again_begin_.assign(leaves_, 0);
    again_exemplar_.assign(leaves_, 0);
    excursion_.assign(leaves_ * per_leaf_, 0.0);
    best_length_.assign(leaves_, 0);
    backlog_.resize(settings.backlog_frames, width_);
    backlog_due_.assign(static_cast<size_t>(settings.backlog_frames), 0);
    openings_.resize(kOpenings);
}

bool SegmentRecognizer::step(const SegmentCutter& cutter, RecognitionModelsSource& source) {
    if (leaves_ == 0) return false;
    const auto rows = static_cast<std::int64_t>(backlog_.rows());
    for (;;) {
        // Held back: a segment start and the processed frames not taken yet, oldest first (the one this step
        // made, if any; frames the segment's close dropped are gone). A report from a frame is dated by the
        // input frame that completed its block, as when it is matched at once. Full (a learning thread far
        // behind): the wait is cut short.
        bool full = false;
        if (!started_ || cutter.segment_start() != seen_start_) {
            if (openings_size_ < openings_.size()) {
                openings_[(openings_head_ + openings_size_++) % openings_.size()] =
                    Opening{cutter.segment_start(), source.request(), appended_};
                started_ = true;
                seen_start_ = cutter.segment_start();
            } else {
                full = true;
            }
        }
        for (Index i = cutter.first_kept_numbered(next_); !full && i < cutter.kept(); ++i) {
            if (appended_ - matched_ == rows) {
                full = true;
                break;
            }
            const auto row = static_cast<Index>(appended_ % rows);
            backlog_.row(row) = Eigen::Map<const Eigen::RowVectorXd>(cutter.kept_frame(i), width_);
            backlog_due_[static_cast<size_t>(row)] = cutter.kept_completed(i);
            ++appended_;
            next_ = cutter.kept_number(i) + 1;
        }
        const Drained drained = drain(source, full);
        if (drained == Drained::kReport) return true;
        if (!full) return false;
    }
}

// Matches the frames held back, entering each segment once its models are there (`hurry`: at once, the
// newest), up to a report, the wait, or nothing left.
SegmentRecognizer::Drained SegmentRecognizer::drain(RecognitionModelsSource& source, bool hurry) {
    const auto rows = static_cast<std::int64_t>(backlog_.rows());
    for (;;) {
        if (openings_size_ > 0 && openings_[openings_head_].first == matched_) {
            const Opening& o = openings_[openings_head_];
            if (!hurry && !source.ready(o.request)) return Drained::kWaiting;
            adopt(source.acquire(o.request));
            segment_start_ = o.start;
            // A segment that began after the last report: the same primitive may be told again for it.
            if (segment_start_ > last_frame_) armed_ = true;
            openings_head_ = (openings_head_ + 1) % openings_.size();
            --openings_size_;
            continue;
        }
        if (matched_ == appended_) return Drained::kEmpty;
        const auto row = static_cast<Index>(matched_ % rows);
        ++matched_;
        if (models_ == nullptr) continue;
        advance(backlog_.row(row).data());
        decide();
        if (report_due(backlog_due_[static_cast<size_t>(row)])) return Drained::kReport;
    }
}

void SegmentRecognizer::adopt(const RecognitionModels* models) {
    // An exemplar the new snapshot still has (the same member, from the same place) goes on from every start
    // where it was, whichever leaf it is now a member of; a new one is followed from the next start on. Snapshots
    // are made for this recognizer's bounds; an exemplar of another width or longer than exemplar_frames is not
    // followed (not thrown: the real-time path goes on). (The snapshot before may be gone: what is needed of it
    // is in the columns.)
    std::swap(columns_, spare_);
    const size_t starts = static_cast<size_t>(settings_.starts), slots = leaves_ * per_leaf_;
    std::fill(columns_.segment.begin(), columns_.segment.end(), -1);
    std::fill(columns_.frames.begin(), columns_.frames.end(), -1);
    const size_t count = models == nullptr ? 0 : std::min(models->leaves.size(), leaves_);
    for (size_t i = 0; i < count; ++i) {
        const auto& exemplars = models->leaves[i].exemplars;
        for (size_t k = 0; k < std::min(exemplars.size(), per_leaf_); ++k) {
            const auto& e = exemplars[k];
            if (e.frames.cols() != width_ || e.frames.rows() < 1 || e.frames.rows() > static_cast<Index>(length_))
                continue;
            const size_t to = i * per_leaf_ + k;
            columns_.segment[to] = e.segment;
            columns_.from[to] = e.from;
            excursion_[to] = 0.0;
            for (Index j = 1; j < e.frames.rows(); ++j)
                excursion_[to] = std::max(excursion_[to], (e.frames.row(j) - e.frames.row(0)).norm());
            size_t from = slots;
            for (size_t j = 0; j < slots; ++j)
                if (spare_.segment[j] == e.segment && spare_.from[j] == e.from) from = j;
            if (from == slots) continue;
            for (size_t s = 0; s < starts; ++s) {
                columns_.frames[to * starts + s] = spare_.frames[from * starts + s];
                std::copy_n(spare_.column.begin() + static_cast<long>((from * starts + s) * length_), length_,
                            columns_.column.begin() + static_cast<long>((to * starts + s) * length_));
            }
        }
    }
    models_ = models;
}

void SegmentRecognizer::advance(const double* frame) {
    const size_t starts = static_cast<size_t>(settings_.starts);
    const auto every = static_cast<Index>(settings_.start_every);
    const double tempo = settings_.tempo;
    const Eigen::Map<const Eigen::RowVectorXd> x(frame, width_);
    // A new candidate start every start_every frames, in place of the oldest.
    const bool begin = taken_ % every == 0;
    const size_t begun = static_cast<size_t>((taken_ / every) % static_cast<Index>(starts));
    ++taken_;
    const auto& leaves = models_->leaves;
    const size_t count = std::min(leaves.size(), leaves_);
    for (size_t i = 0; i < count; ++i) {
        for (size_t k = 0; k < std::min(leaves[i].exemplars.size(), per_leaf_); ++k) {
            const size_t slot = i * per_leaf_ + k;
            if (columns_.segment[slot] < 0) continue;
            const RowMatrix& e = leaves[i].exemplars[k].frames;
            const Index L = e.rows();
            if (begin) {
                columns_.frames[slot * starts + begun] = 0;
                std::fill_n(columns_.column.begin() + static_cast<long>((slot * starts + begun) * length_), length_,
                            kInfinity);
            }
            // The exemplar frames any start can reach with this frame: (j + 1) <= tempo x (frames since).
            Index reach = 0;
            for (size_t s = 0; s < starts; ++s) {
                const Index n = columns_.frames[slot * starts + s];
                if (n >= 0) reach = std::max(reach, band_top(L, n + 1, tempo));
            }
            double* c = cost_.data();
            for (Index j = 0; j < reach; ++j) c[j] = (e.row(j) - x).norm();
            for (size_t s = 0; s < starts; ++s) {
                Index& n = columns_.frames[slot * starts + s];
                if (n < 0) continue;
                double* D = columns_.column.data() + (slot * starts + s) * length_;
                // Frames since the start after this one: m. Cells allowed: m / tempo <= j + 1 <= tempo x m.
                const Index m = n + 1;
                const Index top = band_top(L, m, tempo);
                const Index bottom = static_cast<Index>(std::ceil(double(m) / tempo)) - 1;
                if (n == 0) {
                    D[0] = 2.0 * c[0];
                    for (Index j = 1; j < top; ++j) D[j] = D[j - 1] + c[j];
                } else {
                    double diagonal = kInfinity;  // D[j - 1] before this frame
                    for (Index j = 0; j < top; ++j) {
                        const double before = D[j];
                        double best = before + c[j];
                        best = std::min(best, diagonal + 2.0 * c[j]);
                        if (j > 0) best = std::min(best, D[j - 1] + c[j]);
                        diagonal = before;
                        D[j] = best;
                    }
                }
                for (Index j = 0; j < std::min(bottom, top); ++j) D[j] = kInfinity;
                n = m;
            }
        }
    }
}

void SegmentRecognizer::decide() {
    const size_t known = measure_leaves();
    if (known == 0) {  // nothing to say yet
        std::fill(probability_.begin(), probability_.end(), 0.0);
        dominant_ = 0;
        held_ = 0;
        return;
    }
    const double scale = median_scale(scratch_, known);
    const size_t likeliest = weigh(scale);
    auto [node, probability] = dominant_node(likeliest);
    // The same primitive begun again (again_after > 0): matched only from the starts begun well after the match
    // it was told from, one of its leaves is nearer than unknown and than every leaf of another primitive.
    if (!armed_ && node != 0 && node == last_node_ && settings_.again_after > 0 &&
        taken_ - told_at_ >= settings_.again_gap) {
        if (const std::optional<Index> begin = begun_again(scale)) {
            armed_ = true;
            armed_begin_ = *begin;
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
    likeliest_ = likeliest;
    held_ = node == dominant_ ? held_ + 1 : 1;
    dominant_ = node;
    dominant_probability_ = probability;
}

size_t SegmentRecognizer::leaf_count() const { return std::min(models_->leaves.size(), leaves_); }

size_t SegmentRecognizer::measure_leaves() {
    const auto& leaves = models_->leaves;
    const size_t count = leaf_count(), starts = static_cast<size_t>(settings_.starts);
    const double tempo = settings_.tempo;
    // A leaf's distance: its exemplars' smallest over the starts with min_frames in, the warping sum divided by
    // both lengths, at the exemplar frame that matches best.
    // Starts begun from again_from on may tell the primitive told again.
    const double again_from = double(told_begin_) + settings_.again_after * double(told_length_);
    size_t known = 0;
    for (size_t i = 0; i < count; ++i) {
        double d = kInfinity, again = kInfinity;
        for (size_t k = 0; k < std::min(leaves[i].exemplars.size(), per_leaf_); ++k) {
            const size_t slot = i * per_leaf_ + k;
            if (columns_.segment[slot] < 0) continue;
            const Index L = leaves[i].exemplars[k].frames.rows();
            for (size_t s = 0; s < starts; ++s) {
                const Index m = columns_.frames[slot * starts + s];
                if (m < settings_.min_frames) continue;
                const double* D = columns_.column.data() + (slot * starts + s) * length_;
                const Index top = band_top(L, m, tempo);
                const bool later = double(taken_ - m) >= again_from;  // begun at processed frame taken_ - m
                for (Index j = 0; j < top; ++j) {
                    const double dj = D[j] / double(m + j + 1);
                    if (dj < d) d = dj, best_begin_[i] = taken_ - m, best_length_[i] = L;
                    if (later && dj < again)
                        again = dj, again_begin_[i] = taken_ - m, again_exemplar_[i] = k;
                }
            }
        }
        if (d < kInfinity) scratch_[known++] = d;
        // A reference only sets the scale: it is neither told nor taken for unknown.
        const bool reference = leaves[i].node == 0;
        distance_[i] = reference ? kInfinity : d;
        again_[i] = reference ? kInfinity : again;
    }
    return known;
}

size_t SegmentRecognizer::weigh(double scale) {
    const size_t count = leaf_count();
    std::fill(probability_.begin(), probability_.end(), 0.0);
    // The posterior: softmax of -sharpness x distance / scale over the leaves and unknown.
    const double sharpness = settings_.sharpness / scale;
    const double unknown_score = -settings_.sharpness * settings_.accept_ratio;
    double top = unknown_score;
    for (size_t i = 0; i < count; ++i)
        if (distance_[i] < kInfinity) top = std::max(top, -sharpness * distance_[i]);
    double total = std::exp(unknown_score - top);  // unknown's weight, then the leaves'
    for (size_t i = 0; i < count; ++i) {
        if (distance_[i] == kInfinity) continue;
        probability_[i] = std::exp(-sharpness * distance_[i] - top);
        total += probability_[i];
    }
    size_t likeliest = 0;
    for (size_t i = 0; i < count; ++i) {
        probability_[i] /= total;
        if (probability_[i] > probability_[likeliest]) likeliest = i;
    }
    return likeliest;
}

double SegmentRecognizer::probability_of(int node) const {
    const auto& leaves = models_->leaves;
    double sum = 0.0;
    for (size_t i = 0; i < leaf_count(); ++i)
        if (is_or_above(leaves[i], node)) sum += probability_[i];
    return sum;
}

std::pair<int, double> SegmentRecognizer::dominant_node(size_t likeliest) const {
    // The likeliest leaf, else the nearest node above it whose leaves together are likely enough; 0 when none
    // is (unknown, or nothing clearly).
    const RecognitionModels::Leaf& leaf = models_->leaves[likeliest];
    const double probability = probability_[likeliest];
    if (probability >= settings_.report_probability) return {leaf.node, probability};
    for (int ancestor : leaf.ancestors) {
        const double sum = probability_of(ancestor);
        if (sum >= settings_.report_probability) return {ancestor, sum};
    }
    return {0, probability};
}

std::optional<Index> SegmentRecognizer::begun_again(double scale) const {
    const auto& leaves = models_->leaves;
    const size_t count = leaf_count();
    size_t nearest = 0;
    for (size_t i = 1; i < count; ++i)
        if (again_[i] < again_[nearest]) nearest = i;
    // A posture held matches from any start: its exemplars must move for a new start to mean a repetition.
    const double excursion =
        again_[nearest] < kInfinity ? excursion_[nearest * per_leaf_ + again_exemplar_[nearest]] : 0.0;
    bool again = is_or_above(leaves[nearest], last_node_) && again_[nearest] < settings_.accept_ratio * scale &&
                 excursion >= settings_.again_motion * scale;
    for (size_t i = 0; i < count && again; ++i)
        if (!is_or_above(leaves[i], last_node_) && distance_[i] <= again_[nearest]) again = false;
    if (!again) return std::nullopt;
    return again_begin_[nearest];
}

bool SegmentRecognizer::report_due(Index frame) {
    if (dominant_ == 0 || held_ < settings_.hold_frames) return false;
    const bool due = dominant_ != last_node_ || armed_;
    if (!due) return false;
    last_node_ = dominant_;
    last_frame_ = frame;
    armed_ = false;
    told_begin_ = std::max(best_begin_[likeliest_], armed_begin_);
    armed_begin_ = -1;
    told_length_ = best_length_[likeliest_];
    told_at_ = taken_;
    report_ = Recognition{segment_start_, frame, dominant_, dominant_probability_};
    return true;
}

}  // namespace primctl::engine
