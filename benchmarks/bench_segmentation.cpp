// Throughput of the streaming segmenter against the naive window distance, and memory over a 1-hour stream.
//   build/editable/benchmarks/bench_segmentation [--window W] [--frames N] [--naive-frames N] [--hour-frames N]
// Prints frames/s of the fast path (D = 40 channels, m = 2, 300 kept window-states), the naive path's time per
// frame in the same run, their ratio, and peak resident memory after 10 and 60 minutes of a 30 Hz stream.
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "primctl/segmentation/online_viterbi.hpp"
#include "primctl/segmentation/segmenter.hpp"
#include "reference/naive_kde.hpp"

using namespace primctl;
using namespace primctl::segmentation;
using Clock = std::chrono::steady_clock;

namespace {

constexpr int kChannels = 40;

// Joint-angle-like stream: each channel a sum of two sinusoids whose frequencies change every few seconds.
RowMatrix synthetic_motion(Index n, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> freq(0.02, 0.3), amp(0.1, 1.0), phase(0.0, 6.28);
    std::normal_distribution<double> noise(0.0, 0.01);
    RowMatrix frames(n, kChannels);
    std::vector<double> f(kChannels), a(kChannels), p(kChannels);
    for (Index i = 0; i < n; ++i) {
        if (i % 150 == 0)
            for (int c = 0; c < kChannels; ++c) { f[c] = freq(rng); a[c] = amp(rng); p[c] = phase(rng); }
        for (int c = 0; c < kChannels; ++c) frames(i, c) = a[c] * std::sin(f[c] * double(i) + p[c]) + noise(rng);
    }
    return frames;
}

SegmenterSettings benchmark_settings(int window) {
    // The defaults (as for mocap), with the dimensions the goal is stated for.
    SegmenterSettings s;
    s.input_width = kChannels;
    s.embedding_dimension = 2;
    s.kept_windows = 300;
    if (window > 0) s.window_length = window;
    return s;
}

double peak_rss_mib() {
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    return double(usage.ru_maxrss) / 1024.0;
}

Index arg(int argc, char** argv, const char* name, Index fallback) {
    for (int i = 1; i + 1 < argc; ++i)
        if (std::strcmp(argv[i], name) == 0) return std::atoll(argv[i + 1]);
    return fallback;
}

}  // namespace

int main(int argc, char** argv) {
    const Index frames_fast = arg(argc, argv, "--frames", 30000);
    const Index frames_naive = arg(argc, argv, "--naive-frames", 20);
    const Index hour_frames = arg(argc, argv, "--hour-frames", 30 * 3600);
    const SegmenterSettings settings = benchmark_settings(static_cast<int>(arg(argc, argv, "--window", 0)));
    std::printf("segmenter: D = %d channels, m = %d, W = %d, %d kept window-states\n", kChannels,
                settings.embedding_dimension, settings.window_length, settings.kept_windows);

    // Fast path, timed after the first windows so that the kept set is full.
    const RowMatrix frames = synthetic_motion(frames_fast, 1);
    Segmenter fast(settings);
    SegmenterOutput output;
    const Index settle = settings.kernel_width_warmup + settings.kept_windows + settings.window_length + 10;
    for (Index i = 0; i < settle; ++i) fast.step(frames.row(i).data(), kChannels, output);
    auto start = Clock::now();
    for (Index i = settle; i < frames_fast; ++i) fast.step(frames.row(i).data(), kChannels, output);
    const double fast_seconds = std::chrono::duration<double>(Clock::now() - start).count();
    const double fast_rate = double(frames_fast - settle) / fast_seconds;
    std::printf("fast:  %10.0f frames/s  (%.2f us/frame over %lld frames, %lld boundaries)\n", fast_rate,
                1e6 / fast_rate, (long long)(frames_fast - settle), (long long)fast.counters().boundaries);

    // Naive path: the same points and Viterbi, each window pair summed from the kernel definition.
    {
        const int W = settings.window_length, N = settings.kept_windows, m = settings.embedding_dimension;
        const int tau = settings.embedding_delay, D = kChannels * m;
        const Index points_needed = N + W + frames_naive;
        Matrix points(D, points_needed);
        for (Index i = 0; i < points_needed; ++i)
            for (int k = 0; k < m; ++k)
                points.block(k * kChannels, i, kChannels, 1) = frames.row(i + (m - 1) * tau - k * tau).transpose();
        const double sigma = fast.kernel_width();
        OnlineViterbi viterbi({N, settings.switch_cost, settings.max_decision_lag});
        std::vector<double> self(points_needed, 0.0), d(N);
        std::vector<Index> decided;
        Index t = W - 1;
        auto naive_step = [&](Index window) {
            const Index count = std::min<Index>(N, window - (W - 1) + 1);
            self[window] = reference::block_sum(points, window, window, W, sigma);
            for (Index L = 0; L < count; ++L)
                d[L] = (self[window] - 2 * reference::block_sum(points, window, window - L, W, sigma) +
                        self[window - L]) / double(W * W);
            viterbi.step(d.data(), int(count), decided);
        };
        // Fill the kept set cheaply (only self sums matter for later windows), then time full steps.
        for (; t < N + W - 1; ++t) self[t] = reference::block_sum(points, t, t, W, sigma);
        OnlineViterbi warm({N, settings.switch_cost, settings.max_decision_lag});
        std::swap(viterbi, warm);
        for (Index w = W - 1; w < N + W - 1; ++w) {
            const Index count = std::min<Index>(N, w - (W - 1) + 1);
            std::fill(d.begin(), d.begin() + count, 0.0);
            viterbi.step(d.data(), int(count), decided);
        }
        start = Clock::now();
        for (Index k = 0; k < frames_naive; ++k) naive_step(t++);
        const double naive_seconds = std::chrono::duration<double>(Clock::now() - start).count();
        const double naive_rate = double(frames_naive) / naive_seconds;
        std::printf("naive: %10.1f frames/s  (%.2f ms/frame over %lld frames)\n", naive_rate, 1e3 / naive_rate,
                    (long long)frames_naive);
        std::printf("ratio fast/naive: %.0fx\n", fast_rate / naive_rate);
    }

    // Memory over a 1-hour stream at 30 Hz: the segmenter's memory is fixed by its settings.
    {
        const Index chunk = 9000;
        const RowMatrix block = synthetic_motion(chunk, 2);
        Segmenter hour(settings);
        double rss_10min = 0.0;
        for (Index i = 0; i < hour_frames; ++i) {
            hour.step(block.row(i % chunk).data(), kChannels, output);
            if (i + 1 == hour_frames / 6) rss_10min = peak_rss_mib();
        }
        std::printf("1-hour stream (%lld frames at 30 Hz): peak RSS %.1f MiB after 10 min, %.1f MiB after 60 min\n",
                    (long long)hour_frames, rss_10min, peak_rss_mib());
        std::printf("goal: >= 20000 frames/s fast path: %s\n", fast_rate >= 20000 ? "met" : "NOT met");
    }
    return 0;
}
