#include "engine_node.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iterator>
#include <limits>
#include <sstream>
#include <thread>

#include "config.hpp"
#include "frame_check.hpp"
#include "primctl/common/error.hpp"
#include "primctl/engine/snapshot.hpp"
#include "primd_names.hpp"
#include "primd_wire_layouts.hpp"

using namespace primctl;
using Clock = std::chrono::steady_clock;

namespace primd {

namespace {

std::int64_t now_us() {
    return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch())
        .count();
}

// The learned state to start from.
struct Start {
    clustering::PrimitiveTree tree;
    graph::PrimitiveGraph graph;
    int last_primitive = -1;
    Index next_segment = 0;
};

kinematics::KeyBody::Align alignment(const std::string& name) {
    if (name == "auto") return kinematics::KeyBody::Align::kAuto;
    if (name == "bone") return kinematics::KeyBody::Align::kBone;
    if (name == "parent") return kinematics::KeyBody::Align::kParent;
    if (name == "rest") return kinematics::KeyBody::Align::kRest;
    throw Error("robot.body: align must be auto, bone, parent or rest, got '" + name + "'");
}

// The robot's settings: robot.name, robot.urdf, robot.joints (the learned ones, by URDF name), one robot.body
// line per key body ("name human_link robot_link parent position_weight orientation_weight align", parent "-"
// for the root), one robot.foot line per foot ("body x y z [x y z ...]", metres in its link's frame), and
// the [retarget] table as retarget.<name>; robot.human_rest, the human pose matched with the robot's rest
// ("x y z", its rotation's 9 values row by row, then a value per joint of the human model), when not its zero pose.
RobotSettings robot_settings(const ConfigFile& config) {
    RobotSettings r;
    r.name = config.text("robot.name");
    r.urdf_file = config.text("robot.urdf");
    std::istringstream joints(config.text("robot.joints"));
    for (std::string name; std::getline(joints, name, ',');)
        if (!name.empty()) r.learned_joints.push_back(name);
    for (const auto& line : config.all("robot.body")) {
        std::istringstream in(line);
        kinematics::KeyBody body;
        std::string align;
        in >> body.name >> body.human_link >> body.robot_link >> body.parent >> body.position_weight >>
            body.orientation_weight >> align;
        require(!in.fail(), "robot.body line '", line,
                "' is not 'name human_link robot_link parent position_weight orientation_weight align'");
        if (body.parent == "-") body.parent.clear();
        body.align = alignment(align);
        r.map.bodies.push_back(body);
    }
    for (const auto& line : config.all("robot.foot")) {
        std::istringstream in(line);
        kinematics::Foot foot;
        in >> foot.body;
        for (Eigen::Vector3d p; in >> p.x() >> p.y() >> p.z();) foot.sole.push_back(p);
        require(!foot.body.empty() && !foot.sole.empty() && in.eof(), "robot.foot line '", line,
                "' is not 'body x y z [x y z ...]'");
        r.map.feet.push_back(foot);
    }
    r.retarget = retarget_settings(config);
    if (config.has("robot.human_rest")) {
        std::istringstream in(config.text("robot.human_rest"));
        for (double v; in >> v;) r.human_rest.push_back(v);
        require(in.eof() && r.human_rest.size() >= 12, "robot.human_rest '", config.text("robot.human_rest"),
                "' is not 'x y z', 9 rotation values and a value per joint");
    }
    return r;
}

// The tree is made once, fresh or restored (either validates its settings).
Start start_state(const EngineNodeSettings& settings) {
    const clustering::TreeSettings& tree = settings.learner.tree;
    const auto fresh = [&] { return Start{clustering::PrimitiveTree(tree), graph::PrimitiveGraph(), -1, 0}; };
    const std::string& path = settings.state_file;
    if (path.empty()) return fresh();
    std::ifstream in(path, std::ios::binary);
    require(in.good(), path, ": cannot read the state file");
    const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::map<Index, clustering::ExemplarPtr> exemplars;
    engine::State s = engine::read_snapshot(bytes.data(), bytes.size(), exemplars);
    if (s.nodes.empty()) return fresh();
    std::vector<int> graph_nodes;
    for (const auto& n : s.nodes)
        if (n.id != 0) graph_nodes.push_back(n.id);
    return {clustering::PrimitiveTree::restore(tree, s.dimension, std::move(s.nodes)),
            graph::PrimitiveGraph::restore(graph_nodes, s.edges), s.last_primitive, s.next_segment};
}

// A marker line's name, percent-encoded where it holds white space or '%' (engine_config.py writes it so): %XX,
// two hex digits, is that byte.
std::string marker_name(const std::string& text) {
    std::string out;
    for (size_t k = 0; k < text.size(); ++k) {
        if (text[k] != '%') {
            out += text[k];
            continue;
        }
        const bool escape = k + 2 < text.size() && std::isxdigit(static_cast<unsigned char>(text[k + 1])) &&
                            std::isxdigit(static_cast<unsigned char>(text[k + 2]));
        require(escape, "marker name '", text, "': a '%' is followed by two hex digits (a percent-encoded byte)");
        out += static_cast<char>(std::stoi(text.substr(k + 1, 2), nullptr, 16));
        k += 2;
    }
    return out;
}

// markers.lab_to_model: nine numbers, a rotation's rows.
Eigen::Matrix3d lab_rotation(const std::string& text) {
    std::istringstream in(text);
    Eigen::Matrix3d r;
    for (int k = 0; k < 9; ++k) in >> r(k / 3, k % 3);
    std::string rest;
    const bool nine = !in.fail() && !(in >> rest);
    require(nine, "markers.lab_to_model = '", text, "' is not nine numbers (a rotation's rows)");
    require(r.allFinite() && (r * r.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() < 1e-9 &&
                std::fabs(r.determinant() - 1.0) < 1e-9,
            "markers.lab_to_model = '", text, "' is not a rotation (orthonormal, determinant 1)");
    return r;
}

}  // namespace

Channels::Channels(const std::string& prefix)
    : markers(prefix + names::kMarkers),
      joints_in(prefix + names::kJointsIn),
      joints(prefix + names::kJoints),
      robot(prefix + names::kRobot),
      segment(prefix + names::kSegment),
      primitive(prefix + names::kPrimitive),
      transition(prefix + names::kTransition),
      recognition(prefix + names::kRecognition),
      prediction(prefix + names::kPrediction),
      state(prefix + names::kState),
      status(prefix + names::kStatus),
      command(prefix + names::kCommand) {}

EngineNodeSettings node_settings(const ConfigFile& config) {
    EngineNodeSettings s;
    s.input = config.text("input");
    require(s.input == "markers" || s.input == "joints", "input must be 'markers' or 'joints', got '", s.input, "'");
    s.channel_prefix = config.text("channel_prefix", names::kDefaultPrefix);
    s.session = std::stoll(config.text("session", "0"));
    const std::string input_sessions = config.text("input_sessions", "any");
    require(input_sessions == "any" || input_sessions == "own", "input_sessions must be 'own' or 'any', got '",
            input_sessions, "'");
    s.accept_outside_frames = input_sessions == "any";
    std::istringstream joint_names(config.text("joints", ""));  // (the recording's channels: no commas in them)
    for (std::string name; std::getline(joint_names, name, ',');)
        if (!name.empty()) s.joint_names.push_back(name);
    // The frame numbering rule's settings: optional keys (FrameClock checks their ranges).
    if (config.has("frames.reorder_tolerance")) s.frames.reorder_tolerance = config.integer("frames.reorder_tolerance");
    if (config.has("frames.max_gap")) s.frames.max_gap = config.integer("frames.max_gap");
    s.learner = learner_settings(config);
    if (config.has("robot.name")) s.robot = robot_settings(config);
    if (s.input == "markers" || !s.robot.name.empty()) s.model_file = config.text("model");
    if (s.input == "markers") {
        for (const auto& line : config.all("marker")) {
            std::istringstream in(line);
            kinematics::Marker m;
            in >> m.name >> m.link >> m.offset.x() >> m.offset.y() >> m.offset.z() >> m.weight;
            require(!in.fail(), "marker line '", line, "' is not 'name link x y z weight'");
            m.name = marker_name(m.name);
            s.markers.push_back(m);
        }
        s.ik = ik_settings(config);
        if (config.has("markers.lab_to_model")) s.lab_to_model = lab_rotation(config.text("markers.lab_to_model"));
    }
    s.state_file = config.text("state_file", "");
    if (config.has("queue.segments")) {
        const long n = config.integer("queue.segments");
        require(n >= 1 && n <= 100000, "queue.segments = ", n, " is out of range [1, 100000]");
        s.queue_segments = static_cast<std::size_t>(n);
    }
    return s;
}

SourceFrames::SourceFrames(std::size_t capacity) : ring_(std::max<std::size_t>(capacity, 1), 0) {}

void SourceFrames::push(std::int64_t frame) {
    const Index capacity = static_cast<Index>(ring_.size());
    if (count_ == capacity) {
        ++first_;
        --count_;
    }
    ring_[static_cast<size_t>((first_ + count_) % capacity)] = frame;
    ++count_;
}

void SourceFrames::pop() {
    if (count_ > 0) --count_;
}

std::int64_t SourceFrames::newest() const {
    return ring_[static_cast<size_t>((first_ + count_ - 1) % static_cast<Index>(ring_.size()))];
}

std::int64_t SourceFrames::at(Index index) const {
    if (count_ == 0) return index;
    if (index >= first_ + count_) return saturating_add(newest(), 1);
    const std::int64_t oldest = ring_[static_cast<size_t>(first_ % static_cast<Index>(ring_.size()))];
    if (index < first_) return saturating_add(oldest, -(first_ - index));
    return ring_[static_cast<size_t>(index % static_cast<Index>(ring_.size()))];
}

void SourceFrames::drop_before(Index index) {
    const Index drop = std::min(std::max<Index>(index - first_, 0), count_);
    first_ += drop;
    count_ -= drop;
}

EngineNode::EngineNode(const EngineNodeSettings& settings, Publisher& realtime, Publisher& learning,
                       Anomalies& anomalies)
    : settings_(settings),
      publisher_(realtime),
      anomalies_(anomalies),
      channels_(settings.channel_prefix),
      barrier_(anomalies, size_t(primctl_msgs::engine_status_t::MAX_TEXT)),
      clock_(settings.frames),
      cutter_(settings.learner),
      recognizer_(settings.learner.recognition, cutter_.width()),
      source_frames_(settings.source_frames),
      queue_(settings.queue_segments, settings.learner.max_segment_frames, cutter_.width()),
      models_(std::chrono::milliseconds(settings.learner.recognition.wait_ms), recognizer_.follows()) {
    require(settings.input == "markers" || settings.input == "joints", "input must be 'markers' or 'joints', got '",
            settings.input, "'");
    Start start = start_state(settings);
    const bool on_robot = !settings.robot.name.empty();
    if (settings.input == "markers" || on_robot) {
        model_ = std::make_unique<kinematics::BodyModel>(kinematics::BodyModel::from_urdf_file(settings.model_file));
        model_->couple_spine();  // as Python's readers of the body model do
    }
    if (settings.input == "markers") {
        model_->set_markers(settings.markers);
        if (!on_robot) engine::require_joint_width(*model_, settings.learner);
        for (size_t k = 0; k < settings.markers.size(); ++k)
            marker_index_[settings.markers[k].name] = static_cast<int>(k);
        tracker_ = std::make_unique<engine::MarkerTracker>(*model_, settings.ik);
        observed_ = Eigen::Matrix3Xd::Constant(3, static_cast<Index>(settings.markers.size()), std::nan(""));
        joints_out_.session = settings.session;
        joints_out_.num_joints = model_->joint_count();
        joints_out_.names = model_->joint_names();
        joints_out_.positions.assign(static_cast<size_t>(model_->joint_count()), 0.0);
        joints_out_.base_valid = true;
    }
    if (on_robot) {
        const RobotSettings& r = settings.robot;
        std::ifstream in(r.urdf_file);
        require(in.good(), r.urdf_file, ": cannot read the robot's URDF");
        const std::string urdf((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        robot_model_ = std::make_unique<kinematics::BodyModel>(kinematics::BodyModel::from_urdf(urdf, r.urdf_file));
        kinematics::RetargetMap map = r.map;
        map.velocity_limits = kinematics::joint_velocity_limits(urdf, *robot_model_, r.urdf_file);
        std::vector<int> learned;
        const std::vector<std::string>& names = robot_model_->joint_names();
        for (const auto& name : r.learned_joints) {
            const auto it = std::find(names.begin(), names.end(), name);
            require(it != names.end(), "robot.joints: robot '", r.name, "' has no joint '", name, "'");
            learned.push_back(static_cast<int>(it - names.begin()));
        }
        require(settings.learner.segmentation.input_width == static_cast<int>(learned.size()), "the learner expects "
                "frames of ", settings.learner.segmentation.input_width, " values, robot '", r.name, "' learns ",
                learned.size(), " joints");
        kinematics::Configuration rest = model_->neutral();
        if (!r.human_rest.empty()) {
            require(r.human_rest.size() == 12 + static_cast<size_t>(model_->joint_count()), "robot.human_rest has ",
                    r.human_rest.size() - 12, " joint values, the human body model has ", model_->joint_count());
            for (int k = 0; k < 3; ++k) rest.base.position[k] = r.human_rest[static_cast<size_t>(k)];
            for (int k = 0; k < 9; ++k) rest.base.rotation(k / 3, k % 3) = r.human_rest[3 + static_cast<size_t>(k)];
            for (int j = 0; j < model_->joint_count(); ++j) rest.joints[j] = r.human_rest[12 + static_cast<size_t>(j)];
        }
        robot_ = std::make_unique<engine::RobotTracker>(*model_, *robot_model_, map, r.retarget, std::move(learned),
                                                        r.human_rest.empty() ? nullptr : &rest);
        human_ = model_->neutral();
        robot_out_.session = settings.session;
        robot_out_.num_joints = robot_model_->joint_count();
        robot_out_.names = names;
        robot_out_.positions.assign(names.size(), 0.0);
        robot_out_.base_valid = true;
    }
    if (!settings.joint_names.empty()) {
        const size_t joints = on_robot ? static_cast<size_t>(model_->joint_count())
                                       : static_cast<size_t>(settings.learner.segmentation.input_width);
        require(settings.input == "joints" && settings.joint_names.size() == joints, "joints: ",
                settings.joint_names.size(), " names for ", settings.input, " input of ", joints, " joints");
    }
    engine::SegmentPlacer placer(settings.learner, std::move(start.tree), std::move(start.graph), start.last_primitive,
                                 start.next_segment);
    recognition_out_.session = settings.session;
    learning_ = std::make_unique<LearningThread>(settings.learning, settings.session, channels_, std::move(placer),
                                                 queue_, learning, models_, anomalies.out());
}

EngineNode::~EngineNode() = default;

// -- entry points

void EngineNode::receive_markers(const void* data, std::size_t size) {
    guarded(names::kMarkers, true, [&] {
        if (!decoded(data, size, names::kMarkers, marker_message_, dropped_)) return;
        markers_frame(marker_message_);
    });
}

void EngineNode::receive_joints(const void* data, std::size_t size) {
    guarded(names::kJointsIn, true, [&] {
        if (!decoded(data, size, names::kJointsIn, joint_message_, dropped_)) return;
        joints_frame(joint_message_);
    });
}

void EngineNode::receive_command(const void* data, std::size_t size) {
    ++command_messages_;
    guarded(names::kCommand, false, [&] {
        if (!decoded(data, size, names::kCommand, command_message_, refused_commands_)) return;
        command(command_message_);
    });
}

void EngineNode::on_markers(const primctl_msgs::marker_frame_t& message) {
    guarded(names::kMarkers, true, [&] { markers_frame(message); });
}

void EngineNode::on_joints(const primctl_msgs::joint_frame_t& message) {
    guarded(names::kJointsIn, true, [&] { joints_frame(message); });
}

void EngineNode::on_command(const primctl_msgs::command_t& message) {
    ++command_messages_;
    guarded(names::kCommand, false, [&] { command(message); });
}

// -- the barrier and the counting

// Runs one message's handling behind the exception barrier; a failure before the message was counted counts
// it as a handler error (input) or a refused command.
template <typename Handle>
void EngineNode::guarded(const char* channel, bool input, Handle handle) {
    if (barrier_.run(channel, handle) == Barrier::Outcome::kFailed) {
        if (input) ++handler_errors_;
        else ++refused_commands_;
    }
}

// Counts the current message once (see barrier.hpp).
void EngineNode::count(std::int64_t& counter) {
    ++counter;
    barrier_.mark_counted();
}

template <typename Message>
bool EngineNode::decoded(const void* data, std::size_t size, const char* channel, Message& message,
                         std::int64_t& counter) {
    const wire::Verdict v = wire::decode(data, size, message);
    if (v) return true;
    count(counter);
    anomalies_.report("malformed packet", std::string(channel) + ": " + v.reason);
    return false;
}

bool EngineNode::own_frame(const char* channel, std::int64_t session) {
    if (session == settings_.session || (session == 0 && settings_.accept_outside_frames)) return true;
    count(foreign_);
    anomalies_.report("foreign frame", std::string(channel) + " of session " + std::to_string(session) +
                                           " (this engine: " + std::to_string(settings_.session) + ")");
    return false;
}

bool EngineNode::usable(const char* channel, std::int64_t frame, const std::string& problem) {
    if (problem.empty()) return true;
    count(rejected_);
    clock_.pass_over(frame);  // it arrived: not a lost frame
    anomalies_.report("rejected frame", std::string(channel) + ": " + problem);
    return false;
}

// After `finish` the stream is over: a lab's capture goes on sending when the session is stopped (Ctrl-C), and
// each of its frames reached the finished segmenter, which threw (hundreds of handler errors and "failed"
// frames per stop). They are rejected, said once.
bool EngineNode::before_the_end(const char* channel, std::int64_t frame) {
    if (!finish_requested_) return true;
    count(rejected_);
    if (!told_after_the_end_) {
        told_after_the_end_ = true;
        anomalies_.report("frame after the end", std::string(channel) + ": frame " + std::to_string(frame) +
                                                     " came after the stream ended (finish): it and any later "
                                                     "ones are not learned (counted as rejected)");
    }
    return false;
}

bool EngineNode::in_order(const char* channel, std::int64_t frame) {
    const std::int64_t last = clock_.last();
    const FrameVerdict v = clock_.observe(frame);
    if (v == FrameVerdict::kLate) {
        barrier_.mark_counted();  // in the clock's out_of_order
        anomalies_.report("out of order frame", std::string(channel) + ": frame " + std::to_string(frame) +
                                                    " after " + std::to_string(last));
        return false;
    }
    if (v == FrameVerdict::kInterleaved) {
        barrier_.mark_counted();  // in the clock's out_of_order
        anomalies_.report("interleaved frame", std::string(channel) + ": frame " + std::to_string(frame) +
                                                   " continues another stream than frame " + std::to_string(last) +
                                                   "'s, sent at the same time (two sources on one channel?): "
                                                   "the other source's frames are dropped (counted out of order)");
        return false;
    }
    if (v == FrameVerdict::kRestart) {
        anomalies_.report("stream restart", std::string(channel) + ": frame " + std::to_string(frame) + " after " +
                                                std::to_string(last) + ": a new stream");
        // The old stream's segments end with it (a segment across two streams would have frame numbers from
        // both, its end before its start); the new one is segmented afresh, as a new file is offline.
        if (cutter_.frames() > 0) {
            end_stream(false);
            cutter_.start_stream();
        }
        // Another subject, take or place: the body is found as at first sight, not followed on from the old
        // stream's pose (the IK's warm start, the retargeter's velocity bound).
        if (tracker_ != nullptr) tracker_->restart();
        if (robot_ != nullptr) robot_->restart();
    }
    return true;
}

// Places the stream's last segments: the boundaries the segmenter still held, then the open segment. `wait`:
// for room in the queue (at the end of the session); otherwise a full queue costs them, as any segment.
void EngineNode::end_stream(bool wait) {
    // With `wait`, the frames the recognizer holds back are matched first, once their models are there (at most
    // recognition.wait_ms after their segment's start).
    while (wait && recognizer_.behind()) {
        while (recognizer_.step(cutter_, models_)) publish_recognition();
        if (recognizer_.behind()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    cutter_.finish();
    for (Index boundary : cutter_.boundaries()) close_segment(boundary, wait);
    const Index frames = cutter_.frames();
    if (frames > cutter_.segment_start()) close_segment(frames, wait);
}

// -- frames (the receiving thread's real-time path: nothing here allocates once warmed up)

// Segments one input frame; the source frame number is kept for the learner's input frame exactly when the
// cutter took the frame (also when it threw after taking it). `start`: when the frame's processing (IK
// included) began, for the status' timings.
void EngineNode::step(std::int64_t frame, const double* values, int width, Clock::time_point start) {
    const Index before = cutter_.frames();
    source_frames_.push(frame);
    try {
        cutter_.step(values, width);
    } catch (...) {
        if (cutter_.frames() == before) source_frames_.pop();
        throw;
    }
    for (Index boundary : cutter_.boundaries()) close_segment(boundary, false);
    while (recognizer_.step(cutter_, models_)) publish_recognition();
    const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
    count(frames_);
    step_seconds_ += seconds;
    max_step_seconds_ = std::max(max_step_seconds_, seconds);
}

// Hands the open segment, up to `end`, to the learning thread. A full queue: the segment is not learned (or,
// with `wait`, at the end of the stream, its turn is waited for).
void EngineNode::close_segment(Index end, bool wait) {
    ClosedSegment* slot = queue_.claim();
    while (slot == nullptr && wait) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        slot = queue_.claim();
    }
    if (slot == nullptr) {
        ++unlearned_segments_;
        after_gap_ = true;
        anomalies_.report("segment not learned",
                          "frames " + std::to_string(source_frames_.at(cutter_.segment_start())) + " to " +
                              std::to_string(source_frames_.at(end)) + ": the learning thread is " +
                              std::to_string(queue_.capacity()) + " segments behind");
    } else {
        slot->start = cutter_.segment_start();
        slot->end = end;
        slot->start_frame = source_frames_.at(slot->start);
        slot->end_frame = source_frames_.at(end);
        slot->decided_frame = source_frames_.empty() ? slot->end_frame : source_frames_.newest();
        slot->after_gap = after_gap_;
        slot->rows = cutter_.frames_before(end);
        cutter_.collect(end, slot->data);
        queue_.push();
        models_.hand_over();
        learning_->segment_pushed();
        after_gap_ = false;
    }
    cutter_.close(end);
    // Frames before the segment's end are no longer needed for the mapping, unless the recognizer holds back
    // frames of it, whose reports name them.
    source_frames_.drop_before(std::min(end, recognizer_.reported_from()));
}

void EngineNode::markers_frame(const primctl_msgs::marker_frame_t& msg) {
    require(tracker_ != nullptr, "this engine learns from joint frames (input = joints), not marker frames");
    if (!own_frame(names::kMarkers, msg.session)) return;
    if (!before_the_end(names::kMarkers, msg.frame)) return;
    if (!usable(names::kMarkers, msg.frame, value_problem(msg, &marker_index_))) return;
    if (!in_order(names::kMarkers, msg.frame)) return;
    observed_.setConstant(std::nan(""));
    for (std::int32_t i = 0; i < msg.num_markers; ++i) {
        const auto it = marker_index_.find(msg.names[static_cast<size_t>(i)]);
        if (it == marker_index_.end() || !msg.valid[static_cast<size_t>(i)]) continue;
        const auto& p = msg.positions[static_cast<size_t>(i)];
        // Exactly (0, 0, 0) is a hidden marker, as in a capture file (Vicon DataStream and NatNet give an
        // occluded marker so, and a bridge may leave it flagged valid): its column stays NaN.
        if (p[0] == 0.0f && p[1] == 0.0f && p[2] == 0.0f) continue;
        for (int c = 0; c < 3; ++c) observed_(c, it->second) = p[static_cast<size_t>(c)];
    }
    // Into the model's frame (a hidden marker's NaN stays NaN in its own column).
    if (!settings_.lab_to_model.isIdentity(0.0))
        for (Index k = 0; k < observed_.cols(); ++k)
            observed_.col(k) = (settings_.lab_to_model * observed_.col(k)).eval();
    const auto start = Clock::now();
    const kinematics::IkResult ik = tracker_->track(observed_);
    if (ik.status == kinematics::IkStatus::kTooFewMarkers) ++ik_failures_;
    if (ik.status == kinematics::IkStatus::kPoorFit) ++ik_poor_fits_;
    last_rms_ = ik.rms;
    last_max_error_ = ik.max_error;
    last_worst_marker_ = ik.worst_marker;
    // The pose goes out before segmentation: its latency is the IK's alone.
    if (tracker_->tracking())
        publish_joints(joints_out_, channels_.joints, msg.utime, msg.frame, tracker_->configuration());
    if (robot_ != nullptr) retarget(tracker_->configuration(), msg.utime, msg.frame, tracker_->solved());
    const Vector& frame = robot_ != nullptr ? robot_->frame() : tracker_->frame();
    step(msg.frame, frame.data(), static_cast<int>(frame.size()), start);
}

// The frame's human pose to the robot (when it is known), the robot's pose out at once.
void EngineNode::retarget(const kinematics::Configuration& human, std::int64_t utime, std::int64_t frame,
                          bool solved) {
    if (robot_->track(human, solved) == kinematics::RetargetStatus::kMaxIterations && solved) ++retarget_unconverged_;
    if (robot_->tracking()) publish_joints(robot_out_, channels_.robot, utime, frame, robot_->configuration());
}

// A joint frame of the human body model with its base pose, for an engine on a robot; "" when usable. A frame
// with a NaN value is usable but not solved (an occluded or unknown pose): see human_pose().
std::string EngineNode::human_frame_problem(const primctl_msgs::joint_frame_t& msg) const {
    if (msg.num_joints != model_->joint_count())
        return "a frame of " + std::to_string(msg.num_joints) + " joints, this engine's human body model has " +
               std::to_string(model_->joint_count()) +
               ": an engine on a robot reads the human body's configurations with their base pose, as primctl "
               "replay FILE --robot " + settings_.robot.name + " sends them, not a recording's own joint channels";
    if (!msg.base_valid) return "no base pose (base_valid false): retargeting to the robot needs the body's base";
    const std::string problem = value_problem(msg);
    if (!problem.empty()) return problem;
    const std::string naming = names_problem(msg, settings_.joint_names);
    if (!naming.empty()) return naming;
    const double norm = Eigen::Map<const Eigen::Vector4d>(msg.base_orientation).norm();
    if (norm < 0.5) return "base_orientation has norm " + std::to_string(norm) + ": not a rotation";
    return "";
}

// The human configuration of a usable joint frame; false when a value is NaN.
bool EngineNode::human_pose(const primctl_msgs::joint_frame_t& msg) {
    bool solved = true;
    for (Index j = 0; j < human_.joints.size(); ++j) {
        human_.joints[j] = msg.positions[static_cast<size_t>(j)];
        solved = solved && !std::isnan(human_.joints[j]);
    }
    for (int c = 0; c < 3; ++c) {
        human_.base.position[c] = msg.base_position[c];
        solved = solved && !std::isnan(msg.base_position[c]);
    }
    const Eigen::Quaterniond q(msg.base_orientation[0], msg.base_orientation[1], msg.base_orientation[2],
                               msg.base_orientation[3]);
    solved = solved && !std::isnan(q.w() + q.x() + q.y() + q.z());
    if (solved) human_.base.rotation = q.normalized().toRotationMatrix();
    return solved;
}

void EngineNode::joints_frame(const primctl_msgs::joint_frame_t& msg) {
    require(tracker_ == nullptr, "this engine learns from marker frames (input = markers), not joint frames");
    if (!own_frame(names::kJointsIn, msg.session)) return;
    if (!before_the_end(names::kJointsIn, msg.frame)) return;
    if (robot_ != nullptr) {
        if (!usable(names::kJointsIn, msg.frame, human_frame_problem(msg))) return;
        if (!in_order(names::kJointsIn, msg.frame)) return;
        const auto start = Clock::now();
        retarget(human_, msg.utime, msg.frame, human_pose(msg));
        const Vector& frame = robot_->frame();
        step(msg.frame, frame.data(), static_cast<int>(frame.size()), start);
        return;
    }
    const int width = cutter_.segmenter().settings().input_width;
    std::string problem;
    if (msg.num_joints != width)
        problem = "a frame of " + std::to_string(msg.num_joints) + " joints, this engine's body has " +
                  std::to_string(width);
    else if ((problem = value_problem(msg)).empty())
        problem = names_problem(msg, settings_.joint_names);
    if (!usable(names::kJointsIn, msg.frame, problem)) return;
    if (!in_order(names::kJointsIn, msg.frame)) return;
    step(msg.frame, msg.positions.data(), msg.num_joints, Clock::now());
}

void EngineNode::publish_recognition() {
    const engine::Recognition& r = recognizer_.recognition();
    primctl_msgs::recognition_event_t& msg = recognition_out_;
    msg.utime = now_us();
    msg.start_frame = source_frames_.at(r.start);
    msg.frame = source_frames_.at(r.frame);
    msg.node = r.node;
    msg.probability = r.probability;
    publisher_.publish(channels_.recognition, msg);
}

void EngineNode::publish_joints(primctl_msgs::joint_frame_t& msg, const std::string& channel, std::int64_t utime,
                                std::int64_t frame, const kinematics::Configuration& c) {
    msg.utime = utime;
    msg.frame = frame;
    for (Index j = 0; j < c.joints.size(); ++j) msg.positions[static_cast<size_t>(j)] = c.joints[j];
    for (int i = 0; i < 3; ++i) msg.base_position[i] = c.base.position[i];
    const Eigen::Quaterniond q(c.base.rotation);
    msg.base_orientation[0] = q.w();
    msg.base_orientation[1] = q.x();
    msg.base_orientation[2] = q.y();
    msg.base_orientation[3] = q.z();
    publisher_.publish(channel, msg);
}

// -- commands

void EngineNode::command(const primctl_msgs::command_t& msg) {
    if (msg.session != settings_.session) {
        count(refused_commands_);  // another session's controller
        anomalies_.report("foreign command", "'" + msg.command + "' of session " + std::to_string(msg.session) +
                                                 " (this engine: " + std::to_string(settings_.session) + ")");
        return;
    }
    if (msg.command == names::kShutdown) {
        shutdown_ = true;
    } else if (msg.command == names::kPing) {
        publish_status();
    } else if (msg.command == names::kSnapshot) {
        learning_->request(LearningThread::Request::kSnapshot);
    } else if (msg.command == names::kFinish) {
        // The status says "finished" once the learning thread has placed and published the last segments
        // (poll()); a controller repeating `finish` is told again.
        if (finished_published_) publish_status();
        finish();
    } else if (msg.command == names::kResend) {
        char* end = nullptr;
        errno = 0;
        const long long first = std::strtoll(msg.argument.c_str(), &end, 10);
        if (end == msg.argument.c_str() || *end != '\0' || errno == ERANGE) {
            count(refused_commands_);
            anomalies_.report("refused command", "resend needs a state sequence number, got '" + msg.argument + "'");
        } else {
            learning_->request(LearningThread::Request::kResend, first);
        }
    } else {
        count(refused_commands_);
        anomalies_.report("refused command", "unknown command '" + msg.command + "'");
    }
}

void EngineNode::finish() {
    if (finish_requested_) return;
    finish_requested_ = true;
    end_stream(true);
    learning_->request(LearningThread::Request::kFinish);
}

void EngineNode::poll() {
    if (!finish_requested_ || finished_published_) return;
    if (!learning_->counters().finished) return;
    finished_published_ = true;
    publish_status();
}

void EngineNode::drain() { learning_->drain(); }

// -- status

primctl_msgs::engine_status_t EngineNode::status(const char* state) const {
    const LearningCounters learned = learning_->counters();
    primctl_msgs::engine_status_t s;
    s.utime = now_us();
    s.session = settings_.session;
    s.state = state ? state : learned.finished ? "finished" : "running";
    s.frames = frames_;
    s.invalid_frames = cutter_.invalid_frames();
    s.dropped_messages = dropped_;
    s.foreign_messages = foreign_;
    s.rejected_frames = rejected_;
    s.stream_restarts = clock_.counters().restarts;
    s.handler_errors = handler_errors_;
    // The receiving thread's last failure and the learning thread's.
    s.last_error = barrier_.last_error();
    if (!learned.last_error.empty()) s.last_error += (s.last_error.empty() ? "" : "; ") + learned.last_error;
    if (s.last_error.size() > size_t(primctl_msgs::engine_status_t::MAX_TEXT))
        s.last_error.resize(size_t(primctl_msgs::engine_status_t::MAX_TEXT));
    s.command_messages = command_messages_;
    s.refused_commands = refused_commands_;
    s.out_of_order = clock_.counters().out_of_order;
    s.missing_frames = clock_.counters().missing;
    s.ik_failures = ik_failures_;
    s.ik_poor_fits = ik_poor_fits_;
    s.ik_max_error_mm = 1e3 * last_max_error_;
    s.ik_worst_marker = last_worst_marker_ >= 0 ? settings_.markers[static_cast<size_t>(last_worst_marker_)].name : "";
    s.segments = learned.segments;
    s.nodes = learned.nodes;
    s.kept_segments = learned.kept_segments;
    s.state_sequence = learned.state_sequence;
    s.transitions = learned.transitions;
    s.mean_step_ms = frames_ ? 1e3 * step_seconds_ / double(frames_) : 0.0;
    s.max_step_ms = 1e3 * max_step_seconds_;
    s.ik_rms_mm = 1e3 * last_rms_;
    s.unlearned_segments = unlearned_segments_;
    s.queued_segments = static_cast<std::int32_t>(queue_.size());
    s.learning_errors = learned.learning_errors;
    s.robot = settings_.robot.name;
    s.retarget_unconverged = retarget_unconverged_;
    return s;
}

void EngineNode::publish_status(const char* state) { publisher_.publish(channels_.status, status(state)); }

std::string EngineNode::summary() const {
    const LearningCounters learned = learning_->counters();
    std::ostringstream out;
    out << "frames " << frames_ << ", dropped " << dropped_ << ", foreign " << foreign_ << ", rejected " << rejected_
        << ", out of order " << clock_.counters().out_of_order << ", handler errors " << handler_errors_
        << "; missing " << clock_.counters().missing << ", stream restarts " << clock_.counters().restarts
        << ", invalid " << cutter_.invalid_frames() << ", ik failures " << ik_failures_ << ", ik poor fits "
        << ik_poor_fits_;
    if (robot_ != nullptr)
        out << ", on robot " << settings_.robot.name << " (retargeting unconverged " << retarget_unconverged_ << ")";
    out
        << "; commands " << command_messages_ << " (refused " << refused_commands_ << "); segments "
        << learned.segments << " (not learned: queue full " << unlearned_segments_ << ", failed "
        << learned.learning_errors << "), nodes " << learned.nodes << ", state messages " << learned.state_sequence;
    const ModelExchange::Waits& waits = models_.waits();
    out << "; recognition waited for the learning thread " << waits.count << " times (longest " << std::fixed
        << std::setprecision(1) << waits.longest_ms << " ms, " << waits.cut_short
        << " cut short by recognition.wait_ms or backlog_frames)";
    return out.str();
}

}  // namespace primd
