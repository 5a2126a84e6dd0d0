#include "primctl/kinematics/retarget.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <sstream>

#include "primctl/common/error.hpp"
#include "../support/allocation_counter.hpp"
#include "../support/biped.hpp"

using namespace primctl;
using namespace primctl::kinematics;

using namespace primctl::test;

TEST(Retargeter, ReadsVelocityLimitsFromTheUrdf) {
    const Biped biped(0.7, 1.0, 2.5);
    ASSERT_EQ(biped.map.velocity_limits.size(), biped.robot.joint_count());
    for (int j = 0; j < biped.robot.joint_count(); ++j) EXPECT_DOUBLE_EQ(biped.map.velocity_limits[j], 2.5);
}

TEST(Retargeter, ScalesLimbsByTheRatioOfRestLengths) {
    const Biped biped(0.7, 2.0, 10.0);
    const Retargeter retargeter(biped.human, biped.robot, biped.map, settings_at(100));
    for (Index k = 0; k < retargeter.scales().size(); ++k) EXPECT_NEAR(retargeter.scales()[k], 0.7, 1e-9) << k;
}

TEST(Retargeter, ReachesAReachableTarget) {
    // The robot is the human at 0.7 of its size with wide limits: every scaled target is reachable, at the
    // human's own joint values; repeated frames converge onto it.
    const Biped biped(0.7, 3.0, 100.0);
    RetargetSettings settings = settings_at(100);
    settings.rest_weight = 0.0;
    settings.smoothing = 1e-3;
    Retargeter retargeter(biped.human, biped.robot, biped.map, settings);
    RetargetOutput output = retargeter.make_output();
    std::mt19937 rng(3);
    for (int trial = 0; trial < 5; ++trial) {
        const Configuration pose = human_pose(biped.human, rng, 0.4, 2.0);  // in the air: no contact
        for (int repeat = 0; repeat < 30; ++repeat) retargeter.step(pose, output);
        EXPECT_LT(output.position_errors.maxCoeff(), 2e-3) << "trial " << trial;
        EXPECT_FALSE(output.planted[0] || output.planted[1]);
    }
}

TEST(Retargeter, KeepsEveryJointInsideItsLimits) {
    const Biped biped(0.8, 0.3, 50.0);  // the human moves 1.5 rad, the robot's joints stop at 0.3
    Retargeter retargeter(biped.human, biped.robot, biped.map, settings_at(120));
    RetargetOutput output = retargeter.make_output();
    std::mt19937 rng(5);
    int at_limit = 0;
    for (int frame = 0; frame < 200; ++frame) {
        retargeter.step(human_pose(biped.human, rng, 1.5, 0.9), output);
        for (int j = 0; j < biped.robot.joint_count(); ++j) {
            ASSERT_GE(output.robot.joints[j], biped.robot.lower_limits()[j] - 1e-12);
            ASSERT_LE(output.robot.joints[j], biped.robot.upper_limits()[j] + 1e-12);
            at_limit += std::abs(std::abs(output.robot.joints[j]) - 0.3) < 1e-9;
        }
    }
    EXPECT_GT(at_limit, 100);  // the limits were pressed against, not avoided
}

TEST(Retargeter, BoundsEachStepByTheVelocityLimits) {
    const Biped biped(0.8, 2.0, 1.5);
    Retargeter retargeter(biped.human, biped.robot, biped.map, settings_at(100));
    RetargetOutput output = retargeter.make_output();
    std::mt19937 rng(7);
    Vector previous;
    double largest = 0.0;
    Configuration pose;
    for (int frame = 0; frame < 150; ++frame) {
        // A new random pose every 30 frames: jumps far beyond 1.5 rad/s.
        if (frame % 30 == 0) pose = human_pose(biped.human, rng, 1.0, 0.9);
        retargeter.step(pose, output);
        if (frame > 0) {
            const double step = (output.robot.joints - previous).cwiseAbs().maxCoeff();
            EXPECT_LE(step, 1.5 / 100 + 1e-12) << "frame " << frame;
            largest = std::max(largest, step);
        }
        previous = output.robot.joints;
    }
    EXPECT_GT(largest, 0.9 * 1.5 / 100);  // the bound was reached
}

TEST(Retargeter, KeepsTheSolesAboveTheFloor) {
    // The human's pelvis far too low: the scaled feet would be pushed into the floor.
    const Biped biped(0.7, 3.0, 100.0);
    Retargeter retargeter(biped.human, biped.robot, biped.map, settings_at(100));
    RetargetOutput output = retargeter.make_output();
    ForwardKinematics fk(biped.robot);
    std::mt19937 rng(11);
    for (int frame = 0; frame < 100; ++frame) {
        retargeter.step(human_pose(biped.human, rng, 0.3, 0.4), output);
        fk.compute(output.robot);
        for (const Foot& foot : biped.map.feet) {
            const Eigen::Isometry3d& frame_of_foot = fk.link_frame(biped.robot.link_index(foot.body.substr(0, 1) + "foot"));
            for (const Eigen::Vector3d& point : foot.sole) ASSERT_GE((frame_of_foot * point).z(), -1e-9);
        }
        EXPECT_LE(output.floor_penetration, 1e-12);
    }
}

TEST(Retargeter, APlantedFootStaysWhereItLanded) {
    // Standing, the pelvis swaying sideways by 4 cm: both feet are low and still, so they are planted and their
    // robot feet do not move while the rest of the body follows the sway.
    const Biped biped(0.7, 3.0, 100.0);
    RetargetSettings settings = settings_at(100);
    settings.human_ankle_height = 0.08;  // this human's sole is 8 cm below its ankle
    Retargeter retargeter(biped.human, biped.robot, biped.map, settings);
    RetargetOutput output = retargeter.make_output();
    ForwardKinematics fk(biped.robot);
    const int left_foot = biped.robot.link_index("lfoot");
    Configuration pose = biped.human.neutral();
    Eigen::Vector3d planted_at = Eigen::Vector3d::Zero();
    double moved = 0.0, pelvis_travel = 0.0;
    const double standing = 0.05 + 0.9 + 0.08;  // pelvis above the ankle (hip offset + legs), ankle above the sole
    for (int frame = 0; frame < 200; ++frame) {
        pose.base.position = Eigen::Vector3d(0, 0.04 * std::sin(frame * 0.05), standing);
        retargeter.step(pose, output);
        fk.compute(output.robot);
        if (frame == 1) planted_at = fk.link_frame(left_foot).translation();
        if (frame > 1) moved = std::max(moved, (fk.link_frame(left_foot).translation() - planted_at).norm());
        pelvis_travel = std::max(pelvis_travel, std::abs(output.robot.base.position.y()));
        ASSERT_TRUE(output.planted[0] && output.planted[1]) << "frame " << frame;
    }
    EXPECT_LT(moved, 1e-3);
    EXPECT_GT(pelvis_travel, 0.02);
}

TEST(Retargeter, AFootStandingStillStaysPlantedThroughMarkerNoise) {
    // Standing still, every position jittered (an optical capture's noise through the IK): from one frame to the
    // next at 100 Hz the feet seem to move past the release threshold now and then, for a frame, and they were
    // lifted and planted again and again (86_01 on the G1 through virtual markers: 124 contacts at 1 mm, 794 at
    // 2 mm); a release held for lift_time is not made of single frames.
    const Biped biped(0.7, 3.0, 100.0);
    RetargetSettings settings = settings_at(100);
    settings.human_ankle_height = 0.08;
    const double standing = 0.05 + 0.9 + 0.08;
    auto lifts = [&](const RetargetSettings& s, double noise_m) {
        Retargeter retargeter(biped.human, biped.robot, biped.map, s);
        RetargetOutput output = retargeter.make_output();
        std::mt19937 rng(7);
        std::normal_distribution<double> noise(0.0, noise_m);
        Configuration pose = biped.human.neutral();
        int count = 0;
        char was[2] = {1, 1};
        for (int frame = 0; frame < 400; ++frame) {
            pose.base.position = Eigen::Vector3d(noise(rng), noise(rng), standing + noise(rng));
            retargeter.step(pose, output);
            for (int f = 0; f < 2; ++f) {
                count += frame > 0 && was[f] && !output.planted[f];
                was[f] = output.planted[f];
            }
        }
        return count;
    };
    RetargetSettings at_once = settings;
    at_once.lift_time = 0;
    EXPECT_EQ(lifts(settings, 0.001), 0);  // at once: 2
    EXPECT_LT(5 * lifts(settings, 0.002), lifts(at_once, 0.002));  // 16 against 108
}

TEST(Retargeter, DoesNotAllocatePerFrame) {
    const Biped biped(0.7, 1.0, 5.0);
    Retargeter retargeter(biped.human, biped.robot, biped.map, settings_at(100));
    RetargetOutput output = retargeter.make_output();
    std::mt19937 rng(13);
    std::vector<Configuration> poses;
    for (int k = 0; k < 50; ++k) poses.push_back(human_pose(biped.human, rng, 0.5, 0.9));
    retargeter.step(poses[0], output);
    primctl::test::AllocationCounter counter;
    for (const Configuration& pose : poses) retargeter.step(pose, output);
    EXPECT_EQ(counter.seen().count, 0u);
}

TEST(Retargeter, NamesTheKeyBodyWhoseLinkIsMissing) {
    const Biped biped(0.7, 1.0, 5.0);
    RetargetMap map = biped.map;
    map.bodies[4].robot_link = "no_such_link";
    try {
        Retargeter(biped.human, biped.robot, map);
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("key body 'l_forearm': robot link 'no_such_link' is not in robot 'biped'"),
                  std::string::npos)
            << e.what();
        // The links it has, named: the map's author sees what to write.
        std::string links;
        for (const auto& link : biped.robot.link_names()) links += (links.empty() ? "" : ", ") + link;
        EXPECT_NE(std::string(e.what()).find("(its links: " + links + ")"), std::string::npos) << e.what();
    }
    map = biped.map;
    map.feet.pop_back();
    EXPECT_THROW(Retargeter(biped.human, biped.robot, map), Error);
    map = biped.map;
    map.bodies[2].parent = "tail";
    EXPECT_THROW(Retargeter(biped.human, biped.robot, map), Error);
}
