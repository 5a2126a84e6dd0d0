// Recognition while moving (engine/recognizer.hpp) on hand-made snapshots: the open motion is matched against
// the leaves' exemplars by open-end time warping, so a known motion performed faster or slower is told while
// it goes on, and a motion near none of them is not told.
#include "primctl/engine/recognizer.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <utility>
#include <vector>

#include "primctl/clustering/primitive_tree.hpp"
#include "primctl/engine/learner.hpp"
#include "synthetic_stream.hpp"

using namespace primctl;
using namespace primctl::engine;

namespace {

LearnerSettings settings() { return primctl::test_streams::small_learner_settings(); }

// A movement of three channels over `frames` frames, at phase 0 to 1 through its one shape.
RowMatrix movement(int kind, int frames) {
    RowMatrix x(frames, 3);
    for (int i = 0; i < frames; ++i) {
        const double p = double(i) / double(frames - 1);
        if (kind == 0) x.row(i) << std::sin(3.0 * p), 2.0 * p, std::cos(2.0 * p);        // a reach
        else if (kind == 1) x.row(i) << 2.0 - 2.0 * p, std::sin(6.0 * p), -1.0 + p;     // a swing back
        else x.row(i) << 6.0, 6.0 + 0.1 * std::sin(5.0 * p), -6.0;                        // far from both
    }
    return x;
}

// One turn of a circle in two channels over `frames` frames, begun `phase` (0 to 1) of a turn in.
RowMatrix circle(int frames, double phase) {
    RowMatrix x(frames, 3);
    for (int i = 0; i < frames; ++i) {
        const double a = 2.0 * M_PI * (phase + double(i) / double(frames));
        x.row(i) << 1.5 * std::sin(a), 1.5 * std::cos(a), 0.5;
    }
    return x;
}

// What the cutter makes of `x` (the processed frames an exemplar of it holds).
RowMatrix processed(const RowMatrix& x) {
    SegmentCutter cutter(settings());
    for (Index i = 0; i < x.rows(); ++i) cutter.step(x.row(i).data(), 3);
    RowMatrix out(cutter.kept(), cutter.width());
    for (Index i = 0; i < cutter.kept(); ++i)
        out.row(i) = Eigen::Map<const Eigen::RowVectorXd>(cutter.kept_frame(i), cutter.width());
    return out;
}

class Fixed final : public RecognitionModelsSource {
public:
    explicit Fixed(const RecognitionModels* models) : models_(models) {}
    const RecognitionModels* acquire(const ModelsRequest&) override { return models_; }

private:
    const RecognitionModels* models_;
};

// Leaves 1 (the reach) and 2 (the swing), each with two exemplars of 60 frames.
RecognitionModels two_leaves() {
    RecognitionModels models;
    for (int kind : {0, 1}) {
        RecognitionModels::Leaf leaf{kind + 1, {}, {}, 0};
        for (int k = 0; k < 2; ++k) leaf.exemplars.push_back({10 * kind + k, processed(movement(kind, 60 + 4 * k))});
        models.leaves.push_back(std::move(leaf));
    }
    return models;
}

// The reports while `x` goes on, fed after a second of a posture as far from the reach's start as from the
// swing's held.
std::vector<Recognition> reports(const RecognitionModels& models, const RowMatrix& x,
                                 const RecognitionSettings& recognition = settings().recognition) {
    SegmentCutter cutter(settings());
    SegmentRecognizer recognizer(recognition, cutter.width());
    Fixed source(&models);
    std::vector<Recognition> out;
    const Eigen::RowVector3d hold(1.0, 0.0, 0.0);
    for (int i = 0; i < 30; ++i) {
        cutter.step(hold.data(), 3);
        if (recognizer.step(cutter, source)) out.push_back(recognizer.recognition());
    }
    for (Index i = 0; i < x.rows(); ++i) {
        cutter.step(x.row(i).data(), 3);
        if (recognizer.step(cutter, source)) out.push_back(recognizer.recognition());
    }
    return out;
}

}  // namespace

TEST(SegmentRecognizer, AKnownMotionIsToldWhileItGoesOnAtAnotherTempo) {
    const RecognitionModels models = two_leaves();
    for (const int frames : {40, 60, 100}) {  // 1.5 times faster, as fast, 1.7 times slower
        for (const int kind : {0, 1}) {
            const std::vector<Recognition> told = reports(models, movement(kind, frames));
            ASSERT_FALSE(told.empty()) << kind << " in " << frames;
            EXPECT_GE(told.front().probability, settings().recognition.report_probability);
            EXPECT_LT(told.front().frame, 30 + frames) << "told after the motion ended: " << kind << " in " << frames;
            for (const Recognition& r : told) EXPECT_EQ(r.node, kind + 1) << kind << " in " << frames;
        }
    }
}

TEST(SegmentRecognizer, TimeWarpingTellsTheMotionNotTheOneThatSharesItsTempo) {
    // Leaf 1: the reach in 60 frames; leaf 2: the reach in 40 frames, 0.3 off on one channel. The reach in 40
    // frames is leaf 1's motion: frame by frame it is nearer leaf 2 (0.3 against up to about 1), warped onto
    // leaf 1's exemplar it is nearer leaf 1.
    RecognitionModels models;
    RowMatrix off = movement(0, 40);
    off.col(1).array() += 0.3;
    models.leaves.push_back({1, {{1, processed(movement(0, 60))}}, {}, 0});
    models.leaves.push_back({2, {{2, processed(off)}}, {}, 0});
    const std::vector<Recognition> told = reports(models, movement(0, 40));
    ASSERT_FALSE(told.empty());
    for (const Recognition& r : told) EXPECT_EQ(r.node, 1);
}

TEST(SegmentRecognizer, AMotionNearNoExemplarIsNotTold) {
    const RecognitionModels models = two_leaves();
    const std::vector<Recognition> told = reports(models, movement(2, 60));
    EXPECT_TRUE(told.empty()) << "told " << told.front().node;
    EXPECT_EQ(reports(RecognitionModels{}, movement(0, 60)).size(), 0u);  // no leaves: nothing to tell
}

TEST(SegmentRecognizer, OnePrimitiveIsToldAgainstTheMotionsNoPrimitiveHolds) {
    // One leaf (the reach): its own distance is the only scale, and nothing can be told. With a reference, a
    // segment of the root's pool (the swing), the reach is near against what else was seen, and told; the
    // swing and the far motion are not, and a reference never is. (Performed in 50 frames: the exemplar's own
    // frames would be at distance 0, which no scale measures.)
    RecognitionModels alone;
    alone.leaves.push_back({1, {{1, processed(movement(0, 60))}}, {}, 0});
    EXPECT_TRUE(reports(alone, movement(0, 50)).empty());
    RecognitionModels with_reference = alone;
    with_reference.leaves.push_back({0, {{2, processed(movement(1, 60))}}, {}, 2});
    const std::vector<Recognition> told = reports(with_reference, movement(0, 50));
    ASSERT_FALSE(told.empty());
    for (const Recognition& r : told) EXPECT_EQ(r.node, 1);
    for (const int kind : {1, 2}) {
        const std::vector<Recognition> other = reports(with_reference, movement(kind, 50));
        EXPECT_TRUE(other.empty()) << kind << ": told " << other.front().node;
    }
}

TEST(SegmentRecognizer, ARepetitionIsToldAgainWhenAskedFor) {
    // The reach three times in a row, one segment: with again_after 0 told once (the same primitive is told
    // again in a later segment); by default told again in each repetition, never twice within again_gap.
    const RecognitionModels models = two_leaves();
    RowMatrix x(180, 3);
    for (int r = 0; r < 3; ++r) x.middleRows(60 * r, 60) = movement(0, 60);
    RecognitionSettings per_segment = settings().recognition;
    per_segment.again_after = 0;
    const std::vector<Recognition> once = reports(models, x, per_segment);
    ASSERT_FALSE(once.empty());
    for (const Recognition& r : once) EXPECT_EQ(r.start, once.front().start) << "a segment boundary was made";
    EXPECT_EQ(once.size(), 1u);

    const RecognitionSettings again = settings().recognition;
    const std::vector<Recognition> told = reports(models, x);
    int in_each[3] = {0, 0, 0};
    for (size_t k = 0; k < told.size(); ++k) {
        EXPECT_EQ(told[k].node, 1);
        EXPECT_GE(told[k].probability, again.report_probability);
        if (k > 0) EXPECT_GE(told[k].frame - told[k - 1].frame, again.again_gap);
        const Index in = (told[k].frame - 30) / 60;  // after the second of posture the reports helper begins with
        ASSERT_GE(in, 0);
        if (in < 3) ++in_each[in];
    }
    for (int r = 0; r < 3; ++r) EXPECT_EQ(in_each[r], 1) << "repetition " << r;
}

TEST(SegmentRecognizer, APostureHeldIsNotToldAgainAndAgain) {
    // A held posture matches its exemplar from any start: without again_motion it was told again every
    // again_gap frames.
    RecognitionModels models = two_leaves();
    models.leaves.push_back({3, {{30, processed(movement(2, 60))}}, {}, 0});
    RowMatrix held(300, 3);
    for (Index i = 0; i < held.rows(); ++i) held.row(i) = movement(2, 60).row(i % 60);
    const std::vector<Recognition> told = reports(models, held);
    ASSERT_FALSE(told.empty());
    for (const Recognition& r : told) EXPECT_EQ(r.node, 3);
    EXPECT_EQ(told.size(), 1u);
    RecognitionSettings unguarded = settings().recognition;
    unguarded.again_motion = 0;
    EXPECT_GT(reports(models, held, unguarded).size(), 3u);  // what the guard holds back
}

TEST(SegmentRecognizer, AnExemplarBeyondItsBoundsIsNotFollowed) {
    // A snapshot made for other settings (longer exemplars, wider frames) is followed only where it fits.
    RecognitionModels models = two_leaves();
    LearnerSettings small = settings();
    small.recognition.exemplar_frames = 50;  // the reach's exemplars are 60 and 64 frames: not followed
    auto told = [&](const LearnerSettings& s) {
        SegmentCutter cutter(s);
        SegmentRecognizer recognizer(s.recognition, cutter.width());
        Fixed source(&models);
        std::vector<int> nodes;
        const RowMatrix x = movement(0, 60);
        for (Index i = 0; i < x.rows(); ++i) {
            cutter.step(x.row(i).data(), 3);
            if (recognizer.step(cutter, source)) nodes.push_back(recognizer.recognition().node);
        }
        return nodes;
    };
    for (int node : told(small)) EXPECT_NE(node, 1);
    // One exemplar of the reach one value wider than the frames: the other one still tells it.
    models.leaves[0].exemplars[0].frames = RowMatrix::Zero(60, models.leaves[0].exemplars[0].frames.cols() + 1);
    const std::vector<int> nodes = told(settings());
    ASSERT_FALSE(nodes.empty());
    EXPECT_EQ(nodes.front(), 1);
}

TEST(SegmentRecognizer, ARepeatedMotionBegunAtAnotherPhaseIsToldSoonerFromTheMembersMiddle) {
    // Leaf 1 a circle's turn, leaf 2 the swing; the circle performed from half a turn in, as a run of circles is
    // cut wherever its boundaries fall. Matched from its members' start only, its first frames are the turn's
    // far side (told 24 frames into the motion); followed from the members' middle as well, it matches from its
    // first frames (told 11 frames in).
    const RowMatrix turn = processed(circle(60, 0.0));
    RecognitionModels from_start;
    from_start.leaves.push_back({1, {{1, turn}}, {}, 0});
    from_start.leaves.push_back({2, {{2, processed(movement(1, 60))}}, {}, 0});
    RecognitionModels from_middle = from_start;
    const Index half = turn.rows() / 2;
    from_middle.leaves[0].exemplars.push_back({1, turn.bottomRows(turn.rows() - half), half});
    const RowMatrix begun_later = circle(60, 0.5);
    const std::vector<Recognition> late = reports(from_start, begun_later);
    const std::vector<Recognition> soon = reports(from_middle, begun_later);
    ASSERT_FALSE(soon.empty());
    EXPECT_EQ(soon.front().node, 1);
    for (const Recognition& r : late) EXPECT_EQ(r.node, 1);
    if (!late.empty()) EXPECT_LE(soon.front().frame + 10, late.front().frame) << "not sooner by a sixth of a turn";
}

TEST(SegmentRecognizer, ASnapshotFollowsEachMemberFromPhasesPlaces) {
    // A tree of circles performed at other tempos: its leaves' members as the snapshot follows them, from their
    // start and (phases 2) from their middle, each its own exemplar (the same member, another `from`).
    clustering::PrimitiveTree tree(settings().tree);
    for (int i = 0; i < 6; ++i) tree.insert(i, processed(circle(54 + 6 * i, 0.0)));
    for (const int phases : {1, 2, 3}) {
        RecognitionSettings recognition = settings().recognition;
        recognition.phases = phases;
        recognition.exemplar_frames = 40;  // shorter than the members: each exemplar is at most this long
        const auto models = RecognitionModels::of_tree(tree, recognition);
        ASSERT_NE(models, nullptr) << "no leaf formed";
        for (const auto& leaf : models->leaves) {
            if (leaf.node == 0) continue;
            const clustering::Node& node = tree.node(leaf.node);
            const size_t members = std::min<size_t>(node.members.size(), size_t(recognition.exemplars));
            ASSERT_EQ(leaf.exemplars.size(), members * size_t(phases)) << "phases " << phases;
            for (size_t k = 0; k < leaf.exemplars.size(); ++k) {
                const auto& e = leaf.exemplars[k];
                const clustering::Exemplar* member = nullptr;
                for (const auto& m : node.members)
                    if (m->segment == e.segment) member = m.get();
                ASSERT_NE(member, nullptr);
                const Index length = member->data.rows();
                EXPECT_EQ(e.from, length * Index(k % size_t(phases)) / phases);
                ASSERT_EQ(e.frames.rows(), std::min<Index>(length - e.from, recognition.exemplar_frames));
                EXPECT_TRUE(e.frames.isApprox(member->data.middleRows(e.from, e.frames.rows())));
            }
        }
    }
}

TEST(SegmentRecognizer, AtAFractionalDownsamplingAReportIsDatedByTheInputFrameThatCompletedItsBlock) {
    // A 100 Hz stream processed at 30 Hz: blocks of 3 1/3 input frames, begun at frames 0, 3, 6, 10, ...,
    // completed at 3, 6, 9, 13, ... With the models there at once, each report is made at the frame that
    // completed the block it comes from, and is dated by it (kept_source + downsample - 1 was a frame early).
    LearnerSettings s = settings();
    s.segmentation.downsample = 100.0 / 30.0;
    SegmentCutter cutter(s);
    SegmentRecognizer recognizer(s.recognition, cutter.width());
    const RecognitionModels models = two_leaves();
    Fixed source(&models);
    const Eigen::RowVector3d hold(1.0, 0.0, 0.0);
    const RowMatrix reach = movement(0, 200);  // about the 60 processed frames of the exemplars
    std::vector<std::pair<Index, Recognition>> told;
    for (Index i = 0; i < 100 + reach.rows(); ++i) {
        cutter.step(i < 100 ? hold.data() : reach.row(i - 100).data(), 3);
        if (recognizer.step(cutter, source)) told.emplace_back(i, recognizer.recognition());
    }
    ASSERT_FALSE(told.empty());
    for (const auto& [frame, r] : told) {
        EXPECT_EQ(r.node, 1);
        EXPECT_EQ(r.frame, frame);
        EXPECT_GE(r.frame, 100) << "told before the reach began";
    }
}

TEST(SegmentRecognizer, EveryProcessedFrameOfAStreamSlowerThanTheProcessingRateIsMatchedOnce) {
    // 25 Hz processed at 30: an input frame completes one or two processed frames, and two processed frames
    // completed by two input frames may have one source frame (the input frame at or before them: 0 for those at
    // 0 and 5/6). Every one is matched, once, as at the other ratios. (Taking the frames from the input frame
    // after the source of the last one taken, the recognizer left the second of such two out: 1 in 6.)
    for (const double downsample : {25.0 / 30.0, 24.0 / 30.0, 0.5, 1.0, 100.0 / 30.0}) {
        LearnerSettings s = settings();
        s.segmentation.downsample = downsample;
        SegmentCutter cutter(s);
        SegmentRecognizer recognizer(s.recognition, cutter.width());
        const RecognitionModels models = two_leaves();
        Fixed source(&models);
        const RowMatrix x = primctl::test_streams::distinct_stream(9, 200, 3);
        Index closed = 0;
        for (Index i = 0; i < x.rows(); ++i) {
            cutter.step(x.row(i).data(), 3);
            for (Index boundary : cutter.boundaries()) {
                cutter.close(boundary);
                ++closed;
            }
            while (recognizer.step(cutter, source)) {
            }
        }
        EXPECT_GE(closed, 4) << downsample;
        EXPECT_EQ(recognizer.taken(), cutter.segmenter().counters().processed_frames) << downsample;
    }
}
