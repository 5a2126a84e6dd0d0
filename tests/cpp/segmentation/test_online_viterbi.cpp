#include "primctl/segmentation/online_viterbi.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "primctl/common/error.hpp"
#include "primctl/segmentation/window_distances.hpp"
#include "reference/batch_viterbi.hpp"
#include "reference/naive_kde.hpp"

using namespace primctl;
using namespace primctl::segmentation;

namespace {

// Points from a few regimes (means) with noise, so that the optimal path has real switches.
Matrix regime_points(int dimension, int n, int regime_length, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 0.4);
    std::uniform_real_distribution<double> mean(-2.0, 2.0);
    Matrix points(dimension, n);
    Vector centre(dimension);
    for (int i = 0; i < n; ++i) {
        if (i % regime_length == 0)
            for (int d = 0; d < dimension; ++d) centre[d] = mean(rng);
        for (int d = 0; d < dimension; ++d) points(d, i) = centre[d] + noise(rng);
    }
    return points;
}

// Streams the points through the distances and the Viterbi; after_step() runs after every Viterbi step.
template <typename AfterStep>
void feed(const Matrix& points, WindowDistances& distances, OnlineViterbi& viterbi, std::vector<Index>& decided,
          AfterStep after_step) {
    std::vector<double> d(distances.settings().kept_windows);
    for (Index t = 0; t < points.cols(); ++t) {
        distances.push(points.col(t).data());
        if (distances.available() == 0) continue;
        distances.distances(d.data());
        viterbi.step(d.data(), distances.available(), decided);
        after_step();
    }
}

void feed(const Matrix& points, WindowDistances& distances, OnlineViterbi& viterbi, std::vector<Index>& decided) {
    feed(points, distances, viterbi, decided, [] {});
}

struct BothRuns {
    std::vector<Index> online;
    std::vector<Index> batch;
    Index forced = 0;
};

BothRuns run_both(int dimension, int W, int N, double sigma, double C, int n, int regime, unsigned seed, int lag) {
    const Matrix points = regime_points(dimension, n, regime, seed);
    WindowDistances distances({dimension, W, N, sigma});
    OnlineViterbi viterbi({N, C, lag});
    BothRuns run;
    feed(points, distances, viterbi, run.online);
    viterbi.finish(run.online);
    run.forced = viterbi.forced_decisions();
    const Index T = n - W + 1;
    run.batch = reference::batch_viterbi(T, N, C, [&](Index s, Index t) {
        return reference::normalised_distance(points, s + W - 1, t + W - 1, W, sigma);
    });
    return run;
}

}  // namespace

TEST(OnlineViterbi, MatchesBatchWhenLagCoversSequence) {
    for (unsigned seed = 1; seed <= 6; ++seed) {
        const BothRuns run = run_both(2, 6, 15, 0.6, 0.3, 160, 25, seed, 100000);
        EXPECT_EQ(run.online, run.batch) << "seed " << seed;
        EXPECT_FALSE(run.batch.empty()) << "seed " << seed << ": the data should have switches";
        EXPECT_EQ(run.forced, 0);
    }
}

TEST(OnlineViterbi, MatchesBatchWithManyCheapSwitches) {
    for (unsigned seed = 7; seed <= 10; ++seed) {
        const BothRuns run = run_both(3, 4, 10, 0.4, 0.02, 140, 9, seed, 100000);
        EXPECT_EQ(run.online, run.batch) << "seed " << seed;
        EXPECT_GT(run.batch.size(), 3u);
    }
}

TEST(OnlineViterbi, DecidesSwitchesLongBeforeTheEndOfTheStream) {
    // With regimes of 40 windows the paths meet soon after each switch: decisions must not wait for finish().
    const int N = 30;
    const Matrix points = regime_points(2, 600, 40, 11);
    WindowDistances distances({2, 8, N, 0.6});
    OnlineViterbi viterbi({N, 0.5, 100000});
    std::vector<Index> decided;
    Index worst_delay = 0;
    size_t seen = 0;
    feed(points, distances, viterbi, decided, [&] {
        for (; seen < decided.size(); ++seen) worst_delay = std::max(worst_delay, viterbi.windows_seen() - 1 - decided[seen]);
    });
    EXPECT_GE(decided.size(), 8u);
    EXPECT_LT(worst_delay, 3 * N);
}

TEST(OnlineViterbi, ForcedDecisionsKeepMemoryBoundedAndSwitchesIncreasing) {
    const int N = 20;
    const int lag = 15;
    const Matrix points = regime_points(2, 3000, 7, 12);
    WindowDistances distances({2, 3, N, 0.3});
    OnlineViterbi viterbi({N, 0.01, lag});
    std::vector<Index> decided;
    int most_nodes = 0;
    Index worst_undecided = 0;
    feed(points, distances, viterbi, decided, [&] {
        most_nodes = std::max(most_nodes, viterbi.live_nodes());
        worst_undecided = std::max(worst_undecided, viterbi.windows_seen() - 1 - viterbi.decided_until());
    });
    EXPECT_LE(worst_undecided, lag + 2);
    viterbi.finish(decided);
    for (size_t i = 1; i < decided.size(); ++i) ASSERT_LT(decided[i - 1], decided[i]);
    EXPECT_LE(most_nodes, 8 * (N + 1) + 16);
}

TEST(OnlineViterbi, RejectsWrongNumberOfDistances) {
    OnlineViterbi viterbi({5, 1.0, 10});
    std::vector<Index> decided;
    const double d[3] = {0, 0, 0};
    EXPECT_THROW(viterbi.step(d, 2, decided), primctl::Error);
}

TEST(OnlineViterbi, LongMotionIsNotCutWhenItsStateExpires) {
    // One stationary regime lasting 200 times the kept set: the state a path sits in expires every N windows,
    // which must not cut the motion every N windows.
    const int N = 10;
    const int n = 2000;
    const Matrix points = regime_points(2, n, 100000, 13);
    WindowDistances distances({2, 20, N, 0.8});
    OnlineViterbi viterbi({N, 1.0, 100000});
    std::vector<Index> decided;
    feed(points, distances, viterbi, decided);
    viterbi.finish(decided);
    // Noise alone may justify a switch now and then, but not one every N windows (that would be ~200).
    EXPECT_LT(decided.size(), 10u) << decided.size() << " boundaries in a single regime";
}
