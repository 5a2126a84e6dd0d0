#pragma once
// Retargeting a human body's motion to a robot, frame by frame: key bodies of the human model (pelvis, torso,
// head, upper arms, forearms, hands, thighs, shins, feet) are mapped to robot links; each frame their positions
// are scaled limb by limb to the robot's size (the chain of key bodies from the pelvis, every link of it
// stretched by the ratio of the robot's to the human's rest-pose length), their orientations carried over with
// the offset the two bodies have in their rest poses, and the robot's joints solved for by a weighted
// Levenberg-Marquardt IK whose box is the joint position limits intersected with what the velocity limits allow
// since the previous frame. A foot whose human counterpart is low and slow is planted: its target is pinned
// where it landed, flat on the floor, until the human foot lifts (for lift_time: marker noise crosses the release
// in single frames); sole points never go below the floor.
// Nothing is allocated per frame.
#include <Eigen/Cholesky>
#include <string>
#include <vector>

#include "primctl/common/settings_table.hpp"
#include "primctl/kinematics/body_model.hpp"

namespace primctl::kinematics {

// A human link whose motion a robot link follows.
struct KeyBody {
    std::string name;                 // "left_forearm"
    std::string human_link;
    std::string robot_link;
    std::string parent;               // the key body this one's position is scaled from; "" for the root (first)
    double position_weight = 1.0;     // per metre of error
    double orientation_weight = 0.0;  // per radian of error
    // How its rest orientations are matched: kBone turns the human's rest frame by the least rotation that lays
    // its bone (to its one child key body) along the robot's, so that a T-pose human and an arms-down robot
    // agree about what "arm down" is; kParent takes its parent's turn (a hand with its forearm); kRest none.
    enum class Align { kAuto, kBone, kParent, kRest } align = Align::kAuto;  // kAuto: kBone with one child, else kRest
};

// A key body that stands on the floor: its sole points (robot link frame, metres) stay at or above z = 0.
struct Foot {
    std::string body;
    std::vector<Eigen::Vector3d> sole;
};

// What a robot's retargeting needs beside its URDF (shipped as TOML per robot, docs/retargeting.md).
struct RetargetMap {
    std::vector<KeyBody> bodies;   // the first is the root (the pelvis); parents come before children
    std::vector<Foot> feet;        // exactly two: left, then right
    Vector velocity_limits;        // per robot joint (rad/s or m/s); <= 0 or not finite: none
};

struct RetargetSettings {
    double frame_rate = 120.0;          // input frames per second: the velocity bound per frame is v / frame_rate
    int max_iterations = 10;            // Levenberg-Marquardt iterations per frame (the first frame: 10 times)
    double tolerance = 1e-4;            // stop when a step lowers the cost by less than this fraction
    double smoothing = 0.05;            // weight on each joint's change since the previous frame (per radian)
    double rest_weight = 0.01;          // weight pulling joints toward zero: the part of the body no target pins
    double floor_weight = 30.0;         // per metre a sole point is below the floor
    double human_ankle_height = 0.06;   // a standing human's ankle above the floor (the recording's up axis, m;
                                        // CMU: the floor is y = 0, the ankle 5-7 cm above it)
    double contact_height = 0.05;       // a foot is planted when its ankle is at most this far above its standing
    double contact_speed = 0.3;         // height (metres) and slower than this (m/s, horizontal), both measured
                                        // on the human (the robot's targets divided by the pelvis scale)
    double release_factor = 1.5;        // a planted foot lifts at release_factor times either threshold, held
    double lift_time = 0.025;           // this long (s): marker noise (1-2 mm) crosses it in single frames
    double release_frames = 12.0;       // after a foot lifts, its pinned offset fades out over these frames
    double planted_weight = 5.0;        // a planted foot's weights are multiplied by this (the pelvis yields)
};

PRIMCTL_SETTINGS_TABLE(RetargetSettings, "retarget",
    PRIMCTL_SETTING(frame_rate, {1, 10000}, "input frames per second (the velocity bound per frame is v / rate)"),
    PRIMCTL_SETTING(max_iterations, {1, 1000}, "Levenberg-Marquardt iterations per frame"),
    PRIMCTL_SETTING(tolerance, {0, 1}, "stop when a step lowers the cost by less than this fraction"),
    PRIMCTL_SETTING(smoothing, {0, 1e6}, "weight on each joint's change since the previous frame"),
    PRIMCTL_SETTING(rest_weight, {0, 1e6}, "weight pulling joints toward zero"),
    PRIMCTL_SETTING(floor_weight, {0, 1e9}, "weight per metre a sole point is below the floor"),
    PRIMCTL_SETTING(human_ankle_height, {-1000, 1000}, "a standing human's ankle height in the recording (m)"),
    PRIMCTL_SETTING(contact_height, {0, 10}, "planted: the human ankle at most this above its standing height (m)"),
    PRIMCTL_SETTING(contact_speed, {0, 100}, "planted: the human foot slower than this (m/s, horizontal)"),
    PRIMCTL_SETTING(release_factor, {1, 100}, "a planted foot lifts at this factor times either threshold"),
    PRIMCTL_SETTING(lift_time, {0, 10}, "... held this long (s; 0: one frame)"),
    PRIMCTL_SETTING(release_frames, {0, 10000}, "frames over which a lifted foot's pinned offset fades out"),
    PRIMCTL_SETTING(planted_weight, {0, 1e6}, "factor on a planted foot's weights"))

// The velocity limits of a URDF's joints in `model`'s joint order (0 where the URDF gives none).
Vector joint_velocity_limits(const std::string& urdf_xml, const BodyModel& model, const std::string& source = "<urdf>");

// What each joint of a robot may do when it is moved: its position limits and velocity limit (0: none), a
// master's narrowed so that its mimic joints stay within theirs. The retargeter's box and generated motion's.
struct JointBounds {
    Vector lower, upper, velocity;
};
JointBounds joint_bounds(const BodyModel& robot, const Vector& velocity_limits);

enum class RetargetStatus { kConverged, kMaxIterations };

// One frame's result beside the robot configuration (sized by the Retargeter; written by step()).
struct RetargetOutput {
    Configuration robot;
    RetargetStatus status = RetargetStatus::kConverged;
    int iterations = 0;
    Vector position_errors;         // per key body: distance of the robot link to its scaled target (metres)
    Eigen::Matrix3Xd targets;       // per key body: the scaled target position (robot world)
    std::vector<char> planted;      // per foot
    double floor_penetration = 0.0; // deepest sole point below the floor (metres, >= 0)
};

class Retargeter {
public:
    // Throws primctl::Error naming the key body, link or joint that does not fit the models. The rest poses
    // matched are the robot's zero configuration and `human_rest` (none: the human's zero configuration), which
    // must stand as the robot's does (a BVH file's: python/primctl/pipeline/retarget.py, bvh_rest_pose).
    Retargeter(const BodyModel& human, const BodyModel& robot, const RetargetMap& map,
               const RetargetSettings& settings = {}, const Configuration* human_rest = nullptr);

    // The next frame: the human configuration in, the robot's out (`output` sized by make_output()). The first
    // frame after construction or reset() is solved from the robot's rest pose without a velocity bound.
    RetargetStatus step(const Configuration& human, RetargetOutput& output);
    void reset();
    RetargetOutput make_output() const;

    const BodyModel& human() const { return human_; }
    const BodyModel& robot() const { return robot_; }
    const RetargetMap& map() const { return map_; }
    const RetargetSettings& settings() const { return settings_; }
    // Per key body: robot length / human length of its link to the parent (the root: pelvis heights).
    const Vector& scales() const { return scales_; }
    // The joints the IK moves (ancestors of a key body; for a mimic joint among them, its master), in the robot's
    // joint order; the others stay at rest, mimic joints follow their masters.
    const std::vector<int>& active_joints() const { return active_; }

private:
    void targets_of(const Configuration& human);
    void update_contacts();
    double evaluate(const Configuration& robot, const Configuration& previous);
    void build_system(const Configuration& robot, const Configuration& previous);
    void solve(Configuration& robot, const Configuration& previous, int max_iterations, bool bounded,
               RetargetOutput& output);

    const BodyModel& human_;
    const BodyModel& robot_;
    RetargetMap map_;
    RetargetSettings settings_;
    ForwardKinematics human_fk_, robot_fk_;
    // Per key body: links, parent key body, scale, orientation offset (the robot's rest rotation in the aligned
    // human frame) and the map of the human offset from the parent (its frame) onto the robot's.
    std::vector<int> human_links_, robot_links_, parents_;
    Vector scales_;
    std::vector<Eigen::Matrix3d> rotation_offsets_, offset_maps_;
    std::vector<std::vector<int>> chain_joints_;  // the joints that move its robot link
    Eigen::Matrix3d alignment_ = Eigen::Matrix3d::Identity();  // human world -> robot world
    Eigen::Vector3d human_up_ = Eigen::Vector3d::UnitZ();
    // Per foot.
    std::vector<int> foot_bodies_;
    std::vector<double> standing_heights_;          // robot ankle height above the floor at rest
    std::vector<Eigen::Matrix3d> rest_foot_rotations_;
    double robot_floor_offset_ = 0.0;               // z of the lowest sole point at rest, base at the origin
    // Per robot joint.
    std::vector<int> active_, active_column_;       // active joints; a joint's column among them (-1: none)
    std::vector<Eigen::Vector3d> joint_axes_;       // axis in its child link's frame
    std::vector<char> prismatic_;
    std::vector<int> joint_links_;                  // its child link
    std::vector<double> column_factors_;            // on its column's: a mimic's multiplier (its master's column)
    Vector box_lower_, box_upper_, box_velocity_;   // position and velocity bounds (0: none), a master's holding
                                                    // its mimics within theirs
    // Per frame (preallocated).
    Eigen::Matrix3Xd human_positions_, target_positions_, previous_targets_;
    std::vector<Eigen::Matrix3d> human_rotations_, target_rotations_;
    std::vector<char> planted_;
    std::vector<int> lifting_;                      // per foot: frames in a row a planted foot was beyond release
    int lift_frames_ = 1;                           // lift_time in frames, at least one
    std::vector<Eigen::Vector3d> pins_, fading_;    // per foot: pinned target, offset fading after a lift
    std::vector<Eigen::Matrix3d> pin_rotations_;
    std::vector<double> fade_left_;
    bool started_ = false;
    Configuration current_, previous_, candidate_;
    Vector position_weights_, orientation_weights_;  // this frame's, per key body
    Vector lower_, upper_;                          // this frame's box per active joint
    Matrix jacobian_, normal_, reduced_;
    Vector residual_, gradient_, reduced_gradient_, step_;
    std::vector<char> held_;
    Eigen::LDLT<Matrix> solver_;
};

}  // namespace primctl::kinematics
