#include "segment_queue.hpp"

#include "primctl/common/error.hpp"

namespace primd {

SegmentQueue::SegmentQueue(std::size_t capacity, primctl::Index rows, primctl::Index width) : slots_(capacity) {
    primctl::require(capacity >= 1, "a segment queue needs at least one slot");
    for (auto& slot : slots_) slot.data.resize(rows, width);
}

ClosedSegment* SegmentQueue::claim() {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail - head_.load(std::memory_order_acquire) >= slots_.size()) return nullptr;
    return &slots_[tail % slots_.size()];
}

void SegmentQueue::push() { tail_.store(tail_.load(std::memory_order_relaxed) + 1, std::memory_order_release); }

ClosedSegment* SegmentQueue::front() {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head == tail_.load(std::memory_order_acquire)) return nullptr;
    return &slots_[head % slots_.size()];
}

void SegmentQueue::pop() { head_.store(head_.load(std::memory_order_relaxed) + 1, std::memory_order_release); }

std::size_t SegmentQueue::size() const {
    const std::size_t head = head_.load(std::memory_order_acquire);
    const std::size_t tail = tail_.load(std::memory_order_acquire);
    return tail >= head ? tail - head : 0;
}

}  // namespace primd
