#pragma once
// A small biped for the retargeter's tests (kinematics/test_retarget.cpp, engine/test_robot_tracker.cpp): the
// same URDF serves as the human and, scaled and with other limits, as the robot.
#include <random>
#include <sstream>
#include <string>

#include "primctl/kinematics/retarget.hpp"

namespace primctl::test {

using namespace primctl::kinematics;

// A small biped: pelvis, a torso with a head, two 3+1+1-joint arms and two 3+1+2-joint legs, every length
// multiplied by `scale`; `limit` bounds every joint (radians), `velocity` is every joint's velocity limit.
inline std::string biped_urdf(double scale, double limit, double velocity) {
    std::ostringstream out;
    out << "<robot name=\"biped\"><link name=\"pelvis\"/>";
    auto link = [&](const std::string& name) { out << "<link name=\"" << name << "\"/>"; };
    auto joint = [&](const std::string& name, const std::string& parent, const std::string& child, double x,
                     double y, double z, const char* axis, bool fixed = false) {
        out << "<joint name=\"" << name << "\" type=\"" << (fixed ? "fixed" : "revolute") << "\"><parent link=\""
            << parent << "\"/><child link=\"" << child << "\"/><origin xyz=\"" << x * scale << " " << y * scale << " "
            << z * scale << "\"/>";
        if (!fixed)
            out << "<axis xyz=\"" << axis << "\"/><limit lower=\"" << -limit << "\" upper=\"" << limit
                << "\" velocity=\"" << velocity << "\" effort=\"1\"/>";
        out << "</joint>";
    };
    link("torso");
    joint("waist", "pelvis", "torso", 0, 0, 0.1, "0 0 1");
    link("head");
    joint("neck", "torso", "head", 0, 0, 0.4, "0 1 0");
    for (int side = -1; side <= 1; side += 2) {
        const std::string s = side > 0 ? "l" : "r";
        link(s + "shoulder_a"), link(s + "shoulder_b"), link(s + "upper_arm"), link(s + "forearm"), link(s + "hand");
        joint(s + "shoulder_x", "torso", s + "shoulder_a", 0, 0.2 * side, 0.35, "1 0 0");
        joint(s + "shoulder_y", s + "shoulder_a", s + "shoulder_b", 0, 0, 0, "0 1 0");
        joint(s + "shoulder_z", s + "shoulder_b", s + "upper_arm", 0, 0, 0, "0 0 1");
        joint(s + "elbow", s + "upper_arm", s + "forearm", 0, 0, -0.3, "0 1 0");
        joint(s + "wrist", s + "forearm", s + "hand", 0, 0, -0.25, "0 0 1");
        link(s + "hip_a"), link(s + "hip_b"), link(s + "thigh"), link(s + "shin"), link(s + "ankle"), link(s + "foot");
        joint(s + "hip_z", "pelvis", s + "hip_a", 0, 0.1 * side, -0.05, "0 0 1");
        joint(s + "hip_x", s + "hip_a", s + "hip_b", 0, 0, 0, "1 0 0");
        joint(s + "hip_y", s + "hip_b", s + "thigh", 0, 0, 0, "0 1 0");
        joint(s + "knee", s + "thigh", s + "shin", 0, 0, -0.45, "0 1 0");
        joint(s + "ankle_y", s + "shin", s + "ankle", 0, 0, -0.45, "0 1 0");
        joint(s + "ankle_x", s + "ankle", s + "foot", 0, 0, 0, "1 0 0");
        link(s + "sole");
        joint(s + "sole_fixed", s + "foot", s + "sole", 0, 0, -0.08, "", true);
    }
    out << "</robot>";
    return out.str();
}

inline RetargetMap biped_map(const BodyModel& robot, double sole_depth) {
    RetargetMap map;
    auto body = [&](const char* name, const std::string& link, const char* parent, double wp, double wo) {
        map.bodies.push_back({name, link, link, parent, wp, wo, KeyBody::Align::kAuto});
    };
    body("pelvis", "pelvis", "", 2.0, 1.0);
    body("torso", "torso", "pelvis", 0.5, 0.5);
    body("head", "head", "torso", 0.3, 0.3);
    for (const char* s : {"l", "r"}) {
        const std::string p(s);
        map.bodies.push_back({p + "_upper_arm", p + "upper_arm", p + "upper_arm", "torso", 0.5, 0.0, KeyBody::Align::kAuto});
        map.bodies.push_back({p + "_forearm", p + "forearm", p + "forearm", p + "_upper_arm", 1.0, 0.0, KeyBody::Align::kAuto});
        map.bodies.push_back({p + "_hand", p + "hand", p + "hand", p + "_forearm", 1.0, 0.1, KeyBody::Align::kParent});
        map.bodies.push_back({p + "_thigh", p + "thigh", p + "thigh", "pelvis", 1.0, 0.0, KeyBody::Align::kAuto});
        map.bodies.push_back({p + "_shin", p + "shin", p + "shin", p + "_thigh", 1.0, 0.0, KeyBody::Align::kAuto});
        map.bodies.push_back({p + "_foot", p + "foot", p + "foot", p + "_shin", 3.0, 1.0, KeyBody::Align::kAuto});
    }
    for (const char* s : {"l", "r"}) {
        Foot foot{std::string(s) + "_foot", {}};
        for (double x : {-0.05, 0.12})
            for (double y : {-0.04, 0.04}) foot.sole.emplace_back(x, y, -sole_depth);
        map.feet.push_back(foot);
    }
    map.velocity_limits = joint_velocity_limits(biped_urdf(1, 1, 1), robot);
    return map;
}

struct Biped {
    BodyModel human, robot;
    RetargetMap map;
    Biped(double robot_scale, double robot_limit, double robot_velocity)
        : human(BodyModel::from_urdf(biped_urdf(1.0, 3.0, 10.0), "human.urdf")),
          robot(BodyModel::from_urdf(biped_urdf(robot_scale, robot_limit, robot_velocity), "robot.urdf")),
          map(biped_map(robot, 0.08 * robot_scale)) {
        map.velocity_limits = joint_velocity_limits(biped_urdf(robot_scale, robot_limit, robot_velocity), robot);
    }
};

// A human pose: random joints within +-amplitude, the pelvis at `height`, turned about z.
inline Configuration human_pose(const BodyModel& human, std::mt19937& rng, double amplitude, double height) {
    std::uniform_real_distribution<double> angle(-amplitude, amplitude);
    Configuration c = human.neutral();
    for (int j = 0; j < human.joint_count(); ++j) c.joints[j] = angle(rng);
    c.base.position = Eigen::Vector3d(0.2, -0.1, height);
    c.base.rotation = Eigen::AngleAxisd(angle(rng), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    return c;
}

inline RetargetSettings settings_at(double rate) {
    RetargetSettings settings;
    settings.frame_rate = rate;
    return settings;
}

}  // namespace primctl::test
