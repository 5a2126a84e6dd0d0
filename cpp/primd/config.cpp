#include "config.hpp"

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "primctl/common/error.hpp"

namespace primd {

namespace {
std::vector<std::string> split(const std::string& s, char sep = ',') {
    std::vector<std::string> out;
    std::stringstream in(s);
    for (std::string item; std::getline(in, item, sep);)
        if (!item.empty()) out.push_back(item);
    return out;
}

// An int setting: values beyond int's range would otherwise wrap into something that looks valid.
int int_setting(const ConfigFile& c, const std::string& key) {
    const long v = c.integer(key);
    primctl::require(v >= std::numeric_limits<int>::min() && v <= std::numeric_limits<int>::max(), key, " = ", v,
            " is out of range [", std::numeric_limits<int>::min(), ", ", std::numeric_limits<int>::max(), "]");
    return static_cast<int>(v);
}

std::string trim(const std::string& s) {
    const auto a = s.find_first_not_of(" \t\r");
    if (a == std::string::npos) return "";
    const auto b = s.find_last_not_of(" \t\r");
    return s.substr(a, b - a + 1);
}
}  // namespace

ConfigFile ConfigFile::read(const std::string& path) {
    std::ifstream in(path);
    primctl::require(in.good(), path, ": cannot read the engine configuration");
    ConfigFile config;
    config.path_ = path;
    std::string line;
    for (int number = 1; std::getline(in, line); ++number) {
        const std::string stripped = trim(line);
        if (stripped.empty() || stripped[0] == '#') continue;
        const auto eq = stripped.find('=');
        primctl::require(eq != std::string::npos, path, ":", number, ": expected 'key = value', got '", stripped, "'");
        config.values_[trim(stripped.substr(0, eq))].emplace_back(number, trim(stripped.substr(eq + 1)));
    }
    return config;
}

std::string ConfigFile::text(const std::string& key) const {
    const auto it = values_.find(key);
    primctl::require(it != values_.end(), path_, ": the setting '", key, "' is missing");
    return it->second.back().second;
}

std::string ConfigFile::text(const std::string& key, const std::string& fallback) const {
    return has(key) ? text(key) : fallback;
}

double ConfigFile::number(const std::string& key) const {
    const std::string value = text(key);
    try {
        size_t used = 0;
        const double v = std::stod(value, &used);
        primctl::require(used == value.size(), path_, ": ", key, " = '", value, "' is not a number");
        return v;
    } catch (const std::logic_error&) {
        throw primctl::Error(path_ + ": " + key + " = '" + value + "' is not a number");
    }
}

long ConfigFile::integer(const std::string& key) const {
    const double v = number(key);
    // Range first: converting a double beyond long's range (1e300, inf, nan) is undefined behaviour.
    constexpr double kLimit = 9007199254740992.0;  // 2^53: every integer up to it is exact in a double
    primctl::require(std::isfinite(v) && std::fabs(v) <= kLimit, path_, ": ", key, " = ", text(key),
                     " is out of range for an integer setting [-2^53, 2^53]");
    primctl::require(v == std::floor(v), path_, ": ", key, " = ", v, " is not an integer");
    return static_cast<long>(v);
}

std::vector<std::string> ConfigFile::all(const std::string& key) const {
    std::vector<std::string> out;
    const auto it = values_.find(key);
    if (it != values_.end())
        for (const auto& [_, v] : it->second) out.push_back(v);
    return out;
}

primctl::engine::LearnerSettings learner_settings(const ConfigFile& c) {
    primctl::engine::LearnerSettings s;
    auto& g = s.segmentation;
    g.input_width = int_setting(c, "segmentation.input_width");
    for (const auto& v : split(c.text("segmentation.channels", ""))) g.channels.push_back(std::stoi(v));
    for (const auto& v : split(c.text("segmentation.channel_scale", ""))) g.channel_scale.push_back(std::stod(v));
    g.downsample = int_setting(c, "segmentation.downsample");
    g.embedding_dimension = int_setting(c, "segmentation.embedding_dimension");
    g.embedding_delay = int_setting(c, "segmentation.embedding_delay");
    g.window_length = int_setting(c, "segmentation.window_length");
    g.kept_windows = int_setting(c, "segmentation.kept_windows");
    g.kernel_width = c.number("segmentation.kernel_width");
    g.kernel_width_scale = c.number("segmentation.kernel_width_scale");
    g.kernel_width_neighbours = int_setting(c, "segmentation.kernel_width_neighbours");
    g.kernel_width_warmup = int_setting(c, "segmentation.kernel_width_warmup");
    g.switch_cost = c.number("segmentation.switch_cost");
    g.max_decision_lag = int_setting(c, "segmentation.max_decision_lag");
    const std::string policy = c.text("segmentation.invalid_frames");
    primctl::require(policy == "skip" || policy == "hold", "segmentation.invalid_frames must be 'skip' or 'hold', got '",
            policy, "'");
    g.invalid_frames = policy == "hold" ? primctl::segmentation::InvalidFramePolicy::kHold : primctl::segmentation::InvalidFramePolicy::kSkip;
    auto& t = s.tree;
    t.segment_states = int_setting(c, "tree.segment_states");
    t.group_states = int_setting(c, "tree.group_states");
    t.min_frames_per_state = int_setting(c, "tree.min_frames_per_state");
    t.min_segment_frames = int_setting(c, "tree.min_segment_frames");
    t.max_iterations = int_setting(c, "tree.max_iterations");
    t.retrain_iterations = int_setting(c, "tree.retrain_iterations");
    t.variance_floor = c.number("tree.variance_floor");
    t.accept_factor = c.number("tree.accept_factor");
    t.tightness = c.number("tree.tightness");
    t.min_group_size = int_setting(c, "tree.min_group_size");
    t.max_exemplars = int_setting(c, "tree.max_exemplars");
    t.distance_history = int_setting(c, "tree.distance_history");
    t.max_kept_exemplars = int_setting(c, "tree.max_kept_exemplars");
    t.max_nodes = int_setting(c, "tree.max_nodes");
    s.max_segment_frames = int_setting(c, "learner.max_segment_frames");
    return s;
}

}  // namespace primd
