#include "primctl/segmentation/segmenter.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "primctl/common/error.hpp"

namespace primctl::segmentation {

namespace {

int used_channels(const SegmenterSettings& s) {
    return s.channels.empty() ? s.input_width : static_cast<int>(s.channels.size());
}

}  // namespace

PreprocessorSettings preprocessor_settings(const SegmenterSettings& s) {
    PreprocessorSettings p;
    p.input_width = s.input_width;
    p.channels = s.channels;
    p.channel_scale = s.channel_scale;
    p.downsample = s.downsample;
    p.invalid_frames = s.invalid_frames;
    return p;
}

namespace {

WindowDistancesSettings distance_settings(const SegmenterSettings& s) {
    WindowDistancesSettings d;
    d.dimension = used_channels(s) * s.embedding_dimension;
    d.window_length = s.window_length;
    d.kept_windows = s.kept_windows;
    d.kernel_width = s.kernel_width > 0 ? s.kernel_width : 1.0;  // replaced by the rule of thumb
    return d;
}

OnlineViterbiSettings viterbi_settings(const SegmenterSettings& s) {
    OnlineViterbiSettings v;
    v.kept_windows = s.kept_windows;
    v.switch_cost = s.switch_cost;
    v.max_decision_lag = s.max_decision_lag;
    return v;
}

}  // namespace

Segmenter::Segmenter(const SegmenterSettings& settings)
    : settings_(validate(settings)),
      channel_count_(used_channels(settings)),
      preprocessor_(preprocessor_settings(settings)),
      point_dimension_(channel_count_ * settings.embedding_dimension),
      history_length_((settings.embedding_dimension - 1) * settings.embedding_delay + 1),
      distances_(distance_settings(settings)),
      viterbi_(viterbi_settings(settings)) {
    // A window ending at point t spans processed frames up to t + history - 1; a change of regime is revealed
    // when about half of the window (and half of the delay span) lies past it.
    boundary_shift_ = settings.window_length / 2 + (history_length_ - 1) / 2;
    history_ = Matrix::Zero(channel_count_, history_length_);
    point_ = Vector::Zero(point_dimension_);
    if (settings.kernel_width > 0) {
        kernel_width_ = settings.kernel_width;
    } else {
        const Index held = settings.kernel_width_warmup + (settings.kernel_width_motion > 0 ? kStillPointsHeld : 0);
        warmup_ = Matrix::Zero(point_dimension_, held);
        moving_.assign(static_cast<size_t>(held), 0);
        rule_points_ = Matrix::Zero(point_dimension_, settings.kernel_width_warmup);
        warmup_distances_ = Vector::Zero(held);
    }
    // Decisions reach back at most max_decision_lag windows (plus a window and the burst of held points).
    const Index ring = Index(settings.max_decision_lag) + settings.window_length + history_length_ +
                       warmup_.cols() + 16;
    source_frames_.assign(static_cast<size_t>(ring), 0);
    window_distance_buffer_.assign(settings.kept_windows, 0.0);
    decided_windows_.reserve(static_cast<size_t>(settings.kept_windows) * 8 + 64);
}

StepStatus Segmenter::step(const double* frame, int width, SegmenterOutput& output) {
    require(!finished_, "the segmenter has finished; create a new one for a new stream");
    output.boundaries.clear();
    StepStatus status;
    const int completed = preprocessor_.step(frame, width, status);
    for (int j = 0; j < completed; ++j)  // (several only when upsampling)
        accept_processed(preprocessor_.processed(j), preprocessor_.source_frame(j), output);
    counters_.frames = preprocessor_.frames();
    counters_.invalid_frames = preprocessor_.invalid_frames();
    output.decided_until =
        std::max(last_boundary_, source_of_window_end(first_window_point() + passed_ + viterbi_.decided_until()));
    return status;
}

void Segmenter::accept_processed(const Vector& values, Index source_frame, SegmenterOutput& output) {
    const Index p = counters_.processed_frames++;
    source_frames_[static_cast<size_t>(p % Index(source_frames_.size()))] = source_frame;
    history_.col(static_cast<int>(p % history_length_)) = values;
    if (p + 1 < history_length_) return;
    // Embedded point: the newest processed frame, then the ones tau, 2 tau, ... before it.
    for (int k = 0; k < settings_.embedding_dimension; ++k) {
        const Index q = p - Index(k) * settings_.embedding_delay;
        point_.segment(k * channel_count_, channel_count_) = history_.col(static_cast<int>(q % history_length_));
    }
    accept_point(point_.data(), output);
}

void Segmenter::accept_point(const double* point, SegmenterOutput& output) {
    ++counters_.points;
    if (kernel_width_ > 0) {
        run_point(point, output);
        return;
    }
    const Index p = warmup_count_++;
    warmup_.col(static_cast<int>(p)) = Eigen::Map<const Vector>(point, point_dimension_);
    mark_motion(p);
    if (moving_count_ < settings_.kernel_width_warmup && warmup_count_ < warmup_.cols()) return;
    if (moving_count_ < settings_.kernel_width_warmup && pass_still_points()) return;
    estimate_kernel_width();
    for (Index i = 0; i < warmup_count_; ++i) run_point(warmup_.col(static_cast<int>(i)).data(), output);
}

bool Segmenter::pass_still_points() {
    // The held points are full and too few moved: a stream standing still longer than they last. The still
    // points before the first that moved are passed on, but for the newest of them (as many as the Viterbi
    // looks back over, so that the change from standing to moving is found as after a shorter still start):
    // they yield no boundary, and the rule of thumb waits for the motion in the room they leave. Where fewer
    // than half of the points held beyond the warm-up would be passed on (the stream moved early in them), the
    // rule takes what there is.
    Index first_moving = 0;
    while (first_moving < warmup_count_ && !moving_[static_cast<size_t>(first_moving)]) ++first_moving;
    const Index kept_still = Index(settings_.kept_windows) + settings_.window_length;
    const Index drop = first_moving - kept_still;
    if (drop < kStillPointsHeld / 2 || warmup_count_ - drop < settings_.window_length) return false;
    // Moved to the front column by column, oldest first (the source lies after the target: no overlap).
    for (Index i = drop; i < warmup_count_; ++i) {
        warmup_.col(static_cast<int>(i - drop)) = warmup_.col(static_cast<int>(i));
        moving_[static_cast<size_t>(i - drop)] = moving_[static_cast<size_t>(i)];
    }
    std::fill(moving_.begin() + (warmup_count_ - drop), moving_.end(), char(0));
    warmup_count_ -= drop;
    passed_ += drop;
    return true;
}

void Segmenter::mark_motion(Index p) {
    // A point is of motion when it and the point a window before it, or a window after it, differ by at least
    // kernel_width_motion (RMS over the point's values): one comparison per new point marks both of its ends.
    const auto mark = [this](Index q) {
        if (moving_[static_cast<size_t>(q)] || moving_count_ >= settings_.kernel_width_warmup) return;
        moving_[static_cast<size_t>(q)] = 1;
        rule_points_.col(static_cast<int>(moving_count_++)) = warmup_.col(static_cast<int>(q));
    };
    if (settings_.kernel_width_motion <= 0) return mark(p);
    const Index before = p - settings_.window_length;
    if (before < 0) return;
    const double change = (warmup_.col(static_cast<int>(p)) - warmup_.col(static_cast<int>(before))).norm() /
                          std::sqrt(double(point_dimension_));
    if (!(change >= settings_.kernel_width_motion)) return;  // (a NaN change is no motion)
    mark(before);
    mark(p);
}

void Segmenter::estimate_kernel_width() {
    // Kohlmorgen & Lemm's rule of thumb: sigma proportional to the mean distance of each point to its k nearest
    // neighbours, k = D unless set. Over the points of motion; where fewer than two moved, over all held.
    const bool moved = moving_count_ >= 2;
    const Matrix& points = moved ? rule_points_ : warmup_;
    const Index n = moved ? moving_count_ : warmup_count_;
    kernel_width_points_ = n;
    const Index k = std::min<Index>(n - 1, settings_.kernel_width_neighbours > 0 ? settings_.kernel_width_neighbours
                                                                                  : point_dimension_);
    double total = 0.0;
    Vector& squared = warmup_distances_;
    for (Index i = 0; i < n; ++i) {
        squared.head(n) = (points.leftCols(n).colwise() - points.col(i)).colwise().squaredNorm().transpose();
        squared[i] = std::numeric_limits<double>::infinity();
        std::nth_element(squared.data(), squared.data() + (k - 1), squared.data() + n);
        std::sort(squared.data(), squared.data() + k);
        total += squared.head(k).cwiseSqrt().sum() / double(k);
    }
    double sigma = settings_.kernel_width_scale * total / double(n);
    // Points more than about 1e154 apart: their squared distances overflow, and so would the kernel's.
    require(std::isfinite(sigma), "the signal's values are too large for the segmenter: the distances between its ",
            "points overflow (the kernel width's rule of thumb gave ", sigma, " from the first ", n,
            " points); scale the signal down");
    // A stream that does not move at all still needs a positive width.
    if (!(sigma > 1e-9)) sigma = 1e-9;
    kernel_width_ = sigma;
    distances_.set_kernel_width(sigma);
}

void Segmenter::run_point(const double* point, SegmenterOutput& output) {
    distances_.push(point);
    if (distances_.windows_seen() == 0) return;
    ++counters_.windows;
    const int count = distances_.available();
    distances_.distances(window_distance_buffer_.data());
    decided_windows_.clear();
    viterbi_.step(window_distance_buffer_.data(), count, decided_windows_);
    report(decided_windows_, output);
    counters_.forced_decisions = viterbi_.forced_decisions();
}

Index Segmenter::source_of_window_end(Index point) const {
    // Embedded point p ends at processed frame p + history - 1; the boundary sits boundary_shift_ earlier.
    Index processed = point + history_length_ - 1 - boundary_shift_;
    if (processed < 0) processed = 0;
    if (processed >= counters_.processed_frames) return counters_.frames;
    const Index ring = static_cast<Index>(source_frames_.size());
    if (processed < counters_.processed_frames - ring) processed = counters_.processed_frames - ring;
    return source_frames_[static_cast<size_t>(processed % ring)];
}

void Segmenter::report(const std::vector<Index>& windows, SegmenterOutput& output) {
    for (Index w : windows) {
        const Index frame = source_of_window_end(first_window_point() + passed_ + w);
        // A switch so early that its boundary falls on the first frame (or onto the previous boundary after
        // downsampling) starts no new segment.
        if (frame <= last_boundary_) continue;
        last_boundary_ = frame;
        output.boundaries.push_back(frame);
        ++counters_.boundaries;
    }
}

void Segmenter::finish(SegmenterOutput& output) {
    output.boundaries.clear();
    if (finished_) return;
    finished_ = true;
    if (kernel_width_ == 0 && warmup_count_ >= 2) {
        estimate_kernel_width();
        for (Index i = 0; i < warmup_count_; ++i) run_point(warmup_.col(static_cast<int>(i)).data(), output);
    }
    decided_windows_.clear();
    viterbi_.finish(decided_windows_);
    report(decided_windows_, output);
    output.decided_until = counters_.frames;
}

}  // namespace primctl::segmentation
