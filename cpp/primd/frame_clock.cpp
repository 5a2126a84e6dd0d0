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

namespace {
// frame - last when it fits in int64.
bool step_from(std::int64_t last, std::int64_t frame, std::int64_t* step) {
    return !__builtin_sub_overflow(frame, last, step);
}
}  // namespace

FrameVerdict FrameClock::observe(std::int64_t frame) {
    if (!started_) {
        started_ = true;
        last_ = frame;
        length_ = 1;
        ++counters_.used;
        return FrameVerdict::kFirst;
    }
    if (continues_other(frame)) {
        std::int64_t step = 0;
        step_from(other_last_, frame, &step);
        if (interleaved_) {  // another source's frame: dropped, unless that source is the only one left
            if (step > 0) other_last_ = frame;
            other_run_ = saturating_add(other_run_, 1);
            if (other_run_ < kShortStream) {
                counters_.out_of_order = saturating_add(counters_.out_of_order, 1);
                counters_.interleaved = saturating_add(counters_.interleaved, 1);
                return FrameVerdict::kInterleaved;
            }
        } else if (length_ < kShortStream && ++returns_ >= 2) {  // the streams take turns: two sources
            interleaved_ = true;
            if (step > 0) other_last_ = frame;
            other_run_ = 1;
            counters_.out_of_order = saturating_add(counters_.out_of_order, 1);
            counters_.interleaved = saturating_add(counters_.interleaved, 1);
            return FrameVerdict::kInterleaved;
        }
        // Back to the other stream (a stray number came between), or it is the only one left now. A frame that is
        // also next in the current stream was next before the other stream was kept: it still is (the stream is
        // not cut again for a late packet that made a restart).
        std::int64_t current = 0;
        const bool next_too = step_from(last_, frame, &current) && current >= 1 && current - 1 <= settings_.max_gap;
        switch_to(step > 0 ? frame : other_last_);
        counters_.used = saturating_add(counters_.used, 1);
        if (next_too) return FrameVerdict::kNext;
        counters_.restarts = saturating_add(counters_.restarts, 1);
        return FrameVerdict::kRestart;
    }
    if (follow(frame)) {
        counters_.used = saturating_add(counters_.used, 1);
        length_ = saturating_add(length_, 1);
        other_run_ = 0;
        if (length_ >= kShortStream) returns_ = 0;
        return FrameVerdict::kNext;
    }
    // A difference that overflows int64 (2^63 - 1 after -5) is a jump far beyond any gap: a restart.
    std::int64_t step = 0;
    if (step_from(last_, frame, &step) && step <= 0 && step >= -settings_.reorder_tolerance) {
        counters_.out_of_order = saturating_add(counters_.out_of_order, 1);
        return FrameVerdict::kLate;
    }
    switch_to(frame);  // a new stream: the one before it is the other stream now
    returns_ = 0;
    interleaved_ = false;
    counters_.restarts = saturating_add(counters_.restarts, 1);
    counters_.used = saturating_add(counters_.used, 1);
    return FrameVerdict::kRestart;
}

bool FrameClock::continues_other(std::int64_t frame) const {
    if (!has_other_) return false;
    std::int64_t other = 0, current = 0;
    if (!step_from(other_last_, frame, &other) || other < -settings_.reorder_tolerance || other - 1 > settings_.max_gap)
        return false;  // neither next nor late in the other stream
    if (!step_from(last_, frame, &current)) return true;
    if (current <= 0 && current >= -settings_.reorder_tolerance) return false;  // late in the current stream
    if (current >= 1 && current - 1 <= settings_.max_gap)  // next in both: a stream going on keeps its frames,
        return (length_ < kShortStream || interleaved_) && other >= 1 && other < current;  // else the closer one
    return true;
}

void FrameClock::switch_to(std::int64_t last) {
    other_last_ = last_;
    has_other_ = true;
    last_ = last;
    length_ = 1;
    other_run_ = 0;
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
        case FrameVerdict::kInterleaved: return "interleaved";
    }
    return "?";
}

}  // namespace primd
