#pragma once
// The recognizer's models between primd's two threads. After each placement the learning thread stores the
// snapshot it made (engine::RecognitionModels: immutable, made by the placer; often the one before again); the
// receiving thread takes, for each segment, the snapshot after every segment closed before that segment's
// start was placed (engine::SegmentRecognizer), so that it follows the tree offline learning follows however
// late the learning thread is. Neither waits for the other, and the receiving thread neither locks nor
// allocates nor frees.
//
// The snapshots are numbered by the placements before them (the start state's: 0) and stored in a ring of
// kRing slots, each a number and a pointer written as a sequence lock (the number invalidated, the pointer,
// the number), so that the receiving thread can tell a slot overwritten meanwhile. The receiving thread
// announces the lowest number it may still take (it only goes up); the learning thread holds every snapshot
// from that number on and frees the older ones.
//
// The segments: the receiving thread counts those it hands to the learning thread; at a segment's start the
// recognizer asks ready(n), once per frame, until the learning thread has placed the n segments handed before
// it, at most `wait` (a learning thread that far behind costs that determinism, not the notices).
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <memory>
#include <utility>

#include "primctl/engine/recognizer.hpp"

namespace primd {

class ModelExchange final : public primctl::engine::RecognitionModelsSource {
public:
    using Models = primctl::engine::RecognitionModels;
    using Clock = std::chrono::steady_clock;
    static constexpr std::int64_t kRing = 64;

    explicit ModelExchange(std::chrono::milliseconds wait = std::chrono::milliseconds(500)) : wait_(wait) {
        ring_[0].placed.store(0);  // the start state, until begin(): no models
    }

    // Receiving thread: a segment was handed to the learning thread; how many so far.
    void hand_over() { ++handed_; }
    std::int64_t handed() const override { return handed_; }

    // Learning thread: the start state's snapshot (null: no leaf), then the one after each placement (or
    // failed placement: the tree as it is).
    void begin(std::shared_ptr<const Models> models) { store(0, std::move(models)); }
    void placed(std::shared_ptr<const Models> models) { store(placed_.load() + 1, std::move(models)); }
    std::int64_t placed_count() const { return placed_.load(); }

    // Receiving thread: whether the snapshot after `placed` placements is there, or has been waited for `wait`
    // since the first ask that found it missing.
    bool ready(std::int64_t placed) override {
        if (placed_.load() >= placed) return true;
        const Clock::time_point now = Clock::now();
        if (!waiting_) {
            waiting_ = true;
            since_ = now;
        }
        return now - since_ >= wait_;
    }

    // Receiving thread: the snapshot after `placed` placements, or the newest while it is not there (null: no
    // leaf), valid until the next acquire(). Ends the wait ready() began.
    const Models* acquire(std::int64_t placed) override {
        if (waiting_) waited(placed_.load() < placed);
        for (;;) {
            const std::int64_t newest = placed_.load();
            const std::int64_t wanted = std::min(placed, newest);
            floor_.store(std::max(floor_.load(), wanted));
            const Slot& slot = ring_[static_cast<size_t>(wanted % kRing)];
            const std::int64_t before = slot.placed.load();
            const Models* models = slot.models.load();
            if (before == wanted && slot.placed.load() == wanted) return models;
            placed = newest;  // overwritten: the learning thread is kRing placements ahead; the newest, then
        }
    }

    // Receiving thread: the waits ready() began, the longest, and those cut short (the snapshot not there).
    struct Waits {
        std::int64_t count = 0;
        std::int64_t cut_short = 0;
        double longest_ms = 0;
    };
    const Waits& waits() const { return waits_; }

    // Learning thread: the snapshots it holds (tests).
    std::size_t held() const { return held_.size(); }

private:
    struct Slot {
        std::atomic<std::int64_t> placed{-1};
        std::atomic<const Models*> models{nullptr};
    };

    void store(std::int64_t placed, std::shared_ptr<const Models> models) {
        const Models* raw = models.get();
        held_.emplace_back(placed, std::move(models));
        Slot& slot = ring_[static_cast<size_t>(placed % kRing)];
        slot.placed.store(-1);
        slot.models.store(raw);
        slot.placed.store(placed);
        placed_.store(placed);
        // The receiving thread takes none numbered below its floor again (the newest is never below it).
        const std::int64_t floor = floor_.load();
        while (!held_.empty() && held_.front().first < floor) held_.pop_front();
    }

    void waited(bool cut_short) {
        waiting_ = false;
        ++waits_.count;
        waits_.cut_short += cut_short ? 1 : 0;
        waits_.longest_ms =
            std::max(waits_.longest_ms, std::chrono::duration<double, std::milli>(Clock::now() - since_).count());
    }

    Clock::duration wait_;
    std::int64_t handed_ = 0;  // the receiving thread's
    bool waiting_ = false;
    Clock::time_point since_{};
    Waits waits_;
    std::array<Slot, kRing> ring_;
    std::atomic<std::int64_t> placed_{0};
    std::atomic<std::int64_t> floor_{0};                                       // the receiving thread's
    std::deque<std::pair<std::int64_t, std::shared_ptr<const Models>>> held_;  // the learning thread's
};

}  // namespace primd
