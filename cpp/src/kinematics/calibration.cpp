#include "primctl/kinematics/calibration.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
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
// root whose joint sits away from its parent's origin, (segment of the parent, c) when c's place is scaled with
// its parent, or (free origin, c) when the fit places c's joint as a point (free_links).
struct Segments {
    std::vector<int> links;                               // segment -> the link it scales
    std::vector<double> lengths;                          // segment -> its longest child offset, metres
    std::vector<std::vector<std::pair<int, int>>> chains;  // marker -> (segment, child link)
    std::vector<int> free_links;                          // free origin -> the link whose joint it places
    std::vector<std::vector<int>> free_chains;            // marker -> free origins on its chain
};

Segments segments_of(const BodyModel& model, const std::vector<bool>& free_origin) {
    Segments out;
    std::vector<int> segment_of_link(model.link_names().size(), -1), free_of_link(model.link_names().size(), -1);
    for (size_t m = 0; m < model.markers().size(); ++m) {
        std::vector<std::pair<int, int>> chain;
        std::vector<int> free;
        for (int child = model.marker_links()[m]; child > 0; child = model.parent_link(child)) {
            if (free_origin[static_cast<size_t>(child)]) {
                int& index = free_of_link[static_cast<size_t>(child)];
                if (index < 0) {
                    index = static_cast<int>(out.free_links.size());
                    out.free_links.push_back(child);
                }
                free.push_back(index);
                continue;
            }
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
        out.free_chains.push_back(std::move(free));
    }
    return out;
}

// The joints whose place a landmark at its link's origin gives and nothing else holds: the first joint above the
// landmark's link that sits away from its parent's origin, when that parent is part of the root's rigid body
// (joined to it by fixed joints). A hip centre so places the hip in the pelvis, which has no bone axis that
// a scale could keep it on; a knee or an ankle centre stays on its bone's axis (the segment's scale).
std::vector<bool> free_origins_of(const BodyModel& model, const std::vector<Marker>& landmarks) {
    std::vector<bool> out(model.link_names().size(), false);
    for (const Marker& landmark : landmarks) {
        if (landmark.offset.norm() > 1e-9) continue;
        int child = model.link_index(landmark.link);
        while (child > 0 && model.origin_in_parent(child).norm() < 1e-9) child = model.parent_link(child);
        if (child <= 0) continue;
        int body = model.parent_link(child);
        while (body > 0 && model.joint_of_link(body) < 0) body = model.parent_link(body);
        if (body == 0) out[static_cast<size_t>(child)] = true;
    }
    return out;
}

// Each link's joint origin in its parent's frame: scaled with its parent, or placed (free).
Eigen::Matrix3Xd origins_of(const BodyModel& model, const Vector& scales, const Eigen::Matrix3Xd& placed,
                            const std::vector<bool>& free_origin) {
    Eigen::Matrix3Xd out(3, static_cast<Index>(model.link_names().size()));
    out.col(0).setZero();
    for (Index l = 1; l < out.cols(); ++l)
        out.col(l) = free_origin[static_cast<size_t>(l)]
                         ? Eigen::Vector3d(placed.col(l))
                         : Eigen::Vector3d(scales[model.parent_link(static_cast<int>(l))] *
                                           model.origin_in_parent(static_cast<int>(l)));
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

// The frame's errors: every marker's, and the RMS of the first `real` (the trial's markers, not the landmarks).
void record(const MarkerIk& ik, const IkResult& result, Index k, Index real, Errors& errors) {
    if (result.status == IkStatus::kTooFewMarkers) return;
    errors.markers.col(k) = ik.marker_errors();
    double squared = 0;
    int used = 0;
    for (Index m = 0; m < real; ++m)
        if (std::isfinite(errors.markers(m, k))) {
            squared += errors.markers(m, k) * errors.markers(m, k);
            ++used;
        }
    errors.frames[k] = used > 0 ? std::sqrt(squared / used) : kNaN;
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

// A HingeMarker resolved in the model: the rule a (o_m - c) = side * distance, a the hinge's axis in the marker's
// link's frame, c the joint's centre there (the hinge link's origin when the marker is on its parent, scaled with
// the parent or placed; the link's own origin, 0, when it is on the hinge's link).
struct HingeRule {
    Index marker = -1;
    int hinge = -1;            // the hinge's link
    bool on_parent = false;    // the marker on the hinge's parent (else on the hinge's link)
    Eigen::Vector3d axis;      // in the marker's link's frame
    double target = 0;         // side * distance, metres
};

// The centre of the rule's joint in the marker's link's frame, given the calibration's current origins.
Eigen::Vector3d hinge_centre(const HingeRule& rule, const Eigen::Matrix3Xd& origins) {
    return rule.on_parent ? Eigen::Vector3d(origins.col(rule.hinge)) : Eigen::Vector3d::Zero();
}

// How far a heel-to-toe line may be from square to the shank and still be a foot's.
constexpr double kMaxFootTurn = M_PI / 4;

}  // namespace

FootFrame align_foot(const BodyModel& model, std::vector<Marker>& markers, const std::string& heel,
                     const std::string& toe) {
    const auto find = [&](const std::string& name) {
        const auto at = std::find_if(markers.begin(), markers.end(), [&](const Marker& m) { return m.name == name; });
        require(at != markers.end(), "foot frame: the marker set has no marker '", name, "'");
        return static_cast<size_t>(at - markers.begin());
    };
    const size_t h = find(heel), t = find(toe);
    FootFrame out;
    out.link = markers[h].link;
    const int foot = model.link_index(out.link);
    require(foot >= 0, "foot frame: marker ", heel, "'s link '", out.link, "' is not a link of model '", model.name(),
            "'");
    if (markers[t].link != out.link) {
        out.reason = heel + " and " + toe + " are on different links";
        return out;
    }
    for (const Marker& m : markers) {
        int link = model.link_index(m.link);
        if (link == foot) continue;
        while (link > 0 && link != foot) link = model.parent_link(link);
        if (link == foot) {
            out.reason = "marker " + m.name + " is on a link below " + out.link;
            return out;
        }
    }
    if (model.joint_of_link(foot) < 0) {
        out.reason = out.link + " has no joint of its own to turn about";
        return out;
    }
    // The ankle: the foot's joints up to the first that sits away from its parent's origin; the shank above it,
    // its long axis from its own origin to the ankle.
    int ankle = foot;
    while (ankle > 0 && model.origin_in_parent(ankle).norm() < 1e-9) ankle = model.parent_link(ankle);
    if (ankle <= 0) {
        out.reason = "no shank above " + out.link;
        return out;
    }
    Configuration zero = model.neutral();
    zero.joints.setZero();
    ForwardKinematics fk(model);
    fk.compute(zero);
    const Eigen::Matrix3d F = fk.link_frame(foot).linear();
    const Eigen::Vector3d shank =
        (fk.link_frame(model.parent_link(ankle)).linear() * model.origin_in_parent(ankle)).normalized();
    const Eigen::Vector3d axis = F * model.joint_axis(foot);
    const Eigen::Vector3d line = F * (markers[t].offset - markers[h].offset);
    // The line turned by phi about the axis: along + cos(phi) across + sin(phi) axis x across; square to the shank
    // where a cos(phi) + b sin(phi) = -c.
    const Eigen::Vector3d along = axis * axis.dot(line), across = line - along;
    const double a = across.dot(shank), b = axis.cross(across).dot(shank), c = along.dot(shank);
    const double reach = std::hypot(a, b);
    if (line.norm() < 1e-9 || reach < std::abs(c) || reach < 1e-9) {
        out.reason =
            "no turn about " + out.link + "'s joint puts the " + heel + "-" + toe + " line square to the shank";
        return out;
    }
    const auto wrapped = [](double v) { return std::remainder(v, 2 * M_PI); };
    const double mid = std::atan2(b, a), half = std::acos(std::clamp(-c / reach, -1.0, 1.0));
    const double first = wrapped(mid + half), second = wrapped(mid - half);
    const double phi = std::abs(first) < std::abs(second) ? first : second;
    if (std::abs(phi) > kMaxFootTurn) {
        out.reason = "the " + heel + "-" + toe + " line is " +
                     std::to_string(int(std::lround(std::abs(phi) * 180 / M_PI))) +
                     " degrees from square to the shank";
        return out;
    }
    const Eigen::Matrix3d turn(Eigen::AngleAxisd(phi, model.joint_axis(foot)));
    for (Marker& m : markers)
        if (m.link == out.link) m.offset = turn * m.offset;
    out.turned_deg = phi * 180 / M_PI;
    return out;
}

CalibrationResult calibrate(const BodyModel& model, const Eigen::Ref<const RowMatrix>& frames,
                            const CalibrationSettings& settings, const IkSettings& ik_settings,
                            const Vector& standing_joints, const std::vector<Marker>& landmarks,
                            const RowMatrix& landmark_frames,
                            const std::vector<std::pair<std::string, std::string>>& feet,
                            const std::vector<HingeMarker>& hinge_markers) {
    validate(settings);
    validate(ik_settings);
    const Index real = static_cast<Index>(model.markers().size());
    require(real > 0, "calibration: model '", model.name(), "' has no markers");
    require(frames.cols() == 3 * real, "calibration: frames have ", frames.cols(), " columns, the marker set's ",
            real, " markers need ", 3 * real);
    require(frames.rows() >= 1, "calibration: the trial has no frames");
    const Index L = static_cast<Index>(landmarks.size());
    require(L == 0 || (landmark_frames.rows() == frames.rows() && landmark_frames.cols() == 3 * L),
            "calibration: the landmarks' frames are ", landmark_frames.rows(), " x ", landmark_frames.cols(), ", the ",
            L, " landmarks of the ", frames.rows(), " frames need ", frames.rows(), " x ", 3 * L);
    // The landmarks are markers of the fit whose offsets are held: the model's markers, then them.
    BodyModel base = model;
    std::vector<Marker> markers = model.markers();
    markers.insert(markers.end(), landmarks.begin(), landmarks.end());
    base.set_markers(markers);
    const Index M = real + L;
    RowMatrix trial(frames.rows(), 3 * M);
    trial.leftCols(3 * real) = frames;
    if (L > 0) trial.rightCols(3 * L) = landmark_frames;
    const std::vector<bool> free_origin = free_origins_of(base, landmarks);
    // The poses solved further than a stream needs: what the IK leaves unsolved, the fit would take for the
    // model's error.
    IkSettings tight = ik_settings;
    tight.tolerance = std::min(tight.tolerance, 1e-4);
    tight.absolute_tolerance = std::min(tight.absolute_tolerance, 1e-6);
    const Segments segments = segments_of(base, free_origin);
    const Index S = static_cast<Index>(segments.links.size());
    const Index O = static_cast<Index>(segments.free_links.size());
    const Index offsets = S + 3 * O;  // the first offset column; the landmarks' offsets are not unknowns
    const Index unknowns = offsets + 3 * real;
    require(standing_joints.size() == 0 || standing_joints.size() == model.joint_count(), "calibration: ",
            standing_joints.size(), " standing joints given, the model has ", model.joint_count(), " joints");
    // The standing prior and the coupling in the IK's units.
    const double standing = prior_weight(settings.standing_prior_mm_per_deg);
    const Vector pose_prior = standing_joints.size() == 0 ? Vector::Zero(model.joint_count())
                                                          : Vector(standing_joints.cwiseAbs() * standing);
    const double coupling = prior_weight(ik_settings.coupling_mm_per_deg);
    // The frames fitted: evenly spaced over those that show the markers the IK needs (one without them is not
    // solved: sampled, it would be a frame of the fit lost, and counted as fitted).
    std::vector<Index> usable;
    for (Index t = 0; t < frames.rows(); ++t) {
        int seen = 0;
        for (Index m = 0; m < real; ++m) seen += frames.row(t).segment<3>(3 * m).allFinite() ? 1 : 0;
        if (seen >= ik_settings.min_markers) usable.push_back(t);
    }
    require(!usable.empty(), "calibration: no frame of the trial has ", ik_settings.min_markers,
            " markers of the set (ik.min_markers)");
    std::vector<Index> fitted;
    for (Index k : sampled_frames(static_cast<Index>(usable.size()), settings.fit_frames))
        fitted.push_back(usable[static_cast<size_t>(k)]);
    const Index F = static_cast<Index>(fitted.size());
    std::vector<Eigen::Matrix3Xd> observed;
    for (Index t : fitted) observed.push_back(frame_of(trial, t));

    Vector scales = Vector::Ones(static_cast<Index>(model.link_names().size()));
    Eigen::Matrix3Xd placed = origins_of(base, scales, Eigen::Matrix3Xd(), std::vector<bool>(free_origin.size()));
    const Eigen::Matrix3Xd given_origins = placed;
    std::vector<Configuration> poses(static_cast<size_t>(F), model.neutral());
    CalibrationResult result;
    result.fitted_frames = fitted;
    Errors before, best;
    double best_median = std::numeric_limits<double>::infinity();
    Vector best_scales = scales;
    Eigen::Matrix3Xd best_placed = placed;
    std::vector<Marker> best_markers = markers;

    // The hinge markers' rules, in the given model's geometry (an axis keeps its direction in the parent's frame
    // whatever the hinge's angle: the zero pose's frames give it).
    std::vector<HingeRule> rules;
    {
        ForwardKinematics zero_fk(model);
        Configuration zero = model.neutral();
        zero.joints.setZero();
        zero_fk.compute(zero);
        for (const HingeMarker& given : hinge_markers) {
            require(std::isfinite(given.distance) && given.distance >= 0, "calibration: hinge marker ", given.marker,
                    "'s distance from its joint is ", given.distance, " m");
            HingeMarkerFit fit;
            fit.marker = given.marker;
            HingeRule rule;
            const auto at = std::find_if(markers.begin(), markers.begin() + real,
                                         [&](const Marker& m) { return m.name == given.marker; });
            rule.marker = at == markers.begin() + real ? -1 : static_cast<Index>(at - markers.begin());
            rule.hinge = model.link_index(given.link);
            const int link = rule.marker < 0 ? -1 : model.marker_links()[static_cast<size_t>(rule.marker)];
            if (rule.marker < 0) {
                fit.reason = "the marker set has no marker " + given.marker;
            } else if (rule.hinge <= 0) {
                fit.reason = "model '" + model.name() + "' has no link " + given.link + " with a joint";
            } else if (model.joint_of_link(rule.hinge) < 0 || model.joint_axis(rule.hinge).norm() < 0.5) {
                fit.reason = given.link + "'s joint is not a revolute one";
            } else if (link != rule.hinge && link != model.parent_link(rule.hinge)) {
                fit.reason = given.marker + " is on " + model.link_names()[static_cast<size_t>(link)] +
                             ", neither " + given.link + " nor its parent";
            } else {
                rule.on_parent = link != rule.hinge;
                rule.axis = zero_fk.link_frame(link).linear().transpose() *
                            (zero_fk.link_frame(rule.hinge).linear() * model.joint_axis(rule.hinge));
                const double along =
                    rule.axis.dot(markers[static_cast<size_t>(rule.marker)].offset - hinge_centre(rule, given_origins));
                fit.given_mm = 1e3 * std::abs(along);
                if (std::abs(along) < 1e-3)
                    fit.reason = "the given set puts " + given.marker + " within 1 mm of " + given.link +
                                 "'s joint along its axis: no side to hold it on";
                else
                    rule.target = std::copysign(given.distance, along);
            }
            if (fit.reason.empty() && settings.hinge_marker_prior_frames > 0) rules.push_back(rule);
            else if (fit.reason.empty()) fit.reason = "calibration.hinge_marker_prior_frames is 0";
            result.hinge_markers.push_back(fit);
        }
    }

    for (int round = 0; round <= settings.rounds; ++round) {
        BodyModel current = base.with_origins(origins_of(base, scales, placed, free_origin));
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
                                                                                   : frame_of(trial, t);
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
                    if (tracking) record(ik, solved, k, real, errors);
                    ++k;
                }
            }
        } else {
            for (Index k = 0; k < F; ++k) {
                if (!std::isfinite(before.frames[k])) continue;  // never tracked in the first round
                Configuration& state = poses[static_cast<size_t>(k)];
                IkResult solved = ik.solve(observed[static_cast<size_t>(k)], state);
                if (solved.status != IkStatus::kTooFewMarkers)
                    solved = ik.solve(observed[static_cast<size_t>(k)], state);
                record(ik, solved, k, real, errors);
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
            best_placed = placed;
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
                J.resize(3, static_cast<Index>(chain.size()));
                for (size_t i = 0; i < chain.size(); ++i) {
                    const auto [segment, child] = chain[i];
                    J.col(static_cast<Index>(i)) =
                        fk.link_frame(base.parent_link(child)).linear() * base.origin_in_parent(child);
                    columns.push_back(segment);
                }
                for (int o : segments.free_chains[static_cast<size_t>(m)]) {
                    const Index at = J.cols();
                    J.conservativeResize(3, at + 3);
                    J.middleCols<3>(at) =
                        fk.link_frame(base.parent_link(segments.free_links[static_cast<size_t>(o)])).linear();
                    for (int i = 0; i < 3; ++i) columns.push_back(S + 3 * o + i);
                }
                if (m < real) {
                    const Index at = J.cols();
                    J.conservativeResize(3, at + 3);
                    J.middleCols<3>(at) = fk.link_frame(current.marker_links()[static_cast<size_t>(m)]).linear();
                    for (int i = 0; i < 3; ++i) columns.push_back(offsets + 3 * m + i);
                }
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
            // The model's coupled joints, as the IK holds them (its poses bend the spine alike).
            for (const auto& [a, b] : model.coupled_joints()) {
                const double d = pose.joints[a] - pose.joints[b];
                pose_normal(6 + a, 6 + a) += coupling;
                pose_normal(6 + b, 6 + b) += coupling;
                pose_normal(6 + a, 6 + b) -= coupling;
                pose_normal(6 + b, 6 + a) -= coupling;
                pose_gradient[6 + a] -= coupling * d;
                pose_gradient[6 + b] += coupling * d;
            }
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
        // A placed joint is held toward its given place as firmly as a segment's length.
        for (Index o = 0; o < O; ++o) {
            const int link = segments.free_links[static_cast<size_t>(o)];
            const Eigen::Vector3d away = placed.col(link) - given_origins.col(link);
            for (int i = 0; i < 3; ++i) {
                normal(S + 3 * o + i, S + 3 * o + i) += settings.length_prior_frames;
                gradient[S + 3 * o + i] -= settings.length_prior_frames * away[i];
            }
        }
        // Each offset is held toward the given one as firmly as the marker's prior says (a free marker keeps a
        // token weight, so that one never seen stays put).
        for (Index m = 0; m < real; ++m) {
            const Marker& given = model.markers()[static_cast<size_t>(m)];
            const double strength = std::max(settings.offset_prior_frames * given.prior, 1e-6);
            const Eigen::Vector3d away = markers[static_cast<size_t>(m)].offset - given.offset;
            for (int i = 0; i < 3; ++i) {
                normal(offsets + 3 * m + i, offsets + 3 * m + i) += strength;
                gradient[offsets + 3 * m + i] -= strength * away[i];
            }
        }
        // The hinge markers' rules: a (o_m - c) = target, linear in the marker's offset and the joint's centre (its
        // parent's scale, or its placed origin).
        {
            const Eigen::Matrix3Xd origins = origins_of(base, scales, placed, free_origin);
            std::vector<std::pair<Index, double>> row;
            for (const HingeRule& rule : rules) {
                const Eigen::Vector3d offset = markers[static_cast<size_t>(rule.marker)].offset;
                const double residual = rule.target - rule.axis.dot(offset - hinge_centre(rule, origins));
                row.clear();
                for (int i = 0; i < 3; ++i) row.emplace_back(offsets + 3 * rule.marker + i, rule.axis[i]);
                if (rule.on_parent && free_origin[static_cast<size_t>(rule.hinge)]) {
                    const auto o = std::find(segments.free_links.begin(), segments.free_links.end(), rule.hinge) -
                                   segments.free_links.begin();
                    for (int i = 0; i < 3; ++i) row.emplace_back(S + 3 * o + i, -rule.axis[i]);
                } else if (rule.on_parent) {
                    const int parent = base.parent_link(rule.hinge);
                    const auto s =
                        std::find(segments.links.begin(), segments.links.end(), parent) - segments.links.begin();
                    if (s < S) row.emplace_back(s, -rule.axis.dot(base.origin_in_parent(rule.hinge)));
                }
                const double strength = settings.hinge_marker_prior_frames;
                for (const auto& [a, ja] : row) {
                    gradient[a] += strength * ja * residual;
                    for (const auto& [b, jb] : row) normal(a, b) += strength * ja * jb;
                }
            }
        }
        // A scale the step would take out of [min_scale, max_scale] is held at its bound and the step solved
        // again without it (an active set): clamped after the step instead, the unknowns coupled to it (the next
        // segment of a limb, the markers on it) would stay where they went expecting it to move further.
        Vector step = normal.ldlt().solve(gradient);
        std::vector<bool> held(static_cast<size_t>(S), false);
        for (Index pass = 0; pass < S; ++pass) {
            bool changed = false;
            for (Index s = 0; s < S; ++s) {
                const double scale = scales[segments.links[static_cast<size_t>(s)]];
                if (!held[static_cast<size_t>(s)] &&
                    (scale + step[s] < settings.min_scale || scale + step[s] > settings.max_scale))
                    held[static_cast<size_t>(s)] = changed = true;
            }
            if (!changed) break;
            Matrix reduced = normal;
            Vector rhs = gradient;
            for (Index s = 0; s < S; ++s) {
                if (!held[static_cast<size_t>(s)]) continue;
                const double scale = scales[segments.links[static_cast<size_t>(s)]];
                const double to_bound = std::clamp(scale + step[s], settings.min_scale, settings.max_scale) - scale;
                rhs -= reduced.col(s) * to_bound;
                reduced.row(s).setZero();
                reduced.col(s).setZero();
                reduced(s, s) = 1.0;
                rhs[s] = to_bound;
            }
            step = reduced.ldlt().solve(rhs);
        }
        for (Index s = 0; s < S; ++s) {
            double& scale = scales[segments.links[static_cast<size_t>(s)]];
            scale = std::clamp(scale + step[s], settings.min_scale, settings.max_scale);
        }
        for (Index o = 0; o < O; ++o)
            placed.col(segments.free_links[static_cast<size_t>(o)]) += step.segment<3>(S + 3 * o);
        for (Index m = 0; m < real; ++m) markers[static_cast<size_t>(m)].offset += step.segment<3>(offsets + 3 * m);
    }
    result.markers.assign(best_markers.begin(), best_markers.begin() + real);
    result.lower_limits = model.lower_limits();
    result.upper_limits = model.upper_limits();
    for (const auto& [heel, toe] : feet) {
        result.feet.push_back(align_foot(model, result.markers, heel, toe));
        const FootFrame& foot = result.feet.back();
        if (!std::isfinite(foot.turned_deg)) continue;
        // Markers turned by phi about the joint: a pose's angle is phi less.
        const int joint = model.joint_of_link(model.link_index(foot.link));
        result.lower_limits[joint] -= foot.turned_deg * M_PI / 180;
        result.upper_limits[joint] -= foot.turned_deg * M_PI / 180;
    }
    result.link_scales = best_scales;
    result.link_origins = origins_of(base, best_scales, best_placed, free_origin);
    for (size_t i = 0, r = 0; i < result.hinge_markers.size(); ++i) {
        HingeMarkerFit& fit = result.hinge_markers[i];
        if (!fit.reason.empty()) continue;
        const HingeRule& rule = rules[r++];
        fit.fitted_mm = 1e3 * std::copysign(1.0, rule.target) *
                        rule.axis.dot(best_markers[static_cast<size_t>(rule.marker)].offset -
                                      hinge_centre(rule, result.link_origins));
    }
    result.frame_error_before_mm = 1e3 * before.frames;
    result.frame_error_after_mm = 1e3 * best.frames;
    const Vector before_mm = per_marker_median_mm(before), after_mm = per_marker_median_mm(best);
    result.marker_error_before_mm = before_mm.head(real);
    result.marker_error_after_mm = after_mm.head(real);
    result.landmark_error_after_mm = after_mm.tail(L);
    return result;
}

BodyModel calibrated_model(const BodyModel& model, const CalibrationResult& result) {
    BodyModel out = model.with_origins(result.link_origins);
    out.set_markers(result.markers);
    if (result.lower_limits.size() > 0) out.set_limits(result.lower_limits, result.upper_limits);
    return out;
}

}  // namespace primctl::kinematics
