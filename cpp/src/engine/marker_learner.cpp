#include "primctl/engine/marker_learner.hpp"

#include <limits>

#include "primctl/common/error.hpp"

namespace primctl::engine {

MarkerLearner::MarkerLearner(const kinematics::BodyModel& model, const kinematics::IkSettings& ik,
                             const LearnerSettings& settings)
    : MarkerLearner(model, ik, settings, clustering::PrimitiveTree(settings.tree), graph::PrimitiveGraph(), -1, 0) {}

MarkerLearner::MarkerLearner(const kinematics::BodyModel& model, const kinematics::IkSettings& ik,
                             const LearnerSettings& settings, clustering::PrimitiveTree tree, graph::PrimitiveGraph graph,
                             int last_primitive, Index first_segment)
    : model_(model), ik_(model, ik), learner_(settings, std::move(tree), std::move(graph), last_primitive, first_segment),
      state_(model.neutral()),
      invalid_frame_(Vector::Constant(model.joint_count(), std::numeric_limits<double>::quiet_NaN())) {
    require(settings.segmentation.input_width == model.joint_count(), "the learner expects frames of ",
            settings.segmentation.input_width, " values, model '", model.name(), "' has ", model.joint_count(), " joints");
}

MarkerStepResult MarkerLearner::step(const Eigen::Ref<const Eigen::Matrix3Xd>& markers, LearnerOutput& output) {
    MarkerStepResult result;
    if (!tracking_) {
        // First sight: place the body by a rigid fit, then let IK settle before the frame counts.
        if (ik_.initialize(markers, state_)) {
            for (int i = 0; i < 5; ++i) result.ik = ik_.solve(markers, state_);
            tracking_ = result.ik.status != kinematics::IkStatus::kTooFewMarkers;
        }
    } else {
        result.ik = ik_.solve(markers, state_);
    }
    const bool solved = tracking_ && result.ik.status != kinematics::IkStatus::kTooFewMarkers;
    const Vector& frame = solved ? state_.joints : invalid_frame_;
    result.segmentation = learner_.step(frame.data(), static_cast<int>(frame.size()), output);
    return result;
}

}  // namespace primctl::engine
