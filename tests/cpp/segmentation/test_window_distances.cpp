#include "primctl/segmentation/window_distances.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "primctl/common/error.hpp"
#include "reference/naive_kde.hpp"

using namespace primctl;
using namespace primctl::segmentation;

namespace {

Matrix random_walk(int dimension, int n, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> step(0.0, 0.3);
    Matrix points(dimension, n);
    Vector x = Vector::Zero(dimension);
    for (int i = 0; i < n; ++i) {
        for (int d = 0; d < dimension; ++d) x[d] += step(rng);
        points.col(i) = x;
    }
    return points;
}

void expect_matches_naive(int dimension, int W, int N, double sigma, int n, unsigned seed) {
    const Matrix points = random_walk(dimension, n, seed);
    WindowDistances distances({dimension, W, N, sigma});
    std::vector<double> fast(N);
    double worst = 0.0;
    for (int t = 0; t < n; ++t) {
        distances.push(points.col(t).data());
        if (t < W - 1) {
            EXPECT_EQ(distances.available(), 0);
            continue;
        }
        const int count = distances.available();
        ASSERT_EQ(count, std::min(N, t - W + 2));
        distances.distances(fast.data());
        for (int L = 0; L < count; ++L) {
            const double naive = reference::normalised_distance(points, t, t - L, W, sigma);
            const double fast_sum = distances.block_sum(L);
            const double naive_sum = reference::block_sum(points, t, t - L, W, sigma);
            ASSERT_NEAR(fast_sum, naive_sum, 1e-9 * std::max(1.0, std::abs(naive_sum))) << "t=" << t << " L=" << L;
            const double error = std::abs(fast[L] - naive) / std::max(naive, 1e-6);
            worst = std::max(worst, error);
            ASSERT_LT(error, 1e-9) << "t=" << t << " L=" << L << " fast=" << fast[L] << " naive=" << naive;
        }
    }
    EXPECT_LT(worst, 1e-9);
}

}  // namespace

TEST(WindowDistances, MatchesNaiveDistancesOnRandomWalk) { expect_matches_naive(3, 5, 7, 0.8, 80, 1); }

TEST(WindowDistances, MatchesNaiveWhenWindowsAreLongerThanTheKeptSet) { expect_matches_naive(2, 12, 4, 0.5, 90, 2); }

TEST(WindowDistances, MatchesNaiveWithSingleKeptWindow) { expect_matches_naive(4, 3, 1, 1.5, 40, 3); }

TEST(WindowDistances, MatchesNaiveAfterTheRingWrapsManyTimes) { expect_matches_naive(5, 6, 9, 0.7, 400, 4); }

TEST(WindowDistances, DistanceToItselfIsZeroAndToDisjointRegionsNearTwo) {
    const int W = 4;
    WindowDistances distances({1, W, 8, 0.01});
    std::vector<double> d(8);
    for (int t = 0; t < 8; ++t) {
        const double value = t < 4 ? 0.0 : 100.0;  // two far apart clusters, all points of a cluster equal
        distances.push(&value);
    }
    distances.distances(d.data());
    EXPECT_NEAR(d[0], 0.0, 1e-12);
    // Window 6 holds one zero and three hundreds: (S_77 - 2 S_76 + S_66) / W^2 = (16 - 24 + 10) / 16.
    EXPECT_NEAR(d[1], 0.125, 1e-12);
    EXPECT_NEAR(d[4], 2.0, 1e-12);  // window 3 is all zeros, window 7 all hundreds
}

TEST(WindowDistances, RejectsInvalidSettingsWithTheOffendingValue) {
    try {
        WindowDistances({3, 1, 5, 1.0});
        FAIL() << "expected an error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("window_length must be >= 2, got 1"), std::string::npos) << e.what();
    }
    EXPECT_THROW(WindowDistances({3, 5, 0, 1.0}), Error);
    EXPECT_THROW(WindowDistances({3, 5, 5, -1.0}), Error);
}
