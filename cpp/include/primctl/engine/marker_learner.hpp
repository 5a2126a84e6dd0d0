#pragma once
// The learning pipeline fed with motion-capture markers: online IK turns each marker frame into the body's
// joint angles, which the Learner segments and clusters. A frame the IK cannot solve (too few markers) reaches
// the segmenter as an invalid frame and is handled by its invalid-frame policy.
#include "primctl/engine/learner.hpp"
#include "primctl/kinematics/marker_ik.hpp"

namespace primctl::engine {

struct MarkerStepResult {
    kinematics::IkResult ik;
    segmentation::StepStatus segmentation = segmentation::StepStatus::kAccepted;
};

// The IK half: follows the body from marker frame to marker frame (warm-started), and gives the learner's
// input frame (the joint angles, or NaN when the frame could not be solved). Allocates nothing per frame.
class MarkerTracker {
public:
    MarkerTracker(const kinematics::BodyModel& model, const kinematics::IkSettings& ik);

    // markers: 3 x M in the model's marker order, NaN columns occluded.
    kinematics::IkResult track(const Eigen::Ref<const Eigen::Matrix3Xd>& markers);
    // A new stream starts (another source, a counter gone back, a long gap): its first frame is placed as at
    // first sight, from the model's zero pose, not warm-started from the last stream's pose.
    void restart();
    // The learner's input frame after the last track(): the joint angles when solved, else NaN.
    const Vector& frame() const { return solved_ ? state_.joints : invalid_frame_; }

    // The body's pose after the last frame (valid once a frame was solved).
    const kinematics::Configuration& configuration() const { return state_; }
    bool tracking() const { return tracking_; }
    // The last track() solved its frame (frame() holds its joint angles).
    bool solved() const { return solved_; }
    // After track(): each marker's distance to the model's (metres), NaN for those not used.
    const Vector& marker_errors() const { return ik_.marker_errors(); }

private:
    kinematics::MarkerIk ik_;
    kinematics::Configuration state_;
    bool tracking_ = false;
    bool solved_ = false;
    Vector invalid_frame_;
};

class MarkerLearner {
public:
    // settings.segmentation.input_width must be the model's joint count (the IK output is the learner's input).
    MarkerLearner(const kinematics::BodyModel& model, const kinematics::IkSettings& ik,
                  const LearnerSettings& settings);
    MarkerLearner(const kinematics::BodyModel& model, const kinematics::IkSettings& ik, const LearnerSettings& settings,
                  clustering::PrimitiveTree tree, graph::PrimitiveGraph graph, int last_primitive, Index first_segment);

    // markers: 3 x M in the model's marker order, NaN columns occluded.
    MarkerStepResult step(const Eigen::Ref<const Eigen::Matrix3Xd>& markers, LearnerOutput& output);
    void finish(LearnerOutput& output) { learner_.finish(output); }

    const Learner& learner() const { return learner_; }
    // The body's pose after the last step (valid once a frame was solved).
    const kinematics::Configuration& configuration() const { return tracker_.configuration(); }
    bool tracking() const { return tracker_.tracking(); }

private:
    MarkerTracker tracker_;
    Learner learner_;
};

// Throws primctl::Error unless the learner's input width is the model's joint count.
void require_joint_width(const kinematics::BodyModel& model, const LearnerSettings& settings);

}  // namespace primctl::engine
