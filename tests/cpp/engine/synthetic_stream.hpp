#pragma once
// A stream for the engine tests: three movements (distinct frequencies and amplitudes) taking turns, each held
// for block_length frames, and learner settings small enough for it.
#include <cmath>
#include <random>

#include "primctl/engine/learner.hpp"

namespace primctl::test_streams {

inline RowMatrix alternating_stream(int blocks, int block_length, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 0.02);
    const double freq[3] = {0.4, 0.9, 0.6};
    const double amp[3] = {1.0, 0.5, 1.5};
    RowMatrix x(blocks * block_length, 3);
    for (int i = 0; i < x.rows(); ++i) {
        const int r = (i / block_length) % 3;
        for (int c = 0; c < 3; ++c) x(i, c) = amp[r] * std::sin(freq[r] * i * (c + 1) + c) + noise(rng);
    }
    return x;
}

// The same three movements, each about a posture of its own (an offset on one channel), so that the tree tells
// them apart whatever its settings: for the tests of what is done with its primitives (recognition while
// moving). The movement at frame f: movement_at(f, block_length).
inline RowMatrix distinct_stream(int blocks, int block_length, unsigned seed) {
    RowMatrix x = alternating_stream(blocks, block_length, seed);
    for (Index i = 0; i < x.rows(); ++i) x(i, (i / block_length) % 3) += 2.0;
    return x;
}
inline int movement_at(Index frame, int block_length) { return static_cast<int>((frame / block_length) % 3); }

inline engine::LearnerSettings small_learner_settings() {
    engine::LearnerSettings s;
    s.segmentation.input_width = 3;
    s.segmentation.window_length = 30;
    s.segmentation.kept_windows = 150;
    s.segmentation.kernel_width_warmup = 80;
    s.segmentation.switch_cost = 2.0;
    s.segmentation.max_decision_lag = 600;  // the synthetic movements' boundaries need no forced decisions
    s.tree.segment_states = 5;
    s.tree.group_states = 5;
    s.tree.variance_floor = 1e-3;
    return s;
}

}  // namespace primctl::test_streams
