#pragma once
// Recognition while moving: which known primitive is being performed, told while the motion goes on.
//
// The known primitives are the tree's leaves (non-root nodes without children). A RecognitionModels is an
// immutable snapshot of up to max_leaves of them (the most recently placed), each with up to `exemplars` of
// its members (the newest; their processed frames, exemplar_frames of them from each of `phases` places: the
// start, and 1 / phases of the member in, ...), made on the learning
// side after a placement that changed one (SegmentPlacer); the recognizer, on the real-time side, takes for
// each segment the snapshot after every segment before it was placed, and allocates nothing per frame (buffers
// for max_leaves x exemplars columns of exemplar_frames and backlog_frames frames held back, made once).
//
// The segmenter makes a boundary final seconds after the motion changed (docs/segmentation.md), and the
// boundary its best path places before that moves on with every frame, so the recognizer does not wait for
// the motion's start: it follows up to `starts` candidate starts, one begun every start_every processed
// frames (the oldest given up for it). From each, the frames since are matched against every exemplar by
// open-end dynamic time warping: the frames so far against the exemplar's beginning, as far into it as fits
// best (Euclidean frame distance, diagonal steps counted twice, the sum divided by both lengths, a tempo
// within `tempo` of the exemplar's). A candidate start near the motion's own matches like the start of a
// segment; one inside the motion before, or well into this one, matches worse. A repeated motion (a walk) is
// cut where its segments end, at any phase: matched from a member's later places as well, a segment that
// begins half a cycle from where a member began matches that member's second half. A leaf's distance is its
// exemplars' smallest over the starts with min_frames in.
//
// What is near depends on the motion (a wide swing is far from everything, a small gesture near): the
// distances are measured in the median distance of the followed leaves, the scale of this motion against what
// is known. With fewer than `references` leaves that median says little (with one leaf it is the leaf's own
// distance, and nothing could ever be told): the newest segments of the root's pool, motions seen that no
// primitive holds, are followed too, up to `references` in all, and count in the median only. The posterior
// over the leaves and "unknown" (a motion none of them performs) is a softmax of -sharpness x distance / scale,
// unknown at accept_ratio: a new motion, near no exemplar, is not forced onto a known one. When no leaf holds
// report_probability, the nearest node above the likeliest leaf whose leaves together do is taken (a motion may
// have several leaves: the tree's more general primitive).
//
// A report ("recognizing N (p)") is made when a node has held report_probability for hold_frames frames in a
// row and differs from the last one reported, or is that one again in a segment that began after that report
// (the same primitive again). Within a segment, the primitive told is told again when it is begun again: matched
// only from the starts begun again_after x its exemplar's length after the match it was told from, it is still
// nearer than unknown and than every other primitive, again_gap frames or more after its report, and its
// exemplar moves (a posture held matches from any start). Unknown is not reported: it keeps a new motion from
// being told a known one. Each segment is matched with the snapshot made once every segment closed before it
// was placed (live, the learning thread places a segment milliseconds after the next one began): the frames
// that come meanwhile are held back (backlog_frames at most) and matched once it is there, segment by segment,
// so that live and offline tell the same; exemplars a new snapshot still has go on where they were.
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <utility>
#include <vector>

#include "primctl/common/settings_table.hpp"
#include "primctl/common/types.hpp"

namespace primctl::clustering {
class PrimitiveTree;
}

namespace primctl::engine {

class SegmentCutter;

// Defaults for human motion at about 30 processed frames per second (docs/primitives.md, "Recognition while
// moving", has the measurements behind them):
// - starts 8, start_every 5: a candidate start every sixth of a second, the last 1.3 s of them followed; a
//   start within a sixth of a second of the motion's matches about as well as the motion's own.
// - min_frames 8, hold_frames 5: a quarter of a second into a start is enough to tell motions of different
//   kinds apart; a sixth of a second of holding keeps a passing match quiet. A motion is told about half a
//   second after it began.
// - references 4: a median of four distances; the first primitive learned is told against the motions seen
//   besides it. With references also beside many leaves, pool segments of a known motion's own kind shrink the
//   scale, and a movement's leaves took turns being told (4 reports in a segment of the engine tests).
// - exemplars 3, exemplar_frames 150: a primitive's newest members are its current way of being performed;
//   five seconds is longer than the motions one primitive holds.
// - phases 2: each member followed from its start and from its middle: known motions told within a second of
//   their start in 20.4 of 40 segments (nine runs: three orders, clean and noisy) against 19.2 from the start
//   only, at 3.2 against 3.1 new motions told a known one; three or four places were worse.
// - tempo 2: two performances of one motion differ in tempo, rarely by more than twice.
// - accept_ratio 0.5: a segment's nearest earlier segment of its own kind is typically within less than half
//   its median distance to the others, a new motion's nearest rarely (docs/primitives.md).
// - sharpness 40, report_probability 0.9: a leaf is reported when it is nearer than the others and than the
//   unknown threshold by about a twentieth of the scale (ln 9 / 40).
// - keep_probability 0.01: groups of one motion often have several leaves (its variants), whose exemplars take
//   turns being nearest; while the one told keeps 1 % of the posterior, another is not told in its place.
// - again_after 0.5, again_gap 30, again_motion 0.5: a repetition may be up to twice as fast as the exemplar
//   (tempo); one report a second at most; an exemplar that moves less than half the scale is a posture.
// - wait_ms 500: live, a segment is placed within milliseconds to a few tenths of a second of its end (a group
//   formed and trained); a learning thread slower than that (a machine far too busy) costs recognition its
//   determinism, not its notices. backlog_frames 2048: a minute at 30 processed frames per second, far beyond
//   any wait (about a megabyte for 60 joint values).
struct RecognitionSettings {  // each field's meaning and range: its table below
    int max_leaves = 32;
    int references = 4;
    int exemplars = 3;
    int exemplar_frames = 150;
    int phases = 2;
    int starts = 8;
    int start_every = 5;
    int min_frames = 8;
    int hold_frames = 5;
    double tempo = 2.0;
    double accept_ratio = 0.5;
    double sharpness = 40.0;
    double report_probability = 0.9;
    double keep_probability = 0.01;
    double again_after = 0.5;
    int again_gap = 30;
    double again_motion = 0.5;
    int wait_ms = 500;
    int backlog_frames = 2048;
};

PRIMCTL_SETTINGS_TABLE(RecognitionSettings, "recognition",
    PRIMCTL_SETTING(max_leaves, {0, 100}, "leaves followed, the most recently placed; 0: no recognition"),
    PRIMCTL_SETTING(references, {0, 32},
                    "while fewer leaves are followed, segments of the root's pool (motions no primitive holds, the "
                    "newest) are followed as well, up to this many in all, for the scale only: never told"),
    // Cost per processed frame: (max_leaves, or fewer leaves and references) x exemplars x phases x (the frames
    // compared of each: at most tempo x starts x start_every) frame distances, and starts x as many warping
    // steps. Memory: two sets of (max_leaves + references) x exemplars x phases x starts x exemplar_frames
    // values, at most 2 x 81.1 million within these ranges.
    PRIMCTL_SETTING(exemplars, {1, 8}, "members of each leaf the motion is matched against, the newest"),
    PRIMCTL_SETTING(exemplar_frames, {2, 600}, "processed frames of an exemplar compared at most, its first"),
    PRIMCTL_SETTING(phases, {1, 4},
                    "places of each member it is matched from: its start, and 1 / phases of it in, ... (a repeated "
                    "motion's segment begins at any phase of it)"),
    PRIMCTL_SETTING(starts, {1, 32}, "candidate starts of the motion followed at once"),
    PRIMCTL_SETTING(start_every, {1, 100000}, "processed frames between candidate starts"),
    PRIMCTL_SETTING(min_frames, {1, 100000}, "processed frames since a start before its match counts"),
    PRIMCTL_SETTING(hold_frames, {1, 100000}, "processed frames in a row a primitive must dominate to be reported"),
    PRIMCTL_SETTING(tempo, {1, 100}, "a motion matches an exemplar performed up to this many times faster or slower"),
    PRIMCTL_SETTING(accept_ratio, {0, 1e6},
                    "the unknown motion's distance, in the median distance of the followed leaves"),
    PRIMCTL_SETTING(sharpness, {0, 1e6, true}, "posterior = softmax(-sharpness x distance / that median)"),
    PRIMCTL_SETTING(report_probability, {0.5, 1, true}, "posterior a primitive needs to be reported"),
    PRIMCTL_SETTING(keep_probability, {0, 1},
                    "a reported primitive stays told while its leaves keep this posterior (no flicker between "
                    "leaves of one motion)"),
    PRIMCTL_SETTING(again_after, {0, 100},
                    "the primitive told is told again, within its segment, when a match of it begun this many "
                    "times its exemplar's length after the one it was told from wins (0: only in a later segment)"),
    PRIMCTL_SETTING(again_gap, {1, 100000},
                    "processed frames between two reports of one primitive in a segment, at least"),
    PRIMCTL_SETTING(again_motion, {0, 1e6},
                    "a primitive is told again only when its exemplar moves this far from its first frame, in the "
                    "median distance of the followed leaves (a posture held is not told again and again)"),
    PRIMCTL_SETTING(wait_ms, {0, 60000},
                    "live: how long after a segment's start the recognizer waits for the segments before it to be "
                    "placed, the frames meanwhile matched once they are (0: the newest snapshot at once)"),
    PRIMCTL_SETTING(backlog_frames, {1, 100000},
                    "live: processed frames held back while waiting; more cut the wait short"))

// An immutable snapshot of the leaves the recognizer follows.
struct RecognitionModels {
    struct Exemplar {
        Index segment;  // the member's segment number; with `from`, the same exemplar in the next snapshot
        RowMatrix frames;
        Index from = 0;  // the member's frame the exemplar begins at
    };
    // A leaf, or a reference (node 0, after the leaves: one segment of the root's pool, its number as revision).
    struct Leaf {
        int node;
        std::vector<Exemplar> exemplars;  // the newest first
        std::vector<int> ancestors;       // parent first, the root left out
        Index revision;                   // the node's, when the snapshot was made
    };
    std::vector<Leaf> leaves;

    // Up to settings.max_leaves leaves of the tree, the most recently placed first (newest member), then the
    // most placed, and the references; null when the tree has no leaf.
    static std::shared_ptr<const RecognitionModels> of_tree(const clustering::PrimitiveTree& tree,
                                                            const RecognitionSettings& settings);
    // Whether of_tree() would pick the same leaves, none of them changed since.
    static bool still_current(const RecognitionModels* models, const clustering::PrimitiveTree& tree,
                              const RecognitionSettings& settings);
};

// Where the recognizer takes its models from: the placer's newest snapshot offline, an exchange with the
// learning thread in primd. A segment is matched with the snapshot after every segment closed before it was
// placed: request() when it starts (the segments handed over for placement so far, and when), then ready() once
// per input frame until it is (offline always; live, once the learning thread has placed them or
// recognition.wait_ms after the segment's start), then acquire(): that snapshot, or a newer one when it is not
// there (the wait cut short). What acquire() returned stays valid until the next acquire(); the requests'
// counts never decrease.
struct ModelsRequest {
    std::int64_t placed = 0;  // placements the snapshot follows
    std::int64_t since = 0;   // live: when the segment started (steady clock, ns)
};

class RecognitionModelsSource {
public:
    virtual ~RecognitionModelsSource() = default;
    virtual ModelsRequest request() { return {}; }
    virtual bool ready(const ModelsRequest& /*request*/) { return true; }
    virtual const RecognitionModels* acquire(const ModelsRequest& request) = 0;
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
    // `width`: processed values per frame.
    SegmentRecognizer(const RecognitionSettings& settings, int width);

    // After each cutter step, once the boundaries it made final are closed: takes the processed frames of the
    // open segment not taken yet (the new one, if any) and matches those held back whose models are there, up
    // to a report; true when a report is due (recognition()): step again for more (a backlog may hold several).
    // Allocates nothing.
    bool step(const SegmentCutter& cutter, RecognitionModelsSource& source);
    const Recognition& recognition() const { return report_; }
    // Whether it follows anything (max_leaves + references > 0): when not, step() takes no models at all.
    bool follows() const { return leaves_ > 0; }
    // Whether frames or segment starts are held back, waiting for their models.
    bool behind() const { return matched_ < appended_ || openings_size_ > 0; }
    // Processed frames matched so far.
    Index taken() const { return taken_; }
    // The oldest input frame a report may still name (its segment's start; none before the cutter's open
    // segment when nothing is held back): the caller keeps its frame numbers from there on.
    Index reported_from() const { return behind() ? segment_start_ : std::numeric_limits<Index>::max(); }

private:
    // Per followed exemplar (slot: leaf-major, `exemplars` slots per leaf) and candidate start (slot-major): the
    // warping column (exemplar_frames values: the accumulated distance of the frames since the start to the
    // exemplar's first j + 1 frames) and how many frames since the start (-1: not followed from it).
    struct Columns {
        std::vector<double> column;
        std::vector<Index> frames;
        std::vector<Index> segment;  // per slot: the exemplar's segment number (-1: none) and member frame
        std::vector<Index> from;
        void resize(size_t slots, size_t starts, size_t length);
    };
    // A segment start among the frames held back: the cutter's, the placements its models follow, and the
    // backlog sequence number of its first frame.
    struct Opening {
        Index start = 0;
        ModelsRequest request;
        std::int64_t first = 0;
    };
    enum class Drained { kReport, kWaiting, kEmpty };
    Drained drain(RecognitionModelsSource& source, bool hurry);
    void adopt(const RecognitionModels* models);
    void advance(const double* frame);
    void decide();
    // decide()'s steps. The leaves followed (max_leaves and references at most).
    size_t leaf_count() const;
    // distance_ and again_ of every leaf followed, with where their matches began (best_begin_, again_begin_);
    // the finite distances of leaves and references into scratch_, returning how many.
    size_t measure_leaves();
    // probability_: the posterior over the leaves (and unknown) at `scale`; returns the likeliest leaf.
    size_t weigh(double scale);
    double probability_of(int node) const;  // of the leaves it is or is above
    // What dominates and its posterior: the likeliest leaf, or the nearest node above it that is likely enough.
    std::pair<int, double> dominant_node(size_t likeliest) const;
    // Where the match began of the primitive told begun again (again_after), none when it is not.
    std::optional<Index> begun_again(double scale) const;
    bool report_due(Index frame);

    RecognitionSettings settings_;
    size_t leaves_;            // max_leaves
    size_t per_leaf_;          // exemplars x phases
    size_t length_;            // exemplar_frames
    int width_;
    const RecognitionModels* models_ = nullptr;
    bool started_ = false;
    Index seen_start_ = 0;     // the cutter's open segment, as of the last step
    Index segment_start_ = 0;  // the segment being matched
    Index next_ = 0;           // the cutter's number of the next processed frame to take (those before it were)
    // The frames held back (a ring of backlog_frames rows: sequence number s in row s % rows) with the input
    // frame a report from each is dated by; those taken and those matched; the segment starts among them.
    RowMatrix backlog_;
    std::vector<Index> backlog_due_;
    std::int64_t appended_ = 0, matched_ = 0;
    std::vector<Opening> openings_;
    size_t openings_head_ = 0, openings_size_ = 0;
    Index taken_ = 0;          // processed frames taken
    Columns columns_, spare_;  // spare_: for carrying the columns over to a new snapshot
    std::vector<double> cost_;  // the newest frame's distance to each frame of the exemplar being updated
    std::vector<double> distance_, probability_, scratch_;  // per leaf; scratch_: for the median
    // Per leaf: the processed frame its best match began at and that exemplar's length; its distance over the
    // starts that may tell the primitive told again, and where that match began.
    std::vector<Index> best_begin_, best_length_, again_begin_, again_exemplar_;
    std::vector<double> again_;
    std::vector<double> excursion_;  // per slot: how far its exemplar's frames go from its first (set by adopt)
    size_t likeliest_ = 0;     // the likeliest leaf after the last frame
    Index told_begin_ = 0;     // the match the last report was made from: where it began, its exemplar's length
    Index told_length_ = 0;
    Index told_at_ = 0;        // the processed frame of the last report
    Index armed_begin_ = -1;   // where the match began that made the primitive told due again (-1: none)
    int dominant_ = 0;         // the node that dominates after the last frame (0: none)
    double dominant_probability_ = 0;
    Index held_ = 0;           // frames in a row it has
    int last_node_ = 0;        // the last node reported (0: none yet), and when
    Index last_frame_ = -1;
    bool armed_ = true;        // a segment that began after the last report has started
    Recognition report_;
};

}  // namespace primctl::engine
