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
// announces the snapshot it uses (its floor: it only goes up) and a number no request it makes or holds is
// below (the oldest it has not taken, or with none the segments handed so far: the requests' counts never
// decrease). The learning thread holds the floor's snapshot, the newest, and those from that number on
// the ring still holds (a slot overwritten is never taken again), and frees the rest: a learning thread placing
// a backlog while no segment starts (the floor staying) holds no snapshot for those segments.
//
// The receiving thread asks for a number no lower than its floor (a request below it, which only a learning
// thread kRing placements ahead can cause, takes the floor's snapshot), so that it never reads one freed.
//
// The segments: the receiving thread counts those it hands to the learning thread; when a segment starts the
// recognizer asks for the snapshot after those handed so far and, once per frame, whether it is there, at most
// `wait` after the segment's start (a learning thread that far behind costs that determinism, not the notices).
// A snapshot other than the one asked for is counted as a wait cut short.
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

    // `followed`: whether the receiving thread takes snapshots at all (recognition on); when not, only the
    // newest is held.
    explicit ModelExchange(std::chrono::milliseconds wait = std::chrono::milliseconds(500), bool followed = true)
        : wait_(std::chrono::duration_cast<std::chrono::nanoseconds>(wait).count()), followed_(followed) {
        ring_[0].placed.store(0);  // the start state, until begin(): no models
    }

    // Receiving thread: a segment was handed to the learning thread; how many so far.
    void hand_over() {
        ++handed_;
        announce();
    }
    std::int64_t handed() const { return handed_; }

    // Learning thread: the start state's snapshot (null: no leaf), then the one after each placement (or
    // failed placement: the tree as it is).
    void begin(std::shared_ptr<const Models> models) { store(0, std::move(models)); }
    void placed(std::shared_ptr<const Models> models) { store(placed_.load() + 1, std::move(models)); }
    std::int64_t placed_count() const { return placed_.load(); }

    // Receiving thread: what a segment starting now asks for.
    primctl::engine::ModelsRequest request() override {
        asked_[static_cast<size_t>(requested_++ % kRing)] = handed_;
        return {handed_, now()};
    }

    // Receiving thread: whether the snapshot asked for is there, or `wait` has passed since the segment started.
    bool ready(const primctl::engine::ModelsRequest& request) override {
        if (placed_.load() >= request.placed) return true;
        waiting_ = true;
        return now() - request.since >= wait_;
    }

    // Receiving thread: the snapshot asked for, or the newest while it is not there (null: no leaf), valid
    // until the next acquire().
    const Models* acquire(const primctl::engine::ModelsRequest& request) override {
        std::int64_t asked = request.placed;
        for (;;) {
            const std::int64_t newest = placed_.load();
            const std::int64_t wanted = std::max(std::min(asked, newest), floor_.load());
            floor_.store(wanted);
            const Slot& slot = ring_[static_cast<size_t>(wanted % kRing)];
            const std::int64_t before = slot.placed.load();
            const Models* models = slot.models.load();
            const std::int64_t stored = slot.stored.load();
            if (before == wanted && slot.placed.load() == wanted) {
                // The newest, not the one asked for: the learning thread frees it once it placed another unless
                // it is the floor, so it must not have placed another before the floor was raised to it.
                if (wanted < request.placed && placed_.load() != newest) {
                    asked = request.placed;
                    continue;
                }
                ++taken_;
                last_asked_ = request.placed;
                announce();
                // The wait: until the snapshot asked for was stored (the recognizer may ask only later, when no
                // frame comes), or until now when another is taken.
                const bool other = wanted != request.placed;
                if (waiting_ || other) waited(request.since, other ? now() : std::min(stored, now()), other);
                return models;
            }
            asked = newest;  // overwritten: the learning thread is kRing placements ahead; the newest, then
        }
    }

    // Receiving thread: the segments whose snapshot was not there at once, the longest wait (from the segment's
    // start to its snapshot), and those cut short (another snapshot taken).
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
        std::atomic<std::int64_t> stored{0};  // when (steady clock, ns)
    };

    static std::int64_t now() {
        return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
    }

    void store(std::int64_t placed, std::shared_ptr<const Models> models) {
        const Models* raw = models.get();
        held_.emplace_back(placed, std::move(models));
        Slot& slot = ring_[static_cast<size_t>(placed % kRing)];
        slot.placed.store(-1);
        slot.models.store(raw);
        slot.stored.store(now());
        slot.placed.store(placed);
        placed_.store(placed);
        // The receiving thread takes none numbered below its floor again (the newest is never below it), nor one
        // whose slot was overwritten (read after the slot was written: a floor raised to it meanwhile finds the
        // slot overwritten and takes the newest).
        const std::int64_t floor = followed_ ? floor_.load() : placed;
        const std::int64_t keep = std::max(needed_.load(), placed - kRing + 1);
        while (!held_.empty() && held_.front().first < floor) held_.pop_front();
        while (held_.size() > 1 && held_[1].first < keep && held_[1].first != placed) held_.erase(held_.begin() + 1);
    }

    // The oldest request not taken yet (the recognizer holds fewer than kRing; with more, the last taken).
    void announce() {
        const std::int64_t open = requested_ - taken_;
        needed_.store(open <= 0 ? handed_ : open <= kRing ? asked_[static_cast<size_t>(taken_ % kRing)] : last_asked_);
    }

    void waited(std::int64_t since, std::int64_t until, bool cut_short) {
        waiting_ = false;
        ++waits_.count;
        waits_.cut_short += cut_short ? 1 : 0;
        waits_.longest_ms = std::max(waits_.longest_ms, double(std::max<std::int64_t>(until - since, 0)) / 1e6);
    }

    std::int64_t wait_;  // ns
    bool followed_;
    std::int64_t handed_ = 0;  // the receiving thread's
    std::int64_t requested_ = 0, taken_ = 0, last_asked_ = 0;  // the receiving thread's
    std::array<std::int64_t, kRing> asked_{};                  // the receiving thread's: the requests not taken
    bool waiting_ = false;     // ready() found the snapshot asked for missing
    Waits waits_;
    std::array<Slot, kRing> ring_;
    std::atomic<std::int64_t> placed_{0};
    std::atomic<std::int64_t> floor_{0};                                       // the receiving thread's
    std::atomic<std::int64_t> needed_{0};                                      // the receiving thread's
    std::deque<std::pair<std::int64_t, std::shared_ptr<const Models>>> held_;  // the learning thread's
};

}  // namespace primd
