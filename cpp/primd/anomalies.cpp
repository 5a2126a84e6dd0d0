#include "anomalies.hpp"

namespace primd {

std::string printable(const std::string& text) {
    static const char digits[] = "0123456789abcdef";
    std::string out;
    out.reserve(text.size());
    for (const char c : text) {
        const auto byte = static_cast<unsigned char>(c);
        if (byte >= 0x20 && byte < 0x7f && byte != '\\') {
            out += c;
        } else {
            out += "\\x";
            out += digits[byte >> 4];
            out += digits[byte & 15];
        }
    }
    return out;
}

bool Anomalies::report(const std::string& kind, const std::string& raw) {
    const std::string what = printable(raw);
    const std::int64_t n = ++counts_[kind];
    if (n <= first_) {
        const std::string more =
            n == first_ ? " (further ones: one line per " + std::to_string(every_) + " with the count)" : "";
        std::fprintf(out_, "primd: %s: %s%s\n", kind.c_str(), what.c_str(), more.c_str());
    } else if (every_ > 0 && n % every_ == 0) {
        std::fprintf(out_, "primd: %s: %lld so far, the last: %s\n", kind.c_str(), static_cast<long long>(n),
                     what.c_str());
    } else {
        return false;
    }
    std::fflush(out_);
    return true;
}

std::int64_t Anomalies::count(const std::string& kind) const {
    const auto it = counts_.find(kind);
    return it == counts_.end() ? 0 : it->second;
}

std::string Anomalies::summary() const {
    std::string out;
    for (const auto& [kind, n] : counts_) out += (out.empty() ? "" : ", ") + kind + " " + std::to_string(n);
    return out.empty() ? "none" : out;
}

}  // namespace primd
