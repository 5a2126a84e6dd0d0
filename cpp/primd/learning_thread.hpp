#pragma once
// primd's learning thread: owns the primitive tree and graph (engine::SegmentPlacer), takes closed segments from
// the SegmentQueue in order, places them, and publishes the events and a state delta per segment; it keeps the
// ring of recent state messages and answers `snapshot` and `resend`. The receiving thread (engine_node.hpp)
// never waits for it: it pushes segments and requests and reads a copy of its counters.
//
// Requests (snapshot, resend, finish) are carried out in order with the segments: one made after n segments
// were pushed runs once those n are placed, so a `finish` follows the stream's last segments.
#include <semaphore.h>

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "anomalies.hpp"
#include "model_exchange.hpp"
#include "publisher.hpp"
#include "primctl/engine/learner.hpp"
#include "primctl/engine/snapshot.hpp"
#include "segment_queue.hpp"

namespace primd {

// What the learning thread has done, for the status: copied out under a mutex that it holds only to copy.
struct LearningCounters {
    std::int64_t segments = 0;        // the number the next segment gets
    std::int32_t nodes = 0;
    std::int32_t kept_segments = 0;
    std::int32_t transitions = 0;
    std::int64_t state_sequence = 0;  // the last state message published
    std::int64_t learning_errors = 0; // segments whose placement failed (not learned), failed requests
    std::string last_error;
    bool finished = false;            // the stream's end was placed and published
    std::int64_t done = 0;            // segments and requests handled
};

// The learning thread's own settings (EngineNodeSettings::learning).
struct LearningSettings {
    // The state messages kept for `resend`: at most this many, and at most this many bytes (the newest one is
    // always kept).
    std::size_t recent_states = 128;
    std::size_t recent_bytes = std::size_t(4) << 20;
    // Tests: called on the learning thread before each segment is placed (to make the learner slow).
    std::function<void(const ClosedSegment&)> before_placement;
};

class LearningThread {
public:
    // Starts the thread. The placer is the learned state to start from; the first delta leaves it out (the
    // controller holds it: it wrote the state file). Events and states go out on `channels`, stamped `session`;
    // the recognizer's models, after each placement that changed them, into `models` (which must outlive it).
    LearningThread(const LearningSettings& settings, std::int64_t session, const Channels& channels,
                   primctl::engine::SegmentPlacer placer, SegmentQueue& queue, Publisher& publisher,
                   ModelExchange& models, std::FILE* log = stderr);
    ~LearningThread();  // stops after what was pushed and requested, and joins
    LearningThread(const LearningThread&) = delete;
    LearningThread& operator=(const LearningThread&) = delete;

    // Receiving thread: a segment was pushed into the queue.
    void segment_pushed();
    enum class Request { kSnapshot, kResend, kFinish, kStop };
    // Receiving thread: a request, carried out after the segments pushed so far.
    void request(Request request, std::int64_t argument = 0);
    // Receiving thread: waits until everything pushed and requested so far is done (tests; the end of a run).
    void drain();
    // Stops after what was pushed and requested, and joins (idempotent).
    void stop();

    LearningCounters counters() const;

private:
    struct Pending {
        Request request;
        std::int64_t argument;
        std::int64_t after_segments;  // segments pushed before it was made
    };

    void run();
    void learn(ClosedSegment& segment);
    void carry_out(const Pending& pending);
    // A message of this engine's session, stamped now.
    template <typename Message>
    Message stamped() const {
        Message m{};
        m.utime = now_us();
        m.session = session_;
        return m;
    }
    static std::int64_t now_us();
    void publish_events(const ClosedSegment& segment);
    void publish_state(bool full);
    void resend(std::int64_t first);
    void failed(const std::string& what);
    void update_counters();
    void post();

    LearningSettings settings_;
    std::int64_t session_;
    Channels channels_;
    primctl::engine::SegmentPlacer placer_;
    SegmentQueue& queue_;
    Publisher& publisher_;
    ModelExchange& models_;
    Anomalies anomalies_;  // the learning thread's own (Anomalies is not shared between threads)
    sem_t work_;           // one post per segment or request: sem_post neither blocks nor allocates

    // The receiving thread's side.
    std::int64_t pushed_ = 0;  // segments pushed
    std::int64_t posted_ = 0;  // segments and requests
    bool stopped_ = false;

    // Requests, in order (the receiving thread appends, the learning thread takes).
    std::mutex requests_mutex_;
    std::deque<Pending> requests_;

    // The learning thread's side.
    std::int64_t placed_ = 0;  // segments taken from the queue
    primctl::engine::LearnerOutput output_;
    primctl::engine::SnapshotDelta delta_;
    std::int64_t state_sequence_ = 0;
    std::int64_t learning_errors_ = 0;
    std::string last_error_;
    bool finished_ = false;
    std::int64_t done_ = 0;
    std::deque<primctl_msgs::state_t> recent_;  // the last state messages, oldest first
    std::size_t recent_bytes_ = 0;

    mutable std::mutex counters_mutex_;
    std::condition_variable done_changed_;
    LearningCounters counters_;

    std::thread thread_;
};

}  // namespace primd
