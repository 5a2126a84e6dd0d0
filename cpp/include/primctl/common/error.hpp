#pragma once
// The one exception type of the core: thrown for invalid setup or input, never on the normal hot path.
#include <sstream>
#include <stdexcept>
#include <string>

namespace primctl {

class Error : public std::invalid_argument {
public:
    explicit Error(const std::string& message) : std::invalid_argument(message) {}
};

namespace detail {
inline void append(std::ostringstream&) {}
template <typename First, typename... Rest>
void append(std::ostringstream& out, const First& first, const Rest&... rest) {
    out << first;
    append(out, rest...);
}
}  // namespace detail

// Builds the message from its parts: require(window >= 2, "window_length must be >= 2, got ", window).
template <typename... Parts>
void require(bool condition, const Parts&... parts) {
    if (condition) return;
    std::ostringstream out;
    detail::append(out, parts...);
    throw Error(out.str());
}

}  // namespace primctl
