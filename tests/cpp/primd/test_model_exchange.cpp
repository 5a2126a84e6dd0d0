// The recognizer's models between primd's threads (cpp/primd/model_exchange.hpp): the snapshot after the
// placements a segment asks for is taken however far the learning thread has gone on, what the receiving thread
// uses stays alive until it takes another, the rest is freed by the learning thread.
#include "model_exchange.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

using primd::ModelExchange;
using Models = primctl::engine::RecognitionModels;

namespace {
std::shared_ptr<const Models> models(int number) {  // a snapshot told apart by its one leaf's number
    auto m = std::make_shared<Models>();
    m->leaves.push_back({number, {}, {}, 0});
    return m;
}
}  // namespace

TEST(ModelExchange, TheSnapshotAfterThePlacementsAskedForIsTakenAndOutlivesItsReplacement) {
    ModelExchange exchange;
    EXPECT_EQ(exchange.acquire(0), nullptr);  // nothing stored yet
    exchange.begin(nullptr);                  // the tree has no leaves
    EXPECT_EQ(exchange.acquire(0), nullptr);
    auto a = models(1);
    std::weak_ptr<const Models> watch_a = a;
    exchange.placed(std::move(a));
    exchange.placed(models(2));
    exchange.placed(models(3));
    EXPECT_EQ(exchange.placed_count(), 3);
    const Models* used = exchange.acquire(1);  // the learning thread is two placements further
    ASSERT_NE(used, nullptr);
    EXPECT_EQ(used->leaves.front().node, 1);
    exchange.placed(models(4));
    EXPECT_FALSE(watch_a.expired());  // in use
    EXPECT_EQ(exchange.acquire(2)->leaves.front().node, 2);
    exchange.placed(models(5));
    EXPECT_TRUE(watch_a.expired());  // no longer in use: freed by the learning thread
    EXPECT_EQ(exchange.held(), 4u);  // 2 (in use), 3, 4 and 5: the receiving thread may still ask for them
    EXPECT_EQ(exchange.acquire(9)->leaves.front().node, 5);  // not placed yet: the newest
    const auto same = models(6);
    exchange.placed(same);
    exchange.placed(same);  // a placement that changed no leaf: the same snapshot again
    EXPECT_EQ(exchange.held(), 3u);  // 5 (in use) and the two 6
    EXPECT_EQ(exchange.acquire(7)->leaves.front().node, 6);
}

TEST(ModelExchange, ASnapshotOverwrittenInTheRingGivesTheNewest) {
    // The receiving thread asks for a snapshot the learning thread has gone kRing placements beyond: its slot
    // holds a newer one, which is not taken for it; the newest is.
    ModelExchange exchange;
    exchange.begin(nullptr);
    for (int k = 1; k <= ModelExchange::kRing + 5; ++k) exchange.placed(models(k));
    EXPECT_EQ(exchange.acquire(3)->leaves.front().node, ModelExchange::kRing + 5);
    EXPECT_EQ(exchange.acquire(ModelExchange::kRing + 5)->leaves.front().node, ModelExchange::kRing + 5);
}

TEST(ModelExchange, TwoThreadsNeverSeeAFreedOrAnotherSnapshot) {
    // One thread stores snapshots numbered 1, 2, ... after each placement; the other, as a segment would, asks
    // for one after a number of placements that goes up and reads it: it sees that snapshot when it is there,
    // the newest when not (never older, never a freed one, which would read garbage).
    ModelExchange exchange;
    exchange.begin(nullptr);
    constexpr int kSnapshots = 20000;
    std::atomic<bool> done{false};
    std::atomic<long> reads{0}, wrong{0};
    std::thread reader([&] {
        std::int64_t asked = 0;
        while (!done.load()) {
            asked += 3;
            const std::int64_t before = exchange.placed_count();
            const Models* m = exchange.acquire(asked);
            if (m == nullptr) continue;
            // Asked for, or the newest: not placed yet (at least what was placed before the ask), or the slot
            // overwritten (the learning thread a ring ahead).
            const std::int64_t number = m->leaves.front().node;
            const bool newest = (number < asked && number >= before) || number >= asked + ModelExchange::kRing;
            if ((number != asked && !newest) || number > kSnapshots) ++wrong;
            ++reads;
        }
    });
    for (int k = 1; k <= kSnapshots; ++k) exchange.placed(models(k));
    while (reads.load() < 1000) std::this_thread::yield();
    done = true;
    reader.join();
    EXPECT_EQ(wrong.load(), 0);
    // Once the receiving thread takes the newest, the next placement frees all but it and the new one.
    EXPECT_EQ(exchange.acquire(kSnapshots)->leaves.front().node, kSnapshots);
    exchange.placed(models(kSnapshots + 1));
    EXPECT_EQ(exchange.held(), 2u);
}

TEST(ModelExchange, ReadyOnceEverySegmentHandedOverIsPlacedOrTheWaitIsOver) {
    ModelExchange exchange(std::chrono::milliseconds(60000));
    exchange.begin(nullptr);
    EXPECT_TRUE(exchange.ready(exchange.handed()));  // nothing handed over
    exchange.hand_over();
    exchange.hand_over();
    EXPECT_EQ(exchange.handed(), 2);
    EXPECT_FALSE(exchange.ready(2));
    exchange.placed(models(1));
    EXPECT_FALSE(exchange.ready(2));  // one of two
    EXPECT_TRUE(exchange.ready(1));
    exchange.placed(models(2));
    EXPECT_TRUE(exchange.ready(2));
    EXPECT_EQ(exchange.acquire(2)->leaves.front().node, 2);
    EXPECT_EQ(exchange.waits().count, 1);  // one wait, over when both were placed
    EXPECT_EQ(exchange.waits().cut_short, 0);
    EXPECT_GE(exchange.waits().longest_ms, 0.0);

    ModelExchange hurried(std::chrono::milliseconds(20));
    hurried.begin(models(7));
    hurried.hand_over();
    EXPECT_FALSE(hurried.ready(1));  // the wait begins
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    EXPECT_TRUE(hurried.ready(1));  // over: the newest snapshot is taken
    EXPECT_EQ(hurried.acquire(1)->leaves.front().node, 7);
    EXPECT_EQ(hurried.waits().cut_short, 1);
    EXPECT_GE(hurried.waits().longest_ms, 20.0);
    hurried.hand_over();
    EXPECT_FALSE(hurried.ready(2));  // a new wait for the next segment
    ModelExchange at_once(std::chrono::milliseconds(0));
    at_once.hand_over();
    EXPECT_TRUE(at_once.ready(1));
}
