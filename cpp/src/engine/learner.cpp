#include "primctl/engine/learner.hpp"

#include <algorithm>
#include <map>

#include "primctl/common/error.hpp"

namespace primctl::engine {

SegmentCutter::SegmentCutter(const LearnerSettings& settings)
    : segmenter_(settings.segmentation), max_segment_frames_(settings.max_segment_frames) {
    validate(settings);
    // While the kernel width's rule holds its points (a still start), no boundary is decided: the segments
    // decided when it runs reach back over them.
    const Index capacity = settings.max_segment_frames + segmenter_.held_frames();
    ring_.resize(capacity, segmenter_.preprocessor().output_width());
    ring_sources_.assign(static_cast<size_t>(capacity), 0);
    ring_completed_.assign(static_cast<size_t>(capacity), 0);
    // As many as the segmenter decides in one step at most (it reserves as much for its decided windows), so
    // that reporting boundaries never grows the vector on the real-time path.
    output_.boundaries.reserve(static_cast<size_t>(settings.segmentation.kept_windows) * 8 + 64);
}

segmentation::StepStatus SegmentCutter::step(const double* frame, int width) {
    const Index processed_before = segmenter_.counters().processed_frames;
    // Once the kernel width is fixed, the ring keeps the newest max_segment_frames; in the step that fixes it,
    // every frame held since the stream began (the segments it decides are closed before the next step).
    const bool width_was_fixed = segmenter_.kernel_width() > 0;
    const auto status = segmenter_.step(frame, width, output_);
    for (Index& boundary : output_.boundaries) boundary += offset_;
    // The processed frames this input frame completed (several only when upsampling), oldest first.
    const auto made = static_cast<int>(segmenter_.counters().processed_frames - processed_before);
    const segmentation::Preprocessor& preprocessor = segmenter_.preprocessor();
    for (int j = 0; j < made; ++j) {
        // The newest frames of the open segment are kept: a full ring drops its oldest frame.
        const Index capacity = ring_.rows();
        const Index limit = width_was_fixed ? max_segment_frames_ : capacity;
        while (kept_ >= limit) {
            oldest_ = (oldest_ + 1) % capacity;
            --kept_;
        }
        const Index at = (oldest_ + kept_) % capacity;
        ring_.row(at) = preprocessor.processed(j).transpose();
        ring_sources_[static_cast<size_t>(at)] = offset_ + preprocessor.source_frame(j);
        ring_completed_[static_cast<size_t>(at)] = frames() - 1;
        ++kept_;
        ++appended_;
    }
    return status;
}

void SegmentCutter::finish() {
    segmenter_.finish(output_);
    for (Index& boundary : output_.boundaries) boundary += offset_;
}

void SegmentCutter::start_stream() {
    invalid_before_ = invalid_frames();
    offset_ = frames();
    segment_start_ = offset_;
    oldest_ = kept_ = 0;
    segmenter_ = segmentation::Segmenter(segmenter_.settings());
    output_.boundaries.clear();
}

Index SegmentCutter::kept_before(Index end) const {
    Index count = 0;
    while (count < kept_ && ring_sources_[static_cast<size_t>((oldest_ + count) % ring_.rows())] < end) ++count;
    return count;
}

Index SegmentCutter::frames_before(Index end) const { return std::min(kept_before(end), max_segment_frames_); }

void SegmentCutter::collect(Index end, Eigen::Ref<RowMatrix> rows) const {
    const Index before = kept_before(end);
    const Index count = std::min(before, max_segment_frames_);  // (frames_before)
    require(rows.rows() >= count && rows.cols() == ring_.cols(), "collect() needs ", count, " x ", ring_.cols(),
            " rows, got ", rows.rows(), " x ", rows.cols());
    const Index first = oldest_ + before - count;  // the newest max_segment_frames of them
    for (Index i = 0; i < count; ++i) rows.row(i) = ring_.row((first + i) % ring_.rows());
}

void SegmentCutter::close(Index end) {
    const Index count = kept_before(end);
    oldest_ = (oldest_ + count) % ring_.rows();
    kept_ -= count;
    segment_start_ = end;
}

SegmentPlacer::SegmentPlacer(const LearnerSettings& settings, clustering::PrimitiveTree tree,
                             graph::PrimitiveGraph graph, int last_primitive, Index first_segment)
    : recognition_(validate(settings.recognition)),
      tree_(std::move(tree)),
      graph_(std::move(graph)),
      last_primitive_(last_primitive),
      next_segment_(first_segment) {
    require(first_segment >= 0, "first_segment must be >= 0, got ", first_segment);
    require(last_primitive == -1 || graph_.has_node(last_primitive), "last primitive ", last_primitive,
            " is not in the graph");
    update_recognition_models();
}

void SegmentPlacer::update_recognition_models() {
    if (recognition_.max_leaves == 0) return;
    if (RecognitionModels::still_current(recognition_models_.get(), tree_, recognition_)) return;
    recognition_models_ = RecognitionModels::of_tree(tree_, recognition_);
}

void SegmentPlacer::place(Index start, Index end, const RowMatrix& data, LearnerOutput& output) {
    // The tree first: should it throw (it refuses non-finite data before changing anything), the placer is as
    // it was.
    const Index number = next_segment_;
    const clustering::Placement placement = tree_.insert(number, data);
    ++next_segment_;
    update_recognition_models();

    Event segment;
    segment.kind = EventKind::kSegment;
    segment.segment = number;
    segment.start = start;
    segment.end = end;
    segment.node = placement.node;
    segment.distance = placement.distance;
    segment.recognized = placement.recognized;
    segment.learned = placement.learned;
    output.events.push_back(segment);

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
    Event prediction;
    prediction.kind = EventKind::kPrediction;
    prediction.segment = number;
    prediction.node = placement.node;
    // Backed off to how often each primitive was placed: the next one is often the same again, or one done
    // lately, which the counted transitions of a new primitive do not tell yet.
    std::map<int, double> placed;
    for (const auto& n : tree_.nodes())
        if (n.id != 0 && n.placements > 0) placed[n.id] = double(n.placements);
    prediction.next = graph_.most_likely_next(placement.node, kPredictedPrimitives, 1.0, placed);
    output.events.push_back(prediction);
}

Learner::Learner(const LearnerSettings& settings)
    : Learner(settings, clustering::PrimitiveTree(settings.tree), graph::PrimitiveGraph(), -1, 0) {}

Learner::Learner(const LearnerSettings& settings, clustering::PrimitiveTree tree, graph::PrimitiveGraph graph,
                 int last_primitive, Index first_segment)
    : settings_(settings),
      cutter_(settings),
      placer_(settings, std::move(tree), std::move(graph), last_primitive, first_segment),
      recognizer_(settings.recognition, cutter_.width()) {}

namespace {
// The placer's newest snapshot, held (in `held`) while the recognizer uses it.
class PlacerModels final : public RecognitionModelsSource {
public:
    PlacerModels(const SegmentPlacer& placer, std::shared_ptr<const RecognitionModels>& held)
        : placer_(placer), held_(held) {}
    const RecognitionModels* acquire(const ModelsRequest&) override {
        held_ = placer_.recognition_models();
        return held_.get();
    }

private:
    const SegmentPlacer& placer_;
    std::shared_ptr<const RecognitionModels>& held_;
};
}  // namespace

segmentation::StepStatus Learner::step(const double* frame, int width, LearnerOutput& output) {
    output.events.clear();
    const auto status = cutter_.step(frame, width);
    for (Index boundary : cutter_.boundaries()) close_segment(boundary, output);
    PlacerModels models(placer_, recognizer_models_);
    while (recognizer_.step(cutter_, models)) {
        const Recognition& r = recognizer_.recognition();
        Event e;
        e.kind = EventKind::kRecognizing;
        e.start = r.start;
        e.frame = r.frame;
        e.node = r.node;
        e.probability = r.probability;
        output.events.push_back(e);
    }
    return status;
}

void Learner::finish(LearnerOutput& output) {
    output.events.clear();
    cutter_.finish();
    for (Index boundary : cutter_.boundaries()) close_segment(boundary, output);
    if (cutter_.frames() > cutter_.segment_start()) close_segment(cutter_.frames(), output);
}

void Learner::close_segment(Index end, LearnerOutput& output) {
    // The segment is [segment_start, end) in input frames; its data are the processed frames inside. Placed
    // before the cutter closes it: should the tree throw, the segment stays open, its frames kept, and the
    // next boundary closes it with them.
    RowMatrix data(cutter_.frames_before(end), cutter_.width());
    cutter_.collect(end, data);
    const size_t first = output.events.size();
    placer_.place(cutter_.segment_start(), end, data, output);
    const Index decided = cutter_.frames() - 1;
    for (size_t k = first; k < output.events.size(); ++k)
        if (output.events[k].kind == EventKind::kSegment) output.events[k].decided = decided;
    cutter_.close(end);
}

}  // namespace primctl::engine
