#include "primctl/segmentation/preprocessor.hpp"

#include <cmath>

#include "primctl/common/error.hpp"

namespace primctl::segmentation {

namespace {

// No capture is a million times faster than its processing; the bound keeps whole * denominator in range.
// (The settings table bounds downsample tighter, to [kMinDownsample, 1000].)
constexpr double kMaxRatio = 1e6;
constexpr std::int64_t kMaxDenominator = 1000000;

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
    downsample_ratio(s.downsample);
    return s;
}

}  // namespace

DownsampleRatio downsample_ratio(double downsample) {
    require(std::isfinite(downsample) && downsample >= kMinDownsample && downsample <= kMaxRatio,
            "downsample must be >= ", kMinDownsample, " and <= ", kMaxRatio, ", got ", downsample);
    // The continued fraction's convergents, up to the first that is the double itself (10 / 3 for 100 / 30.0)
    // or the last with a denominator up to kMaxDenominator (then less than 1 / kMaxDenominator off).
    std::int64_t p0 = 0, q0 = 1, p1 = 1, q1 = 0;
    double x = downsample;
    for (int term = 0; term < 64; ++term) {
        const double a = std::floor(x);
        if (q1 > 0 && a * double(q1) + double(q0) > double(kMaxDenominator)) break;
        const auto whole = static_cast<std::int64_t>(a);
        const std::int64_t p2 = whole * p1 + p0, q2 = whole * q1 + q0;
        p0 = p1, q0 = q1, p1 = p2, q1 = q2;
        const double rest = x - a;
        if (double(p1) / double(q1) == downsample || rest <= 0) break;
        x = 1.0 / rest;
    }
    return DownsampleRatio{p1 / q1, p1 % q1, q1};
}

Preprocessor::Preprocessor(const PreprocessorSettings& settings)
    : settings_(validated(settings)),
      ratio_(downsample_ratio(settings.downsample)),
      channel_count_(settings.channels.empty() ? settings.input_width : static_cast<int>(settings.channels.size())) {
    selected_ = Vector::Zero(channel_count_);
    last_valid_ = Vector::Zero(channel_count_);
    previous_ = Vector::Zero(channel_count_);
    piece_ = Vector::Zero(channel_count_);
    block_sum_ = Vector::Zero(channel_count_);
    // Downsampling, a step completes one block at most; upsampling, the processed frames in (i - 1, i] for
    // input frame i: ceil(1 / r) at most.
    const std::int64_t most =
        upsamples() ? (ratio_.denominator + ratio_.remainder - 1) / ratio_.remainder : std::int64_t(1);
    outputs_.assign(static_cast<size_t>(most), Vector::Zero(channel_count_));
    sources_.assign(static_cast<size_t>(most), 0);
    // Downsampling, the first block ends at r; upsampling, the first processed frame lies at input frame 0.
    end_whole_ = ratio_.whole;
    end_remainder_ = upsamples() ? 0 : ratio_.remainder;
}

void Preprocessor::add(double weight, const Vector& value) {
    if (weight == 1.0) block_sum_ += value;  // a whole frame: a whole ratio sums exactly as a plain mean does
    else block_sum_ += weight * value;
    block_weight_ += weight;
}

int Preprocessor::step(const double* frame, int width, StepStatus& status) {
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
    const bool counts = status != StepStatus::kInvalidSkipped;
    completed_ = 0;
    if (upsamples()) upsample_step(frame_number, counts);
    else downsample_step(frame_number, counts);
    previous_ = selected_;
    have_previous_ = counts;
    return completed_;
}

void Preprocessor::emit(Index source) {
    sources_[static_cast<size_t>(completed_)] = source;
    newest_ = completed_++;
}

void Preprocessor::downsample_step(Index frame_number, bool counts) {
    // The previous frame's share past the last block's end, valued on the line from it to this frame.
    if (carried_length_ > 0) {
        if (have_previous_) {
            piece_ = previous_;
            if (counts) piece_ += (carried_centre_ - 0.5) * (selected_ - previous_);
            add(carried_length_, piece_);
        }
        carried_length_ = 0.0;
    }
    bool ends = false;
    Index next_first = frame_number + 1;
    if (end_whole_ > frame_number) {
        // This frame lies wholly in the open block (which may end with it).
        if (counts) add(1.0, selected_);
        ends = end_whole_ == frame_number + 1 && end_remainder_ == 0;
    } else {
        // The block ends inside this frame (end_whole_ == frame_number): the share before the end is valued on
        // the line from the previous frame, the one after it is carried into the next block.
        const double before = double(end_remainder_) / double(ratio_.denominator);
        if (counts) {
            piece_ = selected_;
            if (have_previous_) piece_ += (before / 2 - 0.5) * (selected_ - previous_);
            add(before, piece_);
        }
        carried_length_ = 1.0 - before;
        carried_centre_ = (1.0 + before) / 2;
        ends = true;
        next_first = frame_number;
    }
    if (!ends) return;

    if (block_weight_ > 0) {
        outputs_[0] = block_sum_ / block_weight_;
        emit(open_first_);
    }
    open_first_ = next_first;
    block_sum_.setZero();
    block_weight_ = 0.0;
    end_whole_ += ratio_.whole;
    end_remainder_ += ratio_.remainder;
    if (end_remainder_ >= ratio_.denominator) {
        end_remainder_ -= ratio_.denominator;
        ++end_whole_;
    }
}

void Preprocessor::upsample_step(Index frame_number, bool counts) {
    // Every processed frame at an input frame in (frame_number - 1, frame_number]: those at or before the
    // previous frame were completed by it. end_whole_ + end_remainder_ / denominator is the next one's.
    while (end_whole_ < frame_number || (end_whole_ == frame_number && end_remainder_ == 0)) {
        Vector& out = outputs_[static_cast<size_t>(completed_)];
        const Index source = end_whole_;
        if (end_remainder_ == 0) {
            // At this very frame: its value, none where it is skipped.
            if (counts) {
                out = selected_;
                emit(source);
            }
        } else if (have_previous_ && counts) {
            // Between the previous frame and this one (end_whole_ == frame_number - 1), on the line between them.
            const double at = double(end_remainder_) / double(ratio_.denominator);
            out = previous_ + at * (selected_ - previous_);
            emit(source);
        } else if (have_previous_ || counts) {
            out = have_previous_ ? previous_ : selected_;  // one of the two skipped: the other alone
            emit(source);
        }
        end_remainder_ += ratio_.remainder;
        if (end_remainder_ >= ratio_.denominator) {
            end_remainder_ -= ratio_.denominator;
            ++end_whole_;
        }
    }
}

}  // namespace primctl::segmentation
