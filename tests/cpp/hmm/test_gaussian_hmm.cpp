#include "primctl/hmm/gaussian_hmm.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include <cmath>
#include <functional>

#include "primctl/common/error.hpp"

using namespace primctl;
using namespace primctl::hmm;

namespace {

GaussianHmm two_state_model() {
    GaussianHmm m;
    m.start = Vector(2);
    m.start << 0.6, 0.4;
    m.transition = Matrix(2, 2);
    m.transition << 0.7, 0.3, 0.2, 0.8;
    m.means = RowMatrix(2, 2);
    m.means << 0.0, 1.0, 2.0, -1.0;
    m.variances = RowMatrix(2, 2);
    m.variances << 0.5, 1.0, 2.0, 0.3;
    return m;
}

double log_gauss(const GaussianHmm& m, int k, const RowMatrix& x, Index t) {
    double s = 0;
    for (int d = 0; d < m.dimension(); ++d) {
        const double v = m.variances(k, d), e = x(t, d) - m.means(k, d);
        s += -0.5 * (std::log(2 * M_PI * v) + e * e / v);
    }
    return s;
}

// Brute force over all K^T paths: log P(O) and the best path's log probability.
std::pair<double, double> enumerate_paths(const GaussianHmm& m, const RowMatrix& x) {
    const int K = m.states();
    const Index T = x.rows();
    std::vector<int> path(T, 0);
    double total = 0.0, best = -INFINITY;
    std::function<void(Index)> rec = [&](Index t) {
        if (t == T) {
            double lp = std::log(m.start[path[0]]) + log_gauss(m, path[0], x, 0);
            for (Index u = 1; u < T; ++u) lp += std::log(m.transition(path[u - 1], path[u])) + log_gauss(m, path[u], x, u);
            total += std::exp(lp);
            best = std::max(best, lp);
            return;
        }
        for (int k = 0; k < K; ++k) { path[t] = k; rec(t + 1); }
    };
    rec(0);
    return {std::log(total), best};
}

RowMatrix some_frames(Index T) {
    RowMatrix x(T, 2);
    for (Index t = 0; t < T; ++t) x.row(t) << std::sin(0.7 * t), std::cos(0.3 * t) - 0.5;
    return x;
}

}  // namespace

TEST(GaussianHmm, ForwardMatchesEnumerationOfAllPaths) {
    const GaussianHmm m = two_state_model();
    const RowMatrix x = some_frames(7);
    const auto [log_p, best] = enumerate_paths(m, x);
    EXPECT_NEAR(log_likelihood(m, x), log_p, 1e-10);
    EXPECT_NEAR(viterbi(m, x).log_probability, best, 1e-10);
}

TEST(GaussianHmm, PosteriorsMatchTheMarginalsOfAllPaths) {
    const GaussianHmm m = two_state_model();
    const RowMatrix x = some_frames(6);
    const Index T = x.rows();
    // P(s_t = k, O) summed over every path through k at t, by brute force
    Matrix joint = Matrix::Zero(T, m.states());
    std::vector<int> path(T, 0);
    std::function<void(Index)> rec = [&](Index t) {
        if (t == T) {
            double lp = std::log(m.start[path[0]]) + log_gauss(m, path[0], x, 0);
            for (Index u = 1; u < T; ++u) lp += std::log(m.transition(path[u - 1], path[u])) + log_gauss(m, path[u], x, u);
            for (Index u = 0; u < T; ++u) joint(u, path[u]) += std::exp(lp);
            return;
        }
        for (int k = 0; k < m.states(); ++k) { path[t] = k; rec(t + 1); }
    };
    rec(0);
    Matrix gamma;
    const double log_p = posteriors(m, x, gamma);
    EXPECT_NEAR(log_p, enumerate_paths(m, x).first, 1e-10);
    ASSERT_EQ(gamma.rows(), T);
    for (Index t = 0; t < T; ++t)
        for (int k = 0; k < m.states(); ++k) EXPECT_NEAR(gamma(t, k), joint(t, k) / joint.row(t).sum(), 1e-10);
}

TEST(GaussianHmm, ViterbiPathScoresItsLogProbability) {
    const GaussianHmm m = two_state_model();
    const RowMatrix x = some_frames(9);
    const Decoding d = viterbi(m, x);
    double lp = std::log(m.start[d.states[0]]) + log_gauss(m, d.states[0], x, 0);
    for (Index t = 1; t < x.rows(); ++t)
        lp += std::log(m.transition(d.states[t - 1], d.states[t])) + log_gauss(m, d.states[t], x, t);
    EXPECT_NEAR(lp, d.log_probability, 1e-10);
}

TEST(GaussianHmm, LongSequencesDoNotUnderflow) {
    GaussianHmm m = two_state_model();
    const RowMatrix x = sample(m, 50000, 3);
    const double ll = log_likelihood(m, x);
    EXPECT_TRUE(std::isfinite(ll));
    EXPECT_LT(ll, -1000.0);
    // Far-away frames: every emission underflows in linear space, not in log space.
    RowMatrix far = x.array() + 500.0;
    EXPECT_TRUE(std::isfinite(log_likelihood(m, far)));
}

TEST(GaussianHmm, AStateWhoseEmissionIsNegligibleGetsNoShareOfABarelyPredictedFrame) {
    // State 0 is certain a priori but e^-40000 times less likely to emit these frames than state 1, which starts
    // with a denormal probability: every path goes through state 1 (log P sums its terms alone), and its
    // predictive probability at the first frame is a denormal (the scaled values divide by it).
    GaussianHmm m = two_state_model();
    m.start << 1.0, 1e-310;
    m.variances.row(0) << 1e-4, 1e-4;
    RowMatrix x(2, 2);
    x << 2.0, -1.0, 2.0, -1.0;  // state 1's mean
    Matrix gamma;
    const double expected = std::log(1e-310) + log_gauss(m, 1, x, 0) + std::log(m.transition(1, 1)) +
                            log_gauss(m, 1, x, 1);
    EXPECT_NEAR(posteriors(m, x, gamma), expected, 1e-9);
    EXPECT_NEAR(log_likelihood(m, x), expected, 1e-9);
    ASSERT_EQ(gamma.rows(), 2);
    for (Index t = 0; t < 2; ++t) {
        EXPECT_EQ(gamma(t, 0), 0.0) << t;
        EXPECT_EQ(gamma(t, 1), 1.0) << t;
    }
}

TEST(GaussianHmm, BaumWelchNeverDecreasesTheLikelihood) {
    const GaussianHmm truth = two_state_model();
    const RowMatrix a = sample(truth, 400, 1), b = sample(truth, 250, 2);
    TrainingSettings settings;
    settings.states = 3;
    settings.topology = Topology::kErgodic;
    settings.max_iterations = 25;
    settings.tolerance = 0;
    GaussianHmm start = initial_model({a, b}, settings);
    start.means(0, 0) += 0.5;  // break the symmetry of the uniform start
    const FitResult r = fit({a, b}, settings, &start);
    ASSERT_GE(r.log_likelihoods.size(), 2u);
    for (size_t i = 1; i < r.log_likelihoods.size(); ++i)
        EXPECT_GE(r.log_likelihoods[i], r.log_likelihoods[i - 1] - 1e-7) << "iteration " << i;
    EXPECT_GT(r.log_likelihoods.back(), r.log_likelihoods.front());
}

// One re-estimation gives each state the mean and variance of the data weighted by its posteriors, the
// negligible ones (down to denormal numbers here, where a state is left behind or not yet reached) included.
TEST(GaussianHmm, ReestimatedMeansAndVariancesAreThePosteriorWeightedOnes) {
    RowMatrix x(60, 2);
    for (Index t = 0; t < 60; ++t) x.row(t) << 0.5 * t, 0.5 * std::sin(t / 7.0);
    x += 0.2 * some_frames(60);
    TrainingSettings settings;
    settings.states = 3;
    settings.max_iterations = 1;
    settings.variance_floor = 1e-12;
    const GaussianHmm start = initial_model({x}, settings);
    Matrix gamma;
    posteriors(start, x, gamma);
    ASSERT_TRUE(((gamma.array() > 0) && (gamma.array() < 1e-100)).any()) << "posteriors between 0 and 1e-100";
    ASSERT_TRUE(((gamma.array() > 0) && (gamma.array() < std::numeric_limits<double>::min())).any())
        << "denormal posteriors";
    const GaussianHmm next = fit({x}, settings, &start).model;
    for (int k = 0; k < 3; ++k) {
        const double occupancy = gamma.col(k).sum();
        for (int d = 0; d < 2; ++d) {
            const double mean = gamma.col(k).dot(x.col(d)) / occupancy;
            const double variance = gamma.col(k).dot(x.col(d).cwiseAbs2()) / occupancy - mean * mean;
            EXPECT_NEAR(next.means(k, d), mean, 1e-12) << "state " << k << ", dimension " << d;
            EXPECT_NEAR(next.variances(k, d), variance, 1e-12) << "state " << k << ", dimension " << d;
        }
    }
}

TEST(GaussianHmm, LeftToRightStructureSurvivesTraining) {
    RowMatrix x(90, 1);
    for (Index t = 0; t < 90; ++t) x(t, 0) = t < 30 ? 0.0 : (t < 60 ? 5.0 : 10.0);
    x.col(0) += 0.1 * some_frames(90).col(0);
    TrainingSettings settings;
    settings.states = 3;
    const FitResult r = fit({x}, settings);
    for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) {
            if (k < j || k > j + 1) {
                EXPECT_EQ(r.model.transition(j, k), 0.0) << j << "," << k;
            }
        }
    EXPECT_NEAR(r.model.means(0, 0), 0.0, 0.2);
    EXPECT_NEAR(r.model.means(1, 0), 5.0, 0.2);
    EXPECT_NEAR(r.model.means(2, 0), 10.0, 0.2);
    const Decoding d = viterbi(r.model, x);
    EXPECT_EQ(d.states[10], 0);
    EXPECT_EQ(d.states[45], 1);
    EXPECT_EQ(d.states[80], 2);
}

TEST(GaussianHmm, GenerationHoldsEachStateForItsExpectedDuration) {
    GaussianHmm m;
    m.start = Vector::Unit(3, 0);
    m.transition = Matrix(3, 3);
    m.transition << 0.9, 0.1, 0, 0, 0.75, 0.25, 0, 0, 1;
    m.means = RowMatrix(3, 1);
    m.means << 1, 2, 3;
    m.variances = RowMatrix::Ones(3, 1);
    GenerationSettings raw;
    raw.smoothing = 0;
    const RowMatrix g = generate(m, raw);
    ASSERT_EQ(g.rows(), 10 + 4 + 7);  // 1/(1-0.9), 1/(1-0.75), the absorbing state as long as their mean
    EXPECT_EQ(g(0, 0), 1);
    EXPECT_EQ(g(9, 0), 1);
    EXPECT_EQ(g(10, 0), 2);
    EXPECT_EQ(g(14, 0), 3);
    EXPECT_EQ(g(20, 0), 3);
    const RowMatrix smooth = generate(m, GenerationSettings{});
    ASSERT_EQ(smooth.rows(), g.rows());
    EXPECT_GT(smooth(10, 0), 1.0);
    EXPECT_LT(smooth(10, 0), 2.0);
    for (Index t = 1; t < smooth.rows(); ++t) EXPECT_GE(smooth(t, 0), smooth(t - 1, 0) - 1e-12);
}

TEST(GaussianHmm, GenerationRefusesSmoothingOutOfRangeAndStaysInsideItsFramesForAnyOther) {
    GaussianHmm m;
    m.start = Vector::Unit(2, 0);
    m.transition = Matrix(2, 2);
    m.transition << 0.5, 0.5, 0, 1;
    m.means = RowMatrix(2, 1);
    m.means << 1, 2;
    m.variances = RowMatrix::Ones(2, 1);
    // `primctl generate --smoothing 1e9` (or inf) segfaulted: the filter's radius overflowed int.
    for (double bad : {1e9, std::numeric_limits<double>::infinity(), std::nan(""), -1.0, 1000.5}) {
        GenerationSettings s;
        s.smoothing = bad;
        EXPECT_THROW(generate(m, s), Error) << bad;
    }
    try {
        GenerationSettings s;
        s.smoothing = 1e9;
        generate(m, s);
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "smoothing = 1e+09 is out of range [0, 1000]");
    }
    // A kernel much wider than the 4 generated frames: the mean of them all, everywhere.
    GenerationSettings widest;
    widest.smoothing = 1000;
    const RowMatrix g = generate(m, widest);
    ASSERT_EQ(g.rows(), 4);
    for (Index t = 0; t < g.rows(); ++t) EXPECT_NEAR(g(t, 0), 1.5, 1e-3);
    // The narrowest widths in range filter nothing: `--smoothing 1e-200` generated NaN everywhere (its square
    // is 0, the kernel 0 / 0).
    GenerationSettings none;
    none.smoothing = 0;
    const RowMatrix raw = generate(m, none);
    for (double tiny : {1e-200, 5e-324, 1e-3}) {
        GenerationSettings s;
        s.smoothing = tiny;
        const RowMatrix out = generate(m, s);
        EXPECT_TRUE(out.allFinite()) << tiny;
        EXPECT_EQ(out, raw) << tiny;
    }
}

TEST(GaussianHmm, DistanceIsZeroToItselfSymmetricAndGrowsWithDifference) {
    const GaussianHmm a = two_state_model();
    GaussianHmm b = a, c = a;
    b.means.array() += 0.5;
    c.means.array() += 3.0;
    const RowMatrix xa = sample(a, 300, 4), xb = sample(b, 300, 5), xc = sample(c, 300, 6);
    EXPECT_NEAR(distance(a, {xa}, a, {xa}), 0.0, 1e-12);
    EXPECT_NEAR(distance(a, {xa}, b, {xb}), distance(b, {xb}, a, {xa}), 1e-12);
    EXPECT_GT(distance(a, {xa}, b, {xb}), 0.0);
    EXPECT_GT(distance(a, {xa}, c, {xc}), distance(a, {xa}, b, {xb}));
}

TEST(GaussianHmm, TrainingDataTooLargeForItsSquaresIsRefusedSayingSo) {
    // "variances must be positive and finite", of variances nobody gave
    RowMatrix x = some_frames(40) * 1e200;
    TrainingSettings settings;
    settings.states = 2;
    try {
        fit({x}, settings);
        FAIL() << "expected an error";
    } catch (const Error& e) {
        const std::string message = e.what();
        EXPECT_NE(message.find("the training data's values are too large for an HMM"), std::string::npos) << message;
        EXPECT_NE(message.find("scale them down"), std::string::npos) << message;
    }
}

TEST(GaussianHmm, DistanceNamesWhichModelsDataIsEmptyAndModelsOfTwoDimensions) {
    // The first model's data empty was "the second model's data is empty"; models of 2 and 3 dimensions were
    // "sequence has 3 values per frame, the model 2", of one sequence.
    const GaussianHmm a = two_state_model();
    const RowMatrix x = sample(a, 50, 4), none(0, 2);
    for (const bool first : {true, false}) {
        try {
            first ? distance(a, {none}, a, {x}) : distance(a, {x}, a, {none, none});
            ADD_FAILURE() << "accepted";
        } catch (const Error& e) {
            const std::string which = first ? "first" : "second";
            EXPECT_NE(std::string(e.what()).find("the " + which + " model's data has no frames"), std::string::npos)
                << e.what();
        }
    }
    GaussianHmm wide = a;
    wide.means = RowMatrix::Zero(2, 3);
    wide.variances = RowMatrix::Ones(2, 3);
    try {
        distance(a, {x}, wide, {RowMatrix::Zero(5, 3)});
        ADD_FAILURE() << "accepted";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("the models have 2 and 3 output dimensions"), std::string::npos)
            << e.what();
    }
}

TEST(GaussianHmm, InvalidModelsAndDataAreRefused) {
    GaussianHmm m = two_state_model();
    m.variances(1, 0) = 0.0;
    EXPECT_THROW(m.validate(), Error);
    const GaussianHmm good = two_state_model();
    RowMatrix wrong(5, 3);
    wrong.setZero();
    try {
        log_likelihood(good, wrong);
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("sequence has 3 values per frame, the model 2"), std::string::npos);
    }
    // A non-finite value anywhere is refused, by every entry point, naming its frame
    const double kinds[] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                            -std::numeric_limits<double>::infinity()};
    for (const double bad : kinds) {
        RowMatrix x = some_frames(20);
        x(13, 1) = bad;
        Matrix gamma;
        TrainingSettings settings;
        settings.states = 2;
        for (const auto& call : std::vector<std::function<void()>>{
                 [&] { log_likelihood(good, x); }, [&] { posteriors(good, x, gamma); }, [&] { viterbi(good, x); },
                 [&] { fit({x}, settings, &good); }, [&] { distance(good, {x}, good, {some_frames(5)}); }}) {
            try {
                call();
                ADD_FAILURE() << "accepted " << bad;
            } catch (const Error& e) {
                EXPECT_NE(std::string(e.what()).find("non-finite values (frame 13)"), std::string::npos) << e.what();
            }
        }
    }
}
