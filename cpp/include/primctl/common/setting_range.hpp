#pragma once
// The allowed range of a numeric setting, defined once in its settings struct's field table (settings_table.hpp)
// and used both to validate it and by the Python configuration (the bindings expose them: setting_ranges()).
// Ranges are generous but sane: what a human-motion stream at up to 1 kHz could need, not what the type could
// hold; beyond them a setting is a typo or an attack on memory (window_length = 1e9 allocates gigabytes).
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "primctl/common/error.hpp"

namespace primctl {

struct SettingRange {
    std::string name;
    double min = 0, max = 0;
    bool min_open = false, max_open = false;  // (min, ...: min itself is not allowed

    bool contains(double v) const {
        // NaN compares false both ways: never inside.
        return (min_open ? v > min : v >= min) && (max_open ? v < max : v <= max);
    }
    std::string text() const;  // "[2, 100000]", "(0, 1)"
};

namespace detail {
// Integral values without an exponent (100000, not 1e+05), others as the stream writes them.
inline void write_number(std::ostringstream& out, double v) {
    if (std::isfinite(v) && v == std::floor(v) && std::fabs(v) < 1e15) out << static_cast<long long>(v);
    else out << v;
}
}  // namespace detail

inline std::string SettingRange::text() const {
    std::ostringstream out;
    out << (min_open ? "(" : "[");
    detail::write_number(out, min);
    out << ", ";
    detail::write_number(out, max);
    out << (max_open ? ")" : "]");
    return out.str();
}

inline const SettingRange& range_named(const std::vector<SettingRange>& ranges, const std::string& name) {
    for (const auto& r : ranges)
        if (r.name == name) return r;
    throw Error("no range is defined for the setting '" + name + "'");
}

}  // namespace primctl
