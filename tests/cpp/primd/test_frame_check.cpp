// Values primd refuses before IK or the learner sees them (cpp/primd/frame_check.hpp).
#include "frame_check.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

using namespace primd;

namespace {

primctl_msgs::joint_frame_t joints(std::vector<double> values) {
    primctl_msgs::joint_frame_t m{};
    m.num_joints = static_cast<int32_t>(values.size());
    for (size_t i = 0; i < values.size(); ++i) m.names.push_back("j" + std::to_string(i));
    m.positions = values;
    m.base_valid = false;
    return m;
}

primctl_msgs::marker_frame_t markers(std::vector<float> x, std::vector<int8_t> valid) {
    primctl_msgs::marker_frame_t m{};
    m.num_markers = static_cast<int32_t>(x.size());
    for (size_t i = 0; i < x.size(); ++i) {
        m.names.push_back("m" + std::to_string(i));
        m.positions.push_back({x[i], 0.f, 1.f});
    }
    m.valid = valid;
    return m;
}

}  // namespace

TEST(FrameCheck, JointValuesBeyondTheLimitOrInfiniteAreRefusedNaNIsAnInvalidFrame) {
    const double inf = std::numeric_limits<double>::infinity(), nan = std::nan("");
    EXPECT_EQ(value_problem(joints({0.1, -3.0, 1e4})), "");
    EXPECT_EQ(value_problem(joints({nan, nan})), "");  // the segmenter's invalid-frame policy takes it
    const std::string p = value_problem(joints({0.0, 1e300}));
    EXPECT_NE(p.find("joint 1 ('j1') = 1.0000000000000001e+300"), std::string::npos) << p;
    EXPECT_NE(value_problem(joints({inf})), "");
    EXPECT_NE(value_problem(joints({-inf})), "");
    EXPECT_NE(value_problem(joints({-10000.5})), "");
}

TEST(FrameCheck, TheBasePoseIsCheckedOnlyWhenValid) {
    auto m = joints({0.0});
    m.base_position[0] = 1e300;
    EXPECT_EQ(value_problem(m), "");
    m.base_valid = true;
    m.base_orientation[0] = 1.0;
    EXPECT_NE(value_problem(m).find("base_position[0]"), std::string::npos);
    m.base_position[0] = 1.0;
    EXPECT_EQ(value_problem(m), "");
    m.base_orientation[2] = std::nan("");
    EXPECT_NE(value_problem(m).find("base_orientation[2]"), std::string::npos);
}

TEST(FrameCheck, OnlyValidMarkersAreCheckedAndNaNMeansOccluded) {
    const float inf = std::numeric_limits<float>::infinity();
    EXPECT_EQ(value_problem(markers({1.f, inf, 3e38f}, {1, 0, 0})), "");  // not valid: meaningless
    EXPECT_EQ(value_problem(markers({std::nanf("")}, {1})), "");
    EXPECT_NE(value_problem(markers({1.f, inf}, {1, 1})).find("marker 1 ('m1')"), std::string::npos);
    EXPECT_NE(value_problem(markers({2e4f}, {1})), "");
}
