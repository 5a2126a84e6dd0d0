#include "primctl/segmentation/preprocessor.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "primctl/common/error.hpp"

using namespace primctl;
using namespace primctl::segmentation;

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}

TEST(Preprocessor, AveragesBlocksOfSelectedScaledChannels) {
    Preprocessor p({3, {2, 0}, {10.0, -1.0}, 2, InvalidFramePolicy::kSkip});
    StepStatus status;
    const double a[3] = {1, 100, 2}, b[3] = {3, 100, 4};
    EXPECT_FALSE(p.step(a, 3, status));
    ASSERT_TRUE(p.step(b, 3, status));
    EXPECT_DOUBLE_EQ(p.processed()[0], 30.0);   // (2 + 4) / 2 * 10
    EXPECT_DOUBLE_EQ(p.processed()[1], -2.0);   // (1 + 3) / 2 * -1
    EXPECT_EQ(p.source_frame(), 0);
    EXPECT_EQ(p.output_width(), 2);
}

TEST(Preprocessor, SkipPolicyLeavesInvalidFramesOutOfTheBlock) {
    Preprocessor p({1, {}, {}, 3, InvalidFramePolicy::kSkip});
    StepStatus status;
    const double values[3] = {1.0, kNaN, 5.0};
    EXPECT_FALSE(p.step(&values[0], 1, status));
    EXPECT_FALSE(p.step(&values[1], 1, status));
    EXPECT_EQ(status, StepStatus::kInvalidSkipped);
    ASSERT_TRUE(p.step(&values[2], 1, status));
    EXPECT_DOUBLE_EQ(p.processed()[0], 3.0);
    EXPECT_EQ(p.invalid_frames(), 1);
}

TEST(Preprocessor, ABlockOfOnlyInvalidFramesGivesNoFrame) {
    Preprocessor p({1, {}, {}, 2, InvalidFramePolicy::kSkip});
    StepStatus status;
    const double bad = kNaN, good = 2.0;
    EXPECT_FALSE(p.step(&bad, 1, status));
    EXPECT_FALSE(p.step(&bad, 1, status));
    EXPECT_FALSE(p.step(&good, 1, status));
    ASSERT_TRUE(p.step(&good, 1, status));
    EXPECT_EQ(p.source_frame(), 2);
}

TEST(Preprocessor, HoldPolicyRepeatsLastValidFrameButNotBeforeTheFirst) {
    Preprocessor p({1, {}, {}, 1, InvalidFramePolicy::kHold});
    StepStatus status;
    const double bad = std::numeric_limits<double>::infinity(), good = 7.0;
    EXPECT_FALSE(p.step(&bad, 1, status));  // nothing to hold yet
    EXPECT_EQ(status, StepStatus::kInvalidSkipped);
    EXPECT_TRUE(p.step(&good, 1, status));
    ASSERT_TRUE(p.step(&bad, 1, status));
    EXPECT_EQ(status, StepStatus::kInvalidHeld);
    EXPECT_DOUBLE_EQ(p.processed()[0], 7.0);
    EXPECT_EQ(p.invalid_frames(), 2);
}

TEST(Preprocessor, RejectsChannelsOutsideTheFrame) {
    EXPECT_THROW(Preprocessor({3, {0, 3}, {}, 1, InvalidFramePolicy::kSkip}), Error);
    EXPECT_THROW(Preprocessor({3, {0}, {1.0, 2.0}, 1, InvalidFramePolicy::kSkip}), Error);
    EXPECT_THROW(Preprocessor({0, {}, {}, 1, InvalidFramePolicy::kSkip}), Error);
}

namespace {

// The preprocessor as it was for whole ratios: blocks of `block` frames, the plain mean of those that count.
std::vector<std::vector<double>> block_means(const RowMatrix& x, int block, InvalidFramePolicy policy,
                                             std::vector<Index>& sources) {
    std::vector<std::vector<double>> out;
    Eigen::RowVectorXd sum = Eigen::RowVectorXd::Zero(x.cols()), last = sum;
    bool have_last = false;
    int in_block = 0, counted = 0;
    Index first = 0;
    for (Index i = 0; i < x.rows(); ++i) {
        if (in_block == 0) first = i;
        ++in_block;
        if (x.row(i).allFinite()) {
            sum += x.row(i);
            last = x.row(i);
            have_last = true;
            ++counted;
        } else if (policy == InvalidFramePolicy::kHold && have_last) {
            sum += last;
            ++counted;
        }
        if (in_block < block) continue;
        if (counted > 0) {
            const Eigen::RowVectorXd mean = sum / double(counted);
            out.emplace_back(mean.data(), mean.data() + mean.size());
            sources.push_back(first);
        }
        sum.setZero();
        in_block = counted = 0;
    }
    return out;
}

struct Processed {
    std::vector<std::vector<double>> values;
    std::vector<Index> sources, completed_at;
};

Processed preprocess(const RowMatrix& x, double downsample, InvalidFramePolicy policy = InvalidFramePolicy::kSkip) {
    Preprocessor p({static_cast<int>(x.cols()), {}, {}, downsample, policy});
    Processed run;
    StepStatus status;
    for (Index i = 0; i < x.rows(); ++i) {
        const int completed = p.step(x.row(i).data(), static_cast<int>(x.cols()), status);
        EXPECT_LE(completed, p.max_completed());
        for (int j = 0; j < completed; ++j) {
            run.values.emplace_back(p.processed(j).data(), p.processed(j).data() + p.processed(j).size());
            run.sources.push_back(p.source_frame(j));
            run.completed_at.push_back(i);
        }
        if (completed > 0) {
            EXPECT_EQ(p.processed().data(), p.processed(completed - 1).data());  // the newest
            EXPECT_EQ(p.source_frame(), p.source_frame(completed - 1));
        }
    }
    return run;
}

}  // namespace

TEST(Preprocessor, AWholeRatioIsThePlainMeanOfItsBlocksBitForBit) {
    std::mt19937 rng(7);
    std::normal_distribution<double> noise(0.0, 1.0);
    RowMatrix x(503, 3);
    for (Index i = 0; i < x.rows(); ++i)
        for (Index c = 0; c < 3; ++c) x(i, c) = std::sin(0.05 * double(i) * double(c + 1)) + 0.1 * noise(rng);
    for (Index i = 17; i < x.rows(); i += 23) x(i, i % 3) = kNaN;  // some frames invalid
    for (Index i = 40; i < 52; ++i) x(i, 0) = kNaN;                  // and a whole block or two of them
    for (InvalidFramePolicy policy : {InvalidFramePolicy::kSkip, InvalidFramePolicy::kHold}) {
        for (int block : {1, 2, 3, 4, 5, 12}) {
            std::vector<Index> sources;
            const auto expected = block_means(x, block, policy, sources);
            const Processed run = preprocess(x, block, policy);
            ASSERT_EQ(run.values.size(), expected.size()) << block;
            for (size_t k = 0; k < expected.size(); ++k) {
                for (size_t c = 0; c < 3; ++c) ASSERT_EQ(run.values[k][c], expected[k][c]) << block << " " << k;
                ASSERT_EQ(run.sources[k], sources[k]);
            }
        }
    }
}

TEST(Preprocessor, ARatioOf100To30GivesFloorOfThreeTenthsOfTheFramesCompletedWhereTheirBlocksEnd) {
    for (Index n : {0, 1, 3, 4, 9, 10, 11, 99, 100, 101, 1000, 12345}) {
        RowMatrix x = RowMatrix::Constant(n, 1, 1.0);
        const Processed run = preprocess(x, 100.0 / 30.0);
        ASSERT_EQ(Index(run.values.size()), n * 30 / 100) << n;
        for (size_t k = 0; k < run.values.size(); ++k) {
            // block k is [10 k / 3, 10 (k + 1) / 3): its first frame, the frame its end falls in or after
            const Index start = Index(k) * 10 / 3, end = (Index(k) + 1) * 10;
            ASSERT_EQ(run.sources[k], start) << k;
            ASSERT_EQ(run.completed_at[k], (end + 2) / 3 - 1) << k;
        }
    }
}

TEST(Preprocessor, AFractionalRatioKeepsAConstantAndTakesARampAtTheBlocksCentres) {
    RowMatrix x(1000, 2);
    for (Index i = 0; i < x.rows(); ++i) x.row(i) << 2.5, 0.75 * double(i) - 4.0;
    for (double ratio : {100.0 / 30.0, 200.0 / 30.0, 250.0 / 30.0, 150.0 / 30.0, 50.0 / 30.0, 1.5, 119.88 / 30}) {
        const Processed run = preprocess(x, ratio);
        ASSERT_EQ(Index(run.values.size()), Index(std::floor(1000 / ratio + 1e-9))) << ratio;
        for (size_t k = 0; k < run.values.size(); ++k) {
            EXPECT_NEAR(run.values[k][0], 2.5, 1e-12);
            // frame i is the sample at time i; block k spans [k r, (k + 1) r) frames from -1/2: its centre is
            // (k + 1/2) r - 1/2
            const double centre = (double(k) + 0.5) * ratio - 0.5;
            ASSERT_NEAR(run.values[k][1], 0.75 * centre - 4.0, 1e-9) << ratio << " " << k;
        }
    }
}

TEST(Preprocessor, AFractionalBlockAveragesTheSharesOfTheFramesThatCount) {
    // Ratio 5/2: block 0 is frames 0, 1 and the first half of 2; block 1 the second half of 2, then 3 and 4.
    // A half frame is valued at its centre on the line to its neighbour: v2 - (v2 - v1) / 4, v2 + (v3 - v2) / 4.
    const double v[5] = {1.0, 2.0, 4.0, 8.0, 16.0};
    RowMatrix x(5, 1);
    for (int i = 0; i < 5; ++i) x(i, 0) = v[i];
    Processed run = preprocess(x, 2.5);
    ASSERT_EQ(run.values.size(), 2u);
    EXPECT_NEAR(run.values[0][0], (v[0] + v[1] + 0.5 * (v[2] - (v[2] - v[1]) / 4)) / 2.5, 1e-12);
    EXPECT_NEAR(run.values[1][0], (0.5 * (v[2] + (v[3] - v[2]) / 4) + v[3] + v[4]) / 2.5, 1e-12);
    EXPECT_EQ(run.sources, (std::vector<Index>{0, 2}));
    EXPECT_EQ(run.completed_at, (std::vector<Index>{2, 4}));

    // Skipped: frame 1 counts for nothing, and the half of frame 2 next to it is frame 2's own value; so is
    // frame 2's other half when frame 3 is skipped.
    x(1, 0) = kNaN;
    x(3, 0) = kNaN;
    run = preprocess(x, 2.5);
    ASSERT_EQ(run.values.size(), 2u);
    EXPECT_NEAR(run.values[0][0], (v[0] + 0.5 * v[2]) / 1.5, 1e-12);
    EXPECT_NEAR(run.values[1][0], (0.5 * v[2] + v[4]) / 1.5, 1e-12);

    // Held: the invalid frames are the last valid one's values, in the lines too.
    run = preprocess(x, 2.5, InvalidFramePolicy::kHold);
    ASSERT_EQ(run.values.size(), 2u);
    EXPECT_NEAR(run.values[0][0], (v[0] + v[0] + 0.5 * (v[2] - (v[2] - v[0]) / 4)) / 2.5, 1e-12);
    EXPECT_NEAR(run.values[1][0], (0.5 * (v[2] + (v[2] - v[2]) / 4) + v[2] + v[4]) / 2.5, 1e-12);

    // A block whose every share is skipped gives no frame: frames 2 to 4 invalid leave block 1 empty.
    for (int i = 2; i < 5; ++i) x(i, 0) = kNaN;
    run = preprocess(x, 2.5);
    ASSERT_EQ(run.values.size(), 1u);
    EXPECT_NEAR(run.values[0][0], v[0], 1e-12);
}

TEST(Preprocessor, TheRatioIsTheFractionItsDoubleStandsFor) {
    const auto check = [](double downsample, std::int64_t whole, std::int64_t remainder, std::int64_t denominator) {
        const DownsampleRatio r = downsample_ratio(downsample);
        EXPECT_EQ(r.whole, whole) << downsample;
        EXPECT_EQ(r.remainder, remainder) << downsample;
        EXPECT_EQ(r.denominator, denominator) << downsample;
    };
    check(4.0, 4, 0, 1);
    check(1.0, 1, 0, 1);
    check(100.0 / 30.0, 3, 1, 3);
    check(250.0 / 30.0, 8, 1, 3);
    check(200.0 / 30.0, 6, 2, 3);
    check(119.88 / 30.0, 3, 249, 250);
    check(1000.0, 1000, 0, 1);
    // Not a short fraction: within 1e-12 of it, with a denominator up to a million.
    const DownsampleRatio pi = downsample_ratio(M_PI);
    EXPECT_LE(pi.denominator, 1000000);
    EXPECT_NEAR(pi.value(), M_PI, 1e-11);
    // Below 1: a slower stream (25 Hz at 30: 5/6), whole 0.
    check(25.0 / 30.0, 0, 5, 6);
    check(24.0 / 30.0, 0, 4, 5);
    check(29.97 / 30.0, 0, 999, 1000);
    check(0.5, 0, 1, 2);
    check(kMinDownsample, 0, 1, 100);
    for (double bad : {0.0, 0.009, -4.0, kNaN, std::numeric_limits<double>::infinity(), 2e6})
        EXPECT_THROW(downsample_ratio(bad), Error) << bad;
    EXPECT_THROW(Preprocessor({1, {}, {}, 0.005, InvalidFramePolicy::kSkip}), Error);
}

TEST(Preprocessor, UpsamplingInterpolatesBetweenTheTwoInputFramesAroundEachProcessedFrame) {
    // Processed frame k lies at input frame k r: a ramp comes out as the ramp there, a constant as itself, a
    // curve as the chord between the two frames around it. n frames give floor((n - 1) / r) + 1; each has the
    // frame at or before it as its source and is completed by the frame after that one (by itself when whole).
    RowMatrix x(301, 3);
    for (Index i = 0; i < x.rows(); ++i) x.row(i) << 2.5, 0.75 * double(i) - 4.0, std::sin(0.3 * double(i));
    for (const auto& [numerator, denominator] : std::vector<std::pair<Index, Index>>{
             {25, 30}, {24, 30}, {1, 2}, {29, 30}, {10, 30}, {1, 100}, {999, 1000}}) {
        const double ratio = double(numerator) / double(denominator);
        for (Index n : {Index(1), Index(2), Index(7), x.rows()}) {
            const Processed run = preprocess(x.topRows(n), ratio);
            const Index expected = (n - 1) * denominator / numerator + 1;
            ASSERT_EQ(Index(run.values.size()), expected) << ratio << " " << n;
            for (Index k = 0; k < expected; ++k) {
                const auto at = static_cast<size_t>(k);
                const Index before = k * numerator / denominator;      // floor(k r)
                const bool whole = k * numerator % denominator == 0;
                const double t = double(k * numerator) / double(denominator);
                ASSERT_EQ(run.sources[at], before) << ratio << " " << k;
                ASSERT_EQ(run.completed_at[at], whole ? before : before + 1) << ratio << " " << k;
                EXPECT_EQ(run.values[at][0], 2.5);
                ASSERT_NEAR(run.values[at][1], 0.75 * t - 4.0, 1e-9) << ratio << " " << k;
                const double a = std::sin(0.3 * double(before));
                const double b = whole ? a : std::sin(0.3 * double(before + 1));
                ASSERT_NEAR(run.values[at][2], a + (t - double(before)) * (b - a), 1e-12) << ratio << " " << k;
                if (whole) {
                    ASSERT_EQ(run.values[at][2], a);
                }
            }
        }
    }
}

TEST(Preprocessor, UpsamplingCompletesAsManyProcessedFramesAsLieUpToEachInputFrame) {
    // 25 Hz at 30: processed frames at input frames 0, 5/6, 5/3, 5/2, 10/3, 25/6, 5, ...: input frame 0
    // completes one (at 0), 1 one, 2 one, 3 one, 4 one, 5 two (at 25/6 and at 5), and so on every five.
    Preprocessor p({1, {}, {}, 25.0 / 30.0, InvalidFramePolicy::kSkip});
    EXPECT_EQ(p.max_completed(), 2);
    EXPECT_TRUE(p.upsamples());
    StepStatus status;
    std::vector<int> completed;
    for (int i = 0; i < 11; ++i) {
        const double v = 6.0 * i;
        completed.push_back(p.step(&v, 1, status));
    }
    EXPECT_EQ(completed, (std::vector<int>{1, 1, 1, 1, 1, 2, 1, 1, 1, 1, 2}));
    EXPECT_DOUBLE_EQ(p.processed(0)[0], 55.0);  // at 55/6 (processed frame 11), on the line from 54 to 60
    EXPECT_EQ(p.processed(1)[0], 60.0);         // at 10
    EXPECT_EQ(p.source_frame(0), 9);
    EXPECT_EQ(p.source_frame(1), 10);
    EXPECT_EQ(Preprocessor({1, {}, {}, kMinDownsample, InvalidFramePolicy::kSkip}).max_completed(), 100);
    EXPECT_EQ(Preprocessor({1, {}, {}, 0.5, InvalidFramePolicy::kSkip}).max_completed(), 2);
    EXPECT_EQ(Preprocessor({1, {}, {}, 1.0, InvalidFramePolicy::kSkip}).max_completed(), 1);
    EXPECT_FALSE(Preprocessor({1, {}, {}, 1.0, InvalidFramePolicy::kSkip}).upsamples());
}

TEST(Preprocessor, UpsamplingLeavesASkippedFrameOutAndInterpolatesAHeldOne) {
    // Ratio 1/2: processed frames at input frames 0, 1/2, 1, 3/2, ... Frame 2 invalid.
    const double v[5] = {1.0, 2.0, 4.0, 8.0, 16.0};
    RowMatrix x(5, 1);
    for (int i = 0; i < 5; ++i) x(i, 0) = v[i];
    Processed run = preprocess(x, 0.5);
    ASSERT_EQ(run.values.size(), 9u);
    EXPECT_DOUBLE_EQ(run.values[3][0], (v[1] + v[2]) / 2);

    // Skipped: between frames 1 and 2, frame 1 alone; at frame 2, nothing; between 2 and 3, frame 3 alone.
    x(2, 0) = kNaN;
    run = preprocess(x, 0.5);
    ASSERT_EQ(run.values.size(), 8u);
    std::vector<double> got;
    for (const auto& value : run.values) got.push_back(value[0]);
    EXPECT_EQ(got, (std::vector<double>{v[0], (v[0] + v[1]) / 2, v[1], v[1], v[3], v[3], (v[3] + v[4]) / 2, v[4]}));
    EXPECT_EQ(run.sources, (std::vector<Index>{0, 0, 1, 1, 2, 3, 3, 4}));
    EXPECT_EQ(run.completed_at, (std::vector<Index>{0, 1, 1, 2, 3, 3, 4, 4}));

    // Held: frame 2 is frame 1's value, on the lines too.
    run = preprocess(x, 0.5, InvalidFramePolicy::kHold);
    ASSERT_EQ(run.values.size(), 9u);
    got.clear();
    for (const auto& value : run.values) got.push_back(value[0]);
    EXPECT_EQ(got, (std::vector<double>{v[0], (v[0] + v[1]) / 2, v[1], v[1], v[1], (v[1] + v[3]) / 2, v[3],
                                        (v[3] + v[4]) / 2, v[4]}));

    // Two frames in a row skipped: none of the processed frames from the first to the second; a stream that
    // starts invalid gives nothing until its first valid frame.
    x(0, 0) = kNaN;
    x(3, 0) = kNaN;
    run = preprocess(x, 0.5);
    EXPECT_EQ(run.sources, (std::vector<Index>{0, 1, 1, 3, 4}));
    got.clear();
    for (const auto& value : run.values) got.push_back(value[0]);
    EXPECT_EQ(got, (std::vector<double>{v[1], v[1], v[1], v[4], v[4]}));
}
