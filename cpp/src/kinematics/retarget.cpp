#include "primctl/kinematics/retarget.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <urdf_parser/urdf_parser.h>

#include "primctl/common/error.hpp"
#include "urdf_parsing.hpp"
#include "primctl/kinematics/rotation.hpp"

namespace primctl::kinematics {

namespace {

// The rotation vector of R (log map), stable near 0 and pi.
Eigen::Vector3d log_of(const Eigen::Matrix3d& rotation) {
    const Eigen::AngleAxisd turn(rotation);
    return turn.angle() * turn.axis();
}

// The least rotation taking direction a onto direction b (both non-zero).
Eigen::Matrix3d least_rotation(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return Eigen::Quaterniond::FromTwoVectors(a, b).toRotationMatrix();
}

Eigen::Vector3d horizontal(const Eigen::Vector3d& v) { return {v.x(), v.y(), 0.0}; }

// An orthonormal frame (forward, left, up) from a left and an up direction.
Eigen::Matrix3d body_axes(const Eigen::Vector3d& left_direction, const Eigen::Vector3d& up, const std::string& what) {
    const Eigen::Vector3d u = up.normalized();
    const Eigen::Vector3d l = left_direction - left_direction.dot(u) * u;
    require(l.norm() > 1e-6, what, ": the feet are not apart sideways in the rest pose (cannot tell left from right)");
    Eigen::Matrix3d axes;
    axes.col(1) = l.normalized();
    axes.col(2) = u;
    axes.col(0) = axes.col(1).cross(axes.col(2));
    return axes;
}

// A model's link names, for a refusal that names one it does not have.
std::string listed(const std::vector<std::string>& names) {
    std::string out;
    for (const std::string& name : names) out += (out.empty() ? "" : ", ") + name;
    return out;
}

}  // namespace

JointBounds joint_bounds(const BodyModel& robot, const Vector& velocity_limits) {
    require(velocity_limits.size() == robot.joint_count(), "velocity_limits has ", velocity_limits.size(),
            " entries, robot '", robot.name(), "' has ", robot.joint_count(), " joints");
    JointBounds out{robot.lower_limits(), robot.upper_limits(), velocity_limits};
    for (Index j = 0; j < out.velocity.size(); ++j)
        if (!(std::isfinite(out.velocity[j]) && out.velocity[j] > 0)) out.velocity[j] = 0.0;
    for (const JointMimic& mimic : robot.mimics()) {
        const double m = mimic.multiplier;
        if (m == 0.0) continue;
        const double a = (robot.lower_limits()[mimic.joint] - mimic.offset) / m;
        const double b = (robot.upper_limits()[mimic.joint] - mimic.offset) / m;
        out.lower[mimic.master] = std::max(out.lower[mimic.master], std::min(a, b));
        out.upper[mimic.master] = std::min(out.upper[mimic.master], std::max(a, b));
        require(out.lower[mimic.master] <= out.upper[mimic.master], "robot '", robot.name(), "': joint '",
                robot.joint_names()[static_cast<size_t>(mimic.joint)], "' mimics '",
                robot.joint_names()[static_cast<size_t>(mimic.master)], "', and no value within the limits of '",
                robot.joint_names()[static_cast<size_t>(mimic.master)], "' puts it within its own");
        const double v = velocity_limits[mimic.joint];
        if (std::isfinite(v) && v > 0) {
            const double through = v / std::abs(m);
            double& bound = out.velocity[mimic.master];
            bound = bound > 0 ? std::min(bound, through) : through;
        }
    }
    return out;
}

Vector joint_velocity_limits(const std::string& urdf_xml, const BodyModel& model, const std::string& source) {
    const urdf::ModelInterfaceSharedPtr parsed = parse_urdf(urdf_xml, source);
    Vector limits = Vector::Zero(model.joint_count());
    for (int j = 0; j < model.joint_count(); ++j) {
        const urdf::JointConstSharedPtr joint = parsed->getJoint(model.joint_names()[static_cast<size_t>(j)]);
        require(joint != nullptr, source, ": joint '", model.joint_names()[static_cast<size_t>(j)],
                "' of the model is not in this URDF");
        // (a speed: 0 or none is no limit; a negative one is a sign typed by mistake, not "no limit")
        require(!joint->limits || !(joint->limits->velocity < 0), source, ": joint '", joint->name,
                "' has a negative velocity limit (", joint->limits ? joint->limits->velocity : 0.0,
                "); a joint's velocity limit is a speed, 0 for none");
        if (joint->limits && std::isfinite(joint->limits->velocity) && joint->limits->velocity > 0)
            limits[j] = joint->limits->velocity;
    }
    return limits;
}

Retargeter::Retargeter(const BodyModel& human, const BodyModel& robot, const RetargetMap& map,
                       const RetargetSettings& settings, const Configuration* human_rest_pose)
    : human_(human), robot_(robot), map_(map), settings_(validate(settings)), human_fk_(human), robot_fk_(robot) {
    const size_t B = map.bodies.size();
    require(B >= 2, "a retarget map needs at least two key bodies (the root and one more), got ", B);
    require(map.feet.size() == 2, "a retarget map needs exactly two feet (left, then right), got ", map.feet.size());
    require(map.velocity_limits.size() == robot.joint_count(), "velocity_limits has ", map.velocity_limits.size(),
            " entries, robot '", robot.name(), "' has ", robot.joint_count(), " joints");
    for (size_t k = 0; k < B; ++k) {
        const KeyBody& body = map.bodies[k];
        const int h = human.link_index(body.human_link), r = robot.link_index(body.robot_link);
        require(h >= 0, "key body '", body.name, "': human link '", body.human_link, "' is not in model '",
                human.name(), "' (its links: ", listed(human.link_names()), ")");
        require(r >= 0, "key body '", body.name, "': robot link '", body.robot_link, "' is not in robot '",
                robot.name(), "' (its links: ", listed(robot.link_names()), ")");
        require(body.position_weight >= 0 && std::isfinite(body.position_weight) && body.orientation_weight >= 0 &&
                    std::isfinite(body.orientation_weight),
                "key body '", body.name, "': weights must be finite and >= 0, got ", body.position_weight, ", ",
                body.orientation_weight);
        int parent = -1;
        if (k == 0) {
            require(body.parent.empty(), "key body '", body.name, "' is the root (first) and cannot have parent '",
                    body.parent, "'");
        } else {
            for (size_t p = 0; p < k; ++p)
                if (map.bodies[p].name == body.parent) parent = static_cast<int>(p);
            require(parent >= 0, "key body '", body.name, "': parent '", body.parent,
                    "' is not a key body listed before it");
        }
        for (size_t p = 0; p < k; ++p)
            require(map.bodies[p].name != body.name, "key body '", body.name, "' is defined twice");
        human_links_.push_back(h);
        robot_links_.push_back(r);
        parents_.push_back(parent);
    }
    for (const Foot& foot : map.feet) {
        int body = -1;
        for (size_t k = 0; k < B; ++k)
            if (map.bodies[k].name == foot.body) body = static_cast<int>(k);
        require(body > 0, "foot '", foot.body, "' is not a key body (other than the root)");
        require(!foot.sole.empty(), "foot '", foot.body, "' has no sole points");
        foot_bodies_.push_back(body);
    }
    for (Index j = 0; j < map.velocity_limits.size(); ++j)
        require(!std::isnan(map.velocity_limits[j]), "velocity_limits[", j, "] is NaN");

    // Joint axes (in the child link's frame, where a joint turns about the same axis whatever its value) and
    // the joints the IK moves: every ancestor joint of a key body.
    const int J = robot.joint_count();
    joint_axes_.assign(static_cast<size_t>(J), Eigen::Vector3d::UnitZ());
    prismatic_.assign(static_cast<size_t>(J), 0);
    joint_links_.assign(static_cast<size_t>(J), -1);
    const auto& segments = robot.tree().getSegments();
    for (int l = 1; l < static_cast<int>(robot.link_names().size()); ++l) {
        const int j = robot.joint_of_link(l);
        if (j < 0) continue;
        const KDL::Segment& segment = GetTreeElementSegment(segments.at(robot.link_names()[static_cast<size_t>(l)]));
        const KDL::Joint& joint = segment.getJoint();
        // The axis in the segment's base (parent) frame; the child frame at q = 0 is the segment's tip.
        const KDL::Vector in_parent = joint.JointAxis();
        const KDL::Vector in_child = segment.pose(0.0).M.Inverse() * in_parent;
        joint_axes_[static_cast<size_t>(j)] = Eigen::Vector3d(in_child.x(), in_child.y(), in_child.z()).normalized();
        prismatic_[static_cast<size_t>(j)] = joint.getType() == KDL::Joint::TransAxis ? 1 : 0;
        joint_links_[static_cast<size_t>(j)] = l;
    }
    // A mimic joint is not solved for: it turns with its master, whose column carries it (times its multiplier),
    // and whose box keeps it within its own position and velocity limits.
    std::vector<int> master(static_cast<size_t>(J));
    column_factors_.assign(static_cast<size_t>(J), 1.0);
    for (int j = 0; j < J; ++j) master[static_cast<size_t>(j)] = j;
    for (const JointMimic& mimic : robot.mimics()) {
        master[static_cast<size_t>(mimic.joint)] = mimic.master;
        column_factors_[static_cast<size_t>(mimic.joint)] = mimic.multiplier;
    }
    std::vector<char> moves(static_cast<size_t>(J), 0);
    for (int link : robot_links_)
        for (int l = link; l > 0; l = robot.parent_link(l))
            if (robot.joint_of_link(l) >= 0)
                moves[static_cast<size_t>(master[static_cast<size_t>(robot.joint_of_link(l))])] = 1;
    std::vector<int> column(static_cast<size_t>(J), -1);
    for (int j = 0; j < J; ++j)
        if (moves[static_cast<size_t>(j)]) {
            column[static_cast<size_t>(j)] = static_cast<int>(active_.size());
            active_.push_back(j);
        }
    require(!active_.empty(), "no joint of robot '", robot.name(),
            "' moves a key body (the joints above their links are all fixed)");
    for (const JointMimic& mimic : robot.mimics())
        column[static_cast<size_t>(mimic.joint)] = column[static_cast<size_t>(mimic.master)];
    const JointBounds bounds = joint_bounds(robot, map.velocity_limits);
    box_lower_ = bounds.lower;
    box_upper_ = bounds.upper;
    box_velocity_ = bounds.velocity;
    for (int link : robot_links_) {
        std::vector<int> chain;
        for (int l = link; l > 0; l = robot.parent_link(l))
            if (robot.joint_of_link(l) >= 0) chain.push_back(robot.joint_of_link(l));
        chain_joints_.push_back(chain);
    }
    active_column_ = column;

    // Rest poses: both bodies at their zero configuration (base at the origin, unturned), or the human's given.
    if (human_rest_pose != nullptr)
        require(human_rest_pose->joints.size() == human.joint_count() && human_rest_pose->joints.allFinite() &&
                    human_rest_pose->base.position.allFinite() && human_rest_pose->base.rotation.allFinite(),
                "the human rest pose has ", human_rest_pose->joints.size(), " joint values (model '", human.name(),
                "' has ", human.joint_count(), ") or values that are not finite");
    const Configuration human_rest = human_rest_pose != nullptr ? *human_rest_pose : human.neutral();
    Configuration robot_rest = robot.neutral();
    human_fk_.compute(human_rest);
    robot_fk_.compute(robot_rest);
    auto human_position = [&](size_t k) { return human_fk_.link_frame(human_links_[k]).translation(); };
    auto robot_position = [&](size_t k) { return robot_fk_.link_frame(robot_links_[k]).translation(); };
    // The floor under the robot at rest: its lowest sole point.
    robot_floor_offset_ = 1e300;
    for (size_t f = 0; f < 2; ++f) {
        const Eigen::Isometry3d& frame = robot_fk_.link_frame(robot_links_[static_cast<size_t>(foot_bodies_[f])]);
        for (const Eigen::Vector3d& point : map.feet[f].sole)
            robot_floor_offset_ = std::min(robot_floor_offset_, (frame * point).z());
    }
    for (size_t f = 0; f < 2; ++f) {
        const size_t k = static_cast<size_t>(foot_bodies_[f]);
        standing_heights_.push_back(robot_position(k).z() - robot_floor_offset_);
        rest_foot_rotations_.push_back(robot_fk_.link_frame(robot_links_[k]).linear());
    }
    // The human world's up: from the feet to the pelvis at rest; left: from the right foot to the left one. The
    // robot's up is its URDF's z. `alignment_` turns the human's (forward, left, up) onto the robot's.
    const Eigen::Vector3d human_feet = 0.5 * (human_position(static_cast<size_t>(foot_bodies_[0])) +
                                              human_position(static_cast<size_t>(foot_bodies_[1])));
    human_up_ = (human_position(0) - human_feet).normalized();
    const Eigen::Matrix3d human_axes = body_axes(human_position(static_cast<size_t>(foot_bodies_[0])) -
                                                     human_position(static_cast<size_t>(foot_bodies_[1])),
                                                 human_up_, "human model '" + human.name() + "'");
    const Eigen::Matrix3d robot_axes = body_axes(robot_position(static_cast<size_t>(foot_bodies_[0])) -
                                                     robot_position(static_cast<size_t>(foot_bodies_[1])),
                                                 Eigen::Vector3d::UnitZ(), "robot '" + robot.name() + "'");
    alignment_ = robot_axes * human_axes.transpose();

    // A map following the human's left with the robot's right, or a limb with a link of another limb, makes a
    // robot move nothing like the human, with every check met: refused. Each key body's robot link hangs below
    // its parent key body's in the URDF's tree and its human link below its parent's in the human model (a hand
    // on lfoot was retargeted, the hand chasing the foot), two key bodies follow two links, and a key body
    // clearly to one side of the pelvis at rest (5 % of the legs' length) is on that side on both bodies.
    const auto hangs_below = [](const BodyModel& model, int link, int above) {
        while (link > 0 && link != above) link = model.parent_link(link);
        return link == above;
    };
    for (size_t k = 0; k < B; ++k) {
        for (size_t p = 0; p < k; ++p)
            require(robot_links_[p] != robot_links_[k], "key bodies '", map.bodies[p].name, "' and '",
                    map.bodies[k].name, "' both follow robot link '", map.bodies[k].robot_link, "'");
        if (k == 0) continue;
        const size_t parent = static_cast<size_t>(parents_[k]);
        const KeyBody& body = map.bodies[k];
        const KeyBody& above = map.bodies[parent];
        require(hangs_below(robot, robot_links_[k], robot_links_[parent]), "key body '", body.name, "': robot link '",
                body.robot_link, "' does not hang below '", above.robot_link, "' (the link of its parent, '",
                above.name, "') in the URDF: a limb followed by another's link?");
        require(hangs_below(human, human_links_[k], human_links_[parent]), "key body '", body.name, "': human link '",
                body.human_link, "' does not hang below '", above.human_link, "' (the human link of its parent, '",
                above.name, "') in model '", human.name(), "': a limb following another's link (a hand on lfoot)?");
    }
    {
        double human_legs = 0.0, robot_legs = 0.0;
        for (size_t f = 0; f < 2; ++f) {
            const size_t k = static_cast<size_t>(foot_bodies_[f]);
            human_legs += 0.5 * (human_position(0) - human_position(k)).dot(human_up_);
            robot_legs += 0.5 * (robot_position(0).z() - robot_position(k).z());
        }
        for (size_t k = 1; k < B && human_legs > 1e-3 && robot_legs > 1e-3; ++k) {  // (else refused below)
            const double human_side = (human_position(k) - human_position(0)).dot(human_axes.col(1));
            const double robot_side = (robot_position(k) - robot_position(0)).dot(robot_axes.col(1));
            const bool human_clear = std::abs(human_side) > 0.05 * human_legs;
            const bool robot_clear = std::abs(robot_side) > 0.05 * robot_legs;
            auto side = [](double s) { return s > 0 ? "left" : "right"; };
            require(!(human_clear && robot_clear && (human_side > 0) != (robot_side > 0)), "key body '",
                    map.bodies[k].name, "': human link '", map.bodies[k].human_link, "' is ", std::abs(human_side),
                    " m to the ", side(human_side), " of '", map.bodies[0].human_link, "' at rest, robot link '",
                    map.bodies[k].robot_link, "' ", std::abs(robot_side), " m to the ", side(robot_side), " of '",
                    map.bodies[0].robot_link, "' (left and right as the feet '", map.bodies[foot_bodies_[0]].name,
                    "' and '", map.bodies[foot_bodies_[1]].name, "' have them): left and right swapped?");
        }
    }

    // Orientation offsets: the robot key body's rest rotation in the (aligned, bone-turned) human one's frame.
    std::vector<int> children(B, 0), first_child(B, -1);
    for (size_t k = 1; k < B; ++k) {
        const int p = parents_[k];
        if (children[static_cast<size_t>(p)]++ == 0) first_child[static_cast<size_t>(p)] = static_cast<int>(k);
    }
    std::vector<Eigen::Matrix3d> turns(B, Eigen::Matrix3d::Identity());
    rotation_offsets_.assign(B, Eigen::Matrix3d::Identity());
    for (size_t k = 0; k < B; ++k) {
        KeyBody::Align align = map.bodies[k].align;
        if (align == KeyBody::Align::kAuto) align = children[k] == 1 ? KeyBody::Align::kBone : KeyBody::Align::kRest;
        if (align == KeyBody::Align::kBone) {
            require(children[k] == 1, "key body '", map.bodies[k].name, "' aligns by its bone but has ", children[k],
                    " child key bodies (it needs exactly one)");
            const size_t c = static_cast<size_t>(first_child[k]);
            const Eigen::Vector3d human_bone = alignment_ * (human_position(c) - human_position(k));
            const Eigen::Vector3d robot_bone = robot_position(c) - robot_position(k);
            require(human_bone.norm() > 1e-6 && robot_bone.norm() > 1e-6, "key body '", map.bodies[k].name,
                    "' aligns by its bone, but it and '", map.bodies[c].name, "' are at one place at rest");
            turns[k] = least_rotation(human_bone, robot_bone);
        } else if (align == KeyBody::Align::kParent) {
            require(k > 0, "the root key body '", map.bodies[k].name, "' has no parent to align with");
            turns[k] = turns[static_cast<size_t>(parents_[k])];
        }
        const Eigen::Matrix3d human_rotation = turns[k] * alignment_ * human_fk_.link_frame(human_links_[k]).linear();
        rotation_offsets_[k] = human_rotation.transpose() * robot_fk_.link_frame(robot_links_[k]).linear();
    }
    // Position maps: a key body's offset from its parent, in the parent's human frame, turned and stretched onto
    // the robot's rest offset (in the same frame through the parent's orientation offset).
    scales_ = Vector::Ones(static_cast<Index>(B));
    offset_maps_.assign(B, Eigen::Matrix3d::Identity());
    double legs_human = 0.0, legs_robot = 0.0;
    for (size_t f = 0; f < 2; ++f) {
        const size_t k = static_cast<size_t>(foot_bodies_[f]);
        legs_human += (human_position(0) - human_position(k)).dot(human_up_);
        legs_robot += robot_position(0).z() - robot_position(k).z();
    }
    require(legs_human > 1e-3 && legs_robot > 1e-3, "the root key body '", map.bodies[0].name,
            "' must be above the feet at rest (human ", legs_human / 2, " m, robot ", legs_robot / 2, " m)");
    scales_[0] = legs_robot / legs_human;
    for (size_t k = 1; k < B; ++k) {
        const size_t p = static_cast<size_t>(parents_[k]);
        const Eigen::Matrix3d& human_parent = human_fk_.link_frame(human_links_[p]).linear();
        const Eigen::Matrix3d& robot_parent = robot_fk_.link_frame(robot_links_[p]).linear();
        const Eigen::Vector3d v = human_parent.transpose() * (human_position(k) - human_position(p));
        const Eigen::Vector3d u =
            rotation_offsets_[p] * (robot_parent.transpose() * (robot_position(k) - robot_position(p)));
        if (u.norm() < 1e-9) {  // the robot's key body sits on its parent's origin: so does the target
            scales_[static_cast<Index>(k)] = 0.0;
            offset_maps_[k].setZero();
            continue;
        }
        require(v.norm() > 1e-6, "key body '", map.bodies[k].name, "': human link '", map.bodies[k].human_link,
                "' is at the place of its parent's '", map.bodies[p].human_link, "' at rest (no length to scale)");
        scales_[static_cast<Index>(k)] = u.norm() / v.norm();
        offset_maps_[k] = scales_[static_cast<Index>(k)] * least_rotation(v, u);
    }

    // Per-frame buffers.
    human_positions_ = Eigen::Matrix3Xd::Zero(3, static_cast<Index>(B));
    target_positions_ = human_positions_;
    previous_targets_ = human_positions_;
    human_rotations_.assign(B, Eigen::Matrix3d::Identity());
    target_rotations_.assign(B, Eigen::Matrix3d::Identity());
    planted_.assign(2, 0);
    lifting_.assign(2, 0);
    lift_frames_ = std::max(1, static_cast<int>(std::lround(settings_.lift_time * settings_.frame_rate)));
    pins_.assign(2, Eigen::Vector3d::Zero());
    fading_.assign(2, Eigen::Vector3d::Zero());
    pin_rotations_.assign(2, Eigen::Matrix3d::Identity());
    fade_left_.assign(2, 0.0);
    size_t soles = 0;
    for (const Foot& foot : map.feet) soles += foot.sole.size();
    const Index n = 6 + static_cast<Index>(active_.size());
    const Index rows = 6 * static_cast<Index>(B) + static_cast<Index>(soles);
    jacobian_ = Matrix::Zero(rows, n);
    residual_ = Vector::Zero(rows);
    normal_ = Matrix::Zero(n, n);
    reduced_ = Matrix::Zero(n, n);
    gradient_ = Vector::Zero(n);
    reduced_gradient_ = Vector::Zero(n);
    step_ = Vector::Zero(n);
    position_weights_ = Vector::Zero(static_cast<Index>(B));
    orientation_weights_ = position_weights_;
    lower_ = Vector::Zero(static_cast<Index>(active_.size()));
    upper_ = lower_;
    held_.assign(active_.size(), 0);
    solver_ = Eigen::LDLT<Matrix>(n);
    previous_ = robot.neutral();
    candidate_ = previous_;
    current_ = previous_;
}

RetargetOutput Retargeter::make_output() const {
    RetargetOutput output;
    output.robot = robot_.neutral();
    output.position_errors = Vector::Zero(static_cast<Index>(map_.bodies.size()));
    output.targets = Eigen::Matrix3Xd::Zero(3, static_cast<Index>(map_.bodies.size()));
    output.planted.assign(2, 0);
    return output;
}

void Retargeter::reset() {
    started_ = false;
    std::fill(planted_.begin(), planted_.end(), 0);
    std::fill(lifting_.begin(), lifting_.end(), 0);
    std::fill(fade_left_.begin(), fade_left_.end(), 0.0);
}

void Retargeter::targets_of(const Configuration& human) {
    human_fk_.compute(human);
    const size_t B = map_.bodies.size();
    for (size_t k = 0; k < B; ++k) {
        const Eigen::Isometry3d& frame = human_fk_.link_frame(human_links_[k]);
        human_positions_.col(static_cast<Index>(k)) = frame.translation();
        human_rotations_[k] = frame.linear();
        target_rotations_[k] = alignment_ * frame.linear() * rotation_offsets_[k];
    }
    // The root: the human's pelvis over the floor, its travel scaled by the ratio of leg lengths; the other key
    // bodies chained from it, limb by limb.
    target_positions_.col(0) = scales_[0] * horizontal(alignment_ * human_positions_.col(0));
    for (size_t k = 1; k < B; ++k) {
        const size_t p = static_cast<size_t>(parents_[k]);
        const Eigen::Vector3d offset =
            human_rotations_[p].transpose() *
            (human_positions_.col(static_cast<Index>(k)) - human_positions_.col(static_cast<Index>(p)));
        target_positions_.col(static_cast<Index>(k)) =
            target_positions_.col(static_cast<Index>(p)) +
            target_rotations_[p] * (rotation_offsets_[p].transpose() * (offset_maps_[k] * offset));
    }
    // The height comes from the feet: the lower human ankle's height over its standing height, scaled, puts the
    // lower robot foot at the same height over its own (a standing human: on the floor). Scaling the pelvis
    // height instead would leave the feet wherever the limb-by-limb scales do not add up to the legs' ratio.
    double human_lowest = 1e300, robot_lowest = 1e300;
    for (size_t f = 0; f < 2; ++f) {
        const Index k = foot_bodies_[f];
        human_lowest = std::min(human_lowest, human_positions_.col(k).dot(human_up_) - settings_.human_ankle_height);
        robot_lowest = std::min(robot_lowest, target_positions_(2, k) - standing_heights_[f]);
    }
    target_positions_.row(2).array() += scales_[0] * human_lowest - robot_lowest;
}

void Retargeter::update_contacts() {
    const double rate = settings_.frame_rate;
    for (size_t k = 0; k < map_.bodies.size(); ++k) {
        position_weights_[static_cast<Index>(k)] = map_.bodies[k].position_weight;
        orientation_weights_[static_cast<Index>(k)] = map_.bodies[k].orientation_weight;
    }
    for (size_t f = 0; f < 2; ++f) {
        const Index k = foot_bodies_[f];
        const Eigen::Vector3d target = target_positions_.col(k);
        // In the human's measure (the targets divided by the pelvis scale), so that the thresholds mean the same
        // on a robot of any size.
        const double height = (target.z() - standing_heights_[f]) / scales_[0];
        const double speed =
            started_ ? horizontal(target - previous_targets_.col(k)).norm() * rate / scales_[0] : 0.0;
        const bool low = height <= settings_.contact_height && speed <= settings_.contact_speed;
        const bool lifted = height > settings_.release_factor * settings_.contact_height ||
                            speed > settings_.release_factor * settings_.contact_speed;
        if (!planted_[f] && low) {
            planted_[f] = 1;
            // Pinned where the robot's foot is (the human's target on the first frame), flat, at standing height.
            robot_fk_.compute(current_);
            const Eigen::Isometry3d& frame = robot_fk_.link_frame(robot_links_[static_cast<size_t>(k)]);
            pins_[f] = started_ ? frame.translation() : target;
            pins_[f].z() = standing_heights_[f];
            const Eigen::Matrix3d rest = (started_ ? frame.linear() : target_rotations_[static_cast<size_t>(k)]);
            // Flat: the rest orientation turned about z by the foot's heading.
            const Eigen::Matrix3d turn = rest * rest_foot_rotations_[f].transpose();
            const double yaw = std::atan2(turn(1, 0), turn(0, 0));
            pin_rotations_[f] =
                Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix() * rest_foot_rotations_[f];
            fade_left_[f] = 0.0;
        } else if (planted_[f] && lifted && ++lifting_[f] >= lift_frames_) {
            planted_[f] = 0;
            fading_[f] = pins_[f] - target;
            fade_left_[f] = settings_.release_frames;
        }
        if (!lifted) lifting_[f] = 0;
        previous_targets_.col(k) = target;
        if (planted_[f]) {
            position_weights_[k] *= settings_.planted_weight;
            orientation_weights_[k] *= settings_.planted_weight;
            target_positions_.col(k) = pins_[f];
            target_rotations_[static_cast<size_t>(k)] = pin_rotations_[f];
        } else {
            if (fade_left_[f] > 0) {
                target_positions_.col(k) += fading_[f] * (fade_left_[f] / settings_.release_frames);
                fade_left_[f] -= 1.0;
            }
            target_positions_(2, k) = std::max(target_positions_(2, k), standing_heights_[f]);
        }
    }
}

double Retargeter::evaluate(const Configuration& robot, const Configuration& previous) {
    robot_fk_.compute(robot);
    const size_t B = map_.bodies.size();
    double cost = 0.0;
    Index row = 0;
    for (size_t k = 0; k < B; ++k, row += 6) {
        const Eigen::Isometry3d& frame = robot_fk_.link_frame(robot_links_[k]);
        const Index i = static_cast<Index>(k);
        residual_.segment<3>(row) = position_weights_[i] * (target_positions_.col(i) - frame.translation());
        residual_.segment<3>(row + 3) =
            orientation_weights_[i] * log_of(target_rotations_[k] * frame.linear().transpose());
        cost += residual_.segment<6>(row).squaredNorm();
    }
    for (size_t f = 0; f < 2; ++f) {
        const Eigen::Isometry3d& frame = robot_fk_.link_frame(robot_links_[static_cast<size_t>(foot_bodies_[f])]);
        for (const Eigen::Vector3d& point : map_.feet[f].sole) {
            const double z = (frame * point).z();
            residual_[row] = z < 0 ? -settings_.floor_weight * z : 0.0;
            cost += residual_[row] * residual_[row];
            ++row;
        }
    }
    const double smooth = settings_.smoothing * settings_.smoothing;
    const double rest = settings_.rest_weight * settings_.rest_weight;
    for (int j : active_) {
        const double change = robot.joints[j] - previous.joints[j];
        cost += smooth * change * change + rest * robot.joints[j] * robot.joints[j];
    }
    return cost;
}

void Retargeter::build_system(const Configuration& robot, const Configuration& previous) {
    // robot_fk_ holds the frames of `robot`. Columns: base translation, base rotation vector (world), active
    // joints; each row block is the weighted Jacobian of its residual (target minus model: the step solves
    // J step = residual).
    const size_t B = map_.bodies.size();
    const Eigen::Vector3d base = robot.base.position;
    jacobian_.setZero();
    Index row = 0;
    auto point_rows = [&](Index r, const Eigen::Vector3d& point, const std::vector<int>& chain, double weight,
                          int rows) {
        // rows: 3 (x, y, z) or 1 (z only, the floor).
        const Index first = rows == 3 ? 0 : 2;
        Eigen::Matrix3d translation = Eigen::Matrix3d::Identity();
        const Eigen::Matrix3d rotation = -skew(point - base);
        jacobian_.block(r, 0, rows, 3) = weight * translation.middleRows(first, rows);
        jacobian_.block(r, 3, rows, 3) = weight * rotation.middleRows(first, rows);
        for (int j : chain) {
            const int c = active_column_[static_cast<size_t>(j)];
            const Eigen::Isometry3d& joint_frame = robot_fk_.link_frame(joint_links_[static_cast<size_t>(j)]);
            const Eigen::Vector3d axis = joint_frame.linear() * joint_axes_[static_cast<size_t>(j)];
            const Eigen::Vector3d v = prismatic_[static_cast<size_t>(j)]
                                          ? axis
                                          : Eigen::Vector3d(axis.cross(point - joint_frame.translation()));
            jacobian_.block(r, 6 + c, rows, 1) +=
                weight * column_factors_[static_cast<size_t>(j)] * v.segment(first, rows);
        }
    };
    for (size_t k = 0; k < B; ++k, row += 6) {
        const double orientation_weight = orientation_weights_[static_cast<Index>(k)];
        const Eigen::Isometry3d& frame = robot_fk_.link_frame(robot_links_[k]);
        point_rows(row, frame.translation(), chain_joints_[k], position_weights_[static_cast<Index>(k)], 3);
        if (orientation_weight > 0) {
            jacobian_.block<3, 3>(row + 3, 3) = orientation_weight * Eigen::Matrix3d::Identity();
            for (int j : chain_joints_[k]) {
                if (prismatic_[static_cast<size_t>(j)]) continue;
                const int c = active_column_[static_cast<size_t>(j)];
                const Eigen::Isometry3d& joint_frame = robot_fk_.link_frame(joint_links_[static_cast<size_t>(j)]);
                jacobian_.block<3, 1>(row + 3, 6 + c) += orientation_weight * column_factors_[static_cast<size_t>(j)] *
                                                         (joint_frame.linear() * joint_axes_[static_cast<size_t>(j)]);
            }
        }
    }
    for (size_t f = 0; f < 2; ++f) {
        const size_t k = static_cast<size_t>(foot_bodies_[f]);
        const Eigen::Isometry3d& frame = robot_fk_.link_frame(robot_links_[k]);
        for (const Eigen::Vector3d& point : map_.feet[f].sole) {
            const Eigen::Vector3d p = frame * point;
            if (p.z() < 0) point_rows(row, p, chain_joints_[k], settings_.floor_weight, 1);
            ++row;
        }
    }
    normal_.noalias() = jacobian_.transpose() * jacobian_;
    gradient_.noalias() = jacobian_.transpose() * residual_;
    const double smooth = settings_.smoothing * settings_.smoothing;
    const double rest = settings_.rest_weight * settings_.rest_weight;
    for (size_t a = 0; a < active_.size(); ++a) {
        const int j = active_[a];
        const Index c = 6 + static_cast<Index>(a);
        normal_(c, c) += smooth + rest;
        gradient_[c] += smooth * (previous.joints[j] - robot.joints[j]) - rest * robot.joints[j];
    }
}

void Retargeter::solve(Configuration& robot, const Configuration& previous, int max_iterations, bool bounded,
                       RetargetOutput& output) {
    const double frame_time = 1.0 / settings_.frame_rate;
    for (size_t a = 0; a < active_.size(); ++a) {
        const int j = active_[a];
        double low = box_lower_[j], high = box_upper_[j];
        const double v = box_velocity_[j];
        if (bounded && v > 0) {
            low = std::max(low, previous.joints[j] - v * frame_time);
            high = std::min(high, previous.joints[j] + v * frame_time);
        }
        lower_[static_cast<Index>(a)] = std::min(low, high);
        upper_[static_cast<Index>(a)] = std::max(low, high);
        robot.joints[j] = std::clamp(robot.joints[j], lower_[static_cast<Index>(a)], upper_[static_cast<Index>(a)]);
    }
    robot_.apply_mimics(robot.joints);
    const Index n = normal_.rows();
    double cost = evaluate(robot, previous);
    double lambda = 1e-4;
    output.status = RetargetStatus::kMaxIterations;
    output.iterations = 0;
    for (int iteration = 0; iteration < max_iterations; ++iteration) {
        output.iterations = iteration + 1;
        build_system(robot, previous);
        bool accepted = false;
        while (!accepted) {
            for (Index i = 0; i < n; ++i) normal_(i, i) += lambda * normal_(i, i) + 1e-9;
            // Joints at a bound that the step would push past are held (an active set), then the step is
            // solved again for the others; what still crosses a bound is clamped onto it.
            std::fill(held_.begin(), held_.end(), 0);
            solver_.compute(normal_);
            step_ = solver_.solve(gradient_);
            for (int pass = 0; pass < 3; ++pass) {
                bool held = false;
                for (size_t a = 0; a < active_.size(); ++a) {
                    const Index c = 6 + static_cast<Index>(a);
                    const double q = robot.joints[active_[a]];
                    if (held_[a]) continue;
                    if ((q <= lower_[static_cast<Index>(a)] && step_[c] < 0) ||
                        (q >= upper_[static_cast<Index>(a)] && step_[c] > 0)) {
                        held_[a] = 1;
                        held = true;
                    }
                }
                if (!held) break;
                reduced_ = normal_;
                reduced_gradient_ = gradient_;
                for (size_t a = 0; a < active_.size(); ++a) {
                    if (!held_[a]) continue;
                    const Index c = 6 + static_cast<Index>(a);
                    reduced_.row(c).setZero();
                    reduced_.col(c).setZero();
                    reduced_(c, c) = 1.0;
                    reduced_gradient_[c] = 0.0;
                }
                solver_.compute(reduced_);
                step_ = solver_.solve(reduced_gradient_);
            }
            for (Index i = 0; i < n; ++i) normal_(i, i) = (normal_(i, i) - 1e-9) / (1.0 + lambda);
            candidate_.base.position = robot.base.position + step_.head<3>();
            candidate_.base.rotation = rotation_of(step_.segment<3>(3)) * robot.base.rotation;
            candidate_.joints = robot.joints;
            for (size_t a = 0; a < active_.size(); ++a)
                candidate_.joints[active_[a]] =
                    std::clamp(robot.joints[active_[a]] + step_[6 + static_cast<Index>(a)],
                               lower_[static_cast<Index>(a)], upper_[static_cast<Index>(a)]);
            robot_.apply_mimics(candidate_.joints);
            const double candidate_cost = evaluate(candidate_, previous);
            if (candidate_cost < cost) {
                const double gain = (cost - candidate_cost) / std::max(cost, 1e-300);
                std::swap(robot, candidate_);
                cost = candidate_cost;
                lambda = std::max(lambda * 0.3, 1e-9);
                accepted = true;
                if (gain < settings_.tolerance) output.status = RetargetStatus::kConverged;
            } else {
                lambda *= 10.0;
                if (lambda > 1e6) {
                    evaluate(robot, previous);  // the frames of the kept configuration
                    output.status = RetargetStatus::kConverged;
                    break;
                }
            }
        }
        if (output.status == RetargetStatus::kConverged) break;
    }
    // Keep the base rotation orthonormal over long streams.
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(robot.base.rotation, Eigen::ComputeFullU | Eigen::ComputeFullV);
    robot.base.rotation = svd.matrixU() * svd.matrixV().transpose();
}

RetargetStatus Retargeter::step(const Configuration& human, RetargetOutput& output) {
    require(human.joints.size() == human_.joint_count(), "human configuration has ", human.joints.size(),
            " joint values, model '", human_.name(), "' has ", human_.joint_count());
    require(output.robot.joints.size() == robot_.joint_count() &&
                output.position_errors.size() == static_cast<Index>(map_.bodies.size()),
            "the output is not sized for this retargeter (use make_output())");
    targets_of(human);
    if (!started_) {
        // The robot's rest pose, its root placed on the root target.
        current_ = robot_.neutral();
        robot_fk_.compute(current_);
        const Eigen::Isometry3d& root = robot_fk_.link_frame(robot_links_[0]);
        current_.base.rotation = target_rotations_[0] * root.linear().transpose();
        current_.base.position = target_positions_.col(0) - current_.base.rotation * root.translation();
    }
    update_contacts();
    previous_ = current_;
    solve(current_, previous_, started_ ? settings_.max_iterations : 10 * settings_.max_iterations, started_, output);
    started_ = true;
    // No sole point below the floor: what the weighted floor residual leaves is removed by lifting the base,
    // which no joint limit bounds (a planted foot rises by as much, it does not slide).
    robot_fk_.compute(current_);
    double lowest = 0.0;
    for (size_t f = 0; f < 2; ++f) {
        const Eigen::Isometry3d& frame = robot_fk_.link_frame(robot_links_[static_cast<size_t>(foot_bodies_[f])]);
        for (const Eigen::Vector3d& point : map_.feet[f].sole) lowest = std::min(lowest, (frame * point).z());
    }
    if (lowest < 0) {
        current_.base.position.z() -= lowest;
        robot_fk_.compute(current_);
    }
    output.robot.base = current_.base;
    output.robot.joints = current_.joints;
    output.floor_penetration = 0.0;
    for (size_t k = 0; k < map_.bodies.size(); ++k) {
        output.targets.col(static_cast<Index>(k)) = target_positions_.col(static_cast<Index>(k));
        output.position_errors[static_cast<Index>(k)] =
            (target_positions_.col(static_cast<Index>(k)) - robot_fk_.link_frame(robot_links_[k]).translation()).norm();
    }
    for (size_t f = 0; f < 2; ++f) {
        output.planted[f] = planted_[f];
        const Eigen::Isometry3d& frame = robot_fk_.link_frame(robot_links_[static_cast<size_t>(foot_bodies_[f])]);
        for (const Eigen::Vector3d& point : map_.feet[f].sole)
            output.floor_penetration = std::max(output.floor_penetration, -(frame * point).z());
    }
    return output.status;
}

}  // namespace primctl::kinematics
