#include "primctl/kinematics/joint_centres.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <limits>

#include "primctl/common/error.hpp"

namespace primctl::kinematics {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Eigen::Vector3d missing() { return Eigen::Vector3d::Constant(kNaN); }

}  // namespace

Eigen::Matrix3d pelvis_axes(const PelvisMarkers& p) {
    const Eigen::Vector3d origin = 0.5 * (p.left_asis + p.right_asis);
    const Eigen::Vector3d sacrum = 0.5 * (p.left_psis + p.right_psis);
    const Eigen::Vector3d y = (p.left_asis - p.right_asis).normalized();
    const Eigen::Vector3d back_to_front = origin - sacrum;
    const Eigen::Vector3d x = (back_to_front - y * back_to_front.dot(y)).normalized();
    Eigen::Matrix3d axes;
    axes << x, y, x.cross(y);
    return axes;
}

Eigen::Vector3d chord_centre(const Eigen::Vector3d& wand, const Eigen::Vector3d& proximal,
                             const Eigen::Vector3d& lateral, double delta) {
    const Eigen::Vector3d along = proximal - lateral;
    const double length = along.norm();
    const Eigen::Vector3d normal = (wand - lateral).cross(along);
    if (!(length > delta) || !(normal.norm() > 1e-12 * length * length)) return missing();
    const Eigen::Vector3d u = along / length;
    const Eigen::Vector3d away = normal.normalized().cross(u);  // in the plane, away from the wand
    const double c = delta / length;
    return lateral + delta * (c * u + std::sqrt(1.0 - c * c) * away);
}

LegCentres leg_centres(const PelvisMarkers& pelvis, const LegMarkers& leg, bool left,
                       const LegCentreSettings& settings) {
    const LegMeasurements& own = left ? settings.left : settings.right;
    for (double v : {settings.inter_asis_mm, own.leg_length_mm, own.asis_trochanter_mm, own.knee_width_mm,
                     own.ankle_width_mm, settings.marker_diameter_mm})
        require(std::isfinite(v) && v >= 0, "leg centres: a measurement is ", v, " mm (0: not measured)");
    LegCentres out{missing(), missing(), missing()};
    const bool has_pelvis = pelvis.left_asis.allFinite() && pelvis.right_asis.allFinite() &&
                            pelvis.left_psis.allFinite() && pelvis.right_psis.allFinite();
    if (!has_pelvis) return out;
    const double unit = 1e-3;  // metres per mm
    const double asis_distance = (pelvis.left_asis - pelvis.right_asis).norm();
    const double r = 0.5 * settings.marker_diameter_mm;
    const double side = left ? 1.0 : -1.0;
    const Eigen::Vector3d origin = 0.5 * (pelvis.left_asis + pelvis.right_asis);
    const Eigen::Matrix3d axes = pelvis_axes(pelvis);
    Eigen::Vector3d hip_mm;
    const double other_leg = (left ? settings.right : settings.left).leg_length_mm;
    if (own.leg_length_mm > 0) {
        // Plug-in Gait uses the mean of the two legs when both are measured.
        const double L = other_leg > 0 ? 0.5 * (own.leg_length_mm + other_leg) : own.leg_length_mm;
        const double d = own.asis_trochanter_mm > 0 ? own.asis_trochanter_mm : 0.1288 * L - 48.56;
        const double a = 0.5 * (settings.inter_asis_mm > 0 ? settings.inter_asis_mm : asis_distance / unit);
        const double C = 0.115 * L - 15.3, theta = 0.5, beta = 0.314;
        hip_mm << C * std::cos(theta) * std::sin(beta) - (d + r) * std::cos(beta),
            side * (a - C * std::sin(theta)), -(d + r) * std::sin(beta) - C * std::cos(theta) * std::cos(beta);
    } else {
        const double width = asis_distance / unit;
        const double depth = (origin - 0.5 * (pelvis.left_psis + pelvis.right_psis)).norm() / unit;
        hip_mm << -0.24 * depth - 9.9, side * (0.33 * width + 7.3), -0.30 * width - 10.9;
    }
    out.hip = origin + axes * (unit * hip_mm);
    const double knee_width = own.knee_width_mm > 0 ? own.knee_width_mm : settings.default_knee_width_mm;
    const double ankle_width = own.ankle_width_mm > 0 ? own.ankle_width_mm : settings.default_ankle_width_mm;
    if (leg.thigh.allFinite() && leg.knee.allFinite())
        out.knee = chord_centre(leg.thigh, out.hip, leg.knee, unit * (0.5 * knee_width + r));
    if (out.knee.allFinite() && leg.tibia.allFinite() && leg.ankle.allFinite())
        out.ankle = chord_centre(leg.tibia, out.knee, leg.ankle, unit * (0.5 * ankle_width + r));
    return out;
}

RowMatrix leg_centres(const Eigen::Ref<const RowMatrix>& frames, bool left, const LegCentreSettings& settings) {
    require(frames.cols() == 24, "leg centres: frames have ", frames.cols(), " columns, the 8 markers need 24");
    RowMatrix out(frames.rows(), 9);
    for (Index t = 0; t < frames.rows(); ++t) {
        const auto point = [&](int k) { return Eigen::Vector3d(frames.row(t).segment<3>(3 * k).transpose()); };
        const LegCentres c = leg_centres({point(0), point(1), point(2), point(3)},
                                         {point(4), point(5), point(6), point(7)}, left, settings);
        out.row(t) << c.hip.transpose(), c.knee.transpose(), c.ankle.transpose();
    }
    return out;
}

}  // namespace primctl::kinematics
