#pragma once
// The learning pipeline of one stream: segmentation -> primitive tree -> primitive graph. One step() per input
// frame; events come out as the segmenter's decisions become final. The engine process (primd) and the
// offline `primctl learn` both drive this class.
#include <deque>
#include <string>
#include <vector>

#include "primctl/clustering/primitive_tree.hpp"
#include "primctl/graph/primitive_graph.hpp"
#include "primctl/segmentation/segmenter.hpp"

namespace primctl::engine {

struct LearnerSettings {  // each field's meaning and range: its table below
    segmentation::SegmenterSettings segmentation;
    clustering::TreeSettings tree;
    int max_segment_frames = 900;
};

PRIMCTL_SETTINGS_TABLE(LearnerSettings, "learner",
    PRIMCTL_SETTING(segmentation, "the segmenter's settings: the [segmentation] table"),
    PRIMCTL_SETTING(tree, "the primitive tree's settings: the [tree] table"),
    PRIMCTL_SETTING(max_segment_frames, {2, 1000000},  // 1000 s at 1 kHz
                    "processed frames kept for one segment (30 s at 30 Hz); older ones dropped"))

// The allowed range of LearnerSettings' own numeric settings (segmentation and tree have theirs).
inline const std::vector<SettingRange>& learner_setting_ranges() { return setting_ranges<LearnerSettings>(); }

enum class EventKind {
    kSegment,           // a segment ended and was placed: start, end, node, distance, recognized
    kPrimitiveFormed,   // node, parent
    kRecognized,        // node, distance
    kTransition         // from, to, count: primitive `to` followed `from`; count == 1 is a new transition
};

struct Event {
    EventKind kind = EventKind::kSegment;
    Index segment = -1;      // segment number in this learner (0, 1, ...)
    Index start = 0;         // input frames [start, end)
    Index end = 0;
    int node = 0;
    int parent = -1;
    double distance = 0;
    bool recognized = false;
    bool learned = false;    // kSegment: false when too short to learn from
    int from = -1;
    int to = -1;
    Index count = 0;
    std::vector<Index> members;  // kPrimitiveFormed: the segments the new group was formed from
};

struct LearnerOutput {
    std::vector<Event> events;
};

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
    const clustering::PrimitiveTree& tree() const { return tree_; }
    const graph::PrimitiveGraph& graph() const { return graph_; }
    const segmentation::Segmenter& segmenter() const { return segmenter_; }
    int last_primitive() const { return last_primitive_; }
    // The number the next segment will get.
    Index next_segment() const { return next_segment_; }

private:
    void close_segment(Index end, LearnerOutput& output);

    LearnerSettings settings_;
    segmentation::Segmenter segmenter_;
    clustering::PrimitiveTree tree_;
    graph::PrimitiveGraph graph_;
    int last_primitive_ = -1;
    Index next_segment_ = 0;
    Index segment_start_ = 0;
    std::deque<std::pair<Index, Vector>> frames_;  // (input frame, processed frame) of the open segment
    segmentation::SegmenterOutput segmenter_output_;
};

}  // namespace primctl::engine
