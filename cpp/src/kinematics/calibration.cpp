#include "primctl/kinematics/calibration.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "primctl/common/error.hpp"

namespace primctl::kinematics {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double median_of(std::vector<double> values) {
    values.erase(std::remove_if(values.begin(), values.end(), [](double v) { return !std::isfinite(v); }),
                 values.end());
    if (values.empty()) return kNaN;
    const size_t half = values.size() / 2;
    std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(half), values.end());
    const double upper = values[half];
    if (values.size() % 2 == 1) return upper;
    return 0.5 * (upper + *std::max_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(half)));
}

// The segments a marker's position depends on: for every link c on the way from the marker's link to the
// root whose joint sits away from its parent's origin, (segment of the parent, c).
struct Segments {
    std::vector<int> links;                               // segment -> the link it scales
    std::vector<double> lengths;                          // segment -> its longest child offset, metres
    std::vector<std::vector<std::pair<int, int>>> chains;  // marker -> (segment, child link)
};

Segments segments_of(const BodyModel& model) {
    Segments out;
    std::vector<int> segment_of_link(model.link_names().size(), -1);
    for (size_t m = 0; m < model.markers().size(); ++m) {
        std::vector<std::pair<int, int>> chain;
        for (int child = model.marker_links()[m]; child > 0; child = model.parent_link(child)) {
            const double length = model.origin_in_parent(child).norm();
            if (length < 1e-9) continue;  // a joint at its parent's origin: no length to scale
            const int parent = model.parent_link(child);
            int& segment = segment_of_link[static_cast<size_t>(parent)];
            if (segment < 0) {
                segment = static_cast<int>(out.links.size());
                out.links.push_back(parent);
                out.lengths.push_back(0.0);
            }
            out.lengths[static_cast<size_t>(segment)] = std::max(out.lengths[static_cast<size_t>(segment)], length);
            chain.emplace_back(segment, child);
        }
        out.chains.push_back(std::move(chain));
    }
    return out;
}

// Frames sampled evenly from [0, n), at most `count`, first and last included.
std::vector<Index> sampled_frames(Index n, int count) {
    std::vector<Index> out;
    const Index k = std::min<Index>(n, count);
    for (Index i = 0; i < k; ++i) {
        const Index frame = k == 1 ? 0 : static_cast<Index>(std::llround(double(i) * double(n - 1) / double(k - 1)));
        if (out.empty() || frame != out.back()) out.push_back(frame);
    }
    return out;
}

// One round's IK errors over the sampled frames: per-frame RMS and per marker and frame (metres, NaN unused).
struct Errors {
    Vector frames;
    Matrix markers;  // M x F
    double median_mm() const {
        return 1e3 * median_of(std::vector<double>(frames.data(), frames.data() + frames.size()));
    }
};

void record(const MarkerIk& ik, const IkResult& result, Index k, Errors& errors) {
    if (result.status == IkStatus::kTooFewMarkers) return;
    errors.frames[k] = result.rms;
    errors.markers.col(k) = ik.marker_errors();
}

Vector per_marker_median_mm(const Errors& errors) {
    Vector out(errors.markers.rows());
    for (Index m = 0; m < errors.markers.rows(); ++m) {
        const Vector row = errors.markers.row(m).transpose();
        out[m] = 1e3 * median_of(std::vector<double>(row.data(), row.data() + row.size()));
    }
    return out;
}

Eigen::Matrix3Xd frame_of(const Eigen::Ref<const RowMatrix>& frames, Index t) {
    Eigen::Matrix3Xd out(3, frames.cols() / 3);
    for (Index m = 0; m < out.cols(); ++m) out.col(m) = frames.row(t).segment<3>(3 * m).transpose();
    return out;
}

}  // namespace

CalibrationResult calibrate(const BodyModel& model, const Eigen::Ref<const RowMatrix>& frames,
                            const CalibrationSettings& settings, const IkSettings& ik_settings,
                            const Vector& standing_joints) {
    validate(settings);
    validate(ik_settings);
    const Index M = static_cast<Index>(model.markers().size());
    require(M > 0, "calibration: model '", model.name(), "' has no markers");
    require(frames.cols() == 3 * M, "calibration: frames have ", frames.cols(), " columns, the marker set's ", M,
            " markers need ", 3 * M);
    require(frames.rows() >= 1, "calibration: the trial has no frames");
    // The poses solved further than a stream needs: what the IK leaves unsolved, the fit would take for the
    // model's error.
    IkSettings tight = ik_settings;
    tight.tolerance = std::min(tight.tolerance, 1e-4);
    tight.absolute_tolerance = std::min(tight.absolute_tolerance, 1e-6);
    const Segments segments = segments_of(model);
    const Index S = static_cast<Index>(segments.links.size());
    const Index unknowns = S + 3 * M;
    require(standing_joints.size() == 0 || standing_joints.size() == model.joint_count(), "calibration: ",
            standing_joints.size(), " standing joints given, the model has ", model.joint_count(), " joints");
    // The standing prior in the IK's units, m^2 per rad^2: (mm per degree)^2.
    const double per_rad = 1e-3 * settings.standing_prior_mm_per_deg * 180.0 / M_PI;
    const Vector pose_prior = standing_joints.size() == 0 ? Vector::Zero(model.joint_count())
                                                          : Vector(standing_joints.cwiseAbs() * per_rad * per_rad);
    const std::vector<Index> fitted = sampled_frames(frames.rows(), settings.fit_frames);
    const Index F = static_cast<Index>(fitted.size());
    std::vector<Eigen::Matrix3Xd> observed;
    for (Index t : fitted) observed.push_back(frame_of(frames, t));

    Vector scales = Vector::Ones(static_cast<Index>(model.link_names().size()));
    std::vector<Marker> markers = model.markers();
    std::vector<Configuration> poses(static_cast<size_t>(F), model.neutral());
    CalibrationResult result;
    result.fitted_frames = fitted;
    Errors before, best;
    double best_median = std::numeric_limits<double>::infinity();
    Vector best_scales = scales;
    std::vector<Marker> best_markers = markers;

    for (int round = 0; round <= settings.rounds; ++round) {
        BodyModel current = model.scaled(scales);
        current.set_markers(markers);
        MarkerIk ik(current, tight);
        ik.set_pose_prior(pose_prior);
        Errors errors{Vector::Constant(F, kNaN), Matrix::Constant(M, F, kNaN)};
        if (round == 0) {
            // Track the trial in order up to the last sampled frame: poses follow the motion, warm-started.
            Configuration state = current.neutral();
            bool tracking = false;
            Index k = 0;
            for (Index t = 0; t <= fitted.back(); ++t) {
                const Eigen::Matrix3Xd frame = t == fitted[static_cast<size_t>(k)] ? observed[static_cast<size_t>(k)]
                                                                                   : frame_of(frames, t);
                IkResult solved;
                if (!tracking) {
                    if (ik.initialize(frame, state))
                        for (int i = 0; i < 5; ++i) solved = ik.solve(frame, state);
                    tracking = solved.status != IkStatus::kTooFewMarkers;
                } else {
                    solved = ik.solve(frame, state);
                }
                if (t == fitted[static_cast<size_t>(k)]) {
                    poses[static_cast<size_t>(k)] = state;
                    if (tracking) record(ik, solved, k, errors);
                    ++k;
                }
            }
        } else {
            for (Index k = 0; k < F; ++k) {
                if (!std::isfinite(before.frames[k])) continue;  // never tracked in the first round
                Configuration& state = poses[static_cast<size_t>(k)];
                IkResult solved = ik.solve(observed[static_cast<size_t>(k)], state);
                if (solved.status != IkStatus::kTooFewMarkers) solved = ik.solve(observed[static_cast<size_t>(k)], state);
                record(ik, solved, k, errors);
            }
        }
        const double median = errors.median_mm();
        require(std::isfinite(median), "calibration: no frame of the trial has ", ik_settings.min_markers,
                " markers of the set (ik.min_markers)");
        result.round_median_mm.push_back(median);
        if (round == 0) before = errors;
        const bool improved = median < best_median;
        const bool enough = round > 0 && median > best_median * (1.0 - settings.min_improvement);
        if (improved) {
            best_median = median;
            best = errors;
            best_scales = scales;
            best_markers = markers;
        }
        if (enough || round == settings.rounds) break;

        // (b) offsets and scales: one Gauss-Newton step of the whole problem, each frame's pose eliminated
        // (its Schur complement), so that the step moves the parameters as the poses will follow them. The
        // Cauchy scale follows the errors down (never below robust_scale_mm): against a generic model every
        // marker is centimetres off, and a fixed small scale would weigh all of them as outliers.
        const double c = std::max(1e-3 * settings.robust_scale_mm, 2e-3 * median);
        ForwardKinematics fk(current);
        Matrix normal = Matrix::Zero(unknowns, unknowns);
        Vector gradient = Vector::Zero(unknowns);
        std::vector<Index> columns;
        Eigen::Matrix<double, 3, Eigen::Dynamic> J;
        const Index P = 6 + model.joint_count();
        Matrix pose_normal(P, P), pose_coupling(P, unknowns), eliminated(P, unknowns);
        Vector pose_gradient(P);
        Eigen::LDLT<Matrix> pose_solver(P);
        for (Index k = 0; k < F; ++k) {
            if (!std::isfinite(errors.frames[k])) continue;
            const Configuration& pose = poses[static_cast<size_t>(k)];
            fk.compute(pose);
            const Matrix& pose_jacobian = ik.jacobian(pose);
            pose_normal.setZero();
            pose_coupling.setZero();
            pose_gradient.setZero();
            for (Index m = 0; m < M; ++m) {
                const Eigen::Vector3d seen = observed[static_cast<size_t>(k)].col(m);
                const double weight = markers[static_cast<size_t>(m)].weight;
                if (!seen.allFinite() || weight <= 0) continue;
                const Eigen::Vector3d e = seen - fk.markers().col(m);
                const double r = e.norm() / c;
                const double w = weight / (1.0 + r * r);
                const auto& chain = segments.chains[static_cast<size_t>(m)];
                columns.clear();
                J.resize(3, static_cast<Index>(chain.size()) + 3);
                for (size_t i = 0; i < chain.size(); ++i) {
                    const auto [segment, child] = chain[i];
                    J.col(static_cast<Index>(i)) =
                        fk.link_frame(model.parent_link(child)).linear() * model.origin_in_parent(child);
                    columns.push_back(segment);
                }
                J.rightCols<3>() = fk.link_frame(current.marker_links()[static_cast<size_t>(m)]).linear();
                for (int i = 0; i < 3; ++i) columns.push_back(S + 3 * m + i);
                const auto Jp = pose_jacobian.middleRows<3>(3 * m);
                pose_normal.noalias() += w * Jp.transpose() * Jp;
                pose_gradient.noalias() += w * Jp.transpose() * e;
                for (Index a = 0; a < J.cols(); ++a) {
                    const Index column = columns[static_cast<size_t>(a)];
                    pose_coupling.col(column).noalias() += w * Jp.transpose() * J.col(a);
                    gradient[column] += w * J.col(a).dot(e);
                    for (Index b = 0; b < J.cols(); ++b)
                        normal(column, columns[static_cast<size_t>(b)]) += w * J.col(a).dot(J.col(b));
                }
            }
            // The IK's regularisation: joints no marker pins down do not take the parameters with them.
            for (Index i = 0; i < P; ++i) pose_normal(i, i) += ik_settings.regularisation + 1e-9;
            // The standing prior holds the poses too: the step counts that a static trial's joints stay near 0.
            pose_normal.diagonal().tail(model.joint_count()) += pose_prior;
            pose_gradient.tail(model.joint_count()) -= pose_prior.cwiseProduct(pose.joints);
            pose_solver.compute(pose_normal);
            eliminated = pose_solver.solve(pose_coupling);
            normal.noalias() -= pose_coupling.transpose() * eliminated;
            gradient.noalias() -= eliminated.transpose() * pose_gradient;
        }
        for (Index s = 0; s < S; ++s) {
            const double length = segments.lengths[static_cast<size_t>(s)];
            const double prior = settings.length_prior_frames * length * length;
            normal(s, s) += prior;
            gradient[s] -= prior * (scales[segments.links[static_cast<size_t>(s)]] - 1.0);
        }
        // Each offset is held toward the given one as firmly as the marker's prior says (a free marker keeps a
        // token weight, so that one never seen stays put).
        for (Index m = 0; m < M; ++m) {
            const Marker& given = model.markers()[static_cast<size_t>(m)];
            const double strength = std::max(settings.offset_prior_frames * given.prior, 1e-6);
            const Eigen::Vector3d away = markers[static_cast<size_t>(m)].offset - given.offset;
            for (int i = 0; i < 3; ++i) {
                normal(S + 3 * m + i, S + 3 * m + i) += strength;
                gradient[S + 3 * m + i] -= strength * away[i];
            }
        }
        const Vector step = normal.ldlt().solve(gradient);
        for (Index s = 0; s < S; ++s) {
            double& scale = scales[segments.links[static_cast<size_t>(s)]];
            scale = std::clamp(scale + step[s], settings.min_scale, settings.max_scale);
        }
        for (Index m = 0; m < M; ++m) markers[static_cast<size_t>(m)].offset += step.segment<3>(S + 3 * m);
    }
    result.markers = best_markers;
    result.link_scales = best_scales;
    result.frame_error_before_mm = 1e3 * before.frames;
    result.frame_error_after_mm = 1e3 * best.frames;
    result.marker_error_before_mm = per_marker_median_mm(before);
    result.marker_error_after_mm = per_marker_median_mm(best);
    return result;
}

BodyModel calibrated_model(const BodyModel& model, const CalibrationResult& result) {
    BodyModel out = model.scaled(result.link_scales);
    out.set_markers(result.markers);
    return out;
}

}  // namespace primctl::kinematics
