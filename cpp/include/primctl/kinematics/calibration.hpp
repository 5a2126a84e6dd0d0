#pragma once
// Subject calibration: fits a body model and its marker set to one person from a trial (a static pose, or the
// first seconds of a movement): the marker offsets in their links and the segment lengths (a scale per link,
// BodyModel::scaled). A generic marker set puts real markers centimetres from where they are on a body, and a
// generic skeleton has another person's bone lengths: without this the IK fits a real capture to 5-7 cm and its
// joint angles are off by 10-25 degrees.
//
// Method (block coordinate descent, each block lowering the same robust cost):
//   (a) IK of the trial with the current model: every frame in order the first round (tracking), the sampled
//       frames warm-started from their last pose afterwards;
//   (b) with those poses held, the marker positions are linear in the offsets o_m and the scales s_l:
//         p_m,t = b_t + sum_(c on m's chain) R_parent(c),t s_parent(c) t_c + R_link(m),t o_m
//       (t_c: the joint origin of link c in its parent's frame), so one weighted linear least-squares solve gives
//       all of them, with Cauchy weights w = 1 / (1 + (r / robust_scale)^2) on each marker of each frame (a
//       marker that slid or was mislabelled counts little) and priors toward the given offsets and unit scales
//       (a marker seldom seen, a segment no marker measures, stays put);
// until the median marker error of the sampled frames falls by less than min_improvement.
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "primctl/common/settings_table.hpp"
#include "primctl/common/types.hpp"
#include "primctl/kinematics/body_model.hpp"
#include "primctl/kinematics/marker_ik.hpp"

namespace primctl::kinematics {

struct CalibrationSettings {  // each field's meaning and range: its table below
    int rounds = 12;
    double min_improvement = 0.005;
    int fit_frames = 300;
    double robust_scale_mm = 10.0;
    // The priors count like this many frames of observations of the marker (offsets) or of the segment's
    // length (scales): enough to hold what the trial does not see, little against a trial that does.
    double offset_prior_frames = 2.0;
    double length_prior_frames = 2.0;
    double min_scale = 0.7;
    double max_scale = 1.4;
    // A static trial is a standing pose: the joints calibrate() is told stand (legs, spine, neck; `calibrate
    // --static`) are held toward the model's zero pose, a joint 1 degree from it costing like one marker this
    // many mm off. Without it, in one pose a thigh's twist and its wand's place are one unknown, and the generic
    // knee and ankle markers turn the thigh and the shank (Plug-in Gait's static trial did, by 30-40 degrees).
    double standing_prior_mm_per_deg = 1.0;
    // A marker on a hinge's axis (HingeMarker: the elbow marker on the lateral epicondyle) is held at the distance
    // the anatomy gives from the joint's centre along the axis, as firmly as this many frames of observations of
    // that one component: a hinge's motion shows where its axis is, not where along it the joint sits, which the
    // fit otherwise settles by a hair (the left elbow of the CMU take 52 mm lateral of Plug-in Gait's centre).
    double hinge_marker_prior_frames = 1000.0;
};

PRIMCTL_SETTINGS_TABLE(CalibrationSettings, "calibration",
    PRIMCTL_SETTING(rounds, {1, 1000}, "IK / fit alternations, at most"),
    PRIMCTL_SETTING(min_improvement, {0, 1},
                    "stop when a round lowers the median marker error by less than this fraction"),
    PRIMCTL_SETTING(fit_frames, {1, 100000}, "frames the fit uses, evenly spaced over those the IK solves"),
    PRIMCTL_SETTING(robust_scale_mm, {0, 1e6, true}, "c of the Cauchy weights 1 / (1 + (error / c)^2), mm"),
    PRIMCTL_SETTING(offset_prior_frames, {0, 1e9, true}, "weight of the given marker offsets, in frames"),
    PRIMCTL_SETTING(length_prior_frames, {0, 1e9, true}, "weight of the given segment lengths, in frames"),
    PRIMCTL_SETTING(min_scale, {0.01, 100}, "segment scales are kept in [min_scale, max_scale]"),
    PRIMCTL_SETTING(max_scale, {0.01, 100}, "(1: the model's own length)"),
    PRIMCTL_SETTING(standing_prior_mm_per_deg, {0, 1e6},
                    "static trial: the standing joints held toward the zero pose, mm of marker error per degree"),
    PRIMCTL_SETTING(hinge_marker_prior_frames, {0, 1e9},
                    "a hinge's marker held at the anatomical distance from the joint along its axis, in frames; "
                    "0: off"))
PRIMCTL_SETTINGS_RULES(CalibrationSettings, PRIMCTL_AT_LEAST(max_scale, min_scale))

// A foot's pitch as Plug-in Gait's static trial sets it (its plantarflexion offset, the heel marker placed at the toe
// marker's height): at the zero pose the line from the heel marker to the toe marker is square to the shank's long
// axis (from its origin to the ankle), the sole at a right angle to the shank. A foot's markers turned together
// about the foot's own joint (its innermost: the CMU skeleton's rx, the ankle's flexion) is a direction no trial sees,
// that joint's angle takes the turn exactly, so without a rule the generic layout and the model's own foot bone set
// the ankle's zero (subject 86's right foot bone points 9 degrees flatter than its left: its right ankle angles
// were 11 degrees off CMU's fit, its left 2). align_foot turns every marker on the heel marker's link about that
// joint's axis by the smallest angle that puts the line there. The foot's turn about the other ankle joints is left
// as fitted: a turn of the layout about an outer joint's axis is not what the joints can take once the inner one
// flexes, so the fit sees it. calibrate() moves that joint's limits with the turn.
struct FootFrame {
    std::string link;                                         // the foot's link
    double turned_deg = std::numeric_limits<double>::quiet_NaN();  // its markers' turn about its joint; NaN: none
    std::string reason;                                       // why not, when not
};

// A marker that sits on a hinge's axis at a distance from the joint's centre an anatomical rule gives: the elbow
// marker (ELB) on the lateral epicondyle, half the elbow's width plus the marker's radius lateral of the elbow's
// centre (Plug-in Gait's rule, elbow_marker_distance in joint_centres.hpp). A hinge's motion gives its axis as a
// line, not where along it the joint's centre lies: the joint moved along its axis and the limb turned a little
// about the proximal joint to follow fits the markers within a hair, so calibrate() holds the marker's component
// along the axis, measured from the joint's centre, at `distance` (settings.hinge_marker_prior_frames), on the side
// of the axis the given marker set puts it (lateral in the shipped sets).
struct HingeMarker {
    std::string marker;   // on the hinge's link or on its parent
    std::string link;     // the link whose own joint is the hinge (a revolute joint; the CMU skeleton's radius)
    double distance = 0;  // metres from the joint's centre along the axis
};

// What calibrate() did with a HingeMarker: the marker's distance from the joint's centre along the axis in the
// given set and in the calibrated one (mm, on the side the given set puts it), or why the rule was not applied.
struct HingeMarkerFit {
    std::string marker;
    double given_mm = std::numeric_limits<double>::quiet_NaN();
    double fitted_mm = std::numeric_limits<double>::quiet_NaN();
    std::string reason;  // empty when applied
};

struct CalibrationResult {
    std::vector<Marker> markers;  // the marker set with the fitted offsets (names, links and weights kept)
    Vector link_scales;           // per link of the model (BodyModel::scaled); 1 for links no marker measures
    // Every link's joint origin in its parent's frame in the calibrated model (BodyModel::with_origins): the
    // scaled ones, and the joints a landmark placed (a hip centre in the pelvis).
    Eigen::Matrix3Xd link_origins;
    // Per-frame RMS marker error (mm) of the sampled frames, and each marker's median error over them (mm, NaN
    // for a marker never seen), with the given model and with the calibrated one.
    Vector frame_error_before_mm, frame_error_after_mm;
    Vector marker_error_before_mm, marker_error_after_mm;
    std::vector<double> round_median_mm;  // median of the per-frame errors after each round's IK (0: before)
    std::vector<Index> fitted_frames;     // the sampled frames (indices into the trial), of ik min_markers markers
    Vector landmark_error_after_mm;       // each landmark's median distance from the calibrated model's point
    std::vector<FootFrame> feet;         // per foot given to calibrate(): how its pitch was set
    std::vector<HingeMarkerFit> hinge_markers;  // per HingeMarker given to calibrate(), in that order
    // The calibrated model's joint limits: the model's, those of a foot's joint moved with its markers' turn (the
    // angle of a pose moves by the turn; the body reaches what it reached).
    Vector lower_limits, upper_limits;
};


// Not turned (FootFrame::reason says why): heel and toe on different links, markers on links below the foot (its
// toes: their frames would not turn with it), a foot link without a joint of its own or without a shank above it,
// or a heel-to-toe line no turn about the joint puts square to the shank or that is more than 45 degrees from it
// (not a foot's). Throws primctl::Error when the set has no marker of either name or the model not its link.
FootFrame align_foot(const BodyModel& model, std::vector<Marker>& markers, const std::string& heel,
                     const std::string& toe);

// frames: the trial, n x 3M, row t = frame t's markers in the model's marker order (x, y, z of marker 0, then
// marker 1, ...; metres; NaN where occluded): numpy's (n, M, 3). Throws primctl::Error when no frame has
// ik.min_markers markers. standing_joints: one value per joint, 1 for a joint the trial holds at the zero pose
// (settings.standing_prior_mm_per_deg), 0 for the others; empty: none.
// landmarks: points of the body the trial's markers give without a marker on them (the joint centres a static
// trial's anatomical rules place, joint_centres.hpp), each a point fixed in a link (its offset is held: a
// joint centre is the child link's origin) observed in landmark_frames (n x 3 per landmark, like frames; NaN
// where unknown); its weight is how much it counts beside a marker. They join the IK and the fit, and a
// landmark at its link's origin whose joint sits on the pelvis (the root's rigid body) places that joint: a hip
// centre moves the hip in the pelvis (three unknowns, held toward the model's place like a segment's length)
// rather than scaling it. feet: (heel, toe) marker names of each foot whose pitch the fitted markers get by
// align_foot (result.feet, in that order). hinge_markers: markers held at their distance along a hinge's axis
// (HingeMarker; result.hinge_markers says, per marker, how, or why not: a marker or link the model lacks, a marker
// on neither the hinge's link nor its parent, a link without a revolute joint, a marker the given set puts within
// 1 mm of the joint's centre along the axis, which gives no side). Throws primctl::Error for a distance that is
// not finite or negative.
CalibrationResult calibrate(const BodyModel& model, const Eigen::Ref<const RowMatrix>& frames,
                            const CalibrationSettings& settings = {}, const IkSettings& ik = {},
                            const Vector& standing_joints = Vector(), const std::vector<Marker>& landmarks = {},
                            const RowMatrix& landmark_frames = RowMatrix(),
                            const std::vector<std::pair<std::string, std::string>>& feet = {},
                            const std::vector<HingeMarker>& hinge_markers = {});

// The calibrated subject: the model with the fitted joint origins (scaled, placed), joint limits and marker set.
BodyModel calibrated_model(const BodyModel& model, const CalibrationResult& result);

}  // namespace primctl::kinematics
