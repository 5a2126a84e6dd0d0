#pragma once
// Streaming segmentation of a joint-angle (or any feature) stream into candidate motion primitives:
// preprocessing (channel selection, scaling, resampling to the processing rate: downsampling by time averages,
// upsampling by linear interpolation; invalid-frame policy), time-delay
// embedding, Gaussian kernel densities of sliding windows, and the online Viterbi over window-states.
// One step(frame) per input frame; a boundary is reported, in input frame numbers, once it is final.
#include <string>
#include <vector>

#include "primctl/common/settings_table.hpp"
#include "primctl/common/types.hpp"
#include "primctl/segmentation/online_viterbi.hpp"
#include "primctl/segmentation/preprocessor.hpp"
#include "primctl/segmentation/window_distances.hpp"

namespace primctl::segmentation {

// Defaults are chosen for human motion capture (joint angles in radians, processed at about 30 Hz), for
// primitives rather than behaviours; docs/segmentation.md has the measurements behind them:
// - window_length 30 (1 s): a window must hold about one cycle of a movement (a stride, a jumping jack, an arm
//   circle) for windows within one movement to look alike; 2 s windows find behaviour changes more precisely
//   but give the primitive tree too few segments per movement to learn from.
// - embedding 2 x 3 frames (0.1 s): adds velocity information, so that raising and lowering an arm through the
//   same angles are told apart.
// - kept_windows 300 (10 s): how far back a movement may be recognised as the same; the prototype of a longer
//   movement slides along (online_viterbi.hpp).
// - switch_cost 5: a new segment must improve the fit by 5 (normalised distances, each in [0, 2]) summed over
//   its windows, e.g. 0.2 per window for 25 windows (0.8 s): segments of about 1.3 s (median), long enough for
//   their HMMs to tell movements apart, with the boundary recall of 2.5.
// - max_decision_lag 20 windows (0.67 s): a boundary is final at most about a window after it could first be
//   seen, so that the demonstrator hears what was recognized while still at it. Between 20 and 30 windows what
//   is learned and recognized only fluctuates; at 15 and below decisions are forced before the evidence is in
//   and recognition falls (docs/segmentation.md).
// - kernel width by the rule of thumb of Kohlmorgen & Lemm from the first 200 points (about 7 s) of motion:
//   points where the stream stands still (it moved less than kernel_width_motion, 0.03 rad = 1.7 degrees RMS
//   over its values, between the point and the points a window before and after it) are left out of the rule.
//   A demonstrator standing for the first seconds, or a capture that starts with its calibration pose, gave a
//   width of the sensor's noise, and then no boundary at all once the motion began.
struct SegmenterSettings {  // each field's meaning and range: its table below
    int input_width = 0;
    std::vector<int> channels;
    std::vector<double> channel_scale;
    double downsample = 1;
    int embedding_dimension = 2;
    int embedding_delay = 3;
    int window_length = 30;
    int kept_windows = 300;
    double kernel_width = 0.0;
    double kernel_width_scale = 1.0;
    int kernel_width_neighbours = 0;
    int kernel_width_warmup = 200;
    double kernel_width_motion = 0.03;
    double switch_cost = 5.0;
    int max_decision_lag = 20;
    InvalidFramePolicy invalid_frames = InvalidFramePolicy::kSkip;
};

// Frames are input frames at up to 1 kHz, processed frames after resampling; windows in embedded points.
PRIMCTL_SETTINGS_TABLE(SegmenterSettings, "segmentation",
    // joint_frame_t::MAX_JOINTS is 1024
    PRIMCTL_SETTING(input_width, {1, 4096}, "values per input frame"),
    PRIMCTL_SETTING(channels, "input columns used, in order; empty: all of them"),
    PRIMCTL_SETTING(channel_scale, {-1e6, 1e6}, "one factor per used channel; empty: all 1"),
    // 1 kHz to 1 Hz; whole or not (a 100 Hz capture at 30 Hz: 10 / 3); below 1 a slower stream is upsampled
    // by linear interpolation (25 Hz at 30 Hz: 5 / 6), down to kMinDownsample; preprocessor.hpp
    PRIMCTL_SETTING(downsample, {kMinDownsample, 1000},
                    "input frames per processed frame, whole or not; below 1: interpolated"),
    PRIMCTL_SETTING(embedding_dimension, {1, 100}, "m"),
    PRIMCTL_SETTING(embedding_delay, {1, 10000}, "tau, in processed frames"),
    // The distance tables grow with (window_length + kept_windows)^2: 3000 + 3000 takes about 0.8 GB,
    // 10000 + 300 took 2.6 GB. 3000 processed frames are 100 s at the default 30 Hz.
    PRIMCTL_SETTING(window_length, {2, 3000}, "W, embedded points per window"),
    PRIMCTL_SETTING(kept_windows, {1, 3000}, "N, window-states kept by the online Viterbi"),
    PRIMCTL_SETTING(kernel_width, {0, 1e6}, "sigma; 0: rule of thumb from the first points"),
    PRIMCTL_SETTING(kernel_width_scale, {0, 1e6, true},
                    "rule of thumb: sigma = scale * mean distance to the k nearest points"),
    PRIMCTL_SETTING(kernel_width_neighbours, {0, 10000}, "k; 0: the embedding dimension D (Kohlmorgen & Lemm)"),
    PRIMCTL_SETTING(kernel_width_warmup, {2, 100000},
                    "points the rule of thumb looks at before the first window is formed"),
    // (the values' units: radians for joint angles; a value 1e6 makes every point still)
    PRIMCTL_SETTING(kernel_width_motion, {0, 1e6},
                    "RMS change over a window below which a point is still, left out of the rule; 0: none is"),
    PRIMCTL_SETTING(switch_cost, {0, 1e6}, "C = 2 varsigma^2 log k, in units of the normalised window distance"),
    PRIMCTL_SETTING(max_decision_lag, {1, 1000000}, "windows a switch may stay undecided before it is forced"),
    PRIMCTL_SETTING(invalid_frames, "a frame with a non-finite selected value: skip or hold (preprocessor.hpp)"))

// The preprocessing part of the settings.
PreprocessorSettings preprocessor_settings(const SegmenterSettings& settings);

// (The Segmenter refuses values outside the table's ranges; channel_scale's range is each factor's.)

struct SegmenterCounters {
    Index frames = 0;            // input frames given to step()
    Index invalid_frames = 0;    // of those, with a non-finite selected value
    Index processed_frames = 0;  // after resampling (down or up)
    Index points = 0;            // embedded points
    Index windows = 0;           // windows (and Viterbi steps)
    Index boundaries = 0;        // final boundaries reported
    Index forced_decisions = 0;  // decisions forced by max_decision_lag or the path pool
};

struct SegmenterOutput {
    // Input frame numbers (0-based) at which a new segment starts, decided during this call, increasing.
    std::vector<Index> boundaries;
    // Every boundary before this input frame number has been reported.
    Index decided_until = 0;
};

class Segmenter {
public:
    explicit Segmenter(const SegmenterSettings& settings);

    // Feeds one input frame of settings.input_width values; throws primctl::Error on a wrong width.
    StepStatus step(const double* frame, int width, SegmenterOutput& output);
    // End of stream: reports the remaining boundaries of the best path. The segmenter accepts no more frames.
    void finish(SegmenterOutput& output);

    const SegmenterSettings& settings() const { return settings_; }
    const SegmenterCounters& counters() const { return counters_; }
    // The input stage: the processed frames a step made (counters().processed_frames grew by that many) are its
    // processed(j), j below its completed(), oldest first (several only when upsampling).
    const Preprocessor& preprocessor() const { return preprocessor_; }
    int point_dimension() const { return point_dimension_; }
    // sigma in use, 0 until the rule of thumb has run.
    double kernel_width() const { return kernel_width_; }
    // Points the rule of thumb took (those of motion; all that were held where too few moved).
    Index kernel_width_points() const { return kernel_width_points_; }
    // Points held at most while waiting for enough motion, more than the warm-up (about 67 s at 30 Hz). Held
    // points full of stillness pass their oldest still points on (all but kept_windows + window_length before
    // the first that moved) and wait on; where the stream moved too early in them for that to leave room, the
    // rule takes what there is.
    static constexpr Index kStillPointsHeld = 2000;
    // Points of a still start passed on without the rule of thumb (decided, no boundary among them): the first
    // window the Viterbi sees ends this many points later.
    Index still_points_passed() const { return passed_; }
    // Processed frames before any decision at most while the rule of thumb waits: its held points and the
    // frames the first point's delays reach back over (0 with a fixed kernel width).
    Index held_frames() const { return warmup_.cols() > 0 ? warmup_.cols() + history_length_ - 1 : 0; }
    // Window distances after the last Viterbi step (diagnostics and tests): lag 0 .. available-1.
    const WindowDistances& window_distances() const { return distances_; }
    // Processed frames a boundary is placed before the end of the window that reveals it.
    int boundary_shift() const { return boundary_shift_; }

private:
    void accept_processed(const Vector& values, Index source_frame, SegmenterOutput& output);
    void accept_point(const double* point, SegmenterOutput& output);
    void estimate_kernel_width();
    void mark_motion(Index point);
    bool pass_still_points();
    void run_point(const double* point, SegmenterOutput& output);
    void report(const std::vector<Index>& windows, SegmenterOutput& output);
    Index source_of_window_end(Index point) const;
    Index first_window_point() const { return settings_.window_length - 1; }

    SegmenterSettings settings_;
    int channel_count_;
    Preprocessor preprocessor_;
    int point_dimension_;
    int history_length_;
    int boundary_shift_;
    bool finished_ = false;
    double kernel_width_ = 0.0;
    SegmenterCounters counters_;

    Matrix history_;           // channel_count x history_length ring of processed frames
    Vector point_;
    Matrix warmup_;            // D x points held while the kernel width is not known
    Index warmup_count_ = 0;
    std::vector<char> moving_;  // [held point]: the stream moved there (the rule of thumb takes it)
    Index moving_count_ = 0;
    Matrix rule_points_;       // D x warmup: the points the rule of thumb takes
    Index kernel_width_points_ = 0;
    Index passed_ = 0;         // still points dropped from the front of the held points
    Vector warmup_distances_;
    Index last_boundary_ = 0;
    std::vector<Index> source_frames_;  // ring: processed frame number -> first input frame of its block
    WindowDistances distances_;
    OnlineViterbi viterbi_;
    std::vector<double> window_distance_buffer_;
    std::vector<Index> decided_windows_;
};

}  // namespace primctl::segmentation
