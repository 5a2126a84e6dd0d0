#include "primctl/segmentation/segmenter.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "primctl/common/error.hpp"

using namespace primctl;
using namespace primctl::segmentation;

namespace {

// Three channels; every `length` frames the motion changes (frequency and amplitude of sinusoids): a crude
// stand-in for successive movements.
RowMatrix piecewise_motion(int n, int length, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 0.02);
    RowMatrix frames(n, 3);
    const double freq[4] = {0.35, 0.8, 0.5, 1.2};  // radians per frame: periods of 5 to 18 frames
    const double amp[4] = {1.0, 0.4, 1.6, 0.8};
    for (int i = 0; i < n; ++i) {
        const int r = (i / length) % 4;
        for (int c = 0; c < 3; ++c) frames(i, c) = amp[r] * std::sin(freq[r] * i * (c + 1) + c) + noise(rng);
    }
    return frames;
}

SegmenterSettings small_settings(int width) {
    SegmenterSettings s;
    s.input_width = width;
    s.window_length = 30;
    s.kept_windows = 150;
    s.embedding_dimension = 2;
    s.embedding_delay = 2;
    s.kernel_width_warmup = 80;
    s.switch_cost = 2.0;
    return s;
}

std::vector<Index> run(Segmenter& segmenter, const RowMatrix& frames) {
    std::vector<Index> all;
    SegmenterOutput output;
    for (Index i = 0; i < frames.rows(); ++i) {
        segmenter.step(frames.row(i).data(), static_cast<int>(frames.cols()), output);
        all.insert(all.end(), output.boundaries.begin(), output.boundaries.end());
    }
    segmenter.finish(output);
    all.insert(all.end(), output.boundaries.begin(), output.boundaries.end());
    return all;
}

// A boundary within 30 frames of each change of piecewise_motion(n, length) that begins at frame `start`.
void expect_a_boundary_near_each_change(const std::vector<Index>& boundaries, int start, int length, int n) {
    for (int change = length; change < n; change += length) {
        bool found = false;
        for (Index b : boundaries) found = found || std::abs(b - (start + change)) <= 30;
        EXPECT_TRUE(found) << "no boundary near frame " << start + change;
    }
}

}  // namespace

TEST(Segmenter, FindsEveryChangeOfMotion) {
    const int length = 300;
    const RowMatrix frames = piecewise_motion(1500, length, 1);
    Segmenter segmenter(small_settings(3));
    const std::vector<Index> boundaries = run(segmenter, frames);
    expect_a_boundary_near_each_change(boundaries, 0, length, 1500);
    EXPECT_LE(boundaries.size(), 8u) << "4 changes of motion; a boundary every few frames is no segmentation";
    EXPECT_GT(segmenter.kernel_width(), 0.0);
}

TEST(Segmenter, BoundariesAreInInputFramesWhenDownsampling) {
    const RowMatrix frames = piecewise_motion(1200, 200, 2);
    // The same motion at four times the frame rate, segmented with downsample = 4.
    RowMatrix fast(4800, 3);
    for (int i = 0; i < 4800; ++i) fast.row(i) = frames.row(i / 4);
    SegmenterSettings settings = small_settings(3);
    Segmenter plain(settings);
    settings.downsample = 4;
    Segmenter downsampled(settings);
    const std::vector<Index> a = run(plain, frames);
    const std::vector<Index> b = run(downsampled, fast);
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) EXPECT_EQ(b[i], 4 * a[i]);
}

TEST(Segmenter, BoundariesAreInInputFramesAtAFractionalRatio) {
    // Four movements in turn, every 200 frames, sampled at 30 Hz and at 100 Hz (frame i of the fast stream at
    // time (i + 1/2) / r - 1/2 of the slow one, r = 10/3: processed frame k is then the average of the motion
    // about time k), segmented with downsample = 1 and 10/3.
    const double ratio = 100.0 / 30.0;
    const auto motion = [](double t, double* x) {
        const double freq[4] = {0.35, 0.2, 0.5, 0.25};  // radians per slow frame: periods of 12 to 31 frames
        const double amp[4] = {1.0, 0.4, 1.6, 0.8};
        const int r = (static_cast<int>(std::floor(t / 200.0)) % 4 + 4) % 4;
        for (int c = 0; c < 3; ++c) x[c] = amp[r] * std::sin(freq[r] * t * (c + 1) / 2 + c);
    };
    RowMatrix slow(1200, 3), fast(4000, 3);
    for (Index i = 0; i < slow.rows(); ++i) motion(double(i), slow.row(i).data());
    for (Index i = 0; i < fast.rows(); ++i) motion((double(i) + 0.5) / ratio - 0.5, fast.row(i).data());
    SegmenterSettings settings = small_settings(3);
    Segmenter plain(settings);
    settings.downsample = ratio;
    Segmenter downsampled(settings);
    const std::vector<Index> a = run(plain, slow);
    const std::vector<Index> b = run(downsampled, fast);
    EXPECT_EQ(downsampled.counters().processed_frames, 1200);
    ASSERT_GE(a.size(), 4u);
    ASSERT_EQ(a.size(), b.size());
    // In the fast stream's input frames: within a processed frame of r times the slow one's.
    for (size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(double(b[i]), ratio * double(a[i]), ratio) << i;
}

namespace {

// Four movements in turn, every 200 frames (time in frames of a 30 Hz stream): the motion at time t.
void four_movements(double t, double* x) {
    const double freq[4] = {0.35, 0.2, 0.5, 0.25};  // radians per 30 Hz frame: periods of 12 to 31 frames
    const double amp[4] = {1.0, 0.4, 1.6, 0.8};
    const int r = (static_cast<int>(std::floor(t / 200.0)) % 4 + 4) % 4;
    for (int c = 0; c < 3; ++c) x[c] = amp[r] * std::sin(freq[r] * t * (c + 1) / 2 + c);
}

// The motion sampled at 25 Hz: frame j at time j * 30 / 25.
RowMatrix at_25_hz(Index frames) {
    RowMatrix x(frames, 3);
    for (Index j = 0; j < frames; ++j) four_movements(double(j) * 30.0 / 25.0, x.row(j).data());
    return x;
}

}  // namespace

TEST(Segmenter, BoundariesAreInInputFramesForAStreamSlowerThanTheProcessingRate) {
    // The same motion sampled at 30 Hz and at 25 Hz, segmented with downsample = 1 and 5/6: processed frame k
    // of the 25 Hz stream is the motion at time k interpolated between the two frames around it, and a boundary
    // is the input frame at or before its processed frame's time.
    const double ratio = 25.0 / 30.0;
    RowMatrix at30(1200, 3);
    for (Index i = 0; i < at30.rows(); ++i) four_movements(double(i), at30.row(i).data());
    const RowMatrix at25 = at_25_hz(1000);
    SegmenterSettings settings = small_settings(3);
    // (At small_settings' switch cost 2, two of its 25 boundaries 12 frames apart at 30 Hz were one at 25 Hz:
    // the interpolated frames are not the 30 Hz samples, a sinusoid of 8 frames per period 10 % off between
    // two; at 3 every boundary of either has its match.)
    settings.switch_cost = 3.0;
    Segmenter plain(settings);
    settings.downsample = ratio;
    Segmenter upsampled(settings);
    const std::vector<Index> a = run(plain, at30);
    const std::vector<Index> b = run(upsampled, at25);
    EXPECT_EQ(upsampled.counters().frames, 1000);
    EXPECT_EQ(upsampled.counters().processed_frames, 999 * 6 / 5 + 1);  // up to time 999 * 6/5 = 1198.8
    ASSERT_GE(a.size(), 4u);
    ASSERT_EQ(a.size(), b.size());
    // At the same times within an input frame of the 25 Hz stream; most (a boundary at the same processed
    // frame) at the input frame at or before the 30 Hz one's time.
    size_t at_or_before = 0;
    for (size_t i = 0; i < a.size(); ++i) {
        EXPECT_NEAR(double(b[i]), ratio * double(a[i]), 1.0) << i << ": " << a[i] << " at 30 Hz, " << b[i];
        at_or_before += b[i] == Index(std::floor(ratio * double(a[i]) + 1e-9)) ? 1 : 0;
    }
    EXPECT_GE(at_or_before, a.size() * 3 / 4);
}

TEST(Segmenter, InvalidFramesOfAStreamSlowerThanTheProcessingRateAreSkippedOrHeld) {
    // One frame in 53 of the 25 Hz stream invalid, skipped (the processed frames beside it take the other
    // frame alone, the one at it is left out) or held: every invalid frame is counted, and the boundaries are
    // those of the clean stream.
    const RowMatrix clean = at_25_hz(1000);
    RowMatrix dirty = clean;
    Index invalid = 0;
    for (Index j = 37; j < dirty.rows(); j += 53, ++invalid) dirty(j, 1) = std::numeric_limits<double>::quiet_NaN();
    SegmenterSettings settings = small_settings(3);
    settings.switch_cost = 3.0;  // as above
    settings.downsample = 25.0 / 30.0;
    Segmenter reference(settings);
    const std::vector<Index> expected = run(reference, clean);
    ASSERT_GE(expected.size(), 4u);
    for (InvalidFramePolicy policy : {InvalidFramePolicy::kSkip, InvalidFramePolicy::kHold}) {
        settings.invalid_frames = policy;
        Segmenter segmenter(settings);
        const std::vector<Index> got = run(segmenter, dirty);
        EXPECT_EQ(segmenter.counters().invalid_frames, invalid);
        // Skipped: the processed frame at each invalid frame (one in five lies on an input frame) is left out.
        Index on_invalid = 0;
        for (Index j = 37; j < dirty.rows(); j += 53) on_invalid += j % 5 == 0 ? 1 : 0;
        EXPECT_EQ(segmenter.counters().processed_frames,
                  reference.counters().processed_frames - (policy == InvalidFramePolicy::kSkip ? on_invalid : 0));
        // Skipped, every boundary is the clean stream's within an input frame. Held (a frame of a sinusoid of 7
        // frames per period repeated: up to an amplitude off), most are.
        size_t matched = 0;
        for (Index b : got) {
            bool near = false;
            for (Index e : expected) near = near || std::abs(b - e) <= 1;
            matched += near ? 1 : 0;
        }
        if (policy == InvalidFramePolicy::kSkip) {
            ASSERT_EQ(got.size(), expected.size());
            for (size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(double(got[i]), double(expected[i]), 1.0) << i;
        } else {
            EXPECT_GE(matched, expected.size() * 3 / 4) << got.size() << " boundaries, " << expected.size();
        }
    }
}

TEST(Segmenter, SkippedInvalidFramesDoNotChangeTheSegmentation) {
    const RowMatrix clean = piecewise_motion(900, 150, 3);
    std::vector<Index> inserted_before;  // clean frame index before which a NaN frame is inserted
    for (Index i = 37; i < 900; i += 53) inserted_before.push_back(i);
    RowMatrix dirty(900 + inserted_before.size(), 3);
    std::vector<Index> dirty_of_clean(900);
    size_t k = 0;
    Index row = 0;
    for (Index i = 0; i < 900; ++i) {
        if (k < inserted_before.size() && inserted_before[k] == i) {
            dirty.row(row++) << 1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity();
            ++k;
        }
        dirty_of_clean[i] = row;
        dirty.row(row++) = clean.row(i);
    }
    Segmenter a(small_settings(3));
    Segmenter b(small_settings(3));
    const std::vector<Index> expected = run(a, clean);
    const std::vector<Index> got = run(b, dirty);
    ASSERT_FALSE(expected.empty());
    ASSERT_EQ(got.size(), expected.size());
    for (size_t i = 0; i < got.size(); ++i) EXPECT_EQ(got[i], dirty_of_clean[expected[i]]);
    EXPECT_EQ(b.counters().invalid_frames, Index(inserted_before.size()));
    EXPECT_EQ(b.counters().processed_frames, 900);
}

TEST(Segmenter, HoldPolicyRepeatsTheLastValidFrame) {
    SegmenterSettings settings = small_settings(3);
    settings.invalid_frames = InvalidFramePolicy::kHold;
    Segmenter segmenter(settings);
    RowMatrix frames = piecewise_motion(400, 100, 4);
    frames(50, 1) = std::numeric_limits<double>::quiet_NaN();
    SegmenterOutput output;
    for (Index i = 0; i < frames.rows(); ++i) {
        const StepStatus status = segmenter.step(frames.row(i).data(), 3, output);
        EXPECT_EQ(status, i == 50 ? StepStatus::kInvalidHeld : StepStatus::kAccepted);
    }
    EXPECT_EQ(segmenter.counters().processed_frames, 400);
    EXPECT_EQ(segmenter.counters().invalid_frames, 1);
}

TEST(Segmenter, UnusedChannelsMayBeInvalid) {
    SegmenterSettings settings = small_settings(4);
    settings.channels = {0, 2, 3};
    Segmenter segmenter(settings);
    const double frame[4] = {0.1, std::numeric_limits<double>::quiet_NaN(), 0.2, 0.3};
    SegmenterOutput output;
    EXPECT_EQ(segmenter.step(frame, 4, output), StepStatus::kAccepted);
    EXPECT_EQ(segmenter.counters().invalid_frames, 0);
}

TEST(Segmenter, WrongFrameWidthNamesBothSizes) {
    Segmenter segmenter(small_settings(3));
    const double frame[2] = {0, 0};
    SegmenterOutput output;
    try {
        segmenter.step(frame, 2, output);
        FAIL() << "expected an error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("frame has 2 values, the segmenter expects 3"), std::string::npos)
            << e.what();
    }
}

TEST(Segmenter, StreamShorterThanAWindowGivesNoBoundary) {
    for (int n : {0, 1, 5, 19, 25}) {
        Segmenter segmenter(small_settings(3));
        const RowMatrix frames = piecewise_motion(n, 100, 5);
        EXPECT_TRUE(run(segmenter, frames).empty()) << n << " frames";
    }
}

// The motion of FindsEveryChangeOfMotion after `still` frames of one pose with a sensor's noise.
RowMatrix after_standing_still(int still, const RowMatrix& motion, unsigned seed) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> noise(0.0, 0.002);
    RowMatrix frames(still + motion.rows(), motion.cols());
    for (int i = 0; i < still; ++i)
        for (Index c = 0; c < motion.cols(); ++c) frames(i, c) = motion(0, c) + noise(rng);
    frames.bottomRows(motion.rows()) = motion;
    return frames;
}

TEST(Segmenter, AStreamThatStartsStandingStillTakesItsKernelWidthFromItsMotion) {
    // The rule of thumb over the first points of a stream that stood still measured the noise: a width 100 times
    // too small, under which every window of the motion is as unlike every other, and no boundary was found.
    const int length = 300, still = 400;
    const RowMatrix motion = piecewise_motion(1500, length, 1);
    Segmenter moving(small_settings(3));
    run(moving, motion);
    Segmenter segmenter(small_settings(3));
    const std::vector<Index> boundaries = run(segmenter, after_standing_still(still, motion, 7));
    EXPECT_NEAR(segmenter.kernel_width(), moving.kernel_width(), 0.25 * moving.kernel_width());
    EXPECT_EQ(segmenter.kernel_width_points(), 80);
    expect_a_boundary_near_each_change(boundaries, still, length, 1500);
    EXPECT_LE(boundaries.size(), 9u);

    SegmenterSettings every_point = small_settings(3);  // the rule over every point, as before
    every_point.kernel_width_motion = 0;
    Segmenter old(every_point);
    run(old, after_standing_still(still, motion, 7));
    EXPECT_LT(old.kernel_width(), 0.05 * moving.kernel_width());
}

TEST(Segmenter, AStreamThatNeverMovesPassesItsStillPointsOnWithinTheHeldPoints) {
    // Nothing moves: the held points fill with stillness, then the oldest still points are passed on (decided,
    // no boundary in them) and the rule of thumb waits for motion; at the stream's end it takes what is held.
    // (Before, the rule took the held points' noise and the stream went on at that width.)
    const RowMatrix motion = piecewise_motion(1, 10, 1);
    const int n = 80 + 3 * int(Segmenter::kStillPointsHeld);
    const RowMatrix frames = after_standing_still(n - 1, motion, 3);
    Segmenter segmenter(small_settings(3));
    const Index held = segmenter.held_frames();
    SegmenterOutput output;
    Index decided = 0;
    for (Index i = 0; i < frames.rows(); ++i) {
        segmenter.step(frames.row(i).data(), 3, output);
        EXPECT_TRUE(output.boundaries.empty()) << "frame " << i;
        EXPECT_GE(output.decided_until, decided) << "frame " << i;
        decided = output.decided_until;
    }
    EXPECT_EQ(segmenter.kernel_width(), 0.0);
    EXPECT_EQ(segmenter.held_frames(), held);
    EXPECT_GT(segmenter.still_points_passed(), 0);
    // Decided up to the held points before the newest frame at most: decisions go on.
    EXPECT_GE(decided, n - held) << "decisions stopped after the held points";
    segmenter.finish(output);  // (the noise's width then: the noise may give boundaries of its own)
    EXPECT_GT(segmenter.kernel_width(), 0.0);
    EXPECT_EQ(segmenter.kernel_width_points() + segmenter.still_points_passed(), segmenter.counters().points);
}

TEST(Segmenter, AStreamStandingStillLongerThanTheHeldPointsTakesItsKernelWidthFromItsMotion) {
    // Standing longer than the held points: the rule took them all, the noise's width, and no boundary was found
    // in the motion that followed.
    const int length = 300, still = 80 + int(Segmenter::kStillPointsHeld) + 700;
    const RowMatrix motion = piecewise_motion(1500, length, 1);
    Segmenter moving(small_settings(3));
    const std::vector<Index> alone = run(moving, motion);
    Segmenter segmenter(small_settings(3));
    const std::vector<Index> boundaries = run(segmenter, after_standing_still(still, motion, 7));
    EXPECT_NEAR(segmenter.kernel_width(), moving.kernel_width(), 0.25 * moving.kernel_width());
    EXPECT_EQ(segmenter.kernel_width_points(), 80);
    expect_a_boundary_near_each_change(boundaries, still, length, 1500);
    EXPECT_LE(boundaries.size(), 9u);
    for (size_t i = 1; i < boundaries.size(); ++i) EXPECT_LT(boundaries[i - 1], boundaries[i]);
}

TEST(Segmenter, ASignalTooLargeForTheKernelWidthIsRefusedSayingSo) {
    // Its squared distances overflow: the rule of thumb gave inf, refused as "kernel_width must be a positive
    // number, got inf", a setting nobody gave.
    Segmenter segmenter(small_settings(3));
    const RowMatrix frames = piecewise_motion(200, 50, 3) * 1e200;
    try {
        run(segmenter, frames);
        FAIL() << "expected an error";
    } catch (const Error& e) {
        const std::string message = e.what();
        EXPECT_NE(message.find("the signal's values are too large for the segmenter"), std::string::npos) << message;
        EXPECT_NE(message.find("scale the signal down"), std::string::npos) << message;
    }
}

TEST(Segmenter, RejectsInvalidSettings) {
    SegmenterSettings s = small_settings(3);
    s.channels = {0, 5};
    EXPECT_THROW(Segmenter{s}, Error);
    s = small_settings(3);
    s.channel_scale = {1.0};
    EXPECT_THROW(Segmenter{s}, Error);
    s = small_settings(3);
    s.downsample = 0;
    EXPECT_THROW(Segmenter{s}, Error);
}

TEST(Segmenter, EveryNumericSettingHasARangeAndTheMessageNamesSettingValueAndRange) {
    SegmenterSettings s = small_settings(3);
    s.window_length = 1000000000;
    try {
        Segmenter{s};
        FAIL() << "a window of a billion points was accepted";
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "window_length = 1000000000 is out of range [2, 3000]");
    }
    s = small_settings(3);
    s.switch_cost = std::nan("");
    EXPECT_THROW(Segmenter{s}, Error);
    s = small_settings(3);
    s.kernel_width_scale = 0;
    try {
        Segmenter{s};
        FAIL();
    } catch (const Error& e) {
        EXPECT_STREQ(e.what(), "kernel_width_scale = 0 is out of range (0, 1000000]");
    }
    s = small_settings(3);
    s.channel_scale = {1.0, 1e300, 1.0};
    EXPECT_THROW(Segmenter{s}, Error);
    // Every numeric field but the derived ones has a range.
    for (const std::string& name : setting_names<SegmenterSettings>()) {
        if (name == "channels" || name == "invalid_frames") continue;
        EXPECT_NO_THROW(range_named(setting_ranges<SegmenterSettings>(), name)) << name;
    }
}

TEST(Segmenter, FinishedSegmenterRefusesFrames) {
    Segmenter segmenter(small_settings(3));
    SegmenterOutput output;
    segmenter.finish(output);
    const double frame[3] = {0, 0, 0};
    EXPECT_THROW(segmenter.step(frame, 3, output), Error);
}
