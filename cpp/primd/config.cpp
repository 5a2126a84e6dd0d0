#include "config.hpp"

#include <cmath>
#include <fstream>
#include <stdexcept>

#include "primctl/common/error.hpp"

namespace primd {

namespace {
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

}  // namespace primd
