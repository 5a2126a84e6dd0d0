#include "learning_thread.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>

#include "barrier.hpp"
#include "primctl/common/error.hpp"

using namespace primctl;

namespace primd {

std::int64_t LearningThread::now_us() {
    return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch())
        .count();
}

LearningThread::LearningThread(const LearningSettings& settings, std::int64_t session, const Channels& channels,
                               engine::SegmentPlacer placer, SegmentQueue& queue, Publisher& publisher,
                               ModelExchange& models, std::FILE* log)
    : settings_(settings),
      session_(session),
      channels_(channels),
      placer_(std::move(placer)),
      queue_(queue),
      publisher_(publisher),
      models_(models),
      anomalies_(log) {
    require(sem_init(&work_, 0, 0) == 0, "cannot make the learning thread's semaphore");
    models_.begin(placer_.recognition_models());  // the start state's leaves
    engine::write_snapshot(placer_.tree(), placer_.graph(), placer_.last_primitive(), placer_.next_segment(), delta_);
    update_counters();
    thread_ = std::thread([this] { run(); });
}

LearningThread::~LearningThread() {
    stop();
    sem_destroy(&work_);
}

void LearningThread::post() {
    ++posted_;
    sem_post(&work_);
}

void LearningThread::segment_pushed() {
    ++pushed_;
    post();
}

void LearningThread::request(Request request, std::int64_t argument) {
    if (stopped_) return;
    {
        std::lock_guard<std::mutex> lock(requests_mutex_);
        requests_.push_back({request, argument, pushed_});
    }
    post();
}

void LearningThread::drain() {
    std::unique_lock<std::mutex> lock(counters_mutex_);
    done_changed_.wait(lock, [&] { return counters_.done >= posted_; });
}

void LearningThread::stop() {
    if (stopped_) return;
    request(Request::kStop);
    stopped_ = true;
    if (thread_.joinable()) thread_.join();
}

LearningCounters LearningThread::counters() const {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    return counters_;
}

// -- the learning thread

void LearningThread::run() {
    // Below the receiving thread: on a machine with fewer free cores than primd has busy threads, a group's
    // training must not take the core the next frame needs. Normal scheduling (the receiving thread may run at
    // a real-time priority, which this thread would inherit) at nice 10 (Linux: a thread's nice value is its
    // own). Failing to lower it costs nothing but that.
    sched_param normal{};
    normal.sched_priority = 0;
    pthread_setschedparam(pthread_self(), SCHED_OTHER, &normal);
    setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), 10);
    for (;;) {
        while (sem_wait(&work_) != 0 && errno == EINTR) {
        }
        // One item per post: the oldest request when every segment pushed before it is placed, else the next
        // segment (there is one: a request that must wait has segments ahead of it).
        Pending pending{Request::kStop, 0, 0};
        bool have_request = false;
        {
            std::lock_guard<std::mutex> lock(requests_mutex_);
            if (!requests_.empty() && requests_.front().after_segments <= placed_) {
                pending = requests_.front();
                requests_.pop_front();
                have_request = true;
            }
        }
        if (have_request) {
            if (pending.request == Request::kStop) {
                ++done_;
                update_counters();
                return;
            }
            carry_out(pending);
        } else if (ClosedSegment* segment = queue_.front()) {
            learn(*segment);
            queue_.pop();
            ++placed_;
            models_.placed(placer_.recognition_models());  // the snapshot its placement made
        }
        ++done_;
        update_counters();
    }
}

void LearningThread::learn(ClosedSegment& segment) {
    try {
        if (settings_.before_placement) settings_.before_placement(segment);
        if (segment.after_gap) placer_.break_chain();
        const RowMatrix data = segment.data.topRows(segment.rows);
        output_.events.clear();
        placer_.place(segment.start, segment.end, data, output_);
    } catch (const std::exception& e) {
        // Not learned: the receiving thread has moved on, so the segment cannot stay open as it does offline.
        // The next one does not follow the last primitive.
        placer_.break_chain();
        failed(std::string("placing a segment failed: ") + e.what());
        return;
    }
    try {
        publish_events(segment);
        publish_state(false);
    } catch (const std::exception& e) {
        failed(std::string("publishing a segment failed: ") + e.what());
    }
}

void LearningThread::carry_out(const Pending& pending) {
    try {
        switch (pending.request) {
            case Request::kSnapshot: publish_state(true); break;
            case Request::kResend: resend(pending.argument); break;
            case Request::kFinish: finished_ = true; break;
            case Request::kStop: break;
        }
    } catch (const std::exception& e) {
        failed(std::string("answering a request failed: ") + e.what());
    }
}

void LearningThread::failed(const std::string& what) {
    ++learning_errors_;
    last_error_ = printable(what);
    anomalies_.report("learning error", last_error_);
}

void LearningThread::update_counters() {
    std::lock_guard<std::mutex> lock(counters_mutex_);
    counters_.segments = placer_.next_segment();
    counters_.nodes = static_cast<std::int32_t>(placer_.tree().nodes().size());
    counters_.kept_segments = static_cast<std::int32_t>(placer_.tree().kept_exemplars());
    counters_.transitions = static_cast<std::int32_t>(placer_.graph().edges().size());
    counters_.state_sequence = state_sequence_;
    counters_.learning_errors = learning_errors_;
    if (counters_.last_error != last_error_) counters_.last_error = last_error_;
    counters_.finished = finished_;
    counters_.done = done_;
    done_changed_.notify_all();
}

void LearningThread::publish_events(const ClosedSegment& segment) {
    for (const engine::Event& e : output_.events) {
        if (e.kind == engine::EventKind::kSegment) {
            auto m = stamped<primctl_msgs::segment_event_t>();
            m.segment = e.segment;
            m.start_frame = segment.start_frame;
            m.end_frame = segment.end_frame;
            m.decided_frame = segment.decided_frame;
            m.node = e.node;
            m.distance = e.distance;
            m.recognized = e.recognized;
            m.learned = e.learned;
            publisher_.publish(channels_.segment, m);
        } else if (e.kind == engine::EventKind::kTransition) {
            auto m = stamped<primctl_msgs::transition_event_t>();
            m.from_node = e.from;
            m.to_node = e.to;
            m.count = e.count;
            m.probability = placer_.graph().probability(e.from, e.to);
            publisher_.publish(channels_.transition, m);
        } else if (e.kind == engine::EventKind::kPrediction) {
            auto m = stamped<primctl_msgs::prediction_event_t>();
            m.segment = e.segment;
            m.from_node = e.node;
            const size_t count = std::min(e.next.size(), size_t(primctl_msgs::prediction_event_t::MAX_NEXT));
            m.num_next = static_cast<std::int32_t>(count);
            for (size_t k = 0; k < count; ++k) {
                m.next_nodes.push_back(e.next[k].node);
                m.probabilities.push_back(e.next[k].probability);
            }
            publisher_.publish(channels_.prediction, m);
        } else if (e.kind == engine::EventKind::kPrimitiveFormed || e.kind == engine::EventKind::kRecognized) {
            auto m = stamped<primctl_msgs::primitive_event_t>();
            m.kind = e.kind == engine::EventKind::kPrimitiveFormed ? primctl_msgs::primitive_event_t::FORMED
                                                                   : primctl_msgs::primitive_event_t::RECOGNIZED;
            m.node = e.node;
            m.parent = e.parent;
            m.segment = e.segment;
            m.distance = e.distance;
            m.num_members = static_cast<std::int32_t>(e.members.size());
            m.members.assign(e.members.begin(), e.members.end());
            publisher_.publish(channels_.primitive, m);
        }
    }
}

// The changes since the last state message (everything when full).
void LearningThread::publish_state(bool full) {
    if (full) delta_ = engine::SnapshotDelta{};
    const auto bytes = engine::write_snapshot(placer_.tree(), placer_.graph(), placer_.last_primitive(),
                                              placer_.next_segment(), delta_);
    auto m = stamped<primctl_msgs::state_t>();
    m.sequence = ++state_sequence_;
    m.full = full;
    require(bytes.size() <= size_t(primctl_msgs::state_t::MAX_SIZE), "the state snapshot of ", bytes.size(),
            " bytes is over state_t::MAX_SIZE (", primctl_msgs::state_t::MAX_SIZE, ")");
    m.size = static_cast<std::int32_t>(bytes.size());
    m.data.assign(bytes.begin(), bytes.end());
    publisher_.publish(channels_.state, m);
    // Kept for "resend": a controller that missed a message asks for everything from it on.
    if (full) {
        recent_.clear();
        recent_bytes_ = 0;
    }
    recent_bytes_ += m.data.size();
    recent_.push_back(std::move(m));
    while (recent_.size() > 1 && (recent_.size() > settings_.recent_states || recent_bytes_ > settings_.recent_bytes)) {
        recent_bytes_ -= recent_.front().data.size();
        recent_.pop_front();
    }
}

// Republishes the state messages from `first` on, or a full snapshot when they are no longer kept.
void LearningThread::resend(std::int64_t first) {
    if (recent_.empty() || first < recent_.front().sequence || first > state_sequence_) {
        publish_state(true);
        return;
    }
    for (const auto& m : recent_)
        if (m.sequence >= first) publisher_.publish(channels_.state, m);
}

}  // namespace primd
