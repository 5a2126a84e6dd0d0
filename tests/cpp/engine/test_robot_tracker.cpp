#include "primctl/engine/robot_tracker.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "primctl/common/error.hpp"
#include "../support/allocation_counter.hpp"
#include "../support/biped.hpp"

using namespace primctl;
using namespace primctl::kinematics;
using primctl::engine::RobotTracker;
using namespace primctl::test;

namespace {

// A slow sway of random amplitude per joint: what a human stream looks like frame to frame.
std::vector<Configuration> swaying(const BodyModel& human, int frames, unsigned seed) {
    std::mt19937 rng(seed);
    const Configuration target = human_pose(human, rng, 0.6, 0.95);
    std::vector<Configuration> out;
    for (int t = 0; t < frames; ++t) {
        Configuration c = target;
        const double phase = std::sin(0.05 * t);
        c.joints *= phase;
        c.base.position.x() += 0.1 * phase;
        out.push_back(c);
    }
    return out;
}

}  // namespace

TEST(RobotTracker, GivesTheLearnerTheRetargetersJointsFrameByFrame) {
    const Biped biped(0.7, 1.2, 4.0);
    const std::vector<int> learned = {1, 4, 7, 12};
    RobotTracker tracker(biped.human, biped.robot, biped.map, settings_at(120), learned);
    Retargeter reference(biped.human, biped.robot, biped.map, settings_at(120));
    RetargetOutput expected = reference.make_output();
    EXPECT_FALSE(tracker.tracking());
    for (const Configuration& pose : swaying(biped.human, 60, 3)) {
        tracker.track(pose);
        reference.step(pose, expected);
        ASSERT_EQ(tracker.frame().size(), 4);
        for (size_t k = 0; k < learned.size(); ++k)
            EXPECT_EQ(tracker.frame()[static_cast<Index>(k)], expected.robot.joints[learned[k]]);
        EXPECT_EQ(tracker.configuration().joints, expected.robot.joints);
        EXPECT_TRUE(tracker.configuration().base.position.isApprox(expected.robot.base.position));
    }
    EXPECT_TRUE(tracker.tracking());
}

TEST(RobotTracker, AnUnknownHumanPoseIsAnInvalidFrameAndTheRobotWaits) {
    const Biped biped(0.7, 1.2, 4.0);
    RobotTracker tracker(biped.human, biped.robot, biped.map, settings_at(120), {0, 2});
    Retargeter reference(biped.human, biped.robot, biped.map, settings_at(120));
    RetargetOutput expected = reference.make_output();
    const std::vector<Configuration> poses = swaying(biped.human, 30, 5);
    for (int t = 0; t < 30; ++t) {
        const bool solved = t % 7 != 3;
        tracker.track(poses[static_cast<size_t>(t)], solved);
        if (!solved) {
            EXPECT_TRUE(tracker.frame().array().isNaN().all());
            EXPECT_EQ(tracker.configuration().joints, expected.robot.joints);  // where the last solved frame left it
            continue;
        }
        reference.step(poses[static_cast<size_t>(t)], expected);  // the skipped frame never reached the robot
        EXPECT_EQ(tracker.frame()[1], expected.robot.joints[2]);
    }
}

TEST(RobotTracker, RefusesJointsItCannotLearnNamingThem) {
    const Biped biped(0.7, 1.2, 4.0);
    EXPECT_THROW(RobotTracker(biped.human, biped.robot, biped.map, settings_at(120), {}), primctl::Error);
    try {
        RobotTracker(biped.human, biped.robot, biped.map, settings_at(120), {0, 99});
        FAIL() << "an out-of-range joint was accepted";
    } catch (const primctl::Error& e) {
        EXPECT_NE(std::string(e.what()).find("learned robot joint 99 is out of range"), std::string::npos) << e.what();
    }
}

TEST(RobotTracker, DoesNotAllocatePerFrame) {
    const Biped biped(0.7, 1.2, 4.0);
    RobotTracker tracker(biped.human, biped.robot, biped.map, settings_at(120), {0, 1, 2, 3});
    const std::vector<Configuration> poses = swaying(biped.human, 40, 7);
    tracker.track(poses[0]);
    primctl::test::AllocationCounter counter;
    for (size_t t = 1; t < poses.size(); ++t) tracker.track(poses[t], t % 5 != 0);
    EXPECT_EQ(counter.seen().count, 0u);
}
