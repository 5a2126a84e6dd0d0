#pragma once
// The learning pipeline of one stream: segmentation -> primitive tree -> primitive graph, in two halves that
// the live engine (primd) runs on two threads (SegmentCutter: real time; SegmentPlacer: learning) and the
// Learner runs together, synchronously: one step() per input frame, events as the segmenter's decisions become
// final (the offline `primctl learn` and the Python bindings).
#include <algorithm>
#include <string>
#include <vector>

#include "primctl/clustering/primitive_tree.hpp"
#include "primctl/engine/recognizer.hpp"
#include "primctl/graph/primitive_graph.hpp"
#include "primctl/segmentation/segmenter.hpp"

namespace primctl::engine {

struct LearnerSettings {  // each field's meaning and range: its table below
    segmentation::SegmenterSettings segmentation;
    clustering::TreeSettings tree;
    RecognitionSettings recognition;
    int max_segment_frames = 900;
};

PRIMCTL_SETTINGS_TABLE(LearnerSettings, "learner",
    PRIMCTL_SETTING(segmentation, "the segmenter's settings: the [segmentation] table"),
    PRIMCTL_SETTING(tree, "the primitive tree's settings: the [tree] table"),
    PRIMCTL_SETTING(recognition, "recognition while moving: the [recognition] table"),
    PRIMCTL_SETTING(max_segment_frames, {2, 1000000},  // 1000 s at 1 kHz
                    "processed frames kept for one segment (30 s at 30 Hz); older ones dropped"))

enum class EventKind {
    kSegment,           // a segment ended and was placed: start, end, node, distance, recognized
    kPrimitiveFormed,   // node, parent
    kRecognized,        // node, distance
    kTransition,        // from, to, count: primitive `to` followed `from`; count == 1 is a new transition
    kRecognizing,       // while moving: primitive `node` has `probability`, as of input frame `frame`, in the
                        // open segment from input frame `start` (recognizer.hpp)
    kPrediction         // after a segment placed in primitive `node`: the likeliest next ones, `next`
};

struct Event {
    EventKind kind = EventKind::kSegment;
    Index segment = -1;      // segment number in this learner (0, 1, ...)
    Index start = 0;         // input frames [start, end)
    Index end = 0;
    Index decided = -1;      // kSegment, offline (Learner): the input frame whose arrival made it final
    int node = 0;
    int parent = -1;
    double distance = 0;
    bool recognized = false;
    bool learned = false;    // kSegment: false when too short to learn from
    int from = -1;
    int to = -1;
    Index count = 0;
    std::vector<Index> members;  // kPrimitiveFormed: the segments the new group was formed from
    Index frame = -1;            // kRecognizing
    double probability = 0;      // kRecognizing
    std::vector<graph::Successor> next;  // kPrediction, most likely first
};

// Primitives a prediction names, at most.
constexpr int kPredictedPrimitives = 3;

struct LearnerOutput {
    std::vector<Event> events;
};

// The real-time half of the pipeline: segmentation, and the processed frames of the open segment, kept in a
// ring of max_segment_frames rows, and as many more as the segmenter holds back before its first decisions
// (the segments of a movement between a still start and a long stand), allocated once (nothing is allocated
// per frame once the segmenter's own buffers have grown). A boundary closes the open segment: its frames are
// copied out (collect) and dropped (close). The live engine runs this on its receiving thread and hands closed
// segments to a learning thread.
class SegmentCutter {
public:
    explicit SegmentCutter(const LearnerSettings& settings);

    // One input frame; the boundaries it made final are in boundaries() until the next call.
    segmentation::StepStatus step(const double* frame, int width);
    // End of stream: the remaining boundaries are in boundaries(). The cutter accepts no more frames, until
    // start_stream().
    void finish();
    // After finish() and the last segment's close(): a new stream (a source whose frame numbering started
    // again) is segmented afresh, so that no segment spans two streams; input frames keep counting on.
    // Allocates (a new segmenter): streams restart rarely.
    void start_stream();
    const std::vector<Index>& boundaries() const { return output_.boundaries; }
    // Input frames taken so far, over every stream, and those the segmenter could not use.
    Index frames() const { return offset_ + segmenter_.counters().frames; }
    Index invalid_frames() const { return invalid_before_ + segmenter_.counters().invalid_frames; }

    // The open segment runs from input frame segment_start() on; its processed frames before input frame
    // `end` (the newest max_segment_frames of them): how many, and a copy into the first rows of `rows`
    // (at least that many rows, width() columns).
    Index frames_before(Index end) const;
    void collect(Index end, Eigen::Ref<RowMatrix> rows) const;
    // Closes the open segment at `end`: its frames are dropped, the next segment starts there.
    void close(Index end);
    Index segment_start() const { return segment_start_; }
    // The open segment's kept processed frames, oldest first: how many, the i-th (width() values), its input
    // frame (the first with a share in its block; upsampling, the one at or before it, which two processed
    // frames may share) and the input frame that completed its block, and the first one numbered `number` or
    // later (kept() if none): processed frames are numbered as the cutter keeps them, on over every stream.
    Index kept() const { return kept_; }
    const double* kept_frame(Index i) const { return ring_.row((oldest_ + i) % ring_.rows()).data(); }
    Index kept_source(Index i) const { return ring_sources_[static_cast<size_t>((oldest_ + i) % ring_.rows())]; }
    Index kept_completed(Index i) const {
        return ring_completed_[static_cast<size_t>((oldest_ + i) % ring_.rows())];
    }
    Index kept_number(Index i) const { return appended_ - kept_ + i; }
    Index first_kept_numbered(Index number) const { return std::clamp<Index>(number - kept_number(0), 0, kept_); }

    int width() const { return segmenter_.preprocessor().output_width(); }
    int capacity() const { return static_cast<int>(ring_.rows()); }
    const segmentation::Segmenter& segmenter() const { return segmenter_; }

private:
    // The open segment's kept processed frames before input frame `end`, all of them.
    Index kept_before(Index end) const;

    segmentation::Segmenter segmenter_;
    segmentation::SegmenterOutput output_;
    Index max_segment_frames_;         // the newest processed frames of a segment it is placed with
    RowMatrix ring_;                   // capacity x width, the open segment's processed frames
    std::vector<Index> ring_sources_;  // the input frame of each
    std::vector<Index> ring_completed_;  // the input frame that completed each one's block
    Index oldest_ = 0;                 // ring position of the oldest kept frame
    Index kept_ = 0;
    Index appended_ = 0;               // processed frames kept so far, over every stream
    Index segment_start_ = 0;
    Index offset_ = 0;                 // input frames of the streams before this one (segmenter_ counts its own)
    Index invalid_before_ = 0;
};

// The learning half: the primitive tree and graph, fed closed segments in order. Segments are numbered as
// they are placed.
class SegmentPlacer {
public:
    SegmentPlacer(const LearnerSettings& settings, clustering::PrimitiveTree tree, graph::PrimitiveGraph graph,
                  int last_primitive, Index first_segment);

    // Places the segment of input frames [start, end) with its processed frames; appends its events to
    // output (a segment placed in a primitive: the prediction of the next one last). Throws (the tree refuses
    // non-finite data) before anything changed.
    void place(Index start, Index end, const RowMatrix& data, LearnerOutput& output);
    // The leaves the recognizer follows: a new snapshot after each placement that changed them (null while
    // the tree has none).
    const std::shared_ptr<const RecognitionModels>& recognition_models() const { return recognition_models_; }
    // A segment between the last placed one and the next was not learned: the next one does not follow the
    // last primitive (no transition is counted across it).
    void break_chain() { last_primitive_ = -1; }

    const clustering::PrimitiveTree& tree() const { return tree_; }
    const graph::PrimitiveGraph& graph() const { return graph_; }
    int last_primitive() const { return last_primitive_; }
    Index next_segment() const { return next_segment_; }

private:
    void update_recognition_models();

    RecognitionSettings recognition_;
    clustering::PrimitiveTree tree_;
    graph::PrimitiveGraph graph_;
    int last_primitive_ = -1;
    Index next_segment_ = 0;
    std::shared_ptr<const RecognitionModels> recognition_models_;
};

// Both halves in one thread, one step() per input frame, each closed segment placed at once, and the recognizer
// of the motion going on after each step (kRecognizing events; it only observes): offline learning (`primctl
// learn`, the Python bindings) and the tests.
class Learner {
public:
    explicit Learner(const LearnerSettings& settings);
    // Continues from a saved tree and graph (the segmenter starts afresh); segments are numbered from
    // first_segment on, after those the tree already holds.
    Learner(const LearnerSettings& settings, clustering::PrimitiveTree tree, graph::PrimitiveGraph graph,
            int last_primitive, Index first_segment);

    segmentation::StepStatus step(const double* frame, int width, LearnerOutput& output);
    // End of stream: the last segments are placed. The learner accepts no more frames.
    void finish(LearnerOutput& output);

    const LearnerSettings& settings() const { return settings_; }
    const clustering::PrimitiveTree& tree() const { return placer_.tree(); }
    const graph::PrimitiveGraph& graph() const { return placer_.graph(); }
    const segmentation::Segmenter& segmenter() const { return cutter_.segmenter(); }
    int last_primitive() const { return placer_.last_primitive(); }
    // The number the next segment will get.
    Index next_segment() const { return placer_.next_segment(); }

private:
    void close_segment(Index end, LearnerOutput& output);

    LearnerSettings settings_;
    SegmentCutter cutter_;
    SegmentPlacer placer_;
    SegmentRecognizer recognizer_;
    std::shared_ptr<const RecognitionModels> recognizer_models_;  // the snapshot the recognizer uses
};

}  // namespace primctl::engine
