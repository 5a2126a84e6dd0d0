// The engine node (cpp/primd/engine_node.hpp) without LCM: packets and decoded messages in, a recording
// Publisher out. What each kind of bad input costs, the frame numbering, sessions, resending, the status
// counters and the end of a stream.
#include "engine_node.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <set>
#include <thread>
#include <tuple>

#include "engine/synthetic_stream.hpp"
#include "primctl/kinematics/body_model.hpp"
#include "support/allocation_counter.hpp"
#include "support/biped.hpp"
#include "primd_names.hpp"

using namespace primd;
using primctl::Index;
using primctl::RowMatrix;

namespace {

// Keeps every message the node publishes, by type, with its channel. Both of the node's threads publish into
// it: a test reads it after drain().
class RecordingPublisher final : public Publisher {
public:
    template <typename Message>
    struct Sent {
        std::string channel;
        Message message;
    };
    std::vector<Sent<primctl_msgs::joint_frame_t>> joints;
    std::vector<Sent<primctl_msgs::segment_event_t>> segments;
    std::vector<Sent<primctl_msgs::primitive_event_t>> primitives;
    std::vector<Sent<primctl_msgs::transition_event_t>> transitions;
    std::vector<Sent<primctl_msgs::recognition_event_t>> recognitions;
    std::vector<Sent<primctl_msgs::prediction_event_t>> predictions;
    std::vector<Sent<primctl_msgs::state_t>> states;
    std::vector<Sent<primctl_msgs::engine_status_t>> statuses;

    void publish(const std::string& c, const primctl_msgs::joint_frame_t& m) override { add(joints, c, m); }
    void publish(const std::string& c, const primctl_msgs::segment_event_t& m) override { add(segments, c, m); }
    void publish(const std::string& c, const primctl_msgs::primitive_event_t& m) override { add(primitives, c, m); }
    void publish(const std::string& c, const primctl_msgs::transition_event_t& m) override {
        add(transitions, c, m);
    }
    void publish(const std::string& c, const primctl_msgs::recognition_event_t& m) override {
        add(recognitions, c, m);
    }
    void publish(const std::string& c, const primctl_msgs::prediction_event_t& m) override {
        add(predictions, c, m);
    }
    void publish(const std::string& c, const primctl_msgs::state_t& m) override { add(states, c, m); }
    void publish(const std::string& c, const primctl_msgs::engine_status_t& m) override { add(statuses, c, m); }

private:
    template <typename Message>
    void add(std::vector<Sent<Message>>& to, const std::string& channel, const Message& m) {
        std::lock_guard<std::mutex> lock(mutex_);
        to.push_back({channel, m});
    }
    std::mutex mutex_;
};

constexpr std::int64_t kSession = 7;

EngineNodeSettings joint_settings() {
    EngineNodeSettings s;
    s.input = "joints";
    s.channel_prefix = names::kDefaultPrefix;
    s.session = kSession;
    s.accept_outside_frames = false;
    s.learner = primctl::test_streams::small_learner_settings();
    return s;
}

primctl_msgs::joint_frame_t joint_frame(std::int64_t frame, const double* values, int width = 3,
                                        std::int64_t session = kSession) {
    primctl_msgs::joint_frame_t m;
    m.utime = frame * 1000;
    m.session = session;
    m.frame = frame;
    m.num_joints = width;
    for (int i = 0; i < width; ++i) {
        m.names.push_back("j" + std::to_string(i));
        m.positions.push_back(values[i % 3]);
    }
    m.base_valid = false;
    return m;
}

primctl_msgs::command_t command(const std::string& text, const std::string& argument = "",
                                std::int64_t session = kSession) {
    primctl_msgs::command_t m;
    m.utime = 1;
    m.session = session;
    m.command = text;
    m.argument = argument;
    return m;
}

template <typename Message>
std::vector<std::uint8_t> encoded(const Message& m) {
    std::vector<std::uint8_t> out(static_cast<size_t>(m.getEncodedSize()));
    m.encode(out.data(), 0, static_cast<int>(out.size()));
    return out;
}

// Stderr of the node's anomaly reports goes to a temporary file.
struct Quiet {
    std::FILE* file = std::tmpfile();
    Anomalies anomalies{file};
    ~Quiet() { std::fclose(file); }
};

// The input messages the status accounts for (engine_status_t: each counted once, by its first outcome).
std::int64_t accounted(const primctl_msgs::engine_status_t& s) {
    return s.frames + s.dropped_messages + s.foreign_messages + s.rejected_frames + s.out_of_order + s.handler_errors;
}

}  // namespace

TEST(EngineNode, ChannelsAreThePrefixAndTheSharedNames) {
    const Channels c("LAB2_");
    EXPECT_EQ(c.markers, "LAB2_MARKERS");
    EXPECT_EQ(c.joints_in, "LAB2_JOINTS_IN");
    EXPECT_EQ(c.joints, "LAB2_JOINTS");
    EXPECT_EQ(c.segment, "LAB2_SEGMENT");
    EXPECT_EQ(c.primitive, "LAB2_PRIMITIVE");
    EXPECT_EQ(c.transition, "LAB2_TRANSITION");
    EXPECT_EQ(c.recognition, "LAB2_RECOGNITION");
    EXPECT_EQ(c.prediction, "LAB2_PREDICTION");
    EXPECT_EQ(c.state, "LAB2_STATE");
    EXPECT_EQ(c.status, "LAB2_STATUS");
    EXPECT_EQ(c.command, "LAB2_COMMAND");
}

TEST(EngineNode, MalformedPacketsAreCountedAndDropped) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const double v[3] = {0.1, 0.2, 0.3};
    auto good = encoded(joint_frame(0, v));
    node.receive_joints(good.data(), good.size());
    auto truncated = good;
    truncated.resize(good.size() - 5);
    node.receive_joints(truncated.data(), truncated.size());
    const std::uint8_t garbage[] = {1, 2, 3};
    node.receive_joints(garbage, sizeof garbage);
    auto trailing = good;
    trailing.push_back(0);
    node.receive_joints(trailing.data(), trailing.size());
    node.receive_command(garbage, sizeof garbage);

    const auto s = node.status();
    EXPECT_EQ(s.frames, 1);
    EXPECT_EQ(s.dropped_messages, 3);
    EXPECT_EQ(accounted(s), 4);
    EXPECT_EQ(s.command_messages, 1);
    EXPECT_EQ(s.refused_commands, 1);
    EXPECT_EQ(s.handler_errors, 0);
    EXPECT_EQ(q.anomalies.count("malformed packet"), 4);
}

TEST(EngineNode, LateFramesAreDroppedAndGapsCounted) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const double v[3] = {0.1, 0.2, 0.3};
    for (int f = 0; f < 10; ++f) node.on_joints(joint_frame(f, v));
    node.on_joints(joint_frame(5, v));   // late: dropped
    node.on_joints(joint_frame(9, v));   // repeated: dropped
    node.on_joints(joint_frame(20, v));  // 10 frames lost on the way
    const auto s = node.status();
    EXPECT_EQ(s.frames, 11);
    EXPECT_EQ(s.out_of_order, 2);
    EXPECT_EQ(s.missing_frames, 10);
    EXPECT_EQ(s.stream_restarts, 0);
    EXPECT_EQ(accounted(s), 13);
}

TEST(EngineNode, ARestartedStreamIsUsedAndCountedOnce) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const double v[3] = {0.1, 0.2, 0.3};
    for (int f = 1000; f < 1010; ++f) node.on_joints(joint_frame(f, v));
    for (int f = 0; f < 10; ++f) node.on_joints(joint_frame(f, v));  // a second replay: numbering from 0
    node.on_joints(joint_frame(std::numeric_limits<std::int64_t>::max() - 1, v));
    node.on_joints(joint_frame(3, v));
    const auto s = node.status();
    EXPECT_EQ(s.frames, 22);
    EXPECT_EQ(s.stream_restarts, 3);
    EXPECT_EQ(s.out_of_order, 0);
    EXPECT_EQ(s.missing_frames, 0);
    EXPECT_EQ(q.anomalies.count("stream restart"), 3);
}

TEST(EngineNode, AnotherSessionsFramesAndCommandsAreIgnored) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const double v[3] = {0.1, 0.2, 0.3};
    node.on_joints(joint_frame(0, v, 3, 99));
    node.on_joints(joint_frame(1, v, 3, 0));  // outside any session: this engine learns from its own only
    node.on_joints(joint_frame(2, v));
    node.on_command(command(names::kShutdown, "", 99));
    node.on_command(command(names::kPing, "", 99));
    EXPECT_FALSE(node.shutdown_requested());
    EXPECT_TRUE(out.statuses.empty());
    const auto s = node.status();
    EXPECT_EQ(s.frames, 1);
    EXPECT_EQ(s.foreign_messages, 2);
    EXPECT_EQ(s.refused_commands, 2);
    EXPECT_EQ(s.command_messages, 2);

    // Listening to a lab's stream: session 0 is learned from too.
    EngineNodeSettings any = joint_settings();
    any.accept_outside_frames = true;
    EngineNode listening(any, out, out, q.anomalies);
    listening.on_joints(joint_frame(1, v, 3, 0));
    listening.on_joints(joint_frame(2, v, 3, 99));
    EXPECT_EQ(listening.status().frames, 1);
    EXPECT_EQ(listening.status().foreign_messages, 1);
}

TEST(EngineNode, UnusableFramesAreRejectedAndFailuresCountedAsHandlerErrors) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const double v[3] = {0.1, 0.2, 0.3};
    const double inf[3] = {0.1, std::numeric_limits<double>::infinity(), 0.3};
    const double nan[3] = {0.1, std::nan(""), 0.3};
    node.on_joints(joint_frame(0, v, 4));  // another body
    node.on_joints(joint_frame(1, inf));
    node.on_joints(joint_frame(2, nan));   // an invalid frame for the segmenter: used
    primctl_msgs::marker_frame_t markers;  // this engine has no marker input: its handling throws
    markers.session = kSession;
    node.on_markers(markers);
    const auto s = node.status();
    EXPECT_EQ(s.rejected_frames, 2);
    EXPECT_EQ(s.frames, 1);
    EXPECT_EQ(s.invalid_frames, 1);
    EXPECT_EQ(s.handler_errors, 1);
    EXPECT_NE(s.last_error.find("marker frames"), std::string::npos) << s.last_error;
    EXPECT_EQ(accounted(s), 4);
}

// A rejected frame arrived: the frame after it was counted as following a lost one too (the probe's
// "4579 sent, 4578 processed, 1 lost, 1 rejected").
TEST(EngineNode, ARejectedFrameIsNotAlsoCountedAsLost) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const double v[3] = {0.1, 0.2, 0.3};
    const double inf[3] = {0.1, std::numeric_limits<double>::infinity(), 0.3};
    node.on_joints(joint_frame(10, v));
    node.on_joints(joint_frame(11, inf));
    node.on_joints(joint_frame(12, v));
    node.on_joints(joint_frame(15, v));                  // 13 and 14 were lost
    node.on_joints(joint_frame(9000000000, inf));        // rejected far away: no new stream
    node.on_joints(joint_frame(16, v));
    const auto s = node.status();
    EXPECT_EQ(s.rejected_frames, 2);
    EXPECT_EQ(s.frames, 4);
    EXPECT_EQ(s.missing_frames, 2);
    EXPECT_EQ(s.stream_restarts, 0);
    EXPECT_EQ(s.out_of_order, 0);
}

TEST(EngineNode, SegmentsAreNumberedByTheSourcesFramesAndFollowedByStateDeltas) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::alternating_stream(9, 240, 1);
    // Every other frame is lost on the way: the learner sees consecutive frames, the events the source's
    // numbers.
    for (Index i = 0; i < x.rows(); ++i) node.on_joints(joint_frame(1000 + 2 * i, x.row(i).data()));
    node.on_command(command(names::kFinish));
    node.drain();
    node.poll();  // the status of the finished stream
    ASSERT_GE(out.segments.size(), 4u);
    std::int64_t start = 1000;
    for (const auto& [channel, m] : out.segments) {
        EXPECT_EQ(channel, "PRIMCTL_SEGMENT");
        EXPECT_EQ(m.session, kSession);
        EXPECT_EQ(m.start_frame, start);
        EXPECT_EQ(m.start_frame % 2, 0);
        EXPECT_GT(m.end_frame, m.start_frame);
        EXPECT_GE(m.decided_frame, m.end_frame - 2);
        start = m.end_frame;
    }
    EXPECT_EQ(start, 1000 + 2 * (x.rows() - 1) + 1);  // one past the last frame
    // One delta per segment, numbered from 1.
    ASSERT_FALSE(out.states.empty());
    for (size_t k = 0; k < out.states.size(); ++k) {
        EXPECT_EQ(out.states[k].channel, "PRIMCTL_STATE");
        EXPECT_EQ(out.states[k].message.sequence, std::int64_t(k + 1));
        EXPECT_FALSE(out.states[k].message.full);
    }
    EXPECT_FALSE(out.primitives.empty());
    const auto s = node.status();
    EXPECT_EQ(s.segments, std::int64_t(out.segments.size()));
    EXPECT_EQ(s.state_sequence, std::int64_t(out.states.size()));
    EXPECT_EQ(s.missing_frames, x.rows() - 1);
    ASSERT_FALSE(out.statuses.empty());
    EXPECT_EQ(out.statuses.back().message.state, "finished");
    EXPECT_EQ(out.statuses.back().message.state_sequence, std::int64_t(out.states.size()));
}

// A segment is [start, end) of the source's frames: the last frame number int64 has, 2^63 - 1, cannot lie in one
// (its end saturated at 2^63 - 1 and left that frame out). Such a frame is refused, said and counted; the frames
// before it are every segment's, up to one past the last one used.
TEST(EngineNode, TheLastFrameNumberOfInt64IsRefusedTheFramesBeforeItAreSegmented) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::alternating_stream(9, 240, 1);
    const std::int64_t last = std::numeric_limits<std::int64_t>::max();
    const std::int64_t first = last - (x.rows() - 1);
    for (Index i = 0; i < x.rows(); ++i) node.on_joints(joint_frame(first + i, x.row(i).data()));
    node.on_command(command(names::kFinish));
    node.drain();
    ASSERT_GE(out.segments.size(), 4u);
    std::int64_t start = first, covered = 0;
    for (const auto& [channel, m] : out.segments) {
        EXPECT_EQ(m.start_frame, start);
        EXPECT_GT(m.end_frame, m.start_frame);
        covered += m.end_frame - m.start_frame;
        start = m.end_frame;
    }
    EXPECT_EQ(start, last);  // one past frame 2^63 - 2, the last one used
    const auto s = node.status();
    EXPECT_EQ(covered, s.frames);  // every frame used is in a segment
    EXPECT_EQ(s.frames, x.rows() - 1);
    EXPECT_EQ(s.rejected_frames, 1);
    EXPECT_EQ(q.anomalies.count("rejected frame"), 1);
    EXPECT_EQ(accounted(s), x.rows());
    std::rewind(q.file);
    std::string said(4096, '\0');
    said.resize(std::fread(said.data(), 1, said.size(), q.file));
    EXPECT_NE(said.find("rejected frame: JOINTS_IN: frame = 9223372036854775807 is the largest int64"),
              std::string::npos) << said;
}

// A second replay into a listening session starts its numbering again: its segment across the two streams had
// frame numbers from both, its end before its start (a knowledge base holding it is refused as damaged).
TEST(EngineNode, NoSegmentSpansAStreamRestart) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::alternating_stream(9, 240, 1);
    for (int pass = 0; pass < 2; ++pass)
        for (Index i = 0; i < x.rows(); ++i) node.on_joints(joint_frame(5000 * (1 - pass) + i, x.row(i).data()));
    node.on_command(command(names::kFinish));
    node.drain();
    ASSERT_GE(out.segments.size(), 8u);
    const std::int64_t first_stream_end = 5000 + x.rows();
    bool first_stream = true;
    std::int64_t start = 5000;
    for (const auto& [channel, m] : out.segments) {
        EXPECT_LT(m.start_frame, m.end_frame);
        if (first_stream && m.end_frame == first_stream_end) {
            first_stream = false;  // the first stream's last segment ends with it; the second starts at 0
            EXPECT_EQ(m.start_frame, start);
            start = 0;
            continue;
        }
        EXPECT_EQ(m.start_frame, start);
        start = m.end_frame;
    }
    EXPECT_FALSE(first_stream) << "no segment ended where the first stream did";
    EXPECT_EQ(start, x.rows());  // one past the second stream's last frame
    EXPECT_EQ(node.status().stream_restarts, 1);
    EXPECT_EQ(node.status().frames, 2 * x.rows());
}

TEST(EngineNode, ResendRepeatsKeptStatesAndSendsAFullSnapshotForOlderOnes) {
    Quiet q;
    RecordingPublisher out;
    EngineNodeSettings settings = joint_settings();
    settings.learning.recent_states = 3;
    EngineNode node(settings, out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::alternating_stream(9, 240, 1);
    for (Index i = 0; i < x.rows(); ++i) node.on_joints(joint_frame(i, x.row(i).data()));
    node.finish();
    node.drain();
    const auto sent = out.states;
    const auto n = static_cast<std::int64_t>(sent.size());
    ASSERT_GE(n, 4);

    out.states.clear();
    node.on_command(command(names::kResend, std::to_string(n - 1)));  // kept: sent again as they were
    node.drain();
    ASSERT_EQ(out.states.size(), 2u);
    EXPECT_EQ(out.states[0].message.sequence, n - 1);
    EXPECT_EQ(out.states[1].message.sequence, n);
    EXPECT_EQ(out.states[0].message.data, sent[size_t(n - 2)].message.data);
    EXPECT_EQ(out.states[1].message.data, sent[size_t(n - 1)].message.data);

    out.states.clear();
    node.on_command(command(names::kResend, "1"));  // no longer kept: the whole state, numbered on
    node.drain();
    ASSERT_EQ(out.states.size(), 1u);
    EXPECT_TRUE(out.states[0].message.full);
    EXPECT_EQ(out.states[0].message.sequence, n + 1);
    // The full snapshot holds what the deltas held together.
    primctl::engine::SnapshotFollower deltas, full;
    primctl::engine::State from_deltas;
    for (const auto& [_, m] : sent) from_deltas = deltas.read(m.data.data(), m.data.size());
    const auto whole = full.read(out.states[0].message.data.data(), out.states[0].message.data.size());
    EXPECT_EQ(whole.next_segment, from_deltas.next_segment);
    EXPECT_EQ(whole.last_primitive, from_deltas.last_primitive);
    EXPECT_EQ(std::int32_t(whole.nodes.size()), node.status().nodes);
    EXPECT_EQ(full.exemplars_held(), deltas.exemplars_held());

    node.on_command(command(names::kResend, "12x"));  // refused
    node.on_command(command(names::kResend, std::to_string(n + 5)));  // ahead of what was sent: full
    node.drain();
    EXPECT_EQ(out.states.size(), 2u);
    EXPECT_TRUE(out.states[1].message.full);
    EXPECT_EQ(node.status().refused_commands, 1);
}

// Recognition while moving, on the receiving thread: the learning thread hands the recognizer its models,
// the node publishes what it recognizes during the segments (not every frame), and after each segment placed
// in a primitive the learning thread publishes the prediction of the next one.
TEST(EngineNode, KnownPrimitivesAreRecognizedWhileTheirSegmentsGoOnAndNoneBefore) {
    Quiet q;
    RecordingPublisher out;
    // Told once per segment: each movement repeats its period all through its block, and telling repetitions
    // again (the default) is Learner.RepetitionsAreToldAgainAtMostOncePerGap's.
    EngineNodeSettings settings = joint_settings();
    settings.learner.recognition.again_after = 0;
    EngineNode node(settings, out, out, q.anomalies);
    const int block = 240;
    const RowMatrix x = primctl::test_streams::distinct_stream(24, block, 5);
    // Frames numbered 500 on; the learner keeps up block by block (as at real time), so that the models of a
    // placement reach the recognizer by the next segment.
    const std::int64_t first = 500;
    for (Index i = 0; i < x.rows(); ++i) {
        node.on_joints(joint_frame(first + i, x.row(i).data()));
        if ((i + 1) % block == 0) node.drain();
    }
    node.on_command(command(names::kFinish));
    node.drain();
    // The first primitive formed from a segment decided at some frame: nothing is recognized until then.
    ASSERT_FALSE(out.primitives.empty());
    const std::int64_t formed_by = out.primitives.front().message.segment;
    std::int64_t known_from = -1;
    std::map<std::int64_t, std::pair<std::int64_t, std::int64_t>> segments;  // end -> (start, node)
    for (const auto& [channel, m] : out.segments) {
        if (m.segment == formed_by) known_from = m.decided_frame;
        segments[m.end_frame] = {m.start_frame, m.node};
    }
    ASSERT_GE(known_from, first);
    std::set<int> formed;
    for (const auto& [channel, m] : out.primitives)
        if (m.kind == primctl_msgs::primitive_event_t::FORMED) formed.insert(m.node);
    ASSERT_GE(out.recognitions.size(), 12u);
    std::map<std::int64_t, int> per_segment;
    int known = 0, right = 0;
    std::map<int, std::map<int, Index>> frames_of;  // node -> movement -> frames recognized in it
    for (const auto& [channel, m] : out.recognitions) {
        EXPECT_EQ(channel, "PRIMCTL_RECOGNITION");
        EXPECT_EQ(m.session, kSession);
        EXPECT_GT(m.frame, known_from);
        EXPECT_LE(m.start_frame, m.frame);
        EXPECT_GE(m.probability, primctl::engine::RecognitionSettings{}.report_probability);
        EXPECT_LE(m.probability, 1.0 + 1e-12);
        const auto segment = segments.upper_bound(m.frame);  // the segment it was told in
        ASSERT_NE(segment, segments.end());
        // The open segment when it was told began there or before (a boundary decided later may lie between).
        EXPECT_LE(m.start_frame, segment->second.first);
        EXPECT_TRUE(std::any_of(out.segments.begin(), out.segments.end(),
                                [&](const auto& sent) { return sent.message.start_frame == m.start_frame; }));
        ++per_segment[segment->second.first];
        EXPECT_TRUE(formed.count(m.node)) << m.node;
        ++known;
        ++frames_of[m.node][primctl::test_streams::movement_at(m.frame - first, block)];
    }
    for (const auto& [start, count] : per_segment) EXPECT_LE(count, 3) << "the segment from " << start;
    // Each node is told mostly during one movement.
    for (const auto& [n, by_movement] : frames_of) {
        Index most = 0;
        for (const auto& [movement, count] : by_movement) most = std::max(most, count);
        right += static_cast<int>(most);
    }
    EXPECT_GE(known, 10);
    EXPECT_GE(right, 0.8 * known) << right << " of " << known;
    // A prediction after each segment placed in a primitive, from it.
    std::map<std::int64_t, int> placed;
    for (const auto& [channel, m] : out.segments)
        if (m.learned && m.node > 0) placed[m.segment] = m.node;
    ASSERT_FALSE(placed.empty());
    ASSERT_EQ(out.predictions.size(), placed.size());
    for (const auto& [channel, m] : out.predictions) {
        EXPECT_EQ(channel, "PRIMCTL_PREDICTION");
        EXPECT_EQ(m.session, kSession);
        ASSERT_TRUE(placed.count(m.segment));
        EXPECT_EQ(m.from_node, placed[m.segment]);
        ASSERT_LE(m.num_next, primctl::engine::kPredictedPrimitives);
        ASSERT_EQ(m.next_nodes.size(), size_t(m.num_next));
        ASSERT_EQ(m.probabilities.size(), size_t(m.num_next));
        for (int k = 1; k < m.num_next; ++k) EXPECT_GE(m.probabilities[k - 1], m.probabilities[k]);
    }
}

namespace {
// What the node tells while moving, and its closing line, when the learning thread places segment n only three
// input frames after segment n + `behind` closed (by a gate, not by timing: late as it is live, by
// milliseconds, or a segment behind), and what the offline learner, which places each segment at once, tells.
struct ToldLiveAndOffline {
    std::vector<std::tuple<Index, Index, int, double>> live, offline;  // start, frame, node, probability
    std::string summary;
    Index releases = 0;
};

ToldLiveAndOffline told_live_and_offline(EngineNodeSettings settings, std::int64_t behind,
                                         Index skip_every = 0) {
    Quiet q;
    RecordingPublisher out;
    std::mutex mutex;
    std::condition_variable changed;
    std::int64_t arrived = 0, released = 0;
    settings.learning.before_placement = [&](const ClosedSegment&) {
        std::unique_lock<std::mutex> lock(mutex);
        const std::int64_t n = ++arrived;
        changed.notify_all();
        changed.wait(lock, [&] { return released >= n; });
    };
    // Until the learning thread has placed the released segments and come to the next (the input is not paced).
    auto reached = [&](std::int64_t segment) {
        std::unique_lock<std::mutex> lock(mutex);
        changed.wait(lock, [&] { return arrived >= segment; });
    };
    auto release = [&](std::int64_t through) {
        {
            std::lock_guard<std::mutex> lock(mutex);
            released = through;
        }
        changed.notify_all();
    };
    const RowMatrix x = primctl::test_streams::distinct_stream(24, 240, 5);
    // The source's frame numbers: from 500, one in skip_every left out (frames lost or rejected on the way).
    auto number = [&](Index i) -> std::int64_t { return 500 + i + (skip_every > 0 ? i / skip_every : 0); };
    ToldLiveAndOffline told;
    {
        EngineNode node(settings, out, out, q.anomalies);
        std::int64_t handed = 0;
        Index closed_at = -1;
        for (Index i = 0; i < x.rows(); ++i) {
            node.on_joints(joint_frame(number(i), x.row(i).data()));
            if (node.segments_handed() > handed) {
                handed = node.segments_handed();
                if (closed_at < 0) closed_at = i;
            }
            // Three input frames later (a processed frame is four).
            if (closed_at >= 0 && i >= closed_at + 3) {
                release(handed - behind);
                if (behind == 0) node.drain();  // placed, and waited for
                else reached(handed - behind + 1);
                closed_at = -1;
                ++told.releases;
            }
        }
        release(std::numeric_limits<std::int64_t>::max());
        node.on_command(command(names::kFinish));
        node.drain();
        told.summary = node.summary();
    }
    primctl::engine::Learner learner(settings.learner);
    primctl::engine::LearnerOutput events;
    for (Index i = 0; i < x.rows(); ++i) {
        learner.step(x.row(i).data(), 3, events);
        for (const auto& e : events.events)
            if (e.kind == primctl::engine::EventKind::kRecognizing)
                told.offline.emplace_back(number(e.start), number(e.frame), e.node, e.probability);
    }
    for (const auto& [channel, m] : out.recognitions)
        told.live.emplace_back(m.start_frame, m.frame, m.node, m.probability);
    return told;
}

// primd's closing line: how often the recognizer waited, and how many waits were cut short.
std::pair<long long, long long> waits_in(const std::string& summary) {
    const std::string said = "recognition waited for the learning thread ", cut = " ms, ";
    const size_t at = summary.find(said);
    if (at == std::string::npos) return {-1, -1};
    const size_t short_at = summary.find(cut, at);
    const bool worded = short_at != std::string::npos &&
                        summary.find(" cut short by recognition.wait_ms", short_at) != std::string::npos;
    if (!worded) return {-1, -1};
    return {std::stoll(summary.substr(at + said.size())), std::stoll(summary.substr(short_at + cut.size()))};
}
}  // namespace

TEST(EngineNode, WhatIsToldWhileMovingIsWhatLearningOfflineTellsAlthoughTheLearningThreadIsLate) {
    // At each segment's start the recognizer waits for the segments before it to be placed and then matches
    // the frames that came meanwhile, so the node tells what the offline learner tells. (Taking the snapshot at
    // the segment's start, it followed the tree without the segment just closed, and told other primitives,
    // later.)
    EngineNodeSettings settings = joint_settings();
    settings.learner.recognition.wait_ms = 60000;  // a loaded test machine must not decide this test
    const ToldLiveAndOffline told = told_live_and_offline(settings, 0);
    const auto [waits, cut_short] = waits_in(told.summary);
    EXPECT_GE(waits, 15) << told.summary;
    EXPECT_EQ(cut_short, 0) << told.summary;
    EXPECT_GE(told.releases, 15);
    ASSERT_GE(told.offline.size(), 10u);
    EXPECT_EQ(told.live, told.offline);
}

TEST(EngineNode, WhatIsToldWhileMovingIsWhatLearningOfflineTellsAlthoughASegmentClosesWhileWaiting) {
    // The learning thread places each segment only after the next one closed (a group's training slower than a
    // segment, a replay faster than real time): the recognizer waits for it through the whole segment, whose
    // frames it holds back until its models are there. (Taking the frames from the cutter, it lost the segment's
    // frames when the segment closed, and told its motion late or not at all.)
    EngineNodeSettings settings = joint_settings();
    settings.learner.recognition.wait_ms = 60000;
    const ToldLiveAndOffline told = told_live_and_offline(settings, 1);
    const auto [waits, cut_short] = waits_in(told.summary);
    EXPECT_GE(waits, 15) << told.summary;
    EXPECT_EQ(cut_short, 0) << told.summary;
    ASSERT_GE(told.offline.size(), 10u);
    EXPECT_EQ(told.live, told.offline);
}

TEST(EngineNode, OnlyTheSnapshotsTheRecognizerMayStillAskForAreHeld) {
    // One snapshot is stored per placement; those below the segment the recognizer matches are freed: after a
    // stream of dozens of segments, learned as they close (as live at real time), the one in use and the newest
    // at most. (A recognizer behind, holding frames of many segments back, may still ask for each of theirs.)
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::distinct_stream(24, 240, 5);
    std::int64_t handed = 0;
    for (Index i = 0; i < x.rows(); ++i) {
        node.on_joints(joint_frame(500 + i, x.row(i).data()));
        if (node.segments_handed() > handed) {
            handed = node.segments_handed();
            node.drain();
        }
    }
    node.drain();
    ASSERT_GE(node.segments_handed(), 20);
    EXPECT_GE(out.recognitions.size(), 10u);
    EXPECT_GE(node.snapshots_held(), 1u);
    EXPECT_LE(node.snapshots_held(), 2u);
}

TEST(EngineNode, TheFramesOfASegmentHeldBackAreToldByTheSourcesFrameNumbers) {
    // A source whose numbers have gaps (frames lost on the way): the reports of a segment held back past its
    // close name the source's frames. (The node dropped the segment's frame numbers at its close, and told
    // its reports by numbers guessed one apart: start 526 for 496.)
    EngineNodeSettings settings = joint_settings();
    settings.learner.recognition.wait_ms = 60000;
    const ToldLiveAndOffline told = told_live_and_offline(settings, 1, 7);
    ASSERT_GE(told.offline.size(), 10u);
    EXPECT_EQ(told.live, told.offline);
}

TEST(EngineNode, ALearningThreadFurtherBehindThanTheBacklogCostsTheEqualityNotTheNotices) {
    // Held back, at most backlog_frames processed frames wait for their models: with 8 (a quarter of a second)
    // and a learning thread a segment behind, the waits are cut short, the newest snapshot taken, and the
    // primitives are still told.
    EngineNodeSettings settings = joint_settings();
    settings.learner.recognition.wait_ms = 60000;
    settings.learner.recognition.backlog_frames = 8;
    const ToldLiveAndOffline told = told_live_and_offline(settings, 1);
    const auto [waits, cut_short] = waits_in(told.summary);
    EXPECT_GE(cut_short, 10) << told.summary;
    EXPECT_LE(cut_short, waits) << told.summary;
    EXPECT_GE(told.live.size(), told.offline.size() / 2);
}

TEST(EngineNode, AStreamSlowerThanTheProcessingRateIsToldLiveAsOffline) {
    // 25 Hz processed at 30 (an input frame completing one or two processed frames), the learning thread a
    // segment behind: the node tells what the offline learner tells, by the source's frame numbers.
    EngineNodeSettings settings = joint_settings();
    settings.learner.recognition.wait_ms = 60000;
    settings.learner.segmentation.downsample = 25.0 / 30.0;
    const ToldLiveAndOffline told = told_live_and_offline(settings, 1, 7);
    const auto [waits, cut_short] = waits_in(told.summary);
    EXPECT_GE(waits, 15) << told.summary;
    EXPECT_EQ(cut_short, 0) << told.summary;
    ASSERT_GE(told.offline.size(), 10u);
    EXPECT_EQ(told.live, told.offline);
}

TEST(EngineNode, NothingIsRecognizedBeforeThereIsAPrimitive) {
    // A tree that forms no group (max_nodes: the root only): nothing is recognized, nothing predicted.
    Quiet q;
    RecordingPublisher out;
    EngineNodeSettings settings = joint_settings();
    settings.learner.tree.max_nodes = 1;
    EngineNode node(settings, out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::distinct_stream(12, 240, 6);
    for (Index i = 0; i < x.rows(); ++i) node.on_joints(joint_frame(i, x.row(i).data()));
    node.on_command(command(names::kFinish));
    node.drain();
    ASSERT_GE(out.segments.size(), 8u);
    EXPECT_TRUE(out.primitives.empty());
    EXPECT_TRUE(out.recognitions.empty());
    EXPECT_TRUE(out.predictions.empty());
}

// A lab's capture goes on streaming when its session is stopped (Ctrl-C: the controller sends `finish`): every
// later frame reached the finished segmenter, which threw, so that each stop printed handler errors and
// counted hundreds of frames as failed (1980 in one stop of a listening session).
TEST(EngineNode, FramesAfterTheEndOfTheStreamAreRejectedAndSaidOnce) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::alternating_stream(6, 240, 2);
    for (Index i = 0; i < x.rows(); ++i) node.on_joints(joint_frame(i, x.row(i).data()));
    node.on_command(command(names::kFinish));
    node.drain();
    node.poll();
    const size_t segments = out.segments.size();
    for (Index i = 0; i < 500; ++i) node.on_joints(joint_frame(x.rows() + i, x.row(i % x.rows()).data()));
    node.drain();
    const auto s = node.status();
    EXPECT_EQ(s.handler_errors, 0);
    EXPECT_EQ(s.rejected_frames, 500);
    EXPECT_EQ(s.frames, x.rows());
    EXPECT_EQ(s.last_error, "");
    EXPECT_EQ(s.state, "finished");
    EXPECT_EQ(accounted(s), x.rows() + 500);
    EXPECT_EQ(out.segments.size(), segments);  // nothing more learned
    std::fflush(q.file);
    std::rewind(q.file);
    std::string said;
    char buffer[512];
    while (std::fgets(buffer, sizeof buffer, q.file)) said += buffer;
    EXPECT_EQ(std::count(said.begin(), said.end(), '\n'), 1) << said;
    EXPECT_NE(said.find("after the stream ended"), std::string::npos) << said;
}

TEST(EngineNode, FinishPlacesTheLastSegmentOnceAndShutdownIsOnlyAFlag) {
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::alternating_stream(6, 240, 2);
    for (Index i = 0; i < x.rows(); ++i) node.on_joints(joint_frame(i, x.row(i).data()));
    node.drain();
    const size_t before = out.segments.size();
    node.on_command(command(names::kFinish));
    EXPECT_TRUE(node.finish_requested());
    node.drain();
    node.poll();
    EXPECT_EQ(out.statuses.back().message.state, "finished");
    EXPECT_GT(out.segments.size(), before);
    EXPECT_EQ(out.segments.back().message.end_frame, x.rows());
    const size_t segments = out.segments.size();
    const size_t statuses = out.statuses.size();
    node.on_command(command(names::kFinish));  // a second finish (the controller repeats it) changes nothing
    node.drain();
    EXPECT_EQ(out.segments.size(), segments);
    EXPECT_EQ(out.statuses.size(), statuses + 1);  // but is answered
    EXPECT_EQ(out.statuses.back().message.state, "finished");

    node.on_joints(joint_frame(x.rows(), x.row(0).data()));  // after the end: rejected, not learned
    EXPECT_EQ(node.status().rejected_frames, 1);
    EXPECT_EQ(node.status().handler_errors, 0);
    node.on_command(command(names::kPing));
    EXPECT_EQ(out.statuses.back().message.state, "finished");
    EXPECT_EQ(accounted(out.statuses.back().message), x.rows() + 1);

    EXPECT_FALSE(node.shutdown_requested());
    node.on_command(command(names::kShutdown));
    EXPECT_TRUE(node.shutdown_requested());
    node.on_command(command("reboot"));
    const auto s = node.status("stopped");
    EXPECT_EQ(s.state, "stopped");
    EXPECT_EQ(s.command_messages, 5);
    EXPECT_EQ(s.refused_commands, 1);
    EXPECT_EQ(q.anomalies.count("refused command"), 1);
}

namespace {

// Holds the learning thread before each placement until opened (a learner that cannot keep up).
class Gate {
public:
    void wait() {
        std::unique_lock<std::mutex> lock(mutex_);
        ++waiting_;
        changed_.notify_all();
        changed_.wait(lock, [&] { return open_; });
    }
    void open() {
        std::lock_guard<std::mutex> lock(mutex_);
        open_ = true;
        changed_.notify_all();
    }
    // Until the learning thread waits at the gate for the n-th time.
    void until_waiting(int n) {
        std::unique_lock<std::mutex> lock(mutex_);
        changed_.wait(lock, [&] { return waiting_ >= n; });
    }

private:
    std::mutex mutex_;
    std::condition_variable changed_;
    bool open_ = false;
    int waiting_ = 0;
};

}  // namespace

TEST(EngineNode, AFullQueueCostsSegmentsNotFramesAndNothingElse) {
    // The same stream twice: once with a learner that keeps up, once with one held until the stream is over
    // and a queue of two segments.
    const RowMatrix x = primctl::test_streams::alternating_stream(18, 240, 1);
    Quiet q;
    RecordingPublisher fast_out;
    EngineNode fast(joint_settings(), fast_out, fast_out, q.anomalies);
    for (Index i = 0; i < x.rows(); ++i) fast.on_joints(joint_frame(i, x.row(i).data()));
    fast.drain();
    const auto during = static_cast<std::int64_t>(fast_out.segments.size());  // closed by the stream's frames
    fast.finish();
    fast.drain();
    const auto at_end = static_cast<std::int64_t>(fast_out.segments.size()) - during;  // closed by finish
    ASSERT_GE(during, 8);
    ASSERT_GE(at_end, 1);

    Gate gate;
    EngineNodeSettings settings = joint_settings();
    settings.queue_segments = 2;
    settings.learning.before_placement = [&](const ClosedSegment&) { gate.wait(); };
    RecordingPublisher out;
    EngineNode node(settings, out, out, q.anomalies);
    const auto begin = std::chrono::steady_clock::now();
    for (Index i = 0; i < x.rows(); ++i) node.on_joints(joint_frame(i, x.row(i).data()));
    // The receiving thread went through the whole stream while the learner was held: it never waited.
    EXPECT_LT(std::chrono::steady_clock::now() - begin, std::chrono::seconds(20));
    gate.until_waiting(1);
    auto s = node.status();
    EXPECT_EQ(s.frames, x.rows());
    EXPECT_EQ(accounted(s), x.rows());
    EXPECT_EQ(s.segments, 0);
    EXPECT_EQ(s.queued_segments, 2);  // the one held at the gate is still in its slot
    // Of the segments closed so far two are queued, the others are not learned.
    EXPECT_EQ(s.unlearned_segments, during - 2);
    EXPECT_EQ(q.anomalies.count("segment not learned"), during - 2);

    gate.open();
    node.finish();  // the last segment waits for room: nothing is dropped at the end
    node.drain();
    node.poll();
    s = node.status();
    EXPECT_EQ(s.state, "finished");
    EXPECT_EQ(s.segments, 2 + at_end);
    EXPECT_EQ(s.unlearned_segments, during - 2);
    EXPECT_EQ(s.learning_errors, 0);
    EXPECT_EQ(s.queued_segments, 0);
    ASSERT_EQ(std::int64_t(out.segments.size()), 2 + at_end);
    // Numbered on without holes, each with its own frames: the first two as the fast learner's, the last ones
    // as its last ones.
    for (size_t k = 0; k < out.segments.size(); ++k) EXPECT_EQ(out.segments[k].message.segment, std::int64_t(k));
    for (size_t k = 0; k < 2; ++k) {
        EXPECT_EQ(out.segments[k].message.start_frame, fast_out.segments[k].message.start_frame);
        EXPECT_EQ(out.segments[k].message.end_frame, fast_out.segments[k].message.end_frame);
    }
    for (std::int64_t k = 0; k < at_end; ++k) {
        const auto& mine = out.segments[size_t(2 + k)].message;
        const auto& theirs = fast_out.segments[size_t(during + k)].message;
        EXPECT_EQ(mine.start_frame, theirs.start_frame);
        EXPECT_EQ(mine.end_frame, theirs.end_frame);
    }
    EXPECT_EQ(out.segments.back().message.end_frame, x.rows());
    // The state deltas are whole and in order: a follower reads every one.
    primctl::engine::SnapshotFollower follower;
    primctl::engine::State state;
    for (size_t k = 0; k < out.states.size(); ++k) {
        EXPECT_EQ(out.states[k].message.sequence, std::int64_t(k + 1));
        state = follower.read(out.states[k].message.data.data(), out.states[k].message.data.size());
    }
    EXPECT_EQ(state.next_segment, 2 + at_end);
    EXPECT_EQ(s.state_sequence, std::int64_t(out.states.size()));
}

TEST(EngineNode, TheStatusAlwaysAddsUpWhileTheLearnerWorks) {
    // Statuses taken while the learning thread places segments: every input message counted once, the
    // learning thread's figures never ahead of each other (state messages <= segments placed).
    Quiet q;
    RecordingPublisher out;
    EngineNode node(joint_settings(), out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::alternating_stream(18, 240, 3);
    const std::uint8_t garbage[] = {9, 9, 9};
    std::int64_t sent = 0;
    for (Index i = 0; i < x.rows(); ++i) {
        node.on_joints(joint_frame(i, x.row(i).data()));
        ++sent;
        if (i % 97 == 0) {
            node.receive_joints(garbage, sizeof garbage);
            node.on_joints(joint_frame(i, x.row(i).data()));  // repeated: late
            sent += 2;
        }
        if (i % 50 == 0) {
            const auto s = node.status();
            EXPECT_EQ(accounted(s), sent);
            EXPECT_LE(s.state_sequence, s.segments);
            EXPECT_GE(s.queued_segments, 0);
        }
    }
    node.finish();
    node.drain();
    const auto s = node.status();
    EXPECT_EQ(accounted(s), sent);
    EXPECT_EQ(s.segments, std::int64_t(out.segments.size()));
    EXPECT_EQ(s.state_sequence, std::int64_t(out.states.size()));
}

namespace {

// Counts what the node publishes and keeps nothing: publishing costs the real-time path no allocation here.
class CountingPublisher final : public Publisher {
public:
    std::atomic<long> joints{0}, recognitions{0}, others{0};
    std::string joints_channel;  // of the last joint frame (the receiving thread's)
    void publish(const std::string& c, const primctl_msgs::joint_frame_t&) override {
        ++joints;
        joints_channel = c;
    }
    void publish(const std::string&, const primctl_msgs::segment_event_t&) override { ++others; }
    void publish(const std::string&, const primctl_msgs::primitive_event_t&) override { ++others; }
    void publish(const std::string&, const primctl_msgs::transition_event_t&) override { ++others; }
    void publish(const std::string&, const primctl_msgs::recognition_event_t&) override { ++recognitions; }
    void publish(const std::string&, const primctl_msgs::prediction_event_t&) override { ++others; }
    void publish(const std::string&, const primctl_msgs::state_t&) override { ++others; }
    void publish(const std::string&, const primctl_msgs::engine_status_t&) override { ++others; }
};

// What feeding packets[warm..] allocates, after packets[..warm] warmed the node up; `receive` takes one packet.
template <typename Receive>
primctl::test::Allocations allocations_after_warm_up(const std::vector<std::vector<std::uint8_t>>& packets,
                                                     size_t warm, Receive receive) {
    for (size_t i = 0; i < warm; ++i) receive(packets[i]);
    primctl::test::AllocationCounter counter;
    for (size_t i = warm; i < packets.size(); ++i) receive(packets[i]);
    return counter.seen();
}

// The shipped body with two markers on each of 17 links (34, the default set's size), as in the IK tests.
EngineNodeSettings marker_settings(primctl::kinematics::BodyModel& model) {
    EngineNodeSettings s;
    s.input = "markers";
    s.channel_prefix = names::kDefaultPrefix;
    s.session = kSession;
    s.model_file = std::string(PRIMCTL_MODELS_DIR) + "/cmu86.urdf";
    const char* links[] = {"root", "lowerback", "thorax", "head", "lhumerus", "lradius", "lhand", "rhumerus",
                           "rradius", "rhand", "lfemur", "ltibia", "lfoot", "rfemur", "rtibia", "rfoot", "ltoes"};
    int k = 0;
    for (const char* link : links)
        for (int side = -1; side <= 1; side += 2)
            s.markers.push_back(
                {"M" + std::to_string(k++), link, Eigen::Vector3d(0.04 * side, 0.05, 0.03 * side), 1.0});
    model = primctl::kinematics::BodyModel::from_urdf_file(s.model_file);
    model.set_markers(s.markers);
    s.learner = primctl::test_streams::small_learner_settings();
    s.learner.segmentation.input_width = model.joint_count();
    return s;
}

// Encoded marker frames of the body moving through `frames` poses (three movements taking turns, like the
// joint streams), each marker flagged valid.
std::vector<std::vector<std::uint8_t>> marker_packets(const primctl::kinematics::BodyModel& model, Index frames) {
    primctl::kinematics::ForwardKinematics fk(model);
    const RowMatrix x = primctl::test_streams::alternating_stream(int(frames / 240) + 1, 240, 5);
    std::vector<std::vector<std::uint8_t>> out;
    primctl::kinematics::Configuration c = model.neutral();
    c.base.position = Eigen::Vector3d(0.1, 0.9, 0.2);
    for (Index f = 0; f < frames; ++f) {
        for (int j = 0; j < model.joint_count(); ++j)
            c.joints[j] = std::clamp(0.3 * x(f, j % 3), model.lower_limits()[j], model.upper_limits()[j]);
        fk.compute(c);
        primctl_msgs::marker_frame_t m;
        m.utime = f * 5000;
        m.session = kSession;
        m.frame = f;
        m.num_markers = static_cast<std::int32_t>(model.markers().size());
        for (Index i = 0; i < fk.markers().cols(); ++i) {
            m.names.push_back(model.markers()[size_t(i)].name);
            m.positions.push_back({float(fk.markers()(0, i)), float(fk.markers()(1, i)), float(fk.markers()(2, i))});
            m.valid.push_back(1);
        }
        out.push_back(encoded(m));
    }
    return out;
}

}  // namespace

namespace {
// What the receiving thread allocates for joint frames once warmed up, the stream resampled by `downsample`.
void expect_no_allocation_once_warmed_up(double downsample) {
    // Joint frames: decoding, checks, numbering, segmentation, recognition and handing closed segments over, on this
    // (the receiving) thread; the counter counts this thread's allocations only, not the learning thread's.
    // A queue the learner cannot fall behind (this thread feeds frames as fast as it can, and a full queue's
    // report of the segment it could not take is text, allocated): the path measured is the normal one.
    Quiet q;
    CountingPublisher out;
    EngineNodeSettings settings = joint_settings();
    settings.queue_segments = 1000;
    settings.learner.segmentation.downsample = downsample;
    EngineNode node(settings, out, out, q.anomalies);
    const RowMatrix x = primctl::test_streams::alternating_stream(30, 240, 4);
    std::vector<std::vector<std::uint8_t>> packets;
    for (Index i = 0; i < x.rows(); ++i) packets.push_back(encoded(joint_frame(i, x.row(i).data())));
    const size_t warm = 3000;
    for (size_t i = 0; i < warm; ++i) node.receive_joints(packets[i].data(), packets[i].size());
    node.drain();  // the recognizer has models by now
    primctl::test::Allocations seen;
    std::int64_t closed_before = 0;
    const long recognized_before = out.recognitions.load();
    {
        closed_before = node.status().unlearned_segments;  // (outside the count: the status allocates)
        primctl::test::AllocationCounter counter;
        for (size_t i = warm; i < packets.size(); ++i) node.receive_joints(packets[i].data(), packets[i].size());
        seen = counter.seen();
    }
    node.drain();
    const auto s = node.status();
    EXPECT_EQ(s.frames, x.rows());
    EXPECT_EQ(s.unlearned_segments, closed_before);
    EXPECT_GE(s.segments, 10);  // segments were closed (and handed over) while counting
    EXPECT_GT(out.recognitions.load(), recognized_before);  // and motions recognized
    EXPECT_EQ(seen.count, 0u) << seen.total << " bytes in " << seen.count << " allocations, the largest "
                              << seen.largest;
}
}  // namespace

TEST(EngineNode, TheRealTimePathAllocatesNothingOnceWarmedUp) { expect_no_allocation_once_warmed_up(1.0); }

TEST(EngineNode, TheRealTimePathAllocatesNothingOnceWarmedUpForAStreamSlowerThanTheProcessingRate) {
    // 25 Hz processed at 30: an input frame completes one or two processed frames, in room allocated once.
    expect_no_allocation_once_warmed_up(25.0 / 30.0);
}

TEST(EngineNode, TheMarkerPathAllocatesNothingOnceWarmedUpAndPublishesEveryPose) {
    // Marker frames: the same plus matching names, IK and the joint frame going out.
    primctl::kinematics::BodyModel model = primctl::kinematics::BodyModel::from_urdf_file(
        std::string(PRIMCTL_MODELS_DIR) + "/cmu86.urdf");
    EngineNodeSettings settings = marker_settings(model);
    settings.queue_segments = 1000;  // as above
    Quiet q;
    CountingPublisher out;
    EngineNode node(settings, out, out, q.anomalies);
    const auto packets = marker_packets(model, 4000);
    const primctl::test::Allocations seen = allocations_after_warm_up(
        packets, 1000, [&](const std::vector<std::uint8_t>& p) { node.receive_markers(p.data(), p.size()); });
    node.drain();
    const auto s = node.status();
    EXPECT_EQ(s.frames, Index(packets.size()));
    EXPECT_EQ(s.ik_failures, 0);
    EXPECT_EQ(out.joints.load(), long(packets.size()));
    EXPECT_LT(s.ik_rms_mm, 5.0) << s.ik_poor_fits << " poor fits, last worst " << s.ik_worst_marker << " "
                                << s.ik_max_error_mm;
    EXPECT_EQ(seen.count, 0u) << seen.total << " bytes in " << seen.count << " allocations, the largest "
                              << seen.largest;
}

// Marker frames of marker_packets with `change(frame number, message)` applied to each.
template <typename Change>
std::vector<std::vector<std::uint8_t>> changed_marker_packets(const primctl::kinematics::BodyModel& model,
                                                              Index frames, Change change) {
    std::vector<std::vector<std::uint8_t>> out;
    for (const auto& packet : marker_packets(model, frames)) {
        primctl_msgs::marker_frame_t m;
        m.decode(packet.data(), 0, int(packet.size()));
        change(Index(out.size()), m);
        out.push_back(encoded(m));
    }
    return out;
}

TEST(EngineNode, AMarkerSentValidAtTheOriginIsOccludedAsACaptureFileGapIs) {
    // A bridge that passes a hidden marker on as the SDK gives it, (0, 0, 0), without clearing its valid flag
    // (Vicon DataStream and NatNet report occluded markers so): the IK pulled the body's knee and ankle to the
    // lab's origin, every such frame a poor fit, and the segments learned from the pose it made. The C3D reader
    // takes an exact (0, 0, 0) as a gap; the engine takes it as hidden too.
    primctl::kinematics::BodyModel model;
    EngineNodeSettings settings = marker_settings(model);
    settings.queue_segments = 1000;
    const auto status = [&](bool flagged_hidden) {
        Quiet q;
        CountingPublisher out;
        EngineNode node(settings, out, out, q.anomalies);
        const auto packets = changed_marker_packets(model, 1200, [&](Index f, primctl_msgs::marker_frame_t& m) {
            if (f < 300 || f >= 900) return;
            for (int i = 20; i < 24; ++i) {  // ltibia's and lfoot's
                m.positions[size_t(i)] = {0.0f, 0.0f, 0.0f};
                m.valid[size_t(i)] = !flagged_hidden;
            }
        });
        for (const auto& p : packets) node.receive_markers(p.data(), p.size());
        node.drain();
        return node.status();
    };
    const auto zeros = status(false), hidden = status(true);
    EXPECT_EQ(zeros.frames, 1200);
    EXPECT_EQ(zeros.ik_failures, 0);
    EXPECT_EQ(zeros.ik_poor_fits, hidden.ik_poor_fits) << "last worst " << zeros.ik_worst_marker << " "
                                                       << zeros.ik_max_error_mm << " mm";
    EXPECT_EQ(zeros.ik_rms_mm, hidden.ik_rms_mm);
    EXPECT_EQ(zeros.segments, hidden.segments);
    EXPECT_LT(zeros.ik_poor_fits, 300);
}

TEST(EngineNode, AMarkerNotInTheSetIsNotReadSoItsValueRejectsNoFrame) {
    // A stream also carries points the body's set does not name (an unlabelled marker, a wand, another
    // subject's): one of them beyond MAX_ABS_POSITION (a tracker's lost point) rejected every frame although the
    // engine never reads it. Only the set's markers are checked; one of those out of range still rejects its frame.
    primctl::kinematics::BodyModel model;
    EngineNodeSettings settings = marker_settings(model);
    settings.queue_segments = 1000;
    Quiet q;
    CountingPublisher out;
    EngineNode node(settings, out, out, q.anomalies);
    const auto packets = changed_marker_packets(model, 600, [](Index f, primctl_msgs::marker_frame_t& m) {
        m.names.push_back("Unlabeled 1");
        m.positions.push_back({3e38f, 0.0f, 0.0f});
        m.valid.push_back(1);
        ++m.num_markers;
        if (f == 500) m.positions[3] = {0.0f, 2e4f, 0.0f};  // one of the set's
    });
    for (const auto& p : packets) node.receive_markers(p.data(), p.size());
    node.drain();
    const auto s = node.status();
    EXPECT_EQ(s.rejected_frames, 1);
    EXPECT_EQ(s.frames, Index(packets.size()) - 1);
    std::rewind(q.file);
    std::string said(4096, '\0');
    said.resize(std::fread(said.data(), 1, said.size(), q.file));
    EXPECT_NE(said.find("rejected frame: MARKERS: marker 3 ('M3')"), std::string::npos) << said;
    EXPECT_EQ(said.find("Unlabeled"), std::string::npos) << said;
}

// A new stream (another source, a second replay numbered from 0 again, a counter that jumped far ahead) is
// another subject or another take: its first frame is placed as at first sight. The tracker went on
// warm-starting from the last stream's pose, the body of the new stream solved from a pose turned half a turn
// away and two metres off. Each new stream's poses are the ones an engine that saw only it publishes.
TEST(EngineNode, ANewMarkerStreamIsTrackedAsAtFirstSightNotFromTheLastStreamsPose) {
    primctl::kinematics::BodyModel model;
    EngineNodeSettings settings = marker_settings(model);
    settings.queue_segments = 1000;
    const Index frames = 240;
    // The second stream: the same motion with the body turned about the vertical and moved, numbered from `first`.
    const auto second_stream = [&](std::int64_t first) {
        return changed_marker_packets(model, frames, [&](Index f, primctl_msgs::marker_frame_t& m) {
            m.frame = first + f;
            for (auto& p : m.positions) p = {-p[0] + 2.0f, p[1], -p[2] + 1.0f};
        });
    };
    const auto poses = [&](const std::vector<std::vector<std::vector<std::uint8_t>>>& streams) {
        Quiet q;
        RecordingPublisher out;
        EngineNode node(settings, out, out, q.anomalies);
        for (const auto& stream : streams)
            for (const auto& p : stream) node.receive_markers(p.data(), p.size());
        node.drain();
        EXPECT_EQ(node.status().stream_restarts, std::int64_t(streams.size()) - 1);
        std::vector<std::vector<double>> last;
        for (size_t k = out.joints.size() - size_t(frames); k < out.joints.size(); ++k)
            last.push_back(out.joints[k].message.positions);
        return last;
    };
    const auto first_stream = marker_packets(model, frames);
    for (const std::int64_t first : {std::int64_t(0), std::int64_t(frames) + 50000}) {
        SCOPED_TRACE(first == 0 ? "numbered from 0 again" : "far ahead");
        const auto alone = poses({second_stream(first)});
        const auto after = poses({first_stream, second_stream(first)});
        ASSERT_EQ(alone.size(), after.size());
        for (size_t f = 0; f < alone.size(); ++f) {
            double largest = 0;
            for (size_t j = 0; j < alone[f].size(); ++j)
                largest = std::max(largest, std::abs(alone[f][j] - after[f][j]));
            ASSERT_LT(largest, 1e-9) << "frame " << f << " of the second stream";
        }
    }
}

// An engine on a robot (primctl start --robot): the biped of the retargeter's tests as both the human body and,
// scaled, the robot, their URDFs in files as primd reads them.
namespace {

std::string written(const std::string& name, const std::string& text) {
    // One file per process: ctest runs these tests at once (-j), each in its own process, and a file another
    // one is rewriting may be read half written.
    const std::string path = ::testing::TempDir() + std::to_string(::getpid()) + "_" + name;
    std::ofstream(path) << text;
    return path;
}

EngineNodeSettings robot_settings(const primctl::kinematics::BodyModel& robot) {
    EngineNodeSettings s;
    s.input = "joints";
    s.channel_prefix = names::kDefaultPrefix;
    s.session = kSession;
    s.model_file = written("engine_node_human.urdf", primctl::test::biped_urdf(1.0, 3.0, 10.0));
    s.robot.name = "biped";
    s.robot.urdf_file = written("engine_node_robot.urdf", primctl::test::biped_urdf(0.7, 1.2, 4.0));
    s.robot.map = primctl::test::biped_map(robot, 0.08 * 0.7);
    s.robot.learned_joints = {"lknee", "rknee", "lhip_y", "rhip_y", "lelbow", "relbow"};
    s.robot.retarget = primctl::test::settings_at(120);
    s.learner = primctl::test_streams::small_learner_settings();
    s.learner.segmentation.input_width = 6;
    s.queue_segments = 1000;
    return s;
}

// Joint frames of the human body with its base pose, swaying.
std::vector<std::vector<std::uint8_t>> human_packets(const primctl::kinematics::BodyModel& human, Index frames,
                                                     bool base_valid = true) {
    const RowMatrix x = primctl::test_streams::alternating_stream(int(frames / 240) + 1, 240, 5);
    std::vector<std::vector<std::uint8_t>> out;
    for (Index f = 0; f < frames; ++f) {
        primctl_msgs::joint_frame_t m;
        m.utime = f * 8333;
        m.session = kSession;
        m.frame = f;
        m.num_joints = human.joint_count();
        m.names = human.joint_names();
        for (int j = 0; j < human.joint_count(); ++j) m.positions.push_back(0.4 * x(f, j % 3));
        m.base_position[0] = 0.1 * x(f, 0);
        m.base_position[1] = 0.0;
        m.base_position[2] = 1.0;
        m.base_orientation[0] = 1.0;
        m.base_valid = base_valid;
        out.push_back(encoded(m));
    }
    return out;
}

}  // namespace

TEST(EngineNode, OnARobotEachFrameIsRetargetedPublishedAndLearnedWithoutAllocating) {
    const auto human = primctl::kinematics::BodyModel::from_urdf(primctl::test::biped_urdf(1.0, 3.0, 10.0), "human");
    const auto robot = primctl::kinematics::BodyModel::from_urdf(primctl::test::biped_urdf(0.7, 1.2, 4.0), "robot");
    const EngineNodeSettings settings = robot_settings(robot);
    Quiet q;
    CountingPublisher out;
    EngineNode node(settings, out, out, q.anomalies);
    const auto packets = human_packets(human, 3000);
    const primctl::test::Allocations seen = allocations_after_warm_up(
        packets, 1000, [&](const std::vector<std::uint8_t>& p) { node.receive_joints(p.data(), p.size()); });
    node.finish();
    node.drain();
    const auto s = node.status();
    EXPECT_EQ(s.frames, Index(packets.size()));
    EXPECT_EQ(s.rejected_frames, 0);
    EXPECT_EQ(s.robot, "biped");
    EXPECT_GT(s.segments, 3);  // the robot's joints sway as the human's: segments are cut
    EXPECT_EQ(out.joints.load(), long(packets.size()));
    EXPECT_EQ(out.joints_channel, std::string(names::kDefaultPrefix) + names::kRobot);
    EXPECT_EQ(seen.count, 0u) << seen.total << " bytes in " << seen.count << " allocations, the largest "
                              << seen.largest;
}

// On a robot the retargeter bounds each joint's motion by its velocity limit from the last frame: after a new
// stream began (another replay from frame 0) the robot crept from the last stream's pose to the new one over
// many frames, each published and learned. Its first frame is solved from the robot's rest as at the start.
TEST(EngineNode, OnARobotANewStreamIsRetargetedAsAtTheStartNotFromTheLastStreamsPose) {
    const auto human = primctl::kinematics::BodyModel::from_urdf(primctl::test::biped_urdf(1.0, 3.0, 10.0), "human");
    const auto robot = primctl::kinematics::BodyModel::from_urdf(primctl::test::biped_urdf(0.7, 1.2, 4.0), "robot");
    const EngineNodeSettings settings = robot_settings(robot);
    const Index frames = 240;
    std::vector<std::vector<std::uint8_t>> second;  // the body bent the other way, numbered from 0 again
    for (const auto& packet : human_packets(human, frames)) {
        primctl_msgs::joint_frame_t m;
        m.decode(packet.data(), 0, int(packet.size()));
        for (auto& q : m.positions) q = 0.6 - q;
        second.push_back(encoded(m));
    }
    const auto poses = [&](bool after_another) {
        Quiet q;
        RecordingPublisher out;
        EngineNode node(settings, out, out, q.anomalies);
        if (after_another)
            for (const auto& p : human_packets(human, frames)) node.receive_joints(p.data(), p.size());
        for (const auto& p : second) node.receive_joints(p.data(), p.size());
        node.drain();
        EXPECT_EQ(node.status().stream_restarts, after_another ? 1 : 0);
        std::vector<std::vector<double>> last;
        for (size_t k = out.joints.size() - size_t(frames); k < out.joints.size(); ++k)
            last.push_back(out.joints[k].message.positions);
        return last;
    };
    const auto alone = poses(false), after = poses(true);
    ASSERT_EQ(alone.size(), after.size());
    for (size_t f = 0; f < alone.size(); ++f) {
        double largest = 0;
        for (size_t j = 0; j < alone[f].size(); ++j) largest = std::max(largest, std::abs(alone[f][j] - after[f][j]));
        ASSERT_LT(largest, 1e-9) << "frame " << f << " of the second stream";
    }
}

// Joint frames name their joints: a frame of the stream's width whose joints are named otherwise, or come in
// another order (another lab's skeleton, a bridge sending them sorted), was learned value by value as the
// layout the knowledge base records, silently.
TEST(EngineNode, AJointFrameWhoseJointsAreNamedOrOrderedOtherwiseIsRejected) {
    std::FILE* file = std::tmpfile();
    {
        Anomalies anomalies(file);
        RecordingPublisher out;
        EngineNodeSettings settings = joint_settings();
        settings.joint_names = {"j0", "j1", "j2"};
        EngineNode node(settings, out, out, anomalies);
        const double v[3] = {0.1, 0.2, 0.3};
        node.on_joints(joint_frame(0, v));
        auto swapped = joint_frame(1, v);
        std::swap(swapped.names[0], swapped.names[1]);
        node.on_joints(swapped);
        auto renamed = joint_frame(2, v);
        renamed.names[2] = "lfemur.rx";
        node.on_joints(renamed);
        node.on_joints(joint_frame(3, v));
        const auto s = node.status();
        EXPECT_EQ(s.rejected_frames, 2);
        EXPECT_EQ(s.frames, 2);
        EXPECT_EQ(s.missing_frames, 0);
        EXPECT_EQ(accounted(s), 4);
    }
    std::rewind(file);
    std::string said(4096, '\0');
    said.resize(std::fread(said.data(), 1, said.size(), file));
    std::fclose(file);
    EXPECT_NE(said.find("joint 0 is named 'j1', where this engine's stream has 'j0'"), std::string::npos) << said;
    EXPECT_NE(said.find("joint 2 is named 'lfemur.rx', where this engine's stream has 'j2'"), std::string::npos)
        << said;
}

TEST(EngineNode, OnARobotAJointFrameWithoutTheBaseOrOfAnotherBodyIsRejected) {
    const auto human = primctl::kinematics::BodyModel::from_urdf(primctl::test::biped_urdf(1.0, 3.0, 10.0), "human");
    const auto robot = primctl::kinematics::BodyModel::from_urdf(primctl::test::biped_urdf(0.7, 1.2, 4.0), "robot");
    std::FILE* file = std::tmpfile();
    {
        Anomalies anomalies(file);
        CountingPublisher out;
        EngineNode node(robot_settings(robot), out, out, anomalies);
        const auto without_base = human_packets(human, 3, false);
        for (const auto& p : without_base) node.receive_joints(p.data(), p.size());
        primctl_msgs::joint_frame_t other;
        other.session = kSession;
        other.frame = 10;
        other.num_joints = 6;  // the learner's width, not the human body's
        other.names.assign(6, "j");
        other.positions.assign(6, 0.0);
        node.on_joints(other);
        const auto s = node.status();
        EXPECT_EQ(s.rejected_frames, 4);
        EXPECT_EQ(s.frames, 0);
        EXPECT_EQ(out.joints.load(), 0);
    }
    std::rewind(file);
    std::string said(4096, '\0');
    said.resize(std::fread(said.data(), 1, said.size(), file));
    std::fclose(file);
    EXPECT_NE(said.find("no base pose (base_valid false)"), std::string::npos) << said;
    EXPECT_NE(said.find("a frame of 6 joints, this engine's human body model has"), std::string::npos) << said;
    // What to send instead (a bridge sending a recording's channels, as --joints-like lays them out, was told the
    // path of a temporary URDF of the controller's, gone with the session).
    EXPECT_NE(said.find("as primctl replay FILE --robot biped sends them, not a recording's own joint channels"),
              std::string::npos) << said;
    EXPECT_EQ(said.find("engine_node_human.urdf"), std::string::npos) << said;
}

TEST(EngineNode, OnARobotAJointItCannotLearnIsRefusedByName) {
    const auto robot = primctl::kinematics::BodyModel::from_urdf(primctl::test::biped_urdf(0.7, 1.2, 4.0), "robot");
    EngineNodeSettings settings = robot_settings(robot);
    settings.robot.learned_joints[2] = "tail";
    Quiet q;
    CountingPublisher out;
    try {
        EngineNode node(settings, out, out, q.anomalies);
        FAIL() << "a joint the robot does not have was accepted";
    } catch (const primctl::Error& e) {
        EXPECT_NE(std::string(e.what()).find("robot.joints: robot 'biped' has no joint 'tail'"), std::string::npos)
            << e.what();
    }
}
