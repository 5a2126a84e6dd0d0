#pragma once
// primd's engine without its transport: packets or decoded messages in, messages out through Publishers.
// main.cpp binds it to LCM; tests drive it with a recording Publisher (tests/cpp/primd/test_engine_node.cpp).
//
// Two threads. The receiving thread (the caller of the entry points: LCM's handler in primd) does the real-time
// part of every frame: the wire check and decoding, the session filter, the value checks (frame_check.hpp), the
// frame numbering (frame_clock.hpp), IK for marker frames (and publishes the joint frame), segmentation,
// recognition while moving (engine/recognizer.hpp: publishes RECOGNITION) and the counters of engine_status_t;
// after warm-up it allocates nothing per frame and never waits for learning. A segment the segmenter closed
// goes into a bounded queue (segment_queue.hpp) to the learning thread (learning_thread.hpp), which owns the
// tree and graph, places it and publishes the events (the prediction of the next primitive among them) and
// state deltas, and hands the recognizer new models through an exchange without locks (model_exchange.hpp).
// When the queue is full the segment is not learned: it is counted (unlearned_segments), the next one does not
// follow the last primitive, and the frames go on (docs/live.md, "Real time and learning").
//
// Every entry point runs behind the barrier: whatever still throws while one message is handled is caught,
// counted (handler_errors or refused_commands) and reported; the node goes on.
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "anomalies.hpp"
#include "barrier.hpp"
#include "frame_clock.hpp"
#include "learning_thread.hpp"
#include "model_exchange.hpp"
#include "primctl/engine/marker_learner.hpp"
#include "primctl/engine/recognizer.hpp"
#include "primctl/engine/robot_tracker.hpp"
#include "primctl_msgs/command_t.hpp"
#include "primctl_msgs/marker_frame_t.hpp"
#include "publisher.hpp"
#include "segment_queue.hpp"

namespace primd {

class ConfigFile;

// Learning in a robot's joint space (name "": the human body's). Each frame's human configuration (the IK's,
// or a joint frame of the human body model `model_file` with its base pose) is retargeted to the robot and the
// `learned_joints` are the learner's input; the robot's configuration is published on ROBOT.
struct RobotSettings {
    std::string name;
    std::string urdf_file;
    primctl::kinematics::RetargetMap map;  // its velocity limits are read from the URDF
    std::vector<std::string> learned_joints;
    primctl::kinematics::RetargetSettings retarget;
    // The human pose matched with the robot's rest: base position (3), rotation (9, row by row), the human model's
    // joints; empty: the model's zero pose (kinematics::Retargeter's human_rest).
    std::vector<double> human_rest;
};

struct EngineNodeSettings {
    std::string input = "joints";   // "joints" (JOINTS_IN) or "markers" (MARKERS, IK first)
    std::string channel_prefix;     // "" is allowed; primd's configuration gives PRIMCTL_ when it has none
    // This engine's session: it obeys only its commands and stamps everything it publishes with it. Frames of
    // session 0 (sources outside any session: a lab's bridge, `primctl replay`) are learned from when
    // accept_outside_frames.
    std::int64_t session = 0;
    bool accept_outside_frames = true;
    // Joint input: the names of the frames' joints, in order (the recording's channels, or the human body
    // model's on a robot); a frame naming them otherwise is rejected. Empty: not checked.
    std::vector<std::string> joint_names;
    FrameClockSettings frames;
    primctl::engine::LearnerSettings learner;
    // Marker input: the body model (URDF file) and its markers (the model's marker order).
    std::string model_file;
    std::vector<primctl::kinematics::Marker> markers;
    // Marker input: the rotation taking the lab's positions into the model's frame (Y up; from the lab's up
    // axis, `start --up-axis`), applied to every marker frame before the IK. Identity: the stream is in the
    // model's frame already.
    Eigen::Matrix3d lab_to_model = Eigen::Matrix3d::Identity();
    primctl::kinematics::IkSettings ik;
    RobotSettings robot;
    // The learned state to start from: a snapshot the controller wrote from its knowledge base ("": none).
    std::string state_file;
    // Closed segments waiting for the learning thread, at most (each slot holds learner.max_segment_frames
    // processed frames; only the rows a segment uses are touched). 32 segments are a minute of typical
    // movement at real time and two seconds at 30 times real time: enough to ride out a group's training
    // (tens of milliseconds to a second), not a backlog to fall behind into.
    std::size_t queue_segments = 32;
    // The source frame numbers kept to map the learner's input frames back (segments longer than this get an
    // estimated start frame: the oldest kept number minus the frames before it).
    std::size_t source_frames = std::size_t(1) << 16;
    // The learning thread's: the states kept for `resend` (and, for tests, a call before each placement).
    LearningSettings learning;
};

// The node's settings from primd's configuration file (docs/live.md; the controller writes every learner
// setting; the frame numbering keys and queue.segments are optional).
EngineNodeSettings node_settings(const ConfigFile& config);

// The source's frame numbers of the learner's recent input frames, in a ring allocated once.
class SourceFrames {
public:
    explicit SourceFrames(std::size_t capacity);
    void push(std::int64_t frame);  // the learner took its next input frame
    void pop();                     // ... or did not after all
    // The source's number of input frame `index`: exact while kept; one past the newest for the end of the
    // stream; estimated (counting back from the oldest kept) for older ones; `index` itself before any frame.
    std::int64_t at(primctl::Index index) const;
    std::int64_t newest() const;
    bool empty() const { return count_ == 0; }
    // Frames before `index` are no longer needed.
    void drop_before(primctl::Index index);

private:
    std::vector<std::int64_t> ring_;
    primctl::Index first_ = 0;  // the input frame of the oldest kept number
    primctl::Index count_ = 0;
};

class EngineNode {
public:
    // Reads the model and the start state (throws primctl::Error when they are unusable) and starts the
    // learning thread. `realtime` gets the joint frames and the status (the receiving thread), `learning` the
    // events and state messages (the learning thread); they may be one object if it is thread-safe. Both, and
    // `anomalies` (the receiving thread's), must outlive the node.
    EngineNode(const EngineNodeSettings& settings, Publisher& realtime, Publisher& learning, Anomalies& anomalies);
    ~EngineNode();  // the learning thread finishes what it was given, and stops
    EngineNode(const EngineNode&) = delete;
    EngineNode& operator=(const EngineNode&) = delete;

    // Packets as they came off the bus: checked against the type's wire layout (wire.hpp) and decoded here,
    // into messages kept between calls (a malformed packet is counted in dropped_messages or refused_commands).
    void receive_markers(const void* data, std::size_t size);
    void receive_joints(const void* data, std::size_t size);
    void receive_command(const void* data, std::size_t size);

    // Decoded messages (the bus' packets after receive_*, or a test's).
    void on_markers(const primctl_msgs::marker_frame_t& message);
    void on_joints(const primctl_msgs::joint_frame_t& message);
    void on_command(const primctl_msgs::command_t& message);

    // Ends the stream once: the last segments go to the learning thread (waiting for room in the queue: nothing
    // is dropped at the end), which places and publishes them and then counts as finished.
    void finish();
    // Call regularly (primd: after every message and at least every 0.1 s): publishes the status once the
    // learning thread has finished the stream.
    void poll();
    // Waits until the learning thread has done everything given to it so far (tests; the end of a run).
    void drain();
    // Publishes the status ("running"; "finished" once the learning thread finished the stream; or `state`).
    void publish_status(const char* state = nullptr);
    primctl_msgs::engine_status_t status(const char* state = nullptr) const;
    // One line for stderr when primd stops: what came in and what became of it.
    std::string summary() const;

    // Segments handed to the learning thread so far (tests).
    std::int64_t segments_handed() const { return models_.handed(); }
    // The recognizer's snapshots the learning thread holds (tests; read once it is idle, after drain()).
    std::size_t snapshots_held() const { return models_.held(); }
    bool shutdown_requested() const { return shutdown_; }
    bool finish_requested() const { return finish_requested_; }
    const Channels& channels() const { return channels_; }

private:
    template <typename Handle>
    void guarded(const char* channel, bool input, Handle handle);
    void count(std::int64_t& counter);
    template <typename Message>
    bool decoded(const void* data, std::size_t size, const char* channel, Message& message, std::int64_t& counter);
    bool own_frame(const char* channel, std::int64_t session);
    bool usable(const char* channel, std::int64_t frame, const std::string& problem);
    bool before_the_end(const char* channel, std::int64_t frame);
    bool in_order(const char* channel, std::int64_t frame);
    void step(std::int64_t frame, const double* values, int width, std::chrono::steady_clock::time_point start);
    void close_segment(primctl::Index end, bool wait);
    void end_stream(bool wait);
    void markers_frame(const primctl_msgs::marker_frame_t& message);
    void joints_frame(const primctl_msgs::joint_frame_t& message);
    void command(const primctl_msgs::command_t& message);
    void publish_joints(primctl_msgs::joint_frame_t& msg, const std::string& channel, std::int64_t utime,
                        std::int64_t frame, const primctl::kinematics::Configuration& c);
    void retarget(const primctl::kinematics::Configuration& human, std::int64_t utime, std::int64_t frame, bool solved);
    std::string human_frame_problem(const primctl_msgs::joint_frame_t& msg) const;
    bool human_pose(const primctl_msgs::joint_frame_t& msg);
    void publish_recognition();

    EngineNodeSettings settings_;
    Publisher& publisher_;
    Anomalies& anomalies_;
    Channels channels_;
    Barrier barrier_;
    FrameClock clock_;
    std::unique_ptr<primctl::kinematics::BodyModel> model_;
    std::unique_ptr<primctl::engine::MarkerTracker> tracker_;
    std::unique_ptr<primctl::kinematics::BodyModel> robot_model_;
    std::unique_ptr<primctl::engine::RobotTracker> robot_;
    primctl::kinematics::Configuration human_;  // joint input on a robot: the frame's human configuration
    primctl::engine::SegmentCutter cutter_;
    primctl::engine::SegmentRecognizer recognizer_;
    std::map<std::string, int> marker_index_;
    Eigen::Matrix3Xd observed_;
    SourceFrames source_frames_;
    // Decoded into again and again: their strings and arrays keep their capacity.
    primctl_msgs::marker_frame_t marker_message_;
    primctl_msgs::joint_frame_t joint_message_;
    primctl_msgs::command_t command_message_;
    primctl_msgs::joint_frame_t joints_out_;
    primctl_msgs::joint_frame_t robot_out_;
    primctl_msgs::recognition_event_t recognition_out_;
    // Input messages, each counted once (engine_status_t): frames + dropped + foreign + rejected + the clock's
    // out_of_order + handler errors.
    std::int64_t frames_ = 0, dropped_ = 0, foreign_ = 0, rejected_ = 0, handler_errors_ = 0;
    std::int64_t command_messages_ = 0, refused_commands_ = 0;
    std::int64_t ik_failures_ = 0;
    std::int64_t retarget_unconverged_ = 0;  // frames the retargeter left at max_iterations
    std::int64_t ik_poor_fits_ = 0;  // frames solved with a marker beyond ik.max_marker_error_mm
    double last_max_error_ = 0;
    int last_worst_marker_ = -1;
    std::int64_t unlearned_segments_ = 0;
    bool after_gap_ = false;  // a segment was not learned since the last one pushed
    double step_seconds_ = 0, max_step_seconds_ = 0, last_rms_ = 0;
    bool shutdown_ = false;
    bool finish_requested_ = false;
    bool told_after_the_end_ = false;  // a frame after `finish` was said (once)
    bool finished_published_ = false;
    SegmentQueue queue_;
    ModelExchange models_;  // the recognizer's models, from the learning thread
    std::unique_ptr<LearningThread> learning_;  // last: stopped before what it uses goes
};

}  // namespace primd
