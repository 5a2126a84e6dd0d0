#pragma once
// The segmenter's input stage: channel selection, scaling, the invalid-frame policy and resampling to the
// processing rate: downsampling by a ratio that need not be an integer (a 100 Hz capture processed at 30 Hz),
// upsampling by linear interpolation (a 25 Hz stream processed at 30 Hz). Shared by the segmenter and by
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
    double downsample = 1;              // input frames per processed frame, in [0.01, 1000], not necessarily whole
    InvalidFramePolicy invalid_frames = InvalidFramePolicy::kSkip;
};

// The ratio as the fraction whole + remainder / denominator that the preprocessor steps by exactly, so that
// its blocks (or instants) do not drift over hours: the first convergent of the continued fraction of
// `downsample` that is that double (100 / 30.0 is 10 / 3, 25 / 30.0 is 5 / 6; a whole ratio is itself), else
// the last with a denominator up to a million (then less than 1e-6 off). Throws primctl::Error on a ratio below
// kMinDownsample, above 1e6 or not finite.
struct DownsampleRatio {
    std::int64_t whole = 1, remainder = 0, denominator = 1;
    double value() const { return double(whole) + double(remainder) / double(denominator); }
};
DownsampleRatio downsample_ratio(double downsample);

// The smallest ratio: a stream a hundred times slower than the processing rate (0.3 Hz at 30 Hz). Each input
// frame completes up to ceil(1 / downsample) processed frames, for which the preprocessor allocates room once.
constexpr double kMinDownsample = 0.01;

// Downsampling (a ratio r >= 1): processed frame k is the time average of the input signal over input frames
// [k r, (k + 1) r), input frame i standing for [i, i + 1). A frame wholly inside the block counts with its
// value and weight 1, so that a whole ratio averages blocks of r frames exactly as a plain mean does; a frame
// the block's edge cuts counts with the share of it on each side, valued at the centre of that share on the
// straight line between it and its neighbour on that side (itself alone when the neighbour is invalid or
// missing). A linear ramp thus comes out as the ramp at the blocks' centres, a constant as itself. Frames left
// out by kSkip count for nothing (the block is the average of the rest); a block of nothing but them gives no
// processed frame. n input frames complete floor(n / r) blocks; a block's source frame is the first input
// frame with a share in it.
//
// Upsampling (r < 1): processed frame k is the input signal at input frame k r (input frame i at time i /
// frame rate, processed frame k at time k / processing rate), on the straight line between the two input
// frames around it (input frame k r itself when k r is whole). Its source frame is the input frame at or before
// it, floor(k r); it is complete once the input frame after that one is in (frame k r itself when whole), so
// that one input frame may complete several. Where one of the two frames is left out by kSkip it is the other
// alone; where both are (or k r is a skipped frame), there is no processed frame. n >= 1 input frames complete
// floor((n - 1) / r) + 1 processed frames. Values are interpolated as they are: an angle that wraps between
// two frames (179 to -179 degrees) is interpolated through 0, as a block straddling the wrap averages it.
class Preprocessor {
public:
    explicit Preprocessor(const PreprocessorSettings& settings);

    // Takes one input frame (throws primctl::Error on a wrong width). Returns how many processed frames it
    // completed (this frame, frames() - 1, completed them): at most one when downsampling, up to
    // max_completed() when upsampling. They are processed(j) with their source frames source_frame(j), j below
    // that count, oldest first; processed() and source_frame() are the newest processed frame so far.
    int step(const double* frame, int width, StepStatus& status);

    const Vector& processed(int j) const { return outputs_[static_cast<size_t>(j)]; }
    Index source_frame(int j) const { return sources_[static_cast<size_t>(j)]; }
    const Vector& processed() const { return outputs_[static_cast<size_t>(newest_)]; }
    Index source_frame() const { return sources_[static_cast<size_t>(newest_)]; }
    int completed() const { return completed_; }
    int max_completed() const { return static_cast<int>(outputs_.size()); }
    bool upsamples() const { return ratio_.whole == 0; }
    int output_width() const { return channel_count_; }
    Index frames() const { return frames_; }
    Index invalid_frames() const { return invalid_frames_; }
    const PreprocessorSettings& settings() const { return settings_; }

private:
    void add(double weight, const Vector& value);
    void downsample_step(Index frame_number, bool counts);
    void upsample_step(Index frame_number, bool counts);
    void emit(Index source);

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
    // The processed frames the last step completed (room for max_completed(), allocated once) and their sources.
    std::vector<Vector> outputs_;
    std::vector<Index> sources_;
    int completed_ = 0;
    int newest_ = 0;                  // the newest processed frame so far, in outputs_
    double block_weight_ = 0.0;
    Index open_first_ = 0;            // of the open block
    // The open block ends at input frame end_whole_ + end_remainder_ / denominator; upsampling, the next
    // processed frame lies there.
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
