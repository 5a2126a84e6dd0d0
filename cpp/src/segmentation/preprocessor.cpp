#include "primctl/segmentation/preprocessor.hpp"

#include <cmath>

#include "primctl/common/error.hpp"

namespace primctl::segmentation {

namespace {

const PreprocessorSettings& validated(const PreprocessorSettings& s) {
    require(s.input_width >= 1, "input_width must be >= 1, got ", s.input_width);
    for (size_t i = 0; i < s.channels.size(); ++i) {
        require(s.channels[i] >= 0 && s.channels[i] < s.input_width, "channels[", i, "] = ", s.channels[i],
                " is outside the input frame of width ", s.input_width);
    }
    const size_t used = s.channels.empty() ? size_t(s.input_width) : s.channels.size();
    require(s.channel_scale.empty() || s.channel_scale.size() == used, "channel_scale has ",
            s.channel_scale.size(), " values for ", used, " channels");
    for (size_t i = 0; i < s.channel_scale.size(); ++i) {
        require(std::isfinite(s.channel_scale[i]), "channel_scale[", i, "] is not finite: ", s.channel_scale[i]);
    }
    require(s.downsample >= 1, "downsample must be >= 1, got ", s.downsample);
    return s;
}

}  // namespace

Preprocessor::Preprocessor(const PreprocessorSettings& settings)
    : settings_(validated(settings)),
      channel_count_(settings.channels.empty() ? settings.input_width : static_cast<int>(settings.channels.size())) {
    selected_ = Vector::Zero(channel_count_);
    last_valid_ = Vector::Zero(channel_count_);
    block_sum_ = Vector::Zero(channel_count_);
    processed_ = Vector::Zero(channel_count_);
}

bool Preprocessor::step(const double* frame, int width, StepStatus& status) {
    require(width == settings_.input_width, "frame has ", width, " values, the segmenter expects ",
            settings_.input_width);
    const Index frame_number = frames_++;
    bool valid = true;
    for (int c = 0; c < channel_count_; ++c) {
        const int column = settings_.channels.empty() ? c : settings_.channels[c];
        const double scale = settings_.channel_scale.empty() ? 1.0 : settings_.channel_scale[c];
        const double value = frame[column] * scale;
        valid = valid && std::isfinite(value);
        selected_[c] = value;
    }
    status = StepStatus::kAccepted;
    if (!valid) {
        ++invalid_frames_;
        if (settings_.invalid_frames == InvalidFramePolicy::kHold && have_last_valid_) {
            selected_ = last_valid_;
            status = StepStatus::kInvalidHeld;
        } else {
            status = StepStatus::kInvalidSkipped;
        }
    } else {
        last_valid_ = selected_;
        have_last_valid_ = true;
    }

    if (block_frames_ == 0) block_first_ = frame_number;
    ++block_frames_;
    if (status != StepStatus::kInvalidSkipped) {
        block_sum_ += selected_;
        ++block_valid_;
    }
    if (block_frames_ < settings_.downsample) return false;
    const bool complete = block_valid_ > 0;
    if (complete) processed_ = block_sum_ / double(block_valid_);
    block_sum_.setZero();
    block_frames_ = 0;
    block_valid_ = 0;
    return complete;
}

}  // namespace primctl::segmentation
