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

class MarkerLearner {
public:
    // settings.segmentation.input_width must be the model's joint count (the IK output is the learner's input).
    MarkerLearner(const kinematics::BodyModel& model, const kinematics::IkSettings& ik, const LearnerSettings& settings);
    MarkerLearner(const kinematics::BodyModel& model, const kinematics::IkSettings& ik, const LearnerSettings& settings,
                  clustering::PrimitiveTree tree, graph::PrimitiveGraph graph, int last_primitive, Index first_segment);

    // markers: 3 x M in the model's marker order, NaN columns occluded.
    MarkerStepResult step(const Eigen::Ref<const Eigen::Matrix3Xd>& markers, LearnerOutput& output);
    void finish(LearnerOutput& output) { learner_.finish(output); }

    const Learner& learner() const { return learner_; }
    // The body's pose after the last step (valid once a frame was solved).
    const kinematics::Configuration& configuration() const { return state_; }
    bool tracking() const { return tracking_; }

private:
    const kinematics::BodyModel& model_;
    kinematics::MarkerIk ik_;
    Learner learner_;
    kinematics::Configuration state_;
    bool tracking_ = false;
    Vector invalid_frame_;
};

}  // namespace primctl::engine
