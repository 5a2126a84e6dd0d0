#include "config.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <type_traits>

#include "primctl/common/error.hpp"
#include "primctl/common/settings_table.hpp"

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

namespace {
// The whole of `text` as a double. strtod gives a value too small for full precision (5e-324, which the
// controller writes for such a setting) as it is, with ERANGE as for a value beyond a double's range (1e999,
// HUGE_VAL): only the latter is refused (std::stod threw on both).
bool parsed(const std::string& text, double& value) {
    if (text.empty()) return false;
    char* end = nullptr;
    errno = 0;
    value = std::strtod(text.c_str(), &end);
    return end == text.c_str() + text.size() && !(errno == ERANGE && std::isinf(value));
}
}  // namespace

double ConfigFile::number(const std::string& key) const {
    const std::string value = text(key);
    double v = 0;
    primctl::require(parsed(value, v), path_, ": ", key, " = '", value, "' is not a number");
    return v;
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

namespace {

// One field of a settings table by its type; lists may be absent (empty), everything else must be there.
void read_value(const ConfigFile& c, const std::string& key, int& value) { value = int_setting(c, key); }
void read_value(const ConfigFile& c, const std::string& key, double& value) { value = c.number(key); }
template <typename T>
void read_value(const ConfigFile& c, const std::string& key, std::vector<T>& values) {
    values.clear();
    for (const auto& item : split(c.text(key, ""))) {
        size_t used = 0;
        T v{};
        if constexpr (std::is_integral_v<T>) {
            try {
                v = std::stoi(item, &used);
            } catch (const std::logic_error&) {
                used = 0;  // not a number, or beyond the type's range
            }
        } else {
            used = parsed(item, v) ? item.size() : 0;
        }
        primctl::require(used == item.size(), c.path(), ": ", key, " = '", c.text(key), "': '", item, "' is not ",
                         std::is_integral_v<T> ? "an integer" : "a number");
        values.push_back(v);
    }
}
template <typename E>
std::enable_if_t<std::is_enum_v<E>> read_value(const ConfigFile& c, const std::string& key, E& value) {
    const std::string name = c.text(key);
    const auto found = primctl::enum_value<E>(name);
    primctl::require(found.has_value(), key, " must be one of ", primctl::enum_names_text<E>(), ", got '", name, "'");
    value = *found;
}

// Every field of S from "<table>.<name>", nested tables under their own name.
template <typename S>
void read_table(const ConfigFile& c, S& settings) {
    primctl::for_each_field<S>([&](const auto& f) {
        auto& value = settings.*(f.member);
        if constexpr (primctl::has_settings_table<std::decay_t<decltype(value)>>)
            read_table(c, value);
        else
            read_value(c, std::string(primctl::table_of<S>().name) + "." + f.name, value);
    });
}

}  // namespace

primctl::engine::LearnerSettings learner_settings(const ConfigFile& c) {
    primctl::engine::LearnerSettings s;
    read_table(c, s);
    return s;
}

primctl::kinematics::IkSettings ik_settings(const ConfigFile& c) {
    primctl::kinematics::IkSettings s;
    read_table(c, s);
    return primctl::validate(s);
}

primctl::kinematics::RetargetSettings retarget_settings(const ConfigFile& c) {
    primctl::kinematics::RetargetSettings s;
    read_table(c, s);
    return primctl::validate(s);
}

std::string running_settings_text(const ConfigFile& config) {
    const primctl::engine::Learner learner(learner_settings(config));
    // What the learner's parts run with, not only what it was given.
    primctl::engine::LearnerSettings running = learner.settings();
    running.segmentation = learner.segmenter().settings();
    running.tree = learner.tree().settings();
    std::string text = primctl::settings_text(running);
    if (config.text("input", "") == "markers") text += primctl::settings_text(ik_settings(config));
    if (config.has("robot.name")) text += primctl::settings_text(retarget_settings(config));
    return text;
}

}  // namespace primd
