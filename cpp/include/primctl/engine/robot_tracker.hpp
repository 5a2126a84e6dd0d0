#pragma once
// The pipeline in a robot's joint space: each frame's human configuration (the marker IK's result, or a joint
// stream of the human body model) retargeted to the robot by kinematics::Retargeter, and the robot joints a
// robot knowledge base learns gathered as the learner's input frame. Offline (`primctl learn --robot`) runs the
// same Retargeter over a whole recording first; the engine runs it frame by frame here, in real time. A frame
// whose human pose is unknown (the IK could not solve it) reaches the learner as an invalid frame (NaN), and
// the robot stays where it was. Allocates nothing per frame.
#include <vector>

#include "primctl/kinematics/retarget.hpp"

namespace primctl::engine {

class RobotTracker {
public:
    // `learned`: the robot joints the learner sees, in order; each must be one the retargeter moves (throws
    // primctl::Error naming it otherwise). `human` and `robot` must outlive the tracker. `human_rest`: the human
    // pose matched with the robot's rest (Retargeter's; nullptr: the human model's zero pose).
    RobotTracker(const kinematics::BodyModel& human, const kinematics::BodyModel& robot,
                 const kinematics::RetargetMap& map, const kinematics::RetargetSettings& settings,
                 std::vector<int> learned, const kinematics::Configuration* human_rest = nullptr);

    // The next frame: `solved` false when the human pose is not known this frame.
    kinematics::RetargetStatus track(const kinematics::Configuration& human, bool solved = true);
    // A new stream starts (another source, a counter gone back, a long gap): its first frame is solved from the
    // robot's rest without a velocity bound, as the first frame ever (Retargeter::reset), not from the last
    // stream's pose.
    void restart();
    // The learner's input frame after the last track(): the learned joints' values, or NaN.
    const Vector& frame() const { return solved_ ? frame_ : invalid_frame_; }
    // The robot's configuration after the last solved frame (valid once tracking()).
    const kinematics::Configuration& configuration() const { return output_.robot; }
    const kinematics::RetargetOutput& output() const { return output_; }
    bool tracking() const { return tracking_; }
    const std::vector<int>& learned_joints() const { return learned_; }
    const kinematics::Retargeter& retargeter() const { return retargeter_; }

private:
    kinematics::Retargeter retargeter_;
    std::vector<int> learned_;
    kinematics::RetargetOutput output_;
    Vector frame_, invalid_frame_;
    bool solved_ = false;
    bool tracking_ = false;
};

}  // namespace primctl::engine
