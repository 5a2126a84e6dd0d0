#include "frame_clock.hpp"

#include <limits>

#include "primctl/common/error.hpp"

namespace primd {

std::int64_t saturating_add(std::int64_t a, std::int64_t b) {
    std::int64_t out;
    if (!__builtin_add_overflow(a, b, &out)) return out;
    return b > 0 ? std::numeric_limits<std::int64_t>::max() : std::numeric_limits<std::int64_t>::min();
}

void validate(const FrameClockSettings& s) {
    primctl::require(s.reorder_tolerance >= 0 && s.reorder_tolerance <= 1000000, "frames.reorder_tolerance = ",
                     s.reorder_tolerance, " is out of range [0, 1000000]");
    primctl::require(s.max_gap >= 0 && s.max_gap <= 100000000, "frames.max_gap = ", s.max_gap,
                     " is out of range [0, 100000000]");
}

FrameClock::FrameClock(const FrameClockSettings& settings) : settings_(settings) { validate(settings_); }

FrameVerdict FrameClock::observe(std::int64_t frame) {
    if (!started_) {
        started_ = true;
        last_ = frame;
        ++counters_.used;
        return FrameVerdict::kFirst;
    }
    if (follow(frame)) {
        counters_.used = saturating_add(counters_.used, 1);
        return FrameVerdict::kNext;
    }
    // A difference that overflows int64 (2^63 - 1 after -5) is a jump far beyond any gap: a restart.
    std::int64_t step = 0;
    const bool overflow = __builtin_sub_overflow(frame, last_, &step);
    if (!overflow && step <= 0 && step >= -settings_.reorder_tolerance) {
        counters_.out_of_order = saturating_add(counters_.out_of_order, 1);
        return FrameVerdict::kLate;
    }
    last_ = frame;
    counters_.restarts = saturating_add(counters_.restarts, 1);
    counters_.used = saturating_add(counters_.used, 1);
    return FrameVerdict::kRestart;
}

void FrameClock::pass_over(std::int64_t frame) {
    if (started_) follow(frame);
}

bool FrameClock::follow(std::int64_t frame) {
    std::int64_t step = 0;
    if (__builtin_sub_overflow(frame, last_, &step) || step < 1 || step - 1 > settings_.max_gap) return false;
    counters_.missing = saturating_add(counters_.missing, step - 1);
    last_ = frame;
    return true;
}

const char* to_string(FrameVerdict verdict) {
    switch (verdict) {
        case FrameVerdict::kFirst: return "first";
        case FrameVerdict::kNext: return "next";
        case FrameVerdict::kLate: return "late";
        case FrameVerdict::kRestart: return "restart";
    }
    return "?";
}

}  // namespace primd
