#include "primctl/kinematics/marker_ik.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

#include "primctl/common/error.hpp"

namespace primctl::kinematics {

namespace {

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
    Eigen::Matrix3d s;
    s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
    return s;
}

Eigen::Matrix3d rotation_of(const Eigen::Vector3d& rotation_vector) {
    const double angle = rotation_vector.norm();
    if (angle < 1e-12) return Eigen::Matrix3d::Identity() + skew(rotation_vector);
    return Eigen::AngleAxisd(angle, rotation_vector / angle).toRotationMatrix();
}

}  // namespace

MarkerIk::MarkerIk(const BodyModel& model, const IkSettings& settings)
    : model_(model), settings_(settings), fk_(model), jacobian_solver_(model.tree()),
      q_(static_cast<unsigned>(model.joint_count())) {
    require(!model.markers().empty(), "model '", model.name(), "' has no markers for IK");
    validate(settings);
    const Index M = static_cast<Index>(model.markers().size());
    const Index n = 6 + model.joint_count();
    for (Index m = 0; m < M; ++m) {
        const int link = model.marker_links()[static_cast<size_t>(m)];
        auto it = std::find(jacobian_links_.begin(), jacobian_links_.end(), link);
        if (it == jacobian_links_.end()) {
            jacobian_links_.push_back(link);
            it = jacobian_links_.end() - 1;
        }
        marker_slot_.push_back(static_cast<int>(it - jacobian_links_.begin()));
    }
    link_jacobians_.assign(jacobian_links_.size(), KDL::Jacobian(static_cast<unsigned>(model.joint_count())));
    for (int link : jacobian_links_) {
        std::vector<int> joints;
        for (int l = link; l > 0; l = model.parent_link(l))
            if (model.joint_of_link(l) >= 0) joints.push_back(model.joint_of_link(l));
        ancestor_joints_.push_back(joints);
    }
    visible_.assign(static_cast<size_t>(M), 0);
    jacobian_ = Matrix::Zero(3 * M, n);
    residual_ = Vector::Zero(3 * M);
    weights_ = Vector(M);
    for (Index m = 0; m < M; ++m) weights_[m] = std::sqrt(model.markers()[static_cast<size_t>(m)].weight);
    marker_errors_ = Vector::Constant(M, std::numeric_limits<double>::quiet_NaN());
    normal_ = Matrix::Zero(n, n);
    gradient_ = Vector::Zero(n);
    step_ = Vector::Zero(n);
    solver_ = Eigen::LDLT<Matrix>(n);
    reduced_ = Matrix::Zero(n, n);
    reduced_gradient_ = Vector::Zero(n);
    held_.assign(static_cast<size_t>(model.joint_count()), 0);
    candidate_ = model.neutral();
}

void MarkerIk::set_pose_prior(const Vector& weights) {
    require(weights.size() == model_.joint_count(), "pose prior: ", weights.size(), " weights, the model has ",
            model_.joint_count(), " joints");
    require(weights.allFinite() && (weights.array() >= 0).all(), "pose prior: weights must be finite and >= 0");
    pose_prior_ = weights;
    has_pose_prior_ = (weights.array() > 0).any();
}

double MarkerIk::evaluate(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, const Configuration& state) {
    fk_.compute(state);
    double cost = 0.0;
    for (Index m = 0; m < observed.cols(); ++m) {
        if (!visible_[static_cast<size_t>(m)]) {
            residual_.segment<3>(3 * m).setZero();
            continue;
        }
        residual_.segment<3>(3 * m) = weights_[m] * (observed.col(m) - fk_.markers().col(m));
        cost += residual_.segment<3>(3 * m).squaredNorm();
    }
    if (has_pose_prior_) cost += pose_prior_.dot(state.joints.cwiseAbs2());
    return cost;
}

void MarkerIk::build_jacobian(const Configuration& state) {
    // fk_ holds the frames of `state`.
    for (int j = 0; j < model_.joint_count(); ++j) q_(static_cast<unsigned>(j)) = state.joints[j];
    for (size_t k = 0; k < jacobian_links_.size(); ++k)
        jacobian_solver_.JntToJac(q_, link_jacobians_[k], model_.link_names()[static_cast<size_t>(jacobian_links_[k])]);
    const Eigen::Matrix3d& R = state.base.rotation;
    const Eigen::Vector3d& p = state.base.position;
    for (Index m = 0; m < static_cast<Index>(visible_.size()); ++m) {
        auto rows = jacobian_.middleRows<3>(3 * m);
        if (!visible_[static_cast<size_t>(m)]) {
            rows.setZero();
            continue;
        }
        const int slot = marker_slot_[static_cast<size_t>(m)];
        const int link = jacobian_links_[static_cast<size_t>(slot)];
        const Eigen::Vector3d marker = fk_.markers().col(m);
        // KDL gives the Jacobian of the link origin in the base frame; moving its reference point to the marker
        // (KDL's changeRefPoint, v + w x r) is done here on the translational rows of the link's own joints only.
        const Eigen::Vector3d r = R.transpose() * (marker - fk_.link_frame(link).translation());
        const auto& J = link_jacobians_[static_cast<size_t>(slot)].data;
        const Eigen::Vector3d in_base = R.transpose() * (marker - p);
        const double w = weights_[m];
        rows.leftCols<3>() = w * Eigen::Matrix3d::Identity();
        rows.middleCols<3>(3) = -w * R * skew(in_base);
        rows.rightCols(model_.joint_count()).setZero();
        for (int j : ancestor_joints_[static_cast<size_t>(slot)]) {
            const Eigen::Vector3d v = J.block<3, 1>(0, j) + J.block<3, 1>(3, j).cross(r);
            rows.col(6 + j) = w * (R * v);
        }
    }
}

const Matrix& MarkerIk::jacobian(const Configuration& state) {
    std::fill(visible_.begin(), visible_.end(), 1);
    fk_.compute(state);
    build_jacobian(state);
    for (Index m = 0; m < weights_.size(); ++m)
        if (weights_[m] > 0) jacobian_.middleRows<3>(3 * m) /= weights_[m];
    return jacobian_;
}

bool MarkerIk::initialize(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state) {
    require(observed.cols() == static_cast<Index>(model_.markers().size()), "markers: got ", observed.cols(),
            " columns, the marker set has ", model_.markers().size());
    fk_.compute(state);
    // Kabsch on the visible markers: the rotation and translation that best move the model onto them.
    Eigen::Vector3d mean_model = Eigen::Vector3d::Zero(), mean_seen = Eigen::Vector3d::Zero();
    int count = 0;
    for (Index m = 0; m < observed.cols(); ++m) {
        if (!observed.col(m).allFinite()) continue;
        mean_model += fk_.markers().col(m);
        mean_seen += observed.col(m);
        ++count;
    }
    if (count < 3) return false;
    mean_model /= count;
    mean_seen /= count;
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
    for (Index m = 0; m < observed.cols(); ++m) {
        if (!observed.col(m).allFinite()) continue;
        covariance += (observed.col(m) - mean_seen) * (fk_.markers().col(m) - mean_model).transpose();
    }
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(covariance, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
    d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
    const Eigen::Matrix3d turn = svd.matrixU() * d * svd.matrixV().transpose();
    state.base.rotation = turn * state.base.rotation;
    state.base.position = turn * (state.base.position - mean_model) + mean_seen;
    return true;
}

IkResult MarkerIk::solve(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state) {
    const Index M = static_cast<Index>(model_.markers().size());
    require(observed.cols() == M, "markers: got ", observed.cols(), " columns, the marker set has ", M);
    require(state.joints.size() == model_.joint_count(), "configuration has ", state.joints.size(),
            " joint values, the model ", model_.joint_count());
    IkResult result;
    marker_errors_.setConstant(std::numeric_limits<double>::quiet_NaN());
    for (Index m = 0; m < M; ++m) {
        const bool seen = observed.col(m).allFinite() && weights_[m] > 0;
        visible_[static_cast<size_t>(m)] = seen ? 1 : 0;
        result.markers_used += seen ? 1 : 0;
    }
    if (result.markers_used < settings_.min_markers) {
        result.status = IkStatus::kTooFewMarkers;
        return result;
    }
    double cost = evaluate(observed, state);
    double lambda = settings_.initial_damping;
    result.status = IkStatus::kMaxIterations;
    const Index n = jacobian_.cols();
    for (int iteration = 0; iteration < settings_.max_iterations; ++iteration) {
        result.iterations = iteration + 1;
        build_jacobian(state);
        normal_.noalias() = jacobian_.transpose() * jacobian_;
        gradient_.noalias() = jacobian_.transpose() * residual_;
        if (has_pose_prior_) {
            normal_.diagonal().tail(n - 6) += pose_prior_;
            gradient_.tail(n - 6) -= pose_prior_.cwiseProduct(state.joints);
        }
        bool accepted = false;
        while (!accepted) {
            for (Index i = 0; i < n; ++i) normal_(i, i) += lambda * normal_(i, i) + settings_.regularisation;
            solver_.compute(normal_);
            step_ = solver_.solve(gradient_);
            // Joints at a limit that the step would push further out are held there (an active set): clamping
            // them after the step would cut the step short for every joint coupled to them.
            for (int pass = 0; pass < 3; ++pass) {
                bool held = false;
                for (int j = 0; j < model_.joint_count(); ++j) {
                    const double q = state.joints[j], d = step_[6 + j];
                    if (held_[static_cast<size_t>(j)]) continue;
                    if ((q <= model_.lower_limits()[j] && d < 0) || (q >= model_.upper_limits()[j] && d > 0)) {
                        held_[static_cast<size_t>(j)] = 1;
                        held = true;
                    }
                }
                if (!held) break;
                reduced_ = normal_;
                reduced_gradient_ = gradient_;
                for (int j = 0; j < model_.joint_count(); ++j) {
                    if (!held_[static_cast<size_t>(j)]) continue;
                    reduced_.row(6 + j).setZero();
                    reduced_.col(6 + j).setZero();
                    reduced_(6 + j, 6 + j) = 1.0;
                    reduced_gradient_[6 + j] = 0.0;
                }
                solver_.compute(reduced_);
                step_ = solver_.solve(reduced_gradient_);
            }
            std::fill(held_.begin(), held_.end(), 0);
            for (Index i = 0; i < n; ++i) normal_(i, i) = (normal_(i, i) - settings_.regularisation) / (1.0 + lambda);
            candidate_.base.position = state.base.position + step_.head<3>();
            candidate_.base.rotation = state.base.rotation * rotation_of(step_.segment<3>(3));
            candidate_.joints = (state.joints + step_.tail(n - 6)).cwiseMax(model_.lower_limits()).cwiseMin(model_.upper_limits());
            const double candidate_cost = evaluate(observed, candidate_);
            if (candidate_cost < cost) {
                const double gain = (cost - candidate_cost) / std::max(cost, 1e-300);
                const double used = result.markers_used;
                const double rms_before = std::sqrt(cost / used), rms_after = std::sqrt(candidate_cost / used);
                const bool small = rms_after < settings_.absolute_tolerance ||
                                   rms_before - rms_after < settings_.absolute_tolerance;
                std::swap(state, candidate_);
                cost = candidate_cost;
                lambda = std::max(lambda * 0.3, 1e-9);
                accepted = true;
                if (gain < settings_.tolerance || small) result.status = IkStatus::kConverged;
            } else {
                lambda *= 10.0;
                if (lambda > 1e6) {
                    evaluate(observed, state);  // the residual of the kept state
                    result.status = IkStatus::kConverged;  // no step improves: a (local) minimum
                    break;
                }
            }
        }
        if (result.status == IkStatus::kConverged) break;
    }
    // Keep the base rotation orthonormal over long streams.
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(state.base.rotation, Eigen::ComputeFullU | Eigen::ComputeFullV);
    state.base.rotation = svd.matrixU() * svd.matrixV().transpose();
    // fk_ holds the kept state's markers (the last evaluation was of the accepted step, or of the kept state).
    double squared = 0.0;
    for (Index m = 0; m < M; ++m) {
        if (!visible_[static_cast<size_t>(m)]) continue;
        const double error = (observed.col(m) - fk_.markers().col(m)).norm();
        marker_errors_[m] = error;
        squared += error * error;
        if (error > result.max_error || result.worst_marker < 0) {
            result.max_error = error;
            result.worst_marker = static_cast<int>(m);
        }
    }
    result.rms = std::sqrt(squared / result.markers_used);
    if (result.max_error > 1e-3 * settings_.max_marker_error_mm) result.status = IkStatus::kPoorFit;
    return result;
}

}  // namespace primctl::kinematics
