#pragma once
// Online inverse kinematics from 3-D marker positions: Levenberg-Marquardt on the stacked, weighted marker
// residuals. The floating base turns by a rotation vector applied to its current rotation at every step, so no
// pose (lying, bending, upside down) meets a gimbal lock; joints are kept inside their limits. Occluded markers
// (NaN) are left out of the system. One solve() per frame; nothing is allocated per frame.
//
// Where the time goes (docs/performance.md): a marker moves with the base and the joints of its own chain only
// (about 10 of the 54 unknowns), so each marker's Jacobian is a dense 3 x (6 + chain) block, all blocks come from
// one pass over the link frames forward kinematics already computed (axis x lever arm per joint), and the normal
// equations J^T J are summed block by block instead of multiplying the mostly-zero 3M x (6 + n) matrix.
// Warm start: a frame that follows the last solved one starts with the base where a constant velocity from the
// last two solutions puts it, the joints as they were, when that fits the new markers better than the last
// solution does.
#include <array>
#include <cmath>
#include <utility>
#include <vector>

#include "primctl/common/settings_table.hpp"
#include "primctl/kinematics/body_model.hpp"
#include "primctl/kinematics/ik_tree_system.hpp"

namespace primctl::kinematics {

// A prior's setting in mm of marker error per degree, as a weight of squared radians in the IK's squared
// metres: (mm per degree)^2 in m^2 per rad^2.
inline double prior_weight(double mm_per_deg) {
    const double per_rad = 1e-3 * mm_per_deg * 180.0 / M_PI;
    return per_rad * per_rad;
}

struct IkSettings {  // each field's meaning and range: its table below
    int max_iterations = 30;
    double tolerance = 1e-2;
    double absolute_tolerance = 1e-4;
    double initial_damping = 1e-3;
    double regularisation = 1e-4;
    int min_markers = 4;
    // A frame counts as converged only when every marker it used is this close to the model's: a marker 5 cm
    // off is a bad fit (a wrong label, a marker that fell off, a body model that does not fit the subject),
    // whatever the optimiser says; a calibrated subject fits a clean capture within about 2-3 cm at worst.
    double max_marker_error_mm = 50.0;
    // The model's coupled joints (BodyModel::set_coupled_joints: the same axis of consecutive spine segments) are
    // held to bend alike, a difference of 1 degree costing like one marker this many mm off: markers on a trunk
    // (T10 the only one between pelvis and thorax) do not tell how a bend is shared, and the split wandered (5 mm
    // noise: spine joints 4.1 degrees median, 26 at the 95th percentile; 1.4 / 5.4 with the coupling).
    double coupling_mm_per_deg = 0.3;
};

PRIMCTL_SETTINGS_TABLE(IkSettings, "ik",
    PRIMCTL_SETTING(max_iterations, {1, 10000}, "Levenberg-Marquardt iterations per frame, at most"),
    PRIMCTL_SETTING(tolerance, {0, 1},
                    "stop when an accepted step lowers the cost by less than this fraction"),
    PRIMCTL_SETTING(absolute_tolerance, {0, 1},
                    "or when the RMS marker error (metres) is below this, or falls by less"),
    PRIMCTL_SETTING(initial_damping, {0, 1e6, true}, "Levenberg-Marquardt lambda, relative to the diagonal of J^T J"),
    PRIMCTL_SETTING(regularisation, {0, 1e6},
                    "added to the diagonal: joints no marker pins down (a head turn split between three neck "
                    "joints) stay where they were"),
    PRIMCTL_SETTING(min_markers, {1, 100000}, "fewer visible markers: no solve"),
    PRIMCTL_SETTING(max_marker_error_mm, {0, 1e6, true},
                    "a frame is converged only when every used marker is within this distance (mm) of the model's"),
    PRIMCTL_SETTING(coupling_mm_per_deg, {0, 1e6},
                    "the model's coupled joints (a spine's segments) held to bend alike: mm of marker error per "
                    "degree of difference"))

// kPoorFit: the solve ended, but a used marker is farther than max_marker_error_mm from the model's.
enum class IkStatus { kConverged, kMaxIterations, kTooFewMarkers, kPoorFit };

struct IkResult {
    IkStatus status = IkStatus::kTooFewMarkers;
    int iterations = 0;
    int markers_used = 0;
    double rms = 0.0;        // root mean square distance of the used markers to the model's, metres
    double max_error = 0.0;  // the largest of those distances, metres
    int worst_marker = -1;   // the marker at max_error (index in the marker set), -1 when none was used
};

class MarkerIk {
public:
    // Solves on a copy of `model`: the buffers and the Jacobian's blocks are made for its markers and joints, and a
    // model changed after (another marker set) leaves this IK as it was made.
    MarkerIk(const BodyModel& model, const IkSettings& settings = {});

    // observed: 3 x M marker positions in the model's marker order, a column with a NaN is an occluded marker.
    // state: the previous solution in, the new one out (unchanged when too few markers are visible).
    IkResult solve(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state);
    // One frame of a stream after its first (which initialize() starts): solve(), except that the first frame
    // with enough markers after frames with too few (the body lost: the subject out of the volume, every marker
    // hidden) is also started as at first sight (initialize()), and the better fit of that and of the last pose
    // is kept. Warm-started from the pose of a second and more before, a subject back having turned and walked on
    // was fitted 66 mm off (the CMU take) for every frame after. And a limb that fitted well (every marker of it
    // within half max_marker_error_mm) and no longer fits (one beyond it) is tried from other starts as
    // initialize() tries it, once until it fits well again: tracked through a straight arm, where the humerus' and
    // the forearm's twists are one, an arm can follow the wrong one and settle, as the elbow bends, into a pose
    // with the elbow held at its limit (subject 13_29's virtual markers: the left arm 10-70 mm off for the last
    // 16 s of the take). A body that never fits well (uncalibrated) pays nothing more than its start.
    IkResult track(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state);
    // After solve(): each marker's distance to the model's (metres), NaN for the markers it did not use.
    const Vector& marker_errors() const { return marker_errors_; }
    // A start for the first frame of a stream, from any state (the model's zero pose): the base placed by a rigid
    // fit (Kabsch) of the model's markers to the observed ones, then the better fit of two solves from there: over
    // every marker at once, and from the trunk outwards (first with the markers of the links that have at most d
    // joints between them and the root, d growing: pelvis, trunk and thighs, ..., hands and feet; then with every
    // marker). Solved at once, a limb far from the start (an elbow bent 100 degrees) can settle half a turn away
    // with its distal joints held at their limits, and a stream keeps that until the motion brings it back; from
    // the trunk alone, a stage that sees a limb's elbow marker but not its forearm can take the barely pinned arm
    // to its limits. Last, each limb (a chain of links between the model's branchings, found from its tree: the
    // arms, legs and neck of a human body; distal chains before the chains they hang from) with a marker of its
    // links or of the links below them farther than max_marker_error_mm from the model's is tried from other
    // starts: each of its joints turned by a quarter and a half turn either way (within its limits), the limb at
    // rest and the limb's joints negated, each solved once; of the tries that bring all those markers within the
    // distance, the one of the lowest RMS marker error is kept (none: the limb as it was). A limb settled in
    // another branch (a forearm twisted half a turn, a humerus turned the other way) fits the markers next to its
    // joints and leaves the distal ones far off; on a body that does not fit (uncalibrated) a try that lowers the
    // RMS a little without fitting the limb is a worse pose as often (a standing subject's hips bent 55 degrees).
    // Only frames that would be poor fits pay for the tries. Returns false (state unchanged) when fewer than 3
    // markers are visible.
    bool initialize(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state);
    // The base placed by Kabsch on the visible markers, joints as they are (initialize's first step); false, state
    // unchanged, when fewer than 3 are visible. From the zero pose, how the whole body lies in the lab: which lab
    // axis is up (the solves after it may turn a pelvis that two markers pin about the line between them).
    bool rigid_fit(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state);

    // A prior on the pose: adds sum_j weights[j] q_j^2 (m^2 per rad^2, one per joint; all 0: none, the default)
    // to the cost, pulling joint j toward 0, the model's zero pose. For a trial known to be held in that pose
    // (calibration's static trial), where the markers alone cannot tell a twisted thigh from a misplaced wand.
    void set_pose_prior(const Vector& weights);
    // A prior on how the pose bends: adds weight (q_a - q_b)^2 (m^2 per rad^2) for each pair of joints (a, b),
    // one below the other on a chain. The constructor sets the model's coupled joints with the settings'
    // coupling_mm_per_deg; this replaces them.
    void set_joint_coupling(const std::vector<std::pair<int, int>>& pairs, double weight);

    // Marker Jacobian at `state` (3M x (6 + joints); columns: base translation, base rotation vector in the base
    // frame, joints), for tests against finite differences.
    const Matrix& jacobian(const Configuration& state);

    const BodyModel& model() const { return model_; }
    const IkSettings& settings() const { return settings_; }

private:
    // The markers of one link and the unknowns that move them, in increasing order: the base's six, then the
    // joints of the link's chain (a path in system_'s tree). Each marker's rows of the Jacobian are dense over
    // these columns, zero elsewhere.
    struct LinkBlock {
        std::vector<int> columns;                                    // into 0 .. 6 + n - 1
        std::vector<Index> markers;
        std::vector<Eigen::Matrix<double, 3, Eigen::Dynamic>> rows;  // per marker: 3 x columns.size(), weighted
    };

    double evaluate(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, const Configuration& state);
    // The blocks of the visible markers at `state` (fk_ holds its frames).
    void build_jacobian(const Configuration& state);
    // normal_ = J^T J and gradient_ = J^T residual_ from the blocks.
    void build_normal_equations();
    double& normal_diagonal(Index unknown) { return normal_[system_.diagonal(unknown)]; }
    // Whether this solve continues a stream: `state` is the last solution and `observed` a new frame.
    bool follows_last_solve(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, const Configuration& state) const;
    void remember(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, const Configuration& state, bool continued);
    // solve()'s steps. visible_: the markers the solve uses (seen, and of some weight); returns how many.
    int mark_visible(const Eigen::Ref<const Eigen::Matrix3Xd>& observed);
    // The start of a solve that continues a stream with two solutions before it: `state`, or where a constant
    // velocity of the base puts it when that fits `observed` better. Returns the start's cost (evaluated last).
    double warm_start(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state);
    // Levenberg-Marquardt iterations from `state` at `cost` (evaluated last): the result's status and iterations;
    // fk_ and residual_ end as the kept state's.
    void minimize(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state, double cost,
                  IkResult& result);
    // initialize()'s last step: the limbs with a marker farther than max_marker_error_mm (after `result`, the
    // last solve of `state`) tried from the other starts, the best try that fits the limb kept in `state`;
    // `result` its solve.
    // `only`: the limbs tried (by index in limbs_), every one that does not fit when empty.
    void retry_limbs(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state, IkResult& result,
                     const std::vector<char>& only = {});
    // The largest distance (metres) of a used marker of `limb` from the model's after the last solve (0: none
    // used); the limb fits when it is within max_marker_error_mm (limb_fits).
    double limb_error(size_t limb) const;
    bool limb_fits(size_t limb) const { return limb_error(limb) <= 1e-3 * settings_.max_marker_error_mm; }
    // A start's ball joints in the branch of their Euler angles nearer the zero pose (the same pose): see
    // ball_joints_.
    void take_nearer_branches(Configuration& state);
    // The pose prior's and the joint coupling's terms at `state`, added to normal_ and gradient_.
    void add_priors(const Configuration& state);
    // One iteration: damped steps, lambda raised until one lowers `cost` (then lowered for the next iteration).
    // True when the solve has converged: the step gained little, or no step lowers the cost.
    bool descend(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, Configuration& state, double& cost,
                 double& lambda, int markers_used);
    // step_ from normal_ and gradient_ damped by lambda, with the joints it would push past a limit held there
    // (hold_at_limits); the damping is taken off normal_ again.
    void damped_step(const Configuration& state, double lambda);
    void hold_at_limits(const Configuration& state);
    // candidate_: `state` moved by step_, its joints kept within their limits.
    void step_candidate(const Configuration& state);
    // Whether a step that lowered the cost from `before` to `after` ends the solve (tolerance, absolute_tolerance).
    bool gains_little(double before, double after, int markers_used) const;
    // The result's errors and marker_errors_, from fk_ (the kept state's markers); a poor fit said in its status.
    void measure_fit(const Eigen::Ref<const Eigen::Matrix3Xd>& observed, IkResult& result);

    const BodyModel model_;
    IkSettings settings_;
    ForwardKinematics fk_;  // of model_
    std::vector<Eigen::Vector3d> joint_axes_;  // per link: its joint's axis in the parent link's frame
    std::vector<char> prismatic_;              // per link
    std::vector<int> joint_links_;             // per joint: the link it moves
    Eigen::Matrix3Xd world_axes_;              // per joint, at the state of the last build_jacobian()
    std::vector<LinkBlock> blocks_;            // per link that carries markers
    // The unknowns' tree (the base's six in a chain, then every joint below the nearest joint above its link)
    // and the factorization of the normal equations in it.
    TreeSystem system_;
    std::vector<char> visible_;
    Matrix jacobian_;                      // 3M x (6 + n), for jacobian() only
    Vector residual_;                      // 3M, weighted
    Vector weights_;                       // M, square roots of the marker weights
    Vector marker_errors_;                 // M, after solve()
    Vector normal_;                        // J^T J, in system_'s tree rows
    Vector gradient_, step_;
    Vector free_step_;                     // the step before any joint is held at a limit
    std::vector<char> held_;
    std::vector<int> held_unknowns_;       // the held joints' unknowns, in the order held
    Configuration candidate_;
    Vector pose_prior_;                    // joints, see set_pose_prior
    struct Coupling {
        Index upper, lower;  // the two unknowns, upper an ancestor of lower in system_'s tree
        Index entry;         // their entry in normal_ (lower's row)
    };
    std::vector<Coupling> coupling_;       // see set_joint_coupling
    double coupling_weight_ = 0.0;
    bool has_pose_prior_ = false;
    // The warm start's history: the last two solutions of consecutive frames, and the last frame solved.
    Configuration last_solution_, previous_solution_;
    Eigen::Matrix3Xd last_observed_;
    std::vector<int> marker_depth_;  // per marker: the joints between its link and the root
    // A limb for initialize()'s tries: a chain of links below a branching of the tree (a link with two or more
    // children that carry markers, or the root) down to the next branching or the end, with the revolute joints
    // of its links and the markers on its links and every link below them.
    struct Limb {
        std::vector<int> joints;
        std::vector<Index> markers;
    };
    std::vector<Limb> limbs_;  // each limb after the limbs below it
    // Three continuous joints at one point about orthogonal axes, outermost first (the CMU skeleton's humeri):
    // a ball joint, whose angles (a, b, c) and (a + pi, pi - b, c + pi) are one rotation. Tracking keeps the branch
    // it is in; a start (initialize) takes the one with |b| <= pi / 2, the branch a take tracked from the zero pose
    // is in, so that a stream started mid-take gives the angles the take does.
    std::vector<std::array<int, 3>> ball_joints_;
    bool has_last_ = false, has_previous_ = false;
    bool lost_ = false;           // track(): the last frame had too few markers
    std::vector<char> limb_armed_;  // track(): per limb, fitted well since it was last tried
    std::vector<char> limb_tried_;  // track(): the limbs to try in this frame
    Configuration found_again_;   // track(): the last pose, solved, against the start as at first sight
};

}  // namespace primctl::kinematics
