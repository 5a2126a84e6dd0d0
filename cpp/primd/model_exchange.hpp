#pragma once
// The recognizer's models between primd's two threads. The learning thread publishes a new snapshot
// (engine::RecognitionModels: immutable, made by the placer after a placement that changed a leaf); the
// receiving thread takes the newest when a segment starts (engine::SegmentRecognizer). Neither waits for the
// other, and the receiving thread neither locks nor allocates nor frees: the newest snapshot is an atomic
// pointer, the one the receiving thread uses is announced in a second one (a hazard pointer), and the learning
// thread holds the snapshots and frees a replaced one once the receiving thread no longer uses it.
#include <algorithm>
#include <atomic>
#include <memory>
#include <vector>

#include "primctl/engine/recognizer.hpp"

namespace primd {

class ModelExchange final : public primctl::engine::RecognitionModelsSource {
public:
    using Models = primctl::engine::RecognitionModels;

    // Learning thread: `models` is the newest (null: none yet, nothing published).
    void publish(std::shared_ptr<const Models> models) {
        if (models == nullptr || models.get() == latest_.load()) return;
        held_.push_back(std::move(models));
        latest_.store(held_.back().get());
        release();
    }

    // Receiving thread: the newest snapshot (null before the first), valid until the next acquire(). Once the
    // pointer it announces is the newest one read after announcing it, the learning thread, which frees only
    // what is neither the newest nor announced, cannot have freed it (sequentially consistent atomics).
    const Models* acquire() override {
        const Models* models = latest_.load();
        for (;;) {
            in_use_.store(models);
            const Models* again = latest_.load();
            if (again == models) return models;
            models = again;  // a newer one came meanwhile (the learning thread publishes once per segment)
        }
    }

    // Learning thread: the snapshots it holds (the newest, and the one in use if older; tests).
    std::size_t held() const { return held_.size(); }

private:
    // The learning thread frees what the receiving thread does not announce.
    void release() {
        const Models* used = in_use_.load();
        const Models* newest = latest_.load();
        held_.erase(std::remove_if(held_.begin(), held_.end(),
                                   [&](const auto& m) { return m.get() != newest && m.get() != used; }),
                    held_.end());
    }

    std::atomic<const Models*> latest_{nullptr};
    std::atomic<const Models*> in_use_{nullptr};
    std::vector<std::shared_ptr<const Models>> held_;  // the learning thread's
};

}  // namespace primd
