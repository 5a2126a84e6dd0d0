#include "primctl/engine/marker_learner.hpp"

#include <limits>

#include "primctl/common/error.hpp"

namespace primctl::engine {

void require_joint_width(const kinematics::BodyModel& model, const LearnerSettings& settings) {
    require(settings.segmentation.input_width == model.joint_count(), "the learner expects frames of ",
            settings.segmentation.input_width, " values, model '", model.name(), "' has ", model.joint_count(),
            " joints");
}

MarkerTracker::MarkerTracker(const kinematics::BodyModel& model, const kinematics::IkSettings& ik)
    : ik_(model, ik),
      state_(model.neutral()),
      invalid_frame_(Vector::Constant(model.joint_count(), std::numeric_limits<double>::quiet_NaN())) {}

kinematics::IkResult MarkerTracker::track(const Eigen::Ref<const Eigen::Matrix3Xd>& markers) {
    kinematics::IkResult result;
    if (!tracking_) {
        // First sight: place the body by a rigid fit, then let IK settle before the frame counts.
        if (ik_.initialize(markers, state_)) {
            for (int i = 0; i < 5; ++i) result = ik_.solve(markers, state_);
            tracking_ = result.status != kinematics::IkStatus::kTooFewMarkers;
        }
    } else {
        result = ik_.track(markers, state_);
    }
    solved_ = tracking_ && result.status != kinematics::IkStatus::kTooFewMarkers;
    return result;
}

void MarkerTracker::restart() {
    state_ = ik_.model().neutral();
    tracking_ = solved_ = false;
}

MarkerLearner::MarkerLearner(const kinematics::BodyModel& model, const kinematics::IkSettings& ik,
                             const LearnerSettings& settings)
    : MarkerLearner(model, ik, settings, clustering::PrimitiveTree(settings.tree), graph::PrimitiveGraph(), -1, 0) {}

MarkerLearner::MarkerLearner(const kinematics::BodyModel& model, const kinematics::IkSettings& ik,
                             const LearnerSettings& settings, clustering::PrimitiveTree tree,
                             graph::PrimitiveGraph graph, int last_primitive, Index first_segment)
    : tracker_(model, ik), learner_(settings, std::move(tree), std::move(graph), last_primitive, first_segment) {
    require_joint_width(model, settings);
}

MarkerStepResult MarkerLearner::step(const Eigen::Ref<const Eigen::Matrix3Xd>& markers, LearnerOutput& output) {
    MarkerStepResult result;
    result.ik = tracker_.track(markers);
    const Vector& frame = tracker_.frame();
    result.segmentation = learner_.step(frame.data(), static_cast<int>(frame.size()), output);
    return result;
}

}  // namespace primctl::engine
