#include "primctl/engine/robot_tracker.hpp"

#include <algorithm>
#include <limits>

#include "primctl/common/error.hpp"

namespace primctl::engine {

RobotTracker::RobotTracker(const kinematics::BodyModel& human, const kinematics::BodyModel& robot,
                           const kinematics::RetargetMap& map, const kinematics::RetargetSettings& settings,
                           std::vector<int> learned, const kinematics::Configuration* human_rest)
    : retargeter_(human, robot, map, settings, human_rest),
      learned_(std::move(learned)),
      output_(retargeter_.make_output()),
      frame_(Vector::Zero(static_cast<Index>(learned_.size()))),
      invalid_frame_(Vector::Constant(static_cast<Index>(learned_.size()), std::numeric_limits<double>::quiet_NaN())) {
    require(!learned_.empty(), "a robot learner needs at least one robot joint to learn");
    const std::vector<int>& active = retargeter_.active_joints();
    for (const int j : learned_) {
        require(j >= 0 && j < robot.joint_count(), "learned robot joint ", j, " is out of range [0, ",
                robot.joint_count(), ") of robot '", robot.name(), "'");
        require(std::find(active.begin(), active.end(), j) != active.end(), "robot joint '",
                robot.joint_names()[static_cast<size_t>(j)], "' is not moved by the retargeter: it cannot be learned");
    }
}

kinematics::RetargetStatus RobotTracker::track(const kinematics::Configuration& human, bool solved) {
    solved_ = solved;
    if (!solved) return output_.status;
    const kinematics::RetargetStatus status = retargeter_.step(human, output_);
    for (size_t k = 0; k < learned_.size(); ++k) frame_[static_cast<Index>(k)] = output_.robot.joints[learned_[k]];
    tracking_ = true;
    return status;
}

void RobotTracker::restart() {
    retargeter_.reset();
    tracking_ = solved_ = false;
}

}  // namespace primctl::engine
