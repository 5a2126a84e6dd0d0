// primd's frame numbering (cpp/primd/frame_clock.hpp): gaps, late packets and restarted or absurd counters.
#include "frame_clock.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <random>
#include <vector>

#include "primctl/common/error.hpp"

using namespace primd;

namespace {
constexpr std::int64_t kMax = std::numeric_limits<std::int64_t>::max();
constexpr std::int64_t kMin = std::numeric_limits<std::int64_t>::min();

// Every observed frame is used or late, nothing else.
void expect_counts_add_up(const FrameClock& c, std::int64_t observed) {
    EXPECT_EQ(c.counters().used + c.counters().out_of_order, observed);
}
}  // namespace

TEST(FrameClock, ConsecutiveFramesAndGapsWithinAStream) {
    FrameClock c;
    EXPECT_EQ(c.observe(100), FrameVerdict::kFirst);
    EXPECT_EQ(c.observe(101), FrameVerdict::kNext);
    EXPECT_EQ(c.observe(105), FrameVerdict::kNext);  // 102..104 lost
    EXPECT_EQ(c.observe(105 + 10000 + 1), FrameVerdict::kNext);  // the longest plausible gap
    EXPECT_EQ(c.counters().missing, 3 + 10000);
    EXPECT_EQ(c.counters().restarts, 0);
    expect_counts_add_up(c, 4);
}

TEST(FrameClock, AReorderedPacketWithinTheToleranceIsLateAndDropped) {
    FrameClock c;
    for (std::int64_t f = 0; f <= 50; ++f) c.observe(f);
    EXPECT_EQ(c.observe(50), FrameVerdict::kLate);       // repeated
    EXPECT_EQ(c.observe(50 - 32), FrameVerdict::kLate);  // the tolerance's edge
    EXPECT_EQ(c.observe(51), FrameVerdict::kNext);
    EXPECT_EQ(c.last(), 51);
    EXPECT_EQ(c.counters().out_of_order, 2);
    EXPECT_EQ(c.counters().missing, 0);
    expect_counts_add_up(c, 54);
}

TEST(FrameClock, ACounterRestartedAtZeroIsANewStreamNotMillionsOfLateFrames) {
    // A second `primctl replay` into the same listening session.
    FrameClock c;
    for (std::int64_t f = 0; f < 2465; ++f) c.observe(f);
    EXPECT_EQ(c.observe(0), FrameVerdict::kRestart);
    for (std::int64_t f = 1; f < 2465; ++f) ASSERT_EQ(c.observe(f), FrameVerdict::kNext) << f;
    EXPECT_EQ(c.counters().restarts, 1);
    EXPECT_EQ(c.counters().out_of_order, 0);
    EXPECT_EQ(c.counters().missing, 0);
    expect_counts_add_up(c, 2 * 2465);
}

TEST(FrameClock, OneAbsurdNumberCostsOneRestartAndTheStreamGoesOn) {
    // Before: frame 2^63 - 1 made every later frame "out of order" and missing overflowed to -9.2e18.
    FrameClock c;
    for (std::int64_t f = 0; f < 10; ++f) c.observe(f);
    EXPECT_EQ(c.observe(kMax), FrameVerdict::kRestart);
    EXPECT_EQ(c.observe(10), FrameVerdict::kRestart);  // back to the real stream
    EXPECT_EQ(c.observe(11), FrameVerdict::kNext);
    EXPECT_EQ(c.counters().restarts, 2);
    EXPECT_EQ(c.counters().missing, 0);
    EXPECT_EQ(c.counters().out_of_order, 0);
}

TEST(FrameClock, TheExtremesOfInt64DoNotOverflow) {
    FrameClock c;
    EXPECT_EQ(c.observe(kMin), FrameVerdict::kFirst);
    EXPECT_EQ(c.observe(kMax), FrameVerdict::kRestart);  // kMax - kMin does not fit in int64
    EXPECT_EQ(c.observe(kMin), FrameVerdict::kRestart);
    EXPECT_EQ(c.observe(kMin + 1), FrameVerdict::kNext);
    EXPECT_EQ(c.observe(kMin), FrameVerdict::kLate);
    FrameClock d;
    d.observe(kMax - 1);
    EXPECT_EQ(d.observe(kMax), FrameVerdict::kNext);
    EXPECT_EQ(d.observe(kMax), FrameVerdict::kLate);
    EXPECT_EQ(d.observe(-1), FrameVerdict::kRestart);
    EXPECT_GE(d.counters().missing, 0);
}

TEST(FrameClock, JumpsBeyondThePlausibleGapEitherWayAreRestarts) {
    FrameClock c;
    c.observe(1000000);
    EXPECT_EQ(c.observe(1000000 + 10000 + 2), FrameVerdict::kRestart);  // one past the longest gap
    EXPECT_EQ(c.observe(1000000 + 10000 + 2 - 33), FrameVerdict::kRestart);  // one past the tolerance back
    EXPECT_EQ(c.observe(5), FrameVerdict::kRestart);
    EXPECT_EQ(c.counters().missing, 0);
    EXPECT_EQ(c.counters().restarts, 3);
}

TEST(FrameClock, RandomNumbersAlwaysAddUpAndNeverOverflow) {
    std::mt19937_64 rng(3);
    FrameClock c;
    std::int64_t observed = 0, f = 0;
    for (int i = 0; i < 200000; ++i) {
        const int kind = static_cast<int>(rng() % 10);
        if (kind < 6) f += 1;
        else if (kind == 6) f += static_cast<std::int64_t>(rng() % 20000);
        else if (kind == 7) f -= static_cast<std::int64_t>(rng() % 64);
        else f = static_cast<std::int64_t>(rng());  // anything, extremes included
        c.observe(f);
        ++observed;
        ASSERT_GE(c.counters().missing, 0);
    }
    expect_counts_add_up(c, observed);
    EXPECT_GT(c.counters().restarts, 0);
}

TEST(FrameClock, TwoSourcesSendingAtOnceKeepOneStreamAndDropTheOthersFrames) {
    // Two bridges (or a replay and a lab's bridge) on one channel, numbered from 0 and from 3000, frame by frame
    // in turn: each frame was a restart (1019 in a minute of 2,400 frames, each ending a segment of a frame or
    // two), and nothing was learned. Now a few restarts, then one stream, the other's frames dropped.
    FrameClock c;
    std::int64_t observed = 0;
    for (std::int64_t k = 0; k < 1200; ++k) {
        c.observe(k);
        c.observe(3000 + k);
        observed += 2;
    }
    EXPECT_LE(c.counters().restarts, 3);
    EXPECT_EQ(c.counters().interleaved, c.counters().out_of_order);
    EXPECT_GE(c.counters().interleaved, 1200 - 3);
    EXPECT_GE(c.last(), 3000 + 1199 - 1);
    expect_counts_add_up(c, observed);
    // The source kept stops: after kShortStream of the other's frames alone, the other one is the stream.
    FrameClock d;
    for (std::int64_t k = 0; k < 100; ++k) {
        d.observe(k);
        d.observe(3000 + k);
    }
    const std::int64_t dropped = d.last() >= 3000 ? 0 : 3000;  // the source whose frames are dropped
    const std::int64_t restarts = d.counters().restarts;
    std::vector<FrameVerdict> seen;
    for (std::int64_t k = 100; k < 200; ++k) seen.push_back(d.observe(dropped + k));
    for (std::int64_t k = 0; k < kShortStream - 1; ++k) EXPECT_EQ(seen[k], FrameVerdict::kInterleaved) << k;
    EXPECT_EQ(seen[kShortStream - 1], FrameVerdict::kRestart);
    for (std::size_t k = kShortStream; k < seen.size(); ++k) EXPECT_EQ(seen[k], FrameVerdict::kNext) << k;
    EXPECT_EQ(d.counters().restarts, restarts + 1);
    EXPECT_EQ(d.last(), dropped + 199);
}

TEST(FrameClock, AStreamThatReplacesAnotherIsNotTakenForASecondSource) {
    // A second replay into a listening session after a bridge went quiet, then the bridge again and a jump:
    // frames lost within the longest gap, as before; no frame dropped.
    FrameClock c;
    for (std::int64_t f = 5000; f < 6000; ++f) c.observe(f);
    for (std::int64_t f = 0; f < 500; ++f) ASSERT_NE(c.observe(f), FrameVerdict::kInterleaved) << f;
    EXPECT_EQ(c.counters().restarts, 1);
    for (std::int64_t f = 6000; f < 6500; ++f) ASSERT_EQ(c.observe(f), FrameVerdict::kNext) << f;
    EXPECT_EQ(c.observe(9000), FrameVerdict::kNext);
    EXPECT_EQ(c.counters().restarts, 1);
    EXPECT_EQ(c.counters().out_of_order, 0);
    EXPECT_EQ(c.counters().interleaved, 0);
}

TEST(FrameClock, APacketLaterThanTheToleranceCostsOneRestartAsBefore) {
    // 40 frames late (beyond the 32 of reordering): a restart, then the stream's next frame is next again, as
    // when the late frame was taken as the stream's last (no second restart, no 40 frames counted lost).
    FrameClock c;
    for (std::int64_t f = 0; f <= 100; ++f) c.observe(f);
    EXPECT_EQ(c.observe(60), FrameVerdict::kRestart);
    EXPECT_EQ(c.observe(101), FrameVerdict::kNext);
    EXPECT_EQ(c.observe(102), FrameVerdict::kNext);
    EXPECT_EQ(c.last(), 102);
    EXPECT_EQ(c.counters().restarts, 1);
    EXPECT_EQ(c.counters().missing, 0);
    expect_counts_add_up(c, 104);
}

TEST(FrameClock, SettingsOutOfRangeAreRefusedWithTheirValue) {
    try {
        FrameClock c(FrameClockSettings{-1, 10});
        FAIL();
    } catch (const primctl::Error& e) {
        EXPECT_STREQ(e.what(), "frames.reorder_tolerance = -1 is out of range [0, 1000000]");
    }
    EXPECT_THROW(FrameClock(FrameClockSettings{32, std::int64_t(1) << 40}), primctl::Error);
}
