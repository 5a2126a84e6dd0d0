#pragma once
// The segmenter's input stage: channel selection, scaling, the invalid-frame policy and block-average
// downsampling. Shared by the segmenter and by anything that must see exactly what the segmenter sees
// (baselines, diagnostics).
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
    int downsample = 1;                 // input frames averaged into one processed frame
    InvalidFramePolicy invalid_frames = InvalidFramePolicy::kSkip;
};

class Preprocessor {
public:
    explicit Preprocessor(const PreprocessorSettings& settings);

    // Takes one input frame (throws primctl::Error on a wrong width). Returns true when a processed frame is
    // complete: it is then in processed() and source_frame() is the input frame number its block started at.
    bool step(const double* frame, int width, StepStatus& status);

    const Vector& processed() const { return processed_; }
    Index source_frame() const { return block_first_; }
    int output_width() const { return channel_count_; }
    Index frames() const { return frames_; }
    Index invalid_frames() const { return invalid_frames_; }
    const PreprocessorSettings& settings() const { return settings_; }

private:
    PreprocessorSettings settings_;
    int channel_count_;
    Vector selected_;
    Vector last_valid_;
    bool have_last_valid_ = false;
    Vector block_sum_;
    Vector processed_;
    int block_frames_ = 0;
    int block_valid_ = 0;
    Index block_first_ = 0;
    Index frames_ = 0;
    Index invalid_frames_ = 0;
};

}  // namespace primctl::segmentation
