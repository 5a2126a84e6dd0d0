#include "primctl/kinematics/marker_ik.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

#include "primctl/common/error.hpp"
#include "primctl/kinematics/rotation.hpp"

namespace primctl::kinematics {

namespace {

// The nearest movable joint at or above `link`, as an unknown (6 + joint), or 5 (the base's last) when none.
int unknown_moving(const BodyModel& model, int link) {
    for (int l = link; l > 0; l = model.parent_link(l))
        if (model.joint_of_link(l) >= 0) return 6 + model.joint_of_link(l);
    return 5;
}

// The unknowns' tree: the base's six in a chain, then each joint below the nearest joint above its link.
std::vector<int> unknown_parents(const BodyModel& model) {
    std::vector<int> parents(static_cast<size_t>(6 + model.joint_count()), -1);
    for (int v = 1; v < 6; ++v) parents[static_cast<size_t>(v)] = v - 1;
    for (int l = 1; l < static_cast<int>(model.link_names().size()); ++l)
        if (model.joint_of_link(l) >= 0)
            parents[static_cast<size_t>(6 + model.joint_of_link(l))] = unknown_moving(model, model.parent_link(l));
    return parents;
}

// The rotation nearest `r` (the orthonormal factor of its polar decomposition).
Eigen::Matrix3d orthonormalized(const Eigen::Matrix3d& r) {
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
    return svd.matrixU() * svd.matrixV().transpose();
}

}  // namespace

MarkerIk::MarkerIk(const BodyModel& model, const IkSettings& settings)
    : model_(model), settings_(settings), fk_(model_), system_(unknown_parents(model)) {
    require(!model.markers().empty(), "model '", model.name(), "' has no markers for IK");
    validate(settings);
    const Index M = static_cast<Index>(model.markers().size());
    const int joints = model.joint_count();
    const Index n = 6 + joints;
    const size_t links = model.link_names().size();
    joint_axes_.assign(links, Eigen::Vector3d::Zero());
    prismatic_.assign(links, 0);
    joint_links_.assign(static_cast<size_t>(joints), 0);
    for (size_t l = 1; l < links; ++l) {
        const int j = model.joint_of_link(static_cast<int>(l));
        if (j < 0) continue;
        const KDL::Joint& joint =
            GetTreeElementSegment(model.tree().getSegments().at(model.link_names()[l])).getJoint();
        const KDL::Vector axis = joint.JointAxis();
        joint_axes_[l] = Eigen::Vector3d(axis.x(), axis.y(), axis.z());
        const KDL::Joint::JointType type = joint.getType();
        prismatic_[l] = type == KDL::Joint::TransAxis || type == KDL::Joint::TransX || type == KDL::Joint::TransY ||
                        type == KDL::Joint::TransZ;
        joint_links_[static_cast<size_t>(j)] = static_cast<int>(l);
    }
    world_axes_ = Eigen::Matrix3Xd::Zero(3, joints);
    for (Index m = 0; m < M; ++m) {
        int depth = 0;
        for (int l = model.marker_links()[static_cast<size_t>(m)]; l > 0; l = model.parent_link(l))
            depth += model.joint_of_link(l) >= 0 ? 1 : 0;
        marker_depth_.push_back(depth);
    }
    // The limbs: from the root and from each child of a branching (a link with two or more children carrying
    // markers), the links down to the next branching or the end. Found parents first, kept children first.
    std::vector<int> carried(links, 0);  // the markers on each link and below it
    for (Index m = 0; m < M; ++m)
        for (int l = model.marker_links()[static_cast<size_t>(m)]; l >= 0; l = model.parent_link(l))
            ++carried[static_cast<size_t>(l)];
    std::vector<std::vector<int>> carrying_children(links);
    for (int l = 1; l < static_cast<int>(links); ++l)
        if (carried[static_cast<size_t>(l)] > 0)
            carrying_children[static_cast<size_t>(model.parent_link(l))].push_back(l);
    std::vector<int> starts{0};
    while (!starts.empty()) {
        const int first = starts.back();
        starts.pop_back();
        Limb limb;
        int l = first;
        for (;;) {
            const int j = model.joint_of_link(l);
            if (j >= 0 && !prismatic_[static_cast<size_t>(l)]) limb.joints.push_back(j);
            if (carrying_children[static_cast<size_t>(l)].size() != 1) break;
            l = carrying_children[static_cast<size_t>(l)].front();
        }
        for (int child : carrying_children[static_cast<size_t>(l)]) starts.push_back(child);
        for (Index m = 0; m < M; ++m)
            for (int k = model.marker_links()[static_cast<size_t>(m)]; k >= 0; k = model.parent_link(k))
                if (k == first) {
                    limb.markers.push_back(m);
                    break;
                }
        if (!limb.joints.empty()) limbs_.push_back(std::move(limb));
    }
    std::reverse(limbs_.begin(), limbs_.end());
    {
        Configuration zero = model.neutral();
        zero.joints.setZero();
        fk_.compute(zero);
        const auto free_all_round = [&](int j) {
            return model.lower_limits()[j] <= -1e8 && model.upper_limits()[j] >= 1e8;  // (a continuous joint)
        };
        const auto world_axis = [&](int l) -> Eigen::Vector3d {
            return fk_.link_frame(model.parent_link(l)).linear() * joint_axes_[static_cast<size_t>(l)];
        };
        for (int l = 1; l < static_cast<int>(links); ++l) {
            const int p = model.parent_link(l);
            const int g = p > 0 ? model.parent_link(p) : -1;
            if (g < 0) continue;
            const std::array<int, 3> chain{g, p, l};
            bool ball = model.origin_in_parent(l).norm() < 1e-9 && model.origin_in_parent(p).norm() < 1e-9;
            for (int k = 0; ball && k < 3; ++k) {
                const int j = model.joint_of_link(chain[static_cast<size_t>(k)]);
                ball = j >= 0 && !prismatic_[static_cast<size_t>(chain[static_cast<size_t>(k)])] && free_all_round(j);
            }
            for (int a = 0; ball && a < 3; ++a)
                for (int b = a + 1; ball && b < 3; ++b)
                    ball = std::abs(world_axis(chain[static_cast<size_t>(a)])
                                        .dot(world_axis(chain[static_cast<size_t>(b)]))) < 1e-6;
            if (ball)
                ball_joints_.push_back({model.joint_of_link(g), model.joint_of_link(p), model.joint_of_link(l)});
        }
    }
    std::vector<int> block_of_link(links, -1);
    for (Index m = 0; m < M; ++m) {
        const int link = model.marker_links()[static_cast<size_t>(m)];
        if (block_of_link[static_cast<size_t>(link)] < 0) {
            LinkBlock block;
            block.columns = system_.path(unknown_moving(model, link));
            block_of_link[static_cast<size_t>(link)] = static_cast<int>(blocks_.size());
            blocks_.push_back(std::move(block));
        }
        LinkBlock& block = blocks_[static_cast<size_t>(block_of_link[static_cast<size_t>(link)])];
        block.markers.push_back(m);
        block.rows.push_back(
            Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, static_cast<Index>(block.columns.size())));
    }
    visible_.assign(static_cast<size_t>(M), 0);
    residual_ = Vector::Zero(3 * M);
    weights_ = Vector(M);
    for (Index m = 0; m < M; ++m) weights_[m] = std::sqrt(model.markers()[static_cast<size_t>(m)].weight);
    marker_errors_ = Vector::Constant(M, std::numeric_limits<double>::quiet_NaN());
    normal_ = Vector::Zero(system_.stored());
    gradient_ = Vector::Zero(n);
    step_ = Vector::Zero(n);
    free_step_ = Vector::Zero(n);
    held_.assign(static_cast<size_t>(joints), 0);
    held_unknowns_.reserve(static_cast<size_t>(joints));
    candidate_ = model.neutral();
    last_solution_ = model.neutral();
    previous_solution_ = model.neutral();
    last_observed_ = Eigen::Matrix3Xd::Zero(3, M);
    set_joint_coupling(model.coupled_joints(), prior_weight(settings.coupling_mm_per_deg));
}

void MarkerIk::set_pose_prior(const Vector& weights) {
    require(weights.size() == model_.joint_count(), "pose prior: ", weights.size(), " weights, the model has ",
            model_.joint_count(), " joints");
    require(weights.allFinite() && (weights.array() >= 0).all(), "pose prior: weights must be finite and >= 0");
    pose_prior_ = weights;
    has_pose_prior_ = (weights.array() > 0).any();
}

void MarkerIk::set_joint_coupling(const std::vector<std::pair<int, int>>& pairs, double weight) {
    require(std::isfinite(weight) && weight >= 0, "joint coupling: the weight must be finite and >= 0, got ", weight);
    std::vector<Coupling> coupling;
    for (const auto& [a, b] : pairs) {
        require(a >= 0 && b >= 0 && a < model_.joint_count() && b < model_.joint_count() && a != b,
                "joint coupling: (", a, ", ", b, ") is not a pair of two of the model's ", model_.joint_count(),
                " joints");
        const Index upper = 6 + std::min(a, b), lower = 6 + std::max(a, b);
        Index entry = -1;
        for (int p = 0; p < system_.depth(lower); ++p)
            if (system_.column(lower, p) == upper) entry = system_.row_start(lower) + p;
        require(entry >= 0, "joint coupling: joints ", a, " and ", b, " are not one below the other on a chain");
        coupling.push_back({upper, lower, entry});
    }
    coupling_ = std::move(coupling);
    coupling_weight_ = weight;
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
    for (const Coupling& c : coupling_) {
        const double d = state.joints[c.upper - 6] - state.joints[c.lower - 6];
        cost += coupling_weight_ * d * d;
    }
    return cost;
}

void MarkerIk::build_jacobian(const Configuration& state) {
    // fk_ holds the frames of `state`. A revolute joint moves a marker x at axis x (x - origin), a prismatic
    // one along its axis; the joint's origin is its link's origin, its axis fixed in the parent link's frame.
    for (size_t j = 0; j < joint_links_.size(); ++j) {
        const int link = joint_links_[j];
        world_axes_.col(static_cast<Index>(j)) =
            fk_.link_frame(model_.parent_link(link)).linear() * joint_axes_[static_cast<size_t>(link)];
    }
    const Eigen::Matrix3d& R = state.base.rotation;
    const Eigen::Vector3d& p = state.base.position;
    for (LinkBlock& block : blocks_) {
        for (size_t i = 0; i < block.markers.size(); ++i) {
            const Index m = block.markers[i];
            if (!visible_[static_cast<size_t>(m)]) continue;
            auto& rows = block.rows[i];
            const Eigen::Vector3d marker = fk_.markers().col(m);
            const double w = weights_[m];
            // The base: translation, then a rotation vector in the base frame (R <- R exp([dr]x)).
            rows.leftCols<3>() = w * Eigen::Matrix3d::Identity();
            rows.middleCols<3>(3) = -w * R * skew(R.transpose() * (marker - p));
            for (Index c = 6; c < static_cast<Index>(block.columns.size()); ++c) {
                const int j = block.columns[static_cast<size_t>(c)] - 6;
                const int link = joint_links_[static_cast<size_t>(j)];
                const auto axis = world_axes_.col(j);
                if (prismatic_[static_cast<size_t>(link)]) rows.col(c) = w * axis;
                else rows.col(c) = w * axis.cross(marker - fk_.link_frame(link).translation());
            }
        }
    }
}

void MarkerIk::build_normal_equations() {
    // Plain loops over contiguous memory: the blocks are small (6 + chain wide), where Eigen's per-expression
    // set-up costs more than the arithmetic.
    normal_.setZero();
    gradient_.setZero();
    double* normal = normal_.data();
    for (const LinkBlock& block : blocks_) {
        const Index width = static_cast<Index>(block.columns.size());
        for (size_t i = 0; i < block.markers.size(); ++i) {
            const Index m = block.markers[i];
            if (!visible_[static_cast<size_t>(m)]) continue;
            const double* J = block.rows[i].data();  // column-major 3 x width
            const double r0 = residual_[3 * m], r1 = residual_[3 * m + 1], r2 = residual_[3 * m + 2];
            // The block's columns are a path down the tree: column a's ancestors are columns 0 .. a-1, so its
            // tree row is the products of column a with columns 0 .. a.
            for (Index a = 0; a < width; ++a) {
                const int column = block.columns[static_cast<size_t>(a)];
                const double* ja = J + 3 * a;
                gradient_[column] += ja[0] * r0 + ja[1] * r1 + ja[2] * r2;
                double* row = normal + system_.row_start(column);
                for (Index b = 0; b <= a; ++b) row[b] += ja[0] * J[3 * b] + ja[1] * J[3 * b + 1] + ja[2] * J[3 * b + 2];
            }
        }
    }
}

const Matrix& MarkerIk::jacobian(const Configuration& state) {
    std::fill(visible_.begin(), visible_.end(), 1);
    fk_.compute(state);
    build_jacobian(state);
    jacobian_ = Matrix::Zero(3 * static_cast<Index>(visible_.size()), 6 + model_.joint_count());
    for (const LinkBlock& block : blocks_)
        for (size_t i = 0; i < block.markers.size(); ++i) {
            const Index m = block.markers[i];
            const double w = weights_[m] > 0 ? weights_[m] : 1.0;
            for (Index c = 0; c < static_cast<Index>(block.columns.size()); ++c)
                jacobian_.block<3, 1>(3 * m, block.columns[static_cast<size_t>(c)]) = block.rows[i].col(c) / w;
        }
    return jacobian_;
}

bool MarkerIk::follows_last_solve(const Eigen::Ref<const Eigen::Matrix3Xd>& observed,
                                  const Configuration& state) const {
    if (!has_last_ || state.base.position != last_solution_.base.position ||
        state.base.rotation != last_solution_.base.rotation || state.joints != last_solution_.joints)
        return false;
    for (Index m = 0; m < observed.cols(); ++m)
        for (int r = 0; r < 3; ++r) {
            const double now = observed(r, m), before = last_observed_(r, m);
            if (now != before && !(std::isnan(now) && std::isnan(before))) return true;
        }
    return false;  // the same frame again (settling, calibration's second pass): no motion to predict
}

void MarkerIk::remember(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, const Configuration& state,
                        bool continued) {
    if (continued) std::swap(previous_solution_, last_solution_);
    has_previous_ = continued;
    last_solution_.base = state.base;
    last_solution_.joints = state.joints;
    last_observed_ = observed;
    has_last_ = true;
}

bool MarkerIk::rigid_fit(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state) {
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

bool MarkerIk::initialize(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state) {
    IkResult result;
    limb_armed_.clear();  // (a new start: track() arms a limb once it fits)
    if (!rigid_fit(observed, state)) return false;
    // Two starts from the rigid fit, the better kept: the pose solved at once, and the pose solved from the trunk
    // outwards. Neither is always the better: a stage without a limb's distal markers leaves its proximal joints
    // barely pinned down, and a tight solve can take them to their limits.
    Configuration staged = state;
    for (int i = 0; i < 5; ++i) result = solve(observed, state);
    std::vector<int> depths(marker_depth_);
    std::sort(depths.begin(), depths.end());
    depths.erase(std::unique(depths.begin(), depths.end()), depths.end());
    Eigen::Matrix3Xd proximal(observed);
    for (size_t k = 0; k + 1 < depths.size(); ++k) {
        for (Index m = 0; m < proximal.cols(); ++m)
            if (marker_depth_[static_cast<size_t>(m)] > depths[k])
                proximal.col(m).setConstant(std::numeric_limits<double>::quiet_NaN());
            else
                proximal.col(m) = observed.col(m);
        for (int i = 0; i < 3; ++i)
            if (solve(proximal, staged).status == IkStatus::kTooFewMarkers) break;
    }
    // The staged solves are not a motion: the frame's own solves start without a velocity to predict.
    has_last_ = has_previous_ = false;
    IkResult from_trunk;
    for (int i = 0; i < 5; ++i) from_trunk = solve(observed, staged);
    if (from_trunk.status != IkStatus::kTooFewMarkers && from_trunk.rms < result.rms) {
        state = staged;
        result = from_trunk;
    } else {
        has_last_ = has_previous_ = false;
        result = solve(observed, state);  // the kept pose is the last solve's, for the stream that follows
    }
    if (result.status != IkStatus::kTooFewMarkers) retry_limbs(observed, state, result);
    take_nearer_branches(state);
    return true;
}

void MarkerIk::take_nearer_branches(Configuration& state) {
    const auto wrapped = [](double angle) { return angle - 2 * M_PI * std::floor((angle + M_PI) / (2 * M_PI)); };
    for (const auto& [a, b, c] : ball_joints_) {
        double& first = state.joints[a];
        double& middle = state.joints[b];
        double& last = state.joints[c];
        middle = wrapped(middle);
        if (std::abs(middle) > M_PI / 2) {
            first += M_PI;
            middle = wrapped(M_PI - middle);
            last += M_PI;
        }
        first = wrapped(first);
        last = wrapped(last);
    }
    if (has_last_) last_solution_.joints = state.joints;  // (the same pose: the warm start goes on from it)
}

double MarkerIk::limb_error(size_t limb) const {
    double worst = 0.0;
    for (const Index m : limbs_[limb].markers)
        if (marker_errors_[m] > worst) worst = marker_errors_[m];  // (NaN: not used)
    return worst;
}

void MarkerIk::retry_limbs(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state,
                           IkResult& result, const std::vector<char>& only) {
    const Vector& lower = model_.lower_limits();
    const Vector& upper = model_.upper_limits();
    Configuration start, tried;  // (allocated at a start only, as the staged solves' copies are)
    Vector kept_errors;
    for (size_t index = 0; index < limbs_.size(); ++index) {
        const Limb& limb = limbs_[index];
        const auto fits = [&]() { return limb_fits(index); };
        if ((!only.empty() && !only[index]) || fits()) continue;
        start = state;
        kept_errors = marker_errors_;
        double best = result.rms;
        bool found = false;
        // The limb's joints' squared distance from the zero pose: of two tries that fit alike, the one nearer it is
        // kept. Where a limb's joints are free all round (the CMU skeleton's continuous humeri) two tries can find
        // one pose in two branches of its Euler angles (rz + pi, pi - ry, rx + pi): the nearer one is the branch
        // the stream's own tracking from the zero pose takes, so that a start mid-take gives the angles a take
        // tracked from its start does.
        const auto from_rest = [&](const Vector& q) {
            double sum = 0;
            for (const int j : limb.joints) sum += q[j] * q[j];
            return sum;
        };
        const double alike = 1e-5;  // m RMS
        const auto attempt = [&](const Vector& joints) {
            tried.base = start.base;
            tried.joints = joints;
            has_last_ = has_previous_ = false;  // another start of the frame, not a motion
            const IkResult r = solve(observed, tried);
            if (r.status == IkStatus::kTooFewMarkers || !fits()) return;
            const bool better = r.rms < best - alike ||
                                (r.rms < best + alike && (!found || from_rest(tried.joints) < from_rest(state.joints)));
            if (better) {
                best = std::min(best, r.rms);
                state = tried;
                found = true;
            }
        };
        Vector joints = start.joints;
        for (const int j : limb.joints) {
            const double q = start.joints[j];
            double values[4];
            int count = 0;
            for (const int quarters : {-2, -1, 1, 2}) {
                const double v = std::clamp(q + quarters * M_PI / 2, lower[j], upper[j]);
                if (std::abs(v - q) < M_PI / 4 || std::find(values, values + count, v) != values + count) continue;
                values[count++] = v;
                joints[j] = v;
                attempt(joints);
            }
            joints[j] = q;
        }
        for (const double sign : {0.0, -1.0}) {  // the limb at rest, and its joints negated
            for (const int j : limb.joints) joints[j] = std::clamp(sign * start.joints[j], lower[j], upper[j]);
            if (joints != start.joints) attempt(joints);
            joints = start.joints;
        }
        if (found) {
            // The kept start's solve, for the next limb's errors and the stream that follows.
            has_last_ = has_previous_ = false;
            result = solve(observed, state);
        } else {  // the state as it was, and the errors and the warm start's history its last solve left
            marker_errors_ = kept_errors;
            remember(observed, state, false);
        }
    }
}

IkResult MarkerIk::track(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state) {
    if (!lost_) {
        IkResult result = solve(observed, state);
        lost_ = result.status == IkStatus::kTooFewMarkers;
        if (lost_) return result;
        if (limb_armed_.size() != limbs_.size()) limb_armed_.assign(limbs_.size(), 0);  // (a stream's first track)
        limb_tried_.assign(limbs_.size(), 0);
        bool any = false;
        const double far = 1e-3 * settings_.max_marker_error_mm;
        for (size_t l = 0; l < limbs_.size(); ++l) {
            const double error = limb_error(l);
            if (error > far && limb_armed_[l]) {
                limb_tried_[l] = 1;
                limb_armed_[l] = 0;
                any = true;
            } else if (error <= 0.5 * far) {
                limb_armed_[l] = 1;
            }
        }
        if (any) retry_limbs(observed, state, result, limb_tried_);
        return result;
    }
    found_again_ = state;
    const IkResult from_last = solve(observed, found_again_);
    if (from_last.status == IkStatus::kTooFewMarkers) return from_last;  // (still lost; the state as it was)
    lost_ = false;
    IkResult fresh;
    if (initialize(observed, state)) fresh = solve(observed, state);
    if (fresh.status != IkStatus::kTooFewMarkers && fresh.rms < from_last.rms) return fresh;
    state = found_again_;
    return solve(observed, state);  // (its marker errors and the warm start's history are this pose's)
}

IkResult MarkerIk::solve(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state) {
    const Index M = static_cast<Index>(model_.markers().size());
    require(observed.cols() == M, "markers: got ", observed.cols(), " columns, the marker set has ", M);
    require(state.joints.size() == model_.joint_count(), "configuration has ", state.joints.size(),
            " joint values, the model ", model_.joint_count());
    IkResult result;
    marker_errors_.setConstant(std::numeric_limits<double>::quiet_NaN());
    result.markers_used = mark_visible(observed);
    if (result.markers_used < settings_.min_markers) {
        result.status = IkStatus::kTooFewMarkers;
        has_last_ = has_previous_ = false;
        return result;
    }
    const bool continued = follows_last_solve(observed, state);
    const double cost = continued && has_previous_ ? warm_start(observed, state) : evaluate(observed, state);
    minimize(observed, state, cost, result);
    // Keep the base rotation orthonormal over long streams.
    state.base.rotation = orthonormalized(state.base.rotation);
    measure_fit(observed, result);
    remember(observed, state, continued);
    return result;
}

int MarkerIk::mark_visible(const Eigen::Ref<const Eigen::Matrix3Xd>& observed) {
    int used = 0;
    for (Index m = 0; m < observed.cols(); ++m) {
        const bool seen = observed.col(m).allFinite() && weights_[m] > 0;
        visible_[static_cast<size_t>(m)] = seen ? 1 : 0;
        used += seen ? 1 : 0;
    }
    return used;
}

double MarkerIk::warm_start(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state) {
    // Constant velocity of the base: the last frame's move and turn (in the base's own frame) once more. The
    // joints start where they were: extrapolated, the directions the markers barely pin down (the twist split
    // between the three spine joints, or the neck's) kept their speed, as the solve stops before correcting
    // them, and drifted (99th percentile of the spine joints' error 2.9 -> 4.8 degrees on a clean stream).
    candidate_.base.position = 2.0 * state.base.position - previous_solution_.base.position;
    candidate_.base.rotation =
        state.base.rotation * (previous_solution_.base.rotation.transpose() * state.base.rotation);
    candidate_.joints = state.joints;
    // The prediction first: under noise it fits worse more often than not (a stop, a turn, the noise of the
    // last two solutions), and then the last solution's evaluation is already the one in the buffers.
    const double predicted_cost = evaluate(observed, candidate_);
    double cost = evaluate(observed, state);
    if (predicted_cost < cost) {
        std::swap(state, candidate_);
        cost = evaluate(observed, state);
    }
    return cost;
}

void MarkerIk::minimize(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state, double cost,
                        IkResult& result) {
    double lambda = settings_.initial_damping;
    result.status = IkStatus::kMaxIterations;
    for (int iteration = 0; iteration < settings_.max_iterations; ++iteration) {
        result.iterations = iteration + 1;
        build_jacobian(state);
        build_normal_equations();
        add_priors(state);
        if (descend(observed, state, cost, lambda, result.markers_used)) {
            result.status = IkStatus::kConverged;
            break;
        }
    }
}

void MarkerIk::add_priors(const Configuration& state) {
    const Index n = gradient_.size();
    if (has_pose_prior_) {
        for (int j = 0; j < model_.joint_count(); ++j) normal_diagonal(6 + j) += pose_prior_[j];
        gradient_.tail(n - 6) -= pose_prior_.cwiseProduct(state.joints);
    }
    for (const Coupling& c : coupling_) {
        const double d = state.joints[c.upper - 6] - state.joints[c.lower - 6];
        normal_diagonal(c.upper) += coupling_weight_;
        normal_diagonal(c.lower) += coupling_weight_;
        normal_[c.entry] -= coupling_weight_;
        gradient_[c.upper] -= coupling_weight_ * d;
        gradient_[c.lower] += coupling_weight_ * d;
    }
}

bool MarkerIk::descend(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state, double& cost,
                       double& lambda, int markers_used) {
    for (;;) {
        damped_step(state, lambda);
        step_candidate(state);
        const double candidate_cost = evaluate(observed, candidate_);
        if (candidate_cost < cost) {
            const bool converged = gains_little(cost, candidate_cost, markers_used);
            std::swap(state, candidate_);
            cost = candidate_cost;
            lambda = std::max(lambda * 0.3, 1e-9);
            return converged;
        }
        lambda *= 10.0;
        if (lambda > 1e6) {
            evaluate(observed, state);  // the residual of the kept state
            return true;                // no step improves: a (local) minimum
        }
    }
}

void MarkerIk::damped_step(const Configuration& state, double lambda) {
    const Index n = gradient_.size();
    for (Index i = 0; i < n; ++i) normal_diagonal(i) += lambda * normal_diagonal(i) + settings_.regularisation;
    system_.factorize(normal_);
    step_ = gradient_;
    system_.substitute(step_);
    free_step_ = step_;
    hold_at_limits(state);
    for (Index i = 0; i < n; ++i)
        normal_diagonal(i) = (normal_diagonal(i) - settings_.regularisation) / (1.0 + lambda);
}

void MarkerIk::hold_at_limits(const Configuration& state) {
    // Joints at a limit that the step would push further out are held there (an active set): clamping them after
    // the step would cut the step short for every joint coupled to them.
    for (int pass = 0; pass < 3; ++pass) {
        bool held = false;
        for (int j = 0; j < model_.joint_count(); ++j) {
            const double q = state.joints[j], d = step_[6 + j];
            if (held_[static_cast<size_t>(j)]) continue;
            if ((q <= model_.lower_limits()[j] && d < 0) || (q >= model_.upper_limits()[j] && d > 0)) {
                held_[static_cast<size_t>(j)] = 1;
                held_unknowns_.push_back(6 + j);
                held = true;
            }
        }
        if (!held) break;
        system_.hold(held_unknowns_, free_step_, step_);
    }
    std::fill(held_.begin(), held_.end(), 0);
    held_unknowns_.clear();
}

void MarkerIk::step_candidate(const Configuration& state) {
    const Index n = step_.size();
    candidate_.base.position = state.base.position + step_.head<3>();
    candidate_.base.rotation = state.base.rotation * rotation_of(step_.segment<3>(3));
    candidate_.joints =
        (state.joints + step_.tail(n - 6)).cwiseMax(model_.lower_limits()).cwiseMin(model_.upper_limits());
}

bool MarkerIk::gains_little(double before, double after, int markers_used) const {
    const double gain = (before - after) / std::max(before, 1e-300);
    const double used = markers_used;
    const double rms_before = std::sqrt(before / used), rms_after = std::sqrt(after / used);
    return gain < settings_.tolerance || rms_after < settings_.absolute_tolerance ||
           rms_before - rms_after < settings_.absolute_tolerance;
}

void MarkerIk::measure_fit(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, IkResult& result) {
    // fk_ holds the kept state's markers (the last evaluation was of the accepted step, or of the kept state).
    double squared = 0.0;
    for (Index m = 0; m < observed.cols(); ++m) {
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
}

}  // namespace primctl::kinematics
