#pragma once
// Recognition while moving: which known primitive is being performed, told while the motion goes on.
//
// The known primitives are the tree's leaves (non-root nodes without children). A RecognitionModels is an
// immutable snapshot of up to max_leaves of them (the most recently placed), made on the learning side after a
// placement that changed one (SegmentPlacer); the recognizer, on the real-time side, takes the newest snapshot
// when a segment starts, and allocates nothing per frame (buffers for max_leaves x the group models' states,
// made once).
//
// The segmenter makes a boundary final seconds after the motion changed (docs/segmentation.md), and the
// boundary its best path places before that moves on with every frame, so the recognizer does not wait for
// the motion's start: it follows up to `starts` candidate starts, one begun every start_every processed
// frames (the oldest given up for it), and from each every leaf's left-to-right HMM, from its first state, one
// forward step per processed frame. A candidate start near the motion's own fits like the start of a
// segment; one inside the motion before, or well into this one, fits worse. The score of a leaf from a start
// is its log-likelihood per frame of the frames since, once min_frames are in.
//
// Each leaf is calibrated on its own members (their segments, Node::members) scored the same way, from their
// start, at every frame from min_frames on: what they typically score (the median) and how much that spreads
// (1.4826 x the median absolute deviation), at least min_spread per value of a frame. The posterior over
// (start, leaf) pairs and "unknown" (a motion none of the leaves performs) is a softmax of sharpness x score /
// unit (the unit: the leaves' median spread), unknown scoring unknown_margin of its spreads below what the
// best pair's leaf's members typically score: a new motion, far below, is not forced onto a known one. A
// leaf's probability is that of its pairs together. When no leaf holds report_probability, the nearest node
// above the likeliest leaf whose leaves together do is taken (a motion may have several leaves: the tree's
// more general primitive).
//
// A report ("recognizing N (p)") is made when a node has held report_probability for hold_frames frames in a
// row and differs from the last one reported, or is that one again in a segment that began after that report
// (the same primitive again). Unknown is not reported: it keeps a new motion from being told a known one. The snapshot is taken when the
// open segment starts; leaves it still has go on where they were.
#include <memory>
#include <utility>
#include <vector>

#include "primctl/common/settings_table.hpp"
#include "primctl/common/types.hpp"
#include "primctl/hmm/gaussian_hmm.hpp"

namespace primctl::clustering {
class PrimitiveTree;
}

namespace primctl::engine {

class SegmentCutter;

// Defaults for human motion at about 30 processed frames per second (docs/primitives.md, "Recognition while
// moving", has the measurements behind them):
// - starts 8, start_every 5: a candidate start every sixth of a second, the last 1.3 s of them followed; a
//   start within a sixth of a second of the motion's fits as well as the motion's own (a left-to-right model
//   holds a state for about 4 to 12 frames).
// - min_frames 8, hold_frames 5: a quarter of a second into a start, the first two states of a model, is enough
//   to tell motions of different kinds apart; a sixth of a second of holding keeps a passing fit quiet. A
//   motion is told about half a second after it began.
// - unknown_margin 10: the members' spread is measured on the segments the model was trained on; a new
//   instance of the same motion typically scores several spreads below them, a motion of another kind tens.
// - keep_probability 0.5: groups of one motion often have several leaves (its variants); while the one told
//   keeps half of the posterior, another is not told in its place.
// - sharpness 1, report_probability 0.9: a spread between two leaves is odds of e to 1; leaves of different
//   motions are many spreads apart, so one of them is reported only when the others are well behind.
struct RecognitionSettings {  // each field's meaning and range: its table below
    int max_leaves = 32;
    int starts = 8;
    int start_every = 5;
    int min_frames = 8;
    int hold_frames = 5;
    double report_probability = 0.9;
    double keep_probability = 0.5;
    double sharpness = 1.0;
    double unknown_margin = 10.0;
    double min_spread = 0.02;
};

PRIMCTL_SETTINGS_TABLE(RecognitionSettings, "recognition",
    PRIMCTL_SETTING(max_leaves, {0, 1000}, "leaves followed, the most recently placed; 0: no recognition"),
    // Cost per processed frame: starts x max_leaves forward steps.
    PRIMCTL_SETTING(starts, {1, 1000}, "candidate starts of the motion followed at once"),
    PRIMCTL_SETTING(start_every, {1, 100000}, "processed frames between candidate starts"),
    PRIMCTL_SETTING(min_frames, {1, 100000}, "processed frames since a start before its fit counts"),
    PRIMCTL_SETTING(hold_frames, {1, 100000}, "processed frames in a row a primitive must dominate to be reported"),
    PRIMCTL_SETTING(report_probability, {0.5, 1, true}, "posterior a primitive needs to be reported"),
    PRIMCTL_SETTING(keep_probability, {0, 1},
                    "a reported primitive stays told while its leaves keep this posterior (no flicker between "
                    "leaves of one motion)"),
    PRIMCTL_SETTING(sharpness, {0, 1000, true}, "posterior = softmax(sharpness x score / unit)"),
    PRIMCTL_SETTING(unknown_margin, {0, 1e6},
                    "spreads below what the best leaf's members typically score that the unknown motion scores"),
    PRIMCTL_SETTING(min_spread, {0, 1e6},
                    "a leaf's spread at least, in log-likelihood per frame and per value (members that fit alike)"))

// An immutable snapshot of the leaves the recognizer follows.
struct RecognitionModels {
    struct Leaf {
        int node;
        hmm::ForwardFilter model;
        double typical;              // what its members score (median), and how much that spreads
        double spread;
        std::vector<int> ancestors;  // parent first, the root left out
        Index revision;              // the node's, when the snapshot was made
    };
    std::vector<Leaf> leaves;
    double unit = 1;  // the leaves' median spread

    // Up to settings.max_leaves leaves of the tree with at most max_states states, the most recently placed
    // first (newest member), then the most placed; null when the tree has none.
    static std::shared_ptr<const RecognitionModels> of_tree(const clustering::PrimitiveTree& tree,
                                                            const RecognitionSettings& settings, int max_states);
    // Whether of_tree() would pick the same leaves, none of them changed since.
    static bool still_current(const RecognitionModels* models, const clustering::PrimitiveTree& tree,
                              const RecognitionSettings& settings, int max_states);
};

// Where the recognizer takes its models from when a segment starts: the placer's newest snapshot offline, an
// exchange with the learning thread in primd. What acquire() returned stays valid until the next acquire().
class RecognitionModelsSource {
public:
    virtual ~RecognitionModelsSource() = default;
    virtual const RecognitionModels* acquire() = 0;
};

// A report: primitive `node` has held `probability` for hold_frames frames, as of
// input frame `frame`, during the open segment that started at input frame `start`.
struct Recognition {
    Index start = 0;
    Index frame = 0;
    int node = 0;
    double probability = 0;
};

class SegmentRecognizer {
public:
    // `max_states`: of the models it will follow (the tree's group_states); `width`: processed values per frame.
    SegmentRecognizer(const RecognitionSettings& settings, int max_states, int width);

    // After each cutter step, once the boundaries it made final are closed: takes the new processed frame, if
    // any; true when a report is due (recognition()). Allocates nothing.
    bool step(const SegmentCutter& cutter, RecognitionModelsSource& source);
    const Recognition& recognition() const { return report_; }

    // After the last frame (tests): the probability of each followed leaf of models() and of unknown.
    const RecognitionModels* models() const { return models_; }
    double leaf_probability(size_t leaf) const { return probability_[leaf]; }
    double unknown_probability() const { return unknown_; }

private:
    // Per candidate start and followed leaf (start-major): the filtered state probabilities (max_states values
    // each), the log-likelihood of the frames since the start, and how many.
    struct Pairs {
        std::vector<double> alpha, log_likelihood;
        std::vector<Index> frames;
        std::vector<int> node, states;  // per followed leaf (node 0: not followed)
        void resize(size_t starts, size_t leaves, size_t max_states);
    };
    void adopt(const RecognitionModels* models);
    void advance(const double* frame);
    void decide();
    bool report_due(Index frame);

    RecognitionSettings settings_;
    size_t leaves_;            // max_leaves
    size_t states_;            // max_states
    int width_;
    const RecognitionModels* models_ = nullptr;
    bool started_ = false;
    Index segment_start_ = 0;  // of the open segment the models were taken at
    Index next_ = 0;           // the next input frame to take (processed frames before it were taken)
    Index taken_ = 0;          // processed frames taken
    Pairs pairs_, spare_;      // spare_: for carrying the pairs over to a new snapshot
    std::vector<double> score_, probability_, scratch_;  // per pair, per leaf, 2 x max_states
    double unknown_ = 0;
    int dominant_ = 0;         // the node that dominates after the last frame (0: none)
    double dominant_probability_ = 0;
    Index held_ = 0;           // frames in a row it has
    int last_node_ = 0;        // the last node reported (0: none yet), and when
    Index last_frame_ = -1;
    bool armed_ = true;        // a segment that began after the last report has started
    Recognition report_;
};

}  // namespace primctl::engine
