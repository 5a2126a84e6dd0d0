#include "primctl/segmentation/preprocessor.hpp"

#include <gtest/gtest.h>

#include <limits>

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
