#include "primctl/kinematics/marker_ik.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "primctl/common/error.hpp"
#include "primctl/engine/marker_learner.hpp"
#include "primctl/kinematics/body_model.hpp"

using namespace primctl;
using namespace primctl::kinematics;

namespace {

BodyModel shipped_body() {
    BodyModel model = BodyModel::from_urdf_file(std::string(PRIMCTL_MODELS_DIR) + "/cmu86.urdf");
    // A few markers on every limb end and the trunk (the shipped TOML set is read by Python).
    std::vector<Marker> markers;
    const char* links[] = {"root", "lowerback", "thorax", "head", "lclavicle", "lhumerus", "lradius", "lhand",
                           "rclavicle", "rhumerus", "rradius", "rhand", "lfemur", "ltibia", "lfoot",
                           "rfemur", "rtibia", "rfoot", "ltoes", "rtoes"};
    int k = 0;
    for (const char* link : links) {
        for (int side = -1; side <= 1; side += 2)
            markers.push_back({std::string(link) + std::to_string(k++), link, Eigen::Vector3d(0.04 * side, 0.05, 0.03 * side), 1.0});
    }
    model.set_markers(markers);
    return model;
}

Configuration random_configuration(const BodyModel& model, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> angle(-0.5, 0.5);
    Configuration c = model.neutral();
    for (int j = 0; j < model.joint_count(); ++j)
        c.joints[j] = std::clamp(angle(rng), model.lower_limits()[j], model.upper_limits()[j]);
    c.base.position = Eigen::Vector3d(0.3, 0.95, -0.2);
    c.base.rotation = Eigen::AngleAxisd(1.1, Eigen::Vector3d(0.3, 0.8, -0.5).normalized()).toRotationMatrix();
    return c;
}

// The model's markers at `truth`: what a perfect capture sees.
Eigen::Matrix3Xd markers_at(const BodyModel& model, const Configuration& truth) {
    ForwardKinematics fk(model);
    fk.compute(truth);
    return fk.markers();
}

}  // namespace

TEST(BodyModel, ReadsTheShippedModelWithItsLimits) {
    const BodyModel model = shipped_body();
    EXPECT_EQ(model.joint_count(), 48);
    EXPECT_EQ(model.root_link(), "root");
    const int knee = model.joint_index("ltibia_rx");
    ASSERT_GE(knee, 0);
    EXPECT_NEAR(model.lower_limits()[knee], -10.0 * M_PI / 180, 1e-9);
    EXPECT_NEAR(model.upper_limits()[knee], 170.0 * M_PI / 180, 1e-9);
    for (int l = 1; l < static_cast<int>(model.link_names().size()); ++l) EXPECT_LT(model.parent_link(l), l);
}

TEST(BodyModel, ACmuSpineIsCoupledAxisByAxis) {
    // One rule for every reader of a human body model (Python's learn and calibration, primd's engine): primd
    // read the file without the coupling Python set after reading.
    BodyModel model = BodyModel::from_urdf_file(std::string(PRIMCTL_MODELS_DIR) + "/cmu86.urdf");
    EXPECT_TRUE(model.coupled_joints().empty());  // the URDF alone couples nothing
    model.couple_spine();
    std::vector<std::pair<int, int>> expected;
    for (const char* dof : {"_rz", "_ry", "_rx"})
        expected.emplace_back(model.joint_index(std::string("lowerback") + dof),
                              model.joint_index(std::string("upperback") + dof));
    for (const char* dof : {"_rz", "_ry", "_rx"})
        expected.emplace_back(model.joint_index(std::string("upperback") + dof),
                              model.joint_index(std::string("thorax") + dof));
    EXPECT_EQ(model.coupled_joints(), expected);
    BodyModel arm = BodyModel::from_urdf(
        "<robot name='arm'><link name='a'/><link name='b'/><joint name='j' type='revolute'><parent link='a'/>"
        "<child link='b'/><axis xyz='0 0 1'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>");
    arm.couple_spine();
    EXPECT_TRUE(arm.coupled_joints().empty());
    // Spine names on two branches, not one below the other: not coupled (MarkerIk would refuse the pair).
    const std::string joint = "<axis xyz='1 0 0'/><limit lower='-1' upper='1' effort='1' velocity='1'/></joint>";
    BodyModel branches = BodyModel::from_urdf(
        "<robot name='y'><link name='root'/><link name='a'/><link name='b'/>"
        "<joint name='lowerback_rx' type='revolute'><parent link='root'/><child link='a'/>" + joint +
        "<joint name='upperback_rx' type='revolute'><parent link='root'/><child link='b'/>" + joint + "</robot>");
    branches.couple_spine();
    EXPECT_TRUE(branches.coupled_joints().empty());
}

TEST(BodyModel, RefusesFloatingJointsInsideTheTree) {
    const std::string urdf = R"(<robot name="x"><link name="a"/><link name="b"/><link name="c"/>
        <joint name="j" type="floating"><parent link="a"/><child link="b"/></joint>
        <joint name="k" type="fixed"><parent link="a"/><child link="c"/></joint></robot>)";
    try {
        BodyModel::from_urdf(urdf, "x.urdf");
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("x.urdf: joint 'j' (to link 'b') is floating; only the root link floats"),
                  std::string::npos) << e.what();
    }
}

TEST(BodyModel, LeavesOutAWorldLinkFloatingTheBody) {
    // A root without geometry whose one child floats (simulators' `world`): the child is the root.
    const BodyModel model = BodyModel::from_urdf(R"(<robot name="x"><link name="world"/><link name="pelvis"/>
        <link name="thigh"/><joint name="float" type="floating"><parent link="world"/><child link="pelvis"/>
        <origin xyz="0 0 0.9"/></joint><joint name="hip" type="revolute"><parent link="pelvis"/><child link="thigh"/>
        <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>)", "x.urdf");
    EXPECT_EQ(model.root_link(), "pelvis");
    EXPECT_EQ(model.link_names(), (std::vector<std::string>{"pelvis", "thigh"}));
    EXPECT_EQ(model.joint_names(), (std::vector<std::string>{"hip"}));
}

TEST(BodyModel, ReadsMimicsToTheirFirstJointAndRefusesSwappedLimits) {
    auto urdf = [](const std::string& limit, const std::string& mimic) {
        std::string text = "<robot name='x'><link name='a'/>";
        for (int k = 1; k <= 3; ++k)
            text += "<link name='l" + std::to_string(k) + "'/><joint name='j" + std::to_string(k) +
                    "' type='revolute'><parent link='" + (k == 1 ? std::string("a") : "l" + std::to_string(k - 1)) +
                    "'/><child link='l" + std::to_string(k) + "'/><axis xyz='0 1 0'/>" + (k == 2 ? limit :
                    "<limit lower='-1' upper='1' effort='1' velocity='1'/>") + (k == 3 ? mimic : "") + "</joint>";
        return text + "</robot>";
    };
    const std::string limit = "<limit lower='-1' upper='1' effort='1' velocity='1'/><mimic joint='j1' "
                              "multiplier='2' offset='0.5'/>";
    const BodyModel model = BodyModel::from_urdf(urdf(limit, "<mimic joint='j2' multiplier='-1'/>"), "x.urdf");
    ASSERT_EQ(model.mimics().size(), 2u);
    for (const JointMimic& mimic : model.mimics()) {
        EXPECT_EQ(mimic.master, 0);
        EXPECT_DOUBLE_EQ(mimic.multiplier, mimic.joint == 1 ? 2.0 : -2.0);
        EXPECT_DOUBLE_EQ(mimic.offset, mimic.joint == 1 ? 0.5 : -0.5);
    }
    Vector q = Vector::Constant(3, 0.25);
    model.apply_mimics(q);
    EXPECT_DOUBLE_EQ(q[1], 1.0);
    EXPECT_DOUBLE_EQ(q[2], -1.0);
    try {
        BodyModel::from_urdf(urdf("<limit lower='1' upper='-1' effort='1' velocity='1'/>", ""), "x.urdf");
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("x.urdf: joint 'j2' has its lower limit 1 above its upper limit -1"),
                  std::string::npos) << e.what();
    }
}

TEST(MarkerIk, JacobianMatchesFiniteDifferences) {
    const BodyModel model = shipped_body();
    MarkerIk ik(model);
    const Configuration c = random_configuration(model, 1);
    const Matrix analytic = ik.jacobian(c);
    ForwardKinematics fk(model);
    fk.compute(c);
    const Eigen::Matrix3Xd base = fk.markers();
    const double h = 1e-6;
    double worst = 0.0;
    for (int col = 0; col < analytic.cols(); ++col) {
        Configuration moved = c;
        if (col < 3) moved.base.position[col] += h;
        else if (col < 6) moved.base.rotation = c.base.rotation * Eigen::AngleAxisd(h, Eigen::Vector3d::Unit(col - 3)).toRotationMatrix();
        else moved.joints[col - 6] += h;
        fk.compute(moved);
        const Eigen::Matrix3Xd diff = (fk.markers() - base) / h;
        for (Index m = 0; m < diff.cols(); ++m)
            worst = std::max(worst, (diff.col(m) - analytic.block<3, 1>(3 * m, col)).cwiseAbs().maxCoeff());
    }
    EXPECT_LT(worst, 2e-6);
}

TEST(MarkerIk, RecoversAConfigurationFromANearbyStart) {
    const BodyModel model = shipped_body();
    MarkerIk ik(model);
    const Configuration truth = random_configuration(model, 2);
    ForwardKinematics fk(model);
    fk.compute(truth);
    const Eigen::Matrix3Xd observed = fk.markers();
    Configuration state = truth;
    std::mt19937 rng(3);
    std::normal_distribution<double> nudge(0.0, 0.05);
    for (int j = 0; j < model.joint_count(); ++j)
        state.joints[j] = std::clamp(truth.joints[j] + nudge(rng), model.lower_limits()[j], model.upper_limits()[j]);
    state.base.position += Eigen::Vector3d(0.02, -0.01, 0.015);
    IkResult r;
    for (int frame = 0; frame < 10 && (frame == 0 || r.rms > 1e-5); ++frame) r = ik.solve(observed, state);
    EXPECT_EQ(r.status, IkStatus::kConverged);
    EXPECT_LT(r.rms, 1e-4);
    EXPECT_EQ(r.markers_used, 40);
    for (int j = 0; j < model.joint_count(); ++j) {
        EXPECT_GE(state.joints[j], model.lower_limits()[j]);
        EXPECT_LE(state.joints[j], model.upper_limits()[j]);
    }
}

TEST(MarkerIk, KeepsTheStateWhenTooFewMarkersAreVisible) {
    const BodyModel model = shipped_body();
    MarkerIk ik(model);
    Configuration state = random_configuration(model, 4);
    const Configuration before = state;
    Eigen::Matrix3Xd observed = Eigen::Matrix3Xd::Constant(3, 40, std::nan(""));
    observed.col(0) = Eigen::Vector3d(0, 1, 0);
    const IkResult r = ik.solve(observed, state);
    EXPECT_EQ(r.status, IkStatus::kTooFewMarkers);
    EXPECT_EQ(r.markers_used, 1);
    EXPECT_EQ(state.joints, before.joints);
    EXPECT_EQ(state.base.position, before.base.position);
}

TEST(MarkerIk, AFrameWithAMarkerFarOffIsAPoorFitThatNamesIt) {
    // Every frame used to say converged, whatever the fit (380 mm included).
    const BodyModel model = shipped_body();
    MarkerIk ik(model);
    const Configuration truth = random_configuration(model, 5);
    Eigen::Matrix3Xd observed = markers_at(model, truth);
    Configuration state = truth;
    IkResult clean;
    for (int i = 0; i < 3; ++i) clean = ik.solve(observed, state);
    EXPECT_EQ(clean.status, IkStatus::kConverged);
    EXPECT_LT(clean.max_error, 1e-4);
    const int moved = 17;
    observed.col(moved) += Eigen::Vector3d(0.38, 0.0, 0.0);
    IkResult r;
    for (int i = 0; i < 3; ++i) r = ik.solve(observed, state);
    EXPECT_EQ(r.status, IkStatus::kPoorFit);
    EXPECT_EQ(r.worst_marker, moved);
    EXPECT_GT(r.max_error, 0.2);
    EXPECT_DOUBLE_EQ(ik.marker_errors()[moved], r.max_error);
    for (Index m = 0; m < ik.marker_errors().size(); ++m)
        if (m != moved) EXPECT_LT(ik.marker_errors()[m], r.max_error) << m;
    EXPECT_NEAR(r.rms, std::sqrt(ik.marker_errors().squaredNorm() / 40), 1e-12);
}

TEST(MarkerIk, TheConvergenceThresholdIsASetting) {
    const BodyModel model = shipped_body();
    const Configuration truth = random_configuration(model, 6);
    Eigen::Matrix3Xd observed = markers_at(model, truth);
    observed.col(3) += Eigen::Vector3d(0.0, 0.03, 0.0);  // 30 mm off
    for (const double threshold : {10.0, 100.0}) {
        IkSettings settings;
        settings.max_marker_error_mm = threshold;
        MarkerIk ik(model, settings);
        Configuration state = truth;
        IkResult r;
        for (int i = 0; i < 3; ++i) r = ik.solve(observed, state);
        EXPECT_EQ(r.status, threshold < 1e3 * r.max_error ? IkStatus::kPoorFit : IkStatus::kConverged) << threshold;
        EXPECT_GT(r.max_error, 0.01);
        EXPECT_LT(r.max_error, 0.1);
    }
    IkSettings bad;
    bad.max_marker_error_mm = 0;
    EXPECT_THROW(MarkerIk(model, bad), Error);
}

TEST(MarkerIk, SolvesTheMarkerSetItWasMadeForAfterTheModelChanges) {
    // The IK's buffers and Jacobian blocks are made for the model's markers when it is made; it used to keep a
    // reference to the model, so a marker set changed after (BodyModel.set_markers from Python) had it read and
    // write past them, or refuse the frames of its own set.
    const BodyModel reference = shipped_body();
    BodyModel model = reference;
    MarkerIk ik(model);
    MarkerIk reference_ik(reference);
    const Configuration truth = random_configuration(model, 8);
    const Eigen::Matrix3Xd observed = markers_at(reference, truth);
    model.set_markers(std::vector<Marker>(reference.markers().begin(), reference.markers().begin() + 20));
    Configuration state = model.neutral(), reference_state = reference.neutral();
    state.base = reference_state.base = truth.base;
    IkResult r, expected;
    ASSERT_NO_THROW(r = ik.solve(observed, state));
    expected = reference_ik.solve(observed, reference_state);
    EXPECT_EQ(r.markers_used, 40);
    EXPECT_EQ(r.iterations, expected.iterations);
    EXPECT_EQ(r.rms, expected.rms);
    EXPECT_EQ(state.joints, reference_state.joints);
    EXPECT_EQ(ik.model().markers().size(), 40u);
    EXPECT_THROW(ik.solve(observed.leftCols(20), state), Error);
}

TEST(MarkerIk, MarkerErrorsAreNaNForTheMarkersItDidNotUse) {
    const BodyModel model = shipped_body();
    MarkerIk ik(model);
    const Configuration truth = random_configuration(model, 7);
    Eigen::Matrix3Xd observed = markers_at(model, truth);
    observed.col(2).setConstant(std::nan(""));
    Configuration state = truth;
    const IkResult r = ik.solve(observed, state);
    EXPECT_EQ(r.markers_used, 39);
    EXPECT_TRUE(std::isnan(ik.marker_errors()[2]));
    EXPECT_TRUE(std::isfinite(ik.marker_errors()[3]));
}

TEST(BodyModel, ScalingALinkMovesItsChildrensJointsAlongIt) {
    const BodyModel model = shipped_body();
    Vector scales = Vector::Ones(static_cast<Index>(model.link_names().size()));
    const BodyModel same = model.scaled(scales);
    const int femur = model.link_index("lfemur"), tibia = model.link_index("ltibia");
    scales[femur] = 1.25;
    const BodyModel longer = model.scaled(scales);
    const Configuration c = random_configuration(model, 8);
    ForwardKinematics a(model), b(same), d(longer);
    a.compute(c);
    b.compute(c);
    d.compute(c);
    EXPECT_LT((a.markers() - b.markers()).cwiseAbs().maxCoeff(), 1e-12);
    const double thigh = (a.link_frame(tibia).translation() - a.link_frame(femur).translation()).norm();
    EXPECT_NEAR((d.link_frame(tibia).translation() - d.link_frame(femur).translation()).norm(), 1.25 * thigh, 1e-9);
    EXPECT_NEAR(longer.origin_in_parent(tibia).norm(), 1.25 * model.origin_in_parent(tibia).norm(), 1e-12);
    // What is above the femur does not move.
    EXPECT_LT((d.link_frame(femur).translation() - a.link_frame(femur).translation()).norm(), 1e-12);
    scales[femur] = 0;
    EXPECT_THROW(model.scaled(scales), Error);
}

TEST(MarkerIk, ABodyMovingSteadilyIsTrackedInFewerIterationsFromThePrediction) {
    // Frames of a body carried at constant speed (8 mm and 1 degree a frame) that turns back halfway, where the
    // prediction is worse than the last solution and must be left; solved by one warm-started solver and, for
    // reference, by a new solver per frame (no history, no prediction) from the same previous solution.
    const BodyModel model = shipped_body();
    const Configuration start = random_configuration(model, 9);
    MarkerIk tracker(model);
    Configuration tracked = start, reference = start;
    int tracked_iterations = 0, reference_iterations = 0;
    for (int t = 1; t <= 30; ++t) {
        Configuration truth = start;
        const double s = t <= 15 ? t : 30 - t;
        truth.base.position += s * Eigen::Vector3d(0.008, 0.0, -0.002);
        truth.base.rotation = Eigen::AngleAxisd(s * M_PI / 180, Eigen::Vector3d::UnitY()) * start.base.rotation;
        const Eigen::Matrix3Xd observed = markers_at(model, truth);
        const IkResult r = tracker.solve(observed, tracked);
        MarkerIk fresh(model);
        const IkResult f = fresh.solve(observed, reference);
        ASSERT_EQ(r.status, IkStatus::kConverged) << t;
        ASSERT_EQ(f.status, IkStatus::kConverged) << t;
        EXPECT_LT(r.rms, 1e-4) << t;
        EXPECT_LT(f.rms, 1e-4) << t;
        EXPECT_LT((tracked.joints - truth.joints).cwiseAbs().maxCoeff(), 5e-3) << t;  // 0.3 degrees
        tracked_iterations += r.iterations;
        reference_iterations += f.iterations;
    }
    EXPECT_LT(tracked_iterations, reference_iterations);
}

TEST(MarkerTracker, ABodyFoundAgainAfterFramesItCouldNotFitIsPlacedAsAtFirstSight) {
    // A subject out of the volume for a second and a half (every marker hidden), back having turned round and
    // walked on: warm-started from the pose last seen, the IK settled in a pose 264 mm off for every frame
    // after (the bundled CMU take through primd, 100 of 100 frames poor fits). The body lost is found again as
    // at first sight (a rigid fit and the start's solves), unless the last pose fits better.
    const BodyModel model = shipped_body();
    engine::MarkerTracker tracker(model, IkSettings{});
    const Configuration before = random_configuration(model, 2);
    for (int f = 0; f < 5; ++f) tracker.track(markers_at(model, before));
    EXPECT_LT(tracker.track(markers_at(model, before)).rms, 1e-3);
    const Eigen::Matrix3Xd none = Eigen::Matrix3Xd::Constant(3, Index(model.markers().size()), std::nan(""));
    EXPECT_EQ(tracker.track(none).status, IkStatus::kTooFewMarkers);
    EXPECT_FALSE(tracker.solved());
    Configuration after = random_configuration(model, 9);
    after.base.position += Eigen::Vector3d(1.5, 0.0, -0.8);
    after.base.rotation = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()).toRotationMatrix() * before.base.rotation;
    const IkResult again = tracker.track(markers_at(model, after));
    EXPECT_TRUE(tracker.solved());
    EXPECT_LT(again.rms, 2e-3) << "found again " << 1e3 * again.rms << " mm off";
    // A gap of one frame in a steady stream keeps the fit it had (the last pose fits as well).
    for (int f = 0; f < 5; ++f) tracker.track(markers_at(model, after));
    tracker.track(none);
    EXPECT_LT(tracker.track(markers_at(model, after)).rms, 1e-3);
}

// The shipped body's right arm bent and twisted, and the joint values that put it in another branch: the forearm
// half a turn the other way (22 mm RMS, its hand's markers 100 mm off), the humerus turned up instead of down (57 mm
// RMS, 203 mm), and both.
namespace {

struct ArmInAnotherBranch {
    Configuration truth;
    std::vector<std::vector<std::pair<int, double>>> branches;  // (joint, value) put into the truth
};

ArmInAnotherBranch arm_in_another_branch(const BodyModel& model) {
    const auto joint = [&](const char* name) { return model.joint_index(name); };
    const double deg = M_PI / 180.0;
    ArmInAnotherBranch out{model.neutral(), {}};
    out.truth.base.position = Eigen::Vector3d(0.3, 0.95, -0.2);
    out.truth.joints[joint("rhumerus_rz")] = -20 * deg;
    out.truth.joints[joint("rhumerus_rx")] = -80 * deg;
    out.truth.joints[joint("rradius_rx")] = 20 * deg;
    out.truth.joints[joint("rwrist_ry")] = -120 * deg;
    const int wrist = joint("rwrist_ry"), humerus = joint("rhumerus_rx");
    out.branches = {{{wrist, 60 * deg}}, {{humerus, 60 * deg}}, {{humerus, 60 * deg}, {wrist, 60 * deg}}};
    return out;
}

}  // namespace

TEST(MarkerIk, AnArmStartedInAnotherBranchIsFoundAgain) {
    // A limb started in another branch settles in a local minimum that fits the markers next to its joints and
    // leaves the distal ones far off: on CMU's own skeleton of subject 135, a stream started at 5 of 36 frames of
    // the bundled take fitted an arm 33-91 mm RMS off (a forearm twisted half a turn, a humerus turned the other
    // way). initialize() tries a limb with a marker that far from other starts of its joints and keeps the best.
    const BodyModel model = shipped_body();
    const auto joint = [&](const char* name) { return model.joint_index(name); };
    const double deg = M_PI / 180.0;
    const auto [truth, branches] = arm_in_another_branch(model);
    const Eigen::Matrix3Xd observed = markers_at(model, truth);
    for (const auto& start : branches) {
        MarkerIk ik(model);
        Configuration state = truth;
        for (const auto& [j, value] : start) state.joints[j] = value;
        ASSERT_TRUE(ik.initialize(observed, state));
        IkResult r;
        for (int i = 0; i < 5; ++i) r = ik.solve(observed, state);
        const std::string started = model.joint_names()[static_cast<size_t>(start.front().first)];
        EXPECT_LT(r.rms, 1e-4) << started << ": " << 1e3 * r.rms << " mm RMS, "
                               << model.markers()[static_cast<size_t>(r.worst_marker)].name << " "
                               << 1e3 * r.max_error << " mm off";
        for (const char* name : {"rhumerus_rx", "rradius_rx", "rwrist_ry"})
            EXPECT_NEAR(state.joints[joint(name)], truth.joints[joint(name)], 1 * deg)
                << started << ", " << name << " (humerus rz " << state.joints[joint("rhumerus_rz")] / deg
                << ", ry " << state.joints[joint("rhumerus_ry")] / deg << " degrees)";
    }
}

TEST(MarkerIk, ALimbTrackedIntoAnotherBranchIsFoundAgain) {
    // Tracked through a straight arm, where the humerus' and the forearm's twists are one, an arm can follow the
    // wrong one and settle, as the elbow bends, into another branch: subject 13_29's virtual markers had the left
    // arm 10-70 mm off for the last 16 s of the take. track() tries a limb that fitted and no longer fits from the
    // starts initialize() tries; here the arm's state is put into the branches of the start test above.
    const BodyModel model = shipped_body();
    const auto [truth, branches] = arm_in_another_branch(model);
    const Eigen::Matrix3Xd observed = markers_at(model, truth);
    for (const auto& branch : branches) {
        MarkerIk ik(model);
        Configuration state = truth;
        ASSERT_TRUE(ik.initialize(observed, state));
        for (int f = 0; f < 3; ++f) ASSERT_LT(ik.track(observed, state).rms, 1e-4);  // fitted: the limbs armed
        for (const auto& [j, value] : branch) state.joints[j] = value;
        IkResult r = ik.track(observed, state);
        for (int f = 0; f < 5; ++f) r = ik.track(observed, state);
        EXPECT_LT(r.rms, 1e-4) << model.joint_names()[static_cast<size_t>(branch.front().first)] << ": "
                               << 1e3 * r.rms << " mm RMS, "
                               << model.markers()[static_cast<size_t>(r.worst_marker)].name << " "
                               << 1e3 * r.max_error << " mm off";
    }
}

TEST(MarkerIk, AHumerusBeyondTheAsfsLimitsIsFittedAndAStartTakesTheNearerBranchOfItsAngles) {
    // CMU's ASFs limit the humerus' rz (the arm raised or lowered from the T pose) to (-90, 90) degrees: an arm
    // hanging a little in front of the body is past it, and CMU's own fits pass it in a third of a walk's frames.
    // The shipped model's humeri are continuous; a ball joint's Euler angles then have two branches for one
    // rotation, (a, b, c) and (a + 180, 180 - b, c + 180), and a start takes the one nearer the zero pose.
    const BodyModel model = shipped_body();
    const auto joint = [&](const char* name) { return model.joint_index(name); };
    const double deg = M_PI / 180.0;
    for (const char* name : {"lhumerus_rz", "lhumerus_ry", "lhumerus_rx", "rhumerus_rz", "rhumerus_ry", "rhumerus_rx"})
        EXPECT_TRUE(model.lower_limits()[joint(name)] < -10 && model.upper_limits()[joint(name)] > 10) << name;
    Configuration truth = model.neutral();
    truth.base.position = Eigen::Vector3d(0.1, 0.95, 0.3);
    truth.joints[joint("lhumerus_rz")] = 115 * deg;  // across the front of the body
    truth.joints[joint("lhumerus_ry")] = -30 * deg;
    truth.joints[joint("lhumerus_rx")] = -20 * deg;
    truth.joints[joint("lradius_rx")] = 60 * deg;
    const Eigen::Matrix3Xd observed = markers_at(model, truth);
    Configuration other = truth;  // the same pose in the other branch
    other.joints[joint("lhumerus_rz")] += M_PI;
    other.joints[joint("lhumerus_ry")] = M_PI - other.joints[joint("lhumerus_ry")];
    other.joints[joint("lhumerus_rx")] += M_PI;
    for (const Configuration& start : {model.neutral(), other}) {
        MarkerIk ik(model);
        Configuration state = start;
        state.base = truth.base;
        ASSERT_TRUE(ik.initialize(observed, state));
        IkResult r;
        for (int i = 0; i < 5; ++i) r = ik.solve(observed, state);
        EXPECT_LT(r.rms, 1e-4) << 1e3 * r.rms << " mm RMS, "
                               << model.markers()[static_cast<size_t>(r.worst_marker)].name << " "
                               << 1e3 * r.max_error << " mm off";
        for (const char* name : {"lhumerus_rz", "lhumerus_ry", "lhumerus_rx", "lradius_rx"})
            EXPECT_NEAR(state.joints[joint(name)], truth.joints[joint(name)], 1 * deg) << name;
    }
}
