// primd: the primctl engine as a process on LCM. Subscribes to marker frames (IK first) or joint frames, runs
// segmentation -> primitive tree -> graph, publishes the IK joints, the learning events and a status about once
// a second. Configured by a file the controller writes (primd CONFIG); stops cleanly on SIGINT, SIGTERM, a
// "shutdown" command or (exit_with_parent) when the process that started it is gone, after placing the last
// segment.
//
// No input stops it: every packet is walked against its type's wire layout before it is decoded
// (wire.hpp), frames with unusable values are refused (frame_check.hpp), frame numbers that restart or jump
// start a new stream (frame_clock.hpp), and whatever still throws while one message is handled is caught
// there, counted and reported (anomalies.hpp): the message is dropped, the engine goes on.
#include <lcm/lcm-cpp.hpp>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <memory>
#include <sstream>
#include <string>

#include <unistd.h>

#include "anomalies.hpp"
#include "barrier.hpp"
#include "config.hpp"
#include "frame_check.hpp"
#include "frame_clock.hpp"
#include "primctl/common/error.hpp"
#include "primctl/engine/marker_learner.hpp"
#include "primctl/engine/snapshot.hpp"
#include "primctl_msgs/command_t.hpp"
#include "primctl_msgs/engine_status_t.hpp"
#include "primctl_msgs/joint_frame_t.hpp"
#include "primctl_msgs/marker_frame_t.hpp"
#include "primctl_msgs/primitive_event_t.hpp"
#include "primctl_msgs/segment_event_t.hpp"
#include "primctl_msgs/state_t.hpp"
#include "primctl_msgs/transition_event_t.hpp"
#include "primd_wire_layouts.hpp"

using namespace primctl;
using Clock = std::chrono::steady_clock;

namespace {

std::atomic<bool> stop_requested{false};
void on_signal(int) { stop_requested = true; }

int64_t now_us() {
    return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// The learned state to start from: a snapshot file the controller wrote from its knowledge base.
struct Start {
    clustering::PrimitiveTree tree;
    graph::PrimitiveGraph graph;
    int last_primitive = -1;
    Index next_segment = 0;
};

Start start_state(const primd::ConfigFile& config, const engine::LearnerSettings& settings) {
    Start start{clustering::PrimitiveTree(settings.tree), graph::PrimitiveGraph(), -1, 0};
    const std::string path = config.text("state_file", "");
    if (path.empty()) return start;
    std::ifstream in(path, std::ios::binary);
    require(in.good(), path, ": cannot read the state file");
    const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::map<Index, clustering::ExemplarPtr> exemplars;
    engine::State s = engine::read_snapshot(bytes.data(), bytes.size(), exemplars);
    if (s.nodes.empty()) return start;
    std::vector<int> graph_nodes;
    for (const auto& n : s.nodes)
        if (n.id != 0) graph_nodes.push_back(n.id);
    start.tree = clustering::PrimitiveTree::restore(settings.tree, s.dimension, std::move(s.nodes));
    start.graph = graph::PrimitiveGraph::restore(graph_nodes, s.edges);
    start.last_primitive = s.last_primitive;
    start.next_segment = s.next_segment;
    return start;
}

// The frame numbering rule's settings: optional keys (FrameClock checks their ranges).
primd::FrameClockSettings frame_clock_settings(const primd::ConfigFile& c) {
    primd::FrameClockSettings s;
    if (c.has("frames.reorder_tolerance")) s.reorder_tolerance = c.integer("frames.reorder_tolerance");
    if (c.has("frames.max_gap")) s.max_gap = c.integer("frames.max_gap");
    return s;
}

class Engine {
public:
    Engine(const primd::ConfigFile& config, lcm::LCM& lcm)
        : lcm_(lcm),
          clock_(frame_clock_settings(config)) {
        const std::string prefix = config.text("channel_prefix", "PRIMCTL_");
        channel_events_segment_ = prefix + "SEGMENT";
        channel_events_primitive_ = prefix + "PRIMITIVE";
        channel_events_transition_ = prefix + "TRANSITION";
        channel_status_ = prefix + "STATUS";
        channel_joints_out_ = prefix + "JOINTS";
        channel_state_ = prefix + "STATE";
        // Messages carry the session they belong to: this engine obeys only its controller's commands, stamps
        // everything it publishes, and learns from its own session's frames (and, listening to a lab's stream,
        // from sources outside any session: session 0). Others on the same bus are counted and ignored.
        session_ = std::stoll(config.text("session", "0"));
        const std::string input_sessions = config.text("input_sessions", "any");
        require(input_sessions == "any" || input_sessions == "own", "input_sessions must be 'own' or 'any', got '",
                input_sessions, "'");
        accept_outside_frames_ = input_sessions == "any";
        const std::string input = config.text("input");
        const engine::LearnerSettings settings = primd::learner_settings(config);
        Start start = start_state(config, settings);
        if (input == "markers") {
            model_ = std::make_unique<kinematics::BodyModel>(kinematics::BodyModel::from_urdf_file(config.text("model")));
            std::vector<kinematics::Marker> markers;
            for (const auto& line : config.all("marker")) {
                std::istringstream in(line);
                kinematics::Marker m;
                in >> m.name >> m.link >> m.offset.x() >> m.offset.y() >> m.offset.z() >> m.weight;
                require(!in.fail(), "marker line '", line, "' is not 'name link x y z weight'");
                markers.push_back(m);
            }
            model_->set_markers(markers);
            for (size_t k = 0; k < markers.size(); ++k) marker_index_[markers[k].name] = static_cast<int>(k);
            markers_ = std::make_unique<engine::MarkerLearner>(*model_, kinematics::IkSettings{}, settings,
                                                               std::move(start.tree), std::move(start.graph),
                                                               start.last_primitive, start.next_segment);
            observed_ = Eigen::Matrix3Xd::Constant(3, static_cast<Index>(markers.size()), std::nan(""));
            lcm_.subscribe(prefix + "MARKERS", &Engine::on_markers, this);
        } else {
            require(input == "joints", "input must be 'markers' or 'joints', got '", input, "'");
            learner_ = std::make_unique<engine::Learner>(settings, std::move(start.tree), std::move(start.graph),
                                                         start.last_primitive, start.next_segment);
            lcm_.subscribe(prefix + "JOINTS_IN", &Engine::on_joints, this);
        }
        lcm_.subscribe(prefix + "COMMAND", &Engine::on_command, this);
        // The controller holds the state it started this engine from (it wrote the file): the deltas leave it out,
        // so the first one after a restart is as small as any (sending the whole start state is large enough to be
        // lost on a busy machine, and then asked for again and again).
        const engine::Learner& l = learner();
        engine::write_snapshot(l.tree(), l.graph(), l.last_primitive(), l.next_segment(), delta_);
    }

    const engine::Learner& learner() const { return markers_ ? markers_->learner() : *learner_; }

    // Ends the stream once: places the last segments and publishes them.
    void finish() {
        if (finished_) return;
        finished_ = true;
        engine::LearnerOutput out;
        if (markers_) markers_->finish(out);
        else learner_->finish(out);
        publish(out);
    }

    // The changes since the last state message (everything when full).
    void publish_state(bool full) {
        if (full) delta_ = engine::SnapshotDelta{};
        const engine::Learner& l = learner();
        const auto bytes = engine::write_snapshot(l.tree(), l.graph(), l.last_primitive(), l.next_segment(), delta_);
        primctl_msgs::state_t m;
        m.utime = now_us();
        m.session = session_;
        m.sequence = ++state_sequence_;
        m.full = full;
        require(bytes.size() <= size_t(primctl_msgs::state_t::MAX_SIZE), "the state snapshot of ", bytes.size(),
                " bytes is over state_t::MAX_SIZE (", primctl_msgs::state_t::MAX_SIZE, ")");
        m.size = static_cast<int32_t>(bytes.size());
        m.data.assign(bytes.begin(), bytes.end());
        lcm_.publish(channel_state_, &m);
        // Kept for "resend": a controller that missed a message asks for everything from it on.
        if (full) recent_.clear();
        recent_bytes_ += m.data.size();
        recent_.push_back(std::move(m));
        while (recent_.size() > 1 && (recent_.size() > kRecentStates || recent_bytes_ > kRecentBytes)) {
            recent_bytes_ -= recent_.front().data.size();
            recent_.pop_front();
        }
    }

    // Republishes the state messages from `first` on, or a full snapshot when they are no longer kept.
    void resend(int64_t first) {
        if (recent_.empty() || first < recent_.front().sequence || first > state_sequence_) {
            publish_state(true);
            return;
        }
        for (const auto& m : recent_)
            if (m.sequence >= first) lcm_.publish(channel_state_, &m);
    }

    void publish_status(const char* state) {
        primctl_msgs::engine_status_t s;
        s.utime = now_us();
        s.session = session_;
        s.state = state;
        s.frames = frames_;
        s.invalid_frames = learner().segmenter().counters().invalid_frames;
        s.dropped_messages = dropped_;
        s.foreign_messages = foreign_;
        s.rejected_frames = rejected_;
        s.stream_restarts = clock_.counters().restarts;
        s.handler_errors = handler_errors_;
        s.last_error = barrier_.last_error();
        s.command_messages = command_messages_;
        s.refused_commands = refused_commands_;
        s.out_of_order = clock_.counters().out_of_order;
        s.missing_frames = clock_.counters().missing;
        s.ik_failures = ik_failures_;
        s.segments = learner().next_segment();
        s.nodes = static_cast<int32_t>(learner().tree().nodes().size());
        s.kept_segments = static_cast<int32_t>(learner().tree().kept_exemplars());
        s.state_sequence = state_sequence_;
        s.transitions = static_cast<int32_t>(learner().graph().edges().size());
        s.mean_step_ms = frames_ ? 1e3 * step_seconds_ / double(frames_) : 0.0;
        s.max_step_ms = 1e3 * max_step_seconds_;
        s.ik_rms_mm = 1e3 * last_rms_;
        lcm_.publish(channel_status_, &s);
    }

    // One line for stderr when primd stops: what came in and what became of it.
    std::string summary() const {
        std::ostringstream out;
        out << "frames " << frames_ << ", dropped " << dropped_ << ", foreign " << foreign_ << ", rejected "
            << rejected_ << ", out of order " << clock_.counters().out_of_order << ", handler errors "
            << handler_errors_ << "; missing " << clock_.counters().missing << ", stream restarts "
            << clock_.counters().restarts << ", invalid " << learner().segmenter().counters().invalid_frames
            << ", ik failures " << ik_failures_ << "; commands " << command_messages_ << " (refused "
            << refused_commands_ << "); segments " << learner().next_segment() << ", nodes "
            << learner().tree().nodes().size() << ", state messages " << state_sequence_;
        return out.str();
    }

    bool shutdown_requested() const { return shutdown_; }
    bool finished() const { return finished_; }

private:
    // Runs one message's handling behind the exception barrier; a failure before the message was counted
    // counts it as a handler error (input) or a refused command.
    template <typename Handle>
    void guarded(const char* channel, bool input, Handle handle) {
        if (barrier_.run(channel, handle) == primd::Barrier::Outcome::kFailed) {
            if (input) ++handler_errors_;
            else ++refused_commands_;
        }
    }

    // Counts the current message once (see barrier.hpp).
    void count(int64_t& counter) {
        ++counter;
        barrier_.mark_counted();
    }

    template <typename Message>
    bool decoded(const lcm::ReceiveBuffer* buffer, const char* channel, Message& msg, int64_t& counter) {
        const primd::wire::Verdict v = primd::wire::decode(buffer->data, buffer->data_size, msg);
        if (v) return true;
        count(counter);
        anomalies_.report("malformed packet", std::string(channel) + ": " + v.reason);
        return false;
    }

    bool own_frame(const char* channel, int64_t session) {
        if (session == session_ || (session == 0 && accept_outside_frames_)) return true;
        count(foreign_);
        anomalies_.report("foreign frame", std::string(channel) + " of session " + std::to_string(session) +
                                               " (this engine: " + std::to_string(session_) + ")");
        return false;
    }

    bool usable(const char* channel, const std::string& problem) {
        if (problem.empty()) return true;
        count(rejected_);
        anomalies_.report("rejected frame", std::string(channel) + ": " + problem);
        return false;
    }

    bool in_order(const char* channel, int64_t frame) {
        const int64_t last = clock_.last();
        const primd::FrameVerdict v = clock_.observe(frame);
        if (v == primd::FrameVerdict::kLate) {
            barrier_.mark_counted();  // in the clock's out_of_order
            anomalies_.report("out of order frame", std::string(channel) + ": frame " + std::to_string(frame) +
                                                        " after " + std::to_string(last));
            return false;
        }
        if (v == primd::FrameVerdict::kRestart)
            anomalies_.report("stream restart", std::string(channel) + ": frame " + std::to_string(frame) +
                                                    " after " + std::to_string(last) + ": a new stream");
        return true;
    }

    // Steps the learner on one frame; the source frame number is kept for the learner's input frame exactly
    // when the learner took the frame (also when it threw after taking it).
    template <typename Step>
    void step_learner(int64_t frame, Step step) {
        const Index before = learner().segmenter().counters().frames;
        source_frames_.push_back(frame);
        const auto start = Clock::now();
        try {
            step();
        } catch (...) {
            if (learner().segmenter().counters().frames == before) source_frames_.pop_back();
            throw;
        }
        const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
        count(frames_);
        step_seconds_ += seconds;
        max_step_seconds_ = std::max(max_step_seconds_, seconds);
    }

    void on_markers(const lcm::ReceiveBuffer* buffer, const std::string&) {
        guarded("MARKERS", true, [&] {
            primctl_msgs::marker_frame_t msg;
            if (!decoded(buffer, "MARKERS", msg, dropped_)) return;
            if (!own_frame("MARKERS", msg.session)) return;
            if (!usable("MARKERS", primd::value_problem(msg))) return;
            if (!in_order("MARKERS", msg.frame)) return;
            observed_.setConstant(std::nan(""));
            for (int32_t i = 0; i < msg.num_markers; ++i) {
                const auto it = marker_index_.find(msg.names[i]);
                if (it == marker_index_.end() || !msg.valid[i]) continue;
                for (int c = 0; c < 3; ++c) observed_(c, it->second) = msg.positions[i][c];
            }
            engine::LearnerOutput out;
            engine::MarkerStepResult r;
            step_learner(msg.frame, [&] { r = markers_->step(observed_, out); });
            if (r.ik.status == kinematics::IkStatus::kTooFewMarkers) ++ik_failures_;
            last_rms_ = r.ik.rms;
            if (markers_->tracking()) publish_joints(msg.utime, msg.frame, markers_->configuration(), true);
            publish(out);
        });
    }

    void on_joints(const lcm::ReceiveBuffer* buffer, const std::string&) {
        guarded("JOINTS_IN", true, [&] {
            primctl_msgs::joint_frame_t msg;
            if (!decoded(buffer, "JOINTS_IN", msg, dropped_)) return;
            if (!own_frame("JOINTS_IN", msg.session)) return;
            const int width = learner_->segmenter().settings().input_width;
            if (!usable("JOINTS_IN", msg.num_joints == width ? primd::value_problem(msg)
                                                             : "a frame of " + std::to_string(msg.num_joints) +
                                                                   " joints, this engine's body has " +
                                                                   std::to_string(width)))
                return;
            if (!in_order("JOINTS_IN", msg.frame)) return;
            engine::LearnerOutput out;
            step_learner(msg.frame, [&] { learner_->step(msg.positions.data(), msg.num_joints, out); });
            publish(out);
        });
    }

    void on_command(const lcm::ReceiveBuffer* buffer, const std::string&) {
        ++command_messages_;
        guarded("COMMAND", false, [&] {
            primctl_msgs::command_t msg;
            if (!decoded(buffer, "COMMAND", msg, refused_commands_)) return;
            if (msg.session != session_) {
                count(refused_commands_);  // another session's controller
                anomalies_.report("foreign command", "'" + msg.command + "' of session " +
                                                         std::to_string(msg.session) + " (this engine: " +
                                                         std::to_string(session_) + ")");
                return;
            }
            if (msg.command == "shutdown") shutdown_ = true;
            else if (msg.command == "ping") publish_status(finished_ ? "finished" : "running");
            else if (msg.command == "snapshot") publish_state(true);
            else if (msg.command == "finish") {
                finish();
                publish_status("finished");
            } else if (msg.command == "resend") {
                char* end = nullptr;
                errno = 0;
                const long long first = std::strtoll(msg.argument.c_str(), &end, 10);
                if (end == msg.argument.c_str() || *end != '\0' || errno == ERANGE) {
                    count(refused_commands_);
                    anomalies_.report("refused command", "resend needs a state sequence number, got '" +
                                                             msg.argument + "'");
                } else {
                    resend(first);
                }
            } else {
                count(refused_commands_);
                anomalies_.report("refused command", "unknown command '" + msg.command + "'");
            }
        });
    }

    void publish_joints(int64_t utime, int64_t frame, const kinematics::Configuration& c, bool base_valid) {
        primctl_msgs::joint_frame_t msg;
        msg.utime = utime;
        msg.session = session_;
        msg.frame = frame;
        msg.num_joints = static_cast<int32_t>(c.joints.size());
        msg.names = model_->joint_names();
        msg.positions.assign(c.joints.data(), c.joints.data() + c.joints.size());
        for (int i = 0; i < 3; ++i) msg.base_position[i] = c.base.position[i];
        const Eigen::Quaterniond q(c.base.rotation);
        msg.base_orientation[0] = q.w();
        msg.base_orientation[1] = q.x();
        msg.base_orientation[2] = q.y();
        msg.base_orientation[3] = q.z();
        msg.base_valid = base_valid;
        lcm_.publish(channel_joints_out_, &msg);
    }

    // The source's frame number of the learner's input frame `index` (the source may skip numbers when frames
    // are lost on the way, or start again); one past the last frame for the end of the stream.
    int64_t source_frame(Index index) const {
        const Index offset = index - first_index_;
        if (offset >= 0 && offset < static_cast<Index>(source_frames_.size())) return source_frames_[static_cast<size_t>(offset)];
        return source_frames_.empty() ? index : primd::saturating_add(source_frames_.back(), 1);
    }

    void publish(const engine::LearnerOutput& out) {
        publish_events(out);
        if (!out.events.empty()) publish_state(false);
    }

    void publish_events(const engine::LearnerOutput& out) {
        for (const engine::Event& e : out.events) {
            if (e.kind == engine::EventKind::kSegment) {
                primctl_msgs::segment_event_t m;
                m.utime = now_us();
                m.session = session_;
                m.segment = e.segment;
                m.start_frame = source_frame(e.start);
                m.end_frame = source_frame(e.end);
                m.decided_frame = source_frames_.empty() ? m.end_frame : source_frames_.back();
                // Frames before the segment's end are no longer needed for the mapping.
                while (first_index_ < e.end && !source_frames_.empty()) {
                    source_frames_.pop_front();
                    ++first_index_;
                }
                m.node = e.node;
                m.distance = e.distance;
                m.recognized = e.recognized;
                m.learned = e.learned;
                lcm_.publish(channel_events_segment_, &m);
            } else if (e.kind == engine::EventKind::kTransition) {
                primctl_msgs::transition_event_t m;
                m.utime = now_us();
                m.session = session_;
                m.from_node = e.from;
                m.to_node = e.to;
                m.count = e.count;
                m.probability = learner().graph().probability(e.from, e.to);
                lcm_.publish(channel_events_transition_, &m);
            } else {
                primctl_msgs::primitive_event_t m;
                m.utime = now_us();
                m.session = session_;
                m.kind = e.kind == engine::EventKind::kPrimitiveFormed ? primctl_msgs::primitive_event_t::FORMED
                                                                       : primctl_msgs::primitive_event_t::RECOGNIZED;
                m.node = e.node;
                m.parent = e.parent;
                m.segment = e.segment;
                m.distance = e.distance;
                m.num_members = static_cast<int32_t>(e.members.size());
                m.members.assign(e.members.begin(), e.members.end());
                lcm_.publish(channel_events_primitive_, &m);
            }
        }
    }

    lcm::LCM& lcm_;
    std::string channel_events_segment_, channel_events_primitive_, channel_events_transition_, channel_status_,
        channel_joints_out_, channel_state_;
    engine::SnapshotDelta delta_;
    int64_t state_sequence_ = 0;
    std::unique_ptr<kinematics::BodyModel> model_;
    std::unique_ptr<engine::MarkerLearner> markers_;
    std::unique_ptr<engine::Learner> learner_;
    std::map<std::string, int> marker_index_;
    Eigen::Matrix3Xd observed_;
    std::deque<int64_t> source_frames_;  // source frame numbers of the learner's frames from first_index_ on
    Index first_index_ = 0;
    primd::FrameClock clock_;
    int64_t session_ = 0;
    bool accept_outside_frames_ = true;
    // Input messages, each counted once (engine_status_t): frames + dropped + foreign + rejected + the clock's
    // out_of_order + handler errors.
    int64_t frames_ = 0, dropped_ = 0, foreign_ = 0, rejected_ = 0, handler_errors_ = 0;
    int64_t command_messages_ = 0, refused_commands_ = 0;
    primd::Anomalies anomalies_;
    primd::Barrier barrier_{anomalies_, size_t(primctl_msgs::engine_status_t::MAX_TEXT)};
    int64_t ik_failures_ = 0;
    double step_seconds_ = 0, max_step_seconds_ = 0, last_rms_ = 0;
    bool shutdown_ = false;
    bool finished_ = false;
    static constexpr size_t kRecentStates = 128;
    static constexpr size_t kRecentBytes = size_t(4) << 20;
    std::deque<primctl_msgs::state_t> recent_;  // the last state messages, oldest first
    size_t recent_bytes_ = 0;
};

// "true" or "false" (optional setting).
bool flag(const primd::ConfigFile& c, const std::string& key, bool fallback) {
    const std::string v = c.text(key, fallback ? "true" : "false");
    require(v == "true" || v == "false", key, " = '", v, "' is not true or false");
    return v == "true";
}

}  // namespace

int main(int argc, char** argv) {
    std::string path;
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "--config" && i + 1 < argc) path = argv[++i];
        else if (path.empty()) path = a;
    }
    if (path.empty()) {
        std::fprintf(stderr, "usage: primd CONFIG\n");
        return 2;
    }
    // The process that started primd (the controller): with exit_with_parent, primd stops when it is gone.
    // getppid() is polled rather than prctl(PR_SET_PDEATHSIG) used, because the death signal comes when the
    // parent *thread* that forked ends, and a Python controller may start primd from a thread that ends long
    // before the controller does.
    const pid_t parent = getppid();
    try {
        const primd::ConfigFile config = primd::ConfigFile::read(path);
        const bool exit_with_parent = flag(config, "exit_with_parent", false);
        lcm::LCM lcm(config.text("lcm_url", ""));
        if (!lcm.good()) {
            std::fprintf(stderr, "primd: cannot open LCM at '%s'\n", config.text("lcm_url", "").c_str());
            return 1;
        }
        Engine engine(config, lcm);
        std::signal(SIGINT, on_signal);
        std::signal(SIGTERM, on_signal);
        std::fprintf(stderr, "primd: running (input %s, LCM '%s'%s)\n", config.text("input").c_str(),
                     config.text("lcm_url", "").c_str(), exit_with_parent ? ", exits with its parent" : "");
        auto last_status = Clock::now();
        const char* reason = "stopped";
        while (!stop_requested && !engine.shutdown_requested()) {
            lcm.handleTimeout(100);
            if (Clock::now() - last_status > std::chrono::seconds(1)) {
                engine.publish_status(engine.finished() ? "finished" : "running");
                last_status = Clock::now();
            }
            if (exit_with_parent && getppid() != parent) {
                std::fprintf(stderr, "primd: the process that started it (pid %d) is gone: stopping\n", int(parent));
                reason = "parent gone";
                break;
            }
        }
        if (stop_requested) reason = "signal";
        else if (engine.shutdown_requested()) reason = "shutdown command";
        try {
            engine.finish();
        } catch (const std::exception& e) {
            // The last segment could not be placed: the rest is learned and published; stop as usual.
            std::fprintf(stderr, "primd: finishing the stream failed: %s\n", e.what());
        }
        engine.publish_status("stopped");
        std::fprintf(stderr, "primd: stopped (%s): %s\n", reason, engine.summary().c_str());
        return 0;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "primd: %s\n", e.what());
        return 2;
    }
}
