// The recognizer's models between primd's threads (cpp/primd/model_exchange.hpp): the snapshot after the
// placements a segment asks for is taken however far the learning thread has gone on, what the receiving thread
// uses stays alive until it takes another, the rest is freed by the learning thread.
#include "model_exchange.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

using primd::ModelExchange;
using Models = primctl::engine::RecognitionModels;

namespace {
// A request for the snapshot after `placed` placements, of a segment that started `ago` before now.
primctl::engine::ModelsRequest at(std::int64_t placed, std::chrono::milliseconds ago = std::chrono::milliseconds(0)) {
    const auto since = std::chrono::steady_clock::now() - ago;
    return {placed, std::chrono::duration_cast<std::chrono::nanoseconds>(since.time_since_epoch()).count()};
}

std::shared_ptr<const Models> models(int number) {  // a snapshot told apart by its one leaf's number
    auto m = std::make_shared<Models>();
    m->leaves.push_back({number, {}, {}, 0});
    return m;
}
}  // namespace

TEST(ModelExchange, TheSnapshotAfterThePlacementsAskedForIsTakenAndOutlivesItsReplacement) {
    ModelExchange exchange;
    EXPECT_EQ(exchange.acquire(at(0)), nullptr);  // nothing stored yet
    exchange.begin(nullptr);                  // the tree has no leaves
    EXPECT_EQ(exchange.acquire(at(0)), nullptr);
    auto a = models(1);
    std::weak_ptr<const Models> watch_a = a;
    exchange.placed(std::move(a));
    exchange.placed(models(2));
    exchange.placed(models(3));
    EXPECT_EQ(exchange.placed_count(), 3);
    const Models* used = exchange.acquire(at(1));  // the learning thread is two placements further
    ASSERT_NE(used, nullptr);
    EXPECT_EQ(used->leaves.front().node, 1);
    exchange.placed(models(4));
    EXPECT_FALSE(watch_a.expired());  // in use
    EXPECT_EQ(exchange.acquire(at(2))->leaves.front().node, 2);
    exchange.placed(models(5));
    EXPECT_TRUE(watch_a.expired());  // no longer in use: freed by the learning thread
    EXPECT_EQ(exchange.held(), 4u);  // 2 (in use), 3, 4 and 5: the receiving thread may still ask for them
    EXPECT_EQ(exchange.acquire(at(9))->leaves.front().node, 5);  // not placed yet: the newest
    const auto same = models(6);
    exchange.placed(same);
    exchange.placed(same);  // a placement that changed no leaf: the same snapshot again
    EXPECT_EQ(exchange.held(), 3u);  // 5 (in use) and the two 6
    EXPECT_EQ(exchange.acquire(at(7))->leaves.front().node, 6);
}

TEST(ModelExchange, ASnapshotOverwrittenInTheRingGivesTheNewest) {
    // The receiving thread asks for a snapshot the learning thread has gone kRing placements beyond: its slot
    // holds a newer one, which is not taken for it; the newest is.
    ModelExchange exchange;
    exchange.begin(nullptr);
    for (int k = 1; k <= ModelExchange::kRing + 5; ++k) exchange.placed(models(k));
    EXPECT_EQ(exchange.acquire(at(3))->leaves.front().node, ModelExchange::kRing + 5);
    EXPECT_EQ(exchange.acquire(at(ModelExchange::kRing + 5))->leaves.front().node, ModelExchange::kRing + 5);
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
            const Models* m = exchange.acquire(at(asked));
            if (m == nullptr) continue;
            // Asked for, or a newer one (not placed yet: the newest; its slot overwritten, the learning thread a
            // ring ahead): never older, never garbage (a freed one).
            const std::int64_t number = m->leaves.front().node;
            if (number < std::min(asked, before) || number > kSnapshots) ++wrong;
            if (number != asked && number < before && number < asked) ++wrong;
            ++reads;
        }
    });
    for (int k = 1; k <= kSnapshots; ++k) exchange.placed(models(k));
    while (reads.load() < 1000) std::this_thread::yield();
    done = true;
    reader.join();
    EXPECT_EQ(wrong.load(), 0);
    // Once the receiving thread takes the newest, the next placement frees all but it and the new one.
    EXPECT_EQ(exchange.acquire(at(kSnapshots))->leaves.front().node, kSnapshots);
    exchange.placed(models(kSnapshots + 1));
    EXPECT_EQ(exchange.held(), 2u);
}

TEST(ModelExchange, ReadyOnceEverySegmentHandedOverIsPlacedOrTheWaitSinceTheSegmentsStartIsOver) {
    using std::chrono::milliseconds;
    ModelExchange exchange(milliseconds(60000));
    exchange.begin(nullptr);
    EXPECT_TRUE(exchange.ready(exchange.request()));  // nothing handed over
    exchange.hand_over();
    exchange.hand_over();
    const auto second = exchange.request();
    EXPECT_EQ(second.placed, 2);
    EXPECT_FALSE(exchange.ready(second));
    exchange.placed(models(1));
    EXPECT_FALSE(exchange.ready(second));  // one of two
    exchange.placed(models(2));
    EXPECT_TRUE(exchange.ready(second));
    EXPECT_EQ(exchange.acquire(second)->leaves.front().node, 2);
    EXPECT_EQ(exchange.waits().count, 1);  // one wait, over when both were placed
    EXPECT_EQ(exchange.waits().cut_short, 0);
    EXPECT_GE(exchange.waits().longest_ms, 0.0);

    ModelExchange hurried(milliseconds(20));
    hurried.begin(models(7));
    hurried.hand_over();
    const auto first = hurried.request();
    EXPECT_FALSE(hurried.ready(first));  // the wait begins
    std::this_thread::sleep_for(milliseconds(30));
    EXPECT_TRUE(hurried.ready(first));  // over: the newest snapshot is taken
    EXPECT_EQ(hurried.acquire(first)->leaves.front().node, 7);
    EXPECT_EQ(hurried.waits().cut_short, 1);
    EXPECT_GE(hurried.waits().longest_ms, 20.0);
    hurried.hand_over();
    EXPECT_FALSE(hurried.ready(hurried.request()));  // a new wait for the next segment
    // The wait runs from the segment's start, not from the first ask: one that started long ago, whose frames
    // were held back behind those of the segments before it, waits no more.
    EXPECT_TRUE(hurried.ready(at(2, milliseconds(25))));
    ModelExchange at_once(milliseconds(0));
    at_once.hand_over();
    EXPECT_TRUE(at_once.ready(at_once.request()));
}

TEST(ModelExchange, ASnapshotTakenWithoutWaitingForItIsCountedCutShort) {
    // A backlog full takes the models of the segments it holds at once: a snapshot other than the one asked
    // for is a wait cut short, whether ready() was asked or not.
    ModelExchange exchange(std::chrono::milliseconds(60000));
    exchange.begin(models(1));
    EXPECT_EQ(exchange.acquire(at(3))->leaves.front().node, 1);
    EXPECT_EQ(exchange.waits().count, 1);
    EXPECT_EQ(exchange.waits().cut_short, 1);
    exchange.placed(models(2));
    EXPECT_EQ(exchange.acquire(at(1))->leaves.front().node, 2);  // the one asked for: no wait
    EXPECT_EQ(exchange.waits().count, 1);
}

TEST(ModelExchange, ARequestBelowTheFloorTakesTheFloorsSnapshotNeverAFreedOne) {
    // The learning thread a ring ahead: a request whose slot was overwritten takes the newest and raises the
    // floor to it; the next request, for a number below the floor whose slot still holds it, must not take
    // that one (the learning thread frees what is below the floor at its next placement).
    ModelExchange exchange;
    exchange.begin(models(0));
    std::vector<std::weak_ptr<const Models>> watch;
    for (int k = 1; k <= ModelExchange::kRing; ++k) {
        auto m = models(k);
        watch.push_back(m);
        exchange.placed(std::move(m));
    }
    EXPECT_EQ(exchange.acquire(at(0))->leaves.front().node, ModelExchange::kRing);  // slot 0 holds kRing now
    const Models* taken = exchange.acquire(at(2));
    EXPECT_EQ(taken->leaves.front().node, ModelExchange::kRing);  // the floor's, not 2
    exchange.placed(models(ModelExchange::kRing + 1));
    EXPECT_TRUE(watch[1].expired());                  // 2, below the floor: freed
    EXPECT_FALSE(watch.back().expired());             // the one taken: held
    EXPECT_EQ(taken->leaves.front().node, ModelExchange::kRing);
    EXPECT_EQ(exchange.waits().cut_short, 2);
}

TEST(ModelExchange, WithoutRecognitionOnlyTheNewestIsHeld) {
    ModelExchange exchange(std::chrono::milliseconds(500), false);
    exchange.begin(models(0));
    for (int k = 1; k <= 100; ++k) exchange.placed(models(k));
    EXPECT_EQ(exchange.held(), 1u);
}

TEST(ModelExchange, ALearningThreadCatchingUpWhileTheFloorStaysHoldsAtMostTheRingAndTheOneInUse) {
    // No segment starts while the learning thread places a backlog: the floor stays where the last segment
    // took its snapshot. What the receiving thread can still take is the one it uses and those the ring still
    // holds (older slots are overwritten: a request for one takes the newest); nothing else is kept.
    ModelExchange exchange;
    auto first = models(0);
    std::weak_ptr<const Models> in_use = first;
    exchange.begin(std::move(first));
    const Models* taken = exchange.acquire(at(0));
    ASSERT_EQ(taken->leaves.front().node, 0);
    constexpr int kPlaced = 10 * ModelExchange::kRing;
    std::vector<std::weak_ptr<const Models>> watch(1);
    for (int k = 1; k <= kPlaced; ++k) {
        auto m = models(k);
        watch.push_back(m);
        exchange.placed(std::move(m));
        EXPECT_LE(exchange.held(), static_cast<std::size_t>(ModelExchange::kRing) + 1) << "after " << k;
    }
    EXPECT_FALSE(in_use.expired());  // still the receiving thread's
    EXPECT_EQ(taken->leaves.front().node, 0);
    for (int k = 1; k <= kPlaced - ModelExchange::kRing; ++k) EXPECT_TRUE(watch[k].expired()) << k;
    for (int k = kPlaced - ModelExchange::kRing + 1; k <= kPlaced; ++k) EXPECT_FALSE(watch[k].expired()) << k;
    // Each of those is still taken when asked for, in order (the floor then goes up with them).
    for (int k = kPlaced - ModelExchange::kRing + 1; k <= kPlaced; ++k)
        EXPECT_EQ(exchange.acquire(at(k))->leaves.front().node, k);
    EXPECT_EQ(exchange.waits().cut_short, 0);
}

TEST(ModelExchange, ABacklogPlacedAfterTheLastSegmentStartedKeepsOnlyTheSnapshotInUseAndTheNewest) {
    // The stream's end (or a pause): the last segment took its snapshot, the segments handed over since are
    // placed while none starts. A segment starting later asks for the snapshot after all of them (requests never
    // decrease), so those in between are never taken: they are freed as the next is stored.
    ModelExchange exchange;
    auto first = models(0);
    std::weak_ptr<const Models> in_use = first;
    exchange.begin(std::move(first));
    const auto opening = exchange.request();
    const Models* taken = exchange.acquire(opening);
    ASSERT_EQ(taken->leaves.front().node, 0);
    constexpr int kBacklog = 30;  // about the segment queue's length
    for (int k = 1; k <= kBacklog; ++k) exchange.hand_over();
    std::vector<std::weak_ptr<const Models>> watch(1);
    for (int k = 1; k <= kBacklog; ++k) {
        auto m = models(k);
        watch.push_back(m);
        exchange.placed(std::move(m));
        EXPECT_EQ(exchange.held(), 2u) << "after " << k;  // the one in use and the newest
        EXPECT_TRUE(k == 1 || watch[k - 1].expired()) << k;
    }
    EXPECT_FALSE(in_use.expired());
    EXPECT_EQ(taken->leaves.front().node, 0);
    const auto next = exchange.request();  // a segment starts
    EXPECT_EQ(next.placed, kBacklog);
    EXPECT_TRUE(exchange.ready(next));
    EXPECT_EQ(exchange.acquire(next)->leaves.front().node, kBacklog);
    exchange.placed(models(kBacklog + 1));
    EXPECT_TRUE(in_use.expired());
    EXPECT_EQ(exchange.held(), 2u);
}

TEST(ModelExchange, ASnapshotASegmentWaitsForIsKeptWhileTheLearningThreadCatchesUp) {
    // A segment started while the learning thread was behind: it waits for the snapshot after the segments
    // handed over before it, which must survive the placements after it (no segment taking one meanwhile).
    ModelExchange exchange(std::chrono::milliseconds(60000));
    exchange.begin(models(0));
    exchange.acquire(exchange.request());
    for (int k = 1; k <= 5; ++k) exchange.hand_over();
    const auto waiting = exchange.request();
    EXPECT_FALSE(exchange.ready(waiting));
    for (int k = 1; k <= 20; ++k) exchange.hand_over();
    std::vector<std::weak_ptr<const Models>> watch(1);
    for (int k = 1; k <= 25; ++k) {
        auto m = models(k);
        watch.push_back(m);
        exchange.placed(std::move(m));
    }
    for (int k = 1; k < 5; ++k) EXPECT_TRUE(watch[k].expired()) << k;  // below the one waited for: never taken
    EXPECT_FALSE(watch[5].expired());
    EXPECT_TRUE(exchange.ready(waiting));
    EXPECT_EQ(exchange.acquire(waiting)->leaves.front().node, 5);
    EXPECT_EQ(exchange.waits().cut_short, 0);
}
