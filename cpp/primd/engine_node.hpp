#pragma once
// primd's engine without its transport: packets or decoded messages in, messages out through a Publisher.
// It holds everything between LCM and the learner: the wire check and decoding, the session filter, the
// frame numbering (frame_clock.hpp), the value checks (frame_check.hpp), the counters of engine_status_t, the
// exception barrier (barrier.hpp), the state deltas and the ring of recent state messages for `resend`.
// main.cpp binds it to LCM; tests drive it with a recording Publisher (tests/cpp/primd/test_engine_node.cpp).
//
// Every entry point runs behind the barrier: whatever still throws while one message is handled is caught,
// counted (handler_errors or refused_commands) and reported; the node goes on.
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "anomalies.hpp"
#include "barrier.hpp"
#include "frame_clock.hpp"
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

namespace primd {

class ConfigFile;

// Where the node's messages go: one call per message type. main.cpp's implementation encodes into a buffer
// it keeps and hands the bytes to LCM; tests record them.
class Publisher {
public:
    virtual ~Publisher() = default;
    virtual void publish(const std::string& channel, const primctl_msgs::joint_frame_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::segment_event_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::primitive_event_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::transition_event_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::state_t& message) = 0;
    virtual void publish(const std::string& channel, const primctl_msgs::engine_status_t& message) = 0;
};

// The full channel names of one session (prefix + the names of python/primctl/live/names.py).
struct Channels {
    explicit Channels(const std::string& prefix);
    std::string markers, joints_in, joints, segment, primitive, transition, state, status, command;
};

struct EngineNodeSettings {
    std::string input = "joints";   // "joints" (JOINTS_IN) or "markers" (MARKERS, IK first)
    std::string channel_prefix;     // "" is allowed; primd's configuration gives PRIMCTL_ when it has none
    // This engine's session: it obeys only its commands and stamps everything it publishes with it. Frames of
    // session 0 (sources outside any session: a lab's bridge, `primctl replay`) are learned from when
    // accept_outside_frames.
    std::int64_t session = 0;
    bool accept_outside_frames = true;
    FrameClockSettings frames;
    primctl::engine::LearnerSettings learner;
    // Marker input: the body model (URDF file) and its markers (the model's marker order).
    std::string model_file;
    std::vector<primctl::kinematics::Marker> markers;
    // The learned state to start from: a snapshot the controller wrote from its knowledge base ("": none).
    std::string state_file;
    // The state messages kept for `resend`: at most this many, and at most this many bytes (the newest one is
    // always kept).
    std::size_t recent_states = 128;
    std::size_t recent_bytes = std::size_t(4) << 20;
};

// The node's settings from primd's configuration file (docs/live.md; the controller writes every learner
// setting, the frame numbering keys are optional).
EngineNodeSettings node_settings(const ConfigFile& config);

class EngineNode {
public:
    // Reads the model and the start state; throws primctl::Error when they are unusable. Messages go to
    // `publisher`, which must outlive the node.
    EngineNode(const EngineNodeSettings& settings, Publisher& publisher, Anomalies& anomalies);
    EngineNode(const EngineNode&) = delete;
    EngineNode& operator=(const EngineNode&) = delete;

    // Packets as they came off the bus: checked against the type's wire layout (wire.hpp) and decoded here,
    // behind the barrier (a malformed packet is counted in dropped_messages or refused_commands).
    void receive_markers(const void* data, std::size_t size);
    void receive_joints(const void* data, std::size_t size);
    void receive_command(const void* data, std::size_t size);

    // Decoded messages (the bus' packets after receive_*, or a test's).
    void on_markers(const primctl_msgs::marker_frame_t& message);
    void on_joints(const primctl_msgs::joint_frame_t& message);
    void on_command(const primctl_msgs::command_t& message);

    // Ends the stream once: places the last segments and publishes them (a failure is reported and the
    // stream still counts as ended).
    void finish();
    // Publishes the status ("running", "finished" once the stream ended, or `state` when given).
    void publish_status(const char* state = nullptr);
    primctl_msgs::engine_status_t status(const char* state = nullptr) const;
    // One line for stderr when primd stops: what came in and what became of it.
    std::string summary() const;

    bool shutdown_requested() const { return shutdown_; }
    bool finished() const { return finished_; }
    const Channels& channels() const { return channels_; }
    const primctl::engine::Learner& learner() const;

private:
    template <typename Handle>
    void guarded(const char* channel, bool input, Handle handle);
    void count(std::int64_t& counter);
    template <typename Message>
    bool decoded(const void* data, std::size_t size, const char* channel, Message& message, std::int64_t& counter);
    bool own_frame(const char* channel, std::int64_t session);
    bool usable(const char* channel, const std::string& problem);
    bool in_order(const char* channel, std::int64_t frame);
    template <typename Step>
    void step_learner(std::int64_t frame, Step step);
    void markers_frame(const primctl_msgs::marker_frame_t& message);
    void joints_frame(const primctl_msgs::joint_frame_t& message);
    void command(const primctl_msgs::command_t& message);
    void publish_joints(std::int64_t utime, std::int64_t frame, const primctl::kinematics::Configuration& c);
    std::int64_t source_frame(primctl::Index index) const;
    void publish(const primctl::engine::LearnerOutput& out);
    void publish_events(const primctl::engine::LearnerOutput& out);
    void publish_state(bool full);
    void resend(std::int64_t first);

    EngineNodeSettings settings_;
    Publisher& publisher_;
    Anomalies& anomalies_;
    Channels channels_;
    Barrier barrier_;
    FrameClock clock_;
    std::unique_ptr<primctl::kinematics::BodyModel> model_;
    std::unique_ptr<primctl::engine::MarkerLearner> markers_;
    std::unique_ptr<primctl::engine::Learner> learner_;
    std::map<std::string, int> marker_index_;
    Eigen::Matrix3Xd observed_;
    std::deque<std::int64_t> source_frames_;  // source frame numbers of the learner's frames from first_index_ on
    primctl::Index first_index_ = 0;
    // Decoded into again and again: their strings and arrays keep their capacity.
    primctl_msgs::marker_frame_t marker_message_;
    primctl_msgs::joint_frame_t joint_message_;
    primctl_msgs::command_t command_message_;
    primctl_msgs::joint_frame_t joints_out_;
    primctl::engine::LearnerOutput output_;
    // Input messages, each counted once (engine_status_t): frames + dropped + foreign + rejected + the clock's
    // out_of_order + handler errors.
    std::int64_t frames_ = 0, dropped_ = 0, foreign_ = 0, rejected_ = 0, handler_errors_ = 0;
    std::int64_t command_messages_ = 0, refused_commands_ = 0;
    std::int64_t ik_failures_ = 0;
    double step_seconds_ = 0, max_step_seconds_ = 0, last_rms_ = 0;
    bool shutdown_ = false;
    bool finished_ = false;
    primctl::engine::SnapshotDelta delta_;
    std::int64_t state_sequence_ = 0;
    std::deque<primctl_msgs::state_t> recent_;  // the last state messages, oldest first
    std::size_t recent_bytes_ = 0;
};

}  // namespace primd
