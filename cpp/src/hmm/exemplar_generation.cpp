#include "primctl/hmm/exemplar_generation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "primctl/common/error.hpp"
#include "primctl/common/statistics.hpp"

namespace primctl::hmm {

namespace {

// Row `position` (fractional, clamped to the rows) of `values`, linearly interpolated.
Eigen::RowVectorXd interpolated_row(const ConstSequence& values, double position) {
    const Index last = values.rows() - 1;
    position = std::clamp(position, 0.0, static_cast<double>(last));
    const Index below = static_cast<Index>(std::floor(position));
    const Index above = std::min(below + 1, last);
    const double weight = position - static_cast<double>(below);
    return (1.0 - weight) * values.row(below) + weight * values.row(above);
}

struct Run {
    int state;
    Index first, length;
};

std::vector<Run> runs_of(const std::vector<int>& states) {
    std::vector<Run> runs;
    for (size_t t = 0; t < states.size(); ++t) {
        if (runs.empty() || runs.back().state != states[t])
            runs.push_back({states[t], static_cast<Index>(t), 0});
        ++runs.back().length;
    }
    return runs;
}

}  // namespace

DtwAlignment dtw_alignment(const ConstSequence& a, const ConstSequence& b) {
    require(a.rows() > 0 && b.rows() > 0, "DTW needs two sequences of at least one frame, got ", a.rows(), " and ",
            b.rows(), " frames");
    require(a.cols() == b.cols(), "DTW needs sequences of the same width, got ", a.cols(), " and ", b.cols());
    const Index n = a.rows(), m = b.rows();
    // cost(i, j): the cheapest sum of distances of an alignment of a[0..i] with b[0..j].
    Matrix cost(n, m);
    for (Index i = 0; i < n; ++i)
        for (Index j = 0; j < m; ++j) {
            double best = (i == 0 && j == 0) ? 0.0 : std::numeric_limits<double>::infinity();
            if (i > 0 && j > 0) best = std::min(best, cost(i - 1, j - 1));
            if (i > 0) best = std::min(best, cost(i - 1, j));
            if (j > 0) best = std::min(best, cost(i, j - 1));
            cost(i, j) = best + (a.row(i) - b.row(j)).norm();
        }
    // Back from the end along the cheapest predecessors (the diagonal first among equals).
    DtwAlignment out;
    Index i = n - 1, j = m - 1;
    out.path.emplace_back(i, j);
    while (i > 0 || j > 0) {
        if (i > 0 && j > 0 && cost(i - 1, j - 1) <= cost(i - 1, j) && cost(i - 1, j - 1) <= cost(i, j - 1)) {
            --i;
            --j;
        } else if (i > 0 && (j == 0 || cost(i - 1, j) <= cost(i, j - 1))) {
            --i;
        } else {
            --j;
        }
        out.path.emplace_back(i, j);
    }
    std::reverse(out.path.begin(), out.path.end());
    out.distance = cost(n - 1, m - 1) / static_cast<double>(out.path.size());
    return out;
}

double dtw_distance(const ConstSequence& a, const ConstSequence& b) { return dtw_alignment(a, b).distance; }

int medoid_exemplar(const std::vector<ConstSequence>& exemplars) {
    require(!exemplars.empty(), "the medoid of no exemplar was asked for");
    const size_t n = exemplars.size();
    std::vector<double> sums(n, 0.0);
    for (size_t i = 0; i < n; ++i)
        for (size_t j = i + 1; j < n; ++j) {
            const double d = dtw_distance(exemplars[i], exemplars[j]);
            sums[i] += d;
            sums[j] += d;
        }
    return static_cast<int>(std::min_element(sums.begin(), sums.end()) - sums.begin());
}

ExemplarGeneration generate_from_exemplars(const GaussianHmm& model, const std::vector<ConstSequence>& exemplars,
                                           int medoid, const ConstSequence* carried,
                                           const GenerationSettings& settings) {
    model.validate();
    validate(settings);
    require(!exemplars.empty(), "generation from exemplars needs at least one exemplar");
    require(medoid >= 0 && medoid < static_cast<int>(exemplars.size()), "medoid must be an exemplar's index in 0..",
            exemplars.size() - 1, ", got ", medoid);
    for (size_t i = 0; i < exemplars.size(); ++i)
        require(exemplars[i].rows() > 0 && exemplars[i].cols() == model.dimension(), "exemplar ", i, " has ",
                exemplars[i].rows(), " frames of ", exemplars[i].cols(), " values; the model needs frames of ",
                model.dimension());
    if (carried != nullptr)
        require(carried->rows() > 0, "the carried values need at least one row, got 0");

    // Each state's mean duration over every run of it in the exemplars' most likely paths.
    const int K = model.states();
    std::vector<double> total(static_cast<size_t>(K), 0.0);
    std::vector<int> count(static_cast<size_t>(K), 0);
    std::vector<Run> medoid_runs;
    for (size_t i = 0; i < exemplars.size(); ++i) {
        const std::vector<Run> runs = runs_of(viterbi(model, exemplars[i]).states);
        for (const Run& run : runs) {
            total[static_cast<size_t>(run.state)] += static_cast<double>(run.length);
            ++count[static_cast<size_t>(run.state)];
        }
        if (static_cast<int>(i) == medoid) medoid_runs = runs;
    }

    // Each run of the medoid gets its state's mean duration, all scaled so that the motion lasts the exemplars'
    // median length: a primitive's exemplars often cover different parts of its model (one ends in the first
    // state, another passes it in a frame), so the medoid's states alone can sum to a fraction of a typical
    // exemplar, or to many.
    std::vector<double> lengths;
    for (const ConstSequence& e : exemplars) lengths.push_back(static_cast<double>(e.rows()));
    double planned = 0.0;
    for (const Run& run : medoid_runs)
        planned += total[static_cast<size_t>(run.state)] / count[static_cast<size_t>(run.state)];
    const double scale = median(lengths) / planned;

    // The time map: each generated frame's (fractional) frame of the medoid.
    std::vector<double> source;
    std::vector<int> states;
    double wanted = 0.0;  // the frames the runs so far should have had: rounding is carried over
    for (const Run& run : medoid_runs) {
        const size_t k = static_cast<size_t>(run.state);
        wanted += scale * total[k] / count[k];
        const Index length = std::max<Index>(1, std::llround(wanted) - static_cast<Index>(source.size()));
        for (Index f = 0; f < length && static_cast<int>(source.size()) < settings.max_length; ++f) {
            const double centre = (static_cast<double>(f) + 0.5) * static_cast<double>(run.length) / length - 0.5;
            source.push_back(static_cast<double>(run.first) + centre);
            states.push_back(run.state);
        }
    }

    const ConstSequence& exemplar = exemplars[static_cast<size_t>(medoid)];
    const Index T = static_cast<Index>(source.size());
    ExemplarGeneration out;
    out.medoid = medoid;
    out.states = std::move(states);
    RowMatrix frames(T, exemplar.cols());
    RowMatrix carried_out(T, carried != nullptr ? carried->cols() : 0);
    const double carried_per_frame = carried != nullptr ? static_cast<double>(carried->rows()) / exemplar.rows() : 0;
    for (Index t = 0; t < T; ++t) {
        const double at = source[static_cast<size_t>(t)];
        frames.row(t) = interpolated_row(exemplar, at);
        if (carried != nullptr) {
            // Frame centres again: frame `at` spans [at, at + 1) of the medoid's frames.
            carried_out.row(t) = interpolated_row(*carried, (at + 0.5) * carried_per_frame - 0.5);
        }
    }
    // DTW barycenter averaging (Petitjean, Ketterlin & Gancarski 2011, "A global averaging method for dynamic
    // time warping"): every exemplar aligned to the warped medoid by DTW, each frame replaced by the mean of the
    // exemplars' frames aligned to it; repeated, it converges in a few rounds. The timing stays the medoid's
    // warped one; the poses become the exemplars' common ones, not one exemplar's.
    constexpr int kAveragingRounds = 5;
    for (int round = 0; round < kAveragingRounds && exemplars.size() > 1; ++round) {
        RowMatrix sum = RowMatrix::Zero(T, frames.cols());
        std::vector<int> aligned(static_cast<size_t>(T), 0);
        for (const ConstSequence& other : exemplars)
            for (const auto& [t, u] : dtw_alignment(frames, other).path) {
                sum.row(t) += other.row(u);
                ++aligned[static_cast<size_t>(t)];
            }
        for (Index t = 0; t < T; ++t) frames.row(t) = sum.row(t) / aligned[static_cast<size_t>(t)];
    }
    out.frames = low_pass(frames, settings.smoothing);
    out.carried = carried != nullptr ? low_pass(carried_out, settings.smoothing) : carried_out;
    return out;
}

}  // namespace primctl::hmm
