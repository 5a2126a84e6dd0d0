#include "primctl/hmm/exemplar_generation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <random>

#include "primctl/common/error.hpp"

using namespace primctl;
using namespace primctl::hmm;

namespace {

RowMatrix random_sequence(std::mt19937_64& rng, Index frames, Index width) {
    std::normal_distribution<double> normal(0.0, 1.0);
    RowMatrix x(frames, width);
    for (Index t = 0; t < frames; ++t)
        for (Index d = 0; d < width; ++d) x(t, d) = normal(rng);
    return x;
}

// The slow reference: every monotone alignment from (0, 0) to (n-1, m-1) with steps (1,0), (0,1), (1,1)
// enumerated; the cheapest one's sum divided by its number of pairs.
double dtw_by_enumeration(const RowMatrix& a, const RowMatrix& b) {
    double best = std::numeric_limits<double>::infinity(), best_mean = best;
    std::function<void(Index, Index, double, Index)> walk = [&](Index i, Index j, double sum, Index pairs) {
        sum += (a.row(i) - b.row(j)).norm();
        ++pairs;
        if (i == a.rows() - 1 && j == b.rows() - 1) {
            if (sum < best) {
                best = sum;
                best_mean = sum / pairs;
            }
            return;
        }
        if (i + 1 < a.rows()) walk(i + 1, j, sum, pairs);
        if (j + 1 < b.rows()) walk(i, j + 1, sum, pairs);
        if (i + 1 < a.rows() && j + 1 < b.rows()) walk(i + 1, j + 1, sum, pairs);
    };
    walk(0, 0, 0.0, 0);
    return best_mean;
}

// A left-to-right model of three states whose means are those of the thirds of `x`, each third's length its
// expected duration.
GaussianHmm three_state_model(const RowMatrix& x) {
    TrainingSettings settings;
    settings.states = 3;
    return initial_model({x}, settings);
}

RowMatrix ramp(Index frames, double slope) {
    RowMatrix x(frames, 2);
    for (Index t = 0; t < frames; ++t) x.row(t) << slope * t, std::sin(0.3 * t);
    return x;
}

}  // namespace

TEST(Dtw, IsZeroForASequenceAndItsTimeStretchedCopy) {
    std::mt19937_64 rng(1);
    const RowMatrix x = random_sequence(rng, 12, 3);
    RowMatrix stretched(24, 3);
    for (Index t = 0; t < 12; ++t) stretched.row(2 * t) = stretched.row(2 * t + 1) = x.row(t);
    EXPECT_DOUBLE_EQ(dtw_distance(x, x), 0.0);
    EXPECT_NEAR(dtw_distance(x, stretched), 0.0, 1e-12);
    EXPECT_GT(dtw_distance(x, random_sequence(rng, 12, 3)), 0.1);
}

TEST(Dtw, MatchesEnumerationOfEveryAlignment) {
    std::mt19937_64 rng(7);
    for (int trial = 0; trial < 30; ++trial) {
        const RowMatrix a = random_sequence(rng, 1 + trial % 5, 2), b = random_sequence(rng, 1 + trial % 4, 2);
        EXPECT_NEAR(dtw_distance(a, b), dtw_by_enumeration(a, b), 1e-12) << "trial " << trial;
        EXPECT_NEAR(dtw_distance(a, b), dtw_distance(b, a), 1e-12) << "trial " << trial;
    }
}

TEST(Dtw, RefusesEmptyOrDifferentWidths) {
    const RowMatrix a = RowMatrix::Zero(3, 2), empty(0, 2), wide = RowMatrix::Zero(3, 4);
    EXPECT_THROW(dtw_distance(a, empty), Error);
    EXPECT_THROW(dtw_distance(a, wide), Error);
}

TEST(MedoidExemplar, IsTheOneBetweenTheOthers) {
    const RowMatrix slow = ramp(30, 0.5), middle = ramp(30, 1.0), fast = ramp(30, 1.5);
    EXPECT_EQ(medoid_exemplar({slow, middle, fast}), 1);
    EXPECT_EQ(medoid_exemplar({middle}), 0);
    EXPECT_THROW(medoid_exemplar({}), Error);
}

TEST(ExemplarGeneration, OneExemplarComesBackAsItIs) {
    // One exemplar: every state's mean duration is its own run, so the warp is the identity.
    const RowMatrix x = ramp(30, 1.0);
    const GaussianHmm model = three_state_model(x);
    GenerationSettings settings;
    settings.smoothing = 0;
    const ExemplarGeneration g = generate_from_exemplars(model, {x}, 0, nullptr, settings);
    ASSERT_EQ(g.frames.rows(), x.rows());
    EXPECT_LT((g.frames - x).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(g.carried.cols(), 0);
    // Values carried at the same rate come back as they are too.
    const ConstSequence carried(x);
    const ExemplarGeneration with = generate_from_exemplars(model, {x}, 0, &carried, settings);
    EXPECT_LT((with.carried - x).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(static_cast<Index>(g.states.size()), x.rows());
    EXPECT_EQ(g.states.front(), 0);
    EXPECT_EQ(g.states.back(), 2);
}

TEST(ExemplarGeneration, TakesTheExemplarsMedianLengthAndCarriesValuesAlike) {
    // Exemplars of 20, 30 and 40 frames of one motion: the shortest, taken as the medoid, is warped to 30.
    const RowMatrix short_one(ramp(20, 1.5)), middle(ramp(30, 1.0)), long_one(ramp(40, 0.75));
    const GaussianHmm model = three_state_model(ramp(30, 1.0));
    GenerationSettings settings;
    settings.smoothing = 0;
    // The carried values at twice the medoid's rate: its own first feature, sampled at each half frame's centre.
    const Index rows = 2 * short_one.rows();
    RowMatrix carried(rows, 1);
    for (Index r = 0; r < rows; ++r) carried(r, 0) = 1.5 * ((r + 0.5) / 2.0 - 0.5);
    const ConstSequence carried_view(carried);
    const ExemplarGeneration g = generate_from_exemplars(model, {short_one, middle, long_one}, 0, &carried_view,
                                                         settings);
    EXPECT_NEAR(static_cast<double>(g.frames.rows()), 30.0, 1.0);
    // The same motion, slowed: it still goes from the medoid's first value to its last, monotonically.
    EXPECT_NEAR(g.frames(0, 0), short_one(0, 0), 1.0);
    EXPECT_NEAR(g.frames(g.frames.rows() - 1, 0), short_one(19, 0), 1.0);
    for (Index t = 1; t < g.frames.rows(); ++t) EXPECT_GE(g.frames(t, 0), g.frames(t - 1, 0) - 1e-12);
    // The carried values follow the medoid's warp: its first feature, from its first value to its last.
    ASSERT_EQ(g.carried.cols(), 1);
    ASSERT_EQ(g.carried.rows(), g.frames.rows());
    EXPECT_NEAR(g.carried(0, 0), short_one(0, 0), 1.0);
    EXPECT_NEAR(g.carried(g.carried.rows() - 1, 0), short_one(19, 0), 1.0);
    for (Index t = 1; t < g.carried.rows(); ++t) EXPECT_GT(g.carried(t, 0), g.carried(t - 1, 0));
}

TEST(ExemplarGeneration, KeepsTheMotionWhereStateMeansHoldStill) {
    // The state means of a fast sine are three poses held; the medoid keeps its movement: its DTW distance to the
    // exemplars is far below that of generate().
    RowMatrix x(60, 1), y(60, 1);
    for (Index t = 0; t < 60; ++t) {
        x(t, 0) = std::sin(0.5 * t);
        y(t, 0) = std::sin(0.5 * t + 0.1);
    }
    const GaussianHmm model = three_state_model(x);
    const ExemplarGeneration g = generate_from_exemplars(model, {x, y}, medoid_exemplar({x, y}));
    const RowMatrix means = generate(model);
    EXPECT_LT(dtw_distance(g.frames, x) * 2, dtw_distance(means, x));
}

TEST(ExemplarGeneration, RefusesBadInput) {
    const RowMatrix x = ramp(30, 1.0);
    const GaussianHmm model = three_state_model(x);
    EXPECT_THROW(generate_from_exemplars(model, {}, 0), Error);
    EXPECT_THROW(generate_from_exemplars(model, {x}, 1), Error);
    const RowMatrix wrong = RowMatrix::Zero(10, 5), empty(0, 1);
    EXPECT_THROW(generate_from_exemplars(model, {wrong}, 0), Error);
    const ConstSequence empty_view(empty);
    EXPECT_THROW(generate_from_exemplars(model, {x}, 0, &empty_view), Error);
}

TEST(Dtw, AlignmentPathIsMonotoneFromFirstToLastAndGivesTheDistance) {
    std::mt19937_64 rng(11);
    const RowMatrix a = random_sequence(rng, 9, 2), b = random_sequence(rng, 14, 2);
    const DtwAlignment alignment = dtw_alignment(a, b);
    ASSERT_FALSE(alignment.path.empty());
    EXPECT_EQ(alignment.path.front(), std::make_pair(Index{0}, Index{0}));
    EXPECT_EQ(alignment.path.back(), std::make_pair(Index{8}, Index{13}));
    double sum = 0.0;
    for (size_t k = 0; k < alignment.path.size(); ++k) {
        const auto [i, j] = alignment.path[k];
        sum += (a.row(i) - b.row(j)).norm();
        if (k == 0) continue;
        const auto [pi, pj] = alignment.path[k - 1];
        EXPECT_TRUE((i - pi == 1 || i == pi) && (j - pj == 1 || j == pj) && (i != pi || j != pj));
    }
    EXPECT_NEAR(sum / alignment.path.size(), alignment.distance, 1e-12);
    EXPECT_DOUBLE_EQ(alignment.distance, dtw_distance(a, b));
}

TEST(ExemplarGeneration, AveragingRecoversTheMotionUnderTheNoise) {
    // Six noisy copies of one motion: their average (DBA) is closer to the clean motion than the medoid alone.
    std::mt19937_64 rng(5);
    std::normal_distribution<double> noise(0.0, 0.3);
    RowMatrix clean(40, 2);
    for (Index t = 0; t < 40; ++t) clean.row(t) << std::sin(0.2 * t), std::cos(0.2 * t);
    std::vector<RowMatrix> copies;
    for (int k = 0; k < 6; ++k) {
        RowMatrix x = clean;
        for (Index t = 0; t < 40; ++t) x.row(t) += Eigen::RowVector2d(noise(rng), noise(rng));
        copies.push_back(x);
    }
    const GaussianHmm model = three_state_model(clean);
    GenerationSettings settings;
    settings.smoothing = 0;
    const std::vector<ConstSequence> all(copies.begin(), copies.end());
    const int medoid = medoid_exemplar(all);
    const ExemplarGeneration alone = generate_from_exemplars(model, {all[medoid]}, 0, nullptr, settings);
    const ExemplarGeneration averaged = generate_from_exemplars(model, all, medoid, nullptr, settings);
    EXPECT_LT(dtw_distance(averaged.frames, clean), 0.7 * dtw_distance(alone.frames, clean));
}
