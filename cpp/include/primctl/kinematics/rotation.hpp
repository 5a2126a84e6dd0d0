#pragma once
// Small rotation helpers the kinematics solvers share: the cross-product matrix and the exponential map of a
// rotation vector (a step of a floating base's orientation).
#include <Eigen/Geometry>

namespace primctl::kinematics {

// [v]x: skew(v) * w == v.cross(w).
inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
    Eigen::Matrix3d s;
    s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
    return s;
}

// exp([v]x): the rotation by |v| about v (to first order below 1e-12 rad).
inline Eigen::Matrix3d rotation_of(const Eigen::Vector3d& rotation_vector) {
    const double angle = rotation_vector.norm();
    if (angle < 1e-12) return Eigen::Matrix3d::Identity() + skew(rotation_vector);
    return Eigen::AngleAxisd(angle, rotation_vector / angle).toRotationMatrix();
}

}  // namespace primctl::kinematics
