#pragma once
// Closed segments on their way from primd's receiving thread (segmentation, real time) to its learning thread
// (tree, graph, publishing): a bounded single-producer single-consumer ring whose slots, rows included, are
// allocated once. The producer claims a free slot, fills it and pushes it; the consumer reads the oldest and
// pops it. Neither side locks or allocates; a full queue is the producer's to handle (engine_node.hpp: the
// segment is not learned and counted).
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "primctl/common/types.hpp"

namespace primd {

struct ClosedSegment {
    primctl::Index start = 0, end = 0;  // the learner's input frames [start, end)
    // The source's frame numbers of start and end (one past the last frame at the end of the stream) and of
    // the frame whose arrival made the boundary final.
    std::int64_t start_frame = 0, end_frame = 0, decided_frame = 0;
    bool after_gap = false;  // a segment between the previous one pushed and this one was not learned
    primctl::Index rows = 0;  // processed frames in data's first rows
    primctl::RowMatrix data;  // capacity x width
};

class SegmentQueue {
public:
    // `capacity` slots of `rows` x `width` processed frames (capacity >= 1).
    SegmentQueue(std::size_t capacity, primctl::Index rows, primctl::Index width);
    SegmentQueue(const SegmentQueue&) = delete;
    SegmentQueue& operator=(const SegmentQueue&) = delete;

    // Producer: the slot to fill next, or nullptr when every slot holds a segment not yet popped.
    ClosedSegment* claim();
    // Producer: hands the claimed slot to the consumer.
    void push();
    // Consumer: the oldest pushed segment, or nullptr when there is none.
    ClosedSegment* front();
    // Consumer: frees the front slot.
    void pop();

    // Segments pushed and not yet popped (exact on either thread for its own side, a moment old for the other).
    std::size_t size() const;
    std::size_t capacity() const { return slots_.size(); }

private:
    std::vector<ClosedSegment> slots_;
    // Counters that only grow (a slot is counter % capacity): head_ is the next to pop (consumer's), tail_ the
    // next to push (producer's). Each side reads the other's with acquire and publishes its own with release,
    // so a slot's contents are complete before the other side sees it.
    std::atomic<std::size_t> head_{0};
    std::atomic<std::size_t> tail_{0};
};

}  // namespace primd
