#include "primctl/engine/learner.hpp"

#include "primctl/common/error.hpp"

namespace primctl::engine {

Learner::Learner(const LearnerSettings& settings)
    : Learner(settings, clustering::PrimitiveTree(settings.tree), graph::PrimitiveGraph(), -1, 0) {}

Learner::Learner(const LearnerSettings& settings, clustering::PrimitiveTree tree, graph::PrimitiveGraph graph,
                 int last_primitive, Index first_segment)
    : settings_(settings),
      segmenter_(settings.segmentation),
      tree_(std::move(tree)),
      graph_(std::move(graph)),
      last_primitive_(last_primitive),
      next_segment_(first_segment) {
    require(first_segment >= 0, "first_segment must be >= 0, got ", first_segment);
    validate(settings);
    require(last_primitive == -1 || graph_.has_node(last_primitive), "last primitive ", last_primitive,
            " is not in the graph");
}

segmentation::StepStatus Learner::step(const double* frame, int width, LearnerOutput& output) {
    output.events.clear();
    const Index processed_before = segmenter_.counters().processed_frames;
    const auto status = segmenter_.step(frame, width, segmenter_output_);
    if (segmenter_.counters().processed_frames > processed_before) {
        frames_.emplace_back(segmenter_.preprocessor().source_frame(), segmenter_.preprocessor().processed());
        if (static_cast<int>(frames_.size()) > settings_.max_segment_frames) frames_.pop_front();
    }
    for (Index boundary : segmenter_output_.boundaries) close_segment(boundary, output);
    return status;
}

void Learner::finish(LearnerOutput& output) {
    output.events.clear();
    segmenter_.finish(segmenter_output_);
    for (Index boundary : segmenter_output_.boundaries) close_segment(boundary, output);
    if (segmenter_.counters().frames > segment_start_) close_segment(segmenter_.counters().frames, output);
}

void Learner::close_segment(Index end, LearnerOutput& output) {
    // The segment is [segment_start_, end) in input frames; its data are the processed frames inside.
    Index count = 0;
    for (const auto& [source, _] : frames_) {
        if (source >= end) break;
        ++count;
    }
    RowMatrix data(count, segmenter_.preprocessor().output_width());
    for (Index i = 0; i < count; ++i) data.row(i) = frames_[static_cast<size_t>(i)].second.transpose();
    // The tree first: should it throw (it refuses non-finite data before changing anything), the learner is
    // as it was, the segment still open and its frames kept, and the next boundary closes it with them.
    const Index number = next_segment_;
    const clustering::Placement placement = tree_.insert(number, data);
    ++next_segment_;
    frames_.erase(frames_.begin(), frames_.begin() + count);

    Event segment;
    segment.kind = EventKind::kSegment;
    segment.segment = number;
    segment.start = segment_start_;
    segment.end = end;
    segment.node = placement.node;
    segment.distance = placement.distance;
    segment.recognized = placement.recognized;
    segment.learned = placement.learned;
    output.events.push_back(segment);
    segment_start_ = end;

    for (int formed : placement.new_nodes) {
        graph_.add_node(formed);
        Event e;
        e.kind = EventKind::kPrimitiveFormed;
        e.segment = number;
        e.node = formed;
        e.parent = tree_.node(formed).parent;
        for (const auto& member : tree_.node(formed).members) e.members.push_back(member->segment);
        output.events.push_back(e);
    }
    if (placement.recognized) {
        Event e;
        e.kind = EventKind::kRecognized;
        e.segment = number;
        e.node = placement.node;
        e.distance = placement.distance;
        output.events.push_back(e);
    }
    if (!placement.learned) return;  // a blip too short to learn from does not break a chain of primitives
    if (placement.node == 0) {
        last_primitive_ = -1;
        return;
    }
    if (last_primitive_ >= 0) {
        Event e;
        e.kind = EventKind::kTransition;
        e.segment = number;
        e.from = last_primitive_;
        e.to = placement.node;
        e.count = graph_.observe(last_primitive_, placement.node);
        output.events.push_back(e);
    }
    last_primitive_ = placement.node;
}

}  // namespace primctl::engine
