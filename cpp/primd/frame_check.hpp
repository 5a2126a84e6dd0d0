#pragma once
// Values of a well-formed frame the engine must not learn from. A decoded frame can still carry anything: an
// AMC value of 1e308 replayed as joint angles, a bridge sending +inf, a flipped exponent bit. Such values made
// the learner throw deep inside a step (variances no longer finite) and primd abort; they are refused here,
// before IK or the learner sees them, and counted as rejected frames.
//
// What is allowed: NaN in a joint frame (a joint the source could not give: the segmenter's invalid-frame
// policy handles it), anything in the position of a marker flagged not valid (occluded: meaningless by
// definition) or of a marker the body's set does not name (not read: an unlabelled point, another subject's),
// NaN for a marker flagged valid (read as occluded). What is refused: +-inf anywhere the engine reads, and
// magnitudes over the type's MAX_ABS_POSITION (metres, radians).
#include <map>
#include <string>
#include <vector>

#include "primctl_msgs/joint_frame_t.hpp"
#include "primctl_msgs/marker_frame_t.hpp"

namespace primd {

// "" when the frame's number and values are usable, else what is wrong (the first value found, with its index).
// `read`: the names of the markers the engine reads (the body's set); null: every marker is checked.
std::string value_problem(const primctl_msgs::marker_frame_t& frame, const std::map<std::string, int>* read = nullptr);
std::string value_problem(const primctl_msgs::joint_frame_t& frame);
// "" when the frame's joints are `names`, in that order (or `names` is empty: not checked), else the first
// joint named otherwise. A frame of the stream's width with its joints in another order would be learned value
// by value as the stream's layout.
std::string names_problem(const primctl_msgs::joint_frame_t& frame, const std::vector<std::string>& names);

}  // namespace primd
