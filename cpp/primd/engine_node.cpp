#include "engine_node.hpp"

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>

#include "config.hpp"
#include "frame_check.hpp"
#include "primctl/common/error.hpp"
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

Start start_state(const EngineNodeSettings& settings) {
    Start start{clustering::PrimitiveTree(settings.learner.tree), graph::PrimitiveGraph(), -1, 0};
    const std::string& path = settings.state_file;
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
    start.tree = clustering::PrimitiveTree::restore(settings.learner.tree, s.dimension, std::move(s.nodes));
    start.graph = graph::PrimitiveGraph::restore(graph_nodes, s.edges);
    start.last_primitive = s.last_primitive;
    start.next_segment = s.next_segment;
    return start;
}

}  // namespace

Channels::Channels(const std::string& prefix)
    : markers(prefix + names::kMarkers),
      joints_in(prefix + names::kJointsIn),
      joints(prefix + names::kJoints),
      segment(prefix + names::kSegment),
      primitive(prefix + names::kPrimitive),
      transition(prefix + names::kTransition),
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
    // The frame numbering rule's settings: optional keys (FrameClock checks their ranges).
    if (config.has("frames.reorder_tolerance")) s.frames.reorder_tolerance = config.integer("frames.reorder_tolerance");
    if (config.has("frames.max_gap")) s.frames.max_gap = config.integer("frames.max_gap");
    s.learner = learner_settings(config);
    if (s.input == "markers") {
        s.model_file = config.text("model");
        for (const auto& line : config.all("marker")) {
            std::istringstream in(line);
            kinematics::Marker m;
            in >> m.name >> m.link >> m.offset.x() >> m.offset.y() >> m.offset.z() >> m.weight;
            require(!in.fail(), "marker line '", line, "' is not 'name link x y z weight'");
            s.markers.push_back(m);
        }
    }
    s.state_file = config.text("state_file", "");
    return s;
}

EngineNode::EngineNode(const EngineNodeSettings& settings, Publisher& publisher, Anomalies& anomalies)
    : settings_(settings),
      publisher_(publisher),
      anomalies_(anomalies),
      channels_(settings.channel_prefix),
      barrier_(anomalies, size_t(primctl_msgs::engine_status_t::MAX_TEXT)),
      clock_(settings.frames) {
    require(settings.input == "markers" || settings.input == "joints", "input must be 'markers' or 'joints', got '",
            settings.input, "'");
    Start start = start_state(settings);
    if (settings.input == "markers") {
        model_ = std::make_unique<kinematics::BodyModel>(kinematics::BodyModel::from_urdf_file(settings.model_file));
        model_->set_markers(settings.markers);
        for (size_t k = 0; k < settings.markers.size(); ++k) marker_index_[settings.markers[k].name] = static_cast<int>(k);
        markers_ = std::make_unique<engine::MarkerLearner>(*model_, kinematics::IkSettings{}, settings.learner,
                                                           std::move(start.tree), std::move(start.graph),
                                                           start.last_primitive, start.next_segment);
        observed_ = Eigen::Matrix3Xd::Constant(3, static_cast<Index>(settings.markers.size()), std::nan(""));
        joints_out_.session = settings.session;
        joints_out_.num_joints = model_->joint_count();
        joints_out_.names = model_->joint_names();
        joints_out_.positions.assign(static_cast<size_t>(model_->joint_count()), 0.0);
        joints_out_.base_valid = true;
    } else {
        learner_ = std::make_unique<engine::Learner>(settings.learner, std::move(start.tree), std::move(start.graph),
                                                     start.last_primitive, start.next_segment);
    }
    // The controller holds the state it started this engine from (it wrote the file): the deltas leave it out,
    // so the first one after a restart is as small as any (sending the whole start state is large enough to be
    // lost on a busy machine, and then asked for again and again).
    const engine::Learner& l = learner();
    engine::write_snapshot(l.tree(), l.graph(), l.last_primitive(), l.next_segment(), delta_);
}

const engine::Learner& EngineNode::learner() const { return markers_ ? markers_->learner() : *learner_; }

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

bool EngineNode::usable(const char* channel, const std::string& problem) {
    if (problem.empty()) return true;
    count(rejected_);
    anomalies_.report("rejected frame", std::string(channel) + ": " + problem);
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
    if (v == FrameVerdict::kRestart)
        anomalies_.report("stream restart", std::string(channel) + ": frame " + std::to_string(frame) + " after " +
                                                std::to_string(last) + ": a new stream");
    return true;
}

// -- frames

// Steps the learner on one frame; the source frame number is kept for the learner's input frame exactly when
// the learner took the frame (also when it threw after taking it).
template <typename Step>
void EngineNode::step_learner(std::int64_t frame, Step step) {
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

void EngineNode::markers_frame(const primctl_msgs::marker_frame_t& msg) {
    require(markers_ != nullptr, "this engine learns from joint frames (input = joints), not marker frames");
    if (!own_frame(names::kMarkers, msg.session)) return;
    if (!usable(names::kMarkers, value_problem(msg))) return;
    if (!in_order(names::kMarkers, msg.frame)) return;
    observed_.setConstant(std::nan(""));
    for (std::int32_t i = 0; i < msg.num_markers; ++i) {
        const auto it = marker_index_.find(msg.names[static_cast<size_t>(i)]);
        if (it == marker_index_.end() || !msg.valid[static_cast<size_t>(i)]) continue;
        for (int c = 0; c < 3; ++c) observed_(c, it->second) = msg.positions[static_cast<size_t>(i)][static_cast<size_t>(c)];
    }
    engine::MarkerStepResult r;
    step_learner(msg.frame, [&] { r = markers_->step(observed_, output_); });
    if (r.ik.status == kinematics::IkStatus::kTooFewMarkers) ++ik_failures_;
    last_rms_ = r.ik.rms;
    if (markers_->tracking()) publish_joints(msg.utime, msg.frame, markers_->configuration());
    publish(output_);
}

void EngineNode::joints_frame(const primctl_msgs::joint_frame_t& msg) {
    require(learner_ != nullptr, "this engine learns from marker frames (input = markers), not joint frames");
    if (!own_frame(names::kJointsIn, msg.session)) return;
    const int width = learner_->segmenter().settings().input_width;
    if (!usable(names::kJointsIn, msg.num_joints == width ? value_problem(msg)
                                                          : "a frame of " + std::to_string(msg.num_joints) +
                                                                " joints, this engine's body has " +
                                                                std::to_string(width)))
        return;
    if (!in_order(names::kJointsIn, msg.frame)) return;
    step_learner(msg.frame, [&] { learner_->step(msg.positions.data(), msg.num_joints, output_); });
    publish(output_);
}

void EngineNode::publish_joints(std::int64_t utime, std::int64_t frame, const kinematics::Configuration& c) {
    primctl_msgs::joint_frame_t& msg = joints_out_;
    msg.utime = utime;
    msg.frame = frame;
    for (Index j = 0; j < c.joints.size(); ++j) msg.positions[static_cast<size_t>(j)] = c.joints[j];
    for (int i = 0; i < 3; ++i) msg.base_position[i] = c.base.position[i];
    const Eigen::Quaterniond q(c.base.rotation);
    msg.base_orientation[0] = q.w();
    msg.base_orientation[1] = q.x();
    msg.base_orientation[2] = q.y();
    msg.base_orientation[3] = q.z();
    publisher_.publish(channels_.joints, msg);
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
        publish_state(true);
    } else if (msg.command == names::kFinish) {
        finish();
        publish_status();
    } else if (msg.command == names::kResend) {
        char* end = nullptr;
        errno = 0;
        const long long first = std::strtoll(msg.argument.c_str(), &end, 10);
        if (end == msg.argument.c_str() || *end != '\0' || errno == ERANGE) {
            count(refused_commands_);
            anomalies_.report("refused command", "resend needs a state sequence number, got '" + msg.argument + "'");
        } else {
            resend(first);
        }
    } else {
        count(refused_commands_);
        anomalies_.report("refused command", "unknown command '" + msg.command + "'");
    }
}

void EngineNode::finish() {
    if (finished_) return;
    finished_ = true;
    if (markers_) markers_->finish(output_);
    else learner_->finish(output_);
    publish(output_);
}

// -- what goes out

// The source's frame number of the learner's input frame `index` (the source may skip numbers when frames are
// lost on the way, or start again); one past the last frame for the end of the stream.
std::int64_t EngineNode::source_frame(Index index) const {
    const Index offset = index - first_index_;
    if (offset >= 0 && offset < static_cast<Index>(source_frames_.size()))
        return source_frames_[static_cast<size_t>(offset)];
    return source_frames_.empty() ? index : saturating_add(source_frames_.back(), 1);
}

void EngineNode::publish(const engine::LearnerOutput& out) {
    publish_events(out);
    if (!out.events.empty()) publish_state(false);
}

void EngineNode::publish_events(const engine::LearnerOutput& out) {
    for (const engine::Event& e : out.events) {
        if (e.kind == engine::EventKind::kSegment) {
            primctl_msgs::segment_event_t m;
            m.utime = now_us();
            m.session = settings_.session;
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
            publisher_.publish(channels_.segment, m);
        } else if (e.kind == engine::EventKind::kTransition) {
            primctl_msgs::transition_event_t m;
            m.utime = now_us();
            m.session = settings_.session;
            m.from_node = e.from;
            m.to_node = e.to;
            m.count = e.count;
            m.probability = learner().graph().probability(e.from, e.to);
            publisher_.publish(channels_.transition, m);
        } else {
            primctl_msgs::primitive_event_t m;
            m.utime = now_us();
            m.session = settings_.session;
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
void EngineNode::publish_state(bool full) {
    if (full) delta_ = engine::SnapshotDelta{};
    const engine::Learner& l = learner();
    const auto bytes = engine::write_snapshot(l.tree(), l.graph(), l.last_primitive(), l.next_segment(), delta_);
    primctl_msgs::state_t m;
    m.utime = now_us();
    m.session = settings_.session;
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
void EngineNode::resend(std::int64_t first) {
    if (recent_.empty() || first < recent_.front().sequence || first > state_sequence_) {
        publish_state(true);
        return;
    }
    for (const auto& m : recent_)
        if (m.sequence >= first) publisher_.publish(channels_.state, m);
}

// -- status

primctl_msgs::engine_status_t EngineNode::status(const char* state) const {
    primctl_msgs::engine_status_t s;
    s.utime = now_us();
    s.session = settings_.session;
    s.state = state ? state : finished_ ? "finished" : "running";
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
    s.nodes = static_cast<std::int32_t>(learner().tree().nodes().size());
    s.kept_segments = static_cast<std::int32_t>(learner().tree().kept_exemplars());
    s.state_sequence = state_sequence_;
    s.transitions = static_cast<std::int32_t>(learner().graph().edges().size());
    s.mean_step_ms = frames_ ? 1e3 * step_seconds_ / double(frames_) : 0.0;
    s.max_step_ms = 1e3 * max_step_seconds_;
    s.ik_rms_mm = 1e3 * last_rms_;
    return s;
}

void EngineNode::publish_status(const char* state) { publisher_.publish(channels_.status, status(state)); }

std::string EngineNode::summary() const {
    std::ostringstream out;
    out << "frames " << frames_ << ", dropped " << dropped_ << ", foreign " << foreign_ << ", rejected " << rejected_
        << ", out of order " << clock_.counters().out_of_order << ", handler errors " << handler_errors_
        << "; missing " << clock_.counters().missing << ", stream restarts " << clock_.counters().restarts
        << ", invalid " << learner().segmenter().counters().invalid_frames << ", ik failures " << ik_failures_
        << "; commands " << command_messages_ << " (refused " << refused_commands_ << "); segments "
        << learner().next_segment() << ", nodes " << learner().tree().nodes().size() << ", state messages "
        << state_sequence_;
    return out.str();
}

}  // namespace primd
