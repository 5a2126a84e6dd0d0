#include "frame_check.hpp"

#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>

namespace primd {

namespace {

// NaN passes (the caller decides what it means), +-inf and |value| > limit do not.
bool usable(double value, double limit) { return std::isnan(value) || std::fabs(value) <= limit; }

template <typename... Parts>
std::string text(const Parts&... parts) {
    std::ostringstream out;
    out.precision(17);
    (out << ... << parts);
    return out.str();
}

// A segment is [start, end) of the source's frame numbers: the largest int64 cannot lie in one.
std::string number_problem(std::int64_t frame) {
    if (frame < std::numeric_limits<std::int64_t>::max()) return "";
    return text("frame = ", frame, " is the largest int64; frame numbers go up to ", frame - 1,
                " (a segment ends one past its last frame)");
}

}  // namespace

std::string value_problem(const primctl_msgs::marker_frame_t& frame, const std::map<std::string, int>* read) {
    if (std::string problem = number_problem(frame.frame); !problem.empty()) return problem;
    const double limit = primctl_msgs::marker_frame_t::MAX_ABS_POSITION;
    for (int32_t i = 0; i < frame.num_markers; ++i) {
        if (!frame.valid[size_t(i)]) continue;
        if (read != nullptr && read->find(frame.names[size_t(i)]) == read->end()) continue;
        for (int c = 0; c < 3; ++c) {
            const double v = frame.positions[size_t(i)][size_t(c)];
            if (!usable(v, limit))
                return text("marker ", i, " ('", frame.names[size_t(i)], "') position[", c, "] = ", v,
                            " is outside [-", limit, ", ", limit, "]");
        }
    }
    return "";
}

std::string value_problem(const primctl_msgs::joint_frame_t& frame) {
    if (std::string problem = number_problem(frame.frame); !problem.empty()) return problem;
    const double limit = primctl_msgs::joint_frame_t::MAX_ABS_POSITION;
    for (int32_t i = 0; i < frame.num_joints; ++i) {
        const double v = frame.positions[size_t(i)];
        if (!usable(v, limit))
            return text("joint ", i, " ('", frame.names[size_t(i)], "') = ", v, " is outside [-", limit, ", ", limit,
                        "]");
    }
    if (frame.base_valid) {
        for (int c = 0; c < 3; ++c)
            if (!std::isfinite(frame.base_position[c]) || std::fabs(frame.base_position[c]) > limit)
                return text("base_position[", c, "] = ", frame.base_position[c], " is outside [-", limit, ", ",
                            limit, "]");
        for (int c = 0; c < 4; ++c)
            if (!std::isfinite(frame.base_orientation[c]) || std::fabs(frame.base_orientation[c]) > 1.0 + 1e-6)
                return text("base_orientation[", c, "] = ", frame.base_orientation[c], " is outside [-1, 1]");
    }
    return "";
}

std::string names_problem(const primctl_msgs::joint_frame_t& frame, const std::vector<std::string>& names) {
    if (names.empty()) return "";
    if (frame.names.size() != names.size())
        return text("a frame of ", frame.names.size(), " joints, this engine's stream has ", names.size());
    for (size_t i = 0; i < names.size(); ++i)
        if (frame.names[i] != names[i])
            return text("joint ", i, " is named '", frame.names[i], "', where this engine's stream has '", names[i],
                        "'");
    return "";
}

}  // namespace primd
