#pragma once
// The exception barrier around each of primd's LCM handlers. An exception escaping a handler unwinds into
// LCM's C code (lcm_handle), which then aborts the process (`lcm_ringbuf_dealloc: Assertion failed`): one bad
// message stopped the engine. run() catches everything one message's handling throws, keeps its text for the
// status (last_error), reports it through Anomalies (rate-limited stderr) and lets the engine go on.
//
// Counting: a handler counts each message once, by its first outcome (mark_counted() when it does). A failure
// after that (publishing the events of a frame the learner took) is reported but leaves the message where it
// was counted; run() says whether it still needs counting as a failure.
#include <cstddef>
#include <exception>
#include <string>

#include "anomalies.hpp"

namespace primd {

class Barrier {
public:
    Barrier(Anomalies& anomalies, size_t max_error_text) : anomalies_(anomalies), max_error_text_(max_error_text) {}

    enum class Outcome {
        kDone,             // the handler returned
        kFailed,           // it threw before the message was counted: count it as a failure
        kFailedAfterCount  // it threw after counting the message
    };

    template <typename Handle>
    Outcome run(const char* channel, Handle&& handle) {
        counted_ = false;
        try {
            handle();
            return Outcome::kDone;
        } catch (const std::exception& e) {
            failed(channel, e.what());
        } catch (...) {
            failed(channel, "an exception that is not a std::exception");
        }
        return counted_ ? Outcome::kFailedAfterCount : Outcome::kFailed;
    }

    void mark_counted() { counted_ = true; }
    const std::string& last_error() const { return last_error_; }
    long long failures() const { return failures_; }

private:
    void failed(const char* channel, const char* what) {
        ++failures_;
        last_error_ = printable(std::string(channel) + ": " + what);
        if (last_error_.size() > max_error_text_) last_error_.resize(max_error_text_);
        anomalies_.report("handler error", last_error_);
    }

    Anomalies& anomalies_;
    size_t max_error_text_;
    bool counted_ = false;
    long long failures_ = 0;
    std::string last_error_;
};

}  // namespace primd
