// The queue of closed segments between primd's receiving and learning threads (cpp/primd/segment_queue.hpp).
#include "segment_queue.hpp"

#include <gtest/gtest.h>

#include <thread>

#include "support/allocation_counter.hpp"

using namespace primd;

TEST(SegmentQueue, HoldsItsCapacityInOrderAndRefusesMore) {
    SegmentQueue q(3, 10, 2);
    EXPECT_EQ(q.front(), nullptr);
    for (int k = 0; k < 3; ++k) {
        ClosedSegment* s = q.claim();
        ASSERT_NE(s, nullptr);
        EXPECT_EQ(s->data.rows(), 10);
        EXPECT_EQ(s->data.cols(), 2);
        s->start = k;
        q.push();
    }
    EXPECT_EQ(q.claim(), nullptr);  // full: the producer decides what to do
    EXPECT_EQ(q.size(), 3u);
    for (int k = 0; k < 3; ++k) {
        ASSERT_NE(q.front(), nullptr);
        EXPECT_EQ(q.front()->start, k);
        q.pop();
        EXPECT_NE(q.claim(), nullptr);  // room again
    }
    EXPECT_EQ(q.front(), nullptr);
    EXPECT_EQ(q.size(), 0u);
}

TEST(SegmentQueue, TwoThreadsPassEverySegmentInOrderWithoutAllocating) {
    SegmentQueue q(4, 5, 3);
    constexpr int kSegments = 20000;
    std::vector<primctl::Index> received;
    received.reserve(kSegments);
    std::thread consumer([&] {
        while (static_cast<int>(received.size()) < kSegments) {
            ClosedSegment* s = q.front();
            if (s == nullptr) {
                std::this_thread::yield();
                continue;
            }
            // The rows were written before the push: they are complete here.
            EXPECT_EQ(s->data(s->rows - 1, 2), double(s->start));
            received.push_back(s->start);
            q.pop();
        }
    });
    primctl::test::Allocations seen;
    {
        primctl::test::AllocationCounter counter;
        for (int k = 0; k < kSegments; ++k) {
            ClosedSegment* s = nullptr;
            while ((s = q.claim()) == nullptr) std::this_thread::yield();
            s->start = k;
            s->rows = 1 + k % 5;
            s->data(s->rows - 1, 2) = double(k);
            q.push();
        }
        seen = counter.seen();
    }
    consumer.join();
    EXPECT_EQ(seen.count, 0u);
    ASSERT_EQ(static_cast<int>(received.size()), kSegments);
    for (int k = 0; k < kSegments; ++k) ASSERT_EQ(received[size_t(k)], k);
}
