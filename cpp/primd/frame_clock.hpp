#pragma once
// The source's frame numbering, as primd sees it: which frame to use, which to drop, and what the numbers say
// about the stream (frames lost on the way, packets arriving late, a source that started again).
//
// A frame number must only grow, but a source's counter is not to be trusted: a second `primctl replay` into
// the same listening session starts again at 0, a bridge restarted on the lab network starts wherever it
// likes, and one damaged or absurd number (2^63 - 1) must not make every later frame look old. So:
// - a frame one to max_gap + 1 after the last one is next in the stream (the numbers in between were lost);
// - a frame up to reorder_tolerance at or before the last one is late (a reordered or repeated packet): dropped;
// - any other number (further back, or further ahead than any plausible loss) starts a new stream: the frame is
//   used and numbering continues from it. The learner sees it as it sees lost frames: the next frame in its
//   input (the segmenter has no notion of time between its frames, lost frames simply are not there).
// All arithmetic is on the full int64 range without overflow: a difference that does not fit is a restart,
// counters saturate.
//
// Two sources on one channel (two bridges, or a replay into a session a lab's bridge feeds) send two streams at
// once, their numbers far apart: each frame was a restart, every restart ended a segment of a frame or two
// ("too short to learn", one a frame, a thousand a minute in the knowledge base), and nothing was learned. So
// the clock also keeps the stream before the last restart (the other stream). A frame that continues the other
// stream better than the current one (a smaller step after its last frame, or late for it) goes back to it, as
// a restart (or as next, when it is next in the current stream too: a packet later than the tolerance), while the
// current stream is shorter than kShortStream frames (one absurd number, then the real stream again); the second
// time in a row (the two take turns), the sources are interleaved: the current stream is kept and the other's
// frames are dropped (kInterleaved, counted in out_of_order) until kShortStream of them come with none of the
// current stream's between them (the current source stopped): the other one is the stream then (a restart).
#include <cstdint>
#include <string>

namespace primd {

struct FrameClockSettings {
    // A reordered packet is a few frames late: UDP on one switch or host reorders packets sent within a few
    // milliseconds of each other. 32 frames is 32 ms at 1 kHz, the fastest capture primctl is set up for, and a
    // quarter of a second at 120 Hz; a counter that went back further than that restarted.
    std::int64_t reorder_tolerance = 32;
    // The longest plausible loss: 10 s of frames at 1 kHz. The engine's socket holds about 90 frames and a busy
    // engine was measured losing runs of hundreds (docs/live.md); a network outage of more than 10 s, or a jump
    // of more than 10,000 numbers at slower rates (83 s at 120 Hz), is treated as another stream rather than as
    // millions of lost frames.
    std::int64_t max_gap = 10000;
};

// Throws primctl::Error naming a setting outside its range.
void validate(const FrameClockSettings& settings);

enum class FrameVerdict {
    kFirst,        // the first frame: used
    kNext,         // in order, possibly after a gap (counted in missing): used
    kLate,         // at or shortly before the last frame: dropped (counted in out_of_order)
    kRestart,      // far back or far ahead: a new stream starts with it: used (counted in restarts)
    kInterleaved,  // a frame of another source's stream sent at the same time: dropped (counted in out_of_order)
};

// The frames a stream is short below (one that goes back to the stream before it was a stray number), and how many
// frames of the other source, with none of the current one's between them, make it the stream.
constexpr std::int64_t kShortStream = 32;

struct FrameClockCounters {
    std::int64_t used = 0;          // frames the engine should process (first, next, restart)
    std::int64_t out_of_order = 0;  // late frames (dropped)
    std::int64_t missing = 0;       // numbers skipped within a stream
    std::int64_t restarts = 0;      // new streams after the first
    std::int64_t interleaved = 0;   // frames of another source's stream dropped (also in out_of_order)
};

class FrameClock {
public:
    explicit FrameClock(const FrameClockSettings& settings = {});

    FrameVerdict observe(std::int64_t frame);
    // A frame that arrived but is not used (another body, values out of range): when it is the next in the
    // stream, its number is passed over, so that the frame after it is not counted as following a lost one.
    // Any other number (late, far away) changes nothing: a rejected frame never starts a stream.
    void pass_over(std::int64_t frame);

    const FrameClockCounters& counters() const { return counters_; }
    const FrameClockSettings& settings() const { return settings_; }
    bool started() const { return started_; }
    // The last used frame number (meaningful once started).
    std::int64_t last() const { return last_; }

private:
    // When `frame` is next in the stream (1 to max_gap + 1 after the last): counts the numbers skipped as missing,
    // takes it as the last and returns true.
    bool follow(std::int64_t frame);
    // Whether `frame` continues the other stream better than the current one (see above).
    bool continues_other(std::int64_t frame) const;
    // The current stream becomes the other one, and a stream ending at `last` the current one.
    void switch_to(std::int64_t last);

    FrameClockSettings settings_;
    FrameClockCounters counters_;
    bool started_ = false;
    std::int64_t last_ = 0;
    std::int64_t length_ = 0;       // frames of the current stream used
    bool has_other_ = false;
    std::int64_t other_last_ = 0;   // the other stream's last frame
    int returns_ = 0;               // restarts in a row that went back to the other stream from a short stream
    bool interleaved_ = false;      // the other stream is another source's, sent at the same time
    std::int64_t other_run_ = 0;    // the other stream's frames since the current stream's last one
};

const char* to_string(FrameVerdict verdict);

// a + b without overflow, clamped to the int64 range.
std::int64_t saturating_add(std::int64_t a, std::int64_t b);

}  // namespace primd
