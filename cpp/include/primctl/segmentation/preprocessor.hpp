#pragma once
// The segmenter's input stage: channel selection, scaling, the invalid-frame policy and downsampling by a
// ratio that need not be an integer (a 100 Hz capture processed at 30 Hz). Shared by the segmenter and by
// anything that must see exactly what the segmenter sees (baselines, diagnostics).
#include <cstdint>
#include <vector>

#include "primctl/common/settings_table.hpp"
#include "primctl/common/types.hpp"

namespace primctl::segmentation {

// What happens to a frame with a non-finite value in a selected channel (an occluded marker upstream, a
// dropped packet): kSkip leaves it out (the stream is shorter, nothing is invented); kHold repeats the last
// valid frame in its place. Either way the frame is counted, and no non-finite value reaches the kernels.
enum class InvalidFramePolicy { kSkip, kHold };
PRIMCTL_ENUM_NAMES(InvalidFramePolicy, {InvalidFramePolicy::kSkip, "skip"}, {InvalidFramePolicy::kHold, "hold"})

enum class StepStatus { kAccepted, kInvalidSkipped, kInvalidHeld };

struct PreprocessorSettings {
    int input_width = 0;                // values per input frame
    std::vector<int> channels;          // input columns used, in order; empty: all of them
    std::vector<double> channel_scale;  // one factor per used channel; empty: all 1
    double downsample = 1;              // input frames per processed frame, >= 1, not necessarily whole
    InvalidFramePolicy invalid_frames = InvalidFramePolicy::kSkip;
};

// The downsampling ratio as the fraction whole + remainder / denominator that the preprocessor steps by
// exactly, so that its blocks do not drift over hours: the first convergent of the continued fraction of
// `downsample` that is that double (100 / 30.0 is 10 / 3; a whole ratio is itself), else the last with a
// denominator up to a million (then less than 1e-6 off). Throws primctl::Error on a ratio below 1, above 1e6 or
// not finite.
struct DownsampleRatio {
    std::int64_t whole = 1, remainder = 0, denominator = 1;
    double value() const { return double(whole) + double(remainder) / double(denominator); }
};
DownsampleRatio downsample_ratio(double downsample);

// Processed frame k is the time average of the input signal over input frames [k r, (k + 1) r), r the ratio:
// input frame i stands for [i, i + 1). A frame wholly inside the block counts with its value and weight 1, so
// that a whole ratio averages blocks of r frames exactly as a plain mean does; a frame the block's edge cuts
// counts with the share of it on each side, valued at the centre of that share on the straight line between
// it and its neighbour on that side (itself alone when the neighbour is invalid or missing). A linear ramp
// thus comes out as the ramp at the blocks' centres, a constant as itself. Frames left out by kSkip count for
// nothing (the block is the average of the rest); a block of nothing but them gives no processed frame.
// n input frames complete floor(n / r) blocks.
class Preprocessor {
public:
    explicit Preprocessor(const PreprocessorSettings& settings);

    // Takes one input frame (throws primctl::Error on a wrong width). Returns true when a processed frame is
    // complete: it is then in processed(), source_frame() is the first input frame with a share in its block,
    // and this frame (frames() - 1) completed it.
    bool step(const double* frame, int width, StepStatus& status);

    const Vector& processed() const { return processed_; }
    Index source_frame() const { return block_first_; }
    int output_width() const { return channel_count_; }
    Index frames() const { return frames_; }
    Index invalid_frames() const { return invalid_frames_; }
    const PreprocessorSettings& settings() const { return settings_; }

private:
    void add(double weight, const Vector& value);

    PreprocessorSettings settings_;
    DownsampleRatio ratio_;
    int channel_count_;
    Vector selected_;
    Vector last_valid_;
    bool have_last_valid_ = false;
    Vector previous_;                 // the previous input frame's values, if it counted (not skipped)
    bool have_previous_ = false;
    Vector piece_;
    Vector block_sum_;
    Vector processed_;
    double block_weight_ = 0.0;
    Index block_first_ = 0;           // of the block completed last
    Index open_first_ = 0;            // of the open block
    // The open block ends at input frame end_whole_ + end_remainder_ / denominator.
    Index end_whole_ = 1;
    std::int64_t end_remainder_ = 0;
    // The part of the previous frame past the last block's end (its length, the centre of that part within the
    // frame), counted into the open block once the next frame is known.
    double carried_length_ = 0.0;
    double carried_centre_ = 0.0;
    Index frames_ = 0;
    Index invalid_frames_ = 0;
};

}  // namespace primctl::segmentation
